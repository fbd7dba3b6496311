//! `gigavoxels bench`: the statistics it reports, and the quick mode end to end (every
//! built-in scene and view on the GPU adapter, error budgets asserted by the command; without
//! an adapter the command fails, and so does the test).

use gigavoxels::bench::metrics::{median_p95, pareto_front};
use gigavoxels::bench::views::{FAR_OFFSET, VIEW_NAMES, views};
use gigavoxels::bench::{box_downsample, sweep::sweep};
use gigavoxels::reference::image::Image;
use gigavoxels::scene::builtin;

/// The gigavoxels executable: `$GIGAVOXELS_EXE` where set (worktrees that share one target
/// folder overwrite each other's `target/debug/gigavoxels`), else Cargo's.
fn exe() -> std::path::PathBuf {
    std::env::var_os("GIGAVOXELS_EXE").map_or_else(|| env!("CARGO_BIN_EXE_gigavoxels").into(), Into::into)
}

#[test]
fn median_and_p95_are_nearest_ranks() {
    let v: Vec<f64> = (1..=40).map(|x| x as f64).collect();
    assert_eq!(median_p95(&v), (20.0, 38.0));
    assert_eq!(median_p95(&[3.0]), (3.0, 3.0));
    assert!(median_p95(&[]).0.is_nan());
    assert_eq!(median_p95(&[f64::NAN, 2.0, 4.0]), (2.0, 4.0));
}

#[test]
fn pareto_front_keeps_only_undominated_points() {
    // (time, error)
    let pts = [(1.0, 0.5), (2.0, 0.2), (3.0, 0.3), (4.0, 0.1), (2.0, 0.2), (f64::NAN, 0.0), (0.5, 0.9)];
    assert_eq!(pareto_front(&pts), vec![0, 1, 3, 4, 6]);
}

#[test]
fn box_downsample_averages_blocks_in_linear_colour() {
    let mut fine = Image::new(4, 2);
    for (i, p) in fine.pixels.iter_mut().enumerate() {
        *p = [i as f32, 0.0, 1.0, 1.0];
    }
    let small = box_downsample(&fine, 2);
    assert_eq!((small.width, small.height), (2, 1));
    assert_eq!(small.pixels[0], [(0.0 + 1.0 + 4.0 + 5.0) / 4.0, 0.0, 1.0, 1.0]);
    assert_eq!(small.pixels[1], [(2.0 + 3.0 + 6.0 + 7.0) / 4.0, 0.0, 1.0, 1.0]);
}

#[test]
fn six_views_and_one_knob_sweeps_per_scene() {
    for name in builtin::NAMES {
        let desc = builtin::scene(name).unwrap();
        let v = views(&desc, (2, 16, 4));
        assert_eq!(v.iter().map(|v| v.name).collect::<Vec<_>>(), VIEW_NAMES);
        let far = v.iter().find(|v| v.name == "far").unwrap().apply(&desc);
        assert_eq!(far.volumes[0].translation[0], desc.volumes[0].translation[0] + FAR_OFFSET[0]);
        assert_eq!(far.camera.position[1], desc.camera.position[1] + FAR_OFFSET[1] as f64);
        let points = sweep(&desc);
        assert_eq!(points[0].knob, "baseline");
        for p in &points[1..] {
            // One knob at a time: exactly one of settings, feedback or volumes differs.
            let changed = [p.desc.settings != desc.settings, p.feedback != points[0].feedback, p.desc.volumes != desc.volumes];
            assert_eq!(changed.iter().filter(|&&c| c).count(), 1, "{name}: {} = {}", p.knob, p.value);
        }
        let has = |k: &str| points.iter().any(|p| p.knob == k);
        assert!(has("lod_bias") && has("step") && has("opacity_threshold") && has("mip_filtering") && has("feedback") && has("M"), "{name}");
        let scalar = desc.volumes.iter().any(|v| matches!(v.producer, gigavoxels::scene::ProducerDesc::File(_)));
        assert_eq!(has("preintegration"), scalar, "{name}: pre-integration is swept for the scalar scans only");
    }
}

