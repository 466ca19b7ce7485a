//! `lps calibrate intrinsics|extrinsics|chain`: camera calibration from images of the target
//! (paper §2.2, `edge::calib`). Phase one in the lab (intrinsics from several views), phase
//! two in place (extrinsics from one view of the target at a surveyed pose, eq. 5), and
//! chaining for a camera that does not see the surveyed target (eq. 6). The camera file
//! (docs/DESIGN.md) gets a `calibration` object; [`set_calibration_report`] is its one writer,
//! for these tools and `crate::beacons`'s.
//!
//! Images are read as 8-bit grey (PNG, PGM/PNM); pixels (u, v), OpenCV convention; world
//! positions in metres.

use std::path::{Path, PathBuf};

use edge::calib::{
    self, CalibError, GridError, IntrinsicsCalibration, IntrinsicsOptions, Placement, PointFile,
    chain_camera, detect_target, geometry::INTRINSIC_NAMES, place_camera,
};
use edge::detect::{DetectError, GrayFrame};
use nalgebra::{Point2, Point3};
use schemas::camera::Camera;
use schemas::files::FileError;
use schemas::target::{Pattern, TargetPose};
use serde_json::{Map, Value, json};

use crate::image_file::{ImageError, read_gray8};

/// Why a calibration cannot be had; each names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error(transparent)]
    Image(#[from] ImageError),
    #[error("{}: {error}", path.display())]
    Frame { path: PathBuf, error: DetectError },
    /// The image does not show the whole target.
    #[error("{0}")]
    Grid(GridError),
    #[error(transparent)]
    Calib(#[from] CalibError),
    #[error(
        "{}: the image is {width}×{height} px but camera {camera} is {camera_width}×{camera_height} px",
        path.display()
    )]
    CameraSize {
        path: PathBuf,
        width: u32,
        height: u32,
        camera: String,
        camera_width: u32,
        camera_height: u32,
    },
    #[error(
        "{}: the image is {width}×{height} px but {} is {first_width}×{first_height} px: all \
         images must come from the same camera at the same resolution",
        path.display(),
        first.display()
    )]
    ImageSizes {
        path: PathBuf,
        width: u32,
        height: u32,
        first: PathBuf,
        first_width: u32,
        first_height: u32,
    },
    #[error(
        "{}: the file says the images are {}×{} px, --image-size says {}×{}",
        path.display(), file.0, file.1, given.0, given.1
    )]
    PointFileSize {
        path: PathBuf,
        file: (u32, u32),
        given: (u32, u32),
    },
    #[error(
        "{}: the point file does not give the image size: add --image-size WIDTHxHEIGHT",
        path.display()
    )]
    PointFileNoSize { path: PathBuf },
    #[error("no image shows the {rows}×{cols} target: nothing to calibrate from")]
    NoTarget { rows: u32, cols: u32 },
    #[error("only {got} of {given} images show the whole target; at least {needed} are needed")]
    TooFewViews {
        got: usize,
        given: usize,
        needed: usize,
    },
    #[error("{}: no usable view of the target", path.display())]
    NoUsableView {
        path: PathBuf,
        #[source]
        source: Box<CalibrateError>,
    },
    #[error(
        "{}: camera {camera} has no extrinsics: place it first (lps calibrate extrinsics)",
        path.display()
    )]
    ReferenceNotPlaced { path: PathBuf, camera: String },
    #[error(
        "{} and {} share no frame name: no target placement seen by both",
        new.display(),
        placed.display()
    )]
    NoSharedFrame { new: PathBuf, placed: PathBuf },
    /// One image of a pair.
    #[error("{}", path.display())]
    Pair {
        path: PathBuf,
        #[source]
        source: Box<CalibrateError>,
    },
    #[error("none of the {0} pairs shows the whole target in both images")]
    NoPair(usize),
}

/// An image's size (width, height) and its target dots ordered as the pattern.
pub type Dots = ((u32, u32), Vec<Point2<f64>>);

/// The size of the image at `path` and its target dots, or why it has none.
pub fn read_dots(path: &Path, pattern: &Pattern) -> Result<Dots, CalibrateError> {
    let img = read_gray8(path)?;
    let (w, h) = img.dimensions();
    let frame = GrayFrame::new(w, h, img.as_raw()).map_err(|error| CalibrateError::Frame {
        path: path.to_path_buf(),
        error,
    })?;
    let dots = detect_target(&frame, pattern).map_err(CalibrateError::Grid)?;
    Ok(((w, h), dots))
}

