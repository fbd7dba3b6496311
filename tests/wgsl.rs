//! T1: every WGSL file composes and validates with naga; every Rust `#[repr(C)]` GPU struct
//! has the same field offsets and size as its WGSL twin.

mod gpu;

use std::mem::{offset_of, size_of};

use gigavoxels::render::gpu_types::*;

#[test]
fn every_entry_shader_composes_and_validates() {
    // Each entry with the shader defs its pipeline uses: the pass without visit recording,
    // the contract kernel with it (its visit buffers live where the pass binds depth).
    for (entry, extra) in [
        ("raycast.wgsl", &[][..]),
        ("raycast.wgsl", &["GV_FEEDBACK"][..]),
        ("raycast.wgsl", &["GV_FEEDBACK", "GV_EXACT"][..]),
        ("raycast.wgsl", &["GV_NODE_LISTS"][..]),
        ("raycast_contract.wgsl", &["GV_RECORD_VISITS"][..]),
        ("compact.wgsl", &[][..]),
        ("compact_lists.wgsl", &[][..]),
    ] {
        let module = gpu::compose(entry, extra).unwrap_or_else(|e| panic!("{entry} {extra:?}: {e}"));
        gpu::validate(&module).unwrap_or_else(|e| panic!("{entry} {extra:?}: {e}"));
    }
    assert_eq!(gpu::ENTRIES.len(), 4, "a new entry shader needs a line above");
}

#[test]
fn every_library_is_used_by_an_entry() {
    // A library that no entry imports is not validated by the test above.
    let entries: String = gpu::ENTRIES.iter().map(|e| std::fs::read_to_string(gpu::shader_dir().join(e)).unwrap()).collect();
    let libs: String = gpu::LIBRARIES.iter().map(|e| std::fs::read_to_string(gpu::shader_dir().join(e)).unwrap()).collect();
    for lib in gpu::LIBRARIES {
        let name = format!("gv::{}", lib.trim_start_matches("gv/").trim_end_matches(".wgsl"));
        assert!(entries.contains(&name) || libs.contains(&format!("#import {name}")), "{lib} is never imported");
    }
    let on_disk: Vec<_> =
        std::fs::read_dir(gpu::shader_dir().join("gv")).unwrap().map(|e| format!("gv/{}", e.unwrap().file_name().to_string_lossy())).collect();
    for f in on_disk {
        assert!(gpu::LIBRARIES.contains(&f.as_str()), "{f} is not in the composed library list");
    }
}

fn check(module: &naga::Module, name: &str, rust: &[(&str, usize)], rust_size: usize) {
    let (members, span) = gpu::struct_layout(module, name).unwrap_or_else(|| panic!("struct {name} not found in WGSL"));
    let wgsl: Vec<_> = members.iter().filter(|(n, _)| !n.starts_with("pad_")).map(|(n, o)| (n.as_str(), *o as usize)).collect();
    assert_eq!(wgsl, rust, "{name}: WGSL offsets vs Rust");
    assert_eq!(span as usize, rust_size, "{name}: size");
}

