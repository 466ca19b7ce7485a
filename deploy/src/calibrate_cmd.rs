//! `lps calibrate intrinsics|extrinsics|chain` (and `beacons`, in `crate::beacons_cmd`): camera calibration from images of the target
//! (paper §2.2). Phase one in the lab (intrinsics from several views), phase two in place
//! (extrinsics from one view of the target at a surveyed pose, eq. 5), and chaining for a
//! camera that does not see the surveyed target (eq. 6).
//!
//! Images are read as 8-bit grey (PNG, PGM/PNM). Progress and skipped images go to stderr; the
//! result summary to stdout; the camera file (docs/DESIGN.md) gets a `calibration` object.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use edge::calib::{
    self, IntrinsicsOptions, Placement, PointFile, calibrate_intrinsics, chain_camera,
    detect_target, geometry::INTRINSIC_NAMES, place_camera,
};
use edge::detect::GrayFrame;
use nalgebra::{Point2, Point3};
use schemas::camera::Camera;
use schemas::target::{Pattern, TargetPose};
use serde_json::{Map, Value, json};

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Phase one: intrinsics from three or more images of the target (lab views filling the
    /// image, tilted in different directions).
    Intrinsics(IntrinsicsArgs),
    /// Phase two (eq. 5): the camera's pose in the world from one image of the target at the
    /// surveyed pose of a pose file.
    Extrinsics(ExtrinsicsArgs),
    /// Eq. 6: place a camera through target placements it shares with a placed camera.
    Chain(ChainArgs),
    /// Every camera's pose from the robots' beacons, adjusted together (bundle adjustment),
    /// one or more cameras fixed: no target, no survey.
    Beacons(crate::beacons_cmd::BeaconsArgs),
}

#[derive(Debug, Args)]
pub struct IntrinsicsArgs {
    /// The target's pattern file.
    #[arg(long)]
    pattern: PathBuf,
    /// The camera file to write.
    #[arg(long)]
    out: PathBuf,
    /// The camera's name in the file (default: the output file's stem).
    #[arg(long)]
    camera_name: Option<String>,
    /// Estimate k3 too (the paper's model has k1, k2 and two tangential terms).
    #[arg(long)]
    k3: bool,
    /// Also write the detected dot centres (JSON) for a cross-check with another tool; `--points`
    /// reads the same file back.
    #[arg(long)]
    centres_out: Option<PathBuf>,
    /// The dot centres detected by another tool instead of images: OpenCV FileStorage JSON (one
    /// `opencv-matrix` per frame) or LPS's own centres file (docs/DESIGN.md, "Point files").
    #[arg(long, conflicts_with = "images", required_unless_present = "images")]
    points: Option<PathBuf>,
    /// WIDTHxHEIGHT in pixels, for a point file that does not say it (OpenCV's does not).
    #[arg(long, value_parser = parse_size)]
    image_size: Option<(u32, u32)>,
    /// Images of the target.
    #[arg(required_unless_present = "points")]
    images: Vec<PathBuf>,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    s.split_once(['x', '×'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)))
        .filter(|&(w, h): &(u32, u32)| w > 0 && h > 0)
        .ok_or_else(|| format!("expected WIDTHxHEIGHT in pixels (768x576), got {s:?}"))
}

#[derive(Debug, Args)]
pub struct ExtrinsicsArgs {
    /// The camera file with its intrinsics.
    #[arg(long)]
    camera: PathBuf,
    #[arg(long)]
    pattern: PathBuf,
    /// The target's surveyed pose (target to world).
    #[arg(long)]
    target_pose: PathBuf,
    /// The camera file to write (may be the same as --camera).
    #[arg(long)]
    out: PathBuf,
    /// The image of the target at that pose.
    image: PathBuf,
}