/// `Err` unless an image of `size` (from `path`) is `camera`'s size.
fn check_size(camera: &Camera, path: &Path, (w, h): (u32, u32)) -> Result<(), CalibrateError> {
    if (w, h) != (camera.width, camera.height) {
        return Err(CalibrateError::CameraSize {
            path: path.to_path_buf(),
            width: w,
            height: h,
            camera: camera.name.clone(),
            camera_width: camera.width,
            camera_height: camera.height,
        });
    }
    Ok(())
}

/// What one image gave the intrinsic calibration.
#[derive(Debug)]
pub enum ImageOutcome {
    /// Its dots were taken, this many.
    Used(usize),
    /// It was left out, and why.
    Skipped(CalibrateError),
}

/// The views of the target gathered for phase one: from point files and images, all of one
/// size.
#[derive(Debug)]
pub struct IntrinsicViews {
    pattern: Pattern,
    size: Option<(u32, u32, PathBuf)>,
    views: Vec<Vec<Point2<f64>>>,
    used: Vec<String>,
    skipped: Vec<Value>,
    images_given: usize,
}

impl IntrinsicViews {
    /// No views yet, of the target in the pattern file at `pattern`.
    pub fn new(pattern: &Path) -> Result<Self, CalibrateError> {
        Ok(IntrinsicViews {
            pattern: Pattern::load(pattern)?,
            size: None,
            views: Vec::new(),
            used: Vec::new(),
            skipped: Vec::new(),
            images_given: 0,
        })
    }

    pub fn pattern(&self) -> &Pattern {
        &self.pattern
    }

    /// Take every frame of the point file at `path` (its image size, or `image_size` when the
    /// file does not say it); gives the number of frames.
    pub fn add_point_file(
        &mut self,
        path: &Path,
        image_size: Option<(u32, u32)>,
    ) -> Result<usize, CalibrateError> {
        let file = PointFile::load(path, &self.pattern)?;
        let (w, h) = match (file.size, image_size) {
            (Some(s), Some(given)) if s != given => {
                return Err(CalibrateError::PointFileSize {
                    path: path.to_path_buf(),
                    file: s,
                    given,
                });
            }
            (Some(s), _) | (None, Some(s)) => s,
            (None, None) => {
                return Err(CalibrateError::PointFileNoSize {
                    path: path.to_path_buf(),
                });
            }
        };
        self.size = Some((w, h, path.to_path_buf()));
        let frames = file.frames.len();
        for (name, dots) in file.frames {
            self.views.push(dots);
            self.used.push(name);
        }
        Ok(frames)
    }

    /// Take the dots of the image at `path`, or leave it out when it does not show the whole
    /// target; an image of another size than the first is an error.
    pub fn add_image(&mut self, path: &Path) -> Result<ImageOutcome, CalibrateError> {
        self.images_given += 1;
        match read_dots(path, &self.pattern) {
            Ok(((w, h), dots)) => {
                if let Some((w0, h0, first)) = &self.size
                    && (*w0, *h0) != (w, h)
                {
                    return Err(CalibrateError::ImageSizes {
                        path: path.to_path_buf(),
                        width: w,
                        height: h,
                        first: first.clone(),
                        first_width: *w0,
                        first_height: *h0,
                    });
                }
                self.size.get_or_insert((w, h, path.to_path_buf()));
                let n = dots.len();
                self.views.push(dots);
                self.used.push(path.display().to_string());
                Ok(ImageOutcome::Used(n))
            }
            Err(e) => {
                self.skipped.push(json!({
                    "image": path.display().to_string(),
                    "reason": crate::error_chain(&e),
                }));
                Ok(ImageOutcome::Skipped(e))
            }
        }
    }

    /// The views taken, once there are enough to calibrate from.
    pub fn finish(self) -> Result<ViewSet, CalibrateError> {
        let given = self.images_given.max(self.views.len());
        let Some((width, height, _)) = self.size else {
            return Err(CalibrateError::NoTarget {
                rows: self.pattern.rows,
                cols: self.pattern.cols,
            });
        };
        if self.views.len() < calib::intrinsics::MIN_VIEWS {
            return Err(CalibrateError::TooFewViews {
                got: self.views.len(),
                given,
                needed: calib::intrinsics::MIN_VIEWS,
            });
        }
        Ok(ViewSet {
            pattern: self.pattern,
            width,
            height,
            views: self.views,
            used: self.used,
            skipped: self.skipped,
        })
    }
}

/// Enough views of the target, of one image size, to calibrate from.
#[derive(Debug)]
pub struct ViewSet {
    pub pattern: Pattern,
    pub width: u32,
    pub height: u32,
    /// Per view, the dots ordered as the pattern.
    pub views: Vec<Vec<Point2<f64>>>,
    /// Per view, its image path or its point file's frame name.
    pub used: Vec<String>,
    /// `{"image", "reason"}` of each image left out.
    skipped: Vec<Value>,
}

