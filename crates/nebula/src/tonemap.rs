//! From linear light to 8-bit display values: exposure, a tone curve, and the sRGB encoding.

use crate::params::{ToneMap, ToneParams};
use crate::render::Image;

/// The sRGB transfer function (IEC 61966-2-1) for a linear value in [0, 1].
#[inline]
pub fn srgb_encode(linear: f32) -> f32 {
    if linear <= 0.003_130_8 {
        linear * 12.92
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

/// One channel from linear light to a display value in [0, 1].
#[inline]
pub fn tone(value: f32, params: &ToneParams) -> f32 {
    let v = (value * params.exposure).max(0.0);
    let mapped = match params.tone_map {
        ToneMap::Clamp => v.min(1.0),
        ToneMap::Exponential => 1.0 - (-v).exp(),
        ToneMap::Reinhard => v / (1.0 + v),
    };
    if params.srgb {
        srgb_encode(mapped)
    } else {
        mapped
    }
}

/// A display value in [0, 1] to 8 bits: round(255 v).
#[inline]
pub fn quantise(v: f32) -> u8 {
    // NaN maps to 0 rather than poisoning the image.
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// The image's rgb as 8-bit rows, top to bottom, on a black background.
pub fn to_rgb8(image: &Image, params: &ToneParams) -> Vec<u8> {
    image
        .pixels
        .iter()
        .flat_map(|p| [p[0], p[1], p[2]].map(|c| quantise(tone(c, params))))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thesis() -> ToneParams {
        crate::params::Preset::Thesis.tone_params()
    }

    #[test]
    fn thesis_output_is_rounded_clamped_linear_light() {
        let p = thesis();
        assert_eq!(quantise(tone(0.0, &p)), 0);
        assert_eq!(quantise(tone(0.5, &p)), 128);
        assert_eq!(quantise(tone(0.1, &p)), 26);
        assert_eq!(quantise(tone(1.0, &p)), 255);
        assert_eq!(quantise(tone(7.0, &p)), 255);
        assert_eq!(quantise(tone(-1.0, &p)), 0);
        assert_eq!(quantise(f32::NAN), 0);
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
            let p = ToneParams {
                exposure: 1.0,
                tone_map,
                srgb: true,
            };
            let mut last = -1.0;
            for k in 0..1000 {
                let v = tone(k as f32 * 0.01, &p);
                assert!(v >= last && v <= 1.0, "{tone_map:?} at {k}");
                last = v;
            }
        }
    }

    #[test]
    fn exposure_scales_the_light() {
        let double = ToneParams {
            exposure: 2.0,
            ..thesis()
        };
        assert_eq!(tone(0.25, &double), tone(0.5, &thesis()));
    }
}
