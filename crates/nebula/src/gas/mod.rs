//! Gas generation: four octave-summed noise fields, normalised, clipped and faded.
//!
//! Hydrogen, oxygen and sulfur are normalised to [0, 1] over the grid. The neutral gas keeps its
//! sign until negative values are clipped to 0 (the holes and cavities blown by the ionized gas),
//! then is divided by its maximum. Every channel is then faded with distance from the centre and
//! multiplied by its density scale.

use rayon::prelude::*;

use crate::error::Result;
pub mod grid_fbm;
pub mod noise;

use crate::grid::{Density, EMPTY_RANGES, Ranges, Volume, channel, merge_ranges, slice_ranges, voxel_centre};
use crate::params::GasParams;
use crate::sys::progress::{Progress, Stage};
use crate::sys::simd::{self, Level};
use grid_fbm::{GridFbm, Scratch};
use noise::{Fbm, Ridges, SplitMix64, octave_count};

/// The seed of one channel's noise field, derived from the nebula's seed.
pub fn channel_seed(seed: u64, channel: usize) -> u64 {
    // Mix the seed fully before adding the channel, so that no two (seed, channel) pairs
    // collide by a simple relation between seeds.
    let mixed = SplitMix64::new(seed).next_u64();
    SplitMix64::new(mixed.wrapping_add(channel as u64)).next_u64()
}

/// The spherical fade: 1 at the centre, 0 at `radius` and beyond, easing between with a
/// smoothstep in the squared distance, which keeps the core dense and the rim soft.
#[inline]
pub fn fade(distance: f32, radius: f32) -> f32 {
    let v = (distance / radius).min(1.0).powi(2);
    1.0 - v * v * (3.0 - 2.0 * v)
}

/// Generates the gas densities with the fast grid evaluator at the active SIMD level.
/// Deterministic: the same parameters give the same bits whatever the number of threads or the
/// SIMD level.
pub fn generate(params: &GasParams, progress: &dyn Progress) -> Result<Density> {
    generate_at(params, simd::active(), progress)
}

/// [`generate`] at a given SIMD level (one the CPU supports; others fall back to scalar).
pub fn generate_at(params: &GasParams, level: Level, progress: &dyn Progress) -> Result<Density> {
    params.validate()?;
    let n = params.size;
    // The volume first: a size that cannot be had is refused before anything else is built.
    let mut volume = Volume::try_zeroed(n)?;
    let fields = channel_fields(params);
    let grids: Vec<GridFbm> = fields.iter().map(|f| GridFbm::new(f, n, params.base_frequency)).collect();
    let coupling = Coupling::new(params.coupling);
    progress.start(Stage::Generate, passes(params) * n as u64);
    // The channel ranges are taken while each slice is still in cache.
    let range = volume
        .voxels_mut()
        .par_chunks_mut(n * n)
        .enumerate()
        .map_init(SliceScratch::default, |scratch, (z, slice)| {
            let range = raw_slice(&grids, coupling, z, slice, scratch, level);
            progress.advance(1);
            range
        })
        .reduce(|| EMPTY_RANGES, merge_ranges);
    if params.warp > 0.0 {
        let displacement = warp_fields(params).map(|f| GridFbm::new(&f, n, params.base_frequency));
        let (warped, range) = warp(&volume, params.warp, progress, |z, planes, scratch| {
            for (plane, grid) in planes.iter_mut().zip(&displacement) {
                grid.slice(z, plane, scratch, level);
            }
        })?;
        return finish(warped, range, params, progress);
    }
    finish(volume, range, params, progress)
}

/// One thread's scratch for making slices: the octave sums' and one channel's plane.
#[derive(Debug, Default)]
pub struct SliceScratch {
    sums: Scratch,
    plane: Vec<f32>,
}

/// Slice z of the raw octave sums, coupled (the first pass of [`generate_at`]), into `slice`;
/// returns its channel ranges, taken while the slice is in cache.
fn raw_slice(
    grids: &[GridFbm],
    coupling: Coupling,
    z: usize,
    slice: &mut [[f32; 4]],
    scratch: &mut SliceScratch,
    level: Level,
) -> Ranges {
    scratch.plane.resize(slice.len(), 0.0);
    for (c, grid) in grids.iter().enumerate() {
        grid.slice(z, &mut scratch.plane, &mut scratch.sums, level);
        for (voxel, &v) in slice.iter_mut().zip(scratch.plane.iter()) {
            voxel[c] = v;
        }
    }
    for voxel in slice.iter_mut() {
        *voxel = coupling.apply(*voxel);
    }
    slice_ranges(slice)
}

