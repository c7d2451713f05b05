//! What the simulated camera sees: a planar tag on a uniform background, drawn through the
//! camera's own lens model.
//!
//! For each pixel the ray through it (the lens undistorted: the camera's exact inverse model)
//! meets the tag's plane at a point whose cell gives black, white or the background. A pixel
//! whose centre and four corners all see the same surface takes that value; a pixel an edge
//! crosses is averaged over 4 x 4 sub-samples (its rays interpolated bilinearly between the
//! rays of its corners: the lens is smooth at that scale), which is the anti-aliasing a real
//! sensor's pixel area does. The rays of the pixels' centres and corners depend only on the
//! camera: they are computed once, when the renderer is made.

use nalgebra::{Point3, Vector2, Vector3};

use crate::camera::PinholeCamera;
use crate::image::GrayImage;
use crate::tag::{AprilTag, Surface};
use puma_model::Pose;

/// Sub-samples per pixel edge where an edge crosses the pixel.
const SUPERSAMPLE: usize = 4;

/// Grey levels of the scene (0-255): the tag's black and white under the scene's light, and
/// the surface it lies on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shading {
    /// A black cell.
    pub black: f64,
    /// A white cell.
    pub white: f64,
    /// Outside the tag.
    pub background: f64,
}

impl Default for Shading {
    /// Matte print under even light: black 30, white 220, a grey table 110.
    fn default() -> Self {
        Self {
            black: 30.0,
            white: 220.0,
            background: 110.0,
        }
    }
}

/// The renderer of one camera.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: PinholeCamera,
    /// Undistorted normalised coordinates of the pixels' corners, `(width + 1) x (height + 1)`
    /// row by row (corner `(i, j)` at pixel coordinates `(i - 0.5, j - 0.5)`).
    corner_rays: Vec<Vector2<f64>>,
    /// The same of the pixels' centres.
    centre_rays: Vec<Vector2<f64>>,
}

impl Renderer {
    /// The renderer of `camera` (checked).
    pub fn new(camera: PinholeCamera) -> Result<Self, crate::camera::CameraError> {
        camera.validate()?;
        let (w, h) = (camera.width, camera.height);
        let mut corner_rays = Vec::with_capacity((w + 1) * (h + 1));
        for j in 0..=h {
            for i in 0..=w {
                corner_rays.push(camera.normalised(&Vector2::new(i as f64 - 0.5, j as f64 - 0.5)));
            }
        }
        let mut centre_rays = Vec::with_capacity(w * h);
        for j in 0..h {
            for i in 0..w {
                centre_rays.push(camera.normalised(&Vector2::new(i as f64, j as f64)));
            }
        }
        Ok(Self {
            camera,
            corner_rays,
            centre_rays,
        })
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// Draws `tag`, at `camera_from_tag`, into `out` (resized to the camera's image).
    pub fn render(
        &self,
        tag: &AprilTag,
        camera_from_tag: &Pose,
        shading: &Shading,
        out: &mut GrayImage,
    ) {
        let (w, h) = (self.camera.width, self.camera.height);
        out.width = w;
        out.height = h;
        out.pixels.resize(w * h, 0);
        let plane = TagPlane::new(camera_from_tag);
        let value = |n: &Vector2<f64>| match plane.surface(tag, n) {
            Surface::Black => shading.black,
            Surface::White => shading.white,
            Surface::Outside => shading.background,
        };
        for j in 0..h {
            for i in 0..w {
                let corners = [
                    self.corner_rays[j * (w + 1) + i],
                    self.corner_rays[j * (w + 1) + i + 1],
                    self.corner_rays[(j + 1) * (w + 1) + i],
                    self.corner_rays[(j + 1) * (w + 1) + i + 1],
                ];
                let centre = plane.surface(tag, &self.centre_rays[j * w + i]);
                let uniform = corners.iter().all(|c| plane.surface(tag, c) == centre);
                let level = if uniform {
                    value(&self.centre_rays[j * w + i])
                } else {
                    let mut sum = 0.0;
                    for sj in 0..SUPERSAMPLE {
                        let b = (sj as f64 + 0.5) / SUPERSAMPLE as f64;
                        for si in 0..SUPERSAMPLE {
                            let a = (si as f64 + 0.5) / SUPERSAMPLE as f64;
                            let n = corners[0] * ((1.0 - a) * (1.0 - b))
                                + corners[1] * (a * (1.0 - b))
                                + corners[2] * ((1.0 - a) * b)
                                + corners[3] * (a * b);
                            sum += value(&n);
                        }
                    }
                    sum / (SUPERSAMPLE * SUPERSAMPLE) as f64
                };
                out.pixels[j * w + i] = level.round().clamp(0.0, 255.0) as u8;
            }
        }
    }

    /// Where the tag's black-square corners project (px), in [`AprilTag::corners_m`]'s order:
    /// the truth a detection is checked against.
    pub fn corner_pixels(
        &self,
        tag: &AprilTag,
        camera_from_tag: &Pose,
    ) -> Option<[Vector2<f64>; 4]> {
        let mut out = [Vector2::zeros(); 4];
        for (k, c) in tag.corners_m().iter().enumerate() {
            let p = camera_from_tag * Point3::new(c.x, c.y, 0.0);
            out[k] = self.camera.project(&p)?;
        }
        Some(out)
    }
}

/// The tag's plane in the camera frame, for ray intersections.
struct TagPlane {
    origin: Vector3<f64>,
    normal: Vector3<f64>,
    x_axis: Vector3<f64>,
    y_axis: Vector3<f64>,
}

impl TagPlane {
    fn new(camera_from_tag: &Pose) -> Self {
        let r = camera_from_tag.rotation.matrix();
        Self {
            origin: camera_from_tag.translation.vector,
            normal: r.column(2).into_owned(),
            x_axis: r.column(0).into_owned(),
            y_axis: r.column(1).into_owned(),
        }
    }

    /// What the ray of normalised coordinates `n` meets.
    fn surface(&self, tag: &AprilTag, n: &Vector2<f64>) -> Surface {
        let d = Vector3::new(n.x, n.y, 1.0);
        let denominator = self.normal.dot(&d);
        if denominator.abs() < 1e-12 {
            return Surface::Outside;
        }
        let s = self.normal.dot(&self.origin) / denominator;
        if s <= 0.0 {
            return Surface::Outside;
        }
        let rel = d * s - self.origin;
        tag.surface_at(self.x_axis.dot(&rel), self.y_axis.dot(&rel))
    }
}