impl ViewSet {
    /// Write the dots as LPS's centres file (docs/DESIGN.md, "Point files").
    pub fn write_centres(&self, path: &Path) -> Result<(), CalibrateError> {
        let p = &self.pattern;
        let v = json!({
            "pattern": {"type": "asymmetric_circles", "rows": p.rows, "cols": p.cols,
                "spacing": p.spacing_m, "dot_diameter": p.dot_diameter_m},
            "image_width": self.width, "image_height": self.height, "images": self.used,
            "views": self.views.iter().map(|v| v.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        });
        let text = serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
        Ok(schemas::files::write_text(path, &text)?)
    }
}

/// A camera calibrated in the lab, as written.
#[derive(Debug)]
pub struct Intrinsics {
    pub camera: Camera,
    pub calibration: IntrinsicsCalibration,
    /// The `used` entries of the outlier views.
    pub outliers: Vec<String>,
    pub used: Vec<String>,
}

/// Phase one: calibrate the intrinsics from `set` and write the camera file `out` named
/// `name`, with its `calibration` report.
pub fn intrinsics(
    set: ViewSet,
    options: &IntrinsicsOptions,
    name: String,
    out: &Path,
) -> Result<Intrinsics, CalibrateError> {
    let c = calib::calibrate_intrinsics(&set.pattern, &set.views, set.width, set.height, options)?;
    let mut camera = Camera::new(name, set.width, set.height, c.intrinsics);
    let std_dev: Map<String, Value> = INTRINSIC_NAMES
        .iter()
        .zip(c.std_dev)
        .filter_map(|(name, sd)| sd.map(|sd| (name.to_string(), json!(sd))))
        .collect();
    let outliers: Vec<String> = c
        .outlier_views
        .iter()
        .filter_map(|i| set.used.get(*i).cloned())
        .collect();
    camera.extra.insert(
        "calibration".into(),
        json!({
            "rms_px": c.rms_px,
            "per_image_rms_px": c.per_view_rms_px,
            "images_used": set.used,
            "std_dev": std_dev,
            "sigma_px": c.sigma_px,
            "outlier_images": outliers,
            "images_skipped": set.skipped,
        }),
    );
    camera.save(out)?;
    Ok(Intrinsics {
        camera,
        calibration: c,
        outliers,
        used: set.used,
    })
}

/// The camera's name when none is given: the output file's stem.
pub fn default_name(out: &Path) -> String {
    out.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("camera")
        .to_string()
}

/// What `lps calibrate intrinsics` prints of a calibration.
pub fn describe_intrinsics(r: &Intrinsics, out: &Path) -> String {
    let c = &r.calibration;
    let k = &c.intrinsics;
    let sd = |i: usize| c.std_dev[i].unwrap_or(0.0);
    let tilts = edge::calib::intrinsics::TiltSpread::of(&c.tilts_deg);
    let mut s = format!(
        "camera {}: {}×{} px from {} images, RMS {:.4} px\n\
         fx = {:.3} ± {:.3}, fy = {:.3} ± {:.3}, u0 = {:.3} ± {:.3}, v0 = {:.3} ± {:.3} px\n\
         k1 = {:.6}, k2 = {:.6}, p1 = {:.6}, p2 = {:.6}, k3 = {:.6}\n\
         target tilts from the optical axis: min {:.1}°, median {:.1}°, max {:.1}°\n",
        r.camera.name,
        r.camera.width,
        r.camera.height,
        r.used.len(),
        c.rms_px,
        k.fx,
        sd(0),
        k.fy,
        sd(1),
        k.cx,
        sd(2),
        k.cy,
        sd(3),
        k.distortion.k1,
        k.distortion.k2,
        k.distortion.p1,
        k.distortion.p2,
        k.distortion.k3,
        tilts.min,
        tilts.median,
        tilts.max
    );
    for (path, rms) in r.used.iter().zip(&c.per_view_rms_px) {
        let flag = if r.outliers.contains(path) {
            "  OUTLIER"
        } else {
            ""
        };
        s += &format!("  {path}: {rms:.4} px{flag}\n");
    }
    s += &format!("wrote {}\n", out.display());
    s
}

/// The `calibration.extrinsics` report of a placement: `method` (an object) with the fit's
/// figures added.
pub fn placement_report(p: &Placement, method: Value) -> Value {
    let c = p.camera_from_world.inverse() * Point3::origin();
    let sd = p.centre_std_m();
    let rot = p.rotation_std_rad().map(f64::to_degrees);
    let mut m = match method {
        Value::Object(m) => m,
        _ => Map::new(),
    };
    m.insert("rms_px".into(), json!(p.rms_px));
    m.insert("per_image_rms_px".into(), json!(p.per_image_rms_px));
    m.insert("centre_world_m".into(), json!([c.x, c.y, c.z]));
    m.insert("centre_std_m".into(), json!([sd.x, sd.y, sd.z]));
    m.insert("rotation_std_deg".into(), json!([rot.x, rot.y, rot.z]));
    Value::Object(m)
}

/// Put `report` as the camera file's `calibration.extrinsics` (other calibration keys kept; a
/// `calibration` that is not an object replaced).
pub fn set_extrinsics_report(camera: &mut Camera, report: Value) {
    set_calibration_report(camera, "extrinsics", report);
}

/// Put `report` as the camera file's `calibration.KEY` (other calibration keys kept; a
/// `calibration` that is not an object replaced).
pub fn set_calibration_report(camera: &mut Camera, key: &str, report: Value) {
    let calibration = camera
        .extra
        .entry("calibration")
        .or_insert_with(|| Value::Object(Map::new()));
    if !calibration.is_object() {
        *calibration = Value::Object(Map::new());
    }
    if let Value::Object(m) = calibration {
        m.insert(key.into(), report);
    }
}

/// A camera placed in the world, as written.
#[derive(Debug)]
pub struct Placed {
    pub camera: Camera,
    pub placement: Placement,
}

fn save_placed(
    mut camera: Camera,
    placement: Placement,
    report: Value,
    out: &Path,
) -> Result<Placed, CalibrateError> {
    camera.camera_from_world = Some(placement.camera_from_world);
    set_extrinsics_report(&mut camera, report);
    camera.save(out)?;
    Ok(Placed { camera, placement })
}

/// What `lps calibrate extrinsics|chain` prints of a placed camera written to `out`.
pub fn describe_placed(p: &Placed, out: &Path) -> String {
    let c = p.placement.camera_from_world.inverse() * Point3::origin();
    let sd = p.placement.centre_std_m() * 1e3;
    format!(
        "camera {}: optical centre ({:.4}, {:.4}, {:.4}) m ± ({:.1}, {:.1}, {:.1}) mm, RMS {:.4} px\nwrote {}\n",
        p.camera.name,
        c.x,
        c.y,
        c.z,
        sd.x,
        sd.y,
        sd.z,
        p.placement.rms_px,
        out.display()
    )
}

/// Phase two (eq. 5): place the camera of file `camera` from its image `image` of the target
/// (pattern file `pattern`) at the surveyed pose of `target_pose`; write it to `out`.
pub fn extrinsics(
    camera: &Path,
    pattern: &Path,
    target_pose: &Path,
    image: &Path,
    out: &Path,
) -> Result<Placed, CalibrateError> {
    let camera = Camera::load(camera)?;
    let pattern = Pattern::load(pattern)?;
    let pose = TargetPose::load(target_pose)?;
    let (size, dots) = read_dots(image, &pattern).map_err(|e| CalibrateError::NoUsableView {
        path: image.to_path_buf(),
        source: Box::new(e),
    })?;
    check_size(&camera, image, size)?;
    let p = place_camera(&camera.intrinsics, &pattern, &dots, &pose.world_from_target)?;
    let report = placement_report(
        &p,
        json!({"method": "surveyed target (eq. 5)", "image": image.display().to_string(),
               "target_pose": target_pose.display().to_string()}),
    );
    save_placed(camera, p, report, out)
}

/// Eq. 6: the target placements a camera to place shares with a placed reference camera.
#[derive(Debug)]
pub struct Chain {
    camera: Camera,
    reference: Camera,
    pattern: Pattern,
    pairs: Vec<calib::extrinsics::SharedView>,
    used: Vec<String>,
    /// The point files taken, the camera's and the reference's.
    point_files: Option<(PathBuf, PathBuf)>,
}

impl Chain {
    /// The camera of file `camera` to place, through `reference` (placed) and the target of
    /// pattern file `pattern`; no placement yet.
    pub fn new(camera: &Path, reference: &Path, pattern: &Path) -> Result<Self, CalibrateError> {
        let camera = Camera::load(camera)?;
        let reference_file = reference;
        let reference = Camera::load(reference_file)?;
        if reference.camera_from_world.is_none() {
            return Err(CalibrateError::ReferenceNotPlaced {
                path: reference_file.to_path_buf(),
                camera: reference.name,
            });
        }
        Ok(Chain {
            camera,
            reference,
            pattern: Pattern::load(pattern)?,
            pairs: Vec::new(),
            used: Vec::new(),
            point_files: None,
        })
    }

