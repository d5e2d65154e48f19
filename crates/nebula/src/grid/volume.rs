//! Cubic four-channel volumes over the world cube [-1, 1]^3, and their trilinear sampling.
//!
//! Conventions (tests and files rely on them): voxel `i` along an axis is centred at
//! `-1 + (i + 0.5) * 2 / N`; voxels are stored x fastest, then y, then z, four `f32` channels each;
//! sampling is trilinear, clamped to the edge inside the cube, and zero outside it.

use glam::{Vec3, Vec4};

use super::geometry::voxel_centre;
use crate::error::{Error, Result};

/// The smallest volume side the pipeline accepts.
pub const MIN_SIZE: usize = 8;

/// Bytes one voxel takes: four `f32` channels.
pub const VOXEL_BYTES: u64 = 16;

/// A cube of `size`^3 voxels, four `f32` channels each.
#[derive(Clone, PartialEq)]
pub struct Volume {
    size: usize,
    voxels: Vec<[f32; 4]>,
}

impl std::fmt::Debug for Volume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Volume").field("size", &self.size).finish_non_exhaustive()
    }
}

/// Bytes a volume of `size`^3 voxels takes, or `None` where that overflows.
pub fn volume_bytes(size: usize) -> Option<u64> {
    let n = size as u64;
    n.checked_mul(n)?.checked_mul(n)?.checked_mul(VOXEL_BYTES)
}

impl Volume {
    /// A volume of zeros. Refuses, rather than aborts, when the memory cannot be had.
    pub fn try_zeroed(size: usize) -> Result<Self> {
        if size < 2 {
            return Err(Error::invalid("size", "at least 2 voxels per side", size));
        }
        if volume_bytes(size).is_none() {
            return Err(Error::OutOfMemory { what: "the volume", bytes: u64::MAX });
        }
        let voxels = crate::sys::alloc::filled(size * size * size, [0.0; 4], "the volume")?;
        Ok(Volume { size, voxels })
    }

    /// A volume from voxels in storage order; `voxels.len()` must be `size`^3.
    pub fn from_voxels(size: usize, voxels: Vec<[f32; 4]>) -> Result<Self> {
        if size < 2 || size.checked_pow(3) != Some(voxels.len()) {
            return Err(Error::invalid(
                "voxels",
                format!("{size}^3 voxels for a volume of side {size} >= 2"),
                voxels.len(),
            ));
        }
        Ok(Volume { size, voxels })
    }

    /// Voxels per side.
    pub fn size(&self) -> usize {
        self.size
    }

    /// All voxels, x fastest, then y, then z.
    pub fn voxels(&self) -> &[[f32; 4]] {
        &self.voxels
    }

    /// All voxels, mutably, in storage order.
    pub fn voxels_mut(&mut self) -> &mut [[f32; 4]] {
        &mut self.voxels
    }

    /// The storage index of voxel (x, y, z).
    #[inline]
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.size * (y + self.size * z)
    }

    /// The voxel at (x, y, z).
    #[inline]
    pub fn voxel(&self, x: usize, y: usize, z: usize) -> [f32; 4] {
        self.voxels[self.index(x, y, z)]
    }

    /// The centre of voxel (x, y, z) in world coordinates.
    pub fn centre(&self, x: usize, y: usize, z: usize) -> Vec3 {
        Vec3::new(voxel_centre(x, self.size), voxel_centre(y, self.size), voxel_centre(z, self.size))
    }

    /// Trilinear sample at world point `p`: clamped to the edge inside the cube, zero outside.
    #[inline]
    pub fn sample(&self, p: Vec3) -> Vec4 {
        let n = self.size;
        let Some((base, [fx, fy, fz])) = trilinear_corner(n, p) else {
            return Vec4::ZERO;
        };
        // One bounds check for the whole 2x2x2 neighbourhood.
        sample_cell(&self.voxels[base..base + n * n + n + 2], n, [fx, fy, fz])
    }

    /// [`Volume::sample`] of a volume of side `n` held nowhere whole: `pair(z)` gives slices z and
    /// z + 1 one after the other (2 n^2 voxels), of which the sample reads eight voxels.
    pub fn sample_slices(n: usize, p: Vec3, pair: impl FnOnce(usize) -> Vec<[f32; 4]>) -> Vec4 {
        let Some((base, fractions)) = trilinear_corner(n, p) else {
            return Vec4::ZERO;
        };
        let z = base / (n * n);
        let slices = pair(z);
        let local = base - z * n * n;
        sample_cell(&slices[local..local + n * n + n + 2], n, fractions)
    }

    /// Trilinear sample at world point `p` of a field of one value per voxel of this volume's
    /// size (`values` in storage order), as [`Volume::sample`] samples the voxels.
    #[inline]
    pub fn sample_field(&self, values: &[f32], p: Vec3) -> f32 {
        let n = self.size;
        let Some((base, [fx, fy, fz])) = trilinear_corner(n, p) else {
            return 0.0;
        };
        let (sy, sz) = (n, n * n);
        let cell = &values[base..base + sz + sy + 2];
        let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
        let x00 = lerp(cell[0], cell[1], fx);
        let x10 = lerp(cell[sy], cell[sy + 1], fx);
        let x01 = lerp(cell[sz], cell[sz + 1], fx);
        let x11 = lerp(cell[sy + sz], cell[sy + sz + 1], fx);
        lerp(lerp(x00, x10, fy), lerp(x01, x11, fy), fz)
    }

    /// Per-channel minimum and maximum over all voxels, in parallel (min and max are exact in any
    /// order, so the result does not depend on the thread count).
    pub fn channel_range(&self) -> Ranges {
        use rayon::prelude::*;
        self.voxels.par_chunks(self.size * self.size).map(slice_ranges).reduce(|| EMPTY_RANGES, merge_ranges)
    }
}

