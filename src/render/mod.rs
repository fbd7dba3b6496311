//! HOW it is drawn: GPU mirror structs, shader defs, pool packing, and the Bevy ray-cast pass.

pub mod feedback;
pub mod gpu_producer;
pub mod gpu_types;
pub mod headless;
pub mod pack;
pub mod pass;
pub mod shader_defs;