/// The gas made one z slice at a time, for volumes too large to hold whole: the same voxels, bit
/// for bit, as [`generate_at`] makes (without a warp, which reads the raw sums at displaced
/// points and so needs them whole). Making it takes one pass over the slices, for the channels'
/// ranges; each [`DensitySlices::slice`] then evaluates the noise of its slice again.
#[derive(Debug)]
pub struct DensitySlices {
    size: usize,
    grids: Vec<GridFbm>,
    coupling: Coupling,
    level: Level,
    finish: Finish,
}

impl DensitySlices {
    /// The gas of `params` (whose warp must be 0) at the active SIMD level.
    pub fn new(params: &GasParams, progress: &dyn Progress) -> Result<Self> {
        Self::new_at(params, simd::active(), progress)
    }

    /// [`DensitySlices::new`] at a given SIMD level.
    pub fn new_at(params: &GasParams, level: Level, progress: &dyn Progress) -> Result<Self> {
        params.validate()?;
        if params.warp > 0.0 {
            return Err(crate::Error::invalid("warp", "0 to make the gas slice by slice", params.warp));
        }
        let n = params.size;
        let grids: Vec<GridFbm> =
            channel_fields(params).iter().map(|f| GridFbm::new(f, n, params.base_frequency)).collect();
        let coupling = Coupling::new(params.coupling);
        progress.start(Stage::Generate, n as u64);
        let range = (0..n)
            .into_par_iter()
            .map_init(
                || (SliceScratch::default(), vec![[0.0f32; 4]; n * n]),
                |(scratch, slice), z| {
                    let range = raw_slice(&grids, coupling, z, slice, scratch, level);
                    progress.advance(1);
                    range
                },
            )
            .reduce(|| EMPTY_RANGES, merge_ranges);
        progress.finish();
        Ok(DensitySlices { size: n, grids, coupling, level, finish: Finish::new(range, params) })
    }

    /// Voxels per side.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Slice z of the densities (n^2 voxels, x fastest) into `out`.
    pub fn slice(&self, z: usize, out: &mut [[f32; 4]], scratch: &mut SliceScratch) {
        raw_slice(&self.grids, self.coupling, z, out, scratch, self.level);
        self.finish.slice(z, out);
    }
}

/// From raw octave sums to densities, voxel by voxel: normalise, clip, fade, scale.
#[derive(Debug)]
struct Finish {
    size: usize,
    /// Per channel, the offset and the factor that map its range to [0, 1].
    normalise: [(f32, f32); 4],
    contrast: Contrast,
    scale: [f32; 4],
    fade_radius: f32,
}

impl Finish {
    fn new(range: Ranges, params: &GasParams) -> Self {
        let normalise: [(f32, f32); 4] = std::array::from_fn(|c| {
            let (lo, hi) = range[c];
            if c == channel::NEUTRAL {
                // Clip first, then scale the surviving gas to a peak of 1.
                (0.0, if hi > 0.0 { 1.0 / hi } else { 0.0 })
            } else {
                (lo, if hi > lo { 1.0 / (hi - lo) } else { 0.0 })
            }
        });
        Finish {
            size: params.size,
            normalise,
            contrast: Contrast::new(params.contrast),
            scale: params.density_scale,
            fade_radius: params.fade_radius,
        }
    }

    /// Slice z, raw sums in, densities out.
    fn slice(&self, z: usize, slice: &mut [[f32; 4]]) {
        let n = self.size;
        let pz = voxel_centre(z, n);
        for (y, row) in slice.chunks_exact_mut(n).enumerate() {
            let py = voxel_centre(y, n);
            for (x, voxel) in row.iter_mut().enumerate() {
                let px = voxel_centre(x, n);
                let f = fade((px * px + py * py + pz * pz).sqrt(), self.fade_radius);
                for ((v, (offset, inv)), scale) in voxel.iter_mut().zip(self.normalise).zip(self.scale) {
                    *v = self.contrast.apply(((*v - offset) * inv).max(0.0)) * f * scale;
                }
            }
        }
    }
}

/// How many passes over the slices generation makes: the octave sums, the warp if any, and the
/// finish.
fn passes(params: &GasParams) -> u64 {
    if params.warp > 0.0 { 3 } else { 2 }
}

/// The octaves of the displacement fields: smooth, so that the warp bends the gas rather than
/// tearing it.
pub const WARP_OCTAVES: usize = 2;

