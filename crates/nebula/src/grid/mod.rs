//! The grid every stage works on: cubic four-channel volumes over the world cube [-1, 1]^3, and
//! the cube's geometry.

mod geometry;
mod volume;

pub use geometry::{intersect_cube, voxel_centre};
pub use volume::{Density, Emission, MIN_SIZE, Ranges, VOXEL_BYTES, Volume, channel, volume_bytes};
pub(crate) use volume::{EMPTY_RANGES, merge_ranges, slice_ranges};
