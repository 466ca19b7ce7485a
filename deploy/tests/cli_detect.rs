//! `lps detect` on rendered images: JSON and summary output, 8- and 16-bit PNG, PGM, the
//! paper's method, and bad images named while the others are still processed.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::PathBuf;

use common::{camera_768x576, lps, s};
use edge::sim::{RenderSettings, SimCamera, beacon_discs};
use nalgebra::{Point2, Point3, Vector3};
use schemas::beacon::{BeaconRegistry, t_design};
use schemas::camera::look_at;
use schemas::geometry::Pose2;
use serde_json::Value;

struct Fixture {
    _dir: tempfile::TempDir,
    beacons: PathBuf,
    camera: PathBuf,
    image: PathBuf,
    frame: image::GrayImage,
    /// Robot id and true image position of C.
    truth: Vec<(String, Point2<f64>)>,
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let pose = look_at(
        &Point3::new(0.0, 0.0, 2.5),
        &Point3::new(2.5, 0.0, 0.3),
        &Vector3::z(),
    )
    .unwrap();
    let cam = camera_768x576("c1", [-0.2, 0.08, 0.0, 0.0, 0.0]).with_pose(pose);
    let reg = BeaconRegistry {
        designs: vec![
            t_design("r1", 0.10, 0.06, 0.30),
            t_design("r2", 0.14, 0.06, 0.30),
            t_design("r3", 0.10, 0.09, 0.30),
        ],
    };
    let settings = RenderSettings {
        ambient: 20.0,
        read_noise_sigma: 2.0,
        ..RenderSettings::default()
    };
    let mut discs = Vec::new();
    let mut truth = Vec::new();
    for (id, x, y, yaw) in [
        ("r1", 2.5, 0.0, 0.3),
        ("r2", 3.2, 0.9, 2.0),
        ("r3", 2.0, -0.6, -1.2),
    ] {
        let p = Pose2 {
            x_m: x,
            y_m: y,
            yaw_rad: yaw,
        };
        let d = beacon_discs(reg.get(id).unwrap(), &p, 0.0, 0.0, 400.0);
        truth.push((id.to_string(), cam.project(&d[2].centre_world).unwrap()));
        discs.extend(d);
    }
    let frame = SimCamera::new(&cam, &settings)
        .unwrap()
        .render(&discs, 5)
        .unwrap();
    let beacons = dir.path().join("beacons.json");
    std::fs::write(&beacons, reg.to_json_string()).unwrap();
    let camera = dir.path().join("c1.json");
    cam.save(&camera).unwrap();
    let image = dir.path().join("frame.png");
    frame.save(&image).unwrap();
    Fixture {
        _dir: dir,
        beacons,
        camera,
        image,
        frame,
        truth,
    }
}

fn check_beacons(line: &Value, truth: &[(String, Point2<f64>)], tol: f64) {
    let beacons = line["beacons"].as_array().unwrap();
    assert_eq!(beacons.len(), 3, "{line}");
    for (id, c) in truth {
        let b = beacons
            .iter()
            .find(|b| b["robot"] == id.as_str())
            .unwrap_or_else(|| panic!("{id}: {line}"));
        let score = b["score"].as_f64().unwrap();
        assert!(score > 0.0 && score <= 1.0);
        for e in ["A", "B", "D"] {
            assert!(b["elements"][e]["sigma_px"].as_f64().unwrap() > 0.0);
        }
        let (u, v) = (
            b["elements"]["C"]["u"].as_f64().unwrap(),
            b["elements"]["C"]["v"].as_f64().unwrap(),
        );
        assert!(
            (u - c.x).abs() < tol && (v - c.y).abs() < tol,
            "{id}: C at ({u}, {v}), truth {c}"
        );
    }
}

