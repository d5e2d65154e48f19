//! Frames per second of the default look on the GPU, and the rebake, for `bench/gpu.sh`.
//!
//! `cargo run --release -p nebula-gpu --example gpu_bench -- [FRAMES] [SIZE:WIDTHxHEIGHT ...]`
//!
//! For each case the default preset's gas is generated on the device, baked keeping its depths
//! (render-time fronts), and cast with detail and reddening into a display target, tone mapped
//! there, as the viewer draws: nothing is read back. The frames are submitted back to back and
//! timed to the device's idle; the rebake (the bake again, as moving a star asks) is timed at
//! the first case's size.

use std::time::Instant;

use nebula::{Camera, GasParams, Preset, RenderParams};
use nebula_gpu::{Gpu, Light};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let frames: u32 = args.next().map_or(Ok(200), |s| s.parse())?;
    let mut cases: Vec<(usize, u32, u32)> = Vec::new();
    for case in args {
        let parse = || -> Option<(usize, u32, u32)> {
            let (size, image) = case.split_once(':')?;
            let (w, h) = image.split_once('x')?;
            Some((size.parse().ok()?, w.parse().ok()?, h.parse().ok()?))
        };
        cases.push(parse().ok_or_else(|| format!("{case}: expected SIZE:WIDTHxHEIGHT, as 256:1024x768"))?);
    }
    if cases.is_empty() {
        cases = vec![(256, 1024, 768), (512, 3840, 2160)];
    }
    let gpu = Gpu::headless()?;
    let info = gpu.adapter();
    println!(
        "adapter: {} ({:?}, {:?}, driver {} {})",
        info.name, info.device_type, info.backend, info.driver, info.driver_info
    );
    let preset = Preset::Default;
    let emission_params = preset.emission_params();
    let bands = nebula::bake::Bands::of(&emission_params);
    let tone = preset.tone_params();
    for (k, &(size, width, height)) in cases.iter().enumerate() {
        let t = Instant::now();
        let density = gpu.generate(&GasParams { size, ..preset.gas() })?;
        gpu.wait()?;
        let generated = t.elapsed();
        let t = Instant::now();
        let (_, depths) = gpu.bake_keeping_depths(&density, &emission_params)?;
        gpu.wait()?;
        println!(
            "{size}^3: generate {:.1} ms, bake {:.1} ms (the first of each: compiles and allocates)",
            generated.as_secs_f64() * 1e3,
            t.elapsed().as_secs_f64() * 1e3
        );
        if k == 0 {
            // The rebake: best and median of several, each waited for.
            let mut times: Vec<f64> = (0..9)
                .map(|_| {
                    let t = Instant::now();
                    let baked = gpu.bake_keeping_depths(&density, &emission_params);
                    let waited = gpu.wait();
                    baked.and(waited).map(|_| t.elapsed().as_secs_f64() * 1e3)
                })
                .collect::<Result<_, _>>()?;
            times.sort_by(f64::total_cmp);
            println!(
                "{size}^3: rebake {:.2} ms median, {:.2} ms best (target <= 16 ms at 256^3)",
                times[4], times[0]
            );
        }
        let light = Light::Fronts { density: &density, depths: &depths, bands };
        let params = RenderParams { width, height, ..preset.render_params() };
        let camera = Camera::default();
        let target = gpu.display_target(width, height)?;
        for _ in 0..3 {
            gpu.render_to(light, &camera, &params, &tone, None, None, &target)?;
        }
        gpu.wait()?;
        let t = Instant::now();
        for _ in 0..frames {
            gpu.render_to(light, &camera, &params, &tone, None, None, &target)?;
        }
        gpu.wait()?;
        let seconds = t.elapsed().as_secs_f64();
        println!(
            "{size}^3 at {width}x{height}: {:.1} fps ({frames} frames in {seconds:.3} s, {:.3} ms a frame)",
            f64::from(frames) / seconds,
            seconds * 1e3 / f64::from(frames)
        );
    }
    Ok(())
}
