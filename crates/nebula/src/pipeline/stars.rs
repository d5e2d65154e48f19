//! The stars a camera records over the gas: the background field of a seed and the embedded
//! stars (the ionizing stars and their clusters), each dimmed by the gas between it and the eye.

use glam::Vec3;

use crate::error::Result;
use crate::params::{Camera, Spikes};
use crate::render::Image;
use crate::render::stars::{self, EmbeddedStar, FieldStar};

/// The stars drawn into a nebula's pictures.
#[derive(Debug, Clone)]
pub(super) struct DrawnStars {
    pub field: Vec<FieldStar>,
    /// The ionizing stars and their clusters.
    pub embedded: Vec<EmbeddedStar>,
    /// The telescope's diffraction spikes (`stars::spike_lines`).
    pub spikes: Vec<[f32; 3]>,
}

impl DrawnStars {
    pub fn new(seed: u64, ionizing: Vec<Vec3>, spikes: Spikes) -> DrawnStars {
        DrawnStars {
            field: stars::star_field(seed),
            embedded: stars::embedded_stars(seed, &ionizing),
            spikes: stars::spike_lines(spikes),
        }
    }

    /// Draws the field, then the ionizing stars dimmed by `opacity_at` (the neutral gas as the
    /// caster samples it) along the line of sight at `step`, where that is known, with the
    /// diffraction spikes of `lines` (`stars::spike_lines`; [`DrawnStars::spikes`] as prepared).
    pub fn draw(
        &self,
        image: &mut Image,
        camera: &Camera,
        step: f32,
        opacity_at: Option<&dyn Fn(Vec3) -> f32>,
        lines: &[[f32; 3]],
    ) -> Result<()> {
        let embedded: Vec<(EmbeddedStar, f32)> = match opacity_at {
            Some(opacity_at) => self
                .embedded
                .iter()
                .map(|&s| (s, stars::transmittance_through(opacity_at, camera.eye, s.position, step)))
                .collect(),
            None => Vec::new(),
        };
        stars::draw_field(image, &self.field, camera, lines)?;
        stars::draw_embedded(image, &embedded, camera, lines)
    }
}
