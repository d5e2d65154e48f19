//! From linear light to 8-bit display values: true colour where the palette asks, exposure, a
//! tone curve, and the sRGB encoding.

use crate::error::{Error, Result};
use rayon::prelude::*;

use crate::params::colour::LineColours;
use crate::params::{ToneMap, ToneParams};
use crate::render::Image;

/// The sRGB transfer function (IEC 61966-2-1) for a linear value in [0, 1].
#[inline]
pub fn srgb_encode(linear: f32) -> f32 {
    if linear <= 0.003_130_8 { linear * 12.92 } else { 1.055 * linear.powf(1.0 / 2.4) - 0.055 }
}

/// The asinh stretch's softening: below it the curve is nearly linear, above it logarithmic.
pub const ASINH_SOFTENING: f32 = 0.1;
/// The exposed value the asinh stretch maps to 1.
pub const ASINH_WHITE: f32 = 4.0;

/// The inverse of [`srgb_encode`]: an sRGB-encoded value in [0, 1] to linear light.
#[inline]
pub fn srgb_decode(encoded: f32) -> f32 {
    if encoded <= 0.040_45 { encoded / 12.92 } else { ((encoded + 0.055) / 1.055).powf(2.4) }
}

/// The tone curve alone, for an exposed value >= 0.
#[inline]
pub fn curve(v: f32, tone_map: ToneMap) -> f32 {
    match tone_map {
        ToneMap::Clamp => v.min(1.0),
        ToneMap::Exponential => 1.0 - (-v).exp(),
        ToneMap::Reinhard => v / (1.0 + v),
        ToneMap::Asinh | ToneMap::AsinhRgb => {
            ((v / ASINH_SOFTENING).asinh() / (ASINH_WHITE / ASINH_SOFTENING).asinh()).min(1.0)
        }
    }
}

/// The share of a picture's lit pixels that its highlight (`highlight`) averages: its brightest
/// fronts. A mean over a hundredth rather than one percentile, so that a few pixels (a small
/// preview's, or a caster's rounding at a sharp rim) do not move it.
pub const HIGHLIGHT_SHARE: f64 = 0.01;

/// Where metering puts a picture's highlight, in the casters' linear units: the highlight of the
/// default preset's typical picture (the median over seeds 1 to 8 at 256^3), so that exposures
/// keep their meaning and a nebula that gives more or less light than most is scaled to it.
pub const METERED_HIGHLIGHT: f32 = 1.0;

/// The most that metering scales the light, either way: a picture all but empty of light is
/// not raised to noise.
pub const METER_RANGE: f32 = 16.0;

/// A picture's highlight: the mean brightest channel of its brightest [`HIGHLIGHT_SHARE`] of
/// the pixels that hold light (at least one); `None` where none does. Exact (a selection, then
/// a sum in sorted order), so the same image gives the same value on any machine.
pub fn highlight(image: &Image) -> Option<f32> {
    let mut peaks: Vec<f32> =
        image.pixels.iter().map(|p| p[0].max(p[1]).max(p[2])).filter(|v| *v > 0.0 && v.is_finite()).collect();
    if peaks.is_empty() {
        return None;
    }
    let count = ((peaks.len() as f64 * HIGHLIGHT_SHARE).round() as usize).max(1);
    let first = peaks.len() - count;
    if first > 0 {
        peaks.select_nth_unstable_by(first, f32::total_cmp);
    }
    let top = &mut peaks[first..];
    top.sort_unstable_by(f32::total_cmp);
    Some((top.iter().map(|&v| f64::from(v)).sum::<f64>() / count as f64) as f32)
}

/// The gain that metering gives a picture: [`METERED_HIGHLIGHT`] over its [`highlight`],
/// within [`METER_RANGE`]; 1 for a picture without light.
pub fn metering_gain(image: &Image) -> f32 {
    highlight(image).map_or(1.0, |h| (METERED_HIGHLIGHT / h).clamp(1.0 / METER_RANGE, METER_RANGE))
}

/// One pixel's linear light to display values in [0, 1].
///
/// `clamp` clips each channel, as the thesis does. The rolling curves are applied to the
/// brightest channel and the pixel is scaled by the same factor, so that bright gas keeps its hue
/// and saturation instead of washing out to white.
#[inline]
pub fn tone_pixel(rgb: [f32; 3], params: &ToneParams) -> [f32; 3] {
    let exposed = rgb.map(|c| (c * params.exposure).max(0.0));
    let mapped = match params.tone_map {
        ToneMap::Clamp => exposed.map(|c| c.min(1.0)),
        ToneMap::AsinhRgb => exposed.map(|c| curve(c, ToneMap::AsinhRgb)),
        curve_kind => {
            let peak = exposed[0].max(exposed[1]).max(exposed[2]);
            if peak > 0.0 {
                let scale = curve(peak, curve_kind) / peak;
                exposed.map(|c| c * scale)
            } else {
                [0.0; 3]
            }
        }
    };
    if params.srgb { mapped.map(srgb_encode) } else { mapped }
}

