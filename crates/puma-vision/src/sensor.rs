//! The simulated camera: a frame at a fixed rate, exposed over a few milliseconds while the
//! arm moves (motion blur), through the camera's true lens and mount (which differ from the
//! nominal ones by a seeded perturbation, as a real camera's differ from its data sheet and
//! its bracket's drawing), with vignetting, an auto-exposure's gain jitter and sensor noise,
//! delivered a latency after its exposure.
//!
//! Time is the arm's clock (s). Frame `k`'s exposure is centred on `k / rate_hz` (its stamp),
//! lasts `exposure_s`, and its detections reach the network at `stamp + latency_s`: the
//! latency is end to end, as a lab measures it (the camera's transfer and the detector's time
//! are within it; a camera node whose detection takes longer publishes late). The noise is the
//! usual sensor model: a read noise of constant variance plus a shot noise whose variance
//! grows with the light (`sigma^2 = read^2 + shot_gain * level`, in grey levels; EMVA 1288's
//! linear model).

use nalgebra::{Point3, Rotation3, Translation3, Vector3};
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::camera::PinholeCamera;
use crate::image::GrayImage;
use crate::mount::CameraMount;
use crate::render::{Renderer, Shading, TagView};
use crate::scene::VisualScene;
use crate::VisionError;
use puma_model::Pose;

/// Frame rates a camera may run at (Hz).
pub const RATE_RANGE_HZ: (f64, f64) = (15.0, 120.0);
/// The most instants an exposure is traced at (motion blur).
const MAX_INSTANTS: usize = 12;

/// The sensor's noise and exposure control.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorNoise {
    /// Read noise (grey levels, rms).
    pub read_levels: f64,
    /// Shot noise: variance per grey level of signal (grey levels).
    pub shot_gain: f64,
    /// Frame-to-frame jitter of the auto-exposure's gain (relative, rms).
    pub gain_jitter: f64,
}

impl Default for SensorNoise {
    /// A machine-vision CMOS sensor at moderate gain: read noise 1.5 levels, shot noise
    /// giving 2.3 levels rms at mid-grey (0.04 level per level), 1 % gain jitter (assumed
    /// figures of the class, not one camera's data sheet).
    fn default() -> Self {
        Self {
            read_levels: 1.5,
            shot_gain: 0.04,
            gain_jitter: 0.01,
        }
    }
}

/// How far a simulated camera's truth is from its nominal description (each figure one
/// standard deviation of a seeded normal draw).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Perturbation {
    /// The mount's position, per axis (m).
    pub position_m: f64,
    /// The mount's rotation angle (deg), about a random axis.
    pub rotation_deg: f64,
    /// The focal length, relative (fx and fy together).
    pub focal_fraction: f64,
    /// The principal point, per axis (px).
    pub principal_point_px: f64,
}

impl Default for Perturbation {
    /// A few millimetres, about a degree, 1 % of focal length, 2 px of principal point.
    fn default() -> Self {
        Self {
            position_m: 0.002,
            rotation_deg: 1.0,
            focal_fraction: 0.01,
            principal_point_px: 2.0,
        }
    }
}

impl Perturbation {
    /// No perturbation: the truth is the nominal description.
    pub fn none() -> Self {
        Self {
            position_m: 0.0,
            rotation_deg: 0.0,
            focal_fraction: 0.0,
            principal_point_px: 0.0,
        }
    }
}

/// One simulated camera's description.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSpec {
    /// Its name on the network (`hand`, `fixed`).
    pub name: String,
    /// The nominal intrinsics (what its data sheet says).
    pub camera: PinholeCamera,
    /// The nominal mount (what the bracket's drawing says).
    pub mount: CameraMount,
    /// Frames per second (15 to 120).
    pub rate_hz: f64,
    /// From the exposure's centre to the frame's detections on the network (s, 0 to 0.5):
    /// the transfer and the detection included.
    pub latency_s: f64,
    /// Exposure time (s, above 0, at most one frame period).
    pub exposure_s: f64,
    /// Sensor noise.
    pub noise: SensorNoise,
    /// The scene's light.
    pub shading: Shading,
    /// The truth's distance from the nominal description.
    pub perturbation: Perturbation,
    /// Seed of the perturbation and the noise.
    pub seed: u64,
}

impl CameraSpec {
    /// The centre of frame `frame`'s exposure (s).
    pub fn stamp_s(&self, frame: u64) -> f64 {
        frame as f64 / self.rate_hz
    }

