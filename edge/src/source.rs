//! Frame sources of an edge agent: where frames come from and when they were captured.
//!
//! - [`DirSource`]: the image files of a directory (PNG, PGM; 8- or 16-bit grey, colour turned
//!   to luma), sorted by name, replayed at a rate; each frame is stamped with its replay time.
//! - The simulated camera, rendered from ground truth on the trigger, is driven by the
//!   transport (it needs the truth stream): see [`crate::sim`] and [`SimFrameRenderer`].
//!
//! A real camera is one more source beside these.

use std::path::{Path, PathBuf};

use image::{DynamicImage, GrayImage};
use schemas::geometry::Pose2;

/// A captured 8-bit frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub stamp_ns: u64,
    pub image: GrayImage,
}

/// Errors of frame sources.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("{path}: cannot list the directory: {source}")]
    List {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: no PNG or PGM images in the directory")]
    Empty { path: PathBuf },
    #[error("{path}: cannot read the image: {message}")]
    Image { path: PathBuf, message: String },
    #[error(
        "{path}: the image is {width}×{height} px but the camera is {camera_width}×{camera_height} px"
    )]
    Size {
        path: PathBuf,
        width: u32,
        height: u32,
        camera_width: u32,
        camera_height: u32,
    },
    #[error("render: {0}")]
    Render(String),
}

/// Load one image file as 8-bit grey (16-bit scaled to 8 bits, colour to luma).
pub fn load_gray8(path: &Path) -> Result<GrayImage, SourceError> {
    let img = image::open(path).map_err(|e| SourceError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(match img {
        DynamicImage::ImageLuma8(g) => g,
        other => other.to_luma8(),
    })
}

/// The images of a directory, in name order, looping or not.
#[derive(Debug, Clone)]
pub struct DirSource {
    files: Vec<PathBuf>,
    next: usize,
    pub looping: bool,
    width: u32,
    height: u32,
}

impl DirSource {
    /// List a directory's images for a camera of `width`×`height` px.
    pub fn open(dir: &Path, width: u32, height: u32) -> Result<DirSource, SourceError> {
        let entries = std::fs::read_dir(dir).map_err(|source| SourceError::List {
            path: dir.to_path_buf(),
            source,
        })?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "pgm"))
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(SourceError::Empty {
                path: dir.to_path_buf(),
            });
        }
        Ok(DirSource {
            files,
            next: 0,
            looping: false,
            width,
            height,
        })
    }

    pub fn len(&self) -> usize {
        self.files.len()
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// The next frame, stamped `stamp_ns`; `None` at the end (unless looping). A file that
    /// cannot be read or has the wrong size is an error for that frame only: the next call
    /// goes on with the next file.
    pub fn next_frame(&mut self, stamp_ns: u64) -> Option<Result<Frame, SourceError>> {
        if self.next >= self.files.len() {
            if !self.looping {
                return None;
            }
            self.next = 0;
        }
        let path = self.files[self.next].clone();
        self.next += 1;
        Some(load_gray8(&path).and_then(|image| {
            if image.width() != self.width || image.height() != self.height {
                return Err(SourceError::Size {
                    path,
                    width: image.width(),
                    height: image.height(),
                    camera_width: self.width,
                    camera_height: self.height,
                });
            }
            Ok(Frame { stamp_ns, image })
        }))
    }
}

/// The ground truth of one robot at one instant, as the simulated robot publishes it.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthSample {
    pub robot: String,
    pub stamp_ns: u64,
    pub pose: Pose2,
    pub v_left_mps: f64,
    pub v_right_mps: f64,
}

/// Renders what a simulated camera captures at an instant, given every robot's truth then.
pub trait SimFrameRenderer: Send + std::fmt::Debug {
    fn render(&mut self, stamp_ns: u64, truth: &[TruthSample]) -> Result<GrayImage, SourceError>;
}

