//! The camera file (docs/DESIGN.md) and ROS `camera_info` YAML: reading, writing, and refusing bad
//! files with an error that names the file and the field.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use schemas::camera::Camera;
use schemas::files::FileError;

const GOOD: &str = r#"{ "camera_name": "c1", "image_width": 768, "image_height": 576,
  "camera_matrix": {"rows": 3, "cols": 3, "data": [740, 0, 383.5, 0, 740, 287.5, 0, 0, 1]},
  "distortion_model": "plumb_bob",
  "distortion_coefficients": {"rows": 1, "cols": 5, "data": [-0.31, 0.12, 0.001, -0.002, 0.01]},
  "extrinsics": {"rotation": [0.36, 0.48, -0.8, -0.8, 0.6, 0.0, 0.48, 0.64, 0.6], "translation": [0.1, -0.2, 3.0]},
  "calibration": {"rms_px": 0.08} }"#;

const ROS_YAML: &str = "image_width: 768
image_height: 576
camera_name: c2
camera_matrix:
  rows: 3
  cols: 3
  data: [741.2, 0.0, 380.1, 0.0, 742.5, 290.3, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.33, 0.11, 0.0005, -0.0007, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [700.0, 0.0, 380.0, 0.0, 0.0, 700.0, 290.0, 0.0, 0.0, 0.0, 1.0, 0.0]
";

fn json(text: &str) -> Result<Camera, FileError> {
    Camera::from_json_str(Path::new("cams/c1.json"), text)
}

fn field_error(text: &str) -> (String, String) {
    let e = json(text).unwrap_err();
    (e.field().unwrap_or("").to_string(), e.to_string())
}

#[test]
fn reads_the_design_md_camera_file() {
    let c = json(GOOD).unwrap();
    assert_eq!((c.name.as_str(), c.width, c.height), ("c1", 768, 576));
    assert_eq!(c.intrinsics.fx, 740.0);
    assert_eq!(c.intrinsics.distortion.k1, -0.31);
    assert!(c.camera_from_world.is_some());
}

#[test]
fn save_and_load_round_trip_to_the_bit_and_keep_unknown_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let c = json(GOOD).unwrap();
    let p = dir.join("c1.json");
    c.save(&p).unwrap();
    let back = Camera::load(&p).unwrap();
    assert_eq!(back, c);
    assert_eq!(back.extra["calibration"]["rms_px"], 0.08);
}

#[test]
fn reads_a_ros_camera_info_yaml_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let p = dir.join("c2.yaml");
    std::fs::write(&p, ROS_YAML).unwrap();
    let c = Camera::load(&p).unwrap();
    assert_eq!(c.name, "c2");
    assert_eq!(c.intrinsics.fy, 742.5);
    assert_eq!(c.intrinsics.distortion.p2, -0.0007);
    assert!(
        c.camera_from_world.is_none(),
        "camera_info has no extrinsics"
    );
    assert!(c.extra.contains_key("projection_matrix"));
}

#[test]
fn refuses_a_missing_key_naming_it() {
    let text = GOOD.replace(r#""image_height": 576,"#, "");
    let (field, msg) = field_error(&text);
    assert_eq!(field, "image_height");
    assert!(
        msg.starts_with("cams/c1.json:") && msg.contains("missing"),
        "{msg}"
    );
}

#[test]
fn refuses_a_2x2_camera_matrix() {
    let text = GOOD.replace(
        r#"{"rows": 3, "cols": 3, "data": [740, 0, 383.5, 0, 740, 287.5, 0, 0, 1]}"#,
        r#"{"rows": 2, "cols": 2, "data": [740, 0, 0, 740]}"#,
    );
    let (field, msg) = field_error(&text);
    assert_eq!(field, "camera_matrix.rows");
    assert!(msg.contains("3×3"), "{msg}");
}

#[test]
fn refuses_a_non_positive_focal_length() {
    let (field, msg) = field_error(&GOOD.replace("0, 740, 287.5", "0, 0, 287.5"));
    assert_eq!(field, "camera_matrix.data");
    assert!(msg.contains("fy must be positive"), "{msg}");
}

#[test]
fn refuses_a_rotation_that_is_not_orthonormal() {
    let (field, msg) = field_error(&GOOD.replace("[0.36, 0.48, -0.8,", "[0.37, 0.48, -0.8,"));
    assert_eq!(field, "extrinsics.rotation");
    assert!(msg.contains("orthonormal"), "{msg}");
}

#[test]
fn refuses_a_reflection() {
    let (field, msg) = field_error(&GOOD.replace(
        "[0.36, 0.48, -0.8, -0.8, 0.6, 0.0, 0.48, 0.64, 0.6]",
        "[1, 0, 0, 0, 1, 0, 0, 0, -1]",
    ));
    assert_eq!(field, "extrinsics.rotation");
    assert!(msg.contains("determinant"), "{msg}");
}

#[test]
fn refuses_nan_in_a_yaml_file() {
    let text = ROS_YAML.replace("data: [-0.33,", "data: [.nan,");
    let e = Camera::from_yaml_str(Path::new("c2.yaml"), &text).unwrap_err();
    assert_eq!(e.field(), Some("distortion_coefficients.data"));
    assert!(e.to_string().contains("finite"), "{e}");
}

#[test]
fn refuses_a_string_where_a_number_belongs() {
    let (field, msg) =
        field_error(&GOOD.replace(r#""image_width": 768"#, r#""image_width": "768""#));
    assert_eq!(field, "image_width");
    assert!(msg.contains("whole number"), "{msg}");
}

#[test]
fn refuses_a_wrong_distortion_model_and_a_bad_coefficient_count() {
    let (field, _) = field_error(&GOOD.replace("plumb_bob", "equidistant"));
    assert_eq!(field, "distortion_model");
    let (field, msg) = field_error(&GOOD.replace(
        r#""data": [-0.31, 0.12, 0.001, -0.002, 0.01]"#,
        r#""data": [-0.31, 0.12]"#,
    ));
    assert_eq!(field, "distortion_coefficients.data", "{msg}");
}

#[test]
fn refuses_a_file_that_is_not_json_naming_it() {
    let e = json("{ not json").unwrap_err().to_string();
    assert!(e.contains("cams/c1.json") && e.contains("JSON"), "{e}");
}
