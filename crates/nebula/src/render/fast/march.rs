//! One ray's march through a [`RenderVolume`]: positions in grid coordinates, empty blocks
//! jumped over, trilinear samples blended front to back, early termination. The scalar form;
//! `x86` holds the same loop in vector registers.

use glam::Vec3;

use super::storage::{BLOCK_SHIFT, RenderVolume};
use crate::grid::intersect_cube;
use crate::render::detail::Modulation;
use crate::render::sample_count;
use crate::sys::simd::Level;

/// A ray stops once its transmittance falls below this.
pub const TERMINATION: f32 = 1.0 / 8192.0;

pub(super) struct March<'a> {
    pub(super) volume: &'a RenderVolume,
    pub(super) step: f32,
    /// Per channel: the blending factor times the quantisation step.
    pub(super) colour: [f32; 4],
    /// Per channel, then for the image's opacity: the opacity factor times the quantisation
    /// step, times the channel's [`crate::params::RenderParams::channel_opacity`].
    pub(super) alpha: [f32; 4],
    /// Render-time detail, and the texels per voxel of this volume.
    pub(super) detail: Option<(Modulation, f32)>,
    /// With render-time fronts: the detail's correlation length (`fronts::depth_shift`).
    pub(super) front_length: f32,
}

impl March<'_> {
    /// The detail's (light, opacity) factors at grid position `g`, if there is detail.
    #[inline(always)]
    fn detail_factors(&self, g: [f32; 3]) -> Option<(f32, f32)> {
        self.detail.map(|(m, texels_per_voxel)| m.factors(g.map(|c| (c + 0.5) * texels_per_voxel)))
    }

    /// Whether [`March::shade`] changes the fetched value: detail or fronts.
    #[inline(always)]
    pub(super) fn shades(&self) -> bool {
        self.detail.is_some() || self.volume.fronts.is_some()
    }

    /// A sample's fetched value `v` at grid position `g` turned into what is blended: modulated by
    /// the detail, and with fronts the bands applied to the interpolated depth, which `depth`
    /// fetches (in quantised units; the loops fetch it their own way, with the same operations
    /// in the same order). Both loops (scalar and vector) call this, so the result is the same
    /// bits.
    #[inline(always)]
    pub(super) fn shade(&self, v: [f32; 4], depth: impl FnOnce(&[u16]) -> f32, g: [f32; 3]) -> [f32; 4] {
        self.shade_with(v, depth, self.detail_factors(g))
    }

    /// [`March::shade`] with the detail's factors already found (by [`March::detail_factors`] or
    /// its lanes' twin in `x86`).
    #[inline(always)]
    pub(super) fn shade_with(
        &self,
        v: [f32; 4],
        depth: impl FnOnce(&[u16]) -> f32,
        detail: Option<(f32, f32)>,
    ) -> [f32; 4] {
        let neutral = v[3] * self.volume.scale[3];
        let detail = detail.map(|factors| crate::render::detail::damped_in_dense_gas(factors, neutral));
        match &self.volume.fronts {
            None => match detail {
                Some((light, opacity)) => [v[0] * light, v[1] * light, v[2] * light, v[3] * opacity],
                None => v,
            },
            Some(fronts) => {
                let scale = self.volume.scale;
                let rho = [v[0] * scale[0], v[1] * scale[1], v[2] * scale[2], v[3] * scale[3]];
                let x = depth(&fronts.depths) * fronts.depth_scale;
                crate::render::fronts::shade(&fronts.bands, rho, x, detail, self.front_length)
            }
        }
    }
}

impl March<'_> {
    /// Where a ray's samples lie, in grid coordinates; `None` when it misses the cube.
    pub(super) fn setup(&self, origin: Vec3, dir: Vec3, offset: f32) -> Option<RaySetup> {
        let (t_near, t_far) = intersect_cube(origin, dir)?;
        let t0 = t_near.max(0.0);
        if !(t0 < t_far && t0.is_finite() && t_far.is_finite()) {
            return None;
        }
        let samples = sample_count(t_far - t0, self.step, offset);
        let half = self.volume.size as f32 * 0.5;
        // Grid coordinates, where voxel centres sit at integers, of the entry and of one step.
        let entry = origin + dir * t0;
        Some(RaySetup {
            g0: entry * half + Vec3::splat(half - 0.5),
            dg: dir * (self.step * half),
            offset,
            samples,
        })
    }

    /// Marches a tile's rays (`None` for a ray that misses the cube): each pixel and the samples
    /// it evaluated (for cycles per sample), into `out`. The vector levels march the tile's rays
    /// together ([`super::x86::TileRay`]); each ray's result is what it would be alone.
    pub(super) fn tile(&self, level: Level, rays: &[Option<RaySetup>], out: &mut [([f32; 4], u32)]) {
        #[cfg(target_arch = "x86_64")]
        if matches!(level, Level::Avx512 | Level::Avx2) && level.is_supported() {
            let mut marching: Vec<super::x86::TileRay> =
                rays.iter().flatten().map(|&ray| super::x86::TileRay::new(ray)).collect();
            match level {
                // SAFETY: the level is supported by this CPU (checked).
                Level::Avx512 => unsafe { super::x86::march_avx512(self, &mut marching) },
                // SAFETY: as above.
                _ => unsafe { super::x86::march_avx2(self, &mut marching) },
            }
            let mut results = marching.iter().map(super::x86::TileRay::result);
            for (ray, pixel) in rays.iter().zip(out.iter_mut()) {
                *pixel = match ray {
                    Some(_) => results.next().expect("one result a ray"),
                    None => ([0.0; 4], 0),
                };
            }
            return;
        }
        for (ray, pixel) in rays.iter().zip(out.iter_mut()) {
            *pixel = ray.map_or(([0.0; 4], 0), |ray| {
                march_body(self, ray.g0, ray.dg, ray.offset, ray.samples, trilinear_scalar)
            });
        }
    }
}

