//! Loading scanned volumes (the explicit data of paper §7, Example 1) into a [`ScalarGrid`].
//!
//! Two sources: NIfTI-1 files (`.nii`, `.nii.gz`, either byte order, read with the `nifti`
//! crate) and headerless raw files (`.raw`, `.bin`) described by a [`RawSpec`]. Samples are
//! stored x fastest (NIfTI's own order) and normalised to `[0,1]`:
//!
//! * `u8`: `s = v / 255` exactly (computed as `v as f32 / 255.0`), so every value — and every
//!   constant region the producer finds — is exactly representable in a node's RGBA8
//!   constant (paper §4.1) and survives the round trip `round(s·255) = v`.
//! * `u16`, `i16`, `f32`: the data's own `min..max` is mapped linearly onto `0..1` (in f64);
//!   data with `min == max` normalises to all zeros (nothing to tell apart).
//!
//! NIfTI `scl_slope`/`scl_inter` are ignored: they are an affine map of the stored values,
//! which `min..max` normalisation absorbs, and `u8` keeps its exact `v/255` rule. Spacing is
//! `|pixdim[1..=3]|` (a zero or non-finite entry reads as 1). Everything a user can get wrong
//! is a [`VolumeError`] that names the file; nothing here panics on user data, and no header
//! value sizes an allocation on its own: a NIfTI header is checked against the bytes the file
//! actually holds (decompressed, for `.nii.gz`, no further than the header asks) — dims,
//! `bitpix` against the datatype, every extension's size — before the `nifti` crate, which
//! reserves what the header declares, reads it; raw dims are checked before the file is read.

use std::io::ErrorKind;
use std::path::{Path, PathBuf};

/// Most voxels per axis a loader accepts.
pub const MAX_DIM: u32 = 8192;

/// A dense scalar volume, x fastest, values in `[0,1]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarGrid {
    pub dims: [u32; 3],
    /// Physical size of one voxel per axis (millimetres for NIfTI scans).
    pub spacing: [f32; 3],
    pub data: Vec<f32>,
}

impl ScalarGrid {
    /// Sample `(x, y, z)` (panics when out of range, like slice indexing).
    pub fn get(&self, x: u32, y: u32, z: u32) -> f32 {
        let [dx, dy, _] = self.dims.map(|d| d as usize);
        self.data[x as usize + dx * (y as usize + dy * z as usize)]
    }
}

/// Sample type of a raw file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleType {
    U8,
    U16,
    I16,
    F32,
}

impl SampleType {
    /// Bytes per sample.
    pub fn size(self) -> u64 {
        match self {
            SampleType::U8 => 1,
            SampleType::U16 | SampleType::I16 => 2,
            SampleType::F32 => 4,
        }
    }
}

/// Byte order of a raw file's samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Endian {
    Little,
    Big,
}

/// What a headerless raw file holds.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RawSpec {
    pub dims: [u32; 3],
    pub sample: SampleType,
    pub endian: Endian,
    pub spacing: [f32; 3],
}

/// Why a volume could not be loaded or set up. File errors always name the file.
#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    #[error("dense baseline: {0}")]
    Dense(#[from] super::dense::DenseError),
    #[error("{}: file not found", .path.display())]
    Missing { path: PathBuf },
    #[error("{}: unsupported extension (expected .nii, .nii.gz, .raw, .bin or .vdb)", .path.display())]
    UnsupportedExtension { path: PathBuf },
    #[error("{}: a raw volume needs a raw spec (dims, sample type, endianness, spacing)", .path.display())]
    MissingRawSpec { path: PathBuf },
    #[error("{}: unsupported NIfTI datatype {datatype} (supported: uint8, uint16, int16, float32)", .path.display())]
    UnsupportedDatatype { path: PathBuf, datatype: String },
    #[error("{}: bad dimensions: {reason}", .path.display())]
    BadDimensions { path: PathBuf, reason: String },
    #[error("{}: expected {expected} bytes of samples, the file has {actual}", .path.display())]
    SizeMismatch { path: PathBuf, expected: u64, actual: u64 },
    #[error("{}: sample {index} is not finite ({value})", .path.display())]
    NonFinite { path: PathBuf, index: usize, value: f32 },
    #[error("{}: not a readable NIfTI-1 file: {message}", .path.display())]
    Nifti { path: PathBuf, message: String },
    #[error("{}: {source}", .path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("bad explicit-volume parameters: {0}")]
    BadParameters(String),
    #[error("hypertexture: {0}")]
    Hypertexture(String),
    #[error("noise detail: {0}")]
    Detail(String),
    #[error("bad producer parameters: {0}")]
    Parameters(String),
    #[error("{0}")]
    Store(String),
    #[error("{}: OpenVDB: {message}", .path.display())]
    Vdb { path: PathBuf, message: String },
}

