//! CPU twins of the GPU kernels (the f32 mirror that defines "correct") and the f64 oracle.
//!
//! * [`raycast`]: `raycast_volume`, the traversal and integration of one volume (§5.1–5.2).
//! * [`render`]: the frame loop over pixels and volumes, on all cores, with its stats.
//! * [`oracle`]: brute-force f64 ground truth straight from the producers.
//! * [`origin`]: camera-relative coordinates, the ray origin at every level (deep zoom).
//! * [`transfer`]: transfer functions and their pre-integration table (§5.2, [EKE01]).
//! * [`camera`], [`settings`], [`shading`], [`instance`], [`image`]: the pieces they share.

pub mod camera;
pub mod debug_view;
pub mod image;
pub mod instance;
pub mod lattice;
pub mod oracle;
pub mod origin;
pub mod preload;
pub mod raycast;
pub mod render;
pub mod settings;
pub mod shading;
pub mod transfer;
