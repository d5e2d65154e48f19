//! Where a ray's samples lie and how much each adds: the step-scaled blending factors, the
//! midpoint sample count and the per-pixel jitter. Shared by every caster (reference, fast, GPU).

use crate::params::THESIS_STEP;

/// Colour factor per sample at the thesis's step.
pub const COLOUR_PER_STEP: f32 = 0.016;
/// Opacity factor per sample at the thesis's step.
pub const ALPHA_PER_STEP: f32 = 0.02;

/// The blending factors for a step `s`: the thesis's, scaled so that a finer step keeps the
/// brightness. Every caster (reference, fast, GPU) takes them from here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blend {
    /// Multiplies the sample's colour.
    pub colour: f32,
    /// Multiplies the sample's opacity.
    pub alpha: f32,
}

impl Blend {
    /// The factors for a step of `step` cube units.
    pub fn for_step(step: f32) -> Self {
        let ratio = step / THESIS_STEP;
        Blend { colour: COLOUR_PER_STEP * ratio, alpha: ALPHA_PER_STEP * ratio }
    }
}

/// How many k >= 0 have (k + offset) step < length.
pub fn sample_count(length: f32, step: f32, offset: f32) -> u32 {
    let mut k = ((length / step - offset).ceil().max(0.0)).min(u32::MAX as f32) as u32;
    while k > 0 && ((k - 1) as f32 + offset) * step >= length {
        k -= 1;
    }
    while k < u32::MAX && ((k as f32 + offset) * step) < length {
        k += 1;
    }
    k
}

/// The per-pixel start offset of jittered sampling: a hash of the pixel, fixed, so that renders
/// stay deterministic. 32-bit integer arithmetic only, so that the GPU shader computes the same
/// offsets (`shaders/render.wgsl`, `jitter_offset`).
#[inline]
pub fn jitter_offset(i: u32, j: u32) -> f32 {
    // Two rounds of the "lowbias32" integer hash (Wellons) over the pixel's coordinates.
    let mut h = i.wrapping_mul(0x9e37_79b9) ^ j.wrapping_mul(0x85eb_ca6b).rotate_left(16);
    for _ in 0..2 {
        h ^= h >> 16;
        h = h.wrapping_mul(0x7feb_352d);
        h ^= h >> 15;
        h = h.wrapping_mul(0x846c_a68b);
        h ^= h >> 16;
    }
    (h >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_counts_follow_the_midpoint_rule() {
        assert_eq!(sample_count(2.0, 0.01, 0.5), 200);
        assert_eq!(sample_count(1.0045, 0.01, 0.5), 100);
        assert_eq!(sample_count(1.0055, 0.01, 0.5), 101);
        assert_eq!(sample_count(0.004, 0.01, 0.5), 0);
        assert_eq!(sample_count(0.0051, 0.01, 0.5), 1);
    }

    #[test]
    fn jitter_offsets_cover_the_unit_interval() {
        let offsets: Vec<f32> = (0..64).flat_map(|j| (0..64).map(move |i| jitter_offset(i, j))).collect();
        assert!(offsets.iter().all(|o| (0.0..1.0).contains(o)));
        let mean = offsets.iter().sum::<f32>() / offsets.len() as f32;
        assert!((mean - 0.5).abs() < 0.02);
        let low = offsets.iter().filter(|&&o| o < 0.1).count();
        assert!((300..520).contains(&low), "{low} of 4096 below 0.1");
    }
}