#[derive(Debug, Args)]
pub struct ChainArgs {
    /// The camera to place (intrinsics known).
    #[arg(long)]
    camera: PathBuf,
    /// A camera already placed that sees the same target placements.
    #[arg(long)]
    reference: PathBuf,
    #[arg(long)]
    pattern: PathBuf,
    #[arg(long)]
    out: PathBuf,
    /// NEW_IMAGE=PLACED_IMAGE: the new camera's and the reference camera's image of one target
    /// placement. Repeat for more placements.
    #[arg(long = "pair", value_parser = parse_pair, required_unless_present = "points")]
    pairs: Vec<(PathBuf, PathBuf)>,
    /// NEW.json=PLACED.json: the two cameras' point files (`intrinsics --points`); frames of the
    /// same name are the same target placement.
    #[arg(long, value_parser = parse_point_files, conflicts_with = "pairs")]
    points: Option<(PathBuf, PathBuf)>,
}

fn parse_pair(s: &str) -> Result<(PathBuf, PathBuf), String> {
    match s.split_once('=') {
        Some((a, b)) if !a.is_empty() && !b.is_empty() => Ok((a.into(), b.into())),
        _ => Err(format!("expected NEW_IMAGE=PLACED_IMAGE, got {s:?}")),
    }
}

fn parse_point_files(s: &str) -> Result<(PathBuf, PathBuf), String> {
    parse_pair(s).map_err(|_| format!("expected NEW.json=PLACED.json, got {s:?}"))
}

pub fn run(cmd: CalibrateCommand) -> Result<ExitCode> {
    match cmd {
        CalibrateCommand::Intrinsics(a) => intrinsics(a),
        CalibrateCommand::Extrinsics(a) => extrinsics(a),
        CalibrateCommand::Chain(a) => chain(a),
        CalibrateCommand::Beacons(a) => crate::beacons_cmd::run(a),
    }
}

/// An image's size (width, height) and its target dots ordered as the pattern.
type Dots = ((u32, u32), Vec<Point2<f64>>);

/// An image's size and its target dots, or why it has none.
fn read_dots(path: &Path, pattern: &Pattern) -> Result<Dots> {
    let img = image::open(path)
        .with_context(|| format!("{}: cannot read the image", path.display()))?
        .to_luma8();
    let (w, h) = img.dimensions();
    let frame = GrayFrame::new(w, h, img.as_raw())
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let dots = detect_target(&frame, pattern).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(((w, h), dots))
}

