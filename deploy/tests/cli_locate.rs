//! `lps locate` on rendered frames of the paper's room, and its refusals.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};

use common::{camera_768x576, lps};
use edge::sim::render::BEACON_RADIANCE;
use edge::sim::{RenderSettings, beacon_discs, render_frame};
use nalgebra::{Point3, Vector3};
use schemas::beacon::{BeaconRegistry, t_design};
use schemas::camera::{Camera, look_at};
use schemas::geometry::Pose2;
use serde_json::Value;

/// Cameras C1 and C2 of the paper's §6, aimed at the middle of the room.
fn camera(name: &str, centre: [f64; 3]) -> Camera {
    let pose = look_at(
        &Point3::new(centre[0], centre[1], centre[2]),
        &Point3::new(1.4, -0.8, 0.0),
        &Vector3::z(),
    )
    .unwrap();
    camera_768x576(name, [-0.2, 0.05, 0.0, 0.0, 0.0]).with_pose(pose)
}

struct Scene {
    _dir: tempfile::TempDir,
    beacons: PathBuf,
    views: Vec<(PathBuf, PathBuf)>,
}

const TRUTH: Pose2 = Pose2 {
    x_m: 1.2,
    y_m: -0.7,
    yaw_rad: 0.6,
};

/// Two robots in view of c1 and c2, rendered with the simulator's default noise.
fn scene() -> Scene {
    let dir = tempfile::tempdir().unwrap();
    let registry = BeaconRegistry {
        designs: vec![
            t_design("r1", 0.12, 0.07, 0.30),
            t_design("r2", 0.16, 0.09, 0.30),
        ],
    };
    let beacons = dir.path().join("beacons.json");
    std::fs::write(&beacons, registry.to_json_string()).unwrap();
    let other = Pose2 {
        x_m: 2.4,
        y_m: -1.5,
        yaw_rad: -2.0,
    };
    let mut discs = beacon_discs(&registry.designs[0], &TRUTH, 0.0, 0.0, BEACON_RADIANCE).to_vec();
    discs.extend(beacon_discs(
        &registry.designs[1],
        &other,
        0.0,
        0.0,
        BEACON_RADIANCE,
    ));
    let mut views = Vec::new();
    for (i, (name, c)) in [("c1", [-1.8, 1.8, 2.6]), ("c2", [1.1, -4.4, 2.6])]
        .into_iter()
        .enumerate()
    {
        let cam = camera(name, c);
        let cam_path = dir.path().join(format!("{name}.json"));
        cam.save(&cam_path).unwrap();
        let img = render_frame(&cam, &discs, &RenderSettings::default(), 100 + i as u64).unwrap();
        let img_path = dir.path().join(format!("{name}.png"));
        img.save(&img_path).unwrap();
        views.push((cam_path, img_path));
    }
    Scene {
        _dir: dir,
        beacons,
        views,
    }
}

fn view_arg(cam: &Path, img: &Path) -> String {
    format!("{}={}", cam.display(), img.display())
}

fn run_locate(s: &Scene, views: &[(PathBuf, PathBuf)], method: &str) -> (bool, Value, String) {
    let mut args = vec![
        "locate".to_string(),
        "--beacons".into(),
        s.beacons.display().to_string(),
        "--method".into(),
        method.into(),
        "--json".into(),
    ];
    for (c, i) in views {
        args.push("--view".into());
        args.push(view_arg(c, i));
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, out, err) = lps(&refs);
    let json = serde_json::from_str(&out).unwrap_or(Value::Null);
    (ok, json, err)
}

fn robot<'a>(doc: &'a Value, id: &str) -> &'a Value {
    doc["robots"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["robot"] == id)
        .unwrap_or_else(|| panic!("no {id} in {doc}"))
}

