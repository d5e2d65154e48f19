//! PNG images.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::io::AtomicFile;

/// How hard a PNG's deflate stream is worked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Deflate {
    /// The `png` crate's balanced level (zlib's): the smaller file, for stills.
    #[default]
    Small,
    /// `fdeflate`, made for PNG's filtered rows: 30 times faster on a 1920x1080 frame (21 ms
    /// against 629 ms) for a file 16 % larger, for animation frames and skybox faces, where the
    /// balanced level took as long as casting the frame (`bench/runs/2026-12-25-slices-carry-the-look.md`).
    Fast,
}

impl Deflate {
    fn compression(self) -> png::Compression {
        match self {
            Deflate::Small => png::Compression::Balanced,
            Deflate::Fast => png::Compression::Fast,
        }
    }
}

/// Encodes 8-bit RGB rows (top to bottom) as a PNG.
pub fn encode_rgb8(
    out: impl Write,
    width: u32,
    height: u32,
    rgb: &[u8],
    deflate: Deflate,
) -> Result<(), png::EncodingError> {
    debug_assert_eq!(rgb.len(), width as usize * height as usize * 3);
    let mut encoder = png::Encoder::new(out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(deflate.compression());
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()
}

/// Encodes 16-bit RGB rows (top to bottom) as a PNG: each sample big-endian, as the format
/// stores it (PNG specification, section 7.1).
pub fn encode_rgb16(
    out: impl Write,
    width: u32,
    height: u32,
    rgb: &[u16],
    deflate: Deflate,
) -> Result<(), png::EncodingError> {
    debug_assert_eq!(rgb.len(), width as usize * height as usize * 3);
    let mut encoder = png::Encoder::new(out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Sixteen);
    encoder.set_compression(deflate.compression());
    let mut writer = encoder.write_header()?;
    // Row by row, so the image is never held twice.
    let mut stream = writer.stream_writer()?;
    let mut row = Vec::with_capacity(width as usize * 6);
    for samples in rgb.chunks(width.max(1) as usize * 3) {
        row.clear();
        row.extend(samples.iter().flat_map(|v| v.to_be_bytes()));
        stream.write_all(&row)?;
    }
    stream.finish()
}

/// Writes an 8-bit RGB PNG into an already opened atomic file and commits it.
pub fn write_rgb8(file: AtomicFile, width: u32, height: u32, rgb: &[u8], deflate: Deflate) -> Result<()> {
    write_with(file, |out| encode_rgb8(out, width, height, rgb, deflate))
}

/// Writes a 16-bit RGB PNG into an already opened atomic file and commits it.
pub fn write_rgb16(file: AtomicFile, width: u32, height: u32, rgb: &[u16], deflate: Deflate) -> Result<()> {
    write_with(file, |out| encode_rgb16(out, width, height, rgb, deflate))
}

fn write_with(
    mut file: AtomicFile,
    encode: impl FnOnce(&mut dyn Write) -> Result<(), png::EncodingError>,
) -> Result<()> {
    let target = file.target().to_path_buf();
    encode(file.writer()?).map_err(|e| match e {
        png::EncodingError::IoError(io) => Error::io(&target, io),
        other => Error::format(&target, other.to_string()),
    })?;
    file.commit()
}

/// Writes an 8-bit RGB PNG to `path` atomically.
pub fn save_rgb8(path: impl AsRef<Path>, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    write_rgb8(AtomicFile::create(path)?, width, height, rgb, Deflate::Small)
}

/// Reads an 8-bit RGB or RGBA PNG as (width, height, RGB rows).
pub fn load_rgb8(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<u8>)> {
    let path = path.as_ref();
    let file = crate::io::open_input(path)?;
    let bad = |e: png::DecodingError| Error::format(path, format!("not a readable PNG: {e}"));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().map_err(bad)?;
    let size = reader.output_buffer_size().ok_or_else(|| Error::format(path, "PNG too large"))?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(bad)?;
    buf.truncate(info.buffer_size());
    let rgb = match (info.color_type, info.bit_depth) {
        (png::ColorType::Rgb, png::BitDepth::Eight) => buf,
        (png::ColorType::Rgba, png::BitDepth::Eight) => {
            buf.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect()
        }
        other => {
            return Err(Error::format(path, format!("expected 8-bit RGB or RGBA, got {other:?}")));
        }
    };
    Ok((info.width, info.height, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sixteen_bit_files_hold_every_level() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("deep.png");
        let rgb: Vec<u16> = (0..5 * 2 * 3).map(|i| (i * 2237 + 1) as u16).collect();
        write_rgb16(AtomicFile::create(&path).unwrap(), 5, 2, &rgb, Deflate::Small).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        // IHDR, right after the signature and the chunk's length and type: width, height, bit
        // depth 16, colour type 2 (truecolour).
        assert_eq!(&bytes[12..16], b"IHDR");
        assert_eq!((&bytes[16..24], bytes[24], bytes[25]), (&[0, 0, 0, 5, 0, 0, 0, 2][..], 16, 2));
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        reader.next_frame(&mut buf).unwrap();
        let read: Vec<u16> = buf.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
        assert_eq!(read, rgb);
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.png");
        let rgb: Vec<u8> = (0..4 * 3 * 3).map(|i| (i * 7) as u8).collect();
        save_rgb8(&path, 4, 3, &rgb).unwrap();
        assert_eq!(load_rgb8(&path).unwrap(), (4, 3, rgb));
    }

    #[test]
    fn rgba_files_load_without_their_alpha() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rgba.png");
        let rgba: Vec<u8> = (0..3 * 2 * 4).map(|i| (i * 11) as u8).collect();
        let mut encoder = png::Encoder::new(std::fs::File::create(&path).unwrap(), 3, 2);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.write_header().unwrap().write_image_data(&rgba).unwrap();
        let rgb: Vec<u8> = rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        assert_eq!(load_rgb8(&path).unwrap(), (3, 2, rgb));
        // Other kinds are refused by name.
        let grey = dir.path().join("grey.png");
        let mut encoder = png::Encoder::new(std::fs::File::create(&grey).unwrap(), 2, 2);
        encoder.set_color(png::ColorType::Grayscale);
        encoder.write_header().unwrap().write_image_data(&[0, 64, 128, 255]).unwrap();
        let e = load_rgb8(&grey).unwrap_err().to_string();
        assert!(e.contains("expected 8-bit RGB or RGBA"), "{e}");
    }

    #[test]
    fn garbage_is_a_format_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.png");
        std::fs::write(&path, b"not a png").unwrap();
        assert!(matches!(load_rgb8(&path), Err(Error::Format { .. })));
    }
}