#[test]
fn rust_gpu_structs_match_their_wgsl_twins() {
    let contract = gpu::compose("raycast_contract.wgsl", &["GV_RECORD_VISITS"]).unwrap();
    let pass = gpu::compose("raycast.wgsl", &[]).unwrap();
    check(
        &contract,
        "GpuVolume",
        &[
            ("volume_from_world", offset_of!(GpuVolume, volume_from_world)),
            ("normal_from_local", offset_of!(GpuVolume, normal_from_local)),
            ("n", offset_of!(GpuVolume, n)),
            ("m", offset_of!(GpuVolume, m)),
            ("kind", offset_of!(GpuVolume, kind)),
            ("node_offset", offset_of!(GpuVolume, node_offset)),
            ("packing", offset_of!(GpuVolume, packing)),
            ("sigma_scale", offset_of!(GpuVolume, sigma_scale)),
            ("tf_offset", offset_of!(GpuVolume, tf_offset)),
            ("tile_offset", offset_of!(GpuVolume, tile_offset)),
            ("brick_offset", offset_of!(GpuVolume, brick_offset)),
            ("scale_free", offset_of!(GpuVolume, scale_free)),
            ("max_level", offset_of!(GpuVolume, max_level)),
            ("lod_scale", offset_of!(GpuVolume, lod_scale)),
            ("finest_inv", offset_of!(GpuVolume, finest_inv)),
            ("lit_depth", offset_of!(GpuVolume, lit_depth)),
        ],
        size_of::<GpuVolume>(),
    );
    check(
        &contract,
        "BrickPacking",
        &[
            ("per_x", offset_of!(GpuBrickPacking, per_x)),
            ("per_y", offset_of!(GpuBrickPacking, per_y)),
            ("origin_z", offset_of!(GpuBrickPacking, origin_z)),
            ("side", offset_of!(GpuBrickPacking, side)),
        ],
        size_of::<GpuBrickPacking>(),
    );
    check(
        &contract,
        "GpuRayParams",
        &[
            ("light_dir", offset_of!(GpuRayParams, light_dir)),
            ("step", offset_of!(GpuRayParams, step)),
            ("lod_bias", offset_of!(GpuRayParams, lod_bias)),
            ("opacity_threshold", offset_of!(GpuRayParams, opacity_threshold)),
            ("max_iterations", offset_of!(GpuRayParams, max_iterations)),
            ("shading", offset_of!(GpuRayParams, shading)),
            ("mip_filtering", offset_of!(GpuRayParams, mip_filtering)),
            ("volume_count", offset_of!(GpuRayParams, volume_count)),
            ("frame", offset_of!(GpuRayParams, frame)),
            ("debug", offset_of!(GpuRayParams, debug)),
            ("preintegration", offset_of!(GpuRayParams, preintegration)),
        ],
        size_of::<GpuRayParams>(),
    );
    check(
        &contract,
        "GpuContractRay",
        &[
            ("origin", offset_of!(GpuContractRay, origin)),
            ("t_start", offset_of!(GpuContractRay, t_start)),
            ("dir", offset_of!(GpuContractRay, dir)),
            ("t_end", offset_of!(GpuContractRay, t_end)),
            ("t_near", offset_of!(GpuContractRay, t_near)),
            ("slope", offset_of!(GpuContractRay, slope)),
            ("table", offset_of!(GpuContractRay, table)),
            ("volume", offset_of!(GpuContractRay, volume)),
        ],
        size_of::<GpuContractRay>(),
    );
    check(
        &contract,
        "GpuVisit",
        &[
            ("index", offset_of!(GpuVisit, index)),
            ("level", offset_of!(GpuVisit, level)),
            ("coord", offset_of!(GpuVisit, coord)),
            ("t_in", offset_of!(GpuVisit, t_in)),
            ("t_out", offset_of!(GpuVisit, t_out)),
        ],
        size_of::<GpuVisit>(),
    );
    check(
        &contract,
        "GpuContractResult",
        &[
            ("colour", offset_of!(GpuContractResult, colour)),
            ("transmittance", offset_of!(GpuContractResult, transmittance)),
            ("visited", offset_of!(GpuContractResult, visited)),
            ("fetches", offset_of!(GpuContractResult, fetches)),
            ("samples", offset_of!(GpuContractResult, samples)),
            ("cap_hits", offset_of!(GpuContractResult, cap_hits)),
            ("t_stop", offset_of!(GpuContractResult, t_stop)),
        ],
        size_of::<GpuContractResult>(),
    );
    check(
        &pass,
        "GpuViewParams",
        &[
            ("relative_from_clip", offset_of!(GpuViewParams, relative_from_clip)),
            ("clip_from_world", offset_of!(GpuViewParams, clip_from_world)),
            ("camera_position", offset_of!(GpuViewParams, camera_position)),
            ("slope", offset_of!(GpuViewParams, slope)),
            ("forward", offset_of!(GpuViewParams, forward)),
            ("near", offset_of!(GpuViewParams, near)),
            ("viewport", offset_of!(GpuViewParams, viewport)),
        ],
        size_of::<GpuViewParams>(),
    );
    use gigavoxels::reference::origin::OriginLevel;
    check(&pass, "OriginLevel", &[("offset", offset_of!(OriginLevel, offset)), ("step", offset_of!(OriginLevel, step))], size_of::<OriginLevel>());
}
