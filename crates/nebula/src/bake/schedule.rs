//! The GPU sweep's schedule, on the CPU: the order `shaders/bake.wgsl` visits the voxels in, so
//! that it can be tested without a device.
//!
//! The CPU sweeps an octant in lexicographic order. The GPU sweeps it in layers of
//! l = max over axes of floor(|offset from the star|): the outward index plus `shift`, the whole
//! voxels between the star and the octant's first column (zero for a star inside the cube). The
//! axis the segment to the star steps along has the largest offset, so it is among those at l,
//! and a voxel's upwind square lies in layer l - 1, except that on the layer's edges (two axes at
//! l) it may lie on the layer's faces, and at its corner on its edges. So each layer runs in three
//! phases: faces (exactly one axis at l), edges (exactly two), corner (all three). Within a phase
//! no voxel depends on another, so a phase is one dispatch.

use glam::Vec3;

use super::sweep::{Side, ghost_source, layout};
use crate::error::{Error, Result};

/// Where an octant's ghost layer (outward index -1) takes its density from, per axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Ghost {
    /// Outside the cube: zero density.
    Outside = 0,
    /// The voxel across the star's plane, in the neighbouring octant.
    Across = 1,
    /// The side's own first voxel: a star in the cube's outer half voxel.
    Own = 2,
}

/// One octant as the GPU sweeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LayerOctant {
    /// One side of the star per axis.
    pub sides: [Side; 3],
    /// Per axis, where the ghost layer's density comes from.
    pub ghosts: [Ghost; 3],
    /// Per axis: floor(|offset|) of the first column, in whole voxels.
    pub shift: [u32; 3],
    /// Where the octant's box of mean opacities starts in the shared buffer.
    pub offset: u32,
}

impl LayerOctant {
    /// Voxels per axis.
    pub fn lens(&self) -> [u32; 3] {
        self.sides.map(|s| s.len as u32)
    }

    /// Values its box holds: one ghost layer below each axis.
    pub fn box_len(&self) -> u64 {
        self.sides.iter().map(|s| s.len as u64 + 1).product()
    }
}

/// The octants of a grid of `size` voxels per side for a star at `star` (cube coordinates), x
/// side fastest as in [`super::sweep`], with the star in grid coordinates and each axis's sides.
/// Sizes up to [`MAX_SIZE`] (offsets into the box buffer are 32-bit, as the shader's).
pub fn octants(size: usize, star: Vec3) -> Result<(Vec3, [Vec<Side>; 3], Vec<LayerOctant>)> {
    super::check_star(star)?;
    if !(2..=MAX_SIZE).contains(&size) {
        return Err(Error::invalid("size", format!("2 to {MAX_SIZE} voxels per side"), size));
    }
    let (grid_star, axes) = layout(size, star);
    let mut octants = Vec::new();
    let mut offset = 0u64;
    for &z in &axes[2] {
        for &y in &axes[1] {
            for &x in &axes[0] {
                let sides = [x, y, z];
                let ghosts = [0, 1, 2].map(|a| match ghost_source(sides[a], size, grid_star[a]) {
                    None => Ghost::Outside,
                    Some(g) if g == sides[a].start => Ghost::Own,
                    Some(_) => Ghost::Across,
                });
                let shift = [0, 1, 2].map(|a| (sides[a].start as f32 - grid_star[a]).abs().floor() as u32);
                let octant = LayerOctant { sides, ghosts, shift, offset: offset as u32 };
                offset += octant.box_len();
                octants.push(octant);
            }
        }
    }
    Ok((grid_star, axes, octants))
}

/// The largest grid the schedule lays out: its boxes of mean opacities, (N + 2)^3 values at
/// most, stay below 2^32.
pub const MAX_SIZE: usize = 1600;

/// How many voxels of `octant` lie in phase `phase` (1 faces, 2 edges, 3 corner) of layer `l`:
/// how many threads [`layer_voxel`] needs.
pub fn phase_size(octant: &LayerOctant, l: u32, phase: u32) -> u32 {
    let lens = octant.lens();
    let at: [i64; 3] = std::array::from_fn(|a| i64::from(l) - i64::from(octant.shift[a]));
    let on: [bool; 3] = std::array::from_fn(|a| at[a] >= 0 && at[a] < i64::from(lens[a]));
    let below: [i64; 3] = std::array::from_fn(|a| at[a].clamp(0, i64::from(lens[a])));
    let others = |a: usize| ((a + 1) % 3, (a + 2) % 3);
    let count: i64 = match phase {
        1 => (0..3).filter(|&a| on[a]).map(|a| below[others(a).0] * below[others(a).1]).sum(),
        2 => (0..3).filter(|&a| on[others(a).0] && on[others(a).1]).map(|a| below[a]).sum(),
        _ => i64::from(on.iter().all(|&o| o)),
    };
    count.clamp(0, i64::from(u32::MAX)) as u32
}

