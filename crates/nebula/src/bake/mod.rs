//! Stage 2: the emission bake. Optical depth toward the star, the elements' bands, and their colours.
//!
//! For every voxel centre p and channel c, `X_c` is the integral of the density along the straight
//! segment from p to the star (density outside the cube is zero). The optical depth is
//! `x = (X_H + X_O + X_S) / (1000 h) + X_N / (10 h)` with `h = 2/400`: the thesis's sums of samples
//! every h, divided by 1000 and 10, expressed as integrals so that the step does not matter.

pub mod exact;
pub mod globules;
pub mod opacity;
pub mod photoionization;
pub mod placement;
pub mod schedule;
pub mod sculpt;
pub mod streamed;
pub mod sweep;

use rayon::prelude::*;

use crate::error::Result;
use crate::grid::{Density, Emission, Volume, channel};
use crate::params::{BakeMethod, EmissionParams, Model, Ramp};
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
    let [r, g, b] = Bands::of(params).light(rho, x);
    [r, g, b, rho[channel::NEUTRAL]]
}

/// A slice of densities turned into emission in place, each voxel by [`emit`] at its depth.
pub(crate) fn emit_slice(slice: &mut [[f32; 4]], depths: &[f32], params: &EmissionParams) {
    for (voxel, &x) in slice.iter_mut().zip(depths) {
        *voxel = emit(*voxel, x, params);
    }
}

/// What turns density and optical depth into light: the elements' bands, their sharpness and
/// their colours. The bake applies it per voxel; render-time fronts (`render::fronts`) per sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bands {
    /// Hydrogen's, oxygen's and sulfur's, in that order.
    pub ramps: [Ramp; 3],
    pub sharpness: f32,
    /// The elements' colours, in the same order.
    pub colours: [glam::Vec3; 3],
}

impl Bands {
    /// The bands of a bake's parameters.
    pub fn of(params: &EmissionParams) -> Self {
        Bands {
            ramps: [params.hydrogen, params.oxygen, params.sulfur],
            sharpness: params.sharpness,
            colours: params.element_colours(),
        }
    }

    /// The light of density `rho` at optical depth `x`.
    #[inline(always)]
    pub fn light(&self, rho: [f32; 4], x: f32) -> [f32; 3] {
        let k = self.sharpness;
        let [hydrogen, oxygen, sulfur] = self.colours;
        let [h, o, s] = self.ramps;
        let light = hydrogen * (h.strength_with(x, k) * rho[channel::HYDROGEN])
            + oxygen * (o.strength_with(x, k) * rho[channel::OXYGEN])
            + sulfur * (s.strength_with(x, k) * rho[channel::SULFUR]);
        light.to_array()
    }
}

/// Bakes the emission volume. Deterministic whatever the number of threads.
///
/// With several stars each voxel takes its bands at the smallest of x_k / L_k: the light of the
/// star that reaches it best, as an ionization front is set by its nearest, brightest source.
/// The sweep costs one pass per star.
///
/// With `model = physical` the light comes from hydrogen's ionization state instead
/// (`photoionization`).
pub fn bake(density: &Density, params: &EmissionParams, progress: &dyn Progress) -> Result<Emission> {
    if params.model == Model::Physical {
        return photoionization::bake(density, params, progress);
    }
    bake_keeping_depths(density, params, progress).map(|(emission, _)| emission)
}

/// [`bake`], also returning every voxel's smallest scaled depth in storage order: what
/// render-time fronts (`render::fronts`) need beside the density.
pub fn bake_keeping_depths(
    density: &Density,
    params: &EmissionParams,
    progress: &dyn Progress,
) -> Result<(Emission, Vec<f32>)> {
    let depths = depths(density, params, progress)?;
    Ok((emission_at_depths(density, &depths, params)?, depths))
}

/// The emission of `density` at given depths toward the stars (`depths`, one per voxel in storage
/// order): for gas sculpted after its depths were taken (`sculpt`).
pub fn emission_at_depths(density: &Density, depths: &[f32], params: &EmissionParams) -> Result<Emission> {
    let volume = &density.0;
    let n = volume.size();
    if depths.len() != n * n * n {
        return Err(crate::Error::invalid(
            "depths",
            format!("{} values, one per voxel", n * n * n),
            depths.len(),
        ));
    }
    let mut out = Volume::try_zeroed(n)?;
    out.voxels_mut()
        .par_chunks_mut(n * n)
        .zip(volume.voxels().par_chunks(n * n))
        .zip(depths.par_chunks(n * n))
        .for_each(|((slice, rho), depth)| {
            slice.copy_from_slice(rho);
            emit_slice(slice, depth, params);
        });
    Ok(Emission(out))
}

