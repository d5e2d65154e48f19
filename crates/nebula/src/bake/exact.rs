//! The `exact` bake's optical depth: every voxel's segment to the star integrated with the
//! midpoint rule, O(N^4). The reference the sweep is tested against.

use glam::{DVec4, Vec3, Vec4};
use rayon::prelude::*;

use super::opacity::{H, optical_depth};
use crate::error::Result;
use crate::grid::{Density, Volume, intersect_cube};

/// The largest step the `exact` method takes along a segment: h/2.
pub const EXACT_STEP: f32 = H / 2.0;

/// Column densities from `from` to `star`, integrated with the midpoint rule at a step of at most
/// [`EXACT_STEP`] over the part of the segment inside the cube (so at most 2√3 / h steps, however
/// far the ends lie).
pub fn columns_exact(volume: &Volume, from: Vec3, star: Vec3) -> Vec4 {
    let to_star = star - from;
    let length = to_star.length();
    if length == 0.0 {
        return Vec4::ZERO;
    }
    let dir = to_star / length;
    // Only the part inside the cube holds gas: from where the segment enters it (p itself for a
    // voxel centre) to where it leaves it or reaches the star.
    let (start, end) = match intersect_cube(from, dir) {
        Some((entry, exit)) => (entry.max(0.0), length.min(exit)),
        None => return Vec4::ZERO,
    };
    let span = end - start;
    // Not `span <= 0`: NaN (a degenerate direction) must stop here too.
    if !(span > 0.0 && span.is_finite()) {
        return Vec4::ZERO;
    }
    let origin = if start > 0.0 { from + dir * start } else { from };
    let steps = (span / EXACT_STEP).ceil().max(1.0) as u32;
    let dt = span / steps as f32;
    let mut sum = DVec4::ZERO;
    for k in 0..steps {
        sum += volume.sample(origin + dir * ((k as f32 + 0.5) * dt)).as_dvec4();
    }
    (sum * f64::from(dt)).as_vec4()
}

/// Optical depth at every voxel by the `exact` method, in storage order.
pub fn optical_depths_exact(density: &Density, star: Vec3) -> Result<Vec<f32>> {
    super::check_star(star)?;
    let volume = &density.0;
    let n = volume.size();
    let mut depths = crate::sys::alloc::filled(n * n * n, 0.0f32, "the optical depth")?;
    depths.par_iter_mut().enumerate().for_each(|(i, depth)| {
        *depth = optical_depth(columns_exact(volume, volume.centre(i % n, i / n % n, i / (n * n)), star));
    });
    Ok(depths)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::bake::uniform;

    #[test]
    fn uniform_gas_gives_depth_proportional_to_distance() {
        let rho = [0.5, 0.25, 0.125, 0.01];
        let density = uniform(16, rho);
        // x per unit length: (0.5 + 0.25 + 0.125) / (1000 h) + 0.01 / (10 h) with h = 2/400,
        // that is 0.875 * 0.2 + 0.01 * 20.
        let per_unit = 0.375;
        let depths = optical_depths_exact(&density, Vec3::ZERO).unwrap();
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
            let x = crate::grid::voxel_centre(i % n, n);
            v.voxels_mut()[i] = [0.0, 0.0, 0.0, 1.0 + x];
        }
        let star = Vec3::new(0.5, 0.0, 0.0);
        let from = Vec3::new(-0.5, 0.0, 0.0);
        let got = columns_exact(&v, from, star).w;
        assert!((got - 1.0).abs() < 1e-5, "{got}");
    }
}
