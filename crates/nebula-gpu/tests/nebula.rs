//! A `Nebula` prepared on the GPU (`Nebula::prepare_on`) against the same nebula prepared on the
//! CPU: the stars placed alike, the framed camera alike, the pictures within the parity the
//! stages keep (`parity.rs`). Skipped without an adapter, unless NEBULA_REQUIRE_GPU=1.

use nebula::pipeline::{Nebula, Options, Source};
use nebula::sys::compare::psnr_u8;
use nebula::{Camera, GasParams, Preset, RenderParams, Silent};
use nebula_gpu::{Gpu, GpuError};

fn gpu() -> Option<Gpu> {
    match Gpu::headless() {
        Ok(gpu) => Some(gpu),
        Err(e @ GpuError::NoAdapter(_)) => {
            let test = std::thread::current().name().unwrap_or("a GPU test").to_string();
            nebula_testkit::skip(&test, &e.to_string(), nebula_testkit::REQUIRE_GPU);
            None
        }
        Err(e) => panic!("an adapter, but no device: {e}"),
    }
}

#[test]
fn a_nebula_on_the_gpu_is_the_nebula_on_the_cpu() {
    for preset in [Preset::Default, Preset::Thesis] {
        let Some(device) = gpu() else { return };
        let gas = GasParams { size: 48, ..preset.gas() };
        let options = Options::of_preset(preset, gas.seed);
        let cpu = Nebula::prepare(Source::of_preset(preset, gas.clone()), options, &Silent).unwrap();
        let gpu = Nebula::prepare_on(device, Source::of_preset(preset, gas), options, &Silent).unwrap();
        assert!(cpu.render_volume().is_some() && gpu.render_volume().is_none());
        // The star is placed from the gas read back in half precision: at the same voxel.
        let (on_cpu, on_gpu) = (cpu.emission().unwrap(), gpu.emission().unwrap());
        assert_eq!(on_cpu.stars.len(), on_gpu.stars.len());
        for (a, b) in on_cpu.stars.iter().zip(&on_gpu.stars) {
            assert!((a.position - b.position).length() < 0.05, "{preset:?}: {a:?} vs {b:?}");
        }
        let aspect = 4.0 / 3.0;
        let (framed_cpu, framed_gpu) =
            (cpu.frame(&Camera::default(), aspect, &Silent), gpu.frame(&Camera::default(), aspect, &Silent));
        assert!((framed_cpu.eye - framed_gpu.eye).length() < 0.05, "{framed_cpu:?} vs {framed_gpu:?}");
        // The GPU casts rays: the CPU's rays are its twin.
        let params =
            RenderParams { width: 96, height: 72, caster: nebula::Caster::Rays, ..preset.render_params() };
        let tone = preset.tone_params();
        let picture = |n: &Nebula| {
            let image = n.render(&framed_cpu, &params, &Silent).unwrap();
            nebula::tonemap::to_rgb8(&image, &tone).unwrap()
        };
        let psnr = psnr_u8(&picture(&cpu), &picture(&gpu));
        eprintln!("{preset:?}: {psnr:.1} dB");
        assert!(psnr >= 40.0, "{preset:?}: {psnr:.1} dB");
    }
}
