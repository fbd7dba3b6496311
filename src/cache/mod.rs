//! Ray-guided streaming (paper §3, §5.3, §6): the node and brick pools as LRU caches over
//! fixed slots, the CPU mirror of the resident tree, and the CPU twin of the streaming loop.
//!
//! * [`lod_control`]: fault F4, the LOD coarsened until the working set fits the pools.
//! * [`lru`]: an O(1) LRU of slots with frame stamps.
//! * [`node_list`]: the twin of the rays' node lists (node-list feedback).
//! * [`ram_tier`]: the system-memory tier of decoded tiles between the producers and the
//!   GPU pools, with a byte budget.
//! * [`produce`]: a tile's children, made by the producer.
//! * [`retry`]: tiles whose production failed, tried again with backoff, then given up.
//! * [`volume_cache`]: one volume's resident tree, requests, insertion and eviction.
//! * [`stream`]: the frame loop on the CPU and the exact mode; the Bevy stages
//!   (`crate::streaming`) run the same steps on the GPU's feedback.

pub mod lod_control;
pub mod lru;
pub mod node_list;
pub mod produce;
pub mod ram_tier;
pub mod retry;
pub mod stream;
pub mod volume_cache;

pub use lod_control::LodControl;
pub use lru::Lru;
pub use ram_tier::{RamTier, RamTierStats, produce_tile};
pub use stream::{FeedbackMode, LIST_LEN, LIST_WINDOWS, NODE_LIST_WINDOW, RequestView, StreamFrame, StreamedVolume, StreamingConfig, VolumeFeedback};
pub use volume_cache::{Insert, ProducedTile, TileChildren, VolumeCache, produce_children, produce_children_on};
