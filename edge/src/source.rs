//! Frame sources of an edge agent: where frames come from and when they were captured.
//!
//! - [`DirSource`]: the image files of a directory (PNG, PGM; 8- or 16-bit grey, colour turned
//!   to luma), sorted by name, replayed at a rate; each frame is stamped with its replay time.
//! - The simulated camera, rendered from ground truth on the trigger, is driven by the
//!   transport (it needs the truth stream): see [`crate::sim`] and [`SimFrameRenderer`].
//! - A ROS 2 camera: `sensor_msgs/msg/Image` frames received by the transport, turned into
//!   8-bit grey by [`gray_from_ros_image`] (`mono8` as it is, `mono16` scaled to 8 bits as
//!   [`load_gray8`] scales 16-bit files) and stamped with their header's capture time
//!   ([`ros_image_stamp_ns`], ns since the epoch on the camera host's clock).
//!
//! - A GStreamer pipeline (feature `gstreamer`, [`gst`]): any camera GStreamer reaches
//!   (`v4l2src`, `libcamerasrc`, `rtspsrc`, a file), stamped from its buffers' PTS.
//!
//! A camera on another interface is one more source beside these.

use std::path::{Path, PathBuf};

#[cfg(feature = "gstreamer")]
pub mod gst;

use image::{DynamicImage, GrayImage};
use schemas::messages::SimTruth;
use schemas::ros2::msg::Image;

/// The ROS 2 image encodings a frame may have.
pub const ROS_ENCODINGS: [&str; 2] = ["mono8", "mono16"];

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
    #[error("ROS 2 image encoding {encoding:?} is not supported: only mono8 and mono16")]
    RosEncoding { encoding: String },
    #[error(
        "ROS 2 image is {width}×{height} px but the camera is {camera_width}×{camera_height} px"
    )]
    RosSize {
        width: u32,
        height: u32,
        camera_width: u32,
        camera_height: u32,
    },
    #[error("ROS 2 {encoding} image's step of {step} B is shorter than its row of {row_bytes} B")]
    RosStep {
        encoding: String,
        step: u32,
        row_bytes: u64,
    },
    #[error("ROS 2 image has {len} B of data, fewer than its {height} rows of {step} B")]
    RosData { len: usize, height: u32, step: u32 },
    #[error(
        "ROS 2 image stamp {sec} s {nanosec} ns is not a capture time (before or at the epoch)"
    )]
    RosStamp { sec: i32, nanosec: u32 },
    #[error("GStreamer pipeline {pipeline:?} refused: {message}")]
    GstParse { pipeline: String, message: String },
    #[error("GStreamer: {0}")]
    GstInit(String),
    #[error("source {0:?}: built without GStreamer: rebuild with --features gstreamer")]
    NoGstreamer(String),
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

/// A 16-bit grey level scaled to 8 bits, rounded: `(v + 128) / 257`, as `image` scales a
/// 16-bit file in [`load_gray8`].
fn gray8_of_16(v: u16) -> u8 {
    u8::try_from((u32::from(v) + 128) / 257).unwrap_or(u8::MAX)
}

/// A ROS 2 image as the 8-bit grey frame of a camera of `width`×`height` px: `mono8` rows are
/// copied, `mono16` pixels (big or little endian as `is_bigendian` says) scaled to 8 bits; rows
/// are `step` bytes apart (padding skipped). Refused: another encoding, another size than the
/// camera's, a step shorter than a row, data shorter than `step × height`.
pub fn gray_from_ros_image(img: &Image, width: u32, height: u32) -> Result<GrayImage, SourceError> {
    let bytes_per_px: u32 = match img.encoding.as_str() {
        "mono8" => 1,
        "mono16" => 2,
        other => {
            return Err(SourceError::RosEncoding {
                encoding: other.to_string(),
            });
        }
    };
    if img.width != width || img.height != height {
        return Err(SourceError::RosSize {
            width: img.width,
            height: img.height,
            camera_width: width,
            camera_height: height,
        });
    }
    let row_bytes = u64::from(width) * u64::from(bytes_per_px);
    if u64::from(img.step) < row_bytes {
        return Err(SourceError::RosStep {
            encoding: img.encoding.clone(),
            step: img.step,
            row_bytes,
        });
    }
    let short = SourceError::RosData {
        len: img.data.len(),
        height,
        step: img.step,
    };
    let needed = u64::from(img.step) * u64::from(height);
    if u64::try_from(img.data.len()).is_ok_and(|len| len < needed) {
        return Err(short);
    }
    let (w, step) = (width as usize, img.step as usize);
    let mut out = Vec::with_capacity(w * height as usize);
    for row in img.data.chunks_exact(step.max(1)).take(height as usize) {
        if bytes_per_px == 1 {
            out.extend_from_slice(&row[..w]);
        } else {
            let px = row[..2 * w].chunks_exact(2).map(|b| {
                let v = if img.is_bigendian != 0 {
                    u16::from_be_bytes([b[0], b[1]])
                } else {
                    u16::from_le_bytes([b[0], b[1]])
                };
                gray8_of_16(v)
            });
            out.extend(px);
        }
    }
    GrayImage::from_raw(width, height, out).ok_or(short)
}

