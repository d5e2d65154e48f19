//! What a nebula needs of an accelerator to be prepared and rendered there: `nebula-gpu`'s `Gpu`
//! implements it with wgpu compute shaders. The policy (which stage runs where, what is read
//! back) stays in [`super::Nebula`]; a device only runs stages.

use crate::error::Result;
use crate::grid::Volume;
use crate::params::{Camera, EmissionParams, GasParams, RenderParams};
use crate::render::Image;
use crate::render::light::Light;

/// The light as a device holds it.
pub type DeviceLight<'a, V> = Light<&'a V, &'a V, &'a V>;

/// An accelerator that generates, bakes and casts. Every call returns once its work is done, so
/// that timing a call times the work; its failures are `Error::Device`.
pub trait Device: Send + Sync + 'static {
    /// A volume in the device's memory: a density, an emission volume, or depths.
    type Volume: Send + Sync + 'static;

    /// The device, for the timings' notes: its name, API and kind.
    fn describe(&self) -> String;
    /// Generates the gas (`gas::generate`'s twin).
    fn generate(&self, gas: &GasParams) -> Result<Self::Volume>;
    /// Copies a volume to the device.
    fn upload(&self, volume: &Volume) -> Result<Self::Volume>;
    /// Copies a volume back (at the device's precision).
    fn download(&self, volume: &Self::Volume) -> Result<Volume>;
    /// Bakes the emission volume (`bake::bake`'s twin).
    fn bake(&self, density: &Self::Volume, params: &EmissionParams) -> Result<Self::Volume>;
    /// Bakes the emission volume and keeps each voxel's capped depth toward the stars, for
    /// render-time fronts (`bake::bake_keeping_depths`'s twin).
    fn bake_keeping_depths(
        &self,
        density: &Self::Volume,
        params: &EmissionParams,
    ) -> Result<(Self::Volume, Self::Volume)>;
    /// Casts the rays of `camera` through `light` (the fast caster's twin): the linear image.
    fn render(
        &self,
        light: DeviceLight<'_, Self::Volume>,
        camera: &Camera,
        params: &RenderParams,
    ) -> Result<Image>;
}