    /// When frame `frame`'s detections are delivered (s).
    pub fn delivery_s(&self, frame: u64) -> f64 {
        self.stamp_s(frame) + self.latency_s
    }

    /// The first frame whose exposure starts at or after `t_s`.
    pub fn first_frame_after(&self, t_s: f64) -> u64 {
        ((t_s + self.exposure_s / 2.0) * self.rate_hz)
            .ceil()
            .max(0.0) as u64
    }

    /// The newest frame whose exposure has ended by `t_s` (0 before the first).
    pub fn newest_ended_by(&self, t_s: f64) -> u64 {
        ((t_s - self.exposure_s / 2.0) * self.rate_hz)
            .floor()
            .max(0.0) as u64
    }

    /// The `hand` camera: eye-in-hand on the nominal bracket, 30 Hz, 40 ms latency, 8 ms
    /// exposure, the default noise, natural vignetting.
    pub fn hand(seed: u64) -> Self {
        Self {
            name: "hand".into(),
            camera: PinholeCamera::nominal(),
            mount: CameraMount::nominal_hand(),
            rate_hz: 30.0,
            latency_s: 0.040,
            exposure_s: 0.008,
            noise: SensorNoise::default(),
            shading: Shading {
                vignetting: 1.0,
                ..Shading::default()
            },
            perturbation: Perturbation::default(),
            seed,
        }
    }

    /// The `fixed` camera: eye-to-hand on its post, otherwise as the hand camera.
    pub fn fixed(seed: u64) -> Self {
        Self {
            name: "fixed".into(),
            mount: CameraMount::nominal_fixed(),
            ..Self::hand(seed)
        }
    }

    /// Checks every figure.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |field, value: f64, expected| {
            Err(VisionError::Invalid {
                field,
                value,
                expected,
            })
        };
        self.camera.validate().map_err(|e| VisionError::Invalid {
            field: e.field,
            value: e.value,
            expected: e.expected,
        })?;
        if !(self.rate_hz.is_finite()
            && self.rate_hz >= RATE_RANGE_HZ.0
            && self.rate_hz <= RATE_RANGE_HZ.1)
        {
            return bad("rate_hz", self.rate_hz, "15 to 120 Hz");
        }
        if !(self.latency_s.is_finite() && (0.0..=0.5).contains(&self.latency_s)) {
            return bad("latency_s", self.latency_s, "0 to 0.5 s");
        }
        if !(self.exposure_s.is_finite()
            && self.exposure_s > 0.0
            && self.exposure_s <= 1.0 / self.rate_hz)
        {
            return bad(
                "exposure_s",
                self.exposure_s,
                "above 0, at most one frame period",
            );
        }
        let n = &self.noise;
        for (field, v, max) in [
            ("read_levels", n.read_levels, 50.0),
            ("shot_gain", n.shot_gain, 5.0),
            ("gain_jitter", n.gain_jitter, 0.5),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return bad(field, v, "finite, not negative, not absurd");
            }
        }
        let p = &self.perturbation;
        for (field, v, max) in [
            ("perturbation.position_m", p.position_m, 0.05),
            ("perturbation.rotation_deg", p.rotation_deg, 10.0),
            ("perturbation.focal_fraction", p.focal_fraction, 0.1),
            (
                "perturbation.principal_point_px",
                p.principal_point_px,
                50.0,
            ),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return bad(
                    field,
                    v,
                    "finite, not negative, within a camera's tolerances",
                );
            }
        }
        for (field, v) in [
            ("shading.black", self.shading.black),
            ("shading.white", self.shading.white),
            ("shading.background", self.shading.background),
        ] {
            if !(v.is_finite() && (0.0..=255.0).contains(&v)) {
                return bad(field, v, "a grey level, 0 to 255");
            }
        }
        if !(self.shading.vignetting.is_finite() && (0.0..=1.0).contains(&self.shading.vignetting))
        {
            return bad("shading.vignetting", self.shading.vignetting, "0 to 1");
        }
        Ok(())
    }
}

/// A frame as a camera delivers it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Its number (0 for the first exposure at time 0).
    pub frame: u64,
    /// The centre of its exposure on the arm's clock (s).
    pub stamp_s: f64,
    /// The image.
    pub image: GrayImage,
}

