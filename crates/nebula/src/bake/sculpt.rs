//! The gas shaped by its stars: where the light wins, the gas is ionized, thin and smooth; where
//! dense gas holds it off, the gas stays neutral and shadows what lies behind it.
//!
//! An H II region is not the noise it grew from. Its stars' light ionizes the gas out to the
//! ionization front, heats it to about 10^4 K, and the overpressured ionized gas expands and
//! smooths out (Spitzer 1978, "Physical Processes in the Interstellar Medium", ch. 12). Dense
//! clumps the light cannot burn through keep their neutral gas and shadow the gas behind them,
//! which is why pillars and cometary globules point at the stars (Gritschneder et al. 2010,
//! ApJ 723, 971). So: the depth toward the stars is taken through the gas as generated (a bake's
//! depths), then, by the ionized share of each voxel (1 well inside the hydrogen band, 0 past its
//! end), the gas is moved toward a thin, smooth copy of itself. The fronts are then the surfaces
//! between the two, sharp where the gas is dense (its depth grows fast there), and the neutral
//! gas, and so the dust, is left only where the light does not reach.
//!
//! Just past the front the neutral gas is denser ([`shell_factor`]): the shell the front has
//! swept up, dark behind the bright rim.
//!
//! The smooth copy is the gas averaged over blocks of [`BLOCK`] voxels a side and interpolated
//! trilinearly between the blocks' centres: structure larger than a block survives, the
//! noise's fine mottle does not.

use rayon::prelude::*;

use glam::Vec3;

use super::{Bands, globules};
use crate::error::{Error, Result};
use crate::grid::{Density, channel, voxel_centre};
use crate::params::EmissionParams;
use crate::sys::progress::{Progress, timed};

/// Voxels per side of the blocks the smooth copy averages (at 256^3, 32 blocks a side).
pub const BLOCK: usize = 8;
/// The ionized gas's density relative to its smooth copy: it has expanded into the cavity. A
/// preset value (the light of this thesis-model bake is linear in the density, so a real
/// hundredfold drop would leave the interior black, where photographs show it glowing).
pub const IONIZED_DENSITY: f32 = 0.3;
/// The dust left in the ionized gas, relative to its smooth copy: grains survive in H II
/// regions, but the gas that carries them has thinned and some are destroyed.
pub const IONIZED_DUST: f32 = 0.05;

/// How much denser the neutral gas is just beyond the front: the shell of gas the front's shock
/// has swept up and compressed ahead of it (a D-type front; Spitzer 1978, section 12.2), which
/// is why bright rims have a dark lane right behind them. A preset value; the real compression,
/// up to (c_ionized / c_neutral)^2 ~ 100, is beyond what the opacity scale shows.
pub const SHELL_COMPRESSION: f32 = 3.0;
/// The shell's thickness, in scaled depth past the hydrogen band's end: within the depths a
/// render volume stores (`render::fronts::stored_depth_cap`, 0.25 past the last band), so that
/// depths capped there (as the GPU keeps them) give the same shell.
pub const SHELL_DEPTH: f32 = 0.2;

/// How compressed the neutral gas at scaled depth `x` is, as a factor on its density: 1 +
/// [`SHELL_COMPRESSION`] at the front, falling as `(1 - t)²` to 1 at [`SHELL_DEPTH`] beyond it,
/// 1 inside and farther out.
#[inline]
pub fn shell_factor(x: f32, bands: &Bands) -> f32 {
    let end = bands.ramps[0].b;
    let t = (x - end) / SHELL_DEPTH;
    if !(0.0..1.0).contains(&t) {
        return 1.0;
    }
    1.0 + SHELL_COMPRESSION * (1.0 - t) * (1.0 - t)
}

/// How ionized a voxel at scaled depth `x` is: 1 up to the [S II] band's start, 0 from the
/// hydrogen band's end, a smoothstep between; the partly ionized layer of real fronts.
#[inline]
pub fn ionized_share(x: f32, bands: &Bands) -> f32 {
    let (start, end) = ionized_layer(bands);
    ionized_share_across(x, start, end)
}

