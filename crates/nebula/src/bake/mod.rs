//! Stage 2: the emission bake. Optical depth toward the star, the elements' bands, and their colours.
//!
//! For every voxel centre p and channel c, `X_c` is the integral of the density along the straight
//! segment from p to the star (density outside the cube is zero). The optical depth is
//! `x = (X_H + X_O + X_S) / (1000 h) + X_N / (10 h)` with `h = 2/400`: the thesis's sums of samples
//! every h, divided by 1000 and 10, expressed as integrals so that the step does not matter.

pub mod exact;
pub mod opacity;
pub mod placement;
pub mod schedule;
pub mod sweep;

use rayon::prelude::*;

use crate::error::Result;
use crate::grid::{Density, Emission, Volume, channel};
use crate::params::{BakeMethod, EmissionParams};
use crate::sys::progress::{Progress, Stage};
use exact::columns_exact;
use opacity::optical_depth;

/// Uniform gas, for tests.
#[cfg(test)]
pub(crate) fn uniform(size: usize, rho: [f32; 4]) -> Density {
    Density(Volume::from_voxels(size, vec![rho; size.pow(3)]).unwrap())
}

/// The star, checked where a bake function is entered directly.
pub(crate) fn check_star(star: glam::Vec3) -> Result<()> {
    crate::params::check_coordinate("star", star)
}

/// The emission of one voxel of density `rho` at optical depth `x`: light in rgb, neutral density
/// in alpha.
#[inline]
pub fn emit(rho: [f32; 4], x: f32, params: &EmissionParams) -> [f32; 4] {
    let [hydrogen, oxygen, sulfur] = params.element_colours();
    let light = hydrogen * (params.hydrogen.strength(x) * rho[channel::HYDROGEN])
        + oxygen * (params.oxygen.strength(x) * rho[channel::OXYGEN])
        + sulfur * (params.sulfur.strength(x) * rho[channel::SULFUR]);
    [light.x, light.y, light.z, rho[channel::NEUTRAL]]
}

/// Bakes the emission volume. Deterministic whatever the number of threads.
pub fn bake(density: &Density, params: &EmissionParams, progress: &dyn Progress) -> Result<Emission> {
    params.validate()?;
    let volume = &density.0;
    let n = volume.size();
    let mut out = Volume::try_zeroed(n)?;
    progress.start(Stage::Bake, n as u64);
    match params.method {
        BakeMethod::Exact => {
            out.voxels_mut().par_chunks_mut(n * n).enumerate().for_each(|(z, slice)| {
                for (i, voxel) in slice.iter_mut().enumerate() {
                    let (x, y) = (i % n, i / n);
                    let columns = columns_exact(volume, volume.centre(x, y, z), params.star);
                    *voxel = emit(volume.voxel(x, y, z), optical_depth(columns), params);
                }
                progress.advance(1);
            });
        }
        BakeMethod::Sweep => {
            let field = sweep::MeanOpacity::sweep(density, params.star)?;
            out.voxels_mut()
                .par_chunks_mut(n * n)
                .zip(volume.voxels().par_chunks(n * n))
                .enumerate()
                .for_each_init(
                    || vec![0.0f32; n],
                    |depths, (z, (slice, rho))| {
                        for (y, (row, rho)) in slice.chunks_exact_mut(n).zip(rho.chunks_exact(n)).enumerate()
                        {
                            field.depth_row(y, z, depths);
                            for ((voxel, &rho), &x) in row.iter_mut().zip(rho).zip(depths.iter()) {
                                *voxel = emit(rho, x, params);
                            }
                        }
                        progress.advance(1);
                    },
                );
        }
    }
    progress.finish();
    Ok(Emission(out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Silent;
    use crate::params::{Palette, Ramp};

    #[test]
    fn bake_applies_bands_and_palette() {
        // Pure element gas with no neutral gas: x grows 3 * 0.5 * 0.2 = 0.3 per unit of distance.
        // Both methods are exact in uniform gas.
        let density = uniform(16, [0.5, 0.5, 0.5, 0.0]);
        for method in BakeMethod::ALL {
            let params = EmissionParams { method, ..EmissionParams::default() };
            let emission = bake(&density, &params, &Silent).unwrap();
            let v = &emission.0;
            for &(x, y, z) in &[(8, 8, 8), (15, 8, 8), (0, 0, 0), (3, 12, 7)] {
                let p = v.centre(x, y, z);
                let depth = 0.3 * p.length();
                let [r, g, b, a] = v.voxel(x, y, z);
                assert!((b - 0.5 * Ramp::OXYGEN.strength(depth)).abs() < 1e-3, "{method:?}: oxygen at {p}");
                assert!(
                    (g - 0.5 * Ramp::HYDROGEN.strength(depth)).abs() < 1e-3,
                    "{method:?}: hydrogen at {p}"
                );
                assert!((r - 0.5 * Ramp::SULFUR.strength(depth)).abs() < 1e-3, "{method:?}: sulfur at {p}");
                assert_eq!(a, 0.0);
            }
            // Next to the star only oxygen glows, near its peak.
            let [r, g, b, _] = v.voxel(8, 8, 8);
            assert!(b > 0.44 && r == 0.0 && g == 0.0, "{method:?}");

            let natural =
                bake(&density, &EmissionParams { palette: Palette::Hydrogen, ..params }, &Silent).unwrap();
            for voxel in natural.0.voxels() {
                assert_eq!((voxel[1], voxel[2]), (0.0, 0.0), "{method:?}");
            }
        }
    }

    #[test]
    fn neutral_density_becomes_alpha() {
        let density = uniform(8, [0.1, 0.2, 0.3, 0.7]);
        let emission = bake(&density, &EmissionParams::default(), &Silent).unwrap();
        assert!(emission.0.voxels().iter().all(|v| v[3] == 0.7));
    }
}
