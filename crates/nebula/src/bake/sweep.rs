//! Optical depth by short characteristics: one sweep outward from the star, O(N^3).
//!
//! The optical depth is the integral of one scalar field, `kappa = (H + O + S) / (1000 h) +
//! N / (10 h)`, along the segment from a voxel centre p to the star. Stepping from p toward the
//! star along the segment's dominant axis m, the segment crosses the plane of voxel centres one
//! layer nearer the star at a point q inside a square of four voxel centres, all nearer the star
//! than p. So
//!
//! ```text
//! x(p) = x(q) + |p - q| (kappa(p) + kappa(q)) / 2
//! ```
//!
//! with kappa(q) interpolated bilinearly from those four voxels (exact: trilinear density is
//! bilinear on that plane), as in the C2-Ray photoionization code. Rather than x, the sweep
//! carries the mean opacity along each segment, `mu = x / r` (r the distance to the star), and
//! interpolates that: x(q) = r_q mu(q) with r_q = r_p - |p - q|. Distance is not linear across the
//! square, the mean opacity nearly is (it is constant in uniform gas, where the sweep is then
//! exact). Visiting the voxels outward from the star, octant by octant, every voxel's four upwind
//! neighbours are done before it.
//!
//! Two places need care. Voxels within one voxel of the star along every axis integrate straight
//! to the star. And a voxel in the first column next to the star's plane would interpolate with a
//! neighbour across that plane, in another octant; it uses its own column alone, which moves q by
//! less than 1/|d_m| of a voxel. The octants are then independent and run in parallel.

use glam::Vec3;
use rayon::prelude::*;

use super::opacity::kappa;
use crate::error::Result;
use crate::grid::{Density, Volume};

/// The short-characteristics update of one voxel: its mean opacity toward the star from the mean
/// opacity `mu_q` and opacity `k_q` interpolated at q, its own opacity `k_p`, and `inv` = 1/|d_m|
/// (the fraction of the segment from p to the star that p to q covers). `shaders/bake.wgsl`'s
/// `sweep_voxel` ends with the same expression.
#[inline(always)]
pub fn cell_update(mu_q: f32, k_p: f32, k_q: f32, inv: f32) -> f32 {
    mu_q + (0.5 * (k_p + k_q) - mu_q) * inv
}

/// [`cell_update`] rearranged as `mu = alpha mu_previous + beta` for rows led by x, where `mu_q`
/// is linear in the previous voxel's value: `weight` is that value's weight in `mu_q`, `rest` the
/// rest of `mu_q`. Algebraically equal; rounding may differ in the last bits.
#[inline(always)]
fn recurrence(weight: f32, rest: f32, k_p: f32, k_q: f32, inv: f32) -> (f32, f32) {
    let keep = 1.0 - inv;
    (keep * weight, keep * rest + 0.5 * inv * (k_p + k_q))
}

/// One side of the star along one axis: voxel indices visited outward from the star.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Side {
    /// The index nearest the star.
    pub start: usize,
    /// How many voxels.
    pub len: usize,
    /// +1 when indices grow away from the star, -1 when they shrink.
    pub step: isize,
}

/// How the sweep splits a grid of `size` voxels per side for a star at `star` (cube
/// coordinates): the star in grid coordinates (voxel centres at integers) and, per axis, the one
/// or two sides of the star. Octants take one side per axis, x side fastest. The GPU bake mirrors
/// this split.
pub(crate) fn layout(size: usize, star: Vec3) -> (Vec3, [Vec<Side>; 3]) {
    let grid_star = (star + 1.0) * (size as f32 * 0.5) - 0.5;
    (grid_star, [0, 1, 2].map(|a| sides(grid_star[a], size)))
}

impl Side {
    #[inline]
    pub(crate) fn index(self, outward: usize) -> usize {
        (self.start as isize + self.step * outward as isize) as usize
    }
}

/// The one or two sides of the star along an axis of `n` voxels, the star at grid coordinate `s`.
fn sides(s: f32, n: usize) -> Vec<Side> {
    // Voxels at or below floor(s) lie on the star's low side.
    let split = s.floor();
    let mut out = Vec::with_capacity(2);
    if split >= 0.0 {
        let top = (split as usize).min(n - 1);
        out.push(Side { start: top, len: top + 1, step: -1 });
    }
    if split + 1.0 <= (n - 1) as f32 {
        let bottom = (split + 1.0).max(0.0) as usize;
        out.push(Side { start: bottom, len: n - bottom, step: 1 });
    }
    out
}

