//! Where an import's voxels come from ([`Source`]): a scan in memory, a raw file read in
//! place row by row, or a producer's lattice at one level, brick by brick on every core.
//! Each answers a region `lo..hi` (x, y, z) as `channels()` floats per voxel, x fastest.

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;

use crate::production::volume_file::{Endian, RawSpec, SampleType, ScalarGrid};
use crate::production::{BrickProducer, NodeContent};
use crate::structure::addressing::NodeKey;
use crate::structure::{APRON, VoxelKind};

/// Where the voxels come from: a region `lo..hi` (x, y, z) as `channels()` floats per
/// voxel, x fastest.
pub trait Source {
    fn dims(&self) -> [u64; 3];
    fn channels(&self) -> usize;
    fn read(&self, lo: [u64; 3], hi: [u64; 3]) -> Result<Vec<f32>, String>;
    /// The data is 8-bit (`v / 255`): stored as `uint8`, exactly.
    fn eight_bit(&self) -> bool {
        false
    }
    fn spacing(&self) -> [f32; 3] {
        [1.0; 3]
    }
    /// `(kind, sigma_scale, surface_steps)` of the volume.
    fn kind(&self) -> (VoxelKind, f32, bool) {
        (VoxelKind::Scalar, 1.0, false)
    }
    /// Bytes the source itself holds while reading a region of `side^3` voxels (beyond the
    /// region it returns).
    fn buffer_bytes(&self, _side: u64) -> u64 {
        0
    }
}

/// A scan already in memory (a NIfTI file, which is compressed as a whole).
pub struct GridSource(pub ScalarGrid);

impl Source for GridSource {
    fn dims(&self) -> [u64; 3] {
        self.0.dims.map(|d| d as u64)
    }
    fn channels(&self) -> usize {
        1
    }
    fn read(&self, lo: [u64; 3], hi: [u64; 3]) -> Result<Vec<f32>, String> {
        let d = self.dims();
        let mut out = Vec::with_capacity(((hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2])) as usize);
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                let row = (d[0] * (y + d[1] * z)) as usize;
                out.extend_from_slice(&self.0.data[row + lo[0] as usize..row + hi[0] as usize]);
            }
        }
        Ok(out)
    }
    fn spacing(&self) -> [f32; 3] {
        self.0.spacing
    }
}

/// A headerless raw file read in place, row by row; samples other than `u8` are mapped
/// `min..max → 0..1` as the in-memory loader does, with the range found in a first pass.
pub struct RawSource {
    path: PathBuf,
    file: File,
    spec: RawSpec,
    range: (f64, f64),
}

impl RawSource {
    pub fn open(path: &Path, spec: RawSpec) -> Result<Self, String> {
        let file = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let count: u64 = spec.dims.iter().map(|&d| d as u64).product();
        if spec.dims.contains(&0) {
            return Err(format!("{}: dims {:?} have a zero extent", path.display(), spec.dims));
        }
        let expected = count * spec.sample.size();
        let actual = file.metadata().map_err(|e| format!("{}: {e}", path.display()))?.len();
        if actual != expected {
            return Err(format!("{}: expected {expected} bytes of samples for {:?} {:?}, the file has {actual}", path.display(), spec.dims, spec.sample));
        }
        let mut src = RawSource { path: path.to_path_buf(), file, spec, range: (0.0, 255.0) };
        if spec.sample != SampleType::U8 {
            // First pass, in 16 MiB blocks: the range the samples are normalised by.
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            let block = (16u64 << 20) / spec.sample.size() * spec.sample.size();
            let mut buf = vec![0u8; block as usize];
            let mut at = 0;
            while at < expected {
                let n = block.min(expected - at) as usize;
                src.file.read_exact_at(&mut buf[..n], at).map_err(|e| format!("{}: {e}", path.display()))?;
                for (i, v) in src.decode(&buf[..n]).into_iter().enumerate() {
                    if !v.is_finite() {
                        return Err(format!("{}: sample {} is not finite", path.display(), at / spec.sample.size() + i as u64));
                    }
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
                at += n as u64;
            }
            src.range = (lo, hi);
        }
        Ok(src)
    }

    fn decode(&self, bytes: &[u8]) -> Vec<f64> {
        let big = self.spec.endian == Endian::Big;
        let two = |c: &[u8]| if big { [c[0], c[1]] } else { [c[1], c[0]] };
        match self.spec.sample {
            SampleType::U8 => bytes.iter().map(|&v| v as f64).collect(),
            SampleType::U16 => bytes.chunks_exact(2).map(|c| u16::from_be_bytes(two(c)) as f64).collect(),
            SampleType::I16 => bytes.chunks_exact(2).map(|c| i16::from_be_bytes(two(c)) as f64).collect(),
            SampleType::F32 => bytes
                .chunks_exact(4)
                .map(|c| {
                    let b = [c[0], c[1], c[2], c[3]];
                    (if big { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) }) as f64
                })
                .collect(),
        }
    }
}

