//! The fast caster's storage: emission (or, for render-time fronts, density and depth)
//! quantised to 16 bits, in bricks.
//!
//! A brick holds the voxels that the samples of one 8^3-cell block read: 9^3 voxels, the
//! block's own and a one-voxel apron toward +x, +y and +z copied from its neighbours, so that a
//! trilinear sample never leaves its brick. Bricks are laid out in Morton order of their blocks,
//! so that bricks near in space are near in memory; a brick is a few kilobytes, which the rays
//! of a tile share while it is in cache. A block whose samples are all exactly zero has no
//! brick: the caster jumps over it.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::grid::{Density, Emission, Volume};
use crate::render::fronts::{Bands, SampledBands, depth_cap, stored_depth_cap};

/// Blocks are 2^BLOCK_SHIFT cells on a side.
pub(super) const BLOCK_SHIFT: usize = 3;
const BLOCK: usize = 1 << BLOCK_SHIFT;
/// A brick's side in voxels: the block's cells and the apron.
const BRICK_SIDE: usize = BLOCK + 1;
/// Voxels a brick takes, padded to whole cache lines (eight voxels of eight bytes).
pub(super) const BRICK_LEN: usize = (BRICK_SIDE * BRICK_SIDE * BRICK_SIDE).div_ceil(8) * 8;
/// Voxels between rows (y) and between slices (z) inside a brick.
pub(super) const STRIDE_Y: usize = BRICK_SIDE;
pub(super) const STRIDE_Z: usize = BRICK_SIDE * BRICK_SIDE;
/// The brick table's mark for a block with nothing to read.
pub(super) const NO_BRICK: u32 = u32::MAX;

/// An emission volume prepared for fast rendering.
#[derive(Clone)]
pub struct RenderVolume {
    pub(super) size: usize,
    /// The bricks, [`BRICK_LEN`] voxels each.
    pub(super) voxels: Vec<[u16; 4]>,
    /// Per channel: the value of one quantisation step.
    pub(super) scale: [f32; 4],
    pub(super) blocks_per_axis: usize,
    /// Per block, x fastest: the index of its brick, or [`NO_BRICK`] where every sample inside
    /// is exactly zero.
    pub(super) bricks: Vec<u32>,
    /// With render-time fronts, the depths; `voxels` then holds the density.
    pub(super) fronts: Option<StoredFronts>,
}

/// The depth toward the stars beside a density, for render-time fronts (`render::fronts`).
#[derive(Clone)]
pub(super) struct StoredFronts {
    /// Per voxel, in the voxels' bricks: the smallest scaled depth, capped at `cap` (past which
    /// nothing glows), quantised to 16 bits.
    pub(super) depths: Vec<u16>,
    /// The value of one quantisation step of depth.
    pub(super) depth_scale: f32,
    pub(super) bands: SampledBands,
}

impl std::fmt::Debug for RenderVolume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RenderVolume")
            .field("size", &self.size)
            .field("scale", &self.scale)
            .finish_non_exhaustive()
    }
}

impl RenderVolume {
    /// The most bytes a render volume of side `size` takes: every block with a brick.
    pub fn bytes(size: usize) -> Option<u64> {
        Self::most_voxels(size)?.checked_mul(8)?.checked_add(Self::table_bytes(size)?)
    }

    /// The most bytes a render volume with fronts ([`RenderVolume::with_fronts`]) of side `size`
    /// takes: two more a voxel, for the depth.
    pub fn bytes_with_fronts(size: usize) -> Option<u64> {
        Self::most_voxels(size)?.checked_mul(10)?.checked_add(Self::table_bytes(size)?)
    }

    fn blocks(size: usize) -> Option<u64> {
        u64::try_from(size.max(2) - 1).ok()?.div_ceil(BLOCK as u64).checked_pow(3)
    }

    fn most_voxels(size: usize) -> Option<u64> {
        Self::blocks(size)?.checked_mul(BRICK_LEN as u64)
    }

    fn table_bytes(size: usize) -> Option<u64> {
        Self::blocks(size)?.checked_mul(4)
    }

    /// Quantises an emission volume: each channel to 16 bits of its own maximum.
    pub fn new(emission: &Emission) -> Result<Self> {
        let volume = &emission.0;
        let n = volume.size();
        let (scale, quantised) = quantiser(volume);
        let lit = |x: usize, y: usize, z: usize| quantised(x, y, z) != [0; 4];
        let layout = Layout::new(n, lit);
        let voxels = layout.fill(quantised, "the render volume")?;
        Ok(layout.into_volume(voxels, scale, None))
    }

