//! Every GPU stage against its CPU reference, on a real device (a hardware GPU, or Mesa's lavapipe
//! on CI). Without an adapter these tests report themselves skipped, unless NEBULA_REQUIRE_GPU=1,
//! under which a missing adapter is a failure.

use nebula::compare::psnr_u8;
use nebula::raycast::RenderVolume;
use nebula::{Camera, EmissionParams, GasParams, Preset, RenderParams, Silent, Vec3};
use nebula_gpu::Gpu;

fn gpu() -> Option<Gpu> {
    match Gpu::headless() {
        Ok(gpu) => {
            let info = gpu.adapter();
            eprintln!("GPU: {} ({:?}, {:?})", info.name, info.backend, info.device_type);
            Some(gpu)
        }
        Err(e) if std::env::var("NEBULA_REQUIRE_GPU").as_deref() == Ok("1") => {
            panic!("NEBULA_REQUIRE_GPU=1, but {e}")
        }
        Err(e) => {
            eprintln!("skipped: {e}");
            None
        }
    }
}

fn differences(a: &nebula::Volume, b: &nebula::Volume) -> (f32, f32) {
    let (mut worst, mut sum, mut count) = (0.0f32, 0.0f64, 0usize);
    for (x, y) in a.voxels().iter().zip(b.voxels()) {
        for c in 0..4 {
            let d = (x[c] - y[c]).abs();
            worst = worst.max(d);
            sum += f64::from(d);
            count += 1;
        }
    }
    (worst, (sum / count as f64) as f32)
}

fn thesis(width: u32, height: u32) -> RenderParams {
    RenderParams { width, height, ..Preset::Thesis.render_params() }
}

fn to8(image: &nebula::Image) -> Vec<u8> {
    nebula::tonemap::to_rgb8(image, &Preset::Thesis.tone_params())
}

#[test]
fn generation_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    for (size, seed) in [(32, 7), (24, 123456789)] {
        let params = GasParams { size, seed, ..GasParams::default() };
        let cpu = nebula::generate(&params, &Silent).unwrap();
        let on_gpu = gpu.download(&gpu.generate(&params).unwrap()).unwrap();
        let (worst, mean) = differences(&cpu.0, &on_gpu);
        eprintln!("generation, {size}^3: largest difference {worst:.2e}, mean {mean:.2e}");
        // Half precision alone rounds [0, 1] to within 2.4e-4; the noise itself agrees to ~1e-6.
        assert!(worst < 1e-3, "size {size}: largest difference {worst}");
        assert!(mean < 1e-4, "size {size}: mean difference {mean}");
    }
}

#[test]
fn bake_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let gas = nebula::generate(&GasParams { size: 40, seed: 3, ..GasParams::default() }, &Silent).unwrap();
    // Both bake the same half-precision gas, so that what differs is only the arithmetic.
    let on_gpu = gpu.upload(&gas.0).unwrap();
    let rounded = nebula::Density(gpu.download(&on_gpu).unwrap());
    // Inside; on voxel-centre planes (grid coordinate 20 of 40: world 0.025); outside on one
    // side; outside off a corner.
    let stars = [
        Vec3::ZERO,
        Vec3::new(0.31, -0.22, 0.13),
        Vec3::new(0.025, 0.025, -0.475),
        Vec3::new(2.5, 0.4, -0.1),
        Vec3::new(3.0, 2.5, -2.0),
    ];
    for star in stars {
        let params = EmissionParams { star, ..EmissionParams::default() };
        let cpu = nebula::bake(&rounded, &params, &Silent).unwrap();
        let baked = gpu.download(&gpu.bake(&on_gpu, &params).unwrap()).unwrap();
        let (worst, mean) = differences(&cpu.0, &baked);
        eprintln!("bake, star {star}: largest difference {worst:.2e}, mean {mean:.2e}");
        assert!(worst < 5e-3, "star {star}: largest difference {worst}");
        assert!(mean < 2e-4, "star {star}: mean difference {mean}");
    }
}

#[test]
fn the_thesis_image_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let gas_params = GasParams { size: 48, ..GasParams::default() };
    let emission_params = EmissionParams::default();
    let gas = nebula::generate(&gas_params, &Silent).unwrap();
    let emission = nebula::bake(&gas, &emission_params, &Silent).unwrap();
    let cameras = [Camera::default(), Camera { eye: Vec3::new(0.2, -0.1, 0.3), ..Camera::default() }];
    for camera in cameras {
        let params = thesis(160, 120);
        let cpu = nebula::raycast::render(&RenderVolume::new(&emission).unwrap(), &camera, &params, &Silent)
            .unwrap();
        // The CPU's emission volume rendered on the GPU...
        let uploaded = gpu.upload(&emission.0).unwrap();
        let same_volume = gpu.render(&uploaded, &camera, &params).unwrap();
        let psnr = psnr_u8(&to8(&cpu), &to8(&same_volume));
        eprintln!("render from {}: {psnr:.1} dB", camera.eye);
        assert!(psnr >= 40.0, "render from {}: {psnr:.1} dB", camera.eye);
        // ...and the whole pipeline on the GPU.
        let density = gpu.generate(&gas_params).unwrap();
        let baked = gpu.bake(&density, &emission_params).unwrap();
        let all_gpu = gpu.render(&baked, &camera, &params).unwrap();
        let psnr = psnr_u8(&to8(&cpu), &to8(&all_gpu));
        eprintln!("pipeline from {}: {psnr:.1} dB", camera.eye);
        assert!(psnr >= 40.0, "pipeline from {}: {psnr:.1} dB", camera.eye);
    }
}

#[test]
fn the_gpu_is_deterministic() {
    let Some(gpu) = gpu() else { return };
    let params = GasParams { size: 24, seed: 11, ..GasParams::default() };
    let once = || {
        let density = gpu.generate(&params).unwrap();
        let emission = gpu.bake(&density, &EmissionParams::default()).unwrap();
        gpu.render(
            &emission,
            &Camera::default(),
            &RenderParams { width: 64, height: 48, ..RenderParams::default() },
        )
        .unwrap()
    };
    assert_eq!(once(), once());
}
