//! OpenEXR stills: the linear, scene-referred image as it leaves the caster, with no tone map and
//! no encoding. RGB is the light the rays gathered and A their accumulated opacity; RGB is not
//! divided by A (the caster's colour is already what a black background shows, so it composites
//! over another background as premultiplied colour, which OpenEXR's convention for RGBA is).
//!
//! One layer of scanline blocks, ZIP-compressed 16 lines at a time, in increasing line order:
//! what three.js's and most other loaders read (the `exr` crate's default tiled RLE output is
//! not). Half or single precision per channel.

use std::io::{Seek, Write};

use exr::prelude::{
    Encoding, Image as ExrImage, Layer, LayerAttributes, SpecificChannels, Vec2, WritableImage, f16,
};

use crate::error::{Error, Result};
use crate::io::AtomicFile;
use crate::render::Image;

/// Bits per channel of an EXR file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// 16-bit floating point: 11 bits of mantissa, what most HDR stills use.
    #[default]
    Half,
    /// 32-bit floating point: the caster's values exactly.
    Float,
}

impl Precision {
    /// Both, in the order the help lists them.
    pub const ALL: [Precision; 2] = [Precision::Half, Precision::Float];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Precision::Half => "half",
            Precision::Float => "float",
        }
    }
}

/// Encodes `image` as an EXR file into `out`.
pub fn encode_rgba(out: impl Write + Seek, image: &Image, precision: Precision) -> exr::error::UnitResult {
    let size = (image.width as usize, image.height as usize);
    let width = size.0;
    let at = move |p: Vec2<usize>| image.pixels[p.y() * width + p.x()];
    let attributes = LayerAttributes::named("nebula");
    // Written on this thread, block after block: the same bytes every run.
    match precision {
        Precision::Float => {
            let channels = SpecificChannels::rgba(move |p: Vec2<usize>| {
                let [r, g, b, a] = at(p);
                (r, g, b, a)
            });
            let layer = Layer::new(size, attributes, Encoding::SMALL_LOSSLESS, channels);
            ExrImage::from_layer(layer).write().non_parallel().to_buffered(out)
        }
        Precision::Half => {
            let channels = SpecificChannels::rgba(move |p: Vec2<usize>| {
                let [r, g, b, a] = at(p).map(f16::from_f32);
                (r, g, b, a)
            });
            let layer = Layer::new(size, attributes, Encoding::SMALL_LOSSLESS, channels);
            ExrImage::from_layer(layer).write().non_parallel().to_buffered(out)
        }
    }
}

/// Reads the first RGBA layer of an EXR file as an image, whatever its precision and
/// compression, with the encoding it was stored with.
pub fn decode_rgba(input: impl std::io::Read + Seek) -> exr::error::Result<(Image, Encoding)> {
    use exr::prelude::ReadChannels as _;
    use exr::prelude::ReadLayers as _;
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |size, _| Image {
                width: size.width() as u32,
                height: size.height() as u32,
                pixels: vec![[0.0; 4]; size.area()],
            },
            |image: &mut Image, p: Vec2<usize>, (r, g, b, a): (f32, f32, f32, f32)| {
                let width = image.width as usize;
                image.pixels[p.y() * width + p.x()] = [r, g, b, a];
            },
        )
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(input)?;
    let layer = image.layer_data;
    Ok((layer.channel_data.pixels, layer.encoding))
}

/// Reads an EXR file's first RGBA layer ([`decode_rgba`]), refusing before allocating a layer
/// larger than an image this program renders.
pub fn load_rgba(path: impl AsRef<std::path::Path>) -> Result<Image> {
    let path = path.as_ref();
    let unreadable = |e: exr::error::Error| match e {
        exr::error::Error::Io(io) => Error::io(path, io),
        other => Error::format(path, format!("not a readable EXR file: {other}")),
    };
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(unreadable)?;
    let side = crate::params::MAX_IMAGE_SIDE as usize;
    if let Some(large) = meta.headers.iter().find(|h| h.layer_size.x() > side || h.layer_size.y() > side) {
        let (w, h) = (large.layer_size.x(), large.layer_size.y());
        return Err(Error::format(path, format!("a {w}x{h} layer; at most {side} pixels a side are read")));
    }
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    decode_rgba(std::io::BufReader::new(file)).map(|(image, _)| image).map_err(unreadable)
}

/// Writes `image` as an EXR file into an already opened atomic file and commits it.
pub fn write_rgba(mut file: AtomicFile, image: &Image, precision: Precision) -> Result<()> {
    let target = file.target().to_path_buf();
    encode_rgba(file.writer()?, image, precision).map_err(|e| match e {
        exr::error::Error::Io(io) => Error::io(&target, io),
        other => Error::format(&target, other.to_string()),
    })?;
    file.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient() -> Image {
        let (width, height) = (37u32, 21u32);
        let pixels = (0..width * height)
            .map(|k| {
                let (x, y) = ((k % width) as f32, (k / width) as f32);
                [x / 36.0 * 3.0, y / 20.0, 0.123_456_7, (x + y) / 56.0]
            })
            .collect();
        Image { width, height, pixels }
    }

    #[test]
    fn broken_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut good = std::io::Cursor::new(Vec::new());
        encode_rgba(&mut good, &gradient(), Precision::Half).unwrap();
        let good = good.into_inner();
        for (name, bytes) in
            [("empty", &b""[..]), ("text", &b"not an exr file"[..]), ("truncated", &good[..good.len() / 2])]
        {
            let path = dir.path().join(format!("{name}.exr"));
            std::fs::write(&path, bytes).unwrap();
            let error = load_rgba(&path).unwrap_err().to_string();
            assert!(error.contains(&*path.to_string_lossy()), "{name}: {error}");
        }
        assert!(load_rgba(dir.path().join("missing.exr")).is_err());
    }

    #[test]
    fn float_files_hold_the_image_exactly_and_half_files_to_half_precision() {
        let image = gradient();
        for precision in Precision::ALL {
            let mut bytes = std::io::Cursor::new(Vec::new());
            encode_rgba(&mut bytes, &image, precision).unwrap();
            let bytes = bytes.into_inner();
            // The magic number and version 2, single-part scanline.
            assert_eq!(&bytes[..4], &[0x76, 0x2f, 0x31, 0x01]);
            assert_eq!(bytes[4], 2);
            let (read, encoding) = decode_rgba(std::io::Cursor::new(bytes.clone())).unwrap();
            assert_eq!(encoding, Encoding::SMALL_LOSSLESS, "scanline ZIP blocks, increasing lines");
            assert_eq!((read.width, read.height), (37, 21));
            for (got, want) in read.pixels.iter().zip(&image.pixels) {
                for c in 0..4 {
                    let tolerance = match precision {
                        Precision::Float => 0.0,
                        Precision::Half => want[c].abs() * 2f32.powi(-11),
                    };
                    assert!((got[c] - want[c]).abs() <= tolerance, "{precision:?}: {got:?} vs {want:?}");
                }
            }
            // Deterministic: the same bytes again.
            let mut again = std::io::Cursor::new(Vec::new());
            encode_rgba(&mut again, &image, precision).unwrap();
            assert_eq!(again.into_inner(), bytes);
        }
    }
}