/// Optical depth at every voxel centre, in storage order.
pub fn optical_depths(density: &Density, star: Vec3) -> Result<Vec<f32>> {
    super::check_star(star)?;
    let volume = &density.0;
    let n = volume.size();
    let mut depths = crate::sys::alloc::filled(n * n * n, f32::INFINITY, "the optical depth")?;
    let mut slices: Vec<&mut [f32]> = depths.chunks_mut(n * n).collect();
    // With a reach of 1 the smallest of infinity and x / 1 is x itself.
    let kappa_star = kappa(volume.sample(star).to_array());
    fold_depths(n, star, &voxel_kappas(volume), kappa_star, 1.0, &mut slices, &crate::Silent);
    Ok(depths)
}

/// The opacity of voxel (x, y, z), read from a density held whole.
pub(crate) fn voxel_kappas(volume: &Volume) -> impl Fn(usize, usize, usize) -> f32 + Sync + '_ {
    let n = volume.size();
    move |x, y, z| kappa(volume.voxels()[x + n * (y + n * z)])
}

/// One star's sweep folded into the smallest scaled depths so far: every voxel's optical depth
/// x toward `star` becomes `combine(d, x, reach)` in `slices` (one per z, storage order).
/// `kappa_at(x, y, z)` is a voxel's opacity and `kappa_star` the opacity sampled at the star.
///
/// The sweep streams: each octant holds two layers of its box (the one being swept and the one
/// before it, nearer the star), and a layer's depths are written as soon as it is done. The two
/// sides of the star along z run in parallel, and within a side the octants of each layer.
pub(crate) fn fold_depths(
    n: usize,
    star: Vec3,
    kappa_at: &(impl Fn(usize, usize, usize) -> f32 + Sync),
    kappa_star: f32,
    reach: f32,
    slices: &mut [&mut [f32]],
    progress: &dyn crate::sys::progress::Progress,
) {
    let (grid_star, axes) = layout(n, star);
    // The low side along z (step -1) holds indices 0..=start, the high side start..n.
    let split = axes[2].iter().find(|s| s.step > 0).map_or(n, |s| s.start);
    let (low, high) = slices.split_at_mut(split);
    let (mut low, mut high) = (Some(low), Some(high));
    let sides: Vec<(Side, &mut [&mut [f32]])> = axes[2]
        .iter()
        .map(|&side| (side, if side.step > 0 { high.take() } else { low.take() }))
        .map(|(side, out)| (side, out.expect("at most one side each way")))
        .collect();
    let sweep_side = |(z_side, out): (Side, &mut [&mut [f32]])| {
        let first = if z_side.step > 0 { z_side.start } else { 0 };
        let mut octants: Vec<(Octant, Window)> = Vec::new();
        for &y in &axes[1] {
            for &x in &axes[0] {
                let octant = Octant::new([x, y, z_side], n, grid_star);
                let window = Window::new(octant.lens);
                octants.push((octant, window));
            }
        }
        for c in 0..z_side.len {
            octants
                .par_iter_mut()
                .for_each(|(octant, window)| octant.sweep_layer(c, window, kappa_at, kappa_star));
            let z = z_side.index(c);
            for (octant, window) in &octants {
                octant.write_depths(c, window, grid_star, reach, out[z - first]);
            }
            progress.advance(1);
        }
    };
    sides.into_par_iter().for_each(sweep_side);
}

impl Side {
    pub(crate) fn contains(self, g: usize) -> bool {
        self.outward_signed(g).is_some()
    }

    fn outward_signed(self, g: usize) -> Option<usize> {
        let o = (g as isize - self.start as isize) * self.step;
        (o >= 0 && (o as usize) < self.len).then_some(o as usize)
    }

    pub(crate) fn outward(self, g: usize) -> usize {
        self.outward_signed(g).expect("index on this side")
    }
}

/// One octant: one side of the star per axis, swept outward (here for the optical depth, and by
/// `photoionization` for the ionizing photons).
///
/// Its boxes hold (len_x + 1) (len_y + 1) (len_z + 1) values: outward index o of an axis is stored
/// at o + 1, and index 0 is a ghost layer for the neighbour one step nearer the star, which is
/// either outside the cube (zero) or across the star's plane in another octant.
pub(super) struct Octant {
    pub(super) sides: [Side; 3],
    pub(super) lens: [usize; 3],
    /// Per axis and outward index: |grid offset from the star|.
    pub(super) offsets: [Vec<f32>; 3],
    /// Per axis: whether the ghost layer lies inside the cube (across the star's plane, or is the
    /// side's own first voxel), so that mean opacity must not flow from it. In the physical model
    /// nothing flows from such a ghost: the first row keeps to its own column, for the opacity as
    /// for the depth, since the voxels across are another octant's, still unsolved.
    pub(super) across: [bool; 3],
    /// Per axis: the voxel the ghost layer reads its density from, if any (see [`ghost_source`]).
    ghosts: [Option<usize>; 3],
    pub(super) n: usize,
}

