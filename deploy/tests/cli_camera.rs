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

/// Flats rendered by the simulator with a known sensor: `lps camera noise` measures it back.
#[test]
fn noise_measures_the_gain_and_read_noise_of_rendered_flats() {
    use edge::sim::{RenderSettings, render_frame};
    let dir = tempfile::tempdir().unwrap();
    let camera =
        common::camera_768x576("flat", [0.0; 5]).with_pose(nalgebra::IsometryMatrix3::identity());
    let (gain, read) = (0.4, 2.0);
    let mut images = vec![];
    for (k, ambient) in [15.0, 40.0, 80.0, 130.0, 190.0].into_iter().enumerate() {
        let settings = RenderSettings {
            ambient,
            read_noise_sigma: read,
            shot_noise_gain: gain,
            ..RenderSettings::default()
        };
        for frame in 0..2u64 {
            let path = dir.path().join(format!("flat{k}_{frame}.png"));
            render_frame(&camera, &[], &settings, 1000 + 2 * k as u64 + frame)
                .unwrap()
                .save(&path)
                .unwrap();
            images.push(path.to_str().unwrap().to_string());
        }
    }
    let mut args = vec!["camera", "noise", "--json"];
    args.extend(images.iter().map(String::as_str));
    let (ok, out, err) = lps(&args);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (g, r) = (
        v["shot_noise_gain"].as_f64().unwrap(),
        v["read_noise"].as_f64().unwrap(),
    );
    println!("gain {g:.4} (true {gain}), read noise {r:.3} (true {read})\n{err}");
    assert!(
        (g / gain - 1.0).abs() < 0.03,
        "gain {g} against {gain}\n{err}"
    );
    assert!(
        (r / read - 1.0).abs() < 0.05,
        "read noise {r} against {read}\n{err}"
    );
    assert_eq!(v["pairs_used"], 5);

    // An odd count, and one exposure only, are refused with the reason.
    let (ok, _, err) = lps(&["camera", "noise", &images[0], &images[1], &images[2]]);
    assert!(!ok && err.contains("flats come in pairs"), "{err}");
    let (ok, _, err) = lps(&["camera", "noise", &images[0], &images[1]]);
    assert!(!ok && err.contains("3 or more exposures"), "{err}");
}