/// Where the partly ionized layer starts and ends, in scaled depth: the [S II] band's start
/// (or the hydrogen band's end, if sooner) and the hydrogen band's end.
pub fn ionized_layer(bands: &Bands) -> (f32, f32) {
    let [hydrogen, _, sulfur] = bands.ramps;
    (sulfur.a.min(hydrogen.b), hydrogen.b)
}

/// [`ionized_share`] for the layer from `start` to `end`.
#[inline]
pub fn ionized_share_across(x: f32, start: f32, end: f32) -> f32 {
    // Worked out in every case and chosen after, without branches: the vector caster runs this
    // on a batch's samples in lanes.
    let t = (end - x) / (end - start);
    let smooth = t * t * (3.0 - 2.0 * t);
    let share = if !(x < end) || end <= start { 0.0 } else { smooth };
    if x > start { share } else { 1.0 }
}

/// Sculpts `density` by the depths toward its stars (`bake::depths`, one per voxel in storage
/// order) and its `bands`, by `amount` in [0, 1] (0 leaves it as it is). Deterministic: each
/// voxel depends on its own depth and fixed sums of blocks.
pub fn sculpt(density: &mut Density, depths: &[f32], bands: &Bands, amount: f32) -> Result<()> {
    let n = density.0.size();
    if depths.len() != n * n * n {
        return Err(Error::invalid("depths", format!("{} values, one per voxel", n * n * n), depths.len()));
    }
    if !(amount > 0.0) {
        return Ok(());
    }
    let amount = amount.min(1.0);
    let smooth = Blocks::of(density);

    density.0.voxels_mut().par_chunks_mut(n * n).zip(depths.par_chunks(n * n)).enumerate().for_each(
        |(z, (slice, depth))| {
            for (i, (voxel, &x)) in slice.iter_mut().zip(depth).enumerate() {
                let share = ionized_share(x, bands) * amount;
                if share == 0.0 {
                    voxel[channel::NEUTRAL] *= 1.0 + (shell_factor(x, bands) - 1.0) * amount;
                    continue;
                }
                let thin = smooth.at(i % n, i / n, z);
                for (c, v) in voxel.iter_mut().enumerate() {
                    let target = thin[c] * if c == channel::NEUTRAL { IONIZED_DUST } else { IONIZED_DENSITY };
                    *v += (target - *v) * share;
                }
            }
        },
    );
    Ok(())
}

/// The stars' whole work on their gas, by `params`: the depths toward them taken through the gas
/// as generated (by `depths_of`: `bake::depths` on the CPU, or on a device); `params.globules`
/// globules (`bake::globules`) seeded in the cavity and the depths taken again through them;
/// then the gas sculpted by those depths. Returns them: the depths its light is read at. `cap`
/// is where a render volume caps its depths (`render::fronts::stored_depth_cap`): the
/// globules' shadows are blended below it, so that depths kept capped (a device's) give the
/// same.
pub fn shape(
    density: &mut Density,
    params: &EmissionParams,
    mut depths_of: impl FnMut(&Density) -> Result<Vec<f32>>,
    cap: f32,
    progress: &dyn Progress,
) -> Result<Vec<f32>> {
    let bands = Bands::of(params);
    let mut depths = timed(progress, "bake", || depths_of(density))?;
    let mut chosen = Vec::new();
    if params.globules > 0 {
        let stars: Vec<Vec3> = params.stars.iter().map(|s| s.position).collect();
        chosen = timed(progress, "globules", || {
            let chosen =
                globules::choose(density, &depths, &bands, &stars, params.globules as usize, seed_of(&stars));
            globules::deposit_cores(density, &chosen);
            chosen
        });
        progress.note("globules", chosen.len().to_string());
        let through = timed(progress, "bake", || depths_of(density))?;
        timed(progress, "globules", || {
            globules::fill_shadows(&mut depths, through, density.0.size(), &chosen, cap)
        });
    }
    timed(progress, "sculpt", || sculpt(density, &depths, &bands, params.sculpt))?;
    // The skins after the sculpting, which would thin them: the depths through them are left
    // as they were, the skins being thin.
    globules::deposit_skins(density, &chosen);
    Ok(depths)
}

