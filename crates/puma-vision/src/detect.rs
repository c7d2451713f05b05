//! The fiducial detector: kornia-apriltag (the kornia project's pure-Rust port of the AprilTag
//! library's detector: adaptive threshold, segmentation, quad fitting with edge refinement,
//! decoding with error correction), the same path for the simulated camera's frames and a real
//! camera's or an image file's.

use kornia_apriltag::family::TagFamilyKind;
use kornia_apriltag::{AprilTagDecoder, DecodeTagsConfig};
use kornia_image::{Image, ImageSize};
use nalgebra::Vector2;

use crate::image::GrayImage;
use crate::VisionError;

/// One tag found in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagDetection {
    /// The tag's id in tag36h11.
    pub id: u16,
    /// The black square's corners (px), in `AprilTag::corners_m`'s order: bottom-left,
    /// bottom-right, top-right, top-left as the tag is printed.
    pub corners_px: [Vector2<f64>; 4],
    /// Bits corrected.
    pub hamming: u8,
    /// The decoder's margin (the mean difference of the bits' intensities from the threshold):
    /// low values mean a doubtful read.
    pub decision_margin: f64,
}

/// The smallest difference between a tile's brightest and darkest pixel (grey levels) for the
/// detector's adaptive threshold to split it into black and white; flatter tiles take their
/// neighbours' verdict. The AprilTag library's default is 5, for cameras whose noise stays
/// below that: with this project's simulated sensor (a few grey levels of noise) every flat
/// tile of a frame was split on noise, and tracing those specks was 10.4 ms of a 640 x 480
/// frame's detection; at 20 it is 1.3 ms with the tag's corners unchanged (to 1e-4 px),
/// measured on the hand camera's frame 0.4 m above the tag. A tag's own black and white
/// differ by far more (190 levels in the simulated scene); a camera whose tags show less contrast than 20 levels
/// needs its light fixed first.
pub const MIN_CONTRAST_LEVELS: u8 = 20;

/// A tag36h11 detector for frames of one size, with a thread pool of its own.
///
/// kornia parallelises with rayon, whose global pool has a thread per CPU and whose idle
/// threads spin a while before they sleep. On a sensor PC that also renders, encodes and runs
/// a servo loop (two cores here), those spinning threads took the CPU from the frame's own
/// render: a frame that took 12 ms alone took 30 ms in `puma serve`. A detector therefore
/// runs on its own pool, of one thread by default ([`TagDetector::with_threads`] for more).
pub struct TagDetector {
    decoder: AprilTagDecoder,
    size: ImageSize,
    pool: rayon::ThreadPool,
}

impl TagDetector {
    /// A detector for `width` x `height` frames, on one thread.
    pub fn new(width: usize, height: usize) -> Result<Self, VisionError> {
        Self::with_threads(width, height, 1)
    }

    /// A detector for `width` x `height` frames whose work is spread over `threads` (at least
    /// one).
    pub fn with_threads(width: usize, height: usize, threads: usize) -> Result<Self, VisionError> {
        let mut config = DecodeTagsConfig::new(vec![TagFamilyKind::Tag36H11])
            .map_err(|e| VisionError::Detector(format!("{e:?}")))?;
        // Quads fitted on the full-resolution frame: the corners the controllers servo on
        // are worth the time (the default halves the frame first).
        config.downscale_factor = 1;
        config.min_white_black_difference = MIN_CONTRAST_LEVELS;
        let size = ImageSize { width, height };
        let decoder = AprilTagDecoder::new(config, size)
            .map_err(|e| VisionError::Detector(format!("{e:?}")))?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads.max(1))
            .thread_name(|k| format!("puma-detector-{k}"))
            .build()
            .map_err(|e| VisionError::Detector(format!("the detector's threads: {e}")))?;
        Ok(Self {
            decoder,
            size,
            pool,
        })
    }

    /// The frame size it detects in (width, height).
    pub fn size(&self) -> (usize, usize) {
        (self.size.width, self.size.height)
    }

    /// The tags in `frame`.
    pub fn detect(&mut self, frame: &GrayImage) -> Result<Vec<TagDetection>, VisionError> {
        if frame.width != self.size.width || frame.height != self.size.height {
            return Err(VisionError::Invalid {
                field: "frame size",
                value: (frame.width * frame.height) as f64,
                expected: "the detector's width x height",
            });
        }
        let image: Image<u8, 1> = Image::new(self.size, frame.pixels.clone())
            .map_err(|e| VisionError::Detector(format!("{e:?}")))?;
        let decoder = &mut self.decoder;
        let found = self.pool.install(|| decoder.decode(&image));
        self.decoder.clear();
        let found = found.map_err(|e| VisionError::Detector(format!("{e:?}")))?;
        Ok(found
            .into_iter()
            .map(|d| {
                // The quad's corners are in the order they were fitted, whatever the tag's
                // orientation; its homography, turned by the decoded rotation, maps the tag's
                // own square [-1, 1]^2 (x right, y down as printed) onto the image. The
                // detector's pixel (i, j) spans [i, i + 1) x [j, j + 1): its centre is at
                // (i + 0.5, j + 0.5), this crate's at (i, j).
                let c = |x: f32, y: f32| {
                    let p = d.quad.homography_project(x, y);
                    Vector2::new(p.x as f64 - 0.5, p.y as f64 - 0.5)
                };
                TagDetection {
                    id: d.id,
                    corners_px: [c(-1.0, 1.0), c(1.0, 1.0), c(1.0, -1.0), c(-1.0, -1.0)],
                    hamming: d.hamming,
                    decision_margin: d.decision_margin as f64,
                }
            })
            .collect())
    }
}
