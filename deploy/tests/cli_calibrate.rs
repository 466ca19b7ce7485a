//! `lps calibrate intrinsics|extrinsics|chain` end to end on frames rendered by the simulator:
//! a strongly distorted camera calibrated in the lab, placed from a surveyed target, and a
//! second camera chained through a target placement both see.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};

use common::{camera_768x576, lps, s};
use edge::sim::{RenderSettings, SimCamera, target_discs};
use nalgebra::{IsometryMatrix3, Matrix3, Point3, Rotation3, Translation3, Vector3};
use schemas::camera::{Camera, look_at};
use schemas::target::{Pattern, TargetPose};

/// A strongly distorted camera with unequal focal lengths, for calibration to recover.
fn truth() -> Camera {
    let mut cam = camera_768x576("truth", [-0.35, 0.12, 0.001, -0.0015, 0.0]);
    cam.intrinsics.fy = 745.0;
    cam
}

const LAB: &str = r#"{"type": "asymmetric_circles", "rows": 9, "cols": 8, "spacing": 0.025, "dot_diameter": 0.01}"#;
const SITE: &str =
    r#"{"type": "asymmetric_circles", "rows": 7, "cols": 6, "spacing": 0.1, "dot_diameter": 0.03}"#;

fn pattern(text: &str) -> Pattern {
    Pattern::from_value(Path::new("p.json"), &serde_json::from_str(text).unwrap()).unwrap()
}

fn middle(p: &Pattern) -> Point3<f64> {
    Point3::new(
        (2 * p.cols - 1) as f64 * p.spacing_m / 2.0,
        (p.rows - 1) as f64 * p.spacing_m / 2.0,
        0.0,
    )
}

fn save(
    cam: &Camera,
    p: &Pattern,
    world_from_target: &IsometryMatrix3<f64>,
    path: &Path,
    seed: u64,
) {
    let sim = SimCamera::new(cam, &RenderSettings::default()).unwrap();
    sim.render(&target_discs(p, world_from_target, 200.0), seed)
        .unwrap()
        .save(path)
        .unwrap();
}

/// Lab views, camera at the origin: tilts up to ~45°, the target backed off to fit the image.
fn lab_images(dir: &Path, p: &Pattern) -> Vec<PathBuf> {
    let cam = truth().with_pose(IsometryMatrix3::identity());
    let tilts = [
        (0.0, 0.0, 0.0),
        (0.8, 0.0, 0.1),
        (-0.8, 0.0, -0.1),
        (0.0, 0.8, 0.2),
        (0.0, -0.8, -0.2),
        (0.6, 0.6, 1.2),
        (-0.6, 0.6, -0.8),
        (0.6, -0.6, 0.5),
        (-0.6, -0.6, 2.8),
        (0.7, 0.3, -2.0),
    ];
    tilts
        .iter()
        .enumerate()
        .map(|(i, &(rx, ry, rz))| {
            let r = Rotation3::new(Vector3::new(rx, ry, rz));
            let mut z = 0.4;
            let pose = loop {
                let t = Vector3::new(0.0, 0.0, z) - r * middle(p).coords;
                let pose = IsometryMatrix3::from_parts(Translation3::from(t), r);
                let inside = p.points().iter().all(|q| {
                    cam.project(&(pose * q))
                        .is_ok_and(|px| px.x > 20.0 && px.y > 20.0 && px.x < 747.0 && px.y < 555.0)
                });
                if inside {
                    break pose;
                }
                z *= 1.05;
            };
            let path = dir.join(format!("lab{i:02}.png"));
            save(&cam, p, &pose, &path, i as u64);
            path
        })
        .collect()
}

fn standing_target(at: Point3<f64>, yaw_rad: f64) -> IsometryMatrix3<f64> {
    let x = Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0);
    let y = -Vector3::z();
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, x.cross(&y)]));
    IsometryMatrix3::from_parts(Translation3::from(at.coords), r)
}

