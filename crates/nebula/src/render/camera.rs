//! The pinhole camera: one ray per pixel, through the pixel's centre, pixel (0, 0) at the top left.

use glam::Vec3;

use crate::error::Result;
use crate::params::Camera;

/// A camera fixed to an image size, ready to hand out rays.
#[derive(Debug, Clone, Copy)]
pub struct RayGenerator {
    eye: Vec3,
    forward: Vec3,
    /// Right, scaled to the half-width of the image plane at distance 1.
    right: Vec3,
    /// Up, scaled to the half-height of the image plane at distance 1.
    up: Vec3,
    inv_width: f32,
    inv_height: f32,
}

impl RayGenerator {
    /// Rays of `camera` for a `width` x `height` image.
    pub fn new(camera: &Camera, width: u32, height: u32) -> Result<Self> {
        camera.validate()?;
        let forward = (camera.target - camera.eye).normalize();
        let right = forward.cross(camera.up.normalize()).normalize();
        let up = right.cross(forward);
        if !(forward.is_finite() && right.is_finite() && up.is_finite()) {
            return Err(crate::Error::invalid(
                "up",
                "a direction not parallel to the view direction",
                camera.up,
            ));
        }
        let half_height = (camera.fov_y_degrees.to_radians() * 0.5).tan();
        let half_width = half_height * width as f32 / height as f32;
        Ok(RayGenerator {
            eye: camera.eye,
            forward,
            right: right * half_width,
            up: up * half_height,
            inv_width: 1.0 / width as f32,
            inv_height: 1.0 / height as f32,
        })
    }

    /// Where every ray starts.
    pub fn eye(&self) -> Vec3 {
        self.eye
    }

    /// The forward direction, and right and up scaled to the image plane's half-width and
    /// half-height at distance 1: a shader builds the same rays from these.
    pub fn basis(&self) -> (Vec3, Vec3, Vec3) {
        (self.forward, self.right, self.up)
    }

    /// The unit direction of the ray through the centre of pixel (column `i`, row `j`).
    #[inline]
    pub fn direction(&self, i: u32, j: u32) -> Vec3 {
        let sx = (i as f32 + 0.5) * self.inv_width * 2.0 - 1.0;
        let sy = 1.0 - (j as f32 + 0.5) * self.inv_height * 2.0;
        (self.forward + self.right * sx + self.up * sy).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera { eye: Vec3::new(0.0, 0.0, 3.0), target: Vec3::ZERO, up: Vec3::Y, fov_y_degrees: 90.0 }
    }

    #[test]
    fn the_centre_pixel_looks_at_the_target() {
        let rays = RayGenerator::new(&camera(), 3, 3).unwrap();
        assert!((rays.direction(1, 1) - Vec3::NEG_Z).length() < 1e-6);
    }

    #[test]
    fn pixel_zero_is_top_left_and_spans_the_field_of_view() {
        let rays = RayGenerator::new(&camera(), 4, 2).unwrap();
        let d = rays.direction(0, 0);
        assert!(d.x < 0.0 && d.y > 0.0, "{d}");
        // Pixel centres of a 2-row image at 90 degrees sit at half the half-height: tan = 0.5.
        assert!((d.y / -d.z - 0.5).abs() < 1e-6);
        // Aspect 2: the first column's centre is at 3/4 of the half-width of 2.
        assert!((d.x / -d.z + 1.5).abs() < 1e-6);
    }
}
