//! Procedural emission nebulae after Carlson (2011), "A rendering method for simulated emission
//! nebulae": gas from octaves of improved Perlin noise, an emission volume baked from the optical
//! depth toward an ionizing star, and front-to-back ray casting.
//!
//! Start with [`Nebula`]: a scene prepared once (gas, stars, light, the caster's copy), on the CPU
//! or on a [`pipeline::Device`], then rendered from any camera. The default nebula, byte for byte
//! what `nebula render` writes (here at a small size; `examples/quickstart.rs` at 1024x768):
//!
//! ```
//! use nebula::io::AtomicFile;
//! use nebula::pipeline::{Nebula, Options, Source, still::Still};
//! use nebula::{Camera, GasParams, Preset, RenderParams, Silent};
//!
//! let preset = Preset::Default;
//! let gas = GasParams { size: 24, ..preset.gas() };
//! let options = Options::of_preset(preset, gas.seed);
//! let nebula = Nebula::prepare(Source::of_preset(preset, gas), options, &Silent)?;
//! let render = RenderParams { width: 64, height: 48, ..preset.render_params() };
//! let camera = nebula.frame(&Camera::default(), 64.0 / 48.0, &Silent);
//! let image = nebula.render(&camera, &render, &Silent)?;
//! let dir = tempfile::tempdir().unwrap();
//! let out = dir.path().join("nebula.png");
//! Still::Png { sixteen: false }.write(AtomicFile::create(&out)?, &image, &preset.tone_params())?;
//! assert!(std::fs::read(&out).unwrap().starts_with(b"\x89PNG"));
//! # Ok::<(), nebula::Error>(())
//! ```
//!
//! The modules follow the pipeline, and each imports only from those above it in this list:
//! `sys` (SIMD, allocation, progress, the memory available), `grid` (volumes and the cube),
//! `params`, then the stages `gas` (stage 1), `bake` (stage 2), `render` (stage 3) and `tonemap`,
//! then `skybox`, `io` and `memory`, which know every stage, and last `pipeline`, which assembles
//! them into a [`Nebula`]. A test (`layers_import_downward`) checks it.
//!
//! Files are read and written only through [`io`]; `sys::sysmem` reads `/proc` and the cgroup
//! files for the memory available. The library never prints, and returns an [`Error`] (never
//! panics) on bad input. Every stage is deterministic whatever the number of threads.

mod error;
pub mod sys;

pub mod grid;
pub mod params;

pub mod gas;

pub mod bake;

pub mod render;

pub mod tonemap;

pub mod skybox;

pub mod io;
pub mod memory;

pub mod pipeline;

pub use bake::bake;
pub use error::{Error, Result, human_bytes};
pub use gas::generate;
pub use glam::{Vec3, Vec4};
pub use grid::{Density, Emission, Volume};
pub use params::{
    BakeMethod, Camera, Caster, EmissionParams, GasParams, Model, Palette, PhysicalParams, Preset, Ramp,
    RenderParams, Scene, Star, StarPlacement, ToneMap, ToneParams,
};
pub use pipeline::Nebula;
pub use render::Image;
pub use render::reference::render_reference;
pub use sys::progress::{Progress, Silent, Stage};