/// Two layers of an octant's box, the one being swept and the one before it (nearer the star),
/// each (len_x + 1) (len_y + 1) values with the ghost row and column; and the scratch of rows led
/// by x.
struct Window {
    k: Vec<f32>,
    mu: Vec<f32>,
    alpha: Vec<f32>,
    beta: Vec<f32>,
}

impl Window {
    fn new([lx, ly, _]: [usize; 3]) -> Self {
        let layers = 2 * (lx + 1) * (ly + 1);
        Window { k: vec![0.0; layers], mu: vec![0.0; layers], alpha: vec![0.0; lx], beta: vec![0.0; lx] }
    }
}

/// The voxel whose density the ghost layer of `side` holds: the one across the star's plane; the
/// side's own first voxel when the star sits in the cube's outer half voxel (between the last
/// voxel centre and the face, where sampling clamps the edge voxel outward); none (zero density)
/// when the star is outside the cube on this axis.
pub(crate) fn ghost_source(side: Side, n: usize, star: f32) -> Option<usize> {
    let ghost = side.start as isize - side.step;
    if ghost >= 0 && ghost < n as isize {
        Some(ghost as usize)
    } else if (-0.5..=n as f32 - 0.5).contains(&star) {
        Some(side.start)
    } else {
        None
    }
}

impl Octant {
    pub(super) fn new(sides: [Side; 3], n: usize, star: Vec3) -> Self {
        let lens = sides.map(|s| s.len);
        let offsets = std::array::from_fn(|axis| {
            (0..lens[axis]).map(|o| (sides[axis].index(o) as f32 - star[axis]).abs()).collect()
        });
        let ghosts = std::array::from_fn(|axis| ghost_source(sides[axis], n, star[axis]));
        let across = ghosts.map(|g| g.is_some());
        Octant { sides, lens, offsets, across, ghosts, n }
    }

    /// The global index along `axis` of outward index `o`, where -1 is the ghost; `None` for
    /// zero density.
    fn global(&self, axis: usize, o: isize) -> Option<usize> {
        if o < 0 {
            return self.ghosts[axis];
        }
        let g = self.sides[axis].start as isize + self.sides[axis].step * o;
        (g < self.n as isize).then_some(g as usize)
    }

    /// Fills a layer of the window (its kappa half) with the opacity per unit length of layer
    /// `c` of the box (-1 for the ghost layer), ghosts included and zero outside the cube.
    fn kappa_layer(&self, c: isize, layer: &mut [f32], kappa_at: &impl Fn(usize, usize, usize) -> f32) {
        let [lx, ly, _] = self.lens;
        let gz = self.global(2, c);
        let mut i = 0;
        for b in -1..ly as isize {
            let gy = self.global(1, b);
            for a in -1..lx as isize {
                layer[i] = match (self.global(0, a), gy, gz) {
                    (Some(x), Some(y), Some(z)) => kappa_at(x, y, z),
                    _ => 0.0,
                };
                i += 1;
            }
        }
    }

