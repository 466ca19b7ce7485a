//! `lps camera check` on good and bad camera files, and `lps --help`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::lps;

const GOOD: &str = r#"{ "camera_name": "c1", "image_width": 768, "image_height": 576,
  "camera_matrix": {"rows": 3, "cols": 3, "data": [740, 0, 383.5, 0, 740, 287.5, 0, 0, 1]},
  "distortion_model": "plumb_bob",
  "distortion_coefficients": {"rows": 1, "cols": 5, "data": [-0.3, 0.1, 0, 0, 0]},
  "extrinsics": {"rotation": [1, 0, 0, 0, -1, 0, 0, 0, -1], "translation": [-1, 2, 3]} }"#;

#[test]
fn check_prints_focal_lengths_fov_and_optical_centre() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c1.json");
    std::fs::write(&p, GOOD).unwrap();
    let (ok, out, err) = lps(&["camera", "check", p.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("fx = 740.000 px"), "{out}");
    assert!(out.contains("horizontal"), "{out}");
    // centre = -Rᵀt = -(−1, −2, −3)·… : R = diag(1, −1, −1), t = (−1, 2, 3) → c = (1, 2, 3)
    assert!(out.contains("(1.0000, 2.0000, 3.0000) m"), "{out}");
}

#[test]
fn check_names_the_file_and_field_of_a_bad_camera() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.json");
    std::fs::write(&p, GOOD.replace("740, 0, 383.5", "-740, 0, 383.5")).unwrap();
    let (ok, _, err) = lps(&["camera", "check", p.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("bad.json") && err.contains("camera_matrix.data"),
        "{err}"
    );
    assert!(err.contains("fx must be positive"), "{err}");
}

/// Every subcommand of `lps`, as `lps --help` must list it.
const SUBCOMMANDS: [&str; 12] = [
    "camera",
    "status",
    "demo",
    "goto",
    "up",
    "fleet",
    "edge",
    "robot",
    "detect",
    "calibrate",
    "locate",
    "sim",
];

#[test]
fn help_lists_the_subcommands() {
    let (ok, out, err) = lps(&["--help"]);
    assert!(ok, "{err}");
    // clap lists each subcommand on its own line under "Commands:", indented, name first.
    let commands = out
        .split_once("Commands:")
        .map(|(_, rest)| rest)
        .unwrap_or_else(|| panic!("no Commands section: {out}"));
    let listed: Vec<&str> = commands
        .lines()
        .skip(1)
        .take_while(|l| l.starts_with(' '))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    for name in SUBCOMMANDS {
        assert!(
            listed.contains(&name),
            "`{name}` missing from: {listed:?}\n{out}"
        );
    }
}
