//! NRRD volumes (teem.sourceforge.net/nrrd/format.html): `type: float`, `dimension: 4`,
//! `sizes: 4 N N N` (channel fastest, then x, y, z), `encoding: raw`, `endian: little`, with
//! `space directions` and `space origin` placing the voxel centres in the cube [-1, 1]^3.
//!
//! Density volumes hold H, O, S, neutral; emission volumes r, g, b, alpha. A key/value line
//! `nebula volume:=density` (or `emission`) says which, so that one is not mistaken for the other.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;

use crate::error::{Error, Result};
use crate::grid::{Density, Emission, MIN_SIZE, Volume, volume_bytes};
use crate::io::AtomicFile;
use crate::sys::progress::{Progress, Stage};

/// What a volume file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VolumeKind {
    /// Gas densities: H, O, S, neutral.
    Density,
    /// Baked emission: r, g, b, alpha.
    Emission,
}

impl VolumeKind {
    fn name(self) -> &'static str {
        match self {
            VolumeKind::Density => "density",
            VolumeKind::Emission => "emission",
        }
    }

    fn with_article(self) -> &'static str {
        match self {
            VolumeKind::Density => "a density",
            VolumeKind::Emission => "an emission",
        }
    }

    fn labels(self) -> &'static str {
        match self {
            VolumeKind::Density => "\"H O S neutral\"",
            VolumeKind::Emission => "\"r g b alpha\"",
        }
    }

    fn axis_kind(self) -> &'static str {
        match self {
            VolumeKind::Density => "4-vector",
            VolumeKind::Emission => "RGBA-color",
        }
    }
}

/// The longest header accepted; anything longer is not a volume of ours.
const MAX_HEADER_BYTES: usize = 64 * 1024;

/// Writes the header and raw little-endian data of `volume`.
pub fn write(
    out: &mut impl Write,
    volume: &Volume,
    kind: VolumeKind,
    progress: &dyn Progress,
) -> std::io::Result<()> {
    let n = volume.size();
    let channels = Channels { kind: kind.axis_kind(), labels: kind.labels() };
    write_header(out, n, kind.name(), Some(channels))?;
    let mut bytes = Vec::with_capacity(n * n * 16);
    progress.start(Stage::Write, n as u64);
    for slice in volume.voxels().chunks(n * n) {
        put_slice(out, &mut bytes, slice)?;
        progress.advance(1);
    }
    progress.finish();
    Ok(())
}

/// One slice of voxels as raw little-endian data, through the reusable buffer `bytes`.
fn put_slice(out: &mut impl Write, bytes: &mut Vec<u8>, slice: &[[f32; 4]]) -> std::io::Result<()> {
    bytes.clear();
    bytes.extend(slice.iter().flatten().flat_map(|v| v.to_le_bytes()));
    out.write_all(bytes)
}

/// [`write`] for a volume of side `n` held nowhere whole: `make(z, slice, scratch)` fills slice z
/// (n^2 voxels). Slices are made a few at a time in parallel, one scratch `S` per thread, and
/// written in order, so the memory held is a few slices, whatever the volume's size.
pub fn write_slices<S: Default + Send>(
    out: &mut impl Write,
    n: usize,
    kind: VolumeKind,
    make: impl Fn(usize, &mut [[f32; 4]], &mut S) + Sync,
    progress: &dyn Progress,
) -> std::io::Result<()> {
    use rayon::prelude::*;
    let channels = Channels { kind: kind.axis_kind(), labels: kind.labels() };
    write_header(out, n, kind.name(), Some(channels))?;
    let batch = 2 * rayon::current_num_threads();
    let mut slices = vec![vec![[0.0f32; 4]; n * n]; batch.min(n)];
    let mut bytes = Vec::with_capacity(n * n * 16);
    progress.start(Stage::Write, n as u64);
    for first in (0..n).step_by(batch) {
        let here = &mut slices[..batch.min(n - first)];
        here.par_iter_mut().enumerate().for_each_init(S::default, |scratch, (k, slice)| {
            make(first + k, slice, scratch);
        });
        for slice in here.iter() {
            put_slice(out, &mut bytes, slice)?;
            progress.advance(1);
        }
    }
    progress.finish();
    Ok(())
}

