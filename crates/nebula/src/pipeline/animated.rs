//! A nebula for an animation's frames (`params::animation`): prepared once, or, where keys move the
//! stars, baked again from the gas (kept whole) each time they have moved.

use std::sync::Arc;

use glam::Vec3;

use super::{Lighting, Nebula, Options, Source};
use crate::error::{Error, Result};
use crate::grid::Density;
use crate::params::animation::Moment;
use crate::params::{Camera, EmissionParams};
use crate::sys::progress::Progress;

/// What prepares a nebula from a source, on the CPU or a device: the front end's choice.
pub trait Prepare: FnMut(Source, Options) -> Result<Nebula> {}
impl<F: FnMut(Source, Options) -> Result<Nebula>> Prepare for F {}

/// The nebula an animation renders its frames from.
#[derive(Debug)]
pub struct Animated {
    /// The nebula of the last frame (or of every frame, where the stars stay).
    nebula: Option<Nebula>,
    /// Where keys move the stars: the gas, the bake's parameters as placed, and what each
    /// frame's nebula is prepared for.
    kept: Option<(Arc<Density>, EmissionParams, Options)>,
    /// Where the stars of `nebula` are, when it was baked for a frame.
    baked_for: Option<Vec<Vec3>>,
}

impl Animated {
    /// Prepares `source` once with `prepare`, or, where `moves_stars`, makes its gas, places its
    /// stars and keeps both for the frames' bakes (never framed: the keys place the camera).
    pub fn new(
        source: Source,
        options: Options,
        moves_stars: bool,
        prepare: &mut impl Prepare,
        progress: &dyn Progress,
    ) -> Result<Animated> {
        if !moves_stars {
            return Ok(Animated { nebula: Some(prepare(source, options)?), kept: None, baked_for: None });
        }
        let Some((density, params)) = source.density(progress)? else {
            return Err(Error::refused("--emission: an emission volume has no stars to move"));
        };
        let options = Options { framed: false, ..options };
        Ok(Animated { nebula: None, kept: Some((density, params, options)), baked_for: None })
    }

    /// The bake's parameters with the stars as placed: what the animation starts from.
    pub fn emission(&self) -> Option<&EmissionParams> {
        match &self.kept {
            Some((_, params, _)) => Some(params),
            None => self.nebula.as_ref().and_then(Nebula::emission),
        }
    }

    /// `camera` framed on the light ([`Nebula::frame`]) where the nebula is prepared once.
    pub fn frame(&self, camera: &Camera, aspect: f32, progress: &dyn Progress) -> Camera {
        match (&self.nebula, &self.kept) {
            (Some(nebula), None) => nebula.frame(camera, aspect, progress),
            _ => camera.clone(),
        }
    }

    /// The nebula of the frame at `moment`: baked again first where its stars are not where the
    /// last bake put them (the last frame's light is dropped before the next is baked).
    pub fn at(&mut self, moment: &Moment, prepare: &mut impl Prepare) -> Result<&Nebula> {
        if let Some((density, placed, options)) = &self.kept {
            let positions = moment.stars.clone().unwrap_or_default();
            if self.nebula.is_none() || self.baked_for.as_ref() != Some(&positions) {
                let mut emission = placed.clone();
                for (star, &p) in emission.stars.iter_mut().zip(&positions) {
                    star.position = p;
                }
                self.nebula = None;
                let lighting = Lighting { emission, auto_stars: 0, low_memory: false };
                let source = Source::Made { density: Arc::clone(density), lighting };
                self.nebula = Some(prepare(source, *options)?);
                self.baked_for = Some(positions);
            }
        }
        Ok(self.nebula.as_ref().expect("prepared above"))
    }
}
