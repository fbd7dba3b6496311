//! Constants defined once in Rust and pushed to WGSL as shader defs (naga_oil `#{NAME}`).
//! Float constants travel as their bit patterns (`bitcast<f32>(#{NAME_BITS}u)`), so the
//! GPU uses exactly the CPU's value.

use crate::cache::{LIST_LEN, LIST_WINDOWS};
use crate::reference::origin::{DELTA_LIMIT, DESCENT_DELTA, ORIGIN_LEVELS};
use crate::reference::raycast::{GRADIENT_BLEND, MAX_BRICK_STEPS, MAX_DESCENT, MIN_DIR, ON_PLANE_ULPS};
use crate::structure::APRON;
use crate::structure::brick_pool::FETCH_MARGIN;
use crate::structure::node::{BLUR_ALL, BLUR_RIM, NODE_CONSTANT_BIT, NODE_POINTER_MASK, NODE_TERMINAL_BIT};

/// Visits recorded per ray by the contract kernel.
pub const CONTRACT_MAX_VISITS: u32 = 256;
/// Workgroup size of the contract kernel.
pub const CONTRACT_WORKGROUP: u32 = 64;
/// Most volumes one view composites.
pub const MAX_VIEW_VOLUMES: u32 = 8;

/// Threads of the compaction workgroup (`shaders/compact.wgsl`).
pub const COMPACT_WORKGROUP: u32 = 256;
/// u32 words before the entries of the compact feedback list.
pub const COMPACT_HEADER: u32 = 8;

/// `(name, value)` of every unsigned shader def the WGSL libraries use.
pub fn shader_defs() -> Vec<(&'static str, u32)> {
    vec![
        ("NODE_POINTER_MASK", NODE_POINTER_MASK),
        ("NODE_TERMINAL_BIT", NODE_TERMINAL_BIT),
        ("NODE_CONSTANT_BIT", NODE_CONSTANT_BIT),
        ("BLUR_RIM", BLUR_RIM),
        ("BLUR_ALL", BLUR_ALL),
        ("APRON", APRON),
        ("FETCH_MARGIN_BITS", FETCH_MARGIN.to_bits()),
        ("MIN_DIR_BITS", MIN_DIR.to_bits()),
        ("GRADIENT_BLEND_BITS", GRADIENT_BLEND.to_bits()),
        ("GV_ORIGIN_LEVELS", ORIGIN_LEVELS as u32),
        ("GV_DELTA_LIMIT", DELTA_LIMIT as u32),
        ("GV_DESCENT_DELTA", DESCENT_DELTA as u32),
        ("ON_PLANE_ULPS", ON_PLANE_ULPS as u32),
        ("GV_MAX_DESCENT", MAX_DESCENT),
        ("GV_MAX_BRICK_STEPS", MAX_BRICK_STEPS),
        ("GV_MAX_VISITS", CONTRACT_MAX_VISITS),
        ("GV_CONTRACT_WORKGROUP", CONTRACT_WORKGROUP),
        ("GV_MAX_VIEW_VOLUMES", MAX_VIEW_VOLUMES),
        ("GV_COMPACT_WORKGROUP", COMPACT_WORKGROUP),
        ("GV_COMPACT_HEADER", COMPACT_HEADER),
        ("GV_LIST_LEN", LIST_LEN),
        ("GV_LIST_WINDOWS", LIST_WINDOWS),
    ]
}