/// A ROS 2 image's capture time, ns since the epoch: its header stamp, which must be after the
/// epoch (a stamp of zero is a camera driver that does not stamp).
pub fn ros_image_stamp_ns(img: &Image) -> Result<u64, SourceError> {
    let stamp = img.header.stamp;
    match stamp.to_ns() {
        Some(t) if t > 0 => Ok(t),
        _ => Err(SourceError::RosStamp {
            sec: stamp.sec,
            nanosec: stamp.nanosec,
        }),
    }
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

    fn ros_image(encoding: &str, width: u32, height: u32, step: u32, data: Vec<u8>) -> Image {
        Image {
            header: schemas::ros2::msg::Header {
                stamp: schemas::ros2::msg::Time {
                    sec: 1_700_000_000,
                    nanosec: 5,
                },
                frame_id: "c1_optical".into(),
            },
            height,
            width,
            encoding: encoding.into(),
            is_bigendian: 0,
            step,
            data,
        }
    }

    #[test]
    fn mono8_rows_are_copied_and_padding_skipped() {
        let img = ros_image("mono8", 3, 2, 3, vec![1, 2, 3, 4, 5, 6]);
        assert_eq!(
            gray_from_ros_image(&img, 3, 2).unwrap().as_raw(),
            &[1, 2, 3, 4, 5, 6]
        );
        // Rows of 3 px padded to 5 bytes.
        let img = ros_image("mono8", 3, 2, 5, vec![1, 2, 3, 99, 99, 4, 5, 6, 99, 99]);
        assert_eq!(
            gray_from_ros_image(&img, 3, 2).unwrap().as_raw(),
            &[1, 2, 3, 4, 5, 6]
        );
    }

    #[test]
    fn mono16_scales_as_a_16_bit_file_does_in_either_byte_order() {
        let values: Vec<u16> = vec![0, 1, 128, 129, 257, 385, 386, 32_896, 65_000, 65_535];
        let (w, h) = (5u32, 2u32);
        let want =
            DynamicImage::ImageLuma16(image::ImageBuffer::from_raw(w, h, values.clone()).unwrap())
                .to_luma8();
        let le: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let img = ros_image("mono16", w, h, 2 * w, le);
        assert_eq!(gray_from_ros_image(&img, w, h).unwrap(), want);
        // Big endian, each row padded by 2 bytes.
        let mut be = Vec::new();
        for row in values.chunks(w as usize) {
            be.extend(row.iter().flat_map(|v| v.to_be_bytes()));
            be.extend([0xAB, 0xCD]);
        }
        let mut img = ros_image("mono16", w, h, 2 * w + 2, be);
        img.is_bigendian = 1;
        assert_eq!(gray_from_ros_image(&img, w, h).unwrap(), want);
        assert_eq!(gray8_of_16(65_535), 255);
        assert_eq!(gray8_of_16(128), 0);
        assert_eq!(gray8_of_16(129), 1);
    }

    #[test]
    fn refuses_other_encodings_sizes_steps_and_short_data() {
        let img = ros_image("rgb8", 2, 2, 6, vec![0; 12]);
        let e = gray_from_ros_image(&img, 2, 2).unwrap_err().to_string();
        assert!(e.contains("\"rgb8\"") && e.contains("mono8"), "{e}");

        let img = ros_image("mono8", 4, 2, 4, vec![0; 8]);
        let e = gray_from_ros_image(&img, 768, 576).unwrap_err().to_string();
        assert!(e.contains("4×2") && e.contains("768×576"), "{e}");

        let img = ros_image("mono16", 4, 2, 6, vec![0; 12]);
        let e = gray_from_ros_image(&img, 4, 2).unwrap_err();
        assert!(
            matches!(
                e,
                SourceError::RosStep {
                    step: 6,
                    row_bytes: 8,
                    ..
                }
            ),
            "{e}"
        );

        let img = ros_image("mono8", 4, 2, 5, vec![0; 9]);
        let e = gray_from_ros_image(&img, 4, 2).unwrap_err();
        assert!(matches!(e, SourceError::RosData { len: 9, .. }), "{e}");
        // Step × height bytes are enough.
        let img = ros_image("mono8", 4, 2, 5, vec![0; 10]);
        assert!(gray_from_ros_image(&img, 4, 2).is_ok());
    }

    #[test]
    fn a_ros_image_is_stamped_by_its_header() {
        let mut img = ros_image("mono8", 1, 1, 1, vec![0]);
        assert_eq!(ros_image_stamp_ns(&img).unwrap(), 1_700_000_000_000_000_005);
        img.header.stamp = schemas::ros2::msg::Time::default();
        assert!(matches!(
            ros_image_stamp_ns(&img),
            Err(SourceError::RosStamp { sec: 0, nanosec: 0 })
        ));
        img.header.stamp.sec = -3;
        assert!(ros_image_stamp_ns(&img).is_err());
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
    fn render(&mut self, stamp_ns: u64, truth: &[SimTruth]) -> Result<GrayImage, SourceError> {
        let mut robots = Vec::with_capacity(truth.len());
        for t in truth {
            match self.world.view_from_truth(t) {
                Ok(v) => robots.push((t.robot.clone(), v)),
                // A robot the scenario does not know cannot be drawn: it has no beacon here.
                Err(e) => tracing::debug!("not rendered: {e}"),
            }
        }
        let seq = self.world.timing(self.index).frame_at(stamp_ns);
        self.world
            .render(self.index, seq, &robots)
            .map_err(|e| SourceError::Render(e.to_string()))
    }
}