/// One simulated camera: its truth, its renderer and its noise.
pub struct SimulatedCamera {
    spec: CameraSpec,
    true_camera: PinholeCamera,
    true_mount: CameraMount,
    renderer: Renderer,
    rng: Xoshiro256PlusPlus,
    radiance: Vec<f32>,
    /// The noise's standard deviation by signal, in sixteenths of a grey level (0 to 256).
    sigma_by_level: Vec<f32>,
    /// Standard normal draws, standardised to mean 0 and variance 1, that the pixels' noise
    /// picks from at random (see [`NORMAL_TABLE_BITS`]).
    normals: Vec<f32>,
}

/// Steps of [`SimulatedCamera`]'s noise table per grey level.
const SIGMA_STEPS_PER_LEVEL: f32 = 16.0;

/// The pixels' noise picks each pixel's standard normal from a table of `2^12` draws made once,
/// with 12 random bits (five pixels from one 64-bit draw), rather than drawing a normal per
/// pixel: a normal draw per pixel was half of a frame's time (4.5 ms of 9 on this project's
/// VM), and the camera shares the sensor PC with the loop. The table is standardised, so the
/// noise's variance is exactly the model's; its distribution is the normal's to within what
/// 4096 draws resolve (tails to about 3.5 sigma), far below anything a detector can tell.
const NORMAL_TABLE_BITS: u32 = 12;