    /// Take the frames of the two cameras' point files (`new` the camera's, `placed` the
    /// reference's) that have the same name; gives their names (none: [`Chain::place`] says
    /// so).
    pub fn add_point_files(
        &mut self,
        new_file: &Path,
        placed_file: &Path,
    ) -> Result<Vec<String>, CalibrateError> {
        let new = PointFile::load(new_file, &self.pattern)?;
        let placed = PointFile::load(placed_file, &self.pattern)?;
        for (file, cam, path) in [
            (&new, &self.camera, new_file),
            (&placed, &self.reference, placed_file),
        ] {
            if let Some(size) = file.size {
                check_size(cam, path, size)?;
            }
        }
        let mut names = Vec::new();
        for (name, dots) in &new.frames {
            if let Some(ref_dots) = placed.frame(name) {
                self.pairs.push((dots.clone(), ref_dots.to_vec()));
                self.used.push(name.clone());
                names.push(name.clone());
            }
        }
        self.point_files = Some((new_file.to_path_buf(), placed_file.to_path_buf()));
        Ok(names)
    }

    /// Take the pair of images of one target placement (`new_image` the camera's,
    /// `placed_image` the reference's); `Err` says why the pair is left out.
    pub fn add_pair(
        &mut self,
        new_image: &Path,
        placed_image: &Path,
    ) -> Result<(), CalibrateError> {
        let dots_of = |path: &Path, camera: &Camera| {
            read_dots(path, &self.pattern)
                .and_then(|(s, d)| check_size(camera, path, s).map(|_| d))
                .map_err(|e| CalibrateError::Pair {
                    path: path.to_path_buf(),
                    source: Box::new(e),
                })
        };
        let new_dots = dots_of(new_image, &self.camera)?;
        let ref_dots = dots_of(placed_image, &self.reference)?;
        self.pairs.push((new_dots, ref_dots));
        self.used.push(format!(
            "{}={}",
            new_image.display(),
            placed_image.display()
        ));
        Ok(())
    }

