//! The GPU as a `nebula::pipeline::Device`: what `nebula::Nebula::prepare_on` runs its stages
//! on. Each call waits for its work, so that timing a call times the work; errors are `nebula::Error::Device`.

use nebula::params::{Camera, EmissionParams, GasParams, RenderParams};
use nebula::pipeline::device::DeviceLight;
use nebula::{Image, Volume};

use crate::{Gpu, GpuError, GpuVolume, Light};

/// A GPU failure as the library's error.
fn failed(e: GpuError) -> nebula::Error {
    nebula::Error::Device(e.to_string())
}

impl Gpu {
    /// `value` once the queue's work is done.
    fn finished<T>(&self, value: crate::Result<T>) -> nebula::Result<T> {
        value.and_then(|v| self.wait().map(|()| v)).map_err(failed)
    }
}

impl nebula::pipeline::Device for Gpu {
    type Volume = GpuVolume;

    fn describe(&self) -> String {
        let adapter = self.adapter();
        format!("{} ({:?}, {:?})", adapter.name, adapter.backend, adapter.device_type)
    }

    fn generate(&self, gas: &GasParams) -> nebula::Result<GpuVolume> {
        self.finished(Gpu::generate(self, gas))
    }

    fn upload(&self, volume: &Volume) -> nebula::Result<GpuVolume> {
        self.finished(Gpu::upload(self, volume))
    }

    fn download(&self, volume: &GpuVolume) -> nebula::Result<Volume> {
        Gpu::download(self, volume).map_err(failed)
    }

    fn bake(&self, density: &GpuVolume, params: &EmissionParams) -> nebula::Result<GpuVolume> {
        self.finished(Gpu::bake(self, density, params))
    }

    fn bake_keeping_depths(
        &self,
        density: &GpuVolume,
        params: &EmissionParams,
    ) -> nebula::Result<(GpuVolume, GpuVolume)> {
        self.finished(Gpu::bake_keeping_depths(self, density, params))
    }

    fn render(
        &self,
        light: DeviceLight<'_, GpuVolume>,
        camera: &Camera,
        params: &RenderParams,
    ) -> nebula::Result<Image> {
        let light: Light<'_> = light;
        Gpu::render(self, light, camera, params).map_err(failed)
    }
}