impl Source for RawSource {
    fn dims(&self) -> [u64; 3] {
        self.spec.dims.map(|d| d as u64)
    }
    fn channels(&self) -> usize {
        1
    }
    fn read(&self, lo: [u64; 3], hi: [u64; 3]) -> Result<Vec<f32>, String> {
        let d = self.dims();
        let s = self.spec.sample.size();
        let mut row = vec![0u8; ((hi[0] - lo[0]) * s) as usize];
        let mut out = Vec::with_capacity(((hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2])) as usize);
        let (rlo, span) = (self.range.0, self.range.1 - self.range.0);
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                let at = (lo[0] + d[0] * (y + d[1] * z)) * s;
                self.file.read_exact_at(&mut row, at).map_err(|e| format!("{}: reading at byte {at}: {e}", self.path.display()))?;
                match self.spec.sample {
                    SampleType::U8 => out.extend(row.iter().map(|&v| v as f32 / 255.0)),
                    _ => out.extend(self.decode(&row).into_iter().map(|x| if span > 0.0 { ((x - rlo) / span) as f32 } else { 0.0 })),
                }
            }
        }
        Ok(out)
    }
    fn eight_bit(&self) -> bool {
        self.spec.sample == SampleType::U8
    }
    fn spacing(&self) -> [f32; 3] {
        self.spec.spacing
    }
}

/// A producer's lattice at one level (`M·N^level` voxels per axis), brick by brick.
pub struct ProducerSource {
    pub producer: Arc<dyn BrickProducer>,
    pub level: u32,
}

impl Source for ProducerSource {
    fn dims(&self) -> [u64; 3] {
        [self.producer.info().voxels_per_axis(self.level); 3]
    }
    fn channels(&self) -> usize {
        if self.producer.info().kind == VoxelKind::Material { 4 } else { 1 }
    }
    fn read(&self, lo: [u64; 3], hi: [u64; 3]) -> Result<Vec<f32>, String> {
        let info = self.producer.info();
        let (m, side, c) = (info.m as u64, info.brick_side() as u64, self.channels());
        let n = [0, 1, 2].map(|a| hi[a] - lo[a]);
        let mut out = vec![0f32; (n[0] * n[1] * n[2]) as usize * c];
        let (b0, b1) = (lo.map(|v| v / m), hi.map(|v| v.div_ceil(m)));
        // The region's bricks, produced on every core.
        let keys: Vec<NodeKey> = (b0[2]..b1[2])
            .flat_map(|bz| (b0[1]..b1[1]).flat_map(move |by| (b0[0]..b1[0]).map(move |bx| NodeKey { level: self.level, coord: [bx, by, bz] })))
            .collect();
        let bricks: Vec<(NodeKey, crate::production::Produced, Vec<[f32; 4]>)> = keys
            .par_iter()
            .map(|&key| {
                let mut brick = vec![[0f32; 4]; info.brick_len()];
                self.producer.try_produce(key, &mut brick).map(|p| (key, p, brick))
            })
            .collect::<Result<_, _>>()?;
        for (key, p, brick) in &bricks {
            let value = |v: [u64; 3]| -> [f32; 4] {
                match p.content {
                    NodeContent::Empty => [0.0; 4],
                    NodeContent::Constant(c) => c,
                    NodeContent::Brick => brick[((v[0] + APRON as u64) + side * ((v[1] + APRON as u64) + side * (v[2] + APRON as u64))) as usize],
                }
            };
            let base = key.coord.map(|b| b * m);
            for z in base[2].max(lo[2])..(base[2] + m).min(hi[2]) {
                for y in base[1].max(lo[1])..(base[1] + m).min(hi[1]) {
                    for x in base[0].max(lo[0])..(base[0] + m).min(hi[0]) {
                        let v = value([x - base[0], y - base[1], z - base[2]]);
                        let o = ((x - lo[0]) + n[0] * ((y - lo[1]) + n[1] * (z - lo[2]))) as usize * c;
                        if c == 4 {
                            out[o..o + 4].copy_from_slice(&v);
                        } else {
                            out[o] = v[0];
                        }
                    }
                }
            }
        }
        Ok(out)
    }
    fn kind(&self) -> (VoxelKind, f32, bool) {
        let i = self.producer.info();
        (i.kind, i.sigma_scale, i.surface_steps)
    }
    fn buffer_bytes(&self, side: u64) -> u64 {
        let i = self.producer.info();
        (side / i.m as u64 + 1).pow(3) * i.brick_len() as u64 * 16
    }
}
