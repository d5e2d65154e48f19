//! A picture as a file holds it: tone mapped into an 8- or 16-bit PNG, or linear into an EXR
//! file, chosen by the output's extension.

use std::path::Path;

use crate::error::{Error, Result};
use crate::io::AtomicFile;
use crate::io::exr::Precision;
use crate::io::png::Deflate;
use crate::params::ToneParams;
use crate::render::Image;

/// The kind of file a still goes to, from the output's extension and the options that go with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Still {
    /// Tone mapped, with 16 bits a channel or 8.
    Png { sixteen: bool },
    /// Linear light and opacity, as cast.
    Exr(Precision),
}

impl Still {
    /// Whether the file is tone mapped (so its exposure is worth metering): EXR keeps the light.
    pub fn is_tone_mapped(&self) -> bool {
        matches!(self, Still::Png { .. })
    }
}

/// Pixels as a kind of file holds them.
#[derive(Debug, Clone, PartialEq)]
pub enum Encoded {
    Rgb8(Vec<u8>),
    Rgb16(Vec<u16>),
    Linear(Vec<[f32; 4]>),
}

impl Still {
    /// The kind `path`'s extension names, with the PNG bit depth or EXR precision asked for.
    pub fn for_output(path: &Path, bit_depth: Option<u8>, exr_precision: Option<Precision>) -> Result<Still> {
        let is = |extension: &str| path.extension().is_some_and(|e| e.eq_ignore_ascii_case(extension));
        if is("png") {
            if exr_precision.is_some() {
                return Err(Error::refused("--exr-precision: only for an EXR output (-o FILE.exr)"));
            }
            Ok(Still::Png { sixteen: bit_depth == Some(16) })
        } else if is("exr") {
            if bit_depth.is_some() {
                return Err(Error::refused(
                    "--bit-depth: only for a PNG output; an EXR file holds half or float (--exr-precision)",
                ));
            }
            Ok(Still::Exr(exr_precision.unwrap_or_default()))
        } else {
            Err(wrong_extension("--output", path, ".png or .exr"))
        }
    }

    /// Writes the finished image: tone mapped into a PNG, or as it is into an EXR file.
    pub fn write(&self, output: AtomicFile, image: &Image, tone: &ToneParams) -> Result<()> {
        self.write_deflated(output, image, tone, Deflate::Small)
    }

    /// [`Still::write`], a PNG's stream deflated as `deflate` asks (an EXR's as always).
    pub fn write_deflated(
        &self,
        output: AtomicFile,
        image: &Image,
        tone: &ToneParams,
        deflate: Deflate,
    ) -> Result<()> {
        self.write_encoded_deflated(output, image.width, image.height, self.encode(image, tone)?, deflate)
    }

    /// The image as this kind of file holds it: tone mapped to 8 or 16 bits, or linear.
    pub fn encode(&self, image: &Image, tone: &ToneParams) -> Result<Encoded> {
        Ok(match *self {
            Still::Png { sixteen: true } => Encoded::Rgb16(crate::tonemap::to_rgb16(image, tone)?),
            Still::Png { sixteen: false } => Encoded::Rgb8(crate::tonemap::to_rgb8(image, tone)?),
            Still::Exr(_) => Encoded::Linear(image.pixels.clone()),
        })
    }

    /// Writes pixels from [`Still::encode`] (or pieced together from several).
    pub fn write_encoded(&self, output: AtomicFile, width: u32, height: u32, pixels: Encoded) -> Result<()> {
        self.write_encoded_deflated(output, width, height, pixels, Deflate::Small)
    }

    /// [`Still::write_encoded`], a PNG's stream deflated as `deflate` asks.
    pub fn write_encoded_deflated(
        &self,
        output: AtomicFile,
        width: u32,
        height: u32,
        pixels: Encoded,
        deflate: Deflate,
    ) -> Result<()> {
        use crate::io::png;
        match (*self, pixels) {
            (Still::Png { .. }, Encoded::Rgb16(values)) => {
                png::write_rgb16(output, width, height, &values, deflate)
            }
            (Still::Png { .. }, Encoded::Rgb8(values)) => {
                png::write_rgb8(output, width, height, &values, deflate)
            }
            (Still::Exr(precision), Encoded::Linear(pixels)) => {
                crate::io::exr::write_rgba(output, &Image { width, height, pixels }, precision)
            }
            (still, _) => Err(Error::refused(format!(
                "pixels encoded for another kind of file than {}",
                still.extension()
            ))),
        }
    }

    /// The file name extension.
    pub fn extension(&self) -> &'static str {
        match self {
            Still::Png { .. } => "png",
            Still::Exr(_) => "exr",
        }
    }
}

impl Encoded {
    /// Square faces of side `size` put into the cells of one image (see
    /// [`crate::skybox::assemble`]); cells without a face are black and, in linear light,
    /// transparent. Faces encoded for different kinds of file are refused.
    pub fn assemble(faces: &[Encoded], cells: &[(u32, u32)], size: u32, grid: (u32, u32)) -> Result<Encoded> {
        let alike = faces.windows(2).all(|w| std::mem::discriminant(&w[0]) == std::mem::discriminant(&w[1]));
        if !alike {
            return Err(Error::refused("faces encoded for different kinds of file cannot be assembled"));
        }
        fn all<'a, T>(faces: &'a [Encoded], pick: impl Fn(&'a Encoded) -> Option<&'a [T]>) -> Vec<&'a [T]> {
            faces.iter().filter_map(pick).collect()
        }
        use crate::skybox::assemble;
        Ok(match faces.first() {
            Some(Encoded::Rgb8(_)) => Encoded::Rgb8(assemble(
                &all(faces, |f| if let Encoded::Rgb8(v) = f { Some(v.as_slice()) } else { None }),
                cells,
                size,
                3,
                grid,
                0,
            )),
            Some(Encoded::Rgb16(_)) => Encoded::Rgb16(assemble(
                &all(faces, |f| if let Encoded::Rgb16(v) = f { Some(v.as_slice()) } else { None }),
                cells,
                size,
                3,
                grid,
                0,
            )),
            _ => Encoded::Linear(assemble(
                &all(faces, |f| if let Encoded::Linear(v) = f { Some(v.as_slice()) } else { None }),
                cells,
                size,
                1,
                grid,
                [0.0; 4],
            )),
        })
    }
}

/// `flag`'s file name lacks one of the `expected` extensions (".png or .exr"). A name that is
/// only an extension (`.png`, a hidden file with no extension) is told so.
pub fn wrong_extension(flag: &str, path: &Path, expected: &str) -> Error {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut extensions = expected.split([' ', ',']).filter(|e| e.starts_with('.'));
    let first = extensions.clone().next().unwrap_or(expected);
    if extensions.any(|e| e.eq_ignore_ascii_case(&name)) {
        return Error::refused(format!(
            "{flag}: '{}' is only an extension; expected a name before it, such as nebula{first}",
            path.display()
        ));
    }
    Error::refused(format!("{flag}: expected a file name ending in {expected}, got {}", path.display()))
}