/// A seed from the stars' positions: globules differ from nebula to nebula, and a nebula's are
/// the same in every run.
fn seed_of(stars: &[Vec3]) -> u64 {
    stars.iter().flat_map(|p| p.to_array()).fold(0x9e37_79b9_7f4a_7c15, |h, c| {
        (h ^ u64::from(c.to_bits())).wrapping_mul(0x0100_0000_01b3).rotate_left(29)
    })
}

/// The gas averaged over blocks, for trilinear interpolation between the blocks' centres.
struct Blocks {
    /// Voxels per side of the volume, blocks per side.
    size: usize,
    count: usize,
    means: Vec<[f32; 4]>,
}

impl Blocks {
    fn of(density: &Density) -> Blocks {
        let n = density.0.size();
        let count = n.div_ceil(BLOCK);
        let voxels = density.0.voxels();
        // Each block's sum, one z layer of blocks at a time, in a fixed order.
        let means: Vec<[f32; 4]> = (0..count)
            .into_par_iter()
            .flat_map_iter(|bz| {
                let mut sums = vec![[0.0f64; 4]; count * count];
                let mut counts = vec![0u32; count * count];
                for z in bz * BLOCK..((bz + 1) * BLOCK).min(n) {
                    for y in 0..n {
                        for x in 0..n {
                            let b = x / BLOCK + count * (y / BLOCK);
                            let v = voxels[x + n * (y + n * z)];
                            for c in 0..4 {
                                sums[b][c] += f64::from(v[c]);
                            }
                            counts[b] += 1;
                        }
                    }
                }
                sums.into_iter()
                    .zip(counts)
                    .map(|(s, k)| s.map(|v| (v / f64::from(k.max(1))) as f32))
                    .collect::<Vec<_>>()
            })
            .collect();
        Blocks { size: n, count, means }
    }

