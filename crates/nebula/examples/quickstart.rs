//! Quick start: the default nebula through the library's public API, byte for byte the PNG that
//! `nebula render -o OUT.png` writes (`crates/nebula-cli/tests/quickstart.rs` holds it to that).
//!
//! `cargo run --release -p nebula --example quickstart -- OUT.png`

use std::path::Path;

use nebula::io::AtomicFile;
use nebula::pipeline::{Nebula, Options, Source, still::Still};
use nebula::{Camera, GasParams, Preset, RenderParams, Silent};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "quickstart.png".into());
    Ok(render_default(Path::new(&out), GasParams::default().size, (1024, 768))?)
}

/// The default preset's nebula on a grid of `size`^3 voxels, `width` x `height` pixels, as a PNG.
pub fn render_default(out: &Path, size: usize, (width, height): (u32, u32)) -> nebula::Result<()> {
    let preset = Preset::Default;
    let gas = GasParams { size, ..preset.gas() };
    let options = Options::of_preset(preset, gas.seed);
    let nebula = Nebula::prepare(Source::of_preset(preset, gas), options, &Silent)?;
    let render = RenderParams { width, height, ..preset.render_params() };
    let camera = nebula.frame(&Camera::default(), width as f32 / height as f32, &Silent);
    let image = nebula.render(&camera, &render, &Silent)?;
    // The exposure metered on the picture's highlights, as the preset asks.
    let tone = nebula.metered(&camera, &render, &preset.tone_params(), &Silent)?;
    Still::Png { sixteen: false }.write(AtomicFile::create(out)?, &image, &tone)
}