/// The three displacement fields of the warp (x, y and z), seeded apart from the four channels.
pub fn warp_fields(params: &GasParams) -> [Fbm; 3] {
    std::array::from_fn(|a| Fbm::new(channel_seed(params.seed, 4 + a), WARP_OCTAVES))
}

/// Where a voxel at `p` (cube coordinates) reads its octave sums under a warp of `amount`, for a
/// displacement field value `d`: `p + amount d`, kept inside the cube. `shaders/generate.wgsl`'s
/// `warped` is its twin.
#[inline]
pub fn warp_target(p: glam::Vec3, d: glam::Vec3, amount: f32) -> glam::Vec3 {
    (p + d * amount).clamp(glam::Vec3::splat(-1.0), glam::Vec3::ONE)
}

/// The octave sums `raw` read at every voxel's warped position, trilinearly
/// ([`Volume::sample`]); `displacement(z, planes, scratch)` fills the three displacement planes of
/// slice z. Also returns the channel ranges of the result.
fn warp(
    raw: &Volume,
    amount: f32,
    progress: &dyn Progress,
    displacement: impl Fn(usize, &mut [Vec<f32>; 3], &mut Scratch) + Sync,
) -> Result<(Volume, Ranges)> {
    let n = raw.size();
    let mut warped = Volume::try_zeroed(n)?;
    let range = warped
        .voxels_mut()
        .par_chunks_mut(n * n)
        .enumerate()
        .map_init(
            || (Scratch::default(), std::array::from_fn(|_| vec![0.0f32; n * n])),
            |(scratch, planes), (z, slice)| {
                displacement(z, planes, scratch);
                for (i, voxel) in slice.iter_mut().enumerate() {
                    let p = raw.centre(i % n, i / n, z);
                    let d = glam::Vec3::new(planes[0][i], planes[1][i], planes[2][i]);
                    *voxel = raw.sample(warp_target(p, d, amount)).to_array();
                }
                progress.advance(1);
                slice_ranges(slice)
            },
        )
        .reduce(|| EMPTY_RANGES, merge_ranges);
    Ok((warped, range))
}

/// The reference: every voxel's octave sum evaluated point by point with [`Fbm::sample`].
/// Slow; kept to check the fast path against.
pub fn generate_reference(params: &GasParams, progress: &dyn Progress) -> Result<Density> {
    params.validate()?;
    let n = params.size;
    let fields = channel_fields(params);
    let mut volume = Volume::try_zeroed(n)?;
    let coupling = Coupling::new(params.coupling);
    progress.start(Stage::Generate, passes(params) * n as u64);
    // Noise coordinates are in units of the base wavelength: the cube spans `base_frequency` of them.
    let to_noise = |i: usize| (i as f32 + 0.5) / n as f32 * params.base_frequency;
    volume.voxels_mut().par_chunks_mut(n * n).enumerate().for_each(|(z, slice)| {
        let nz = to_noise(z);
        for (y, row) in slice.chunks_exact_mut(n).enumerate() {
            let ny = to_noise(y);
            for (x, voxel) in row.iter_mut().enumerate() {
                let p = [to_noise(x), ny, nz];
                *voxel = coupling.apply(std::array::from_fn(|c| fields[c].sample(p)));
            }
        }
        progress.advance(1);
    });
    if params.warp > 0.0 {
        let displacement = warp_fields(params);
        let (warped, range) = warp(&volume, params.warp, progress, |z, planes, _| {
            for i in 0..n * n {
                let p = [to_noise(i % n), to_noise(i / n), to_noise(z)];
                for (plane, field) in planes.iter_mut().zip(&displacement) {
                    plane[i] = field.sample(p);
                }
            }
        })?;
        return finish(warped, range, params, progress);
    }
    let range = volume.channel_range();
    finish(volume, range, params, progress)
}

fn channel_fields(params: &GasParams) -> [Fbm; 4] {
    let octaves = octave_count(params.size, params.base_frequency);
    std::array::from_fn(|c| {
        Fbm::new(channel_seed(params.seed, c), octaves)
            .with_gain(params.gain)
            .with_ridges(Ridges::new(params.ridges))
    })
}

/// From raw octave sums to densities: normalise, clip, fade, scale.
fn finish(mut volume: Volume, range: Ranges, params: &GasParams, progress: &dyn Progress) -> Result<Density> {
    let n = params.size;
    let finish = Finish::new(range, params);
    volume.voxels_mut().par_chunks_mut(n * n).enumerate().for_each(|(z, slice)| {
        finish.slice(z, slice);
        progress.advance(1);
    });
    progress.finish();
    Ok(Density(volume))
}