fn io_error(path: &Path, e: std::io::Error) -> VolumeError {
    match e.kind() {
        ErrorKind::NotFound => VolumeError::Missing { path: path.to_path_buf() },
        _ => VolumeError::Io { path: path.to_path_buf(), source: e },
    }
}

/// Checks dims: each in `1..=MAX_DIM`.
fn check_dims(path: &Path, dims: &[u64]) -> Result<[u32; 3], VolumeError> {
    let bad = |reason: String| VolumeError::BadDimensions { path: path.to_path_buf(), reason };
    if dims.len() != 3 {
        return Err(bad(format!("{} axes of more than one voxel, a volume needs 3", dims.len())));
    }
    for (a, &d) in dims.iter().enumerate() {
        if d == 0 || d > MAX_DIM as u64 {
            return Err(bad(format!("axis {a} has {d} voxels (supported: 1..={MAX_DIM})")));
        }
    }
    Ok([dims[0] as u32, dims[1] as u32, dims[2] as u32])
}

fn spacing_from(p: [f32; 3]) -> [f32; 3] {
    p.map(|s| if s.is_finite() && s != 0.0 { s.abs() } else { 1.0 })
}

/// `u8`: exactly `v / 255`.
fn normalise_u8(v: &[u8]) -> Vec<f32> {
    v.iter().map(|&v| v as f32 / 255.0).collect()
}

/// `min..max` → `0..1` in f64; constant data → zeros.
fn normalise_range(v: impl Iterator<Item = f64> + Clone) -> Vec<f32> {
    let (lo, hi) = v.clone().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let span = hi - lo;
    v.map(|x| if span > 0.0 { ((x - lo) / span) as f32 } else { 0.0 }).collect()
}

fn check_finite(path: &Path, v: &[f32]) -> Result<(), VolumeError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(VolumeError::NonFinite { path: path.to_path_buf(), index, value: v[index] }),
        None => Ok(()),
    }
}

/// Loads a NIfTI-1 volume (`.nii` or `.nii.gz`, either byte order).
pub fn load_nifti(path: &Path) -> Result<ScalarGrid, VolumeError> {
    std::fs::metadata(path).map_err(|e| io_error(path, e))?;
    // The nifti crate is third-party code reading user data: a panic in it becomes an error.
    let guarded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| load_nifti_inner(path)));
    guarded.unwrap_or_else(|_| Err(VolumeError::Nifti { path: path.to_path_buf(), message: "the NIfTI reader failed".into() }))
}

/// Bytes of a NIfTI-1 header (348) and its extender (4): where the extensions start, and
/// the samples when there are none.
const NIFTI_PREAMBLE: u64 = 352;