fn normal(rng: &mut impl Rng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

impl SimulatedCamera {
    /// The camera of `spec` (checked), its truth drawn from the seed.
    pub fn new(spec: CameraSpec) -> Result<Self, VisionError> {
        spec.validate()?;
        // The truth is drawn first, from its own stream, so changing the noise settings
        // never changes the camera.
        let mut truth_rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x7275_7468);
        let p = spec.perturbation;
        let mut true_camera = spec.camera;
        let scale = 1.0 + p.focal_fraction * normal(&mut truth_rng);
        true_camera.fx *= scale;
        true_camera.fy *= scale;
        true_camera.cx += p.principal_point_px * normal(&mut truth_rng);
        true_camera.cy += p.principal_point_px * normal(&mut truth_rng);
        let shift = Vector3::new(
            normal(&mut truth_rng),
            normal(&mut truth_rng),
            normal(&mut truth_rng),
        ) * p.position_m;
        // A rotation of about `rotation_deg` about a uniformly random axis.
        let axis = Vector3::new(
            normal(&mut truth_rng),
            normal(&mut truth_rng),
            normal(&mut truth_rng),
        );
        let angle = p.rotation_deg.to_radians() * normal(&mut truth_rng).abs().max(0.5);
        let turn = if axis.norm() > 1e-9 {
            Rotation3::new(axis.normalize() * angle)
        } else {
            Rotation3::identity()
        };
        let true_mount = spec
            .mount
            .moved_by(&Pose::from_parts(Translation3::from(shift), turn));
        let renderer = Renderer::new(true_camera).map_err(|e| VisionError::Invalid {
            field: e.field,
            value: e.value,
            expected: e.expected,
        })?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(spec.seed);
        let mut normals: Vec<f64> = (0..1usize << NORMAL_TABLE_BITS)
            .map(|_| normal(&mut rng))
            .collect();
        let mean = normals.iter().sum::<f64>() / normals.len() as f64;
        let std =
            (normals.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / normals.len() as f64).sqrt();
        for z in &mut normals {
            *z = (*z - mean) / std;
        }
        let normals = normals.into_iter().map(|z| z as f32).collect();
        let noise = spec.noise;
        let sigma_by_level = (0..=(256.0 * SIGMA_STEPS_PER_LEVEL) as usize)
            .map(|k| {
                let signal = k as f64 / SIGMA_STEPS_PER_LEVEL as f64;
                (noise.read_levels * noise.read_levels + noise.shot_gain * signal).sqrt() as f32
            })
            .collect();
        Ok(Self {
            spec,
            true_camera,
            true_mount,
            renderer,
            rng,
            radiance: Vec::new(),
            sigma_by_level,
            normals,
        })
    }

    /// The description it was made from.
    pub fn spec(&self) -> &CameraSpec {
        &self.spec
    }

    /// The intrinsics it really has (hidden from everything but tests and evaluations).
    pub fn true_camera(&self) -> &PinholeCamera {
        &self.true_camera
    }

    /// The mount it really has (hidden likewise).
    pub fn true_mount(&self) -> &CameraMount {
        &self.true_mount
    }

    /// The centre of frame `frame`'s exposure (s).
    pub fn stamp_s(&self, frame: u64) -> f64 {
        self.spec.stamp_s(frame)
    }

    /// When frame `frame` is delivered (s).
    pub fn delivery_s(&self, frame: u64) -> f64 {
        self.spec.delivery_s(frame)
    }

    /// The first frame whose exposure starts at or after `t_s`.
    pub fn first_frame_after(&self, t_s: f64) -> u64 {
        self.spec.first_frame_after(t_s)
    }

    /// Exposes frame `frame`: the flange's pose over the exposure comes from
    /// `base_from_flange_at` (the arm's true pose at a time; `None` when that time is not
    /// known, which is an error).
    pub fn capture(
        &mut self,
        frame: u64,
        scene: &VisualScene,
        base_from_flange_at: impl Fn(f64) -> Option<Pose>,
    ) -> Result<Frame, VisionError> {
        let stamp_s = self.stamp_s(frame);
        let half = self.spec.exposure_s / 2.0;
        let camera_from_base = |t: f64| -> Result<Pose, VisionError> {
            let flange = base_from_flange_at(t).ok_or(VisionError::Invalid {
                field: "time",
                value: t,
                expected: "a time whose arm pose is known",
            })?;
            Ok(self.true_mount.base_from_camera(&flange).inverse())
        };
        let hidden = scene.occluded_at(stamp_s);
        // How far the tags move in the image over the exposure decides how many instants
        // the blur needs: one per half pixel of the largest corner motion.
        let (start, end) = (
            camera_from_base(stamp_s - half)?,
            camera_from_base(stamp_s + half)?,
        );
        let mut motion_px: f64 = 0.0;
        for placed in &scene.tags {
            let (tag_start, tag_end) = (
                placed.base_from_tag_at(stamp_s - half),
                placed.base_from_tag_at(stamp_s + half),
            );
            for c in placed.tag.corners_m() {
                let p = Point3::new(c.x, c.y, 0.0);
                let a = self.true_camera.project(&(start * tag_start * p));
                let b = self.true_camera.project(&(end * tag_end * p));
                if let (Some(a), Some(b)) = (a, b) {
                    motion_px = motion_px.max((a - b).norm());
                }
            }
        }
        let instants = ((motion_px / 0.5).ceil() as usize + 1).clamp(1, MAX_INSTANTS);
        let mut views = Vec::with_capacity(instants * scene.tags.len());
        if !hidden {
            for k in 0..instants {
                let t = if instants == 1 {
                    stamp_s
                } else {
                    stamp_s - half + self.spec.exposure_s * (k as f64 + 0.5) / instants as f64
                };
                let camera_from_base = camera_from_base(t)?;
                for placed in &scene.tags {
                    views.push(TagView {
                        tag: &placed.tag,
                        camera_from_tag: camera_from_base * placed.base_from_tag_at(t),
                    });
                }
            }
        }
        self.renderer
            .render_exposure(&views, instants, &self.spec.shading, &mut self.radiance);
        let noise = self.spec.noise;
        let gain = (1.0 + noise.gain_jitter * self.rng.sample::<f64, _>(StandardNormal)) as f32;
        let rng = &mut self.rng;
        let table = &self.sigma_by_level;
        let normals = &self.normals;
        let top = (table.len() - 1) as f32;
        const PER_DRAW: u32 = 64 / NORMAL_TABLE_BITS;
        const MASK: u64 = (1 << NORMAL_TABLE_BITS) - 1;
        let (mut bits, mut left) = (0u64, 0u32);
        let pixels = self.radiance.iter().map(|&light| {
            if left == 0 {
                bits = rng.next_u64();
                left = PER_DRAW;
            }
            let z = normals[(bits & MASK) as usize];
            bits >>= NORMAL_TABLE_BITS;
            left -= 1;
            let signal = (light * gain).max(0.0);
            let sigma = table[(signal * SIGMA_STEPS_PER_LEVEL).min(top) as usize];
            let value = signal + sigma * z;
            // Rounding half up of a clamped level (`round` is a library call).
            (value.clamp(0.0, 255.0) + 0.5) as u8
        });
        let image = GrayImage {
            width: self.true_camera.width,
            height: self.true_camera.height,
            pixels: pixels.collect(),
        };
        Ok(Frame {
            frame,
            stamp_s,
            image,
        })
    }
}
