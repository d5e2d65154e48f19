//! Shaded samples: every look beyond baked emission dimmed alike. The slice caster's samples,
//! resampled on the planes, are shaded by the march's own per-sample function (`March::shade`;
//! in lanes `fast::x86::shade_batch_avx2`, the same bits): the elements' bands applied to the
//! interpolated depth (render-time fronts), the detail read at the sample's grid position and
//! eased in dense gas. They are blended with a transmittance per channel, as `march_body`
//! blends, so that the dust reddens what lies behind it.

use super::plan::float;
use super::resample::Vectors;
use crate::error::Result;
use crate::params::{RenderParams, THESIS_STEP};
use crate::render::Blend;
use crate::render::detail::Modulation;
use crate::render::fast::march::{March, TERMINATION};
use crate::render::fast::storage::RenderVolume;

/// Samples shaded together, one a lane (the march's batch).
pub(super) const LANES: usize = 8;

/// Floats a pixel of a row accumulates: red, green and blue, then the transmittance of each
/// channel and of the image's opacity.
pub(super) const ACCUMULATED: usize = 7;

/// The shading of a frame whose look needs it (`None` for baked emission dimmed alike, which
/// the blend casts as it is): the march's, with its factors at the thesis's step, which each
/// sample's length then scales as it scales baked emission's factors.
pub(super) fn shading<'a>(volume: &'a RenderVolume, params: &RenderParams) -> Result<Option<March<'a>>> {
    let detail = Modulation::new(params.detail)?;
    let dimmed_alike = params.channel_opacity() == [1.0; 4];
    if !volume.has_fronts() && detail.is_none() && dimmed_alike {
        return Ok(None);
    }
    let blend = Blend::for_step(THESIS_STEP);
    // As the rays caster's: with fronts the shaded samples are in the density's units,
    // otherwise in quantised units, whose scales fold into the factors.
    let (colour, alpha) = if volume.has_fronts() {
        ([blend.colour; 4], blend.alpha)
    } else {
        (volume.scale.map(|s| s * blend.colour), volume.scale[3] * blend.alpha)
    };
    Ok(Some(March {
        volume,
        // Not the factors' step: how far apart the samples may lie (`blend::Spacing`).
        step: params.step,
        colour,
        alpha: params.channel_opacity().map(|k| alpha * k),
        detail: detail.map(|m| (m, m.texels_per_voxel(volume.size))),
        front_length: params.fronts * crate::render::fronts::FRONT_LENGTH,
    }))
}

/// Where a row's samples lie on their plane, in grid coordinates: pixel a at
/// `u0 + a du` along grid axis `axes[0]`, `v` along `axes[1]` and `w` along `axes[2]`.
#[derive(Debug, Clone, Copy)]
pub(super) struct RowPlace {
    pub(super) axes: [usize; 3],
    pub(super) u0: f32,
    pub(super) du: f32,
    pub(super) v: f32,
    pub(super) w: f32,
    /// The last voxel centre, where positions clamp as the march clamps them.
    pub(super) max: f32,
}

/// One plane's samples for pixels `a0..a0 + count` of a row, blended into its accumulated
/// planes (`accumulated`, [`ACCUMULATED`] planes of `width`): each sample interpolated at `fv`
/// between the two resampled voxel rows (`lower`, `upper`, and their depths where the volume
/// has fronts), shaded (the detail read `offsets` further along w, each pixel's own), and
/// blended front to back with `march`'s factors times `share` and each pixel's `lengths`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn blend_row(
    march: &March,
    vectors: Vectors,
    (lower, upper): ([&[f32]; 4], [&[f32]; 4]),
    depths: Option<(&[f32], &[f32])>,
    fv: f32,
    place: RowPlace,
    a0: usize,
    share: f32,
    (lengths, offsets): (&[f32], &[f32]),
    accumulated: &mut [f32],
    width: usize,
) {
    let count = lengths.len();
    let colour = march.colour.map(|c| c * share);
    let alpha = march.alpha.map(|a| a * share);
    // The accumulated planes apart (red, green, blue, then the transmittances), and every loop
    // below over the pixels of one plane at a time, so that each runs in vector lanes.
    let mut rows = accumulated.chunks_exact_mut(width);
    let mut planes: [&mut [f32]; ACCUMULATED] = std::array::from_fn(|_| rows.next().expect("seven planes"));
    let mut start = 0;
    while start < count {
        let lanes = (count - start).min(LANES);
        let at = start..start + lanes;
        let mut raw = [[0.0f32; LANES]; 4];
        for (out, (near, far)) in raw.iter_mut().zip(lower.iter().zip(&upper)) {
            for ((out, &p), &q) in out.iter_mut().zip(&near[at.clone()]).zip(&far[at.clone()]) {
                *out = p + fv * (q - p);
            }
        }
        let mut depth = [0.0f32; LANES];
        if let Some((near, far)) = depths {
            for ((out, &p), &q) in depth.iter_mut().zip(&near[at.clone()]).zip(&far[at.clone()]) {
                *out = p + fv * (q - p);
            }
        }
        let (mut u, mut w) = ([0.0f32; LANES], [0.0f32; LANES]);
        for (i, (u, w)) in u.iter_mut().zip(w.iter_mut()).enumerate().take(lanes) {
            *u = (place.u0 + float(a0 + start + i) * place.du).clamp(0.0, place.max);
            *w = (place.w + offsets[start + i]).clamp(0.0, place.max);
        }
        let mut p = [[0.0f32; LANES]; 3];
        (p[place.axes[0]], p[place.axes[1]], p[place.axes[2]]) = (u, [place.v; LANES], w);
        let shaded = shade_lanes(march, vectors, &raw, &depth, &p, lanes);
        let pixels = a0 + start..a0 + start + lanes;
        let lengths = &lengths[at];
        let [red, green, blue, transmittances @ ..] = &mut planes;
        for (c, light) in [red, green, blue].into_iter().enumerate() {
            let (light, t) = (&mut light[pixels.clone()], &transmittances[c][pixels.clone()]);
            for (((light, &t), &length), &s) in light.iter_mut().zip(t).zip(lengths).zip(&shaded[c]) {
                *light += t * (colour[c] * length) * s;
            }
        }
        // Capped at 1 so that very dense gas saturates instead of overshooting.
        for (t, &k) in transmittances.iter_mut().zip(&alpha) {
            for ((t, &length), &s) in t[pixels.clone()].iter_mut().zip(lengths).zip(&shaded[3]) {
                *t -= *t * (k * length * s).min(1.0);
            }
        }
        start += lanes;
    }
}