    /// A volume for render-time fronts: the density quantised as [`RenderVolume::new`] quantises
    /// emission, and beside it each voxel's smallest scaled depth (`bake::bake_keeping_depths`),
    /// to which the caster applies `bands` at every sample.
    pub fn with_fronts(density: &Density, depths: &[f32], bands: Bands) -> Result<Self> {
        let volume = &density.0;
        let n = volume.size();
        if depths.len() != n * n * n {
            return Err(Error::invalid(
                "depths",
                format!("{} values, one per voxel", n * n * n),
                depths.len(),
            ));
        }
        let (scale, quantised) = quantiser(volume);
        let (cap, stored_cap) = (depth_cap(&bands), stored_depth_cap(&bands));
        let depth_scale = stored_cap / 65535.0;
        // NaN and negative depths (none come from a bake) store as 0.
        let stored = |x: usize, y: usize, z: usize| {
            (depths[x + n * (y + n * z)].clamp(0.0, stored_cap) / depth_scale + 0.5) as u16
        };
        // A voxel adds nothing when it holds no neutral gas and either no elements or a depth
        // past the cap (no band reaches it, whatever the detail's shift): a block of such voxels
        // is skipped exactly.
        let past_cap = (cap / depth_scale).ceil() as u16;
        let lit = |x: usize, y: usize, z: usize| {
            let v = quantised(x, y, z);
            v[3] != 0 || (v[..3] != [0; 3] && stored(x, y, z) < past_cap)
        };
        let layout = Layout::new(n, lit);
        let voxels = layout.fill(quantised, "the render volume")?;
        let depths = layout.fill(stored, "the render volume's depths")?;
        let fronts = Some(StoredFronts { depths, depth_scale, bands: SampledBands::new(&bands) });
        Ok(layout.into_volume(voxels, scale, fronts))
    }

    /// Whether the caster evaluates the bands per sample (a volume made by
    /// [`RenderVolume::with_fronts`]).
    pub fn has_fronts(&self) -> bool {
        self.fronts.is_some()
    }

    /// Voxels per side.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The neutral density (opacity channel) at a point in cube coordinates, trilinear as the
    /// caster samples it; 0 outside the cube. For dimming stars seen through the gas.
    pub fn opacity_at(&self, p: glam::Vec3) -> f32 {
        if !(p.x.abs() <= 1.0 && p.y.abs() <= 1.0 && p.z.abs() <= 1.0) {
            return 0.0;
        }
        let n = self.size;
        let half = n as f32 * 0.5;
        let g = (p * half + glam::Vec3::splat(half - 0.5))
            .clamp(glam::Vec3::ZERO, glam::Vec3::splat((n - 1) as f32));
        let cell = g.as_uvec3().min(glam::UVec3::splat(n as u32 - 2));
        let f = g - cell.as_vec3();
        let Some(base) = self.base([cell.x as usize, cell.y as usize, cell.z as usize]) else {
            return 0.0;
        };
        let at = |dx: usize, dy: usize, dz: usize| {
            f32::from(self.voxels[base + dx + STRIDE_Y * dy + STRIDE_Z * dz][3])
        };
        let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
        let x00 = lerp(at(0, 0, 0), at(1, 0, 0), f.x);
        let x10 = lerp(at(0, 1, 0), at(1, 1, 0), f.x);
        let x01 = lerp(at(0, 0, 1), at(1, 0, 1), f.x);
        let x11 = lerp(at(0, 1, 1), at(1, 1, 1), f.x);
        lerp(lerp(x00, x10, f.y), lerp(x01, x11, f.y), f.z) * self.scale[3]
    }

    /// The fraction of blocks that are skipped as empty.
    pub fn empty_fraction(&self) -> f64 {
        self.bricks.iter().filter(|&&b| b == NO_BRICK).count() as f64 / self.bricks.len() as f64
    }

    /// The storage index of the lower corner of `cell` (a sample's cell, each coordinate at most
    /// N - 2), or `None` where its block is empty.
    #[inline(always)]
    pub(super) fn base(&self, cell: [usize; 3]) -> Option<usize> {
        let b = self.blocks_per_axis;
        let [x, y, z] = cell.map(|c| c >> BLOCK_SHIFT);
        let brick = self.bricks[x + b * (y + b * z)];
        (brick != NO_BRICK).then(|| brick_base(brick, cell))
    }
}