/// The density contrast `v exp(c (v - 1/2))` of [`GasParams::contrast`]; the identity for 0.
/// `shaders/generate.wgsl`'s `contrast` is its twin.
#[derive(Debug, Clone, Copy)]
pub struct Contrast {
    c: f32,
}

impl Contrast {
    /// The curve for contrast `c` (>= 0).
    pub fn new(c: f32) -> Self {
        Contrast { c }
    }

    /// The curve at a normalised density `v` >= 0: 0 stays 0 and 1/2 stays 1/2.
    #[inline]
    pub fn apply(self, v: f32) -> f32 {
        if self.c > 0.0 { v * (self.c * (v - 0.5)).exp() } else { v }
    }
}

/// The coupling of [`GasParams::coupling`]: each raw octave sum moved a fraction m of the way
/// toward hydrogen's, `v (1 - m) + v_H m`; the identity for 0. `shaders/generate.wgsl`'s `couple`
/// is its twin.
#[derive(Debug, Clone, Copy)]
pub struct Coupling {
    m: f32,
}

impl Coupling {
    /// The coupling of strength `m` in [0, 1].
    pub fn new(m: f32) -> Self {
        Coupling { m }
    }

    /// One voxel's four raw octave sums, coupled.
    #[inline]
    pub fn apply(self, v: [f32; 4]) -> [f32; 4] {
        if self.m == 0.0 {
            return v;
        }
        let shared = v[channel::HYDROGEN];
        // This form is exact at both ends: m = 1 gives the shared value itself.
        std::array::from_fn(|c| v[c] * (1.0 - self.m) + shared * self.m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sys::progress::Silent;

    fn small(seed: u64) -> Density {
        generate(&GasParams { size: 32, seed, ..GasParams::default() }, &Silent).unwrap()
    }

    #[test]
    fn channels_lie_in_unit_range() {
        let d = small(1);
        for (c, (lo, hi)) in d.0.channel_range().into_iter().enumerate() {
            assert!(lo >= 0.0 && hi <= 1.0, "channel {c}: [{lo}, {hi}]");
            assert!(hi > 0.3, "channel {c} is nearly empty: max {hi}");
        }
    }

    #[test]
    fn neutral_gas_has_holes() {
        let d = small(2);
        let inside: Vec<[f32; 4]> = (0..32usize.pow(3))
            .filter(|&i| {
                let (x, y, z) = (i % 32, i / 32 % 32, i / 1024);
                d.0.centre(x, y, z).length() < 0.8
            })
            .map(|i| d.0.voxels()[i])
            .collect();
        let zeros = inside.iter().filter(|v| v[channel::NEUTRAL] == 0.0).count();
        let fraction = zeros as f64 / inside.len() as f64;
        assert!((0.2..0.8).contains(&fraction), "{fraction} of the core has no neutral gas");
        // The elements are only zero where the normalised minimum falls, a handful of voxels.
        let element_zeros = inside.iter().filter(|v| v[channel::HYDROGEN] == 0.0).count();
        assert!(element_zeros <= 1);
    }

    #[test]
    fn corners_are_dark() {
        let d = small(3);
        let n = 32;
        for &(x, y, z) in &[(0, 0, 0), (n - 1, 0, 0), (0, n - 1, n - 1), (n - 1, n - 1, n - 1)] {
            assert_eq!(d.0.voxel(x, y, z), [0.0; 4]);
        }
    }

    #[test]
    fn channels_are_decorrelated() {
        // At 8 cycles across the cube there are enough independent features for the sample
        // correlation to mean something; identical or shifted fields would correlate near 1.
        let n = 32;
        let mut worst = 0.0f64;
        for seed in 0..4 {
            let d =
                generate(&GasParams { size: n, seed, base_frequency: 8.0, ..GasParams::default() }, &Silent)
                    .unwrap();
            // The shared fade correlates every channel with every other; divide it out.
            let residual = |c: usize| -> Vec<f64> {
                (0..n * n * n)
                    .filter_map(|i| {
                        let f = fade(d.0.centre(i % n, i / n % n, i / (n * n)).length(), 1.0);
                        (f > 0.5).then(|| f64::from(d.0.voxels()[i][c] / f))
                    })
                    .collect()
            };
            let residuals: Vec<Vec<f64>> = (0..4).map(residual).collect();
            for a in 0..4 {
                for b in a + 1..4 {
                    worst = worst.max(correlation(&residuals[a], &residuals[b]).abs());
                }
            }
        }
        assert!(worst < 0.3, "channels correlate: |r| up to {worst}");
    }

    #[test]
    fn full_coupling_puts_every_element_in_hydrogens_gas() {
        let params = GasParams { size: 24, seed: 4, coupling: 1.0, ..GasParams::default() };
        let d = generate(&params, &Silent).unwrap();
        let (mut neutral_where_dense, mut dense) = (0usize, 0usize);
        for v in d.0.voxels() {
            // The same octave sum, normalised the same way: the same bits.
            assert_eq!(
                (v[channel::OXYGEN], v[channel::SULFUR]),
                (v[channel::HYDROGEN], v[channel::HYDROGEN])
            );
            // The neutral gas is hydrogen's field clipped at zero: only its denser part.
            if v[channel::NEUTRAL] > 0.0 {
                neutral_where_dense += 1;
                assert!(v[channel::HYDROGEN] > 0.0);
            }
            dense += usize::from(v[channel::HYDROGEN] > 0.6);
        }
        assert!(neutral_where_dense > 0 && dense > 0);
        // Half-way coupling correlates the channels without making them equal.
        let half = generate(&GasParams { coupling: 0.5, ..params.clone() }, &Silent).unwrap();
        let differ = half.0.voxels().iter().filter(|v| v[channel::OXYGEN] != v[channel::HYDROGEN]).count();
        assert!(differ > half.0.voxels().len() / 2);
        // Zero coupling is the thesis's gas, bit for bit.
        let zero = generate(&GasParams { coupling: 0.0, ..params.clone() }, &Silent).unwrap();
        let plain = generate(&GasParams { size: 24, seed: 4, ..GasParams::default() }, &Silent).unwrap();
        assert_eq!(zero.0.voxels(), plain.0.voxels());
    }

    #[test]
    fn fast_path_matches_the_reference() {
        for &(size, base_frequency) in &[(24usize, 3.0f32), (33, 2.0), (16, 8.0)] {
            let params = GasParams {
                size,
                seed: 21,
                base_frequency,
                gain: 0.7,
                contrast: 2.0,
                coupling: 0.5,
                ridges: 0.7,
                warp: 0.15,
                ..GasParams::default()
            };
            let fast = generate(&params, &Silent).unwrap();
            let reference = generate_reference(&params, &Silent).unwrap();
            let worst = fast
                .0
                .voxels()
                .iter()
                .zip(reference.0.voxels())
                .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
                .fold(0.0f32, f32::max);
            // Octave sums agree to ~1e-6 before normalisation; dividing by a range of ~1.5
            // keeps that order.
            assert!(worst < 1e-5, "size {size}: differs by {worst}");
        }
    }

    #[test]
    fn the_gain_weighs_the_fine_octaves() {
        // Octave k's amplitude is gain^k: the sum at a point is the octaves' values so weighted.
        let fbm = Fbm::new(3, 4).with_gain(0.8);
        let p = [0.37f32, 1.21, 2.05];
        let by_hand: f32 = (0..4)
            .map(|k| {
                let f = (1u32 << k) as f32;
                let o = fbm.offsets()[k];
                0.8f32.powi(k as i32) * fbm.noise().sample(p[0] * f + o[0], p[1] * f + o[1], p[2] * f + o[2])
            })
            .sum();
        assert!((fbm.sample(p) - by_hand).abs() < 1e-6);
        // A higher gain puts more of the variance in fine detail: neighbouring voxels differ more,
        // relative to how much the field varies overall.
        let roughness = |gain: f32| {
            let params = GasParams { size: 48, seed: 6, base_frequency: 2.0, gain, ..GasParams::default() };
            let d = generate(&params, &Silent).unwrap();
            let h: Vec<f64> = d.0.voxels().iter().map(|v| f64::from(v[0])).collect();
            let mean = h.iter().sum::<f64>() / h.len() as f64;
            let spread = (h.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / h.len() as f64).sqrt();
            let step = h.windows(2).map(|w| (w[0] - w[1]).abs()).sum::<f64>() / (h.len() - 1) as f64;
            step / spread
        };
        let (smooth, rough) = (roughness(0.5), roughness(0.9));
        assert!(rough > 1.3 * smooth, "{rough} vs {smooth}");
    }

    #[test]
    fn contrast_keeps_zero_and_the_middle_and_steepens_the_rest() {
        let c = Contrast::new(4.0);
        assert_eq!(c.apply(0.0), 0.0);
        assert_eq!(c.apply(0.5), 0.5);
        assert!((c.apply(1.0) - 2f32.exp()).abs() < 1e-5);
        assert!((c.apply(0.25) - 0.25 * (-1f32).exp()).abs() < 1e-6);
        assert_eq!(Contrast::new(0.0).apply(0.3), 0.3);
        // In the volume: the densest gas far denser, the thinnest thinner, zero still zero.
        let flat = generate(&GasParams { size: 24, seed: 2, ..GasParams::default() }, &Silent).unwrap();
        let steep =
            generate(&GasParams { size: 24, seed: 2, contrast: 4.0, ..GasParams::default() }, &Silent)
                .unwrap();
        for (a, b) in flat.0.voxels().iter().zip(steep.0.voxels()) {
            for c in 0..4 {
                assert_eq!(a[c] == 0.0, b[c] == 0.0);
            }
        }
        let peak = |d: &Density| d.0.channel_range()[0].1;
        assert!(peak(&steep) > 3.0 * peak(&flat), "{} vs {}", peak(&steep), peak(&flat));
    }

    #[test]
    fn simd_levels_give_identical_volumes() {
        let plain = GasParams { size: 40, seed: 8, ..GasParams::default() };
        let shaped = GasParams { ridges: 0.4, coupling: 0.8, warp: 0.2, ..plain.clone() };
        for params in [plain, shaped] {
            let scalar = generate_at(&params, Level::Scalar, &Silent).unwrap();
            for level in crate::sys::simd::levels_under_test("simd_levels_give_identical_volumes") {
                assert_eq!(generate_at(&params, level, &Silent).unwrap(), scalar, "{level:?}");
            }
        }
    }

    #[test]
    fn the_warp_moves_the_gas_and_keeps_its_spread() {
        let params = GasParams { size: 32, seed: 12, base_frequency: 4.0, ..GasParams::default() };
        let plain = generate(&params, &Silent).unwrap();
        let warped = crate::sys::same_on_one_thread_and_three(|| {
            generate(&GasParams { warp: 0.3, ..params.clone() }, &Silent).unwrap().0
        });
        // The core, where the fade is near 1 and the gas itself differs.
        let n = params.size;
        let h = |v: &Volume| -> Vec<f64> {
            (0..n * n * n)
                .filter(|&i| v.centre(i % n, i / n % n, i / (n * n)).length() < 0.6)
                .map(|i| f64::from(v.voxels()[i][channel::HYDROGEN]))
                .collect()
        };
        let (a, b) = (h(&plain.0), h(&warped));
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (ma, mb) = (mean(&a), mean(&b));
        // Read elsewhere, the gas no longer lines up with itself...
        let spread = (a.iter().map(|x| (x - ma).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
        let moved = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f64>() / a.len() as f64;
        assert!(moved > 0.25 * spread, "moved by {moved} against a spread of {spread}");
        // ...but keeps its amount: the same octave sums, moved.
        assert!((mb / ma - 1.0).abs() < 0.2, "mean {ma} -> {mb}");
        // And the warp's own fields come from the seed.
        assert_ne!(
            warp_fields(&params)[0].sample([0.3, 0.2, 0.1]),
            warp_fields(&params)[1].sample([0.3, 0.2, 0.1])
        );
    }

    #[test]
    fn deterministic_and_seed_dependent() {
        assert_eq!(small(5), small(5));
        assert_ne!(small(0), small(256));
    }

    #[test]
    fn density_scale_multiplies_its_channel_only() {
        let base = small(6);
        let params =
            GasParams { size: 32, seed: 6, density_scale: [1.0, 1.0, 1.0, 2.0], ..GasParams::default() };
        let scaled = generate(&params, &Silent).unwrap();
        for (a, b) in base.0.voxels().iter().zip(scaled.0.voxels()) {
            assert_eq!(a[..3], b[..3]);
            assert_eq!(a[3] * 2.0, b[3]);
        }
    }

    #[test]
    fn fade_is_one_at_the_centre_and_zero_at_the_radius() {
        assert_eq!(fade(0.0, 1.0), 1.0);
        assert_eq!(fade(0.5, 1.0), 0.84375);
        assert!(fade(0.9, 1.0) < 0.1);
        assert_eq!(fade(1.0, 1.0), 0.0);
        assert_eq!(fade(1.7, 1.0), 0.0);
    }

    fn correlation(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    }
}
