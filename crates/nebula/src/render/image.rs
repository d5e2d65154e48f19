//! The rendered image: linear light and accumulated opacity per pixel.

/// A rendered image: linear light in rgb and accumulated opacity in alpha, rows top to bottom.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Image {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height` pixels, row-major from the top left.
    pub pixels: Vec<[f32; 4]>,
}

impl Image {
    /// The pixel at column `i`, row `j`.
    pub fn pixel(&self, i: u32, j: u32) -> [f32; 4] {
        self.pixels[(j * self.width + i) as usize]
    }
}

/// Bytes an image of this size takes while rendering (saturating at `u64::MAX`, which no
/// machine has).
pub fn image_bytes(width: u32, height: u32) -> u64 {
    (u64::from(width) * u64::from(height)).saturating_mul(16)
}
