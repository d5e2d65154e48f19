//! Stage 3: rendering. The image and the blending rules every caster shares, the pinhole camera,
//! the straightforward reference caster, and the fast caster the front ends use.

pub mod camera;
pub mod detail;
pub mod fast;
pub mod framing;
pub mod fronts;
mod image;
pub mod light;
pub mod reference;
mod sampling;
pub mod sky;
pub mod stars;

pub use image::{Image, image_bytes};
pub use light::{CpuLight, Light, LightRef};
pub use sampling::{ALPHA_PER_STEP, Blend, COLOUR_PER_STEP, jitter_offset, sample_count};