/// The `t`-th voxel (outward indices) of phase `phase` of layer `l` in an octant of lengths `len`
/// and shifts `shift`, or `None`. `shaders/bake.wgsl`'s `layer_voxel` is its twin (in `i32`,
/// enough for the sizes [`octants`] accepts; here in `i64`, so that any input is safe).
pub fn layer_voxel(len: [u32; 3], shift: [u32; 3], l: u32, phase: u32, t: u32) -> Option<[u32; 3]> {
    let len = len.map(i64::from);
    let mut t = i64::from(t);
    let at: [i64; 3] = std::array::from_fn(|a| i64::from(l) - i64::from(shift[a]));
    let on: [bool; 3] = std::array::from_fn(|a| at[a] >= 0 && at[a] < len[a]);
    let below: [i64; 3] = std::array::from_fn(|a| at[a].clamp(0, len[a]));
    let out = |v: [i64; 3]| Some(v.map(|c| c as u32));
    match phase {
        1 => {
            for axis in 0..3 {
                if !on[axis] {
                    continue;
                }
                let (i, j) = ((axis + 1) % 3, (axis + 2) % 3);
                let count = below[i] * below[j];
                if t < count {
                    let mut v = [0; 3];
                    v[axis] = at[axis];
                    v[i] = t % below[i].max(1);
                    v[j] = t / below[i].max(1);
                    return out(v);
                }
                t -= count;
            }
            None
        }
        2 => {
            for free in 0..3 {
                let (i, j) = ((free + 1) % 3, (free + 2) % 3);
                if !on[i] || !on[j] {
                    continue;
                }
                if t < below[free] {
                    let mut v = at;
                    v[free] = t;
                    return out(v);
                }
                t -= below[free];
            }
            None
        }
        _ => (t == 0 && on.iter().all(|&o| o)).then(|| at.map(|c| c as u32)),
    }
}

/// The dispatches of a sweep, in order: (layer, phase, threads), threads being as many as the
/// largest octant needs in that phase; phases with no voxel are left out.
pub fn dispatches(octants: &[LayerOctant]) -> Vec<(u32, u32, u32)> {
    let first = octants.iter().map(|o| o.shift.into_iter().max().unwrap_or(0)).min().unwrap_or(0);
    let last = octants
        .iter()
        .map(|o| (0..3).map(|a| o.shift[a].saturating_add(o.lens()[a]).saturating_sub(1)).max().unwrap_or(0))
        .max()
        .unwrap_or(0);
    (first..=last)
        .flat_map(|l| (1..=3u32).map(move |phase| (l, phase)))
        .map(|(l, phase)| (l, phase, octants.iter().map(|o| phase_size(o, l, phase)).max().unwrap_or(0)))
        .filter(|&(_, _, threads)| threads > 0)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The upwind square of outward voxel `o` as `sweep::Octant::voxel` reads it: the voxels one
    /// step nearer the star along the dominant axis, without the ghosts (index -1).
    fn upwind(octant: &LayerOctant, star: Vec3, o: [i32; 3]) -> Vec<[i32; 3]> {
        let d: [f32; 3] = std::array::from_fn(|a| {
            let side = octant.sides[a];
            let g = side.start as isize + side.step * o[a] as isize;
            (g as f32 - star[a]).abs()
        });
        let m = if d[0] >= d[1] && d[0] >= d[2] {
            0
        } else if d[1] >= d[2] {
            1
        } else {
            2
        };
        if d[m] < 1.0 {
            return Vec::new();
        }
        let (p, q) = ((m + 1) % 3, (m + 2) % 3);
        let mut out = Vec::new();
        for ep in 0..2 {
            for eq in 0..2 {
                let mut u = o;
                u[m] -= 1;
                u[p] -= ep;
                u[q] -= eq;
                if u.iter().all(|&c| c >= 0) {
                    out.push(u);
                }
            }
        }
        out
    }

    #[test]
    fn every_voxel_once_and_after_its_upwind_square() {
        let cases = [
            (12, Vec3::ZERO),
            (12, Vec3::new(0.31, -0.42, 0.17)),
            (9, Vec3::new(0.9, 0.9, -0.95)),
            (10, Vec3::new(-1.0 + 0.25 / 5.0, 0.1, -0.2)),
            (8, Vec3::new(3.0, 0.5, -0.25)),
            (8, Vec3::new(-2.5, 4.0, 1.5)),
        ];
        for (n, star) in cases {
            let (grid_star, _, octants) = octants(n, star).unwrap();
            let total: u64 =
                octants.iter().map(|o| o.lens().iter().map(|&l| u64::from(l)).product::<u64>()).sum();
            assert_eq!(total, (n * n * n) as u64, "the octants tile the grid");
            let plan = dispatches(&octants);
            for octant in &octants {
                let lens = octant.lens().map(|l| l as i32);
                // When each voxel is done: its dispatch's position in the plan.
                let mut done = vec![usize::MAX; lens.iter().map(|&l| l as usize).product()];
                let index = |v: [i32; 3]| (v[0] + lens[0] * (v[1] + lens[1] * v[2])) as usize;
                for (k, &(layer, phase, threads)) in plan.iter().enumerate() {
                    let needed = phase_size(octant, layer, phase);
                    assert!(needed <= threads);
                    for t in 0..threads {
                        let voxel = layer_voxel(octant.lens(), octant.shift, layer, phase, t);
                        assert_eq!(voxel.is_some(), t < needed, "n {n} star {star}: thread {t}");
                        let Some(v) = voxel.map(|v| v.map(|c| c as i32)) else { continue };
                        assert!((0..3).all(|a| v[a] >= 0 && v[a] < lens[a]), "{v:?} outside {lens:?}");
                        assert_eq!(done[index(v)], usize::MAX, "n {n} star {star}: {v:?} visited twice");
                        done[index(v)] = k;
                    }
                }
                assert!(
                    done.iter().all(|&k| k != usize::MAX),
                    "n {n} star {star}: a voxel was never visited"
                );
                for (i, &k) in done.iter().enumerate() {
                    let l = lens.map(|l| l as usize);
                    let v = [i % l[0], i / l[0] % l[1], i / (l[0] * l[1])].map(|c| c as i32);
                    for u in upwind(octant, grid_star, v) {
                        assert!(
                            done[index(u)] < k,
                            "n {n} star {star}: {v:?} (dispatch {k}) before its upwind {u:?} (dispatch {})",
                            done[index(u)]
                        );
                    }
                }
            }
        }
    }
}