    /// Sweeps layer `c` of the octant (outward along z) into `window`, whose second layer then
    /// holds it and whose first the layer before (or the ghost layer, for the first).
    fn sweep_layer(
        &self,
        c: usize,
        window: &mut Window,
        kappa_at: &impl Fn(usize, usize, usize) -> f32,
        kappa_star: f32,
    ) {
        let [lx, ly, _] = self.lens;
        let stride_b = lx + 1;
        let stride_c = (lx + 1) * (ly + 1);
        let Window { k, mu, alpha, beta } = window;
        if c == 0 {
            self.kappa_layer(-1, &mut k[..stride_c], kappa_at);
        } else {
            // The layer just swept becomes the one before; the new layer's ghost row and column
            // stay zero, as they were (they are never written).
            k.copy_within(stride_c.., 0);
            mu.copy_within(stride_c.., 0);
        }
        self.kappa_layer(c as isize, &mut k[stride_c..], kappa_at);
        let (k, mu) = (&k[..], &mut mu[..]);
        let ax = &self.offsets[0];
        let az = self.offsets[2][c];
        for b in 0..ly {
            let ay = self.offsets[1][b];
            let row = Self::window_row(self.lens, b);
            // Neighbour rows, each as a window starting at the ghost column (x - 1).
            let here = row - 1;
            let below_b = here - stride_b;
            let below_c = here - stride_c;
            let below_bc = below_c - stride_b;
            // Mean opacity does not flow across the star's plane: there the first row or
            // layer keeps its own value (weight 0 on the ghost).
            let mu_y_ok = !(b == 0 && self.across[1]);
            let mu_z_ok = !(c == 0 && self.across[2]);
            // The row splits where x becomes the dominant offset; before that y or z leads.
            let lead = ay.max(az);
            let split = ax.partition_point(|&x| x < lead);
            let mut start = 0;
            if split > 0 && lead >= 1.0 {
                // The first voxel may need the ghost column's special rule: do it alone.
                let first = self.voxel(k, mu, [0, b, c], kappa_star);
                mu[row] = first;
                start = 1;
                let rows = Rows { k, here, below_b, below_c, below_bc };
                let (lo, hi) = (start, split);
                if ay >= az {
                    lead_plane(&rows, mu, ax, (lo, hi), ay, az, mu_z_ok, rows.below_b);
                } else {
                    lead_plane(&rows, mu, ax, (lo, hi), az, ay, mu_y_ok, rows.below_c);
                }
                start = split;
            }
            // Voxels that are their own special case: the first of the row, and any within
            // one voxel of the star.
            while start < lx && (start == 0 || ax[start] < 1.0) {
                mu[row + start] = self.voxel(k, mu, [start, b, c], kappa_star);
                start += 1;
            }
            if start < lx {
                lead_x(
                    &Rows { k, here, below_b, below_c, below_bc },
                    mu,
                    ax,
                    start,
                    lx,
                    [ay, az],
                    [mu_y_ok, mu_z_ok],
                    alpha,
                    beta,
                );
            }
        }
    }

    /// Where voxel (0, b) of the layer being swept sits in a window, ghosts included.
    fn window_row(lens: [usize; 3], b: usize) -> usize {
        1 + (lens[0] + 1) * ((b + 1) + (lens[1] + 1))
    }

    /// The optical depths of layer `c`, just swept into `window`, folded into its slice of the
    /// smallest scaled depths: x = mu r, r the distance to the star in cube units.
    fn write_depths(&self, c: usize, window: &Window, star: Vec3, reach: f32, slice: &mut [f32]) {
        let n = self.n;
        let voxel = 2.0 / n as f32;
        let dz = self.sides[2].index(c) as f32 - star.z;
        for b in 0..self.lens[1] {
            let y = self.sides[1].index(b);
            let dy = y as f32 - star.y;
            let rest = dy * dy + dz * dz;
            let mean = &window.mu[Self::window_row(self.lens, b)..];
            let out = &mut slice[n * y..n * (y + 1)];
            for (a, &mu) in mean[..self.lens[0]].iter().enumerate() {
                let g = self.sides[0].index(a);
                let dx = g as f32 - star.x;
                out[g] = super::combine(out[g], mu * ((dx * dx + rest).sqrt() * voxel), reach);
            }
        }
    }

    /// One voxel by the general rule: any dominant axis, ghosts and the star's neighbourhood.
    fn voxel(&self, k: &[f32], mu: &[f32], o: [usize; 3], kappa_star: f32) -> f32 {
        let d = [self.offsets[0][o[0]], self.offsets[1][o[1]], self.offsets[2][o[2]]];
        // In the window, layer o[2] is the second and the one before it the first.
        let index = |u: [isize; 3]| {
            let layer = (u[2] + 1 - o[2] as isize) as usize;
            (u[0] + 1) as usize + (self.lens[0] + 1) * ((u[1] + 1) as usize + (self.lens[1] + 1) * layer)
        };
        let here = index(o.map(|v| v as isize));
        let m = dominant_axis(d);
        let dm = d[m];
        if dm < 1.0 {
            // Within a voxel of the star on every axis: straight to it.
            return 0.5 * (k[here] + kappa_star);
        }
        let inv = 1.0 / dm;
        let (p, q) = ((m + 1) % 3, (m + 2) % 3);
        let (fp, fq) = (d[p] * inv, d[q] * inv);
        // Mean opacity does not flow across the star's plane.
        let mu_weight = |axis: usize, f: f32| if o[axis] == 0 && self.across[axis] { 0.0 } else { f };
        let (mp, mq) = (mu_weight(p, fp), mu_weight(q, fq));
        let mut mu_q = 0.0;
        let mut k_q = 0.0;
        for (ep, wp, wmp) in [(0, 1.0 - fp, 1.0 - mp), (1, fp, mp)] {
            for (eq, wq, wmq) in [(0, 1.0 - fq, 1.0 - mq), (1, fq, mq)] {
                let mut u = o.map(|v| v as isize);
                u[m] -= 1;
                u[p] -= ep;
                u[q] -= eq;
                let at = index(u);
                k_q += wp * wq * k[at];
                mu_q += wmp * wmq * mu[at];
            }
        }
        cell_update(mu_q, k[here], k_q, inv)
    }
}