#[test]
fn calibrates_places_and_chains_cameras_from_rendered_images() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (lab_file, site_file) = (d.join("lab.json"), d.join("site.json"));
    std::fs::write(&lab_file, LAB).unwrap();
    std::fs::write(&site_file, SITE).unwrap();
    let (lab, site) = (pattern(LAB), pattern(SITE));

    // Phase one, with a frame that does not show the target among the lab images.
    let mut images = lab_images(d, &lab);
    let blank = d.join("blank.png");
    image::GrayImage::new(768, 576).save(&blank).unwrap();
    images.insert(3, blank);
    let cam_file = d.join("c1.json");
    let mut args = vec![
        "calibrate",
        "intrinsics",
        "--pattern",
        s(&lab_file),
        "--out",
        s(&cam_file),
    ];
    args.extend(images.iter().map(|p| s(p)));
    let (ok, out, err) = lps(&args);
    assert!(ok, "{err}");
    assert!(
        err.contains("blank.png: skipped: partial grid: 0 bright dots"),
        "{err}"
    );
    assert!(out.contains("RMS"), "{out}");
    let cam = Camera::load(&cam_file).unwrap();
    assert_eq!(cam.name, "c1");
    let (k, t) = (&cam.intrinsics, &truth().intrinsics);
    assert!((k.fx / t.fx - 1.0).abs() < 0.002 && (k.fy / t.fy - 1.0).abs() < 0.002);
    assert!((k.cx - t.cx).abs() < 0.5 && (k.cy - t.cy).abs() < 0.5);
    let report = &cam.extra["calibration"];
    assert!(report["rms_px"].as_f64().unwrap() < 0.2, "{report}");
    assert_eq!(report["images_used"].as_array().unwrap().len(), 10);
    assert_eq!(report["per_image_rms_px"].as_array().unwrap().len(), 10);
    assert!(report["std_dev"]["fx"].as_f64().unwrap() > 0.0);
    assert_eq!(report["images_skipped"].as_array().unwrap().len(), 1);

    // Phase two: the target at a surveyed pose 4 m away.
    let mid = middle(&site);
    let survey = standing_target(Point3::new(4.0, 0.3, 1.2), -std::f64::consts::FRAC_PI_2);
    let shared = standing_target(
        Point3::new(3.5, 1.2, 1.2),
        -std::f64::consts::FRAC_PI_2 + 0.4,
    );
    let (survey_mid, shared_mid) = (survey * mid, shared * mid);
    let c1_centre = survey_mid + (Point3::new(0.2, 1.0, 2.5) - survey_mid).normalize() * 4.0;
    let between = Point3::from((survey_mid.coords + shared_mid.coords) / 2.0);
    let c1 = truth().with_pose(look_at(&c1_centre, &between, &Vector3::z()).unwrap());
    let pose_file = d.join("survey.json");
    TargetPose {
        world_from_target: survey,
    }
    .save(&pose_file)
    .unwrap();
    let survey_img = d.join("c1_survey.png");
    save(&c1, &site, &survey, &survey_img, 100);
    let (ok, out, err) = lps(&[
        "calibrate",
        "extrinsics",
        "--camera",
        s(&cam_file),
        "--pattern",
        s(&site_file),
        "--target-pose",
        s(&pose_file),
        "--out",
        s(&cam_file),
        s(&survey_img),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("optical centre"), "{out}");
    let placed = Camera::load(&cam_file).unwrap();
    let err_m = (placed.centre_in_world().unwrap() - c1_centre).norm();
    assert!(err_m < 0.005, "placement error {err_m} m");
    let ext = &placed.extra["calibration"]["extrinsics"];
    assert!(ext["centre_std_m"].as_array().unwrap().len() == 3, "{ext}");
    assert!(
        placed.extra["calibration"]["rms_px"].is_number(),
        "phase one report kept"
    );

    // Chaining: c2 sees only the shared placement, which c1 sees too.
    let c2_centre = shared_mid + Vector3::new(-0.956, 0.292, 0.3).normalize() * 4.0;
    let c2 = truth().with_pose(look_at(&c2_centre, &shared_mid, &Vector3::z()).unwrap());
    let (new_img, ref_img) = (d.join("c2_shared.png"), d.join("c1_shared.png"));
    save(&c2, &site, &shared, &new_img, 101);
    save(&c1, &site, &shared, &ref_img, 102);
    let c2_file = d.join("c2.json");
    let mut c2_intrinsics = placed.clone();
    c2_intrinsics.name = "c2".into();
    c2_intrinsics.camera_from_world = None;
    c2_intrinsics.save(&c2_file).unwrap();
    let pair = format!("{}={}", s(&new_img), s(&ref_img));
    let (ok, _, err) = lps(&[
        "calibrate",
        "chain",
        "--camera",
        s(&c2_file),
        "--reference",
        s(&cam_file),
        "--pattern",
        s(&site_file),
        "--out",
        s(&c2_file),
        "--pair",
        &pair,
    ]);
    assert!(ok, "{err}");
    let chained = Camera::load(&c2_file).unwrap();
    let err_m = (chained.centre_in_world().unwrap() - c2_centre).norm();
    assert!(err_m < 0.015, "chained error {err_m} m");
}

