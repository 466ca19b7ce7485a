//! `lps calibrate intrinsics|chain --points`: calibration from dot centres another tool detected,
//! in OpenCV's own FileStorage JSON, against what OpenCV computes on the same files
//! (`tests/data/points/`, made by `tools/opencv_point_fixtures.py`: `cv2.calibrateCamera` and
//! `cv2.stereoCalibrate`). Ours must reach an RMS no worse than OpenCV's + 1 %.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};

use common::{lps, s};
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};
use schemas::camera::{Camera, Distortion, Intrinsics};
use serde_json::Value;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/points")
        .join(name)
}

fn golden() -> Value {
    serde_json::from_str(&std::fs::read_to_string(data("golden.json")).unwrap()).unwrap()
}

/// The fixtures' pattern as a pattern file in `dir`.
fn pattern_file(dir: &Path, g: &Value) -> PathBuf {
    let path = dir.join("pattern.json");
    std::fs::write(&path, g["pattern"].to_string()).unwrap();
    path
}

/// `lps calibrate intrinsics` of `points` with `pattern`, written to `out`.
fn intrinsics_args<'a>(pattern: &'a Path, points: &'a Path, out: &'a Path) -> Vec<&'a str> {
    vec![
        "calibrate",
        "intrinsics",
        "--pattern",
        s(pattern),
        "--points",
        s(points),
        "--out",
        s(out),
    ]
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn intrinsics_from_an_opencv_point_file_reach_opencv_s_rms() {
    let g = golden();
    let dir = tempfile::tempdir().unwrap();
    let pattern = pattern_file(dir.path(), &g);
    let out = dir.path().join("lab.json");
    let points = data("lab_opencv.json");
    let mut args = intrinsics_args(&pattern, &points, &out);
    // OpenCV's file has no image size: the command says what it needs.
    let (ok, _, err) = lps(&args);
    assert!(!ok && err.contains("--image-size"), "{err}");
    args.extend(["--image-size", "768x576"]);
    let (ok, stdout, err) = lps(&args);
    assert!(ok, "{err}");
    assert!(err.contains("12 frames"), "{err}");
    let cam = Camera::load(&out).unwrap();
    let ours = f(&cam.extra["calibration"]["rms_px"]);
    let cv = &g["intrinsics"];
    println!(
        "RMS: ours {ours:.5} px, OpenCV {:.5} px\n{stdout}",
        f(&cv["rms_px"])
    );
    assert!(
        ours <= f(&cv["rms_px"]) * 1.01,
        "{ours} vs {}",
        cv["rms_px"]
    );
    let k = &cam.intrinsics;
    for (name, ours, theirs) in [
        ("fx", k.fx, &cv["fx"]),
        ("fy", k.fy, &cv["fy"]),
        ("cx", k.cx, &cv["cx"]),
        ("cy", k.cy, &cv["cy"]),
    ] {
        assert!(
            (ours - f(theirs)).abs() < 0.05,
            "{name}: {ours} vs {theirs}"
        );
    }
    let frames = cam.extra["calibration"]["images_used"].as_array().unwrap();
    assert_eq!(frames[0], "frame_00");
}

#[test]
fn intrinsics_from_opencv_s_chessboard_sample_views_match_calibrate_camera() {
    // Real images: OpenCV's left01…left14.jpg, their corners found by OpenCV and written as
    // LPS's own point file (tools/calib_fixture.py), beside cv2.calibrateCamera's result.
    let points = data("opencv_left.json");
    let file: Value = serde_json::from_str(&std::fs::read_to_string(&points).unwrap()).unwrap();
    let reference: Value =
        serde_json::from_str(&std::fs::read_to_string(data("opencv_left_reference.json")).unwrap())
            .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let pattern = pattern_file(dir.path(), &file);
    let out = dir.path().join("left.json");
    let (ok, stdout, err) = lps(&intrinsics_args(&pattern, &points, &out));
    assert!(ok, "{err}");
    assert!(err.contains("13 frames"), "{err}");
    assert!(
        stdout.contains("from 13 images")
            && stdout.contains("target tilts from the optical axis: min ")
            && stdout.contains("left02.jpg: 1.0865 px  OUTLIER"),
        "{stdout}"
    );
    let cam = Camera::load(&out).unwrap();
    let report = &cam.extra["calibration"];
    let ours = f(&report["rms_px"]);
    let cv = &reference["opencv"];
    println!(
        "RMS: ours {ours:.5} px, OpenCV {:.5} px\n{stdout}",
        f(&cv["rms_px"])
    );
    assert!(
        ours <= f(&cv["rms_px"]) * 1.05 + 1e-6,
        "{ours} vs {}",
        cv["rms_px"]
    );
    let k = &cam.intrinsics;
    for (name, ours) in [("fx", k.fx), ("fy", k.fy), ("cx", k.cx), ("cy", k.cy)] {
        let (theirs, sd) = (f(&cv[name]), f(&report["std_dev"][name]));
        assert!(
            (ours - theirs).abs() < (3.0 * sd).min(2.0),
            "{name}: ours {ours} ± {sd}, OpenCV {theirs}"
        );
    }
}

