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
use serde::{Deserialize, Serialize};

use crate::camera::PinholeCamera;
use crate::image::GrayImage;
use crate::tag::{AprilTag, Surface};
use puma_model::Pose;

/// Sub-samples per pixel edge where an edge crosses the pixel.
const SUPERSAMPLE: usize = 4;

/// Grey levels of the scene (0-255) and the lens's light fall-off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Shading {
    /// A black cell.
    pub black: f64,
    /// A white cell.
    pub white: f64,
    /// Outside the tag.
    pub background: f64,
    /// Vignetting, 0 (none) to 1 (the natural cos^4 fall-off of a simple lens: the image's
    /// corners of the nominal camera get 64 % of the centre's light).
    pub vignetting: f64,
}

impl Default for Shading {
    /// Matte print under even light: black 30, white 220, a grey table 110, no vignetting.
    fn default() -> Self {
        Self {
            black: 30.0,
            white: 220.0,
            background: 110.0,
            vignetting: 0.0,
        }
    }
}

/// One target as the camera sees it at one instant of an exposure.
#[derive(Debug, Clone, Copy)]
pub struct TagView<'a> {
    /// The target.
    pub tag: &'a AprilTag,
    /// Its frame in the camera frame at that instant.
    pub camera_from_tag: Pose,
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
    /// `cos^4` of each pixel's angle off the optical axis.
    cos4: Vec<f32>,
    /// [`Renderer::render`]'s light before quantisation, kept between frames.
    scratch: std::cell::RefCell<Vec<f32>>,
}