/// One ray's samples: `samples` of them at grid positions g0 + (k + offset) dg.
#[derive(Debug, Clone, Copy)]
pub(super) struct RaySetup {
    pub(super) g0: Vec3,
    pub(super) dg: Vec3,
    pub(super) offset: f32,
    pub(super) samples: u32,
}

/// The voxel data a sample reads: the storage index of its lower corner and its fractions.
#[derive(Clone, Copy)]
pub(super) struct Corner {
    pub(super) base: usize,
    pub(super) f: [f32; 3],
}

/// Marches one ray: `samples` samples at grid positions g0 + (k + offset) dg. Returns the pixel
/// and how many samples were evaluated (not skipped as empty, not past termination).
#[inline(always)]
pub(super) fn march_body(
    march: &March,
    g0: Vec3,
    dg: Vec3,
    offset: f32,
    samples: u32,
    fetch: impl Fn(&RenderVolume, Corner) -> [f32; 4],
) -> ([f32; 4], u32) {
    let volume = march.volume;
    let n = volume.size;
    let max = (n - 1) as f32;
    let last = n - 2;
    let (sy, sz) = (volume.stride_y, volume.stride_z);
    let [cr, cg, cb, _] = march.colour;
    let alpha = march.alpha;
    let (mut r, mut g, mut b) = (0.0f32, 0.0f32, 0.0f32);
    // Per channel, then the image's: the dust may dim the channels differently.
    let mut transmittance = [1.0f32; 4];
    let mut k = 0u32;
    let mut evaluated = 0u32;
    while k < samples {
        let t = k as f32 + offset;
        let (px, py, pz) = (
            (g0.x + dg.x * t).clamp(0.0, max),
            (g0.y + dg.y * t).clamp(0.0, max),
            (g0.z + dg.z * t).clamp(0.0, max),
        );
        // Clamped coordinates are >= 0, so truncation is the floor.
        let (ix, iy, iz) = ((px as usize).min(last), (py as usize).min(last), (pz as usize).min(last));
        if volume.block_empty([ix, iy, iz]) {
            k = next_sample_after_block(volume, [ix, iy, iz], g0, dg, offset, k);
            continue;
        }
        let corner =
            Corner { base: ix + sy * iy + sz * iz, f: [px - ix as f32, py - iy as f32, pz - iz as f32] };
        let mut v = fetch(volume, corner);
        evaluated += 1;
        if march.shades() {
            v = march.shade(v, |depths| depth_scalar(depths, volume, corner), [px, py, pz]);
        }
        r += transmittance[0] * (cr * v[0]);
        g += transmittance[1] * (cg * v[1]);
        b += transmittance[2] * (cb * v[2]);
        // Capped at 1 so that very dense gas saturates instead of overshooting.
        for (t, a) in transmittance.iter_mut().zip(alpha) {
            *t -= *t * (a * v[3]).min(1.0);
        }
        if transmittance.iter().all(|&t| t < TERMINATION) {
            break;
        }
        k += 1;
    }
    ([r, g, b, 1.0 - transmittance[3]], evaluated)
}