/// The storage index of `cell`'s lower corner in `brick`, the brick of its block.
#[inline(always)]
pub(super) fn brick_base(brick: u32, cell: [usize; 3]) -> usize {
    let [x, y, z] = cell.map(|c| c & (BLOCK - 1));
    brick as usize * BRICK_LEN + x + BRICK_SIDE * y + BRICK_SIDE * BRICK_SIDE * z
}

/// The value of one quantisation step per channel of `volume`, and the quantised voxel at
/// (x, y, z): each channel to 16 bits of its own maximum.
fn quantiser(volume: &Volume) -> ([f32; 4], impl Fn(usize, usize, usize) -> [u16; 4] + Sync + '_) {
    let n = volume.size();
    let range = volume.channel_range();
    let scale = range.map(|(_, hi)| if hi > 0.0 { hi / 65535.0 } else { 1.0 });
    let inv = scale.map(|s| 1.0 / s);
    let voxels = volume.voxels();
    // Values are >= 0 and at most the channel's maximum: adding a half and truncating
    // (saturating) rounds to nearest.
    let quantised = move |x: usize, y: usize, z: usize| {
        let v = voxels[x + n * (y + n * z)];
        std::array::from_fn(|c| (v[c] * inv[c] + 0.5) as u16)
    };
    (scale, quantised)
}

/// Which blocks have bricks, and where each brick lies.
struct Layout {
    size: usize,
    blocks: usize,
    /// Per block, x fastest: its brick, or [`NO_BRICK`].
    bricks: Vec<u32>,
    /// Per brick, in storage order: its block's coordinates.
    order: Vec<[usize; 3]>,
}

impl Layout {
    /// The bricks of the blocks any of whose voxels `lit` holds for, in Morton order.
    fn new(size: usize, lit: impl Fn(usize, usize, usize) -> bool + Sync) -> Layout {
        let blocks = (size - 1).div_ceil(BLOCK);
        let has_brick: Vec<bool> = (0..blocks.pow(3))
            .into_par_iter()
            .map(|i| {
                let [x, y, z] = voxel_range([i % blocks, i / blocks % blocks, i / (blocks * blocks)], size);
                z.clone().any(|z| y.clone().any(|y| x.clone().any(|x| lit(x, y, z))))
            })
            .collect();
        let mut order: Vec<[usize; 3]> = (0..blocks.pow(3))
            .filter(|&i| has_brick[i])
            .map(|i| [i % blocks, i / blocks % blocks, i / (blocks * blocks)])
            .collect();
        order.sort_by_key(|&b| morton(b));
        let mut bricks = vec![NO_BRICK; blocks.pow(3)];
        for (k, &[x, y, z]) in order.iter().enumerate() {
            bricks[x + blocks * (y + blocks * z)] = k as u32;
        }
        Layout { size, blocks, bricks, order }
    }

    /// Every brick filled with `value` of its voxels, in parallel; the padding and the apron
    /// past the cube's last voxel (which no sample reads) hold the default.
    fn fill<T: Copy + Default + Send + Sync>(
        &self,
        value: impl Fn(usize, usize, usize) -> T + Sync,
        what: &'static str,
    ) -> Result<Vec<T>> {
        let mut out = crate::sys::alloc::filled(self.order.len() * BRICK_LEN, T::default(), what)?;
        out.par_chunks_mut(BRICK_LEN).zip(&self.order).for_each(|(brick, &block)| {
            let [xs, ys, zs] = voxel_range(block, self.size);
            let origin = block.map(|b| b << BLOCK_SHIFT);
            for z in zs {
                for y in ys.clone() {
                    let row = BRICK_SIDE * (y - origin[1]) + BRICK_SIDE * BRICK_SIDE * (z - origin[2]);
                    for x in xs.clone() {
                        brick[row + x - origin[0]] = value(x, y, z);
                    }
                }
            }
        });
        Ok(out)
    }

    fn into_volume(
        self,
        voxels: Vec<[u16; 4]>,
        scale: [f32; 4],
        fronts: Option<StoredFronts>,
    ) -> RenderVolume {
        RenderVolume {
            size: self.size,
            voxels,
            scale,
            blocks_per_axis: self.blocks,
            bricks: self.bricks,
            fronts,
        }
    }
}