/// The truth of a robot at `stamp_ns`, interpolated between the two samples around it (or
/// extrapolated from the last one with its wheel speeds when none is later yet).
pub fn truth_at(samples: &[TruthSample], stamp_ns: u64, wheel_base_m: f64) -> Option<TruthSample> {
    let after = samples.iter().position(|s| s.stamp_ns >= stamp_ns);
    match after {
        Some(0) => samples.first().cloned(),
        Some(i) => {
            let (a, b) = (&samples[i - 1], &samples[i]);
            let span = (b.stamp_ns - a.stamp_ns) as f64;
            let f = if span > 0.0 {
                (stamp_ns - a.stamp_ns) as f64 / span
            } else {
                0.0
            };
            Some(TruthSample {
                robot: a.robot.clone(),
                stamp_ns,
                pose: a.pose.lerp(&b.pose, f),
                v_left_mps: a.v_left_mps + f * (b.v_left_mps - a.v_left_mps),
                v_right_mps: a.v_right_mps + f * (b.v_right_mps - a.v_right_mps),
            })
        }
        None => {
            let last = samples.last()?;
            let dt = (stamp_ns - last.stamp_ns) as f64 * 1e-9;
            let v = 0.5 * (last.v_left_mps + last.v_right_mps);
            let w = (last.v_right_mps - last.v_left_mps) / wheel_base_m.max(1e-3);
            Some(TruthSample {
                robot: last.robot.clone(),
                stamp_ns,
                pose: last.pose.along_arc(v * dt, w * dt),
                v_left_mps: last.v_left_mps,
                v_right_mps: last.v_right_mps,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn s(t: u64, x: f64, yaw: f64) -> TruthSample {
        TruthSample {
            robot: "r1".into(),
            stamp_ns: t,
            pose: Pose2 {
                x_m: x,
                y_m: 0.0,
                yaw_rad: yaw,
            },
            v_left_mps: 0.3,
            v_right_mps: 0.3,
        }
    }

    #[test]
    fn interpolates_between_samples_and_across_the_angle_wrap() {
        let v = [s(0, 0.0, 3.1), s(10, 1.0, -3.1)];
        let m = truth_at(&v, 5, 0.35).unwrap();
        assert!((m.pose.x_m - 0.5).abs() < 1e-12);
        assert!(
            m.pose.yaw_rad.abs() > 3.1,
            "went the short way round: {}",
            m.pose.yaw_rad
        );
    }

    #[test]
    fn extrapolates_with_the_wheel_speeds() {
        let v = [s(0, 0.0, 0.0)];
        let m = truth_at(&v, 1_000_000_000, 0.35).unwrap();
        assert!((m.pose.x_m - 0.3).abs() < 1e-9);
    }

    #[test]
    fn refuses_a_directory_without_images() {
        let dir = std::env::temp_dir().join(format!("lps-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert!(matches!(
            DirSource::open(&dir, 768, 576),
            Err(SourceError::Empty { .. })
        ));
    }
}

/// One camera of a scenario's simulated world, rendering what it captures on each trigger.
#[derive(Debug, Clone)]
pub struct ScenarioCamera {
    world: std::sync::Arc<crate::sim::world::SimWorld>,
    index: usize,
}

impl ScenarioCamera {
    pub fn new(
        world: std::sync::Arc<crate::sim::world::SimWorld>,
        camera: &str,
    ) -> Result<ScenarioCamera, SourceError> {
        let index = world
            .camera_index(camera)
            .map_err(|e| SourceError::Render(e.to_string()))?;
        Ok(ScenarioCamera { world, index })
    }
}

impl SimFrameRenderer for ScenarioCamera {
    fn render(&mut self, stamp_ns: u64, truth: &[TruthSample]) -> Result<GrayImage, SourceError> {
        let mut robots = Vec::with_capacity(truth.len());
        for t in truth {
            let msg = schemas::messages::SimTruth {
                robot: t.robot.clone(),
                stamp_ns: t.stamp_ns,
                pose: t.pose,
                v_left_mps: t.v_left_mps,
                v_right_mps: t.v_right_mps,
            };
            match self.world.view_from_truth(&msg) {
                Ok(v) => robots.push((t.robot.clone(), v)),
                // A robot the scenario does not know cannot be drawn: it has no beacon here.
                Err(e) => tracing::debug!("not rendered: {e}"),
            }
        }
        let seq = self.world.frame_at(stamp_ns);
        self.world
            .render(self.index, seq, &robots)
            .map_err(|e| SourceError::Render(e.to_string()))
    }
}
