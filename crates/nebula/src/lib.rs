//! Procedural emission nebulae after Carlson (2011), "A rendering method for simulated emission
//! nebulae": gas from octaves of improved Perlin noise, an emission volume baked from the optical
//! depth toward an ionizing star, and front-to-back ray casting.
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

pub mod alloc;
pub mod camera;
pub mod compare;
pub mod emission;
mod error;
pub mod generate;
pub mod io;
pub mod memory;
pub mod noise;
pub mod noise_grid;
pub mod params;
mod progress;
pub mod raycast;
pub mod render;
pub mod simd;
pub mod sweep;
pub mod tonemap;
pub mod volume;

pub use emission::bake;
pub use error::{Error, Result, human_bytes};
pub use generate::generate;
pub use glam::{Vec3, Vec4};
pub use params::{
    BakeMethod, Camera, EmissionParams, GasParams, Palette, Preset, Ramp, RenderParams, ToneMap, ToneParams,
};
pub use progress::{Progress, Silent, Stage};
pub use render::{Image, render};
pub use volume::{Density, Emission, Volume};