/// The axis along which a voxel at |offset| `d` from the star steps toward it: the largest, x
/// before y before z on ties. `shaders/layers.wgsl`'s `dominant_axis` is its twin.
#[inline]
pub(crate) fn dominant_axis(d: [f32; 3]) -> usize {
    if d[0] >= d[1] && d[0] >= d[2] {
        0
    } else if d[1] >= d[2] {
        1
    } else {
        2
    }
}

/// The four neighbour rows of a voxel row, as offsets of windows starting at the ghost column.
struct Rows<'a> {
    k: &'a [f32],
    here: usize,
    below_b: usize,
    below_c: usize,
    below_bc: usize,
}

/// Voxels lo..hi of a row whose dominant offset is y or z (`lead`, with `other` the third
/// offset): their upwind square lies in finished rows, `near` (one step back along the dominant
/// axis) and `below_bc` (one step back along both), so the loop has no dependencies and
/// vectorises. `other_ok` is false where mean opacity must not flow across the star's plane.
#[allow(clippy::too_many_arguments)]
fn lead_plane(
    rows: &Rows,
    mu: &mut [f32],
    ax: &[f32],
    (lo, hi): (usize, usize),
    lead: f32,
    other: f32,
    other_ok: bool,
    near: usize,
) {
    let inv = 1.0 / lead;
    let f = other * inv;
    let m = if other_ok { f } else { 0.0 };
    // Windows at x - 1 (index a) and x (index a + 1) of the two neighbour rows.
    let (n0, n1) = (near, rows.below_bc);
    for a in lo..hi {
        let fx = ax[a] * inv;
        let k_q = (1.0 - f) * ((1.0 - fx) * rows.k[n0 + a + 1] + fx * rows.k[n0 + a])
            + f * ((1.0 - fx) * rows.k[n1 + a + 1] + fx * rows.k[n1 + a]);
        let mu_q = (1.0 - m) * ((1.0 - fx) * mu[n0 + a + 1] + fx * mu[n0 + a])
            + m * ((1.0 - fx) * mu[n1 + a + 1] + fx * mu[n1 + a]);
        mu[rows.here + a + 1] = cell_update(mu_q, rows.k[rows.here + a + 1], k_q, inv);
    }
}

