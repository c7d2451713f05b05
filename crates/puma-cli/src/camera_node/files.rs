//! The detector on a folder of image files, published as a camera: a lab's own camera's frames
//! (saved as PNG) through the same detector and the same messages as the simulated cameras'.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use puma_net::Keys;
use puma_vision::{AprilTag, Frame, GrayImage, TagDetector};

use super::{detections_message, image_message, NodeThread};

/// Reads a PNG file as an 8-bit grey image (colour is turned to grey by its luma, Rec. 601;
/// 16-bit samples keep their high byte; an alpha channel is dropped).
pub fn read_png_gray(path: &std::path::Path) -> anyhow::Result<GrayImage> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder
        .read_info()
        .with_context(|| format!("{}: not a PNG image", path.display()))?;
    let mut buffer = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buffer)
        .with_context(|| format!("{}: unreadable PNG data", path.display()))?;
    let (width, height) = (info.width as usize, info.height as usize);
    let channels = info.color_type.samples();
    let data = &buffer[..info.buffer_size()];
    let pixels = match info.color_type {
        png::ColorType::Grayscale | png::ColorType::GrayscaleAlpha => {
            data.chunks_exact(channels).map(|p| p[0]).collect()
        }
        png::ColorType::Rgb | png::ColorType::Rgba => data
            .chunks_exact(channels)
            .map(|p| {
                (0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64).round() as u8
            })
            .collect(),
        other => anyhow::bail!(
            "{}: PNG colour type {other:?} left after expansion",
            path.display()
        ),
    };
    Ok(GrayImage {
        width,
        height,
        pixels,
    })
}

/// The PNG files of `dir`, sorted by name.
pub fn png_files(dir: &std::path::Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("--images {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect();
    files.sort();
    anyhow::ensure!(
        !files.is_empty(),
        "--images {}: no .png files there",
        dir.display()
    );
    Ok(files)
}

/// What an image-file camera node did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FileNodeSummary {
    /// Frames published.
    pub published: u64,
    /// Frames with a tag.
    pub detected: u64,
    /// Files that could not be read or detected in (each printed).
    pub unreadable: u64,
}

/// The detector on a folder of image files, published as a camera: frame `k` is the `k`-th
/// file by name, stamped `k / rate_hz` on the node's own clock (the files carry no arm time),
/// its tags' poses through `intrinsics` (fx, fy, cx, cy in px, no distortion; default the
/// nominal camera scaled to the files' size) for tags of `tag_size_m`. Runs through the files
/// once.
pub struct FileCameraNode {
    worker: NodeThread<FileNodeSummary>,
    frames: usize,
}

impl FileCameraNode {
    /// Starts the node; the folder must hold PNG files.
    #[allow(clippy::too_many_arguments)]
    pub fn spawn(
        session: &puma_net::zenoh::Session,
        keys: &Keys,
        name: &str,
        dir: &std::path::Path,
        rate_hz: f64,
        image_every: u64,
        intrinsics: Option<[f64; 4]>,
        tag_size_m: f64,
    ) -> anyhow::Result<Self> {
        use puma_net::zenoh::Wait as _;
        anyhow::ensure!(
            rate_hz.is_finite() && (0.1..=120.0).contains(&rate_hz),
            "--rate {rate_hz}: must be between 0.1 and 120 Hz"
        );
        let files = png_files(dir)?;
        let tags: Vec<AprilTag> = (0..587u16)
            .map(|id| AprilTag::tag36h11(id, tag_size_m))
            .collect::<Result<_, _>>()
            .with_context(|| format!("--tag-size {tag_size_m}"))?;
        let (detections_key, image_key) = (keys.camera_detections(name), keys.camera_image(name));
        let session = session.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let frames = files.len();
        let thread = std::thread::Builder::new()
            .name("puma-file-camera".into())
            .spawn(move || -> anyhow::Result<FileNodeSummary> {
                let mut summary = FileNodeSummary::default();
                let mut detector: Option<TagDetector> = None;
                let started = std::time::Instant::now();
                for (k, path) in files.iter().enumerate() {
                    let due = Duration::from_secs_f64(k as f64 / rate_hz);
                    while started.elapsed() < due {
                        if stop_flag.load(Ordering::Relaxed) {
                            return Ok(summary);
                        }
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    let image = match read_png_gray(path) {
                        Ok(i) => i,
                        Err(e) => {
                            eprintln!("puma node camera: skipped: {e:#}");
                            summary.unreadable += 1;
                            continue;
                        }
                    };
                    // The detector and the intrinsics follow the frame's size.
                    if detector
                        .as_ref()
                        .is_none_or(|d| d.size() != (image.width, image.height))
                    {
                        detector = Some(TagDetector::new(image.width, image.height)?);
                    }
                    // The lab's intrinsics (no distortion), or the nominal camera's at this
                    // size.
                    let camera = match intrinsics {
                        Some([fx, fy, cx, cy]) => puma_vision::PinholeCamera {
                            width: image.width,
                            height: image.height,
                            fx,
                            fy,
                            cx,
                            cy,
                            distortion: Default::default(),
                        },
                        None => {
                            puma_vision::PinholeCamera::nominal().resized(image.width, image.height)
                        }
                    };
                    let frame = Frame {
                        frame: k as u64,
                        stamp_s: k as f64 / rate_hz,
                        image,
                    };
                    let detector = detector.as_mut().expect("made above");
                    let message =
                        match detections_message(&frame, detector, &camera, &tags, |_| None) {
                            Ok(m) => m,
                            Err(e) => {
                                eprintln!("puma node camera: {}: {e:#}", path.display());
                                summary.unreadable += 1;
                                continue;
                            }
                        };
                    if !message.tags.is_empty() {
                        summary.detected += 1;
                    }
                    session
                        .put(&detections_key, serde_json::to_string(&message)?)
                        .wait()
                        .map_err(|e| anyhow::anyhow!("publishing on {detections_key}: {e}"))?;
                    summary.published += 1;
                    if frame.frame.is_multiple_of(image_every) {
                        let image = image_message(&frame)?;
                        session
                            .put(&image_key, serde_json::to_string(&image)?)
                            .wait()
                            .map_err(|e| anyhow::anyhow!("publishing on {image_key}: {e}"))?;
                    }
                }
                eprintln!("puma node camera: all {} files published", files.len());
                Ok(summary)
            })
            .context("starting the file camera's thread")?;
        Ok(Self {
            worker: NodeThread::new(stop, thread, "file camera's thread"),
            frames,
        })
    }

    /// The files it publishes.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Stops it (if still publishing) and reports.
    pub fn shutdown(self) -> anyhow::Result<FileNodeSummary> {
        self.worker.shutdown()
    }
}