    /// Place the camera from the placements taken (`pairs_given`: how many image pairs were
    /// offered) and write it to `out`.
    pub fn place(self, pairs_given: usize, out: &Path) -> Result<Placed, CalibrateError> {
        if self.pairs.is_empty() {
            return Err(match self.point_files {
                Some((new, placed)) => CalibrateError::NoSharedFrame { new, placed },
                None => CalibrateError::NoPair(pairs_given),
            });
        }
        let p = chain_camera(
            &self.camera.intrinsics,
            &self.reference,
            &self.pattern,
            &self.pairs,
        )?;
        let report = placement_report(
            &p,
            json!({"method": "chained through shared target placements (eq. 6)",
                   "reference": self.reference.name, "pairs": self.used}),
        );
        save_placed(self.camera, p, report, out)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use schemas::camera::Intrinsics as Lens;

    use super::*;

    fn camera() -> Camera {
        Camera::new(
            "C1",
            768,
            576,
            Lens {
                fx: 740.0,
                fy: 740.0,
                cx: 384.0,
                cy: 288.0,
                distortion: Default::default(),
            },
        )
    }

    #[test]
    fn a_calibration_report_is_added_beside_the_others_and_replaces_a_non_object() {
        let mut cam = camera();
        cam.extra
            .insert("calibration".into(), json!({"rms_px": 0.1}));
        set_extrinsics_report(&mut cam, json!({"method": "m"}));
        set_calibration_report(&mut cam, "intrinsics", json!({"refined": true}));
        assert_eq!(
            cam.extra["calibration"],
            json!({"rms_px": 0.1, "extrinsics": {"method": "m"}, "intrinsics": {"refined": true}})
        );
        cam.extra.insert("calibration".into(), json!("text"));
        set_extrinsics_report(&mut cam, json!(1));
        assert_eq!(cam.extra["calibration"], json!({"extrinsics": 1}));
    }

    #[test]
    fn an_image_of_another_size_than_the_camera_is_refused_naming_both() {
        let err = check_size(&camera(), Path::new("small.png"), (384, 288)).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("small.png: the image is 384×288 px but camera C1 is 768×576 px"),
            "{text}"
        );
        assert!(check_size(&camera(), Path::new("ok.png"), (768, 576)).is_ok());
    }

    #[test]
    fn the_default_camera_name_is_the_output_file_stem() {
        assert_eq!(default_name(Path::new("out/C7.json")), "C7");
        assert_eq!(default_name(Path::new("/")), "camera");
    }
}
