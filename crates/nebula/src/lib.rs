//! Procedural emission nebulae after Carlson (2011), "A rendering method for simulated emission
//! nebulae": gas from octaves of improved Perlin noise, an emission volume baked from the optical
//! depth toward an ionizing star, and front-to-back ray casting.
//!
//! The modules follow the pipeline, and each imports only from those above it in this list:
//! `sys` (SIMD, allocation, progress), `grid` (volumes and the cube), `params`, then the stages
//! `gas` (stage 1), `bake` (stage 2), `render` (stage 3) and `tonemap`, and last `io` and
//! `memory`, which know every stage. A test (`layers_import_downward`) checks it.
//!
//! The library does no IO except in [`io`], never prints, and returns an [`Error`] (never panics)
//! on bad input. Every stage is deterministic whatever the number of threads.
//!
//! ```
//! use nebula::{Camera, EmissionParams, GasParams, RenderParams, Silent};
//! let gas = nebula::generate(&GasParams { size: 16, ..GasParams::default() }, &Silent)?;
//! let emission = nebula::bake(&gas, &EmissionParams::default(), &Silent)?;
//! let params = RenderParams { width: 8, height: 6, ..RenderParams::default() };
//! let image = nebula::render(&emission, &Camera::default(), &params, &Silent)?;
//! assert_eq!(image.pixels.len(), 48);
//! # Ok::<(), nebula::Error>(())
//! ```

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
pub use render::reference::render;
pub use sys::progress::{Progress, Silent, Stage};