#[test]
fn intrinsics_fails_when_too_few_images_show_the_target() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lab_file = d.join("lab.json");
    std::fs::write(&lab_file, LAB).unwrap();
    let images: Vec<PathBuf> = lab_images(d, &pattern(LAB)).into_iter().take(2).collect();
    let cam_file = d.join("c.json");
    let (ok, _, err) = lps(&[
        "calibrate",
        "intrinsics",
        "--pattern",
        s(&lab_file),
        "--out",
        s(&cam_file),
        s(&images[0]),
        s(&images[1]),
    ]);
    assert!(!ok);
    assert!(
        err.contains("only 2 of 2 images show the whole target; at least 3"),
        "{err}"
    );
    assert!(!cam_file.exists());
}

#[test]
fn chain_refuses_a_reference_without_extrinsics_and_a_malformed_pair() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (site_file, cam_file) = (d.join("site.json"), d.join("c.json"));
    std::fs::write(&site_file, SITE).unwrap();
    truth().save(&cam_file).unwrap();
    let (ok, _, err) = lps(&[
        "calibrate",
        "chain",
        "--camera",
        s(&cam_file),
        "--reference",
        s(&cam_file),
        "--pattern",
        s(&site_file),
        "--out",
        s(&cam_file),
        "--pair",
        "a.png=b.png",
    ]);
    assert!(!ok);
    assert!(err.contains("has no extrinsics"), "{err}");
    let (ok, _, err) = lps(&[
        "calibrate",
        "chain",
        "--camera",
        s(&cam_file),
        "--reference",
        s(&cam_file),
        "--pattern",
        s(&site_file),
        "--out",
        s(&cam_file),
        "--pair",
        "a.png",
    ]);
    assert!(!ok);
    assert!(err.contains("NEW_IMAGE=PLACED_IMAGE"), "{err}");
}

#[test]
fn intrinsics_refuses_images_of_different_sizes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let lab_file = d.join("lab.json");
    std::fs::write(&lab_file, LAB).unwrap();
    let images = lab_images(d, &pattern(LAB));
    // The same view at half the resolution.
    let small = d.join("small.png");
    let img = image::open(&images[1]).unwrap().to_luma8();
    image::imageops::resize(&img, 384, 288, image::imageops::FilterType::Triangle)
        .save(&small)
        .unwrap();
    let (ok, _, err) = lps(&[
        "calibrate",
        "intrinsics",
        "--pattern",
        s(&lab_file),
        "--out",
        s(&d.join("c.json")),
        s(&images[0]),
        s(&small),
        s(&images[2]),
        s(&images[3]),
    ]);
    assert!(!ok);
    assert!(
        err.contains("small.png: the image is 384×288 px but") && err.contains("768×576"),
        "{err}"
    );
}