/// The channel axis of a four-channel volume: its kind and labels.
struct Channels {
    kind: &'static str,
    labels: &'static str,
}

/// The header of a cube of `n` voxels a side, with a channel axis first where given, placed so
/// that the voxel centres lie at -1 + (i + 1/2) 2/N, and `nebula volume:=NAME`.
fn write_header(
    out: &mut impl Write,
    n: usize,
    name: &str,
    channels: Option<Channels>,
) -> std::io::Result<()> {
    let spacing = 2.0 / n as f64;
    // The first voxel's centre, -1 + 1/N, in the same precision as the spacing.
    let origin = -1.0 + 1.0 / n as f64;
    let (dimension, sizes, none, centers, kinds, labels) = match &channels {
        Some(c) => {
            (4, format!("4 {n} {n} {n}"), "none ", "??? ", format!("{} ", c.kind), format!("{} ", c.labels))
        }
        None => (3, format!("{n} {n} {n}"), "", "", String::new(), String::new()),
    };
    write!(
        out,
        "NRRD0004\n\
         # Written by nebula {version}\n\
         content: nebula {name}\n\
         type: float\n\
         dimension: {dimension}\n\
         sizes: {sizes}\n\
         space dimension: 3\n\
         space directions: {none}({spacing},0,0) (0,{spacing},0) (0,0,{spacing})\n\
         space origin: ({origin},{origin},{origin})\n\
         centers: {centers}cell cell cell\n\
         kinds: {kinds}domain domain domain\n\
         labels: {labels}\"x\" \"y\" \"z\"\n\
         endian: little\n\
         encoding: raw\n\
         nebula volume:={name}\n\n",
        version = env!("CARGO_PKG_VERSION"),
    )
}

/// Writes one `f32` per voxel (`values`, in storage order, for a cube of `size` voxels a side) as
/// a three-dimensional NRRD placed as the four-channel volumes are, with `nebula volume:=NAME`.
pub fn write_scalar(
    out: &mut impl Write,
    size: usize,
    values: &[f32],
    name: &str,
    progress: &dyn Progress,
) -> std::io::Result<()> {
    let n = size;
    assert_eq!(values.len(), n * n * n, "one value a voxel");
    write_header(out, n, name, None)?;
    let mut bytes = Vec::with_capacity(n * n * 4);
    progress.start(Stage::Write, n as u64);
    for slice in values.chunks(n * n) {
        bytes.clear();
        bytes.extend(slice.iter().flat_map(|v| v.to_le_bytes()));
        out.write_all(&bytes)?;
        progress.advance(1);
    }
    progress.finish();
    Ok(())
}

/// Writes a density volume to `path` atomically.
pub fn save_density(path: impl AsRef<Path>, density: &Density) -> Result<()> {
    super::write_file(AtomicFile::create(path)?, write, &density.0, VolumeKind::Density, &crate::Silent)
}

/// Writes an emission volume to `path` atomically.
pub fn save_emission(path: impl AsRef<Path>, emission: &Emission) -> Result<()> {
    super::write_file(AtomicFile::create(path)?, write, &emission.0, VolumeKind::Emission, &crate::Silent)
}

/// What the header of a volume file says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// Voxels per side.
    pub size: usize,
    /// What the file says it holds, when it says.
    pub kind: Option<VolumeKind>,
    big_endian: bool,
    /// Bytes of header before the data.
    data_offset: u64,
}

impl Header {
    /// Bytes the volume takes in memory (and in the file's data).
    pub fn volume_bytes(&self) -> u64 {
        volume_bytes(self.size).unwrap_or(u64::MAX)
    }
}

/// Reads and checks the header of the NRRD file at `path`, and that the file holds exactly the
/// data it announces, without reading that data.
pub fn read_header(path: impl AsRef<Path>) -> Result<Header> {
    open(path.as_ref()).map(|(_, header)| header)
}

