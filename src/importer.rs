//! `gigavoxels import`'s arguments and what it prints (the JSON of an [`ImportReport`],
//! with the process's peak resident memory: the import's, since the command does nothing
//! else). The store format and the writer are `crate::store`.

use std::path::PathBuf;

use crate::production::volume_file::{Endian, RawSpec, SampleType, load_nifti};
use crate::store::import::{GridSource, ImportOptions, ImportReport, ProducerSource, RawSource, Source, import};

/// Write an OME-Zarr 0.5 store (Zarr v3: sharded, zstd, crc32c; box-filtered levels; a
/// per-brick min/max summary) from a scan or from a built-in producer baked at one level.
#[derive(clap::Args, Debug)]
pub struct ImportArgs {
    /// A `.nii` / `.nii.gz` scan, an OpenVDB fog volume `.vdb`, or a headerless `.raw` /
    /// `.bin` file (with --dims and --sample; read in place, row by row).
    pub input: Option<PathBuf>,
    /// The store to write (must not exist; written as OUT.partial, renamed at the end).
    #[arg(long)]
    pub out: PathBuf,
    /// Bake the first volume of this built-in scene or scene file instead of a file.
    #[arg(long)]
    pub from_scene: Option<String>,
    /// The producer's level to bake (its lattice, `M·N^level` voxels per axis).
    #[arg(long)]
    pub level: Option<u32>,
    /// Raw files: voxels per axis, x,y,z.
    #[arg(long, value_delimiter = ',')]
    pub dims: Option<Vec<u32>>,
    /// Raw files: u8, u16, i16 or f32.
    #[arg(long)]
    pub sample: Option<String>,
    /// Raw files: little or big.
    #[arg(long, default_value = "little")]
    pub endian: String,
    /// Raw files: voxel spacing x,y,z.
    #[arg(long, value_delimiter = ',')]
    pub spacing: Option<Vec<f32>>,
    /// Brick size the store is written for (subchunk side).
    #[arg(long, default_value_t = 16)]
    pub brick: u32,
    /// Store a scalar volume as uint8 (8-bit raw files always are).
    #[arg(long)]
    pub u8: bool,
}

fn source(args: &ImportArgs) -> Result<Box<dyn Source>, String> {
    match (&args.input, &args.from_scene) {
        (Some(_), Some(_)) => Err("give either an input file or --from-scene, not both".into()),
        (None, None) => Err("nothing to import: give an input file or --from-scene NAME --level L".into()),
        (None, Some(scene)) => {
            let level = args.level.ok_or("--from-scene needs --level (the producer level to bake)")?;
            let (desc, dir) = crate::scene::load::read_scene(scene).map_err(|e| e.to_string())?;
            let v = desc.volumes.first().ok_or_else(|| format!("scene {scene} has no volume"))?;
            let (producer, _) = crate::scene::load::make_producer(&v.producer, &dir).map_err(|e| e.to_string())?;
            let info = producer.info();
            if level > info.max_level {
                return Err(format!("--level {level} is deeper than {}'s deepest level {}", producer.name(), info.max_level));
            }
            let side = info.voxels_per_axis(level);
            if side > 1 << 16 {
                return Err(format!("--level {level} is {side} voxels per axis (at most 65536)"));
            }
            Ok(Box::new(ProducerSource { producer, level }))
        }
        (Some(path), None) => {
            let name = path.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
            if name.ends_with(".nii") || name.ends_with(".nii.gz") {
                return Ok(Box::new(GridSource(load_nifti(path).map_err(|e| e.to_string())?)));
            }
            if name.ends_with(".vdb") {
                return Ok(Box::new(GridSource(crate::production::vdb::load_vdb_fog(path).map_err(|e| e.to_string())?)));
            }
            if !(name.ends_with(".raw") || name.ends_with(".bin")) {
                return Err(format!("{}: unsupported extension (expected .nii, .nii.gz, .raw, .bin or .vdb)", path.display()));
            }
            let dims = match args.dims.as_deref() {
                Some([x, y, z]) => [*x, *y, *z],
                _ => return Err(format!("{}: a raw file needs --dims X,Y,Z", path.display())),
            };
            let sample = match args.sample.as_deref() {
                Some("u8") => SampleType::U8,
                Some("u16") => SampleType::U16,
                Some("i16") => SampleType::I16,
                Some("f32") => SampleType::F32,
                Some(s) => return Err(format!("--sample {s}: expected u8, u16, i16 or f32")),
                None => return Err(format!("{}: a raw file needs --sample (u8, u16, i16 or f32)", path.display())),
            };
            let endian = match args.endian.as_str() {
                "little" => Endian::Little,
                "big" => Endian::Big,
                e => return Err(format!("--endian {e}: expected little or big")),
            };
            let spacing = match args.spacing.as_deref() {
                None => [1.0; 3],
                Some([x, y, z]) if [x, y, z].iter().all(|s| s.is_finite() && **s > 0.0) => [*x, *y, *z],
                Some(s) => return Err(format!("--spacing {s:?}: expected three positive numbers")),
            };
            Ok(Box::new(RawSource::open(path, RawSpec { dims, sample, endian, spacing })?))
        }
    }
}

/// Runs the import and prints its report as JSON.
pub fn run(args: &ImportArgs) -> Result<ImportReport, String> {
    let src = source(args)?;
    let mut report = import(src.as_ref(), &args.out, &ImportOptions { brick: args.brick, progress: true, u8: args.u8 }).map_err(|e| e.to_string())?;
    report.peak_rss_bytes = crate::bench::metrics::peak_rss_bytes();
    println!("{}", serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?);
    Ok(report)
}
