//! The light as every caster takes it, on the CPU or on a GPU: a baked emission volume, or for
//! render-time fronts the density, each voxel's depth toward the stars and the bands that the
//! caster applies at every sample (`render::fronts`).

use std::sync::Arc;

use crate::bake::Bands;
use crate::grid::{Density, Emission};

/// What a caster renders. Generic over where the volumes live: [`CpuLight`] owns them on the CPU,
/// [`LightRef`] borrows them, and `nebula-gpu` names its own textures.
#[derive(Debug, Clone, Copy)]
pub enum Light<Baked, Gas, Depths> {
    /// An emission volume (r, g, b, and the neutral gas as opacity).
    Baked(Baked),
    /// A density (H, O, S, neutral) with every voxel's smallest scaled depth toward the stars.
    Fronts { density: Gas, depths: Depths, bands: Bands },
}

/// The light held on the CPU; the density may be shared with whoever bakes it again.
pub type CpuLight = Light<Emission, Arc<Density>, Vec<f32>>;

/// The light on the CPU, borrowed: what the reference caster and framing read.
pub type LightRef<'a> = Light<&'a Emission, &'a Density, &'a [f32]>;

impl CpuLight {
    /// This light, borrowed.
    pub fn as_ref(&self) -> LightRef<'_> {
        match self {
            Light::Baked(emission) => Light::Baked(emission),
            Light::Fronts { density, depths, bands } => Light::Fronts { density, depths, bands: *bands },
        }
    }
}

impl LightRef<'_> {
    /// The neutral density at a point, as the casters sample it: the emission's alpha is the
    /// density's neutral channel.
    pub fn opacity_at(self, p: glam::Vec3) -> f32 {
        match self {
            Light::Baked(emission) => emission.0.sample(p).w,
            Light::Fronts { density, .. } => density.0.sample(p).w,
        }
    }

    /// Voxels per side.
    pub fn size(self) -> usize {
        match self {
            Light::Baked(emission) => emission.0.size(),
            Light::Fronts { density, .. } => density.0.size(),
        }
    }
}