/// The batch's samples shaded, in lanes where the level has them; the same bits either way.
#[inline(always)]
fn shade_lanes(
    march: &March,
    vectors: Vectors,
    raw: &[[f32; LANES]; 4],
    depths: &[f32; LANES],
    p: &[[f32; LANES]; 3],
    lanes: usize,
) -> [[f32; LANES]; 4] {
    #[cfg(target_arch = "x86_64")]
    if vectors != Vectors::None {
        // SAFETY: `vectors` names only what the level, which the CPU supports, has: AVX2 at least.
        return unsafe { crate::render::fast::x86::shade_batch_avx2(march, raw, depths, p) };
    }
    let _ = vectors;
    let mut out = [[0.0f32; LANES]; 4];
    for i in 0..lanes {
        let shaded = march.shade(raw.map(|c| c[i]), |_| depths[i], [p[0][i], p[1][i], p[2][i]]);
        for (channel, value) in out.iter_mut().zip(shaded) {
            channel[i] = value;
        }
    }
    out
}

/// A band's accumulated rows, fresh: no colour, every transmittance 1.
pub(super) fn clear(accumulated: &mut Vec<f32>, rows: usize, width: usize) {
    accumulated.clear();
    for _ in 0..rows {
        accumulated.extend(std::iter::repeat_n(0.0, 3 * width));
        accumulated.extend(std::iter::repeat_n(1.0, 4 * width));
    }
}

/// Whether pixel `a` of a row's accumulated planes can gain nothing more: every channel's
/// transmittance below [`TERMINATION`], where `march_body` stops.
#[inline(always)]
pub(super) fn done(accumulated: &[f32], width: usize, a: usize) -> bool {
    (3..ACCUMULATED).all(|c| accumulated[c * width + a] < TERMINATION)
}

/// A row's accumulated planes as the intermediate image's pixels: colour, and the opacity.
pub(super) fn to_pixels(accumulated: &[f32], width: usize, row: &mut [f32]) {
    for (a, pixel) in row.chunks_exact_mut(4).enumerate() {
        let at = |c: usize| accumulated[c * width + a];
        pixel.copy_from_slice(&[at(0), at(1), at(2), 1.0 - at(6)]);
    }
}

/// Where each pixel of a band's rows reads the detail along w, beyond its samples: with jitter,
/// a fraction of the samples' spacing `spacing` of its own (`render::jitter_offset` of the
/// intermediate pixel, less a half), as the rays start each ray a fraction of a step in. The
/// planes are the same for every ray, so the detail, finer than them, would otherwise alias
/// in a pattern of their own, which changed where the regions meet; dithered, it is noise,
/// as along the rays. Without jitter, none.
pub(super) fn detail_offsets(
    out: &mut Vec<f32>,
    rows: std::ops::Range<usize>,
    width: usize,
    spacing: f32,
    jitter: bool,
) {
    out.clear();
    for row in rows {
        out.extend((0..width).map(|a| {
            if jitter { (crate::render::jitter_offset(a as u32, row as u32) - 0.5) * spacing } else { 0.0 }
        }));
    }
}