/// Opens a volume file, positioned at its data, with its header checked against the file's length.
fn open(path: &Path) -> Result<(BufReader<File>, Header)> {
    let file = crate::io::open_input(path)?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut reader = BufReader::with_capacity(1 << 20, file);
    let header = parse_header(&mut reader, path)?;
    let expected = header.volume_bytes();
    let found = file_len.saturating_sub(header.data_offset);
    if found != expected {
        let what = if found < expected { "truncated" } else { "too long" };
        return Err(Error::format(
            path,
            format!(
                "{what}: sizes 4 {n} {n} {n} need {expected} bytes of float data, found {found}",
                n = header.size
            ),
        ));
    }
    Ok((reader, header))
}

fn parse_header(reader: &mut impl BufRead, path: &Path) -> Result<Header> {
    let bad = |reason: String| Error::format(path, reason);
    let mut consumed = 0usize;
    let mut line = Vec::new();
    let mut next_line = |line: &mut Vec<u8>| -> Result<bool> {
        line.clear();
        let read = reader
            .by_ref()
            .take((MAX_HEADER_BYTES - consumed.min(MAX_HEADER_BYTES)) as u64)
            .read_until(b'\n', line)
            .map_err(|e| Error::io(path, e))?;
        consumed += read;
        if line.last() != Some(&b'\n') && consumed >= MAX_HEADER_BYTES {
            return Err(Error::format(
                path,
                format!(
                    "the header runs past {} KiB; expected a NRRD header of short text lines",
                    MAX_HEADER_BYTES / 1024
                ),
            ));
        }
        if read == 0 || line.last() != Some(&b'\n') {
            return Ok(false);
        }
        line.pop();
        if line.last() == Some(&b'\r') {
            line.pop();
        }
        Ok(true)
    };

    if !next_line(&mut line)?
        || !line.starts_with(b"NRRD000")
        || line.len() != 8
        || !(b'1'..=b'5').contains(&line[7])
    {
        return Err(bad("not a NRRD file: expected the magic line NRRD0001 to NRRD0005".into()));
    }

    let mut fields = std::collections::BTreeMap::new();
    let mut kind = None;
    loop {
        if !next_line(&mut line)? {
            return Err(bad(
                "the file ends inside the NRRD header; expected a blank line before the data".into()
            ));
        }
        if line.is_empty() {
            break;
        }
        let text = std::str::from_utf8(&line)
            .map_err(|_| bad("malformed NRRD header: a line is not text".into()))?;
        if text.starts_with('#') {
            continue;
        }
        if let Some((key, value)) = text.split_once(":=") {
            if key == "nebula volume" {
                if kind.is_some() {
                    return Err(bad("the key 'nebula volume' appears twice; expected it once".into()));
                }
                kind = Some(match value {
                    "density" => VolumeKind::Density,
                    "emission" => VolumeKind::Emission,
                    other => {
                        return Err(bad(format!(
                            "unknown nebula volume '{other}'; expected density or emission"
                        )));
                    }
                });
            }
            continue;
        }
        let Some((field, value)) = text.split_once(": ") else {
            let shown: String = text.chars().take(60).collect::<String>().escape_debug().to_string();
            let more = if text.chars().count() > 60 { "..." } else { "" };
            return Err(bad(format!("malformed NRRD header line '{shown}{more}': expected 'field: value'")));
        };
        let field = field.to_ascii_lowercase();
        if fields.insert(field.clone(), value.trim().to_string()).is_some() {
            return Err(bad(format!("the field '{field}' appears twice; expected each field once")));
        }
    }

    let field = |name: &str| -> Result<&str> {
        fields.get(name).map(String::as_str).ok_or_else(|| bad(format!("NRRD header has no '{name}' field")))
    };
    match field("type")? {
        "float" => {}
        other => {
            return Err(bad(format!("unsupported NRRD type '{other}'; expected float")));
        }
    }
    if field("dimension")? != "4" {
        return Err(bad(format!(
            "unsupported dimension {}; expected 4 (channel, x, y, z)",
            field("dimension")?
        )));
    }
    let sizes: Vec<usize> = field("sizes")?
        .split_whitespace()
        .map(|s| {
            s.parse().map_err(|_| {
                bad(format!("malformed sizes '{}': expected integers", field("sizes").unwrap_or("")))
            })
        })
        .collect::<Result<_>>()?;
    let size = match sizes[..] {
        [4, x, y, z] if x == y && y == z && x >= MIN_SIZE => x,
        _ => {
            return Err(bad(format!(
                "unsupported sizes '{}': expected 4 N N N with N >= {MIN_SIZE} (four channels on a cube)",
                field("sizes")?
            )));
        }
    };
    if volume_bytes(size).is_none() {
        return Err(bad(format!("sizes '4 {size} {size} {size}' are too large for any memory")));
    }
    match field("encoding")? {
        "raw" => {}
        other => return Err(bad(format!("unsupported encoding '{other}'; expected raw"))),
    }
    let big_endian = match field("endian")? {
        "little" => false,
        "big" => true,
        other => {
            return Err(bad(format!("unknown endian '{other}'; expected little or big")));
        }
    };
    for detached in ["data file", "datafile"] {
        if fields.contains_key(detached) {
            return Err(bad(
                "detached data ('data file') is not supported; expected the data in the same file".into(),
            ));
        }
    }
    if let Some(directions) = fields.get("space directions") {
        check_vectors(directions, 4, true)
            .map_err(|why| bad(format!("malformed space directions '{}': {why}", shorten(directions))))?;
    }
    if let Some(origin) = fields.get("space origin") {
        check_vectors(origin, 1, false)
            .map_err(|why| bad(format!("malformed space origin '{}': {why}", shorten(origin))))?;
    }
    for skip in ["line skip", "lineskip", "byte skip", "byteskip"] {
        if fields.get(skip).is_some_and(|v| v != "0") {
            return Err(bad(format!("'{skip}' is not supported; expected the data right after the header")));
        }
    }
    Ok(Header { size, kind, big_endian, data_offset: consumed as u64 })
}

