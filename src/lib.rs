//! # gigavoxels
//!
//! GigaVoxels (Crassin, Neyret, Lefebvre, Eisemann, I3D 2009): sparse voxel N^3-trees of
//! M^3 bricks, ray-cast in one pass with kd-restart descent and mip-filtered cone tracing,
//! and ray-guided streaming that keeps on the GPU only what the rays ask for.
//!
//! Reading order: [`structure`] is the data, [`production`] fills it, [`reference`] draws
//! it on the CPU (the twin that defines "correct"), [`scene`] describes what to draw;
//! [`store`] reads and writes the OME-Zarr stores that hold volumes larger than memory.
//! [`materials`] makes hypertexture materials hot-reloading Bevy assets; [`example`] is the
//! runner of the `examples/` (windowed, or headless with `--frames N --screenshot out.png`).

pub mod bench;
pub mod cache;
pub mod components;
pub mod example;
pub mod headless;
pub mod importer;
pub mod materials;
pub mod plugin;
pub mod production;
pub mod reference;
pub mod render;
pub mod scene;
pub mod soak;
pub mod store;
pub mod streaming;
pub mod structure;
pub mod view;
