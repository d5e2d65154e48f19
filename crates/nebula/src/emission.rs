//! The emission bake: optical depth toward the star, the elements' bands, and their colours.
//!
//! For every voxel centre p and channel c, `X_c` is the integral of the density along the straight
//! segment from p to the star (density outside the cube is zero). The optical depth is
//! `x = (X_H + X_O + X_S) / (1000 h) + X_N / (10 h)` with `h = 2/400`: the thesis's sums of samples
//! every h, divided by 1000 and 10, expressed as integrals so that the step does not matter.

use glam::{DVec4, Vec3, Vec4};
use rayon::prelude::*;

use crate::error::Result;
use crate::params::{BakeMethod, EmissionParams};
use crate::progress::{Progress, Stage};
use crate::sweep;
use crate::volume::{Density, Emission, Volume, channel, intersect_cube};

/// The thesis's sampling step for the optical depth: 1/400 of the cube's side of 2.
pub const H: f32 = 2.0 / 400.0;

/// The largest step the `exact` method takes along a segment: h/2.
pub const EXACT_STEP: f32 = H / 2.0;

/// Optical depth from the four column densities (hydrogen, oxygen, sulfur, neutral).
#[inline]
pub fn optical_depth(columns: Vec4) -> f32 {
    (columns.x + columns.y + columns.z) / (1000.0 * H) + columns.w / (10.0 * H)
}

/// The emission of one voxel of density `rho` at optical depth `x`: light in rgb, neutral density
/// in alpha.
#[inline]
pub fn emit(rho: [f32; 4], x: f32, params: &EmissionParams) -> [f32; 4] {
    let [hydrogen, oxygen, sulfur] = params.palette.colours();
    let light = hydrogen * (params.hydrogen.strength(x) * rho[channel::HYDROGEN])
        + oxygen * (params.oxygen.strength(x) * rho[channel::OXYGEN])
        + sulfur * (params.sulfur.strength(x) * rho[channel::SULFUR]);
    [light.x, light.y, light.z, rho[channel::NEUTRAL]]
}

/// Column densities from `from` to `star`, integrated with the midpoint rule at a step of at most
/// [`EXACT_STEP`] over the part of the segment inside the cube.
pub fn columns_exact(volume: &Volume, from: Vec3, star: Vec3) -> Vec4 {
    let to_star = star - from;
    let length = to_star.length();
    if length == 0.0 {
        return Vec4::ZERO;
    }
    let dir = to_star / length;
    let end = match intersect_cube(from, dir) {
        Some((_, exit)) => length.min(exit),
        None => return Vec4::ZERO,
    };
    // Not `end <= 0`: NaN (a degenerate direction) must stop here too.
    if !(end > 0.0 && end.is_finite()) {
        return Vec4::ZERO;
    }
    let steps = (end / EXACT_STEP).ceil().max(1.0) as u32;
    let dt = end / steps as f32;
    let mut sum = DVec4::ZERO;
    for k in 0..steps {
        sum += volume.sample(from + dir * ((k as f32 + 0.5) * dt)).as_dvec4();
    }
    (sum * f64::from(dt)).as_vec4()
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

/// Optical depth at every voxel by the `exact` method, in storage order.
pub fn optical_depths_exact(density: &Density, star: Vec3) -> Vec<f32> {
    let volume = &density.0;
    let n = volume.size();
    (0..n * n * n)
        .into_par_iter()
        .map(|i| optical_depth(columns_exact(volume, volume.centre(i % n, i / n % n, i / (n * n)), star)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{Palette, Ramp};
    use crate::progress::Silent;

    fn uniform(size: usize, rho: [f32; 4]) -> Density {
        Density(Volume::from_voxels(size, vec![rho; size.pow(3)]).unwrap())
    }

    #[test]
    fn uniform_gas_gives_depth_proportional_to_distance() {
        let rho = [0.5, 0.25, 0.125, 0.01];
        let density = uniform(16, rho);
        // x per unit length: (0.5 + 0.25 + 0.125) / (1000 h) + 0.01 / (10 h) with h = 2/400,
        // that is 0.875 * 0.2 + 0.01 * 20.
        let per_unit = 0.375;
        let depths = optical_depths_exact(&density, Vec3::ZERO);
        let v = &density.0;
        for (i, &x) in depths.iter().enumerate() {
            let p = v.centre(i % 16, i / 16 % 16, i / 256);
            let expected = per_unit * p.length();
            assert!((x - expected).abs() < 1e-4 * expected.max(1.0), "at {p}: {x} vs {expected}");
        }
    }

    #[test]
    fn star_outside_the_cube_counts_only_the_gas_inside() {
        let rho = [0.2, 0.2, 0.2, 0.0];
        let density = uniform(16, rho);
        let star = Vec3::new(3.0, 0.0, 0.0);
        // 0.6 / (1000 h) with h = 2/400.
        let per_unit = 0.12;
        let v = &density.0;
        for &(x, y, z) in &[(0, 0, 0), (8, 3, 12), (15, 15, 15), (4, 9, 1)] {
            let p = v.centre(x, y, z);
            // The segment leaves the cube through the face x = 1, where the y and z components
            // have shrunk toward the star's 0.
            let inside = (star - p).length() * (1.0 - p.x) / (star.x - p.x);
            let got = optical_depth(columns_exact(v, p, star));
            assert!((got - per_unit * inside).abs() < 1e-4, "at {p}: {got} vs {}", per_unit * inside);
        }
        // A star far away along the axis: every voxel of a row sees the same gas to the face.
        let far = optical_depth(columns_exact(v, v.centre(0, 8, 8), Vec3::new(100.0, 0.03, 0.03)));
        assert!((far - per_unit * (1.0 - v.centre(0, 8, 8).x)).abs() < 1e-3);
    }

    #[test]
    fn linear_gas_is_integrated_exactly() {
        // Density rising along x: the integral from the centre to the face is the area of a trapezoid.
        let n = 32;
        let mut v = Volume::try_zeroed(n).unwrap();
        for i in 0..n.pow(3) {
            let x = crate::volume::voxel_centre(i % n, n);
            v.voxels_mut()[i] = [0.0, 0.0, 0.0, 1.0 + x];
        }
        let star = Vec3::new(0.5, 0.0, 0.0);
        let from = Vec3::new(-0.5, 0.0, 0.0);
        let got = columns_exact(&v, from, star).w;
        assert!((got - 1.0).abs() < 1e-5, "{got}");
    }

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