    /// The smooth gas at voxel (x, y, z).
    fn at(&self, x: usize, y: usize, z: usize) -> [f32; 4] {
        let coordinate = |i: usize| {
            // The voxel's position in blocks, from the first block's centre.
            let u = ((voxel_centre(i, self.size) + 1.0) * 0.5 * self.size as f32 / BLOCK as f32 - 0.5)
                .clamp(0.0, (self.count - 1) as f32);
            let lo = (u as usize).min(self.count.saturating_sub(2));
            (lo, (u - lo as f32).clamp(0.0, 1.0))
        };
        let ((x0, fx), (y0, fy), (z0, fz)) = (coordinate(x), coordinate(y), coordinate(z));
        let step = usize::from(self.count > 1);
        let mut out = [0.0f32; 4];
        for (dz, wz) in [(0, 1.0 - fz), (step, fz)] {
            for (dy, wy) in [(0, 1.0 - fy), (step, fy)] {
                for (dx, wx) in [(0, 1.0 - fx), (step, fx)] {
                    let m = self.means[(x0 + dx) + self.count * ((y0 + dy) + self.count * (z0 + dz))];
                    let w = wx * wy * wz;
                    for c in 0..4 {
                        out[c] += w * m[c];
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{GasParams, Preset};

    fn bands() -> Bands {
        Bands::of(&Preset::Default.emission_params())
    }

    #[test]
    fn the_share_falls_from_ionized_to_neutral_across_the_front() {
        let b = bands();
        let [hydrogen, _, sulfur] = b.ramps;
        assert_eq!(ionized_share(0.0, &b), 1.0);
        assert_eq!(ionized_share(sulfur.a, &b), 1.0);
        assert_eq!(ionized_share(hydrogen.b, &b), 0.0);
        assert_eq!(ionized_share(f32::INFINITY, &b), 0.0);
        let mid = ionized_share(0.5 * (sulfur.a + hydrogen.b), &b);
        assert!((mid - 0.5).abs() < 1e-6, "{mid}");
        let mut last = 1.0;
        for k in 0..=100 {
            let s = ionized_share(k as f32 / 100.0, &b);
            assert!(s <= last);
            last = s;
        }
    }

    #[test]
    fn the_neutral_gas_is_densest_just_past_the_front() {
        let b = bands();
        let end = b.ramps[0].b;
        assert_eq!(shell_factor(0.0, &b), 1.0);
        assert_eq!(shell_factor(end, &b), 1.0 + SHELL_COMPRESSION);
        assert!(shell_factor(end + SHELL_DEPTH, &b) < shell_factor(end + 0.1, &b));
        assert_eq!(shell_factor(end + SHELL_DEPTH, &b), 1.0);
        assert_eq!(shell_factor(f32::INFINITY, &b), 1.0);
    }

    #[test]
    fn ionized_gas_thins_and_smooths_and_shadowed_gas_is_kept() {
        let gas = GasParams { size: 32, ..Preset::Default.gas() };
        let original = crate::generate(&gas, &crate::Silent).unwrap();
        let n = 32;
        // Ionized on the left half (depth 0), neutral on the right (beyond every band).
        let depths: Vec<f32> = (0..n * n * n).map(|i| if i % n < n / 2 { 0.0 } else { 10.0 }).collect();
        let mut sculpted = original.clone();
        sculpt(&mut sculpted, &depths, &bands(), 1.0).unwrap();
        let (before, after) = (original.0.voxels(), sculpted.0.voxels());
        let side = |v: &[[f32; 4]], left: bool, c: usize| -> Vec<f32> {
            (0..n * n * n).filter(|i| (i % n < n / 2) == left).map(|i| v[i][c]).collect()
        };
        assert_eq!(side(before, false, 0), side(after, false, 0), "the neutral side keeps its elements");
        // Far past the front (depth 10) the shell has ended.
        assert_eq!(side(before, false, 3), side(after, false, 3));
        let stats = |v: Vec<f32>| {
            let mean = v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|&x| (f64::from(x) - mean).powi(2)).sum::<f64>() / v.len() as f64;
            (mean, var.sqrt())
        };
        let (mean_before, spread_before) = stats(side(before, true, 0));
        let (mean_after, spread_after) = stats(side(after, true, 0));
        assert!(mean_after < 0.5 * mean_before, "thinner: {mean_after} vs {mean_before}");
        assert!(spread_after / mean_after < 0.6 * spread_before / mean_before, "smoother");
        let (dust, _) = stats(side(after, true, channel::NEUTRAL));
        let (dust_before, _) = stats(side(before, true, channel::NEUTRAL));
        assert!(dust < 0.1 * dust_before, "the dust is cleared: {dust} vs {dust_before}");
        // Amount 0 changes nothing; depths that do not fit are refused.
        let mut same = original.clone();
        sculpt(&mut same, &depths, &bands(), 0.0).unwrap();
        assert_eq!(same, original);
        assert!(sculpt(&mut same, &depths[1..], &bands(), 1.0).is_err());
    }

    #[test]
    fn the_same_bits_on_one_thread_and_on_three() {
        let gas = GasParams { size: 24, ..Preset::Default.gas() };
        let original = crate::generate(&gas, &crate::Silent).unwrap();
        let params = Preset::Default.emission_params();
        let depths = super::super::depths(&original, &params, &crate::Silent).unwrap();
        crate::sys::same_on_one_thread_and_three(|| {
            let mut d = original.clone();
            sculpt(&mut d, &depths, &bands(), 1.0).unwrap();
            d
        });
    }
}
