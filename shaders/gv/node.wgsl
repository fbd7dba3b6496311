// Mirrors src/structure/node.rs: the 64-bit node of paper Fig. 5 as vec2<u32>.
// Constants arrive as shader defs from Rust (src/render/shader_defs.rs); keep in sync there only.
#define_import_path gv::node

const NODE_POINTER_MASK: u32 = #{NODE_POINTER_MASK}u;
const NODE_TERMINAL_BIT: u32 = #{NODE_TERMINAL_BIT}u;
const NODE_CONSTANT_BIT: u32 = #{NODE_CONSTANT_BIT}u;
// node.rs BLUR_RIM, BLUR_ALL: constants of empty material nodes their parent's brick blurs into.
const BLUR_RIM: u32 = #{BLUR_RIM}u;
const BLUR_ALL: u32 = #{BLUR_ALL}u;

const VOXEL_KIND_MATERIAL: u32 = 0u;
const VOXEL_KIND_SCALAR: u32 = 1u;

fn node_child_tile(node: vec2<u32>) -> u32 {
    return node.x & NODE_POINTER_MASK;
}

fn node_is_terminal(node: vec2<u32>) -> bool {
    return (node.x & NODE_TERMINAL_BIT) != 0u;
}

fn node_is_constant(node: vec2<u32>) -> bool {
    return (node.x & NODE_CONSTANT_BIT) != 0u;
}

// Brick pointer: slot + 1, 0 = no resident brick (meaningless for constant nodes).
fn node_brick_pointer(node: vec2<u32>) -> u32 {
    return node.y & NODE_POINTER_MASK;
}

// Twin of voxel::decode_constant.
fn decode_constant(rgba8: u32, kind: u32, sigma_scale: f32) -> vec4<f32> {
    let c = unpack4x8unorm(rgba8);
    if kind == VOXEL_KIND_MATERIAL {
        let sigma = c.w * sigma_scale;
        return vec4<f32>(c.xyz * sigma, sigma);
    }
    return vec4<f32>(c.x, 0.0, 0.0, 0.0);
}
