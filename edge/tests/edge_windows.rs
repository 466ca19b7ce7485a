//! The edge's windows of interest over frames without the robot (paper §3.1): a window grows on
//! a miss only where the frame should hold the beacon.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use edge::agent::EdgeCore;
use edge::config::detect_config;
use edge::detect::{FrameView, PosePrediction, predicted_in_frame, window_of_interest};
use edge::sim::SimWorld;
use nalgebra::Matrix3;
use schemas::beacon::BeaconRegistry;
use schemas::camera::Camera;
use schemas::geometry::Pose2;
use schemas::messages::{PixelWindow, PoseCov, PoseEstimate, Prediction};
use schemas::scenario::Scenario;

fn demo() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/demo.toml");
    Scenario::load(&path).unwrap()
}

/// The prediction of `robot` at (x, y), yaw 0, σ 0.1 m and 0.05 rad, for capture `stamp_ns`.
fn prediction(robot: &str, x: f64, y: f64, stamp_ns: u64) -> Prediction {
    Prediction {
        robot: robot.into(),
        estimate: PoseEstimate {
            stamp_ns,
            pose: Pose2 {
                x_m: x,
                y_m: y,
                yaw_rad: 0.0,
            },
            cov: PoseCov::from_matrix(&Matrix3::from_diagonal(&[0.01, 0.01, 0.0025].into())),
        },
    }
}

fn area(w: &PixelWindow) -> u64 {
    u64::from(w.u_max_px - w.u_min_px) * u64::from(w.v_max_px - w.v_min_px)
}

/// The windows of `robot` predicted at (x, y) over `frames` dark frames (none holds a robot),
/// the first of them a whole-frame scan.
fn windows_over_dark_frames(
    camera: &Camera,
    s: &Scenario,
    x: f64,
    y: f64,
    frames: u64,
) -> Vec<u64> {
    let registry = BeaconRegistry {
        designs: s.robots.iter().map(|r| r.beacon.clone()).collect(),
    };
    let mut core =
        EdgeCore::new(camera.clone(), registry, detect_config(s)).with_full_scan_every(1000);
    let dark = vec![12u8; (camera.width * camera.height) as usize];
    let frame = FrameView::new(camera.width, camera.height, &dark).unwrap();
    let mut areas = Vec::new();
    for k in 0..frames {
        let stamp = 1_000_000_000 + k * 40_000_000;
        core.on_prediction(prediction("r1", x, y, stamp));
        if let Some(ws) = core.windows_for(stamp) {
            areas.push(ws.iter().map(area).sum());
        }
        core.process(&frame, k + 1, stamp).unwrap();
    }
    areas
}

#[test]
fn a_robot_predicted_just_outside_the_frame_does_not_grow_its_window() {
    let s = demo();
    let world = SimWorld::new(&s).unwrap();
    let camera = world.cameras()[1].camera().clone();
    let design = &s.robot("r1").unwrap().beacon;
    let pred = |x: f64, y: f64| PosePrediction {
        x_m: x,
        y_m: y,
        yaw_rad: 0.0,
        cov: Matrix3::from_diagonal(&[0.01, 0.01, 0.0025].into()),
    };
    // Eastwards from the middle of C2's view until the beacon leaves the frame: the first
    // place whose window still overlaps the frame by the prediction's σ.
    let (y, mut x) = (-1.5, 1.4);
    while predicted_in_frame(&camera, design, &pred(x, y)) {
        x += 0.01;
    }
    assert!(
        window_of_interest(&camera, design, &pred(x, y), 3.0, 0)
            .unwrap()
            .is_some(),
        "the window at x = {x} misses the frame"
    );
    let areas = windows_over_dark_frames(&camera, &s, x, y, 20);
    assert_eq!(areas.len(), 19, "{areas:?}");
    assert!(
        areas.iter().all(|&a| a == areas[0]),
        "the window grew: {areas:?}"
    );
    assert!(
        areas[0]
            < area(&PixelWindow {
                u_min_px: 0,
                v_min_px: 0,
                u_max_px: camera.width,
                v_max_px: camera.height,
            }) / 10
    );

    // Predicted in the middle of the view and not there: each miss doubles the window, up to
    // the whole frame.
    let inside = windows_over_dark_frames(&camera, &s, 1.4, y, 20);
    assert!(inside.windows(2).take(3).all(|w| w[1] > w[0]), "{inside:?}");
    assert_eq!(
        *inside.last().unwrap(),
        u64::from(camera.width) * u64::from(camera.height),
        "{inside:?}"
    );
}
