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
use schemas::messages::SimTruth;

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

/// Renders what a simulated camera captures at an instant, given every robot's truth then.
pub trait SimFrameRenderer: Send + std::fmt::Debug {
    fn render(&mut self, stamp_ns: u64, truth: &[SimTruth]) -> Result<GrayImage, SourceError>;
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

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
    fn render(&mut self, stamp_ns: u64, truth: &[SimTruth]) -> Result<GrayImage, SourceError> {
        let mut robots = Vec::with_capacity(truth.len());
        for t in truth {
            match self.world.view_from_truth(t) {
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