/// Every voxel's smallest scaled depth toward the stars, in storage order, by the bake's method:
/// all that render-time fronts need beside the density, without the emission volume.
pub fn depths(density: &Density, params: &EmissionParams, progress: &dyn Progress) -> Result<Vec<f32>> {
    params.validate()?;
    if params.model == Model::Physical {
        return Err(crate::Error::invalid(
            "fronts",
            "off with --model physical (its light is baked from the ionization state)",
            "on",
        ));
    }
    let volume = &density.0;
    let n = volume.size();
    progress.start(Stage::Bake, (n * params.stars.len()) as u64);
    let depths = match params.method {
        BakeMethod::Exact => {
            let mut depths = crate::sys::alloc::filled(n * n * n, 0.0f32, "the optical depths")?;
            depths.par_chunks_mut(n * n).enumerate().for_each(|(z, slice)| {
                for (i, depth) in slice.iter_mut().enumerate() {
                    let centre = volume.centre(i % n, i / n, z);
                    *depth = params
                        .stars
                        .iter()
                        .map(|s| optical_depth(columns_exact(volume, centre, s.position)) / s.reach)
                        .fold(f32::INFINITY, f32::min);
                }
                progress.advance(params.stars.len() as u64);
            });
            depths
        }
        BakeMethod::Sweep => scaled_depths(density, params, progress)?,
    };
    progress.finish();
    Ok(depths)
}

/// Every voxel's smallest x_k / L_k over the stars, by one sweep per star, in storage order.
/// `shaders/bake.wgsl`'s `combine` is the GPU twin of the per-star step.
pub fn scaled_depths(
    density: &Density,
    params: &EmissionParams,
    progress: &dyn Progress,
) -> Result<Vec<f32>> {
    let volume = &density.0;
    let n = volume.size();
    let mut depths = crate::sys::alloc::filled(n * n * n, f32::INFINITY, "the optical depths")?;
    let mut slices: Vec<&mut [f32]> = depths.chunks_mut(n * n).collect();
    let kappas = sweep::voxel_kappas(volume);
    for star in &params.stars {
        check_star(star.position)?;
        let kappa_star = opacity::kappa(volume.sample(star.position).to_array());
        sweep::fold_depths(n, star.position, &kappas, kappa_star, star.reach, &mut slices, progress);
    }
    Ok(depths)
}

/// One star's optical depth `x` of reach `reach` folded into the smallest so far.
#[inline]
pub fn combine(smallest: f32, x: f32, reach: f32) -> f32 {
    smallest.min(x / reach)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Silent;
    use crate::params::Palette;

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

    /// Uniform gas with enough neutral gas that one star lights only its own neighbourhood.
    fn two_star_gas() -> Density {
        uniform(24, [0.5, 0.5, 0.5, 0.05])
    }

    /// Oxygen's glow at the voxel nearest `p`.
    fn oxygen_at(emission: &Emission, p: glam::Vec3) -> f32 {
        let n = emission.0.size();
        let g = ((p + 1.0) * 0.5 * n as f32).floor().as_uvec3().min(glam::UVec3::splat(n as u32 - 1));
        emission.0.voxel(g.x as usize, g.y as usize, g.z as usize)[2]
    }

    #[test]
    fn two_stars_light_both_neighbourhoods() {
        use crate::params::Star;
        let density = two_star_gas();
        let (a, b) = (glam::Vec3::new(-0.6, 0.0, 0.0), glam::Vec3::new(0.6, 0.0, 0.0));
        for method in BakeMethod::ALL {
            let one = EmissionParams { method, ..EmissionParams::default().with_star(a) };
            let lone = bake(&density, &one, &Silent).unwrap();
            assert!(oxygen_at(&lone, a) > 0.3, "{method:?}: the star lights its own neighbourhood");
            assert_eq!(oxygen_at(&lone, b), 0.0, "{method:?}: and not the other's");
            let both = EmissionParams { stars: vec![Star::at(a), Star::at(b)], ..one.clone() };
            let pair = crate::sys::same_on_one_thread_and_three(|| bake(&density, &both, &Silent).unwrap().0);
            let pair = Emission(pair);
            assert!(oxygen_at(&pair, a) > 0.3 && oxygen_at(&pair, b) > 0.3, "{method:?}");
            // Each voxel glows by the nearer star: the pair's light is the brighter of the two
            // lone stars' wherever the bands fall off with depth (oxygen does, past its peak).
            let other =
                bake(&density, &EmissionParams { stars: vec![Star::at(b)], ..one.clone() }, &Silent).unwrap();
            for ((p, s), t) in pair.0.voxels().iter().zip(lone.0.voxels()).zip(other.0.voxels()) {
                assert!(
                    (p[2] - s[2].max(t[2])).abs() < 1e-5,
                    "{method:?}: {} vs {} and {}",
                    p[2],
                    s[2],
                    t[2]
                );
            }
        }
    }

    #[test]
    fn a_longer_reach_lights_further() {
        use crate::params::Star;
        let density = two_star_gas();
        let lit = |reach: f32| {
            let params = EmissionParams {
                stars: vec![Star { position: glam::Vec3::ZERO, reach }],
                ..Default::default()
            };
            bake(&density, &params, &Silent).unwrap().0.voxels().iter().filter(|v| v[2] > 0.0).count()
        };
        let (short, unit, long) = (lit(0.5), lit(1.0), lit(2.0));
        assert!(short < unit && unit < long, "{short} {unit} {long} voxels lit");
        // In uniform gas the depth grows linearly with distance, so the lit radius scales with
        // the reach: 8 times the volume for twice the reach, until the cube's walls.
        assert!(long as f64 > 4.0 * unit as f64, "{unit} -> {long}");
    }

    #[test]
    fn neutral_density_becomes_alpha() {
        let density = uniform(8, [0.1, 0.2, 0.3, 0.7]);
        let emission = bake(&density, &EmissionParams::default(), &Silent).unwrap();
        assert!(emission.0.voxels().iter().all(|v| v[3] == 0.7));
    }
}
