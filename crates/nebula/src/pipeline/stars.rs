//! The stars a camera records over the gas: the background field of a seed and the ionizing
//! stars, each dimmed by the gas between it and the eye.

use glam::Vec3;

use crate::error::Result;
use crate::params::Camera;
use crate::render::Image;
use crate::render::stars::{self, FieldStar};

/// The stars drawn into a nebula's pictures.
#[derive(Debug, Clone)]
pub(super) struct DrawnStars {
    pub field: Vec<FieldStar>,
    /// Where the ionizing stars are.
    pub ionizing: Vec<Vec3>,
}

impl DrawnStars {
    pub fn new(seed: u64, ionizing: Vec<Vec3>) -> DrawnStars {
        DrawnStars { field: stars::star_field(seed), ionizing }
    }

    /// Draws the field, then the ionizing stars dimmed by `opacity_at` (the neutral gas as the
    /// caster samples it) along the line of sight at `step`, where that is known.
    pub fn draw(
        &self,
        image: &mut Image,
        camera: &Camera,
        step: f32,
        opacity_at: Option<&dyn Fn(Vec3) -> f32>,
    ) -> Result<()> {
        let ionizing: Vec<(Vec3, f32)> = match opacity_at {
            Some(opacity_at) => self
                .ionizing
                .iter()
                .map(|&s| (s, stars::transmittance_through(opacity_at, camera.eye, s, step)))
                .collect(),
            None => Vec::new(),
        };
        stars::draw_field(image, &self.field, camera)?;
        stars::draw_ionizing(image, &ionizing, camera)
    }
}
