//! A robot's mission end to end (`fleet::plan::Guidance`) on kinematic differential drives
//! simulated here at 20 Hz: reached, refused, re-planned, a fleet route that only steps aside.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use fleet::plan::guide::DEFAULT_MAX_REPLANS;
use fleet::plan::{
    GridMap, Guidance, GuidanceConfig, Knots, Map, PathFollowerConfig, PlannerConfig, Region,
    RegionKind, SpeedLimits,
};
use nalgebra::{Point2, Vector3};
use schemas::messages::{Mission, MissionStatus};

const B: f64 = 0.3;
const DT_S: f64 = 0.05;

fn p(x: f64, y: f64) -> Point2<f64> {
    Point2::new(x, y)
}

fn room() -> Arc<GridMap> {
    let map = Map::new(vec![Region::rectangle(
        RegionKind::Free,
        p(0.0, 0.0),
        p(6.0, 4.0),
    )])
    .unwrap();
    Arc::new(GridMap::new(map, 0.025, 0.2).unwrap())
}

fn config() -> GuidanceConfig {
    GuidanceConfig {
        planner: PlannerConfig {
            knots: Knots::Uniform,
            limits: SpeedLimits {
                cruise_mps: 0.3,
                max_wheel_speed_mps: 0.5,
                max_accel_mps2: 0.4,
                max_lateral_accel_mps2: 0.3,
                wheel_base_m: B,
            },
        },
        follower: PathFollowerConfig::new(B, 0.5, 0.5),
        max_replans: DEFAULT_MAX_REPLANS,
    }
}

fn drive(pose: &Vector3<f64>, vl: f64, vr: f64, dt: f64) -> Vector3<f64> {
    // Exact enough at 1 ms sub-steps.
    let mut q = *pose;
    for _ in 0..50 {
        let h = dt / 50.0;
        let v = 0.5 * (vl + vr);
        let w = (vr - vl) / B;
        let mid = q.z + 0.5 * w * h;
        q = Vector3::new(
            q.x + v * h * mid.cos(),
            q.y + v * h * mid.sin(),
            q.z + w * h,
        );
    }
    q
}

#[test]
fn mission_is_reached_and_progress_counts_down() {
    let mut g = Guidance::new(room(), config());
    let mut pose = Vector3::new(1.0, 1.0, 0.0);
    let mut mission = Mission::to([5.0, 3.0]);
    mission.id = Some("m1".to_string());
    mission.via = vec![[3.0, 1.0]];
    mission.heading_rad = Some(FRAC_PI_2);
    g.start(mission, &pose, (0.0, 0.0)).unwrap();
    assert_eq!(g.progress().status, MissionStatus::Active);
    let mut last_remaining = f64::INFINITY;
    let mut passed_via = false;
    for _ in 0..3000 {
        let out = g.tick(&pose, DT_S, None);
        if (pose.xy() - p(3.0, 1.0).coords).norm() < 0.01 {
            passed_via = true;
        }
        if out.progress.status == MissionStatus::Reached {
            assert_eq!(out.progress.id.as_deref(), Some("m1"));
            assert_eq!(out.progress.remaining_m, Some(0.0));
            assert!((pose.xy() - p(5.0, 3.0).coords).norm() < 0.003);
            assert!(passed_via, "never came within 1 cm of the via point");
            assert_eq!((out.v_left_mps, out.v_right_mps), (0.0, 0.0));
            return;
        }
        assert_eq!(out.progress.status, MissionStatus::Active);
        let remaining = out.progress.remaining_m.unwrap();
        assert!(remaining <= last_remaining + 1e-9);
        last_remaining = remaining;
        pose = drive(&pose, out.v_left_mps, out.v_right_mps, DT_S);
    }
    panic!("not reached; at {pose}");
}

#[test]
fn refused_mission_reports_the_reason() {
    let mut g = Guidance::new(room(), config());
    let err = g
        .start(
            Mission::to([7.0, 1.0]),
            &Vector3::new(1.0, 1.0, 0.0),
            (0.0, 0.0),
        )
        .unwrap_err();
    let progress = g.progress();
    assert_eq!(progress.status, MissionStatus::Refused);
    assert_eq!(progress.reason.as_deref(), Some(err.to_string().as_str()));
    assert!(err.to_string().contains("off the map"));
    let out = g.tick(&Vector3::new(1.0, 1.0, 0.0), DT_S, None);
    assert_eq!((out.v_left_mps, out.v_right_mps), (0.0, 0.0));
}

#[test]
fn pushed_robot_replans_and_still_arrives() {
    let mut g = Guidance::new(room(), config());
    let mut pose = Vector3::new(1.0, 1.0, 0.0);
    g.start(Mission::to([5.0, 1.0]), &pose, (0.0, 0.0)).unwrap();
    for k in 0..3000 {
        if k == 100 {
            pose.y += 0.5;
            pose.z += 0.5;
        }
        let out = g.tick(&pose, DT_S, None);
        if out.progress.status == MissionStatus::Reached {
            assert!((pose.xy() - p(5.0, 1.0).coords).norm() < 0.003);
            assert_eq!(g.replans(), 1);
            return;
        }
        assert_eq!(
            out.progress.status,
            MissionStatus::Active,
            "{:?}",
            out.progress
        );
        pose = drive(&pose, out.v_left_mps, out.v_right_mps, DT_S);
    }
    panic!("not reached; at {pose}");
}

#[test]
fn a_route_that_only_steps_aside_keeps_the_via_points_for_the_next_route() {
    let mut g = Guidance::new(room(), config());
    let pose = Vector3::new(1.0, 1.0, 0.0);
    let mut mission = Mission::to([5.0, 3.0]);
    mission.via = vec![[3.0, 1.0]];
    g.assign(mission, (0.0, 0.0));
    assert_eq!(g.targets_left(), vec![p(3.0, 1.0), p(5.0, 3.0)]);
    // Out of the way to (1.4, 1.4): no via point on that route.
    g.follow(
        &[p(1.0, 1.0), p(1.2, 1.2), p(1.4, 1.4)],
        &pose,
        (0.0, 0.0),
        Some("waiting for a way past r2"),
    )
    .unwrap();
    let progress = g.progress();
    assert_eq!(progress.status, MissionStatus::Waiting);
    assert!(progress.reason.unwrap().contains("making way"));
    assert_eq!(g.targets_left(), vec![p(3.0, 1.0), p(5.0, 3.0)]);
    // A route through the via point: passing it leaves only the goal.
    let route = [
        p(1.0, 1.0),
        p(2.0, 1.0),
        p(3.0, 1.0),
        p(4.0, 2.0),
        p(5.0, 3.0),
    ];
    g.follow(&route, &pose, (0.0, 0.0), None).unwrap();
    let mut pose = pose;
    for _ in 0..4000 {
        let out = g.tick(&pose, DT_S, None);
        if pose.x > 3.2 {
            assert_eq!(g.targets_left(), vec![p(5.0, 3.0)]);
            return;
        }
        pose = drive(&pose, out.v_left_mps, out.v_right_mps, DT_S);
    }
    panic!("never passed the via point: at {pose}");
}
