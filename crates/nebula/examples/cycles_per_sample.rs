//! Cycles per sample of the fast caster: samples evaluated ÷ (time × threads × clock), for the
//! `thesis` 1024×768 frame of the default nebula and of a dense volume, at the sizes given.
//!
//! `cargo run --release -p nebula --example cycles_per_sample -- 32 256 512`
//!
//! Each volume is cast by both CPU casters: `rays` (the thesis's bits) and `slices` (plane by
//! plane, `--caster slices`), whose samples are the intermediate pixels blended on each plane.
//!
//! The clock is measured, not read: a chain of dependent integer additions runs at one a cycle.
//! The dense volume is the peer test: RGB = 2 × (H, O, S), alpha = H + O + S, so that
//! nearly every sample along a ray through the gas is evaluated.

use std::time::Instant;

use nebula::render::fast::{self, Canvas, RenderVolume};
use nebula::sys::simd;
use nebula::*;

/// Cycles a second, from 4 × 10^8 dependent additions (one cycle each on every x86 core).
#[cfg(target_arch = "x86_64")]
fn clock_hz() -> f64 {
    const ROUNDS: u64 = 4_000_000;
    let start = Instant::now();
    let mut x = 0u64;
    for _ in 0..ROUNDS {
        // 100 dependent additions: the loop's own counter runs beside them.
        // SAFETY: register arithmetic only.
        unsafe {
            std::arch::asm!(
                ".rept 100", "add {x}, 1", ".endr",
                x = inout(reg) x,
                options(nomem, nostack, pure),
            );
        }
    }
    std::hint::black_box(x);
    (ROUNDS * 100) as f64 / start.elapsed().as_secs_f64()
}

#[cfg(not(target_arch = "x86_64"))]
fn clock_hz() -> f64 {
    f64::NAN
}

/// The best of `runs` frames after a first one, into one canvas as a viewer casts them: (seconds,
/// samples).
fn measure(volume: &RenderVolume, params: &RenderParams, runs: usize) -> (f64, u64) {
    let mut best = (f64::MAX, 0);
    let mut canvas = Canvas::for_many_frames();
    let mut cast = || {
        fast::cast(volume, &Camera::default(), params, &mut canvas, &Silent).unwrap();
        canvas.samples()
    };
    cast();
    for _ in 0..runs {
        let start = Instant::now();
        let samples = cast();
        let seconds = start.elapsed().as_secs_f64();
        if seconds < best.0 {
            best = (seconds, samples);
        }
    }
    best
}

fn main() {
    // `--quick`: one 256x192 frame a volume, for counting instructions under valgrind.
    let quick = std::env::args().any(|a| a == "--quick");
    let sizes: Vec<usize> =
        std::env::args().skip(1).filter(|a| a != "--quick").map(|s| s.parse().expect("sizes")).collect();
    let sizes = if sizes.is_empty() { vec![32, 256] } else { sizes };
    let ((width, height), runs) = if quick { ((256, 192), 1) } else { ((1024, 768), 3) };
    let hz = clock_hz();
    let threads = rayon::current_num_threads();
    println!("clock {:.2} GHz, {threads} threads, SIMD {}", hz / 1e9, simd::active().name());
    println!(
        "{:>6} {:>8} {:>7} {:>12} {:>10} {:>12} {:>14}",
        "size", "volume", "caster", "samples", "frame ms", "ns/sample", "cycles/sample"
    );
    for &size in &sizes {
        let gas = generate(&GasParams { size, ..Preset::Thesis.gas() }, &Silent).unwrap();
        let emission = bake(&gas, &Preset::Thesis.emission_params(), &Silent).unwrap();
        let dense = Emission(
            Volume::from_voxels(
                size,
                gas.0.voxels().iter().map(|&[h, o, s, _]| [2.0 * h, 2.0 * o, 2.0 * s, h + o + s]).collect(),
            )
            .unwrap(),
        );
        drop(gas);
        for (name, light) in [("nebula", &emission), ("dense", &dense)] {
            let volume = RenderVolume::new(light).unwrap();
            for caster in Caster::ALL {
                let params = RenderParams { width, height, caster, ..Preset::Thesis.render_params() };
                let (seconds, samples) = measure(&volume, &params, runs);
                let ns = seconds * 1e9 * threads as f64 / samples as f64;
                println!(
                    "{size:>6} {name:>8} {:>7} {samples:>12} {:>10.1} {ns:>12.2} {:>14.1}",
                    caster.name(),
                    seconds * 1e3,
                    ns * hz / 1e9
                );
            }
        }
    }
}
