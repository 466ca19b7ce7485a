//! Calibration from simulator-rendered frames of the target (blur, shot and read noise, 8-bit
//! quantisation): detection, then the calibration accuracy targets (BENCHMARKS.md,
//! "Calibration").
//!
//! With `LPS_WRITE_CALIB_CENTRES=FILE` the lab test also writes the detected centres (the
//! input of `tools/opencv_calibrate.py`, which makes the fixture of `calib_opencv.rs`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod calib_common;

use calib_common::*;
use edge::calib::{IntrinsicsOptions, calibrate_intrinsics, chain_camera, place_camera};
use nalgebra::Point3;
use serde_json::json;

#[test]
fn calibrates_intrinsics_from_rendered_lab_views() {
    let cam = truth();
    let pattern = lab_pattern();
    let poses = lab_poses(&cam, &pattern, 20.0);
    let views: Vec<_> = poses
        .iter()
        .enumerate()
        .map(|(i, pose)| detect(&render_lab(&cam, &pattern, pose, i as u64), &pattern))
        .collect();
    // The detected centres against the true projections of the dot centres.
    let mut worst: f64 = 0.0;
    for (pose, view) in poses.iter().zip(&views) {
        for (p, px) in pattern.points().iter().zip(view) {
            let truth_px = cam.project_camera_point(&(pose * p)).unwrap();
            worst = worst.max((truth_px - px).norm());
        }
    }
    assert!(worst < 0.5, "a detected centre is {worst} px off");
    let c =
        calibrate_intrinsics(&pattern, &views, 768, 576, &IntrinsicsOptions::default()).unwrap();
    let (k, t) = (&c.intrinsics, &cam.intrinsics);
    eprintln!(
        "rendered lab: fx {:.3} fy {:.3} u0 {:.3} v0 {:.3} k1 {:.5} k2 {:.5} rms {:.4} px, worst centre {worst:.3} px, sd {:?}",
        k.fx, k.fy, k.cx, k.cy, k.distortion.k1, k.distortion.k2, c.rms_px, c.std_dev
    );
    assert!((k.fx / t.fx - 1.0).abs() < 0.002, "fx {}", k.fx);
    assert!((k.fy / t.fy - 1.0).abs() < 0.002, "fy {}", k.fy);
    assert!(
        (k.cx - t.cx).abs() < 0.5 && (k.cy - t.cy).abs() < 0.5,
        "u0 {} v0 {}",
        k.cx,
        k.cy
    );
    assert!(c.rms_px < 0.2, "rms {}", c.rms_px);
    if let Ok(path) = std::env::var("LPS_WRITE_CALIB_CENTRES") {
        let v = json!({
            "note": "dot centres detected by edge::calib::detect_target in frames rendered by edge::sim (edge/tests/calib_rendered.rs); camera: fx 740, fy 745, u0 383.5, v0 287.5, k1 -0.35, k2 0.12, p1 0.001, p2 -0.0015",
            "pattern": {"type": "asymmetric_circles", "rows": pattern.rows, "cols": pattern.cols,
                "spacing": pattern.spacing_m, "dot_diameter": pattern.dot_diameter_m},
            "image_width": 768, "image_height": 576,
            "rust": {"rms_px": c.rms_px, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy,
                "distortion": k.distortion.to_array()},
            "views": views.iter().map(|v| v.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        });
        std::fs::write(path, serde_json::to_string_pretty(&v).unwrap() + "\n").unwrap();
    }
}

#[test]
fn places_and_chains_cameras_from_rendered_site_views() {
    let cam = truth();
    let pattern = site_pattern();
    let mid = middle(&pattern);
    let survey = standing_target(Point3::new(4.0, 0.3, 1.2), -std::f64::consts::FRAC_PI_2);
    let shared = standing_target(
        Point3::new(3.5, 1.2, 1.2),
        -std::f64::consts::FRAC_PI_2 + 0.4,
    );
    let (survey_mid, shared_mid) = (survey * mid, shared * mid);
    let reference = looking(
        &cam,
        survey_mid + (Point3::new(0.2, 1.0, 2.5) - survey_mid).normalize() * 4.0,
        Point3::from((survey_mid.coords + shared_mid.coords) / 2.0),
    );
    let placed = place_camera(
        &cam.intrinsics,
        &pattern,
        &detect(&render(&reference, &pattern, &survey, 1), &pattern),
        &survey,
    )
    .unwrap();
    let true_centre = reference.centre_in_world().unwrap();
    let err = (placed.camera_from_world.inverse() * Point3::origin() - true_centre).norm();
    eprintln!(
        "rendered placement at {:.2} m: error {:.2} mm, sd {:.2?} mm, rms {:.3} px",
        (true_centre - survey_mid).norm(),
        err * 1e3,
        placed.centre_std_m() * 1e3,
        placed.rms_px
    );
    assert!(err < 0.005, "placement error {err} m");

    // The new camera sees only the shared placement; it is chained through the placed reference.
    let reference_est = cam.clone().with_pose(placed.camera_from_world);
    let new = looking(
        &cam,
        shared_mid + nalgebra::Vector3::new(-0.956, 0.292, 0.3).normalize() * 4.0,
        shared_mid,
    );
    let pair = (
        detect(&render(&new, &pattern, &shared, 2), &pattern),
        detect(&render(&reference, &pattern, &shared, 3), &pattern),
    );
    let chained = chain_camera(&cam.intrinsics, &reference_est, &pattern, &[pair]).unwrap();
    let err = (chained.camera_from_world.inverse() * Point3::origin()
        - new.centre_in_world().unwrap())
    .norm();
    eprintln!(
        "rendered chain: error {:.2} mm, sd {:.2?} mm, rms {:.3} px",
        err * 1e3,
        chained.centre_std_m() * 1e3,
        chained.rms_px
    );
    assert!(err < 0.015, "chained error {err} m");
}
