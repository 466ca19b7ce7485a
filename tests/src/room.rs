//! The room of the paper's building (scenario `paper-test2`, `demo`) as a localization
//! benchmark for camera calibrations: test poses over the room where both C1 and C2 see the
//! whole T (a 0.2 m grid thinned to Fig. 5a's 30), robot r1's T rendered there by the true
//! cameras (the scenario's sensor, without its bright spots) and detected, then the fused
//! position (default method) through any camera models against the truth.
//!
//! Units: metres, radians; world frame of docs/DESIGN.md.

use edge::detect::{DetectConfig, FrameView, detect_beacons};
use edge::sim::{RenderSettings, SimCamera, beacon_discs, render_settings};
use fleet::localize::{BeaconView, Centroid, Method, locate};
use nalgebra::{Point2, Point3};
use schemas::camera::Camera;
use schemas::geometry::{Pose2, point_in_polygon};
use schemas::scenario::{Scenario, camera_sees};

/// Test poses, as Fig. 5a's 30.
pub const POSES: usize = 30;
/// The robot whose T is placed at the test poses.
pub const ROBOT: &str = "r1";

/// The scenario's sensor without its bright spots.
pub fn settings(s: &Scenario) -> RenderSettings {
    RenderSettings {
        spots: vec![],
        ..render_settings(s)
    }
}

/// `n` poses over the room, evenly picked among a 0.2 m grid's points where C1 and C2 (the
/// scenario's first two cameras) both see every disc of r1's T, 10 px inside the image.
pub fn test_poses(scenario: &Scenario, n: usize) -> Vec<Pose2> {
    let truth = &scenario.cameras;
    let design = &scenario.robot(ROBOT).expect("robot r1").beacon;
    let room = scenario
        .map
        .free_space
        .iter()
        .find(|r| r.name == "room")
        .expect("a room");
    let mut candidates = Vec::new();
    for j in 0..=32 {
        for i in 0..=34 {
            let xy = Point2::new(-1.9 + 0.2 * i as f64, -4.5 + 0.2 * j as f64);
            if !point_in_polygon(&xy, &room.polygon) {
                continue;
            }
            let pose = Pose2 {
                x_m: xy.x,
                y_m: xy.y,
                yaw_rad: (candidates.len() as f64 * 0.7) % 6.0 - 3.0,
            };
            let discs = beacon_discs(design, &pose, 0.0, 0.0, 1.0);
            let both = (0..2).all(|k| {
                discs.iter().all(|d| {
                    camera_sees(
                        &truth[k],
                        &scenario.map,
                        &d.centre_world,
                        scenario.sim.max_range_m,
                        10.0,
                    )
                })
            });
            if both {
                candidates.push(pose);
            }
        }
    }
    assert!(
        candidates.len() >= n,
        "only {} poses seen by C1 and C2",
        candidates.len()
    );
    (0..n)
        .map(|i| candidates[i * candidates.len() / n])
        .collect()
}

/// r1's T at each pose as C1 and C2 detect it in their rendered frames (the true cameras),
/// `None` where one of them does not find it.
pub fn detect_at(scenario: &Scenario, poses: &[Pose2]) -> Vec<Option<[[Centroid; 4]; 2]>> {
    let truth = &scenario.cameras;
    let design = &scenario.robot(ROBOT).expect("robot r1").beacon;
    let registry = scenario.beacon_registry();
    let config = DetectConfig::default();
    let sims: Vec<SimCamera> = truth[..2]
        .iter()
        .map(|c| SimCamera::new(c, &settings(scenario)).unwrap())
        .collect();
    poses
        .iter()
        .enumerate()
        .map(|(n, pose)| {
            let discs = beacon_discs(design, pose, 0.0, 0.0, scenario.sensor.beacon_radiance);
            let mut elements = Vec::new();
            for k in 0..2 {
                let img = sims[k].render(&discs, 1000 * k as u64 + n as u64).unwrap();
                let found = detect_beacons(
                    &FrameView::from(&img),
                    &registry,
                    Some(&truth[k]),
                    &[],
                    &config,
                )
                .unwrap();
                if let Some(b) = found
                    .beacons
                    .iter()
                    .find(|b| b.robot.as_deref() == Some(ROBOT))
                {
                    elements.push(b.elements.map(|e| Centroid {
                        pixel: e.centroid,
                        cov_px2: e.cov,
                    }));
                }
            }
            elements.try_into().ok()
        })
        .collect()
}

/// The fused position of r1 at each pose through the camera models `cams` (C1, C2), `None`
/// where the T was not found by both or localization refused the views.
pub fn positions(
    scenario: &Scenario,
    cams: &[Camera],
    found: &[Option<[[Centroid; 4]; 2]>],
) -> Vec<Option<Point3<f64>>> {
    let design = &scenario.robot(ROBOT).expect("robot r1").beacon;
    found
        .iter()
        .map(|f| {
            let elements = f.as_ref()?;
            let views: Vec<BeaconView> = cams
                .iter()
                .zip(elements)
                .map(|(camera, e)| BeaconView {
                    camera,
                    elements: *e,
                })
                .collect();
            locate(design, &views, Method::Default)
                .ok()
                .map(|p| p.position_m)
        })
        .collect()
}

/// Disc C's true position at a pose.
pub fn truth_at(scenario: &Scenario, pose: &Pose2) -> Point3<f64> {
    let design = &scenario.robot(ROBOT).expect("robot r1").beacon;
    Point3::new(pose.x_m, pose.y_m, design.height_m())
}

/// Mean and maximum.
pub fn mean_max(v: &[f64]) -> (f64, f64) {
    (
        v.iter().sum::<f64>() / v.len() as f64,
        v.iter().copied().fold(0.0, f64::max),
    )
}
