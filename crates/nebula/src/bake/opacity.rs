//! The opacity of the gas toward the star: the one definition of kappa and of the optical depth
//! from column densities (the thesis's sums of samples every h, divided by 1000 and 10, as
//! integrals so that the step does not matter). `shaders/bake.wgsl`'s `kappa` mirrors [`kappa`].

use glam::Vec4;

use crate::grid::channel;

/// The thesis's sampling step for the optical depth: 1/400 of the cube's side of 2.
pub const H: f32 = 2.0 / 400.0;

/// Optical depth from the four column densities (hydrogen, oxygen, sulfur, neutral).
#[inline]
pub fn optical_depth(columns: Vec4) -> f32 {
    (columns.x + columns.y + columns.z) / (1000.0 * H) + columns.w / (10.0 * H)
}

/// kappa of one voxel's densities: the optical depth per unit length. The same arithmetic as
/// [`optical_depth`], applied to densities instead of columns.
#[inline]
pub fn kappa(rho: [f32; 4]) -> f32 {
    debug_assert_eq!((channel::HYDROGEN, channel::OXYGEN, channel::SULFUR, channel::NEUTRAL), (0, 1, 2, 3));
    optical_depth(Vec4::from_array(rho))
}