/// Points projected along each edge of a tag's outer square to bound it in the image (the
/// lens bends straight edges).
const EDGE_SAMPLES: usize = 8;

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
        let cos4 = centre_rays
            .iter()
            .map(|n| {
                let c2 = 1.0 / (1.0 + n.norm_squared());
                (c2 * c2) as f32
            })
            .collect();
        Ok(Self {
            camera,
            corner_rays,
            centre_rays,
            cos4,
            scratch: std::cell::RefCell::new(Vec::new()),
        })
    }

    /// The camera.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// Draws `tag`, at `camera_from_tag`, into `out` (resized to the camera's image): one
    /// instant, no noise.
    pub fn render(
        &self,
        tag: &AprilTag,
        camera_from_tag: &Pose,
        shading: &Shading,
        out: &mut GrayImage,
    ) {
        let mut radiance = self.scratch.borrow_mut();
        let view = [TagView {
            tag,
            camera_from_tag: *camera_from_tag,
        }];
        self.render_exposure(&view, 1, shading, &mut radiance);
        out.width = self.camera.width;
        out.height = self.camera.height;
        out.pixels.clear();
        // Rounding half up (the levels are never negative); `round` is a library call.
        out.pixels
            .extend(radiance.iter().map(|v| (v.clamp(0.0, 255.0) + 0.5) as u8));
    }

    /// The light each pixel gathers over an exposure (grey levels, not quantised), written
    /// into `radiance` (resized to the image): `views` holds `instants` groups of the same
    /// tags, one group per instant spread over the exposure, and each pixel averages its
    /// instants (motion blur). Only the pixels the tags can cover are traced; the rest see the
    /// background.
    pub fn render_exposure(
        &self,
        views: &[TagView],
        instants: usize,
        shading: &Shading,
        radiance: &mut Vec<f32>,
    ) {
        let (w, h) = (self.camera.width, self.camera.height);
        radiance.clear();
        let vignetting = shading.vignetting.clamp(0.0, 1.0) as f32;
        let light = |k: usize| 1.0 - vignetting * (1.0 - self.cos4[k]);
        radiance.extend((0..w * h).map(|k| shading.background as f32 * light(k)));
        let instants = instants.max(1);
        if views.is_empty() || !views.len().is_multiple_of(instants) {
            return;
        }
        let per_instant = views.len() / instants;
        let planes: Vec<TagPlane> = views
            .iter()
            .map(|v| TagPlane::new(v.tag, &v.camera_from_tag))
            .collect();
        let Some((u0, v0, u1, v1)) = self.covered(views) else {
            return;
        };
        let surface = |group: &[TagPlane], n: &Vector2<f64>| {
            group
                .iter()
                .map(|plane| plane.surface(n))
                .find(|s| *s != Surface::Outside)
                .unwrap_or(Surface::Outside)
        };
        let level = |s: Surface| match s {
            Surface::Black => shading.black,
            Surface::White => shading.white,
            Surface::Outside => shading.background,
        };
        // What each pixel corner of the rectangle sees, once per instant: a corner is shared
        // by four pixels.
        let (cols, rows) = (u1 - u0 + 2, v1 - v0 + 2);
        let mut corner_surfaces = vec![Surface::Outside; cols * rows * instants];
        for (g, group) in planes.chunks(per_instant).enumerate() {
            let grid = &mut corner_surfaces[g * cols * rows..(g + 1) * cols * rows];
            for j in 0..rows {
                for i in 0..cols {
                    grid[j * cols + i] =
                        surface(group, &self.corner_rays[(v0 + j) * (w + 1) + u0 + i]);
                }
            }
        }
        for j in v0..=v1 {
            for i in u0..=u1 {
                let k = j * w + i;
                let (ci, cj) = (i - u0, j - v0);
                let mut total = 0.0;
                for (g, group) in planes.chunks(per_instant).enumerate() {
                    let grid = &corner_surfaces[g * cols * rows..(g + 1) * cols * rows];
                    let centre = surface(group, &self.centre_rays[k]);
                    let uniform = [
                        grid[cj * cols + ci],
                        grid[cj * cols + ci + 1],
                        grid[(cj + 1) * cols + ci],
                        grid[(cj + 1) * cols + ci + 1],
                    ]
                    .iter()
                    .all(|c| *c == centre);
                    total += if uniform {
                        level(centre)
                    } else {
                        let corners = [
                            self.corner_rays[j * (w + 1) + i],
                            self.corner_rays[j * (w + 1) + i + 1],
                            self.corner_rays[(j + 1) * (w + 1) + i],
                            self.corner_rays[(j + 1) * (w + 1) + i + 1],
                        ];
                        let mut sum = 0.0;
                        for sj in 0..SUPERSAMPLE {
                            let b = (sj as f64 + 0.5) / SUPERSAMPLE as f64;
                            for si in 0..SUPERSAMPLE {
                                let a = (si as f64 + 0.5) / SUPERSAMPLE as f64;
                                let n = corners[0] * ((1.0 - a) * (1.0 - b))
                                    + corners[1] * (a * (1.0 - b))
                                    + corners[2] * ((1.0 - a) * b)
                                    + corners[3] * (a * b);
                                sum += level(surface(group, &n));
                            }
                        }
                        sum / (SUPERSAMPLE * SUPERSAMPLE) as f64
                    };
                }
                radiance[k] = (total / instants as f64) as f32 * light(k);
            }
        }
    }

    /// The pixel rectangle (inclusive) the tags' outer squares can cover over all the views,
    /// two pixels wider each side; the whole image when a tag is partly behind the camera;
    /// `None` when nothing is in view.
    fn covered(&self, views: &[TagView]) -> Option<(usize, usize, usize, usize)> {
        let (w, h) = (self.camera.width as f64, self.camera.height as f64);
        let whole = Some((0, 0, w as usize - 1, h as usize - 1));
        // Far off the axis a barrel lens's polynomial folds back into the image: a point
        // beyond the image's own field (with some margin) bounds nothing.
        let field_r2 = 1.5
            * [
                0,
                w as usize,
                (w as usize + 1) * h as usize,
                (w as usize + 1) * (h as usize + 1) - 1,
            ]
            .iter()
            .map(|&k| self.corner_rays[k].norm_squared())
            .fold(0.0, f64::max);
        let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for view in views {
            let half = view.tag.cell_m() * crate::tag::GRID_CELLS as f64 / 2.0;
            let corners = [(-half, -half), (half, -half), (half, half), (-half, half)];
            for e in 0..4 {
                let (a, b) = (corners[e], corners[(e + 1) % 4]);
                for k in 0..=EDGE_SAMPLES {
                    let t = k as f64 / EDGE_SAMPLES as f64;
                    let p = Point3::new(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t, 0.0);
                    let in_camera = view.camera_from_tag * p;
                    if in_camera.z > 0.0
                        && (in_camera.x.powi(2) + in_camera.y.powi(2))
                            > field_r2 * in_camera.z.powi(2)
                    {
                        return whole;
                    }
                    match self.camera.project(&in_camera) {
                        Some(px) => {
                            u0 = u0.min(px.x);
                            v0 = v0.min(px.y);
                            u1 = u1.max(px.x);
                            v1 = v1.max(px.y);
                        }
                        // Behind the camera: the tag can be anywhere in the image.
                        None => return whole,
                    }
                }
            }
        }
        let margin = 2.0;
        let (u0, v0) = ((u0 - margin).max(0.0), (v0 - margin).max(0.0));
        let (u1, v1) = ((u1 + margin).min(w - 1.0), (v1 + margin).min(h - 1.0));
        if !(u0 <= u1 && v0 <= v1) {
            return None;
        }
        Some((
            u0.floor() as usize,
            v0.floor() as usize,
            u1.ceil() as usize,
            v1.ceil() as usize,
        ))
    }

    /// Where the tag's black-square corners project (px), in [`AprilTag::corners_m`]'s order:
    /// the truth a detection is checked against.
    pub fn corner_pixels(
        &self,
        tag: &AprilTag,
        camera_from_tag: &Pose,
    ) -> Option<[Vector2<f64>; 4]> {
        tag.corner_pixels(&self.camera, camera_from_tag)
    }
}