#[test]
fn locates_both_robots_from_two_rendered_frames() {
    let s = scene();
    for method in ["default", "paper"] {
        let (ok, doc, err) = run_locate(&s, &s.views, method);
        assert!(ok, "{method}: {err}");
        println!("{method}: {doc}");
        let r1 = robot(&doc, "r1");
        let p: Vec<f64> = r1["position_m"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let err_m = ((p[0] - TRUTH.x_m).powi(2) + (p[1] - TRUTH.y_m).powi(2)).sqrt();
        assert!(err_m < 2e-3, "{method}: r1 at {p:?}, {err_m} m off");
        assert!((p[2] - 0.30).abs() < 5e-3, "{method}: z {}", p[2]);
        let yaw = r1["yaw_rad"].as_f64().unwrap();
        assert!(
            (yaw - TRUTH.yaw_rad).abs() < 0.2f64.to_radians(),
            "{method}: yaw {yaw}"
        );
        assert_eq!(r1["method"], "triangulation");
        assert_eq!(r1["cameras"], serde_json::json!(["c1", "c2"]));
        let cov = r1["covariance"].as_array().unwrap();
        assert_eq!(cov.len(), 3);
        assert!(cov[0][0].as_f64().unwrap() > 0.0 && cov[2][2].as_f64().unwrap() > 0.0);
        robot(&doc, "r2");
    }
}

#[test]
fn one_camera_gives_the_plane_solution() {
    let s = scene();
    let (ok, doc, err) = run_locate(&s, &s.views[..1], "default");
    assert!(ok, "{err}");
    let r1 = robot(&doc, "r1");
    assert_eq!(r1["method"], "plane");
    assert_eq!(r1["position_m"][2].as_f64().unwrap(), 0.30);
    let x = r1["position_m"][0].as_f64().unwrap();
    let y = r1["position_m"][1].as_f64().unwrap();
    assert!(((x - TRUTH.x_m).powi(2) + (y - TRUTH.y_m).powi(2)).sqrt() < 3e-3);
}

#[test]
fn refuses_a_camera_without_extrinsics() {
    let s = scene();
    let mut cam = Camera::load(&s.views[0].0).unwrap();
    cam.camera_from_world = None;
    let bare = s.views[0].0.with_file_name("bare.json");
    cam.save(&bare).unwrap();
    let (ok, _, err) = run_locate(&s, &[(bare, s.views[0].1.clone())], "default");
    assert!(!ok);
    assert!(
        err.contains("bare.json") && err.contains("no extrinsics"),
        "{err}"
    );
}

#[test]
fn refuses_an_image_of_another_size_than_its_camera() {
    let s = scene();
    let small = s.views[0].1.with_file_name("small.png");
    image::GrayImage::new(640, 480).save(&small).unwrap();
    let (ok, _, err) = run_locate(&s, &[(s.views[0].0.clone(), small)], "default");
    assert!(!ok);
    assert!(
        err.contains("small.png") && err.contains("640×480") && err.contains("768×576"),
        "{err}"
    );
}

#[test]
fn refuses_a_view_that_is_not_camera_equals_image() {
    let s = scene();
    let (ok, _, err) = lps(&[
        "locate",
        "--beacons",
        s.beacons.to_str().unwrap(),
        "--view",
        s.views[0].0.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(err.contains("CAM.json=IMAGE"), "{err}");
}

#[test]
fn locates_the_robot_in_frames_from_lps_sim_render() {
    use schemas::scenario::Scenario;
    let scenario_path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper-test2.toml");
    let scenario = Scenario::load(Path::new(scenario_path)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let beacons = dir.path().join("beacons.json");
    std::fs::write(&beacons, scenario.beacon_registry().to_json_string()).unwrap();
    let (x, y, yaw_deg): (f64, f64, f64) = (0.4, -1.1, -60.0);
    let mut views = Vec::new();
    for name in ["C1", "C2"] {
        let cam_path = dir.path().join(format!("{name}.json"));
        scenario.camera(name).unwrap().save(&cam_path).unwrap();
        let img_path = dir.path().join(format!("{name}.png"));
        let (ok, _, err) = lps(&[
            "sim",
            "render",
            "--scenario",
            scenario_path,
            "--camera",
            name,
            "--pose",
            &format!("r1={x},{y},{yaw_deg}"),
            "--out",
            img_path.to_str().unwrap(),
        ]);
        assert!(ok, "lps sim render {name}: {err}");
        views.push(view_arg(&cam_path, &img_path));
    }
    let (ok, out, err) = lps(&[
        "locate",
        "--beacons",
        beacons.to_str().unwrap(),
        "--view",
        &views[0],
        "--view",
        &views[1],
        "--json",
    ]);
    assert!(ok, "{err}");
    let doc: Value = serde_json::from_str(&out).unwrap();
    let r1 = robot(&doc, "r1");
    let p = &r1["position_m"];
    let (px, py) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
    let err_m = ((px - x).powi(2) + (py - y).powi(2)).sqrt();
    assert!(err_m < 1e-3, "r1 at ({px}, {py}), {err_m} m off");
    let yaw = r1["yaw_rad"].as_f64().unwrap();
    assert!(
        (yaw - yaw_deg.to_radians()).abs() < 0.5f64.to_radians(),
        "yaw {yaw}"
    );
    assert_eq!(r1["cameras"], serde_json::json!(["C1", "C2"]));
    assert_eq!(r1["method"], "triangulation");
}
