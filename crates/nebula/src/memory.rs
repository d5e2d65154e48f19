//! How much memory a job needs, so that a front end can refuse it before allocating anything.

use crate::render::image_bytes;
use crate::volume::volume_bytes;

/// Peak bytes of a job that holds `volumes` volumes of side `size` at once and, optionally, renders
/// an image of `(width, height)` (linear pixels plus the 8-bit copy). `None` means it overflows,
/// which no machine can hold.
pub fn job_bytes(size: usize, volumes: u64, image: Option<(u32, u32)>) -> Option<u64> {
    let volumes = volume_bytes(size)?.checked_mul(volumes)?;
    let image = image.map_or(0, |(w, h)| image_bytes(w, h) + u64::from(w) * u64::from(h) * 3);
    volumes.checked_add(image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_every_buffer() {
        // Two 256^3 volumes of 16-byte voxels: 512 MiB; a 1024x768 image: 12 + 2.25 MiB.
        assert_eq!(job_bytes(256, 2, None), Some(512 << 20));
        assert_eq!(job_bytes(256, 2, Some((1024, 768))), Some((512 << 20) + 1024 * 768 * 19));
        assert_eq!(job_bytes(usize::MAX / 2, 1, None), None);
    }
}
