//! `#[repr(C)]` twins of the WGSL structs in `shaders/gv/bindings.wgsl` and the entry
//! shaders. `tests/wgsl.rs` checks every field offset against naga's layout of the WGSL.
//!
//! ```text
//!  GpuVolume (192 B, storage)                       GpuRayParams (64 B, uniform)
//!    0  volume_from_world   mat4x4<f32>               0 light_dir vec3  12 step
//!   64  normal_from_local   mat3x3<f32> (3×vec4)     16 lod_bias 20 opacity_threshold
//!  112  n m kind node_offset                          24 max_iterations 28 shading
//!  128  packing {per_x per_y origin_z side}           32 mip_filtering 36 volume_count
//!  144  sigma_scale tf_offset tile_offset brick_offset              40 frame debug 48 preintegration
//!  160  scale_free max_level lod_scale finest_inv
//!  176  lit_depth (pad ×3)
//! ```

use bytemuck::{Pod, Zeroable};

/// One volume's frame and pool addressing.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuVolume {
    /// Column-major `volume_from_world` (world → local unit cube).
    pub volume_from_world: [[f32; 4]; 4],
    /// Inverse transpose of `world_from_volume`'s linear part, columns padded to vec4.
    pub normal_from_local: [[f32; 4]; 3],
    pub n: u32,
    pub m: u32,
    /// 0 = material, 1 = scalar.
    pub kind: u32,
    /// First node of this volume in the shared node buffer.
    pub node_offset: u32,
    pub packing: GpuBrickPacking,
    pub sigma_scale: f32,
    /// First texel of this volume's transfer-function table (scalar volumes).
    pub tf_offset: u32,
    /// First node tile of this volume in the feedback's tile stamps.
    pub tile_offset: u32,
    /// First brick slot of this volume in the feedback's brick stamps.
    pub brick_offset: u32,
    /// 1: σ per unit of node size ([`crate::production::VolumeInfo::scale_free`]).
    pub scale_free: u32,
    /// The tree's deepest level ([`crate::production::VolumeInfo::max_level`]): no descent
    /// goes below it, whatever a (corrupt) node says (testing.md F8).
    pub max_level: u32,
    /// Multiplies the cone slope of this volume's rays ([`crate::reference::instance::VolumeInstance::lod_scale`]).
    pub lod_scale: f32,
    /// `N^-max_level`, 0 when scale-free: the surface weight's finest voxel
    /// ([`crate::reference::shading::finest_inv`]).
    pub finest_inv: f32,
    /// `σ_m·ℓ` of a binary volume's finest voxel, 0 otherwise: the unresolved faces' layer
    /// ([`crate::reference::shading::lit_depth`]).
    pub lit_depth: f32,
    pub pad_a: u32,
    pub pad_b: u32,
    pub pad_c: u32,
}

/// Where a volume's brick slots sit in the atlas (`shaders/gv/brick.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct GpuBrickPacking {
    pub per_x: u32,
    pub per_y: u32,
    pub origin_z: u32,
    pub side: u32,
}

impl GpuBrickPacking {
    /// Texel origin of `slot`, the twin of `slot_origin` in WGSL.
    pub fn slot_origin(&self, slot: u32) -> [u32; 3] {
        let layer = self.per_x * self.per_y;
        [self.side * (slot % self.per_x), self.side * ((slot / self.per_x) % self.per_y), self.origin_z + self.side * (slot / layer)]
    }
}

/// Per-frame settings of the traversal.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuRayParams {
    pub light_dir: [f32; 3],
    pub step: f32,
    pub lod_bias: f32,
    pub opacity_threshold: f32,
    pub max_iterations: u32,
    pub shading: u32,
    pub mip_filtering: u32,
    pub volume_count: u32,
    /// Streaming frame number stamped by the feedback (0 without streaming).
    pub frame: u32,
    /// Debug view ([`crate::reference::debug_view::DebugView::code`]; 0 = colour).
    pub debug: u32,
    /// Scalar volumes: 1 = pre-integrated segments, 0 = one classified point sample per step.
    pub preintegration: u32,
    pub pad_a: u32,
    pub pad_b: u32,
    pub pad_c: u32,
}

impl GpuRayParams {
    /// The traversal settings of a voxel camera drawing `volume_count` volumes.
    pub fn new(camera: &crate::components::VoxelCamera, volume_count: u32) -> Self {
        GpuRayParams {
            light_dir: camera.light_dir.to_array(),
            step: camera.step,
            lod_bias: camera.lod_bias,
            opacity_threshold: camera.opacity_threshold,
            max_iterations: camera.max_iterations,
            shading: camera.shading as u32,
            mip_filtering: camera.mip_filtering as u32,
            volume_count,
            frame: 0,
            debug: camera.debug.code(),
            preintegration: camera.preintegration as u32,
            pad_a: 0,
            pad_b: 0,
            pad_c: 0,
        }
    }
}

/// A ray of the contract-test kernel, in one volume's local space (`LocalRay` + volume).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuContractRay {
    pub origin: [f32; 3],
    pub t_start: f32,
    pub dir: [f32; 3],
    pub t_end: f32,
    pub t_near: f32,
    pub slope: f32,
    /// First entry of the ray's origin table (group 0, binding 6).
    pub table: u32,
    pub volume: u32,
}

/// One integrated node, written by the contract kernel.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuVisit {
    pub index: u32,
    pub level: u32,
    pub _pad0: [u32; 2],
    pub coord: [u32; 3],
    pub t_in: f32,
    pub t_out: f32,
    pub _pad1: [u32; 3],
}

/// Per-view data of the ray-cast pass (`shaders/raycast.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuViewParams {
    /// Column-major `relative_from_clip`: `world_from_clip` without the camera's translation
    /// (positions relative to the eye), so unprojected directions do not cancel the
    /// camera's coordinates far from the origin.
    pub relative_from_clip: [[f32; 4]; 4],
    /// Column-major `clip_from_world`, to write depth.
    pub clip_from_world: [[f32; 4]; 4],
    pub camera_position: [f32; 3],
    /// Cone spread per unit distance: `2·tan(fov/2) / height`.
    pub slope: f32,
    pub forward: [f32; 3],
    pub near: f32,
    pub viewport: [f32; 4],
}

/// What the contract kernel returns per ray.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuContractResult {
    pub colour: [f32; 3],
    pub transmittance: f32,
    /// Nodes integrated (`RayStats::nodes` on the CPU).
    pub visited: u32,
    pub fetches: u32,
    pub samples: u32,
    pub cap_hits: u32,
    pub t_stop: f32,
    pub _pad: [u32; 3],
}
