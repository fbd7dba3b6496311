//! Packs volumes' CPU trees into the GPU pools: one node buffer, one 3D brick atlas
//! (Rgba16Float) and one transfer-function table for every volume of a scene.
//!
//! Each volume keeps its own node pointers (tile indices relative to its `node_offset`) and
//! its own brick packing: slots of `(M+2)^3` texels laid `per_x × per_y` per layer, layers
//! stacked along z from `origin_z`, so volumes with different M share one atlas without
//! padding every slot to the largest M. The atlas is sized roughly cubic and checked against
//! the adapter's 3D-texture limit.

use bevy::math::{Mat3, Mat4};

use super::gpu_types::{GpuBrickPacking, GpuVolume};
use crate::reference::instance::VolumeInstance;
use crate::structure::VoxelKind;
use crate::structure::f16::{F16_MAX, f32_to_f16_bits};

/// Why a scene does not fit the GPU pools.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PackError {
    #[error("the brick atlas needs {needed} texels along z, over the adapter's 3D texture limit of {limit}")]
    AtlasTooDeep { needed: u32, limit: u32 },
    #[error("volume {volume}: voxel value {value} exceeds the f16 range of the brick pool (±65504): lower sigma")]
    F16Overflow { volume: usize, value: f32 },
    #[error("the node pool needs {needed} bytes, over the adapter's storage-binding limit of {limit}")]
    NodePoolTooLarge { needed: u64, limit: u64 },
    #[error("{count} volumes in one scene; at most {max} are supported")]
    TooManyVolumes { count: usize, max: u32 },
}

/// The GPU pools of a scene, ready to upload.
#[derive(Clone, Debug, Default)]
pub struct PackedScene {
    pub nodes: Vec<[u32; 2]>,
    pub volumes: Vec<GpuVolume>,
    pub atlas_size: [u32; 3],
    /// RGBA f16 bits, x fastest, `atlas_size` texels.
    pub atlas: Vec<[u16; 4]>,
    /// Transfer-function texels (at least one, so the binding is never empty).
    pub tf_table: Vec<[f32; 4]>,
}

/// The adapter limits the pools must fit.
#[derive(Clone, Copy, Debug)]
pub struct PoolLimits {
    /// `max_texture_dimension_3d` (lavapipe: 4096).
    pub max_3d: u32,
    /// `max_storage_buffer_binding_size` (lavapipe: 128 MiB).
    pub max_storage_binding: u64,
}

/// What the pool layout needs of one volume: its description and its pool sizes.
#[derive(Clone, Copy)]
pub struct LayoutVolume<'a> {
    pub info: crate::production::VolumeInfo,
    /// Node tiles (the whole fixed pool when streaming).
    pub tiles: u32,
    /// Brick slots (the whole fixed pool when streaming).
    pub slots: u32,
    pub transfer: Option<&'a crate::reference::transfer::PreIntegratedTable>,
}

/// Where every volume's nodes, tiles and bricks sit in the shared pools.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoolLayout {
    /// The volume table, transforms not yet set ([`set_transform`]).
    pub volumes: Vec<GpuVolume>,
    pub atlas_size: [u32; 3],
    /// Nodes, node tiles and brick slots of all volumes.
    pub nodes: u32,
    pub tiles: u32,
    pub slots: u32,
    /// Transfer-function texels (at least one, so the binding is never empty).
    pub tf_table: Vec<[f32; 4]>,
}

impl PoolLayout {
    /// GPU bytes of the pools: the Rgba16Float atlas and the node buffer.
    pub fn gpu_bytes(&self) -> u64 {
        self.atlas_size.iter().map(|&d| d as u64).product::<u64>() * 8 + self.nodes as u64 * 8
    }
}