/// Gas densities: channels hydrogen, oxygen, sulfur, neutral gas.
#[derive(Debug, Clone, PartialEq)]
pub struct Density(pub Volume);

/// Baked emission: channels red, green, blue (linear emitted light) and alpha (neutral density,
/// which becomes the opacity).
#[derive(Debug, Clone, PartialEq)]
pub struct Emission(pub Volume);

/// Per channel, a minimum and a maximum.
pub type Ranges = [(f32, f32); 4];

/// The ranges of nothing, which any value widens.
pub(crate) const EMPTY_RANGES: Ranges = [(f32::INFINITY, f32::NEG_INFINITY); 4];

/// The ranges of `voxels`.
pub(crate) fn slice_ranges(voxels: &[[f32; 4]]) -> Ranges {
    voxels.iter().fold(EMPTY_RANGES, |mut r, v| {
        for (range, &value) in r.iter_mut().zip(v) {
            *range = (range.0.min(value), range.1.max(value));
        }
        r
    })
}

/// The ranges of two sets together.
pub(crate) fn merge_ranges(mut a: Ranges, b: Ranges) -> Ranges {
    for (x, y) in a.iter_mut().zip(b) {
        *x = (x.0.min(y.0), x.1.max(y.1));
    }
    a
}

/// The trilinear blend of the 2x2x2 neighbourhood that starts `cell` (a volume of side `n` from
/// the lower corner on), with the fractions along x, y and z.
#[inline]
fn sample_cell(cell: &[[f32; 4]], n: usize, [fx, fy, fz]: [f32; 3]) -> Vec4 {
    let (sy, sz) = (n, n * n);
    let v = |k: usize| Vec4::from_array(cell[k]);
    let x00 = v(0).lerp(v(1), fx);
    let x10 = v(sy).lerp(v(sy + 1), fx);
    let x01 = v(sz).lerp(v(sz + 1), fx);
    let x11 = v(sy + sz).lerp(v(sy + sz + 1), fx);
    x00.lerp(x10, fy).lerp(x01.lerp(x11, fy), fz)
}

/// The storage index of the lower corner of the trilinear sample at world point `p` in a cube of
/// side `n`, and its fractions: clamped to the edge inside the cube, `None` outside.
#[inline]
fn trilinear_corner(n: usize, p: Vec3) -> Option<(usize, [f32; 3])> {
    // Written as `!(inside)` so that NaN coordinates count as outside.
    if !(p.x.abs() <= 1.0 && p.y.abs() <= 1.0 && p.z.abs() <= 1.0) {
        return None;
    }
    let half = n as f32 * 0.5;
    let max = (n - 1) as f32;
    // Grid coordinates are >= 0 after the clamp, so truncation is the floor; the lower corner
    // stays at most n - 2 so that the upper neighbour exists.
    let axis = |c: f32| {
        let g = ((c + 1.0) * half - 0.5).clamp(0.0, max);
        let i = (g as usize).min(n - 2);
        (i, g - i as f32)
    };
    let ((x, fx), (y, fy), (z, fz)) = (axis(p.x), axis(p.y), axis(p.z));
    Some((x + n * y + n * n * z, [fx, fy, fz]))
}

/// Channel indices of a [`Density`] volume.
pub mod channel {
    /// Hydrogen.
    pub const HYDROGEN: usize = 0;
    /// Oxygen.
    pub const OXYGEN: usize = 1;
    /// Sulfur.
    pub const SULFUR: usize = 2;
    /// Neutral gas.
    pub const NEUTRAL: usize = 3;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp_volume(size: usize) -> Volume {
        let mut v = Volume::try_zeroed(size).unwrap();
        for z in 0..size {
            for y in 0..size {
                for x in 0..size {
                    let i = v.index(x, y, z);
                    v.voxels_mut()[i] = [x as f32, y as f32, z as f32, 1.0];
                }
            }
        }
        v
    }

    #[test]
    fn sampling_at_a_centre_returns_the_voxel() {
        let v = ramp_volume(8);
        let s = v.sample(v.centre(3, 5, 6));
        assert!((s - Vec4::new(3.0, 5.0, 6.0, 1.0)).abs().max_element() < 1e-5);
    }

    #[test]
    fn sampling_is_linear_between_centres_and_clamped_at_edges() {
        let v = ramp_volume(8);
        // Halfway between centres 2 and 3 along x.
        let p = (v.centre(2, 4, 4) + v.centre(3, 4, 4)) * 0.5;
        assert!((v.sample(p).x - 2.5).abs() < 1e-5);
        // Within half a voxel of a face the edge voxel's value holds.
        assert!((v.sample(Vec3::new(0.99, 0.0, 0.0)).x - 7.0).abs() < 1e-5);
        assert!((v.sample(Vec3::new(-1.0, 0.0, 0.0)).x - 0.0).abs() < 1e-5);
        // Outside the cube there is nothing.
        assert_eq!(v.sample(Vec3::new(1.01, 0.0, 0.0)), Vec4::ZERO);
    }

    #[test]
    fn absurd_sizes_are_refused_not_aborted() {
        assert!(volume_bytes(1 << 22).is_none());
        assert!(matches!(Volume::try_zeroed(1 << 22), Err(Error::OutOfMemory { .. })));
        assert!(Volume::try_zeroed(1).is_err());
    }
}
