//! A grayscale frame: 8 bits a pixel, row by row.

/// A grayscale image, row-major, one byte a pixel (0 black, 255 white).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage {
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// `width * height` bytes, row by row.
    pub pixels: Vec<u8>,
}

impl GrayImage {
    /// A uniform image of `value`.
    pub fn filled(width: usize, height: usize, value: u8) -> Self {
        Self {
            width,
            height,
            pixels: vec![value; width * height],
        }
    }

    /// The pixel in column `u`, row `v`.
    pub fn at(&self, u: usize, v: usize) -> u8 {
        self.pixels[v * self.width + u]
    }
}