/// Voxels lo..hi of a row whose dominant offset is x. Each depends on the one before it, so the
/// update is split: a vectorised pass computes mu(a) = alpha(a) mu(a - 1) + beta(a) from the
/// finished rows, then a short scalar pass runs the recurrence.
#[allow(clippy::too_many_arguments)]
fn lead_x(
    rows: &Rows,
    mu: &mut [f32],
    ax: &[f32],
    lo: usize,
    hi: usize,
    [ay, az]: [f32; 2],
    [mu_y_ok, mu_z_ok]: [bool; 2],
    alpha: &mut [f32],
    beta: &mut [f32],
) {
    let (h, nb, nc, nbc) = (rows.here, rows.below_b, rows.below_c, rows.below_bc);
    for a in lo..hi {
        let inv = 1.0 / ax[a];
        let (fy, fz) = (ay * inv, az * inv);
        let (my, mz) = (if mu_y_ok { fy } else { 0.0 }, if mu_z_ok { fz } else { 0.0 });
        // The upwind square is column a - 1 (window index a) of rows (b, c), (b-1, c), (b, c-1),
        // (b-1, c-1).
        let k_q = (1.0 - fz) * ((1.0 - fy) * rows.k[h + a] + fy * rows.k[nb + a])
            + fz * ((1.0 - fy) * rows.k[nc + a] + fy * rows.k[nbc + a]);
        let rest = (1.0 - mz) * (my * mu[nb + a]) + mz * ((1.0 - my) * mu[nc + a] + my * mu[nbc + a]);
        (alpha[a], beta[a]) = recurrence((1.0 - mz) * (1.0 - my), rest, rows.k[h + a + 1], k_q, inv);
    }
    let mut previous = mu[h + lo];
    for a in lo..hi {
        previous = alpha[a] * previous + beta[a];
        mu[h + a + 1] = previous;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bake::exact::optical_depths_exact;

    use crate::bake::uniform;

    #[test]
    fn sides_split_at_the_star() {
        let s = sides(3.5, 8);
        assert_eq!((s[0].start, s[0].len, s[0].step), (3, 4, -1));
        assert_eq!((s[1].start, s[1].len, s[1].step), (4, 4, 1));
        let below = sides(-3.0, 8);
        assert_eq!(below.len(), 1);
        assert_eq!((below[0].start, below[0].len, below[0].step), (0, 8, 1));
        let above = sides(12.0, 8);
        assert_eq!((above[0].start, above[0].len, above[0].step), (7, 8, -1));
    }

    #[test]
    fn uniform_gas_gives_depth_proportional_to_distance() {
        // In uniform gas the mean opacity is kappa everywhere, so the sweep is exact for any star.
        let rho = [0.3, 0.2, 0.1, 0.002];
        let density = uniform(24, rho);
        let k = kappa(rho);
        // The last two lie in the cube's outer half voxel (grid x = -0.25, then z = 23.3), inside
        // the cube but beyond the last voxel centre: the edge voxel's density is clamped outward.
        let stars = [
            Vec3::ZERO,
            Vec3::new(0.31, -0.42, 0.17),
            Vec3::new(0.9, 0.9, -0.95),
            Vec3::new(-1.0 + 0.25 / 12.0, 0.1, -0.2),
            Vec3::new(0.3, -0.6, (23.3 + 0.5) / 12.0 - 1.0),
        ];
        for star in stars {
            let depths = optical_depths(&density, star).unwrap();
            let v = &density.0;
            for (i, &x) in depths.iter().enumerate() {
                let p = v.centre(i % 24, i / 24 % 24, i / 576);
                let expected = k * (p - star).length();
                assert!(
                    (x - expected).abs() <= 1e-4 * expected.max(1.0),
                    "star {star}, at {p}: {x} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn a_star_outside_counts_only_the_gas_inside() {
        let density = uniform(16, [0.2, 0.2, 0.2, 0.0]);
        let star = Vec3::new(3.0, 0.5, -0.25);
        let sweep = optical_depths(&density, star).unwrap();
        let exact = optical_depths_exact(&density, star).unwrap();
        for (i, (s, e)) in sweep.iter().zip(&exact).enumerate() {
            assert!((s - e).abs() < 2e-3 * e.max(1.0), "voxel {i}: {s} vs {e}");
        }
    }

    #[test]
    fn close_to_the_exact_integral_where_the_elements_emit() {
        let params = crate::GasParams { size: 32, seed: 3, ..crate::GasParams::default() };
        let density = crate::generate(&params, &crate::Silent).unwrap();
        for star in [Vec3::ZERO, Vec3::new(0.2, -0.1, 0.3), Vec3::new(-2.0, 0.5, 0.0)] {
            let sweep = optical_depths(&density, star).unwrap();
            let exact = optical_depths_exact(&density, star).unwrap();
            // Interpolation spreads sharp shadows a little. Where the bands lie (x < 0.5, the
            // bands are 0.25 to 0.6 wide) the depth stays within a small fraction of a band.
            let (sum, count) = sweep
                .iter()
                .zip(&exact)
                .filter(|(_, e)| **e < 0.5)
                .fold((0.0, 0), |(s, c), (a, b)| (s + (a - b).abs(), c + 1));
            assert!(count > 1000, "star {star}: only {count} voxels in the bands");
            let mean_error = sum / count as f32;
            assert!(mean_error < 0.04, "star {star}: mean error {mean_error} where x < 0.5");
        }
    }

    #[test]
    fn the_same_bits_on_one_thread_and_on_three() {
        let params = crate::GasParams { size: 16, seed: 9, ..crate::GasParams::default() };
        let density = crate::generate(&params, &crate::Silent).unwrap();
        let star = Vec3::new(0.1, 0.2, -0.3);
        crate::sys::same_on_one_thread_and_three(|| optical_depths(&density, star).unwrap());
    }
}
