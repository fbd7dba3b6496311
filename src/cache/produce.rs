//! Making a tile: the `N^3` children of a node, produced on the calling thread (the
//! production tasks of the Bevy stages, the CPU twin's loop), or only classified where a GPU
//! twin writes the bricks. The RAM tier ([`super::ram_tier`]) keeps what this makes.

use std::sync::Arc;

use crate::production::{BrickProducer, NodeContent, Produced};
use crate::structure::addressing::child_offset;
use crate::structure::{NodeKey, Voxel};

/// A tile's children in child-index order: each one's answer and, for a brick, its voxels
/// (apron included; empty when a GPU twin writes them). Shared, so the RAM tier
/// ([`super::ram_tier`]) keeps the same allocation the insertion reads; children that are
/// one instanced brick (the Menger sponge's 20 of 27) share one voxel buffer.
pub type TileChildren = Arc<[(Produced, Arc<Vec<Voxel>>)]>;

/// The children of one node, produced (in child-index order).
#[derive(Clone, Debug)]
pub struct ProducedTile {
    /// Node index of the parent when it was requested.
    pub parent: u32,
    pub parent_key: NodeKey,
    pub children: TileChildren,
    /// Served by the RAM tier rather than made by the producer.
    pub from_ram: bool,
    /// A child could not be produced (the producer's error): the tile is not inserted and
    /// its parent keeps its coarser data.
    pub failed: Option<String>,
}

/// [`produce_children`], except that with `gpu` the bricks of a producer with a GPU twin
/// whose kernel reproduces this level are only classified, their voxels left to the GPU
/// (an empty voxel vector marks them; the upload stage sends a job instead of texels).
pub fn produce_children_on(producer: &dyn BrickProducer, parent: u32, parent_key: NodeKey, gpu: bool) -> ProducedTile {
    let info = producer.info();
    let child_level = parent_key.level + 1;
    let twin = producer.gpu_kernel().filter(|k| gpu && k.reproduces(child_level));
    let Some(kernel) = twin else { return produce_children(producer, parent, parent_key) };
    let children = (0..info.n.pow(3)).map(|c| (kernel.classify(parent_key.child(info.n, child_offset(info.n, c))), Arc::new(Vec::new()))).collect();
    ProducedTile { parent, parent_key, children, from_ram: false, failed: None }
}

/// Produces the `N^3` children of `key` on the calling thread; the first child that fails
/// fails the tile.
pub fn produce_children(producer: &dyn BrickProducer, parent: u32, parent_key: NodeKey) -> ProducedTile {
    match producer.try_produce_children(parent_key) {
        Some(Ok(all)) => {
            let children = all.into_iter().map(|(p, b)| (p, Arc::new(if p.content == NodeContent::Brick { b } else { Vec::new() }))).collect();
            return ProducedTile { parent, parent_key, children, from_ram: false, failed: None };
        }
        Some(Err(e)) => return ProducedTile { parent, parent_key, children: Arc::new([]), from_ram: false, failed: Some(e) },
        None => {}
    }
    let info = producer.info();
    let len = info.brick_len();
    let mut failed = None;
    let mut instances: Vec<(u64, Arc<Vec<Voxel>>)> = Vec::new();
    let children = (0..info.n.pow(3))
        .map_while(|c| {
            let key = parent_key.child(info.n, child_offset(info.n, c));
            let mut brick = vec![[0f32; 4]; len];
            let p = match producer.try_produce(key, &mut brick) {
                Ok(p) => p,
                Err(e) => {
                    failed = Some(e);
                    return None;
                }
            };
            if p.content != NodeContent::Brick {
                brick = Vec::new();
            } else if let Some(id) = producer.brick_instance(key) {
                if let Some((_, shared)) = instances.iter().find(|(i, _)| *i == id) {
                    return Some((p, shared.clone()));
                }
                let shared = Arc::new(brick);
                instances.push((id, shared.clone()));
                return Some((p, shared));
            }
            Some((p, Arc::new(brick)))
        })
        .collect();
    ProducedTile { parent, parent_key, children, from_ram: false, failed }
}