/// `lps detect --json` of the fixture's image through its camera, with `extra` options: the
/// JSON lines printed.
fn detect_json(f: &Fixture, extra: &[&str]) -> Vec<Value> {
    let mut args = vec![
        "detect",
        "--beacons",
        s(&f.beacons),
        "--camera",
        s(&f.camera),
        "--json",
    ];
    args.extend_from_slice(extra);
    args.push(s(&f.image));
    let (ok, out, err) = lps(&args);
    assert!(ok, "{err}");
    out.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn json_names_every_robot_with_its_four_elements() {
    let f = fixture();
    let lines = detect_json(&f, &[]);
    assert_eq!(lines.len(), 1);
    let line = &lines[0];
    assert_eq!(line["image"], s(&f.image));
    check_beacons(line, &f.truth, 0.15);
    assert!(line["blobs"].is_array());
}

#[test]
fn sixteen_bit_png_and_pgm_give_the_same_beacons() {
    let f = fixture();
    let dir = f.image.parent().unwrap();
    // ×257 maps 0..255 onto 0..65535 exactly: the centroids agree to far below their σ (they
    // may differ by a few thousandths: the noise estimate, hence the threshold and the blob's
    // box, is interpolated at the grey-level grain of each depth).
    let wide = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(768, 576, |x, y| {
        image::Luma([f.frame.get_pixel(x, y).0[0] as u16 * 257])
    });
    let png16 = dir.join("frame16.png");
    wide.save(&png16).unwrap();
    let pgm = dir.join("frame.pgm");
    f.frame.save(&pgm).unwrap();
    let (ok, out, err) = lps(&[
        "detect",
        "--beacons",
        s(&f.beacons),
        "--camera",
        s(&f.camera),
        "--json",
        s(&f.image),
        s(&png16),
        s(&pgm),
    ]);
    assert!(ok, "{err}");
    let lines: Vec<Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    for l in &lines {
        check_beacons(l, &f.truth, 0.15);
    }
    assert_eq!(
        lines[0]["beacons"], lines[2]["beacons"],
        "PNG and PGM of one frame differ"
    );
    for (a, b) in lines[0]["beacons"]
        .as_array()
        .unwrap()
        .iter()
        .zip(lines[1]["beacons"].as_array().unwrap())
    {
        for e in ["A", "B", "C", "D"] {
            for k in ["u", "v"] {
                let (x, y) = (
                    a["elements"][e][k].as_f64().unwrap(),
                    b["elements"][e][k].as_f64().unwrap(),
                );
                assert!((x - y).abs() < 0.02, "{e}.{k}: 8-bit {x}, 16-bit {y}");
            }
        }
    }
}

#[test]
fn the_paper_method_and_the_summary() {
    let f = fixture();
    let (ok, out, err) = lps(&[
        "detect",
        "--beacons",
        s(&f.beacons),
        "--camera",
        s(&f.camera),
        "--method",
        "paper",
        "--json",
        s(&f.image),
    ]);
    assert!(ok, "{err}");
    check_beacons(&serde_json::from_str(out.trim()).unwrap(), &f.truth, 0.6);
    let (ok, out, err) = lps(&[
        "detect",
        "--beacons",
        s(&f.beacons),
        "--camera",
        s(&f.camera),
        s(&f.image),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("3 beacons"), "{out}");
    for id in ["r1", "r2", "r3"] {
        assert!(out.contains(id), "{out}");
    }
}

#[test]
fn bad_images_are_named_and_the_others_still_processed() {
    let f = fixture();
    let dir = f.image.parent().unwrap();
    let garbage = dir.join("garbage.png");
    std::fs::write(&garbage, b"not an image").unwrap();
    let small = dir.join("small.png");
    image::GrayImage::new(640, 480).save(&small).unwrap();
    let missing = dir.join("missing.png");
    let (ok, out, err) = lps(&[
        "detect",
        "--beacons",
        s(&f.beacons),
        "--camera",
        s(&f.camera),
        "--json",
        s(&garbage),
        s(&f.image),
        s(&small),
        s(&missing),
    ]);
    assert!(!ok, "exit code must say that something failed");
    assert_eq!(
        out.lines().count(),
        1,
        "the good image is still processed: {out}"
    );
    assert!(err.contains("garbage.png"), "{err}");
    assert!(
        err.contains("small.png") && err.contains("640×480") && err.contains("768×576"),
        "{err}"
    );
    assert!(err.contains("missing.png"), "{err}");
}

#[test]
fn a_bad_registry_is_named() {
    let f = fixture();
    let bad = f.image.parent().unwrap().join("bad.json");
    std::fs::write(&bad, r#"{"beacons": [{"robot": "r1"}]}"#).unwrap();
    let (ok, _, err) = lps(&["detect", "--beacons", s(&bad), s(&f.image)]);
    assert!(!ok);
    assert!(
        err.contains("bad.json") && err.contains("element_diameter"),
        "{err}"
    );
}

#[test]
fn the_sensor_gain_sets_the_centroid_uncertainty_and_a_bad_one_is_refused() {
    let f = fixture();
    let sigma_c = |gain: &str| {
        let lines = detect_json(&f, &["--shot-noise-gain", gain]);
        lines[0]["beacons"][0]["elements"]["C"]["sigma_px"]
            .as_f64()
            .unwrap()
    };
    // Shot noise on the discs' lit pixels makes their centroids less certain than uniform
    // noise does.
    let (uniform, shot) = (sigma_c("0"), sigma_c("1.0"));
    assert!(shot > uniform, "gain 1: {shot} px, gain 0: {uniform} px");
    let (ok, _, err) = lps(&[
        "detect",
        "--beacons",
        s(&f.beacons),
        "--shot-noise-gain=-1",
        s(&f.image),
    ]);
    assert!(!ok);
    assert!(err.contains("--shot-noise-gain"), "{err}");
}