/// Lays out `volumes` in one node buffer, one atlas and one transfer table within the
/// adapter's `limits`: per volume, `node_offset` / `tile_offset` / `brick_offset` and the
/// brick packing.
pub fn layout_volumes(volumes: &[LayoutVolume], limits: PoolLimits) -> Result<PoolLayout, PackError> {
    let max_3d = limits.max_3d;
    let node_bytes: u64 = volumes.iter().map(|v| v.tiles as u64 * v.info.n.pow(3) as u64 * 8).sum();
    if node_bytes > limits.max_storage_binding {
        return Err(PackError::NodePoolTooLarge { needed: node_bytes, limit: limits.max_storage_binding });
    }
    let max = super::shader_defs::MAX_VIEW_VOLUMES;
    if volumes.len() > max as usize {
        return Err(PackError::TooManyVolumes { count: volumes.len(), max });
    }
    // A roughly cubic atlas: side ≈ cbrt(total texels), at least the largest slot.
    let total: f64 = volumes.iter().map(|v| v.slots as f64 * (v.info.brick_side() as f64).powi(3)).sum();
    let largest = volumes.iter().map(|v| v.info.brick_side()).max().unwrap_or(1);
    let width = ((total.cbrt().ceil() as u32).max(largest) * 5 / 4).next_multiple_of(16).min(max_3d).max(largest);
    let mut layout = PoolLayout { tf_table: vec![[0.0; 4]], ..Default::default() };
    let mut origin_z = 0u32;
    for v in volumes {
        let side = v.info.brick_side();
        let per = (width / side).max(1);
        let packing = GpuBrickPacking { per_x: per, per_y: per, origin_z, side };
        origin_z += v.slots.div_ceil(per * per) * side;
        let tf_offset = match (v.transfer, v.info.kind) {
            (Some(t), VoxelKind::Scalar) => {
                let offset = layout.tf_table.len() as u32;
                layout.tf_table.extend_from_slice(t.texels());
                offset
            }
            _ => 0,
        };
        layout.volumes.push(GpuVolume {
            volume_from_world: [[0.0; 4]; 4],
            normal_from_local: [[0.0; 4]; 3],
            n: v.info.n,
            m: v.info.m,
            kind: match v.info.kind {
                VoxelKind::Material => 0,
                VoxelKind::Scalar => 1,
            },
            node_offset: layout.nodes,
            packing,
            sigma_scale: v.info.sigma_scale,
            tf_offset,
            tile_offset: layout.tiles,
            brick_offset: layout.slots,
            scale_free: v.info.scale_free as u32,
            max_level: v.info.max_level,
            lod_scale: 1.0,
            finest_inv: crate::reference::shading::finest_inv(&v.info),
            lit_depth: crate::reference::shading::lit_depth(&v.info),
            ..GpuVolume::default()
        });
        layout.nodes += v.tiles * v.info.n.pow(3);
        layout.tiles += v.tiles;
        layout.slots += v.slots;
    }
    let depth = origin_z.max(1);
    if depth > max_3d {
        return Err(PackError::AtlasTooDeep { needed: depth, limit: max_3d });
    }
    layout.atlas_size = [width, width, depth];
    Ok(layout)
}

/// A brick slot as `Rgba16Float` texels (x fastest), checked against the f16 range.
pub fn brick_texels(voxels: &[crate::structure::Voxel], volume: usize) -> Result<Vec<[u16; 4]>, PackError> {
    voxels
        .iter()
        .map(|v| match v.iter().find(|c| !(c.abs() <= F16_MAX)) {
            Some(bad) => Err(PackError::F16Overflow { volume, value: *bad }),
            None => Ok(v.map(f32_to_f16_bits)),
        })
        .collect()
}

/// Packs `volumes` into one set of pools sized within the adapter's `limits`.
pub fn pack_scene(volumes: &[VolumeInstance], limits: PoolLimits) -> Result<PackedScene, PackError> {
    let layout_in: Vec<LayoutVolume> = volumes
        .iter()
        .map(|v| LayoutVolume { info: v.tree.info, tiles: v.tree.nodes.tiles(), slots: v.tree.bricks.slots(), transfer: v.transfer.as_ref().map(|t| &t.1) })
        .collect();
    let layout = layout_volumes(&layout_in, limits)?;
    let [width, height, depth] = layout.atlas_size;
    let mut packed = PackedScene { atlas_size: layout.atlas_size, tf_table: layout.tf_table.clone(), ..Default::default() };
    packed.atlas = vec![[0u16; 4]; width as usize * height as usize * depth as usize];
    for (i, (v, gpu)) in volumes.iter().zip(&layout.volumes).enumerate() {
        let tree = &v.tree;
        packed.nodes.extend(tree.nodes.nodes().iter().map(|n| [n.child, n.data]));
        let side = tree.bricks.side() as usize;
        for slot in 0..tree.bricks.slots() {
            let texels = brick_texels(tree.bricks.slot(slot), i)?;
            let o = gpu.packing.slot_origin(slot).map(|c| c as usize);
            for z in 0..side {
                for y in 0..side {
                    let row = (o[0]) + width as usize * ((o[1] + y) + height as usize * (o[2] + z));
                    packed.atlas[row..row + side].copy_from_slice(&texels[side * (y + side * z)..side * (y + side * z) + side]);
                }
            }
        }
        let mut gpu = *gpu;
        set_transform(&mut gpu, v.world_from_volume);
        gpu.lod_scale = v.lod_scale;
        packed.volumes.push(gpu);
    }
    Ok(packed)
}

/// Writes a volume's current frame (`volume_from_world`, normal matrix) into its GPU entry;
/// the only part of the volume table that changes while the trees stay.
pub fn set_transform(gpu: &mut GpuVolume, world_from_volume: bevy::math::Affine3A) {
    gpu.volume_from_world = Mat4::from(world_from_volume.inverse()).to_cols_array_2d();
    gpu.normal_from_local = mat3_padded(Mat3::from(world_from_volume.matrix3).inverse().transpose());
}

fn mat3_padded(m: Mat3) -> [[f32; 4]; 3] {
    let c = m.to_cols_array_2d();
    [[c[0][0], c[0][1], c[0][2], 0.0], [c[1][0], c[1][1], c[1][2], 0.0], [c[2][0], c[2][1], c[2][2], 0.0]]
}