fn load_nifti_inner(path: &Path) -> Result<ScalarGrid, VolumeError> {
    use nifti::{InMemNiftiObject, NiftiHeader, NiftiObject, NiftiType, NiftiVolume};
    use std::io::{BufReader, Read};
    let corrupt = |message: String| VolumeError::Nifti { path: path.to_path_buf(), message };
    let read_err = |e: std::io::Error| match e.kind() {
        ErrorKind::UnexpectedEof | ErrorKind::InvalidInput | ErrorKind::InvalidData => corrupt(format!("truncated or corrupt data ({e})")),
        _ => io_error(path, e),
    };
    let nerr = |e: nifti::NiftiError| match e {
        nifti::NiftiError::Io(e) => read_err(e),
        nifti::NiftiError::IncompatibleLength(got, want) => corrupt(format!("truncated: {got} of {want} bytes of samples")),
        e => corrupt(e.to_string()),
    };
    // One pass over the (decompressed) stream: the header first, then only as many bytes as
    // the header says the file holds, so no header value sizes an allocation on its own.
    let file = std::fs::File::open(path).map_err(|e| io_error(path, e))?;
    let file_len = file.metadata().map_err(|e| io_error(path, e))?.len();
    let gz = path.file_name().is_some_and(|n| n.to_string_lossy().to_lowercase().ends_with(".gz"));
    let mut stream: Box<dyn Read> = if gz { Box::new(flate2::read::GzDecoder::new(BufReader::new(file))) } else { Box::new(BufReader::new(file)) };
    let mut bytes = Vec::new();
    stream.by_ref().take(348).read_to_end(&mut bytes).map_err(read_err)?;
    let header = NiftiHeader::from_reader(&bytes[..]).map_err(nerr)?;
    let nd = header.dim[0] as usize;
    if !(1..=7).contains(&nd) {
        return Err(VolumeError::BadDimensions { path: path.to_path_buf(), reason: format!("dim[0] = {nd}") });
    }
    let axes = &header.dim[1..=nd];
    if nd < 3 || axes[3..].iter().any(|&d| d != 1) {
        let reason = format!("a {nd}-D volume of {axes:?} voxels, expected 3-D");
        return Err(VolumeError::BadDimensions { path: path.to_path_buf(), reason });
    }
    let dims = check_dims(path, &axes[..3].iter().map(|&d| d as u64).collect::<Vec<_>>())?;
    let datatype = header.data_type().map_err(nerr)?;
    let unsupported = || VolumeError::UnsupportedDatatype { path: path.to_path_buf(), datatype: format!("{datatype:?}") };
    let sample_size = match datatype {
        NiftiType::Uint8 => 1,
        NiftiType::Uint16 | NiftiType::Int16 => 2,
        NiftiType::Float32 => 4,
        _ => return Err(unsupported()),
    };
    // The reader sizes the samples by bitpix, we by the datatype: they must agree.
    if header.bitpix as i64 != 8 * sample_size as i64 {
        return Err(corrupt(format!("bitpix = {} does not match datatype {datatype:?} ({} bits)", header.bitpix, 8 * sample_size)));
    }
    // At most 8192³ voxels of 4 bytes: no overflow in u64.
    let expected = dims.iter().map(|&d| d as u64).product::<u64>() * sample_size;
    let what = if gz { "decompressed file" } else { "file" };
    let truncated =
        |start: u64, end: u64| corrupt(format!("truncated: the header asks for {expected} bytes of samples from byte {start}, the {what} ends at byte {end}"));
    if !gz && file_len < NIFTI_PREAMBLE + expected {
        return Err(truncated(NIFTI_PREAMBLE, file_len));
    }
    // Extensions fill the bytes between the preamble and vox_offset (computed as the reader does).
    let ext_space = (header.vox_offset as u64).saturating_sub(NIFTI_PREAMBLE);
    let cap = (NIFTI_PREAMBLE + expected).saturating_add(ext_space);
    stream.take(cap - bytes.len() as u64).read_to_end(&mut bytes).map_err(read_err)?;
    let start = nifti_sample_start(path, &header, &bytes, ext_space)?;
    if (bytes.len() as u64) < start + expected {
        return Err(truncated(start, bytes.len() as u64));
    }
    let volume = InMemNiftiObject::from_reader(&bytes[..]).map_err(nerr)?.into_volume();
    drop(bytes);
    if volume.data_type() != datatype {
        return Err(unsupported());
    }
    let spacing = spacing_from([header.pixdim[1], header.pixdim[2], header.pixdim[3]]);
    let data = match datatype {
        NiftiType::Uint8 => normalise_u8(&volume.into_nifti_typed_data::<u8>().map_err(nerr)?),
        NiftiType::Uint16 => {
            let v = volume.into_nifti_typed_data::<u16>().map_err(nerr)?;
            normalise_range(v.iter().map(|&x| x as f64))
        }
        NiftiType::Int16 => {
            let v = volume.into_nifti_typed_data::<i16>().map_err(nerr)?;
            normalise_range(v.iter().map(|&x| x as f64))
        }
        _ => {
            let v = volume.into_nifti_typed_data::<f32>().map_err(nerr)?;
            check_finite(path, &v)?;
            normalise_range(v.iter().map(|&x| x as f64))
        }
    };
    let expected = dims.iter().map(|&d| d as u64).product::<u64>();
    if data.len() as u64 != expected {
        return Err(VolumeError::SizeMismatch { path: path.to_path_buf(), expected, actual: data.len() as u64 });
    }
    Ok(ScalarGrid { dims, spacing, data })
}

