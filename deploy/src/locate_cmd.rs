//! `lps locate`: detect the beacons in one image per calibrated camera (captured on one trigger)
//! and fuse them into each robot's pose (paper §4).
//!
//! Output (`--json`): `{"robots": [{"robot", "position_m": [x, y, z], "yaw_rad",
//! "covariance": 3×3 of (x, y, yaw) in m², m·rad, rad², "cameras", "method"}]}`; position of
//! disc C in the world (metres, Z up), yaw from +X counter-clockwise in (−π, π]. Beacons whose
//! T names no robot are left out (with a warning); a robot whose pose cannot be had (its T does
//! not fit its design, degenerate geometry) is reported on stderr and the exit code is 1.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use edge::detect::{DetectConfig, FrameView, detect_beacons};
use fleet::localize::{BeaconView, Centroid, Method, RobotPose, locate};
use schemas::beacon::BeaconRegistry;
use schemas::camera::Camera;
use serde_json::{Value, json};

#[derive(Debug, Args)]
pub struct LocateArgs {
    /// The beacon registry (every robot's T design).
    #[arg(long, value_name = "BEACONS.json")]
    beacons: PathBuf,
    /// A calibrated camera (with extrinsics) and the image it captured, as CAM.json=IMAGE.
    /// Repeat for every camera of the same trigger instant.
    #[arg(long = "view", value_name = "CAM.json=IMAGE", required = true)]
    views: Vec<String>,
    /// How the views are fused: `default` (maximum-likelihood triangulation over all cameras;
    /// one camera: the beacon plane), `paper` (eq. 20–33, two cameras), `plane` (every camera on
    /// the beacon's plane, §4.2).
    #[arg(long, value_enum, default_value_t = FusionMethod::Default)]
    method: FusionMethod,
    /// Detection pipeline: `default` or the paper's (§3).
    #[arg(long, value_enum, default_value_t = DetectMethod::Default)]
    detect: DetectMethod,
    #[command(flatten)]
    pub sensor: crate::detect_cmd::SensorArgs,
    /// Print JSON instead of a human summary.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FusionMethod {
    Default,
    Paper,
    Plane,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum DetectMethod {
    Default,
    Paper,
}

struct LoadedView {
    camera: Camera,
    image: PathBuf,
    frame: image::GrayImage,
}

pub fn run(args: LocateArgs) -> Result<ExitCode> {
    let registry = BeaconRegistry::load(&args.beacons)?;
    let mut loaded = Vec::with_capacity(args.views.len());
    for spec in &args.views {
        let view = load_view(spec)?;
        if loaded
            .iter()
            .any(|v: &LoadedView| v.camera.name == view.camera.name)
        {
            bail!(
                "camera {} is given twice (--view {spec}): one image per camera",
                view.camera.name
            );
        }
        loaded.push(view);
    }
    let config = args.sensor.apply(match args.detect {
        DetectMethod::Default => DetectConfig::default(),
        DetectMethod::Paper => DetectConfig::paper(),
    })?;
    let method = match args.method {
        FusionMethod::Default => Method::Default,
        FusionMethod::Paper => Method::Paper,
        FusionMethod::Plane => Method::Plane,
    };

    // Per robot, the best-scoring beacon of each camera.
    let mut per_robot: Vec<Vec<BeaconView>> = vec![Vec::new(); registry.designs.len()];
    for v in &loaded {
        let frame = FrameView::from(&v.frame);
        let found = detect_beacons(&frame, &registry, Some(&v.camera), &[], &config)
            .with_context(|| format!("detecting in {}", v.image.display()))?;
        let mut best: Vec<Option<(f64, BeaconView)>> = vec![None; registry.designs.len()];
        for b in &found.beacons {
            let Some(robot) = &b.robot else {
                tracing::warn!(
                    image = %v.image.display(),
                    "a beacon whose T matches no single registered design was left out"
                );
                continue;
            };
            let Some(i) = registry.designs.iter().position(|d| &d.robot == robot) else {
                continue;
            };
            let view = BeaconView {
                camera: &v.camera,
                elements: b.elements.map(|e| Centroid {
                    pixel: e.centroid,
                    cov_px2: e.cov,
                }),
            };
            if best[i].as_ref().is_none_or(|(s, _)| b.score > *s) {
                if best[i].is_some() {
                    tracing::warn!(robot, camera = %v.camera.name, "robot seen twice: the better-scoring T is used");
                }
                best[i] = Some((b.score, view));
            }
        }
        for (i, b) in best.into_iter().enumerate() {
            if let Some((_, view)) = b {
                per_robot[i].push(view);
            }
        }
    }

    let mut poses = Vec::new();
    let mut failed = false;
    for (design, views) in registry.designs.iter().zip(&per_robot) {
        if views.is_empty() {
            continue;
        }
        match locate(design, views, method) {
            Ok(p) => poses.push(p),
            Err(e) => {
                eprintln!("error: robot {}: {e}", design.robot);
                failed = true;
            }
        }
    }

    if args.json {
        println!("{}", to_json(&poses));
    } else if poses.is_empty() {
        println!("no robot located");
    } else {
        for p in &poses {
            println!("{}", describe(p));
        }
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn load_view(spec: &str) -> Result<LoadedView> {
    let (cam_path, image_path) = spec
        .split_once('=')
        .filter(|(c, i)| !c.is_empty() && !i.is_empty())
        .ok_or_else(|| anyhow!("--view {spec:?} must be CAM.json=IMAGE"))?;
    let cam_path = Path::new(cam_path);
    let camera = Camera::load(cam_path)?;
    if camera.camera_from_world.is_none() {
        bail!(
            "{}: camera {} has no extrinsics: locating needs cameras placed in the world \
             (calibrate its extrinsics first)",
            cam_path.display(),
            camera.name
        );
    }
    let image = PathBuf::from(image_path);
    let frame = image::open(&image)
        .with_context(|| format!("{}: cannot read the image", image.display()))?
        .to_luma8();
    if frame.width() != camera.width || frame.height() != camera.height {
        bail!(
            "{}: the image is {}×{} px but camera {} ({}) is {}×{} px",
            image.display(),
            frame.width(),
            frame.height(),
            camera.name,
            cam_path.display(),
            camera.width,
            camera.height
        );
    }
    Ok(LoadedView {
        camera,
        image,
        frame,
    })
}

/// The `--json` document.
pub fn to_json(poses: &[RobotPose]) -> Value {
    let robots: Vec<Value> = poses
        .iter()
        .map(|p| {
            let c = &p.covariance;
            let rows: Vec<Vec<f64>> = (0..3)
                .map(|i| (0..3).map(|j| c[(i, j)]).collect())
                .collect();
            json!({
                "robot": p.robot,
                "position_m": [p.position_m.x, p.position_m.y, p.position_m.z],
                "yaw_rad": p.yaw_rad,
                "covariance": rows,
                "cameras": p.cameras,
                "method": p.solution.name(),
                "dropped": p.dropped.iter()
                    .map(|d| json!({"camera": d.camera, "reason": d.reason}))
                    .collect::<Vec<_>>(),
            })
        })
        .collect();
    json!({ "robots": robots })
}

fn describe(p: &RobotPose) -> String {
    let c = &p.covariance;
    let dropped: String = p
        .dropped
        .iter()
        .map(|d| format!("\n  camera {}'s view left out: {}", d.camera, d.reason))
        .collect();
    format!(
        "{}: x = {:.4} m, y = {:.4} m, z = {:.4} m, yaw = {:.3}° (σ {:.2} mm, {:.2} mm, {:.3}°) \
         by {} from {}{dropped}",
        p.robot,
        p.position_m.x,
        p.position_m.y,
        p.position_m.z,
        p.yaw_rad.to_degrees(),
        c[(0, 0)].sqrt() * 1e3,
        c[(1, 1)].sqrt() * 1e3,
        c[(2, 2)].sqrt().to_degrees(),
        p.solution.name(),
        p.cameras.join(", ")
    )
}