/// The tag's plane in the camera frame, for ray intersections: the ray of normalised
/// coordinates `n` (direction `d = (n, 1)`) meets the plane at `s d`, `s = (N . o) / (N . d)`,
/// whose cell coordinates are affine in `s d`; everything but the one division per ray is
/// computed once per view.
struct TagPlane<'a> {
    tag: &'a AprilTag,
    normal: Vector3<f64>,
    /// `N . o`.
    normal_dot_origin: f64,
    /// The tag's x axis in cells per metre.
    col_axis: Vector3<f64>,
    /// Its y axis likewise.
    row_axis: Vector3<f64>,
    /// The cell coordinates of the camera's centre (where `s d = 0` lands).
    col_origin: f64,
    /// Likewise.
    row_origin: f64,
}

impl<'a> TagPlane<'a> {
    fn new(tag: &'a AprilTag, camera_from_tag: &Pose) -> Self {
        let r = camera_from_tag.rotation.matrix();
        let origin = camera_from_tag.translation.vector;
        let normal: Vector3<f64> = r.column(2).into_owned();
        let per_cell = 1.0 / tag.cell_m();
        let col_axis: Vector3<f64> = r.column(0) * per_cell;
        let row_axis: Vector3<f64> = r.column(1) * per_cell;
        let half = crate::tag::GRID_CELLS as f64 / 2.0;
        Self {
            tag,
            normal,
            normal_dot_origin: normal.dot(&origin),
            col_origin: half - col_axis.dot(&origin),
            row_origin: half - row_axis.dot(&origin),
            col_axis,
            row_axis,
        }
    }

    /// What the ray of normalised coordinates `n` meets.
    #[inline]
    fn surface(&self, n: &Vector2<f64>) -> Surface {
        let d = Vector3::new(n.x, n.y, 1.0);
        let denominator = self.normal.dot(&d);
        if denominator.abs() < 1e-12 {
            return Surface::Outside;
        }
        let s = self.normal_dot_origin / denominator;
        if s <= 0.0 {
            return Surface::Outside;
        }
        self.tag.surface_at_cell(
            s * self.col_axis.dot(&d) + self.col_origin,
            s * self.row_axis.dot(&d) + self.row_origin,
        )
    }
}