/// `gigavoxels bench-mesh-sdf` (the grid-build timing that was an ignored test in
/// tests/mesh_sdf.rs) times both built-in meshes and reports a complete grid of each.
#[test]
fn mesh_sdf_bench_times_both_meshes() {
    use gigavoxels::bench::mesh_sdf::{markdown, measure};
    let rows = measure(8, 1).expect("the built-in meshes load");
    // The meshes' documented triangle counts (tests/mesh_sdf.rs).
    assert_eq!(rows.iter().map(|r| (r.mesh.as_str(), r.triangles)).collect::<Vec<_>>(), [("bunny.obj", 3674), ("teapot.obj", 992)]);
    for r in &rows {
        assert!(r.res == 8 && r.threads >= 1, "{r:?}");
        assert!(r.values_per_second().is_finite() && r.values_per_second() > 0.0, "{r:?}");
    }
    let table = markdown(&rows, 1);
    assert_eq!(table.lines().filter(|l| l.starts_with("| bunny.obj |") || l.starts_with("| teapot.obj |")).count(), 2, "{table}");
}

/// The per-scene memory column reads the process's resident set: touching 64 MiB raises it by
/// about that much, and the peak follows.
#[test]
fn resident_set_follows_touched_memory() {
    use gigavoxels::bench::metrics::{peak_rss_bytes, reset_peak_rss, rss_bytes};
    let before = rss_bytes().expect("/proc/self/statm is readable");
    assert!(reset_peak_rss(), "/proc/self/clear_refs accepts 5 (peak reset)");
    let mut block = vec![0u8; 64 << 20];
    for i in (0..block.len()).step_by(4096) {
        block[i] = 1;
    }
    let after = rss_bytes().unwrap();
    let peak = peak_rss_bytes().expect("VmHWM is readable");
    assert!(after >= before + (60 << 20), "RSS {before} → {after} after touching 64 MiB");
    assert!(peak >= after, "peak {peak} below the current RSS {after}");
    std::hint::black_box(&block);
}

/// `check_budgets`: a view passes only when converged, within its scene's area FLIP budget,
/// above its matched PSNR floor and within the twin margin of the CPU twin's picture; each
/// failure is named.
#[test]
fn quick_budgets_gate_area_flip_matched_psnr_and_the_twin() {
    use gigavoxels::bench::metrics::ImageError;
    use gigavoxels::bench::{Row, SceneResult, TWIN_MARGIN, check_budgets, matched_floor};
    for name in gigavoxels::bench::SCENES {
        assert!(matched_floor(name) > 10.0, "{name}");
    }
    let row = |renderer: &str, flip: f64, psnr: f64| Row {
        scene: "sphere".into(),
        renderer: renderer.into(),
        view: "overview".into(),
        knob: "baseline".into(),
        converged: true,
        error: ImageError { flip_mean: flip, ..ImageError::default() },
        matched: ImageError { psnr, ..ImageError::default() },
        twin_flip: (renderer == "cpu").then_some(0.5 * TWIN_MARGIN),
        ..Row::default()
    };
    let result = |gv: Row| vec![SceneResult { scene: "sphere".into(), rows: vec![gv, row("cpu", 0.0, 0.0)], ..SceneResult::default() }];
    let floor = matched_floor("sphere");
    assert!(check_budgets(&result(row("gigavoxels", 0.1, floor + 1.0))).is_empty());
    let fails = |gv: Row, what: &str| {
        let f = check_budgets(&result(gv));
        assert!(f.len() == 1 && f[0].0.contains(what), "expected one failure about {what}: {f:?}");
    };
    // Issue 14: at most 0.15 against the area reference, at every view of every scene.
    assert!(check_budgets(&result(row("gigavoxels", 0.15, floor + 1.0))).is_empty());
    fails(row("gigavoxels", 0.1501, floor + 1.0), "area reference");
    fails(row("gigavoxels", 0.1, floor - 0.1), "matched reference");
    fails(row("gigavoxels", 0.1, f64::NAN), "matched reference");
    fails(Row { converged: false, ..row("gigavoxels", 0.1, floor + 1.0) }, "did not converge");
}