/// The voxels the samples of `block` read, per axis: 8b..=8b + 8 within the cube.
fn voxel_range(block: [usize; 3], size: usize) -> [std::ops::Range<usize>; 3] {
    block.map(|b| (b << BLOCK_SHIFT)..((b << BLOCK_SHIFT) + BRICK_SIDE).min(size))
}

/// The Morton (Z-order) index of a block: its coordinates' bits interleaved.
fn morton([x, y, z]: [usize; 3]) -> u64 {
    let spread = |v: usize| {
        let mut v = v as u64 & 0x1f_ffff;
        v = (v | v << 32) & 0x1f_0000_0000_ffff;
        v = (v | v << 16) & 0x1f_0000_ff00_00ff;
        v = (v | v << 8) & 0x100f_00f0_0f00_f00f;
        v = (v | v << 4) & 0x10c3_0c30_c30c_30c3;
        (v | v << 2) & 0x1249_2492_4924_9249
    };
    spread(x) | spread(y) << 1 | spread(z) << 2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_blocks_are_exactly_those_with_nothing_to_read() {
        // The straightforward definition: every voxel a block's samples read is zero.
        let gas =
            crate::generate(&crate::GasParams { size: 37, ..crate::GasParams::default() }, &crate::Silent)
                .unwrap();
        let emission = crate::bake(&gas, &crate::EmissionParams::default(), &crate::Silent).unwrap();
        let v = RenderVolume::new(&emission).unwrap();
        let (_, quantised) = quantiser(&emission.0);
        let (n, b) = (v.size, v.blocks_per_axis);
        assert!(v.empty_fraction() > 0.1 && v.empty_fraction() < 0.9);
        for block in 0..b.pow(3) {
            let at = [block % b, block / b % b, block / (b * b)];
            let range = at.map(|i| (i << BLOCK_SHIFT)..((i + 1) << BLOCK_SHIFT).saturating_add(1).min(n));
            let all_zero = range[2]
                .clone()
                .all(|z| range[1].clone().all(|y| range[0].clone().all(|x| quantised(x, y, z) == [0; 4])));
            assert_eq!(v.bricks[block] == NO_BRICK, all_zero, "block {at:?}");
        }
    }

    #[test]
    fn every_brick_holds_its_voxels_and_its_apron() {
        let gas =
            crate::generate(&crate::GasParams { size: 29, ..crate::GasParams::default() }, &crate::Silent)
                .unwrap();
        let emission = crate::bake(&gas, &crate::EmissionParams::default(), &crate::Silent).unwrap();
        let v = RenderVolume::new(&emission).unwrap();
        let (_, quantised) = quantiser(&emission.0);
        let n = v.size;
        // Every sample's eight corners, read through the brick of its cell.
        for z in 0..n - 1 {
            for y in 0..n - 1 {
                for x in 0..n - 1 {
                    let Some(base) = v.base([x, y, z]) else { continue };
                    for (dx, dy, dz) in [(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0), (0, 0, 1), (1, 1, 1)] {
                        let stored = v.voxels[base + dx + STRIDE_Y * dy + STRIDE_Z * dz];
                        assert_eq!(stored, quantised(x + dx, y + dy, z + dz), "cell ({x}, {y}, {z})");
                    }
                }
            }
        }
        // Bricks near in space are near in memory: the first blocks in Morton order.
        assert_eq!(
            [morton([0, 0, 0]), morton([1, 0, 0]), morton([0, 1, 0]), morton([0, 0, 1])],
            [0, 1, 2, 4]
        );
        assert_eq!(morton([3, 3, 3]), 63);
    }

    #[test]
    fn opacity_matches_the_volume_it_was_made_from() {
        let gas =
            crate::generate(&crate::GasParams { size: 24, ..crate::GasParams::default() }, &crate::Silent)
                .unwrap();
        let emission = crate::bake(&gas, &crate::EmissionParams::default(), &crate::Silent).unwrap();
        let v = RenderVolume::new(&emission).unwrap();
        let peak = emission.0.channel_range()[3].1;
        let mut rng = crate::gas::noise::SplitMix64::new(5);
        for _ in 0..500 {
            let p = glam::Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.2 - 1.1;
            let (a, b) = (v.opacity_at(p), emission.0.sample(p).w);
            // 16-bit quantisation: within a few steps of the channel's maximum.
            assert!((a - b).abs() <= 4.0 * peak / 65535.0, "{p}: {a} vs {b}");
        }
    }
}