/// A camera of the stereo fixture: its true intrinsics, placed at `pose` when given.
fn stereo_camera(g: &Value, name: &str, pose: Option<IsometryMatrix3<f64>>) -> Camera {
    let k = &g["stereo"]["intrinsics"];
    let d: Vec<f64> = k["distortion"].as_array().unwrap().iter().map(f).collect();
    let intrinsics = Intrinsics {
        fx: f(&k["fx"]),
        fy: f(&k["fy"]),
        cx: f(&k["cx"]),
        cy: f(&k["cy"]),
        distortion: Distortion {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        },
    };
    let cam = Camera::new(name.to_string(), 768, 576, intrinsics);
    match pose {
        Some(p) => cam.with_pose(p),
        None => cam,
    }
}

#[test]
fn a_camera_chained_from_two_opencv_point_files_agrees_with_stereo_calibrate() {
    let g = golden();
    let dir = tempfile::tempdir().unwrap();
    let pattern = pattern_file(dir.path(), &g);
    // c0 is the world's frame; c1 is placed from the placements both saw.
    let (c0, c1) = (dir.path().join("c0.json"), dir.path().join("c1.json"));
    stereo_camera(&g, "c0", Some(IsometryMatrix3::identity()))
        .save(&c0)
        .unwrap();
    stereo_camera(&g, "c1", None).save(&c1).unwrap();
    let pair = format!(
        "{}={}",
        s(&data("stereo_c1.json")),
        s(&data("stereo_c0.json"))
    );
    let (ok, _, err) = lps(&[
        "calibrate",
        "chain",
        "--camera",
        s(&c1),
        "--reference",
        s(&c0),
        "--pattern",
        s(&pattern),
        "--out",
        s(&c1),
        "--points",
        &pair,
    ]);
    assert!(ok, "{err}");
    // c1 has one placement c0 did not see: only the shared ones are pairs.
    assert!(err.contains("8 frames of"), "{err}");
    let placed = Camera::load(&c1).unwrap();
    let pose = placed.camera_from_world.unwrap();
    let st = &g["stereo"];
    let r: Vec<f64> = st["rotation"].as_array().unwrap().iter().map(f).collect();
    let t: Vec<f64> = st["translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    let theirs = IsometryMatrix3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(&r)),
    );
    let dt = (pose.translation.vector - theirs.translation.vector).norm();
    let dr = (pose.rotation.inverse() * theirs.rotation)
        .angle()
        .to_degrees();
    let ours = f(&placed.extra["calibration"]["extrinsics"]["rms_px"]);
    println!(
        "chain vs stereoCalibrate: Δt {:.3} mm, ΔR {dr:.4}°; RMS ours {ours:.5} px, OpenCV {:.5} px",
        dt * 1e3,
        f(&st["rms_px"])
    );
    assert!(dt < 1e-4 && dr < 1e-3, "Δt {dt} m, ΔR {dr}°");
    assert!(
        ours <= f(&st["rms_px"]) * 1.01,
        "{ours} vs {}",
        st["rms_px"]
    );
    // And both are near the truth the fixture was made from.
    let truth_t: Vec<f64> = st["true_translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    let err_t = (pose.translation.vector - Vector3::from_row_slice(&truth_t)).norm();
    assert!(err_t < 0.005, "{err_t} m from the truth");
}

#[test]
fn point_files_that_do_not_fit_the_pattern_are_refused_with_the_reason() {
    let g = golden();
    let dir = tempfile::tempdir().unwrap();
    // The dots of a 9 × 8 grid given with a pattern of another size (rows must stay odd, so not
    // simply 8 × 9): the error says the count and how OpenCV names the pattern's size.
    let mut swapped = g["pattern"].clone();
    swapped["rows"] = 7.into();
    swapped["cols"] = 9.into();
    let pattern = dir.path().join("swapped.json");
    std::fs::write(&pattern, swapped.to_string()).unwrap();
    let out = dir.path().join("x.json");
    let points = data("lab_opencv.json");
    let base = intrinsics_args(&pattern, &points, &out);
    let (ok, _, err) = lps(&[&base[..], &["--image-size", "768x576"]].concat());
    assert!(!ok, "{err}");
    assert!(
        err.contains("lab_opencv.json") && err.contains("holds 72 points") && err.contains("9 × 7"),
        "{err}"
    );
    assert!(!out.exists());
    // Both images and points: one or the other.
    let (ok, _, err) = lps(&[&base[..], &["a.png"]].concat());
    assert!(!ok && err.contains("cannot be used with"), "{err}");
}
