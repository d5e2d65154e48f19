//! Frame time of the fast renderer per SIMD level, and of the reference, at the default view.
//! `cargo run --release -p nebula --example render_speed -- 256`
use nebula::*;
use std::time::Instant;
fn main() {
    let size: usize = std::env::args().nth(1).map_or(256, |s| s.parse().unwrap());
    let gas = generate(&GasParams { size, ..GasParams::default() }, &Silent).unwrap();
    let emission = bake(&gas, &EmissionParams::default(), &Silent).unwrap();
    let t = Instant::now();
    let volume = nebula::render::fast::RenderVolume::new(&emission).unwrap();
    println!("prepare {:?}, empty blocks {:.1}%", t.elapsed(), volume.empty_fraction() * 100.0);
    for preset in Preset::ALL {
        let params = preset.render_params();
        for level in nebula::sys::simd::Level::ALL {
            let mut best = f64::MAX;
            for _ in 0..5 {
                let t = Instant::now();
                let mut canvas = nebula::render::fast::Canvas::at_level(level);
                nebula::render::fast::cast(&volume, &Camera::default(), &params, &mut canvas, &Silent)
                    .unwrap();
                best = best.min(t.elapsed().as_secs_f64());
            }
            println!("{preset:?} {level:?}: {:.1} ms", best * 1e3);
        }
    }
}