fn intrinsics(a: IntrinsicsArgs) -> Result<ExitCode> {
    let pattern = Pattern::load(&a.pattern)?;
    let mut size: Option<(u32, u32, &Path)> = None;
    let mut views = vec![];
    let mut used = vec![];
    let mut skipped = vec![];
    if let Some(path) = &a.points {
        let file = PointFile::load(path, &pattern)?;
        let (w, h) = match (file.size, a.image_size) {
            (Some(s), Some(given)) if s != given => bail!(
                "{}: the file says the images are {}×{} px, --image-size says {}×{}",
                path.display(),
                s.0,
                s.1,
                given.0,
                given.1
            ),
            (Some(s), _) | (None, Some(s)) => s,
            (None, None) => bail!(
                "{}: the point file does not give the image size: add --image-size WIDTHxHEIGHT",
                path.display()
            ),
        };
        size = Some((w, h, path));
        eprintln!("{}: {} frames", path.display(), file.frames.len());
        for (name, dots) in file.frames {
            views.push(dots);
            used.push(name);
        }
    }
    let n = a.images.len();
    for (k, path) in a.images.iter().enumerate() {
        match read_dots(path, &pattern) {
            Ok(((w, h), dots)) => {
                if let Some((w0, h0, first)) = size
                    && (w0, h0) != (w, h)
                {
                    bail!(
                        "{}: the image is {w}×{h} px but {} is {w0}×{h0} px: all images must come \
                         from the same camera at the same resolution",
                        path.display(),
                        first.display()
                    );
                }
                size.get_or_insert((w, h, path));
                eprintln!(
                    "image {}/{n} {}: {} dots",
                    k + 1,
                    path.display(),
                    dots.len()
                );
                views.push(dots);
                used.push(path.display().to_string());
            }
            Err(e) => {
                eprintln!("image {}/{n} {}: skipped: {e:#}", k + 1, path.display());
                skipped
                    .push(json!({"image": path.display().to_string(), "reason": format!("{e:#}")}));
            }
        }
    }
    let n = n.max(views.len());
    let Some((width, height, _)) = size else {
        bail!(
            "no image shows the {}×{} target: nothing to calibrate from",
            pattern.rows,
            pattern.cols
        );
    };
    if views.len() < calib::intrinsics::MIN_VIEWS {
        bail!(
            "only {} of {n} images show the whole target; at least {} are needed",
            views.len(),
            calib::intrinsics::MIN_VIEWS
        );
    }
    if let Some(path) = &a.centres_out {
        let v = json!({
            "pattern": {"type": "asymmetric_circles", "rows": pattern.rows, "cols": pattern.cols,
                "spacing": pattern.spacing_m, "dot_diameter": pattern.dot_diameter_m},
            "image_width": width, "image_height": height, "images": used,
            "views": views.iter().map(|v| v.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        });
        schemas::files::write_text(path, &(serde_json::to_string_pretty(&v)? + "\n"))?;
    }
    eprintln!("calibrating from {} views...", views.len());
    let options = IntrinsicsOptions {
        estimate_k3: a.k3,
        ..Default::default()
    };
    let c = calibrate_intrinsics(&pattern, &views, width, height, &options)?;
    let name = match a.camera_name {
        Some(n) => n,
        None => a
            .out
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("camera")
            .to_string(),
    };
    let mut camera = Camera::new(name, width, height, c.intrinsics);
    let std_dev: Map<String, Value> = INTRINSIC_NAMES
        .iter()
        .zip(c.std_dev)
        .filter_map(|(name, sd)| sd.map(|sd| (name.to_string(), json!(sd))))
        .collect();
    let outliers: Vec<&String> = c
        .outlier_views
        .iter()
        .filter_map(|i| used.get(*i))
        .collect();
    camera.extra.insert(
        "calibration".into(),
        json!({
            "rms_px": c.rms_px,
            "per_image_rms_px": c.per_view_rms_px,
            "images_used": used,
            "std_dev": std_dev,
            "sigma_px": c.sigma_px,
            "outlier_images": outliers,
            "images_skipped": skipped,
        }),
    );
    camera.save(&a.out)?;
    let k = &c.intrinsics;
    let sd = |i: usize| c.std_dev[i].unwrap_or(0.0);
    println!(
        "camera {}: {}×{} px from {} images, RMS {:.4} px\n\
         fx = {:.3} ± {:.3}, fy = {:.3} ± {:.3}, u0 = {:.3} ± {:.3}, v0 = {:.3} ± {:.3} px\n\
         k1 = {:.6}, k2 = {:.6}, p1 = {:.6}, p2 = {:.6}, k3 = {:.6}",
        camera.name,
        width,
        height,
        views.len(),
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
        k.distortion.k3
    );
    for (path, rms) in used.iter().zip(&c.per_view_rms_px) {
        let flag = if outliers.contains(&path) {
            "  OUTLIER"
        } else {
            ""
        };
        println!("  {path}: {rms:.4} px{flag}");
    }
    println!("wrote {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}

fn check_size(camera: &Camera, path: &Path, (w, h): (u32, u32)) -> Result<()> {
    if (w, h) != (camera.width, camera.height) {
        bail!(
            "{}: the image is {w}×{h} px but camera {} is {}×{} px",
            path.display(),
            camera.name,
            camera.width,
            camera.height
        );
    }
    Ok(())
}

fn placement_report(p: &Placement, method: Value) -> Value {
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

fn save_placed(mut camera: Camera, p: &Placement, report: Value, out: &Path) -> Result<()> {
    camera.camera_from_world = Some(p.camera_from_world);
    set_extrinsics_report(&mut camera, report);
    camera.save(out)?;
    let c = p.camera_from_world.inverse() * Point3::origin();
    let sd = p.centre_std_m() * 1e3;
    println!(
        "camera {}: optical centre ({:.4}, {:.4}, {:.4}) m ± ({:.1}, {:.1}, {:.1}) mm, RMS {:.4} px\nwrote {}",
        camera.name,
        c.x,
        c.y,
        c.z,
        sd.x,
        sd.y,
        sd.z,
        p.rms_px,
        out.display()
    );
    Ok(())
}

fn extrinsics(a: ExtrinsicsArgs) -> Result<ExitCode> {
    let camera = Camera::load(&a.camera)?;
    let pattern = Pattern::load(&a.pattern)?;
    let pose = TargetPose::load(&a.target_pose)?;
    let (size, dots) = read_dots(&a.image, &pattern)
        .with_context(|| format!("{}: no usable view of the target", a.image.display()))?;
    check_size(&camera, &a.image, size)?;
    let p = place_camera(&camera.intrinsics, &pattern, &dots, &pose.world_from_target)?;
    let report = placement_report(
        &p,
        json!({"method": "surveyed target (eq. 5)", "image": a.image.display().to_string(),
               "target_pose": a.target_pose.display().to_string()}),
    );
    save_placed(camera, &p, report, &a.out)?;
    Ok(ExitCode::SUCCESS)
}

fn chain(a: ChainArgs) -> Result<ExitCode> {
    let camera = Camera::load(&a.camera)?;
    let reference = Camera::load(&a.reference)?;
    if reference.camera_from_world.is_none() {
        bail!(
            "{}: camera {} has no extrinsics: place it first (lps calibrate extrinsics)",
            a.reference.display(),
            reference.name
        );
    }
    let pattern = Pattern::load(&a.pattern)?;
    let mut pairs = vec![];
    let mut used = vec![];
    if let Some((new_file, ref_file)) = &a.points {
        let (new, placed) = (
            PointFile::load(new_file, &pattern)?,
            PointFile::load(ref_file, &pattern)?,
        );
        for (file, cam, path) in [(&new, &camera, new_file), (&placed, &reference, ref_file)] {
            if let Some(size) = file.size {
                check_size(cam, path, size)?;
            }
        }
        for (name, dots) in &new.frames {
            if let Some(ref_dots) = placed.frame(name) {
                pairs.push((dots.clone(), ref_dots.to_vec()));
                used.push(name.clone());
            }
        }
        eprintln!(
            "{} frames of {} also in {}: {}",
            pairs.len(),
            new_file.display(),
            ref_file.display(),
            used.join(", ")
        );
        if pairs.is_empty() {
            bail!(
                "{} and {} share no frame name: no target placement seen by both",
                new_file.display(),
                ref_file.display()
            );
        }
    }
    let n = a.pairs.len();
    for (k, (new_img, ref_img)) in a.pairs.iter().enumerate() {
        let both = read_dots(new_img, &pattern)
            .and_then(|(s, d)| check_size(&camera, new_img, s).map(|_| d))
            .with_context(|| new_img.display().to_string())
            .and_then(|new_dots| {
                read_dots(ref_img, &pattern)
                    .and_then(|(s, d)| check_size(&reference, ref_img, s).map(|_| d))
                    .with_context(|| ref_img.display().to_string())
                    .map(|ref_dots| (new_dots, ref_dots))
            });
        match both {
            Ok(pair) => {
                eprintln!(
                    "pair {}/{n}: {}={}: target in both",
                    k + 1,
                    new_img.display(),
                    ref_img.display()
                );
                pairs.push(pair);
                used.push(format!("{}={}", new_img.display(), ref_img.display()));
            }
            Err(e) => eprintln!("pair {}/{n}: skipped: {e:#}", k + 1),
        }
    }
    if pairs.is_empty() {
        bail!("none of the {n} pairs shows the whole target in both images");
    }
    let p = chain_camera(&camera.intrinsics, &reference, &pattern, &pairs)?;
    let report = placement_report(
        &p,
        json!({"method": "chained through shared target placements (eq. 6)",
               "reference": reference.name, "pairs": used}),
    );
    save_placed(camera, &p, report, &a.out)?;
    Ok(ExitCode::SUCCESS)
}
