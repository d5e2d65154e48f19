//! The fast casters' fidelity on the default look: each against a converged reference, the rays
//! caster at a quarter of the step without jitter, tone-mapped to 8 bits as the tests compare
//! (the cast alone: no sky, no stars), from outside and inside the cloud.
//!
//! `cargo run --release -p nebula --example caster_fidelity -- 256 [SEED]`

use std::time::Instant;

use nebula::pipeline::{Nebula, Options, Source};
use nebula::sys::compare::psnr_u8;
use nebula::{Camera, Caster, GasParams, Preset, RenderParams, Silent};

fn main() -> nebula::Result<()> {
    let mut args = std::env::args().skip(1);
    let size: usize = args.next().map_or(256, |s| s.parse().expect("a size"));
    let seed: u64 = args.next().map_or(1, |s| s.parse().expect("a seed"));
    let preset = Preset::Default;
    let gas = GasParams { size, seed, ..preset.gas() };
    let nebula = Nebula::prepare(Source::of_preset(preset, gas), Options::of_preset(preset, seed), &Silent)?;
    let base = RenderParams { width: 512, height: 384, ..preset.render_params() };
    let framed = nebula.frame(&Camera::default(), 4.0 / 3.0, &Silent);
    let inside = Camera {
        eye: glam::Vec3::new(0.1, 0.05, 0.2),
        target: glam::Vec3::new(-0.5, 0.0, -0.6),
        ..Camera::default()
    };
    let tone = preset.tone_params();
    for (name, camera) in [("outside (framed)", framed), ("inside", inside)] {
        let to8 = |params: &RenderParams| -> nebula::Result<(Vec<u8>, f64)> {
            let t = Instant::now();
            let image = nebula.cast(&camera, params, &Silent)?;
            let seconds = t.elapsed().as_secs_f64();
            Ok((nebula::tonemap::to_rgb8(&image, &tone)?, seconds))
        };
        let (reference, _) = to8(&RenderParams {
            step: base.step / 4.0,
            jitter: false,
            caster: Caster::Rays,
            ..base.clone()
        })?;
        for (label, params) in [
            ("rays", RenderParams { caster: Caster::Rays, ..base.clone() }),
            ("rays, no jitter", RenderParams { caster: Caster::Rays, jitter: false, ..base.clone() }),
            ("slices", RenderParams { caster: Caster::Slices, ..base.clone() }),
            (
                "slices at the reference's step",
                RenderParams { caster: Caster::Slices, step: base.step / 4.0, ..base.clone() },
            ),
        ] {
            let (image, seconds) = to8(&params)?;
            println!(
                "{size}^3 seed {seed} {name}: {label}: {:.2} dB against the reference, {:.0} ms",
                psnr_u8(&reference, &image),
                seconds * 1e3
            );
        }
    }
    Ok(())
}