/// The README's bench in CI mode: exits 0 (every view converged within its FLIP budget
/// against the oracle) and writes the CSV, the Markdown naming the adapter, and a plot per scene.
#[test]
fn quick_bench_holds_its_error_budgets_and_writes_every_output() {
    let out = std::env::temp_dir().join(format!("gigavoxels-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let status = std::process::Command::new(exe())
        .args(["bench", "--quick", "--out"])
        .arg(&out)
        // A fresh reference cache: a test must not read pictures an older build cached.
        .env("GIGAVOXELS_REFERENCE_CACHE", out.join("references"))
        .status()
        .expect("gigavoxels runs");
    assert!(status.success(), "gigavoxels bench --quick failed (see its output above)");
    let csv = std::fs::read_to_string(out.join("bench.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    for column in ["psnr_db", "flip_mean", "matched_psnr_db", "matched_flip_mean", "twin_flip_mean", "samples_per_ray", "node_fetches_per_ray"] {
        assert!(header.contains(&column), "bench.csv has no {column} column");
    }
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    // The CPU twin's per-ray counters fill every gigavoxels and CPU row (a view without a
    // sample would not be a bench view).
    let samples = header.iter().position(|c| *c == "samples_per_ray").unwrap();
    for r in rows.iter().filter(|r| r.contains(",gigavoxels,") || r.contains(",cpu,")) {
        let v: f64 = csv_fields(r).get(samples).and_then(|x| x.parse().ok()).unwrap_or_else(|| panic!("no samples per ray in {r}"));
        assert!(v > 0.0, "0 samples per ray in {r}");
    }
    for name in gigavoxels::bench::SCENES {
        for view in VIEW_NAMES {
            for renderer in ["gigavoxels", "cpu"] {
                assert!(rows.iter().any(|r| r.starts_with(&format!("{name},{renderer},{view},"))), "no {renderer} row for {name}/{view}");
            }
        }
        assert!(rows.iter().any(|r| r.starts_with(&format!("{name},dense,overview,"))), "no dense row for {name}");
        assert!(out.join("plots").join(format!("{name}.png")).is_file(), "no plot for {name}");
    }
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    // Every scene's memory row reports the process's resident set before → after (peak).
    for name in gigavoxels::bench::SCENES {
        let row = md.lines().find(|l| l.starts_with(&format!("| {name} |")) && l.contains(" → ")).unwrap_or_else(|| panic!("no RSS cell for {name}"));
        assert!(row.trim_end().ends_with("iB) |"), "{name}: the RSS cell has no peak: {row}");
    }
    let adapter = gigavoxels::render::device::find_adapter().unwrap();
    assert!(md.contains(&adapter), "bench.md names the adapter");
    let _ = std::fs::remove_dir_all(&out);
}

/// `--isolate-scenes` (each scene in a child process, for drivers whose memory grows per
/// frame) still writes the same outputs, the child's resident set included.
#[test]
fn isolated_scenes_write_the_same_outputs() {
    let out = std::env::temp_dir().join(format!("gigavoxels-bench-isolated-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let status = std::process::Command::new(exe())
        .args(["bench", "--quick", "--isolate-scenes", "--scenes", "slab", "--out"])
        .arg(&out)
        .env("GIGAVOXELS_REFERENCE_CACHE", out.join("references"))
        .status()
        .expect("gigavoxels runs");
    assert!(status.success(), "gigavoxels bench --quick --isolate-scenes failed (see its output above)");
    let csv = std::fs::read_to_string(out.join("bench.csv")).unwrap();
    for view in VIEW_NAMES {
        assert!(csv.lines().any(|r| r.starts_with(&format!("slab,gigavoxels,{view},"))), "no gigavoxels row for slab/{view}");
    }
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    assert!(md.lines().any(|l| l.starts_with("| slab |") && l.contains(" → ") && l.trim_end().ends_with("iB) |")), "no RSS cell for slab");
    assert!(!out.join("slab.ron").exists(), "the child's results file is removed");
    let _ = std::fs::remove_dir_all(&out);
}

/// The fields of one CSV line (double-quoted fields may hold commas; `""` is a quote).
fn csv_fields(line: &str) -> Vec<String> {
    let (mut out, mut field, mut quoted, mut chars) = (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut field)),
            c => field.push(c),
        }
    }
    out.push(field);
    out
}