/// Checks a list of `count` vectors `(x,y,z)` of finite numbers (the first may be `none`, for the
/// channel axis, where `channel_first`).
fn check_vectors(text: &str, count: usize, channel_first: bool) -> std::result::Result<(), String> {
    // Items are `none` or a parenthesised vector, which may hold spaces: `(0.5, 0, 0)`.
    let mut items: Vec<&str> = Vec::new();
    let mut rest = text.trim_start();
    while !rest.is_empty() {
        let end = if rest.starts_with('(') {
            rest.find(')').map_or(rest.len(), |i| i + 1)
        } else {
            rest.find(char::is_whitespace).unwrap_or(rest.len())
        };
        items.push(&rest[..end]);
        rest = rest[end..].trim_start();
    }
    let wanted = if channel_first { "none and three vectors (x,y,z)" } else { "one vector (x,y,z)" };
    if items.len() != count {
        return Err(format!("expected {wanted}"));
    }
    for (i, item) in items.iter().enumerate() {
        if channel_first && i == 0 {
            if *item != "none" {
                return Err("expected none for the channel axis".into());
            }
            continue;
        }
        let inner = item
            .strip_prefix('(')
            .and_then(|s| s.strip_suffix(')'))
            .ok_or_else(|| format!("expected {wanted}"))?;
        let numbers: Vec<f64> = inner.split(',').filter_map(|v| v.trim().parse().ok()).collect();
        if numbers.len() != 3 || inner.split(',').count() != 3 || numbers.iter().any(|v| !v.is_finite()) {
            return Err("expected three finite numbers in each vector".into());
        }
    }
    Ok(())
}

/// A header value cut short for a message.
fn shorten(text: &str) -> String {
    let shown: String = text.chars().take(60).collect();
    if text.chars().count() > 60 { format!("{shown}...") } else { shown }
}

