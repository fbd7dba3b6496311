//! Volumes larger than RAM: OME-Zarr stores read brick by brick (paper §3: the data lives
//! in a store far larger than either memory; the ray-guided requests decide what is read).
//!
//! * [`layout`]: what a store is: the OME-Zarr 0.4 (Zarr v2) or 0.5 (Zarr v3) multiscale
//!   group, its factor-2 levels mapped onto the octree's levels, the axes, and this
//!   engine's optional per-brick min/max summary; every malformed field is an error naming
//!   the file and the field.
//! * [`remote`]: stores in an object store (`s3://bucket/key`, S3 or an S3-compatible
//!   server), through `object_store` and `zarrs_object_store`.
//! * [`source`]: where an import's voxels come from.
//! * [`volume`]: [`StoreVolume`], a [`crate::production::BrickProducer`] whose brick (with
//!   its apron) reads the chunks it overlaps through `zarrs`, with the codecs the store
//!   declares (sharding, zstd, blosc, gzip, crc32c).
//! * [`import`]: the writer behind `gigavoxels import` (`crate::importer`), which writes such a store from a raw or NIfTI scan or
//!   a built-in producer baked at one level: Zarr v3, shards of `M^3` subchunks with zstd and
//!   crc32c, box-filtered levels and the min/max summary, shard by shard with bounded memory,
//!   under a temporary name renamed at the end.
//!
//! Decoded bricks are kept by the RAM tier (`crate::cache::ram_tier`) like every other
//! producer's, so a brick the GPU evicted is not read from the store again.

pub mod import;
pub mod layout;
pub mod remote;
pub mod source;
pub mod volume;

pub use layout::{StoreError, StoreLayout};
pub use volume::StoreVolume;
