//! HOW it is drawn: GPU mirror structs, shader defs, pool packing, and the Bevy ray-cast pass.

pub mod device;
pub mod feedback;
pub mod gpu_producer;
pub mod gpu_types;
pub mod pack;
pub mod pass;
pub mod shader_defs;