/// Rendered channels to true colour, in place: every pixel through `colours` (the natural
/// palette's line colours) and into the sRGB gamut. Opacity is kept.
pub fn true_colour(image: &mut Image, colours: &LineColours) {
    for p in &mut image.pixels {
        let [r, g, b] = colours.apply([p[0], p[1], p[2]]);
        *p = [r, g, b, p[3]];
    }
}

/// A display value in [0, 1] to 8 bits: round(255 v).
#[inline]
pub fn quantise(v: f32) -> u8 {
    // NaN maps to 0 rather than poisoning the image.
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// A display value in [0, 1] to 8 bits with the ordered dither of pixel (i, j):
/// floor(255 v + t), t the pixel's threshold in the 8x8 Bayer matrix, (b + 1/2)/64 for b in
/// 0..64. Over any 8x8 block the thresholds average 1/2, so the mean is round(255 v)'s on
/// average and a smooth ramp between two levels becomes a fine even pattern of both instead of a
/// step. The pattern is fixed per pixel, so a still camera gives identical frames.
#[inline]
pub fn quantise_dithered(v: f32, i: usize, j: usize) -> u8 {
    let threshold = (f32::from(BAYER_8[j % 8][i % 8]) + 0.5) / 64.0;
    // The cast saturates (at most 255 + 63.5/64 floors to 255) and maps NaN to 0.
    (v.clamp(0.0, 1.0) * 255.0 + threshold).floor() as u8
}

/// The 8x8 Bayer matrix (Bayer 1973, "An optimum method for two-level rendition of
/// continuous-tone pictures"): each of 0..64 once, neighbours as far apart in value as can be.
const BAYER_8: [[u8; 8]; 8] = bayer_8();

/// M(2n) = [[4M, 4M + 2], [4M + 3, 4M + 1]] from M(1) = [0], three times.
const fn bayer_8() -> [[u8; 8]; 8] {
    let mut m = [[0u8; 8]; 8];
    let mut size = 1;
    while size < 8 {
        let mut y = 0;
        while y < size {
            let mut x = 0;
            while x < size {
                let v = 4 * m[y][x];
                m[y][x] = v;
                m[y][x + size] = v + 2;
                m[y + size][x] = v + 3;
                m[y + size][x + size] = v + 1;
                x += 1;
            }
            y += 1;
        }
        size *= 2;
    }
    m
}

/// The image's rgb as 8-bit rows, top to bottom, on a black background, dithered where the
/// parameters ask. Refuses, rather than aborts, when the memory cannot be had.
pub fn to_rgb8(image: &Image, params: &ToneParams) -> Result<Vec<u8>> {
    params.validate()?;
    let mut out = reserve(image, 3, "the 8-bit image")?;
    out.resize(image.pixels.len() * 3, 0);
    let width = (image.width as usize).max(1);
    // Row by row over all cores: each pixel depends on itself and its place alone.
    out.par_chunks_mut(3 * width).zip(image.pixels.par_chunks(width)).enumerate().for_each(
        |(j, (row, pixels))| {
            for (i, (out, p)) in row.chunks_exact_mut(3).zip(pixels).enumerate() {
                let shown = tone_pixel([p[0], p[1], p[2]], params);
                out.copy_from_slice(
                    &shown.map(|v| if params.dither { quantise_dithered(v, i, j) } else { quantise(v) }),
                );
            }
        },
    );
    Ok(out)
}

/// The image's rgb as 16-bit rows, top to bottom: round(65535 v), no dither (a level is 1/257 of
/// an 8-bit one, below any banding a display shows).
pub fn to_rgb16(image: &Image, params: &ToneParams) -> Result<Vec<u16>> {
    params.validate()?;
    let mut out = reserve(image, 3, "the 16-bit image")?;
    out.resize(image.pixels.len() * 3, 0);
    out.par_chunks_mut(3).zip(image.pixels.par_iter()).for_each(|(out, p)| {
        let shown = tone_pixel([p[0], p[1], p[2]], params);
        out.copy_from_slice(&shown.map(|v| (v.clamp(0.0, 1.0) * 65535.0).round() as u16));
    });
    Ok(out)
}

/// An empty vector with room for `per_pixel` values per pixel of `image`, or the error naming
/// `what`.
fn reserve<T>(image: &Image, per_pixel: usize, what: &'static str) -> Result<Vec<T>> {
    let count =
        image.pixels.len().checked_mul(per_pixel).ok_or(Error::OutOfMemory { what, bytes: u64::MAX })?;
    let mut out = Vec::new();
    out.try_reserve_exact(count).map_err(|_| Error::OutOfMemory {
        what,
        bytes: (count as u64).saturating_mul(std::mem::size_of::<T>() as u64),
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thesis() -> ToneParams {
        crate::params::Preset::Thesis.tone_params()
    }

    fn grey(v: f32, params: &ToneParams) -> u8 {
        quantise(tone_pixel([v; 3], params)[0])
    }

    #[test]
    fn the_bayer_matrix_holds_each_threshold_once() {
        let mut seen: Vec<u8> = BAYER_8.iter().flatten().copied().collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..64).collect::<Vec<u8>>());
        // Its 2x2 corner is the base pattern, and neighbours are far apart.
        assert_eq!([BAYER_8[0][0], BAYER_8[0][1], BAYER_8[1][0], BAYER_8[1][1]], [0, 32, 48, 16]);
    }

    #[test]
    fn dither_keeps_exact_levels_and_the_mean() {
        for k in [0u8, 1, 77, 254, 255] {
            let v = f32::from(k) / 255.0;
            for (i, j) in [(0, 0), (3, 5), (7, 7), (100, 9)] {
                assert_eq!(quantise_dithered(v, i, j), k, "level {k} at {i},{j}");
            }
        }
        // Between levels, an 8x8 block averages to 255 v within a sixty-fourth of a level (the
        // thresholds' spacing), where rounding is off by up to half a level.
        for v in [0.1234f32, 0.5 / 255.0, 0.7, 0.999] {
            let block: f32 =
                (0..64).map(|b| f32::from(quantise_dithered(v, b % 8, b / 8))).sum::<f32>() / 64.0;
            assert!((block - 255.0 * v).abs() <= 1.0 / 64.0 + 1e-4, "{v}: {block} against {}", 255.0 * v);
            for b in 0..64 {
                let q = i32::from(quantise_dithered(v, b % 8, b / 8));
                assert!((q - i32::from(quantise(v))).abs() <= 1);
            }
        }
        assert_eq!(quantise_dithered(f32::NAN, 1, 1), 0);
        assert_eq!(quantise_dithered(2.0, 1, 1), 255);
    }

    #[test]
    fn to_rgb8_dithers_where_asked_and_to_rgb16_rounds() {
        let pixels: Vec<[f32; 4]> = (0..64).map(|k| [0.3 + k as f32 * 1e-4, 0.0, 1.0, 1.0]).collect();
        let image = Image { width: 8, height: 8, pixels };
        let plain = thesis();
        let dithered = ToneParams { dither: true, ..plain.clone() };
        let (a, b) = (to_rgb8(&image, &plain).unwrap(), to_rgb8(&image, &dithered).unwrap());
        assert_ne!(a, b);
        assert!(a.iter().zip(&b).all(|(x, y)| x.abs_diff(*y) <= 1));
        let deep = to_rgb16(&image, &plain).unwrap();
        assert_eq!(&deep[..3], &[(0.3f32 * 65535.0).round() as u16, 0, 65535]);
    }

    #[test]
    fn thesis_output_is_rounded_clamped_linear_light() {
        let p = thesis();
        assert_eq!(grey(0.0, &p), 0);
        assert_eq!(grey(0.5, &p), 128);
        assert_eq!(grey(0.1, &p), 26);
        assert_eq!(grey(1.0, &p), 255);
        assert_eq!(grey(7.0, &p), 255);
        assert_eq!(grey(-1.0, &p), 0);
        assert_eq!(quantise(f32::NAN), 0);
        // Each channel clips on its own.
        assert_eq!(tone_pixel([2.0, 0.5, 0.0], &p), [1.0, 0.5, 0.0]);
    }

    #[test]
    fn rolling_curves_keep_the_hue() {
        let p = ToneParams {
            exposure: 1.0,
            tone_map: ToneMap::Exponential,
            srgb: false,
            dither: false,
            meter: false,
        };
        let [r, g, b] = tone_pixel([4.0, 2.0, 0.0], &p);
        assert!((r - (1.0 - (-4.0f32).exp())).abs() < 1e-6);
        assert!((g / r - 0.5).abs() < 1e-6 && b == 0.0);
    }

    #[test]
    fn srgb_decoding_inverts_encoding() {
        for k in 0..=255 {
            let v = k as f32 / 255.0;
            assert!((srgb_encode(srgb_decode(v)) - v).abs() < 1e-5, "{v}");
        }
        assert!((srgb_decode(0.5) - 0.2140).abs() < 1e-4);
    }

    #[test]
    fn srgb_matches_reference_points() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        // 18% grey encodes to about 46% (118 of 255).
        assert_eq!(quantise(srgb_encode(0.18)), 118);
    }

    #[test]
    fn tone_curves_are_monotonic_and_bounded() {
        for tone_map in ToneMap::ALL {
            let p = ToneParams { exposure: 1.0, tone_map, srgb: true, dither: false, meter: false };
            let mut last = -1.0;
            for k in 0..1000 {
                let v = tone_pixel([k as f32 * 0.01, 0.0, 0.0], &p)[0];
                assert!(v >= last && v <= 1.0, "{tone_map:?} at {k}");
                last = v;
            }
        }
    }

    #[test]
    fn reinhard_is_v_over_one_plus_v_on_the_brightest_channel() {
        assert_eq!(curve(0.0, ToneMap::Reinhard), 0.0);
        assert_eq!(curve(1.0, ToneMap::Reinhard), 0.5);
        assert_eq!(curve(3.0, ToneMap::Reinhard), 0.75);
        assert!((curve(1e6, ToneMap::Reinhard) - 1.0).abs() < 1e-5);
        let p = ToneParams {
            exposure: 1.0,
            tone_map: ToneMap::Reinhard,
            srgb: false,
            dither: false,
            meter: false,
        };
        // The peak 2 maps to 2/3, and the others keep their ratio to it.
        let [r, g, b] = tone_pixel([2.0, 1.0, 0.0], &p);
        assert!((r - 2.0 / 3.0).abs() < 1e-6 && (g - 1.0 / 3.0).abs() < 1e-6 && b == 0.0, "{r} {g} {b}");
        // Exposure 4 on 0.25: the peak is 1, which maps to a half.
        let bright = ToneParams { exposure: 4.0, ..p };
        assert_eq!(grey(0.25, &bright), 128);
    }

    #[test]
    fn asinh_lifts_faint_light_and_reaches_white_at_four() {
        let asinh = |v: f32| curve(v, ToneMap::Asinh);
        let norm = 40f32.asinh();
        assert_eq!(asinh(0.0), 0.0);
        assert!((asinh(0.1) - 1f32.asinh() / norm).abs() < 1e-6);
        assert!((asinh(1.0) - 10f32.asinh() / norm).abs() < 1e-6);
        assert_eq!(asinh(4.0), 1.0);
        assert_eq!(asinh(100.0), 1.0);
        // Faint gas comes out about twice as bright as under the exponential curve.
        let lift = asinh(0.05) / curve(0.05, ToneMap::Exponential);
        assert!(lift > 1.8 && lift < 2.6, "{lift}");
    }

    #[test]
    fn whole_images_tone_map_pixel_by_pixel() {
        let image = Image { width: 2, height: 1, pixels: vec![[0.5, 0.25, 0.0, 1.0], [2.0, 0.0, 1.0, 0.3]] };
        assert_eq!(to_rgb8(&image, &thesis()).unwrap(), vec![128, 64, 0, 255, 0, 255]);
        let bad = ToneParams { exposure: f32::NAN, ..thesis() };
        assert!(matches!(to_rgb8(&image, &bad), Err(Error::InvalidParameter { name: "exposure", .. })));
    }

    #[test]
    fn the_highlight_is_the_top_thousandth_of_the_lit_pixels() {
        // 10 000 lit pixels 1, 2, ..., 10 000 (times 1e-4), shuffled, beside a dark one: the
        // brightest hundredth are 9 901 to 10 000, whose mean is 9 950.5.
        let mut pixels = vec![[0.0f32; 4]];
        pixels.extend((1..=10_000).map(|k| [0.0, ((k * 7919) % 10_000 + 1) as f32 * 1e-4, 0.0, 1.0]));
        let image = Image { width: pixels.len() as u32, height: 1, pixels };
        let found = highlight(&image).unwrap();
        assert!((found - 0.995_05).abs() < 1e-6, "{found}");
        assert!((metering_gain(&image) - METERED_HIGHLIGHT / found).abs() < 1e-6);
        // No light: no highlight, and no gain; a faint picture is raised at most METER_RANGE.
        let dark = Image { width: 2, height: 1, pixels: vec![[0.0; 4]; 2] };
        assert_eq!((highlight(&dark), metering_gain(&dark)), (None, 1.0));
        let faint = Image { width: 1, height: 1, pixels: vec![[1e-9, 0.0, 0.0, 1.0]] };
        assert_eq!(metering_gain(&faint), METER_RANGE);
    }

    #[test]
    fn exposure_scales_the_light() {
        let double = ToneParams { exposure: 2.0, ..thesis() };
        assert_eq!(tone_pixel([0.25, 0.1, 0.0], &double), tone_pixel([0.5, 0.2, 0.0], &thesis()));
    }
}