/// Reads a volume, checking that the file holds exactly its data and that every value is finite
/// and non-negative. `expected` refuses a file that says it holds the other kind.
pub fn read(path: impl AsRef<Path>, expected: VolumeKind, progress: &dyn Progress) -> Result<Volume> {
    let path = path.as_ref();
    let (mut reader, header) = open(path)?;
    if let Some(kind) = header.kind.filter(|&k| k != expected) {
        return Err(Error::format(
            path,
            format!("holds {} volume; expected {} volume", kind.with_article(), expected.with_article()),
        ));
    }
    let mut volume = Volume::try_zeroed(header.size)?;
    let n = header.size;
    let mut bytes = vec![0u8; n * n * 16];
    progress.start(Stage::Read, n as u64);
    for (z, slice) in volume.voxels_mut().chunks_mut(n * n).enumerate() {
        reader.read_exact(&mut bytes).map_err(|e| Error::io(path, e))?;
        progress.advance(1);
        for (i, (voxel, raw)) in slice.iter_mut().zip(bytes.chunks_exact(16)).enumerate() {
            for (c, value) in voxel.iter_mut().enumerate() {
                let word: [u8; 4] = raw[c * 4..c * 4 + 4].try_into().expect("16-byte chunks");
                *value = if header.big_endian { f32::from_be_bytes(word) } else { f32::from_le_bytes(word) };
                if !(value.is_finite() && *value >= 0.0) {
                    return Err(Error::format(
                        path,
                        format!(
                            "voxel ({}, {}, {z}) channel {c} is {value}; expected finite values >= 0",
                            i % n,
                            i / n
                        ),
                    ));
                }
            }
        }
    }
    progress.finish();
    Ok(volume)
}

/// Reads a density volume (H, O, S, neutral).
pub fn load_density(path: impl AsRef<Path>, progress: &dyn Progress) -> Result<Density> {
    read(path, VolumeKind::Density, progress).map(Density)
}

