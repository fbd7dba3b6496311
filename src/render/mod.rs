//! HOW it is drawn: the render world. The CPU side of what the GPU reads and writes (the
//! `Gpu*` mirror structs, shader defs, pool packing, the compaction kernels' twins and the
//! feedback decoding), the GPU producers, and the Bevy ray-cast pass, one file per phase
//! ([`pass`]). Below it sit the data, the producers, the CPU twin, the cache and the public
//! ECS types; above it the Bevy glue that feeds it (`crate::streaming`, `crate::plugin`).

pub mod device;
pub mod feedback;
pub mod gpu_producer;
pub mod gpu_types;
pub mod pack;
pub mod pass;
pub mod shader_defs;