/// Where the samples start in `bytes` (header, extender, extensions, samples), walking the
/// extensions exactly as the `nifti` reader does — only when the extender's first byte is set,
/// while their total is below `ext_space` — and checking each: a size of at least 8 (its own
/// size and code fields) that ends inside the data and before vox_offset. The reader reserves
/// each extension's size before reading it, so an unchecked size is an allocation of up to 2 GiB.
fn nifti_sample_start(path: &Path, header: &nifti::NiftiHeader, bytes: &[u8], ext_space: u64) -> Result<u64, VolumeError> {
    let mut start = NIFTI_PREAMBLE;
    if bytes.get(348).is_none_or(|&flag| flag == 0) {
        return Ok(start);
    }
    while start - NIFTI_PREAMBLE < ext_space {
        let at = start as usize;
        let Some(&[a, b, c, d]) = bytes.get(at..at + 4) else {
            let message = format!("truncated: extension at byte {start} runs past the end of the data ({} bytes)", bytes.len());
            return Err(VolumeError::Nifti { path: path.to_path_buf(), message });
        };
        let esize = match header.endianness {
            nifti::Endianness::Little => i32::from_le_bytes([a, b, c, d]),
            nifti::Endianness::Big => i32::from_be_bytes([a, b, c, d]),
        };
        let end = start as i64 + esize as i64;
        if esize < 8 || end > bytes.len() as i64 || end as u64 > NIFTI_PREAMBLE.saturating_add(ext_space) {
            let message = format!(
                "extension at byte {start} has size {esize} (needs at least 8, and to end inside the data and before vox_offset {})",
                header.vox_offset
            );
            return Err(VolumeError::Nifti { path: path.to_path_buf(), message });
        }
        start = end as u64;
    }
    Ok(start)
}

/// Loads a headerless raw volume described by `spec`. The file's size must be exactly
/// `dims.x · dims.y · dims.z · sample size` bytes.
pub fn load_raw(path: &Path, spec: &RawSpec) -> Result<ScalarGrid, VolumeError> {
    let dims = check_dims(path, &spec.dims.map(|d| d as u64))?;
    let count = dims.iter().map(|&d| d as u64).product::<u64>();
    let expected = count * spec.sample.size();
    let actual = std::fs::metadata(path).map_err(|e| io_error(path, e))?.len();
    if actual != expected {
        return Err(VolumeError::SizeMismatch { path: path.to_path_buf(), expected, actual });
    }
    let bytes = std::fs::read(path).map_err(|e| io_error(path, e))?;
    if bytes.len() as u64 != expected {
        return Err(VolumeError::SizeMismatch { path: path.to_path_buf(), expected, actual: bytes.len() as u64 });
    }
    let big = spec.endian == Endian::Big;
    let two = |c: &[u8]| if big { [c[0], c[1]] } else { [c[1], c[0]] };
    let data = match spec.sample {
        SampleType::U8 => normalise_u8(&bytes),
        SampleType::U16 => normalise_range(bytes.chunks_exact(2).map(|c| u16::from_be_bytes(two(c)) as f64)),
        SampleType::I16 => normalise_range(bytes.chunks_exact(2).map(|c| i16::from_be_bytes(two(c)) as f64)),
        SampleType::F32 => {
            let v: Vec<f32> = bytes
                .chunks_exact(4)
                .map(|c| {
                    let b = [c[0], c[1], c[2], c[3]];
                    if big { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) }
                })
                .collect();
            check_finite(path, &v)?;
            normalise_range(v.iter().map(|&x| x as f64))
        }
    };
    Ok(ScalarGrid { dims, spacing: spacing_from(spec.spacing), data })
}

/// Loads a volume by extension: `.nii` / `.nii.gz` (NIfTI-1), `.raw` / `.bin` (needs `raw`),
/// `.vdb` (an OpenVDB fog volume).
pub fn load_volume(path: &Path, raw: Option<&RawSpec>) -> Result<ScalarGrid, VolumeError> {
    let name = path.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
    if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        load_nifti(path)
    } else if name.ends_with(".raw") || name.ends_with(".bin") {
        match raw {
            Some(spec) => load_raw(path, spec),
            None => Err(VolumeError::MissingRawSpec { path: path.to_path_buf() }),
        }
    } else if name.ends_with(".vdb") {
        super::vdb::load_vdb_fog(path)
    } else {
        Err(VolumeError::UnsupportedExtension { path: path.to_path_buf() })
    }
}
