//! The camera model against OpenCV: golden fixtures made by `tools/opencv_camera_fixtures.py`
//! with `cv2.projectPoints` and `cv2.undistortPoints` (strong distortion, k1 = −0.38, points out
//! to the image corners).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use nalgebra::{Point2, Point3, Vector2};
use schemas::camera::Camera;
use serde_json::Value;

fn fixture() -> (Camera, Value) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/opencv_camera.json");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let cam = Camera::from_value(&path, &v["camera"]).unwrap();
    (cam, v)
}

fn pairs(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            p.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

#[test]
fn projection_agrees_with_opencv_within_1e6_px() {
    let (cam, v) = fixture();
    let world = pairs(&v["project"]["world"]);
    let pixels = pairs(&v["project"]["pixels"]);
    assert!(world.len() >= 1000);
    let mut worst: f64 = 0.0;
    let (mut corner_seen, mut max_r) = (false, 0.0f64);
    for (w, p) in world.iter().zip(&pixels) {
        let ours = cam.project(&Point3::new(w[0], w[1], w[2])).unwrap();
        let err = (ours - Point2::new(p[0], p[1])).norm();
        worst = worst.max(err);
        let r = ((p[0] - 383.2).powi(2) + (p[1] - 289.7).powi(2)).sqrt();
        max_r = max_r.max(r);
        corner_seen |= p[0] < 5.0 && p[1] < 5.0;
    }
    assert!(
        corner_seen && max_r > 470.0,
        "fixture must reach the corners (max r {max_r})"
    );
    assert!(worst < 1e-6, "worst projection difference {worst:e} px");
}

#[test]
fn undistortion_agrees_with_converged_opencv_within_1e4_px() {
    let (cam, v) = fixture();
    let raw = pairs(&v["undistort"]["pixels"]);
    let norm = pairs(&v["undistort"]["normalized"]);
    let default = pairs(&v["undistort"]["normalized_opencv_default_criteria"]);
    let (fx, fy) = (cam.intrinsics.fx, cam.intrinsics.fy);
    let to_px = |d: Vector2<f64>| d.component_mul(&Vector2::new(fx, fy)).norm();
    let (mut worst, mut worst_melen3, mut worst_cv_default) = (0.0f64, 0.0f64, 0.0f64);
    for ((r, n), d) in raw.iter().zip(&norm).zip(&default) {
        let truth = Vector2::new(n[0], n[1]);
        let ours = cam.pixel_to_normalized(Point2::new(r[0], r[1])).unwrap();
        worst = worst.max(to_px(ours - truth));
        let distorted = Vector2::new(
            (r[0] - cam.intrinsics.cx) / fx,
            (r[1] - cam.intrinsics.cy) / fy,
        );
        let melen3 = cam.intrinsics.distortion.undistort_melen(distorted, 3);
        worst_melen3 = worst_melen3.max(to_px(melen3 - truth));
        worst_cv_default = worst_cv_default.max(to_px(Vector2::new(d[0], d[1]) - truth));
    }
    println!(
        "undistortion, worst over {} pixels: converged {worst:.2e} px, paper's 3 Melen \
         iterations {worst_melen3:.3} px, OpenCV default criteria {worst_cv_default:.3} px",
        raw.len()
    );
    assert!(worst < 1e-4, "worst undistortion difference {worst:e} px");
    // The paper's three iterations are not enough at the corners (PAPER.md, eq. 3).
    assert!(
        worst_melen3 > 0.05,
        "three iterations reached {worst_melen3} px"
    );
}
