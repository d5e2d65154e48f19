//! The sky behind the nebula: what a long exposure records where there is no gas.
//!
//! A deep frame is never black. The night sky's airglow and unresolved starlight set a floor,
//! and the Galaxy's diffuse warm ionized gas glows in Hα over the whole plane, in patches
//! (Haffner et al. 2003, ApJS 149, 405: a few rayleighs at high latitude, tens near the plane;
//! an H II region's rim is thousands). Both lie behind the nebula and are seen through its
//! dust: each pixel receives them times the transmittance its ray kept, reddened by
//! `params::extinction`, so that dark clouds show against them, red at their edges.
//!
//! The glow depends on the direction alone, so skybox faces and animation frames join up.

use glam::Vec3;
use rayon::prelude::*;

use super::Image;
use super::camera::RayGenerator;
use super::stars::blackbody_rgb;
use crate::error::Result;
use crate::gas::noise::Fbm;
use crate::params::Camera;
use crate::params::extinction::{DISPLAY_NM, channel_extinction, reddened};

/// The airglow and unresolved starlight, in the casters' linear units: a few display levels
/// over black after the default stretch, a fiftieth of a bright rim.
pub const AIRGLOW: f32 = 0.004;
/// The airglow's colour temperature in kelvin: the night sky's continuum is warm.
pub const AIRGLOW_KELVIN: f32 = 4500.0;
/// The diffuse Hα where it is brightest, in the same units: still ten times fainter than the
/// nebula's fronts.
pub const DIFFUSE: f32 = 0.03;
/// The diffuse gas's patches: noise cycles over a unit direction.
const DIFFUSE_FREQUENCY: f32 = 2.5;
const DIFFUSE_OCTAVES: usize = 5;

/// The sky of one nebula: the airglow, and diffuse gas of `colour` (the palette's hydrogen, as
/// the picture shows it) in patches seeded by `seed`.
#[derive(Debug, Clone)]
pub struct SkyGlow {
    airglow: [f32; 3],
    colour: [f32; 3],
    patches: Fbm,
}

impl SkyGlow {
    /// The sky of `seed`, its diffuse gas in `colour` (linear RGB).
    pub fn new(seed: u64, colour: [f32; 3]) -> SkyGlow {
        SkyGlow {
            airglow: blackbody_rgb(AIRGLOW_KELVIN).map(|c| c * AIRGLOW),
            colour: colour.map(|c| c.max(0.0) * DIFFUSE),
            patches: Fbm::new(seed ^ 0x534b_5947_4c4f_5700, DIFFUSE_OCTAVES).with_gain(0.55),
        }
    }

    /// The light arriving from `direction` (a unit vector) before the nebula dims it.
    pub fn radiance(&self, direction: Vec3) -> [f32; 3] {
        let p = direction * DIFFUSE_FREQUENCY;
        let v = self.patches.sample([p.x, p.y, p.z]);
        // Patches with soft edges covering about half the sky, brightest where the noise peaks.
        let t = ((v + 0.15) / 0.9).clamp(0.0, 1.0);
        let patch = t * t * (3.0 - 2.0 * t);
        std::array::from_fn(|c| self.airglow[c] + self.colour[c] * patch * patch)
    }

    /// Adds the sky to `image` (cast by `camera`), each pixel's share dimmed and reddened by the
    /// transmittance `1 - A` its ray kept. Deterministic: each pixel depends on its ray alone.
    pub fn draw(&self, image: &mut Image, camera: &Camera) -> Result<()> {
        let (width, height) = (image.width, image.height);
        let rays = RayGenerator::new(camera, width.max(1), height.max(1))?;
        let extinction = channel_extinction(DISPLAY_NM);
        image.pixels.par_chunks_mut(width.max(1) as usize).enumerate().for_each(|(j, row)| {
            for (i, pixel) in row.iter_mut().enumerate() {
                let kept = reddened(1.0 - pixel[3], extinction);
                let light = self.radiance(rays.direction(i as u32, j as u32));
                for c in 0..3 {
                    pixel[c] += kept[c] * light[c];
                }
            }
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sky_is_never_black_and_faint_beside_a_front() {
        let sky = SkyGlow::new(5, [0.7, 0.6, 0.3]);
        let mut seen = (f32::MAX, 0.0f32);
        for k in 0..2000 {
            let z = k as f32 / 1000.0 - 1.0;
            let phi = k as f32 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            let l = sky.radiance(Vec3::new(r * phi.cos(), r * phi.sin(), z));
            let peak = l[0].max(l[1]).max(l[2]);
            seen = (seen.0.min(peak), seen.1.max(peak));
        }
        assert!(seen.0 >= AIRGLOW * 0.5, "the darkest sky {}", seen.0);
        assert!(seen.1 > 3.0 * seen.0, "no patches: {seen:?}");
        assert!(seen.1 <= AIRGLOW + DIFFUSE, "{seen:?}");
    }

    #[test]
    fn opaque_gas_hides_the_sky_and_thin_dust_reddens_it() {
        let sky = SkyGlow::new(1, [1.0, 1.0, 1.0]);
        let camera = Camera::default();
        let pixels = [0.0, 0.5, 0.9, 1.0].map(|a| [0.0, 0.0, 0.0, a]).to_vec();
        let mut image = Image { width: 4, height: 1, pixels };
        sky.draw(&mut image, &camera).unwrap();
        let [clear, half, thick, opaque] = [0, 1, 2, 3].map(|i| image.pixels[i]);
        assert_eq!(opaque[..3], [0.0; 3]);
        assert!(clear[2] > half[2] && half[2] > thick[2]);
        // Behind dust, blue loses more than red: the ratio red / blue grows with the opacity.
        let ratio = |p: [f32; 4]| p[0] / p[2];
        assert!(ratio(half) > ratio(clear) && ratio(thick) > ratio(half));
    }
}