/// Reads an emission volume (r, g, b, alpha).
pub fn load_emission(path: impl AsRef<Path>, progress: &dyn Progress) -> Result<Emission> {
    read(path, VolumeKind::Emission, progress).map(Emission)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_volume(n: usize) -> Volume {
        let voxels = (0..n.pow(3)).map(|i| [i as f32, 0.5, 0.25 * (i % 3) as f32, 1.0]).collect();
        Volume::from_voxels(n, voxels).unwrap()
    }

    fn write_bytes(volume: &Volume, kind: VolumeKind) -> Vec<u8> {
        let mut out = Vec::new();
        write(&mut out, volume, kind, &crate::Silent).unwrap();
        out
    }

    fn file_with(dir: &tempfile::TempDir, bytes: &[u8]) -> std::path::PathBuf {
        let path = dir.path().join("v.nrrd");
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn slices_made_in_batches_are_written_like_the_volume() {
        let gas = crate::GasParams { size: 13, seed: 5, ..crate::GasParams::default() };
        let density = crate::generate(&gas, &crate::Silent).unwrap();
        let mut whole = Vec::new();
        write(&mut whole, &density.0, VolumeKind::Density, &crate::Silent).unwrap();
        let slices = crate::gas::DensitySlices::new(&gas, &crate::Silent).unwrap();
        let mut streamed = Vec::new();
        let make = |z, out: &mut [[f32; 4]], scratch: &mut _| slices.slice(z, out, scratch);
        write_slices(&mut streamed, 13, VolumeKind::Density, make, &crate::Silent).unwrap();
        assert!(streamed == whole);
    }

    #[test]
    fn round_trip_and_layout() {
        let dir = tempfile::tempdir().unwrap();
        let volume = sample_volume(8);
        let bytes = write_bytes(&volume, VolumeKind::Density);
        let text_end = bytes.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
        let header = std::str::from_utf8(&bytes[..text_end]).unwrap();
        for line in [
            "type: float",
            "dimension: 4",
            "sizes: 4 8 8 8",
            "encoding: raw",
            "endian: little",
            "space directions: none (0.25,0,0) (0,0.25,0) (0,0,0.25)",
            "space origin: (-0.875,-0.875,-0.875)",
        ] {
            assert!(header.lines().any(|l| l == line), "missing '{line}' in\n{header}");
        }
        // VTK's reader takes the fields in order and needs the sizes before the space dimension.
        let at = |field: &str| header.find(field).unwrap();
        assert!(at("sizes:") < at("space dimension:") && at("dimension:") < at("sizes:"), "{header}");
        // Channel fastest: the second float of voxel 5 is its oxygen, 0.5.
        let at = text_end + (5 * 4 + 1) * 4;
        assert_eq!(f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()), 0.5);
        assert_eq!(bytes.len() - text_end, 4 * 4 * 512);

        let path = file_with(&dir, &bytes);
        assert_eq!(read(&path, VolumeKind::Density, &crate::Silent).unwrap(), volume);
        assert_eq!(read_header(&path).unwrap().kind, Some(VolumeKind::Density));
    }

    #[test]
    fn big_endian_files_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let volume = sample_volume(8);
        let mut bytes =
            b"NRRD0004\ntype: float\ndimension: 4\nsizes: 4 8 8 8\nencoding: raw\nendian: big\n\n".to_vec();
        bytes.extend(volume.voxels().iter().flatten().flat_map(|v| v.to_be_bytes()));
        assert_eq!(read(file_with(&dir, &bytes), VolumeKind::Emission, &crate::Silent).unwrap(), volume);
    }

    /// `good` with the first `from` in its header made `to`.
    fn edited(good: &[u8], from: &str, to: &str) -> Vec<u8> {
        let header_end = good.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
        let header = std::str::from_utf8(&good[..header_end]).unwrap();
        [header.replacen(from, to, 1).as_bytes(), &good[header_end..]].concat()
    }

    fn error_of(bytes: &[u8], kind: VolumeKind) -> String {
        let dir = tempfile::tempdir().unwrap();
        match read(file_with(&dir, bytes), kind, &crate::Silent) {
            Err(Error::Format { reason, .. }) => reason,
            other => panic!("expected a format error, got {other:?}"),
        }
    }

    #[test]
    fn malformed_files_are_explained() {
        let good = write_bytes(&sample_volume(8), VolumeKind::Emission);
        let with = |from: &str, to: &str| edited(&good, from, to);
        assert!(error_of(b"PNG\x89 nonsense", VolumeKind::Emission).contains("not a NRRD file"));
        assert!(
            error_of(&with("type: float", "type: double"), VolumeKind::Emission)
                .contains("unsupported NRRD type 'double'")
        );
        assert!(error_of(&with("dimension: 4", "dimension: 3"), VolumeKind::Emission).contains("dimension"));
        assert!(
            error_of(&with("sizes: 4 8 8 8", "sizes: 3 8 8 8"), VolumeKind::Emission)
                .contains("expected 4 N N N")
        );
        assert!(
            error_of(&with("sizes: 4 8 8 8", "sizes: 4 8 x 8"), VolumeKind::Emission)
                .contains("malformed sizes")
        );
        assert!(
            error_of(&with("encoding: raw", "encoding: gzip"), VolumeKind::Emission)
                .contains("encoding 'gzip'")
        );
        assert!(error_of(&with("endian: little\n", ""), VolumeKind::Emission).contains("no 'endian'"));
        assert!(
            error_of(&with("type: float", "type float"), VolumeKind::Emission)
                .contains("malformed NRRD header line")
        );
        assert!(
            error_of(&good[..good.windows(2).position(|w| w == b"\n\n").unwrap() + 1], VolumeKind::Emission)
                .contains("ends inside the NRRD header")
        );
        assert!(error_of(&good[..good.len() - 3], VolumeKind::Emission).contains("truncated"));
        let mut long = good.clone();
        long.push(0);
        assert!(error_of(&long, VolumeKind::Emission).contains("too long"));
        assert!(
            error_of(&good, VolumeKind::Density)
                .contains("holds an emission volume; expected a density volume")
        );
        assert!(
            error_of(&with("sizes: 4 8 8 8", "sizes: 4 99999999 99999999 99999999"), VolumeKind::Emission)
                .contains("too large")
        );
    }

    #[test]
    fn the_header_is_read_strictly() {
        let good = write_bytes(&sample_volume(8), VolumeKind::Emission);
        let with = |from: &str, to: &str| edited(&good, from, to);
        let duplicated = with("sizes: 4 8 8 8\n", "sizes: 4 8 8 8\nsizes: 4 8 8 8\n");
        assert!(error_of(&duplicated, VolumeKind::Emission).contains("the field 'sizes' appears twice"));
        let twice = with("nebula volume:=emission\n", "nebula volume:=emission\nnebula volume:=emission\n");
        assert!(error_of(&twice, VolumeKind::Emission).contains("'nebula volume' appears twice"));
        let nan = with("(0,0.25,0)", "(0,nan,0)");
        assert!(
            error_of(&nan, VolumeKind::Emission).contains("malformed space directions"),
            "{}",
            error_of(&nan, VolumeKind::Emission)
        );
        let origin = with("space origin: (-0.875,-0.875,-0.875)", "space origin: (inf,0,0)");
        assert!(error_of(&origin, VolumeKind::Emission).contains("malformed space origin"));
        let spaced = with("(0,0.25,0)", "( 0, 0.25 , 0 )");
        let dir = tempfile::tempdir().unwrap();
        assert!(
            read(file_with(&dir, &spaced), VolumeKind::Emission, &crate::Silent).is_ok(),
            "spaces inside a vector"
        );
        let short = with("none (0.25,0,0)", "(0.25,0,0)");
        assert!(error_of(&short, VolumeKind::Emission).contains("malformed space directions"));
        // Below the smallest --size.
        let mut small =
            b"NRRD0004\ntype: float\ndimension: 4\nsizes: 4 4 4 4\nencoding: raw\nendian: little\n\n"
                .to_vec();
        small.extend(vec![0u8; 4 * 4 * 64]);
        assert!(error_of(&small, VolumeKind::Emission).contains("N >= 8"));
        // One endless line is a header too long, not a missing blank line.
        let mut endless = b"NRRD0004\ncontent: ".to_vec();
        endless.extend(vec![b'x'; 200_000]);
        assert!(error_of(&endless, VolumeKind::Emission).contains("runs past 64 KiB"));
    }

    #[test]
    fn without_the_key_the_caller_says_the_kind() {
        let good = write_bytes(&sample_volume(8), VolumeKind::Emission);
        let key = b"nebula volume:=emission\n";
        let cut = good.windows(key.len()).position(|w| w == key).unwrap();
        let mut bytes = good[..cut].to_vec();
        bytes.extend_from_slice(&good[cut + key.len()..]);
        let dir = tempfile::tempdir().unwrap();
        let path = file_with(&dir, &bytes);
        assert!(read(&path, VolumeKind::Emission, &crate::Silent).is_ok());
        assert!(read(&path, VolumeKind::Density, &crate::Silent).is_ok());
    }

    #[test]
    fn detached_data_and_skips_are_refused() {
        let good = write_bytes(&sample_volume(8), VolumeKind::Emission);
        let header_end = good.windows(2).position(|w| w == b"\n\n").unwrap() + 1;
        let with_line = |line: &str| {
            let mut b = good[..header_end].to_vec();
            b.extend_from_slice(line.as_bytes());
            b.extend_from_slice(&good[header_end..]);
            b
        };
        for line in ["data file: v.raw\n", "datafile: LIST\n"] {
            let reason = error_of(&with_line(line), VolumeKind::Emission);
            assert!(reason.contains("detached data ('data file') is not supported"), "{line}: {reason}");
        }
        for (line, key) in [
            ("line skip: 1\n", "line skip"),
            ("lineskip: 2\n", "lineskip"),
            ("byte skip: 16\n", "byte skip"),
            ("byteskip: -1\n", "byteskip"),
        ] {
            let reason = error_of(&with_line(line), VolumeKind::Emission);
            assert!(reason.contains(&format!("'{key}' is not supported")), "{line}: {reason}");
        }
        // A skip of zero is what the file has anyway.
        let dir = tempfile::tempdir().unwrap();
        assert!(
            read(file_with(&dir, &with_line("byte skip: 0\n")), VolumeKind::Emission, &crate::Silent).is_ok()
        );
    }

    #[test]
    fn non_finite_values_are_refused() {
        let mut volume = sample_volume(8);
        volume.voxels_mut()[9][2] = f32::NAN;
        let reason = error_of(&write_bytes(&volume, VolumeKind::Density), VolumeKind::Density);
        assert!(reason.contains("voxel (1, 1, 0) channel 2 is NaN"), "{reason}");
    }
}