/// The first sample index past the empty block holding `cell`, at least k + 1. Conservative:
/// it never passes a sample that lies outside the block.
pub(super) fn next_sample_after_block(
    volume: &RenderVolume,
    cell: [usize; 3],
    g0: Vec3,
    dg: Vec3,
    offset: f32,
    k: u32,
) -> u32 {
    let n = volume.size;
    let mut exit = f32::INFINITY;
    for a in 0..3 {
        let block = cell[a] >> BLOCK_SHIFT;
        // Positions whose clamped cell lies in this block: [8b, 8b + 8), open-ended at the edges.
        let bound = if dg[a] > 0.0 {
            let hi = (block + 1) << BLOCK_SHIFT;
            if hi > n - 2 {
                continue;
            }
            hi as f32
        } else if dg[a] < 0.0 {
            let lo = block << BLOCK_SHIFT;
            if lo == 0 {
                continue;
            }
            lo as f32
        } else {
            continue;
        };
        exit = exit.min((bound - g0[a]) / dg[a] - offset);
    }
    // A sample index below exit - margin is inside the block by a safe margin.
    let next = (exit - 1e-3).ceil();
    if next.is_finite() && next > k as f32 {
        (next.min(u32::MAX as f32) as u32).max(k + 1)
    } else if exit.is_infinite() {
        u32::MAX
    } else {
        k + 1
    }
}

/// Trilinear sample in quantised units: z, then y, then x, as the vector versions do.
#[inline(always)]
pub(super) fn trilinear_scalar(volume: &RenderVolume, at: Corner) -> [f32; 4] {
    let (sy, sz) = (volume.stride_y, volume.stride_z);
    let cell = &volume.voxels[at.base..at.base + sz + sy + 2];
    let v = |k: usize| cell[k].map(f32::from);
    let [fx, fy, fz] = at.f;
    let lerp =
        |a: [f32; 4], b: [f32; 4], t: f32| -> [f32; 4] { std::array::from_fn(|c| a[c] + t * (b[c] - a[c])) };
    // Rows (x, x+1) at (y, z), (y+1, z), (y, z+1), (y+1, z+1).
    let z0 = lerp(v(0), v(sz), fz);
    let z1 = lerp(v(1), v(sz + 1), fz);
    let z2 = lerp(v(sy), v(sy + sz), fz);
    let z3 = lerp(v(sy + 1), v(sy + sz + 1), fz);
    let y0 = lerp(z0, z2, fy);
    let y1 = lerp(z1, z3, fy);
    lerp(y0, y1, fx)
}

/// Trilinear depth in quantised units, blended as [`trilinear_scalar`] blends.
#[inline(always)]
fn depth_scalar(depths: &[u16], volume: &RenderVolume, at: Corner) -> f32 {
    let (sy, sz) = (volume.stride_y, volume.stride_z);
    let cell = &depths[at.base..at.base + sz + sy + 2];
    let v = |k: usize| f32::from(cell[k]);
    let [fx, fy, fz] = at.f;
    let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
    let z0 = lerp(v(0), v(sz), fz);
    let z1 = lerp(v(1), v(sz + 1), fz);
    let z2 = lerp(v(sy), v(sy + sz), fz);
    let z3 = lerp(v(sy + 1), v(sy + sz + 1), fz);
    lerp(lerp(z0, z2, fy), lerp(z1, z3, fy), fx)
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;
    use crate::grid::{Emission, Volume};
    use crate::render::Blend;

    /// Marches the ray along the cube's axis through uniform gas, counting the samples read.
    fn samples_read(alpha_density: f32) -> (u32, u32, [f32; 4]) {
        let n = 16;
        let voxels = vec![[0.5, 0.5, 0.5, alpha_density]; n * n * n];
        let volume = RenderVolume::new(&Emission(Volume::from_voxels(n, voxels).unwrap())).unwrap();
        let step = crate::params::THESIS_STEP;
        let blend = Blend::for_step(step);
        let march = March {
            volume: &volume,
            step,
            colour: volume.scale.map(|s| s * blend.colour),
            alpha: [volume.scale[3] * blend.alpha; 4],
            detail: None,
            front_length: 0.0,
        };
        let ray = march.setup(Vec3::new(0.0, 0.0, 3.0), Vec3::NEG_Z, 0.5).unwrap();
        let read = Cell::new(0u32);
        let (pixel, evaluated) = march_body(&march, ray.g0, ray.dg, ray.offset, ray.samples, |v, at| {
            read.set(read.get() + 1);
            trilinear_scalar(v, at)
        });
        assert_eq!(evaluated, read.get(), "the count is of the samples fetched");
        (read.get(), ray.samples, pixel)
    }

    #[test]
    fn dense_gas_stops_the_ray_once_it_is_opaque() {
        // Opacity 0.02 * 40 = 0.8 per sample: the transmittance is 0.2^k, below 1/8192 after
        // k = 6 samples (0.2^6 = 6.4e-5), against 200 samples across the cube.
        let (read, samples, pixel) = samples_read(40.0);
        assert_eq!(samples, 200);
        assert_eq!(read, 6, "early termination reads 6 samples");
        assert!(1.0 - pixel[3] < TERMINATION);
        // Thin gas never gets there: every sample is read.
        let (read, samples, _) = samples_read(0.1);
        assert_eq!(read, samples);
    }
}
