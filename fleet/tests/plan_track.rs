//! Closed-loop tracking (`fleet::plan::track`) on a kinematic differential drive simulated here:
//! the path follower's wheel speeds are held for each 50 ms control period (20 Hz, the live system's
//! default) and integrated exactly; the pose fed back is the true pose.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::PI;

use fleet::plan::track::{wheel_speeds, wheel_speeds_for_step};
use fleet::plan::{
    GridMap, Knots, Map, PathFollower, PathFollowerConfig, PlannerConfig, Region, RegionKind,
    SpeedLimits, TrackPhase, plan_path,
};
use nalgebra::{Point2, Vector3};

const WHEEL_BASE_M: f64 = 0.3;
const MAX_WHEEL_MPS: f64 = 0.5;
const MAX_ACCEL_MPS2: f64 = 0.5;
const DT_S: f64 = 0.05;

fn p(x: f64, y: f64) -> Point2<f64> {
    Point2::new(x, y)
}

fn grid() -> GridMap {
    let map = Map::new(vec![
        Region::rectangle(RegionKind::Free, p(0.0, 0.0), p(6.0, 4.0)),
        Region::rectangle(RegionKind::Obstacle, p(2.5, 1.5), p(3.5, 2.5)),
    ])
    .unwrap();
    GridMap::new(map, 0.025, 0.2).unwrap()
}

fn planner() -> PlannerConfig {
    PlannerConfig {
        knots: Knots::Uniform,
        limits: SpeedLimits {
            cruise_mps: 0.3,
            max_wheel_speed_mps: MAX_WHEEL_MPS,
            max_accel_mps2: 0.4,
            max_lateral_accel_mps2: 0.3,
            wheel_base_m: WHEEL_BASE_M,
        },
    }
}

/// Exact arc of a differential drive at constant wheel speeds for `dt` seconds.
fn drive(pose: &Vector3<f64>, vl: f64, vr: f64, dt: f64) -> Vector3<f64> {
    let v = 0.5 * (vl + vr);
    let w = (vr - vl) / WHEEL_BASE_M;
    let th1 = pose.z + w * dt;
    let (dx, dy) = if w.abs() < 1e-12 {
        (v * dt * pose.z.cos(), v * dt * pose.z.sin())
    } else {
        let r = v / w;
        (
            r * (th1.sin() - pose.z.sin()),
            -r * (th1.cos() - pose.z.cos()),
        )
    };
    Vector3::new(pose.x + dx, pose.y + dy, th1)
}

struct Run {
    final_pose: Vector3<f64>,
    max_off_after_settle_m: f64,
    steps: usize,
    phases: Vec<TrackPhase>,
}

/// Runs the path follower from `actual_start` on a path planned from `planned_start`.
fn run(
    planned_start: Vector3<f64>,
    actual_start: Vector3<f64>,
    goal: Point2<f64>,
    heading: Option<f64>,
) -> Run {
    let g = grid();
    let plan = plan_path(&g, &planned_start, 0.0, &[], &goal, heading, &planner()).unwrap();
    let mut follower = PathFollower::new(
        PathFollowerConfig::new(WHEEL_BASE_M, MAX_WHEEL_MPS, MAX_ACCEL_MPS2),
        plan.path.clone(),
        (0.0, 0.0),
    );
    let mut pose = actual_start;
    let mut last = (0.0, 0.0);
    let mut travelled = 0.0;
    let mut max_off: f64 = 0.0;
    let mut phases = Vec::new();
    for step in 0..4000 {
        let cmd = follower.step(&pose, DT_S);
        if phases.last() != Some(&cmd.phase) {
            phases.push(cmd.phase);
        }
        // Limits: wheel speed and acceleration over one period.
        assert!(
            cmd.v_left_mps.abs() <= MAX_WHEEL_MPS + 1e-12,
            "V_L {}",
            cmd.v_left_mps
        );
        assert!(
            cmd.v_right_mps.abs() <= MAX_WHEEL_MPS + 1e-12,
            "V_R {}",
            cmd.v_right_mps
        );
        if cmd.phase != TrackPhase::Arrived {
            assert!((cmd.v_left_mps - last.0).abs() <= MAX_ACCEL_MPS2 * DT_S + 1e-12);
            assert!((cmd.v_right_mps - last.1).abs() <= MAX_ACCEL_MPS2 * DT_S + 1e-12);
        }
        if cmd.phase == TrackPhase::Arrived {
            return Run {
                final_pose: pose,
                max_off_after_settle_m: max_off,
                steps: step,
                phases,
            };
        }
        last = (cmd.v_left_mps, cmd.v_right_mps);
        let next = drive(&pose, cmd.v_left_mps, cmd.v_right_mps, DT_S);
        travelled += (next.xy() - pose.xy()).norm();
        pose = next;
        if travelled > 1.0 {
            max_off = max_off.max(cmd.off_path_m);
        }
    }
    panic!("did not arrive; at {pose}, phases {phases:?}");
}

#[test]
fn closed_loop_tracking_converges_to_the_path_and_stops_on_the_goal() {
    let start = Vector3::new(1.0, 2.0, 0.0);
    let goal = p(5.0, 2.0);
    // The robot actually stands 5 cm to the side and 10° off the planned start.
    let actual = Vector3::new(1.0, 2.05, 10f64.to_radians());
    let r = run(start, actual, goal, Some(0.0));
    let err = (r.final_pose.xy() - goal.coords).norm();
    assert!(err < 0.003, "stopped {err} m from the goal");
    assert!(
        r.final_pose.z.abs() < 0.5f64.to_radians() + 1e-9,
        "final heading {}",
        r.final_pose.z
    );
    // After the first metre the initial offset has decayed.
    assert!(
        r.max_off_after_settle_m < 0.005,
        "{} m off the path",
        r.max_off_after_settle_m
    );
    assert!(r.steps > 100);
}

#[test]
fn turns_in_place_first_when_facing_away_from_the_path() {
    let start = Vector3::new(1.0, 1.0, PI);
    let r = run(start, start, p(5.0, 0.8), None);
    assert_eq!(r.phases[0], TrackPhase::TurnToPath, "{:?}", r.phases);
    assert!(r.phases.contains(&TrackPhase::Following));
    assert!((r.final_pose.xy() - p(5.0, 0.8).coords).norm() < 0.003);
}

#[test]
fn turns_to_the_final_heading_after_reaching_the_goal() {
    let start = Vector3::new(1.0, 1.0, 0.0);
    // The spline arrives with the heading; a pose error on arrival is taken out by a final turn.
    let r = run(
        start,
        Vector3::new(1.0, 1.0, 0.0),
        p(4.5, 3.2),
        Some(PI / 2.0),
    );
    assert!((r.final_pose.z - PI / 2.0).abs() < 0.5f64.to_radians() + 1e-9);
    assert_eq!(*r.phases.last().unwrap(), TrackPhase::Arrived);
}

#[test]
fn eq40_wheel_speeds_reproduce_the_eq39_step() {
    // Any step eq. 39 can make: eq. 40 must give back the wheel speeds that make it.
    for (vl, vr, th) in [
        (0.3, 0.3, 0.0),
        (0.2, 0.35, 1.0),
        (-0.1, 0.2, PI / 2.0),
        (0.4, 0.1, -2.9),
    ] {
        let t_m = 0.6; // the paper's period
        let from = Vector3::new(1.0, -2.0, th);
        let (dl, dr) = (vl * t_m, vr * t_m);
        let dd = 0.5 * (dl + dr);
        let dth = (dr - dl) / WHEEL_BASE_M;
        let mid = th + 0.5 * dth;
        let to = Vector3::new(from.x + dd * mid.cos(), from.y + dd * mid.sin(), th + dth);
        let (gl, gr) = wheel_speeds_for_step(&from, &to, t_m, WHEEL_BASE_M);
        assert!(
            (gl - vl).abs() < 1e-12 && (gr - vr).abs() < 1e-12,
            "({gl}, {gr}) vs ({vl}, {vr})"
        );
        let (ul, ur) = wheel_speeds(0.5 * (vl + vr), (vr - vl) / WHEEL_BASE_M, WHEEL_BASE_M);
        assert!((ul - vl).abs() < 1e-12 && (ur - vr).abs() < 1e-12);
    }
}

/// A follower at rest on the straight path (1, 0.8) → (5, 0.8) below the obstacle.
fn along_the_bottom() -> (
    GridMap,
    Point2<f64>,
    Vector3<f64>,
    PathFollowerConfig,
    PathFollower,
) {
    let g = grid();
    let goal = p(5.0, 0.8);
    let start = Vector3::new(1.0, 0.8, 0.0);
    let plan = plan_path(&g, &start, 0.0, &[], &goal, None, &planner()).unwrap();
    let cfg = PathFollowerConfig::new(WHEEL_BASE_M, MAX_WHEEL_MPS, MAX_ACCEL_MPS2);
    let follower = PathFollower::new(cfg, plan.path, (0.0, 0.0));
    (g, goal, start, cfg, follower)
}

#[test]
fn a_hold_point_stops_the_robot_there_within_its_braking_and_release_lets_it_arrive() {
    let (_, goal, start, _, mut follower) = along_the_bottom();
    follower.set_limit(Some(2.0));
    let mut pose = start;
    for _ in 0..600 {
        let cmd = follower.step(&pose, DT_S);
        pose = drive(&pose, cmd.v_left_mps, cmd.v_right_mps, DT_S);
    }
    // Stopped on the hold point (2 m along), not past it.
    let along = follower.progress_m();
    assert!((along - 2.0).abs() < 0.01, "held at {along} m");
    assert!(follower.last_wheels().0.abs() < 1e-3 && follower.last_wheels().1.abs() < 1e-3);
    follower.set_limit(None);
    for _ in 0..2000 {
        let cmd = follower.step(&pose, DT_S);
        if cmd.phase == TrackPhase::Arrived {
            assert!((pose.xy() - goal.coords).norm() < 0.005, "{pose}");
            return;
        }
        pose = drive(&pose, cmd.v_left_mps, cmd.v_right_mps, DT_S);
    }
    panic!("never arrived after the release: at {pose}");
}

#[test]
fn pushed_off_the_path_asks_for_a_new_plan_and_still_arrives() {
    let (g, goal, start, cfg, mut follower) = along_the_bottom();
    let mut pose = start;
    let mut wheels = (0.0, 0.0);
    for _ in 0..100 {
        let cmd = follower.step(&pose, DT_S);
        assert!(!cmd.needs_replan);
        wheels = (cmd.v_left_mps, cmd.v_right_mps);
        pose = drive(&pose, cmd.v_left_mps, cmd.v_right_mps, DT_S);
    }
    // Pushed 40 cm to the side.
    pose.y += 0.4;
    let cmd = follower.step(&pose, DT_S);
    assert!(cmd.needs_replan, "{} m off", cmd.off_path_m);
    let v = 0.5 * (wheels.0 + wheels.1);
    let replanned = plan_path(&g, &pose, v, &[], &goal, None, &planner()).unwrap();
    let mut follower = PathFollower::new(cfg, replanned.path, wheels);
    for _ in 0..4000 {
        let cmd = follower.step(&pose, DT_S);
        if cmd.phase == TrackPhase::Arrived {
            assert!((pose.xy() - goal.coords).norm() < 0.003);
            return;
        }
        pose = drive(&pose, cmd.v_left_mps, cmd.v_right_mps, DT_S);
    }
    panic!("did not arrive after the push; at {pose}");
}

#[test]
fn tracking_on_a_noisy_pose_estimate_still_stops_within_a_few_mm() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    // The estimate the fleet's EKF gives with two cameras: about 1 mm and 2 mrad.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let pos = Normal::new(0.0, 0.001).unwrap();
    let yaw = Normal::new(0.0, 0.002).unwrap();
    let g = grid();
    let goal = p(5.0, 3.0);
    let start = Vector3::new(1.0, 1.0, 0.0);
    let plan = plan_path(&g, &start, 0.0, &[], &goal, None, &planner()).unwrap();
    let cfg = PathFollowerConfig::new(WHEEL_BASE_M, MAX_WHEEL_MPS, MAX_ACCEL_MPS2);
    let mut follower = PathFollower::new(cfg, plan.path.clone(), (0.0, 0.0));
    let mut truth = start;
    let mut worst_off: f64 = 0.0;
    for _ in 0..4000 {
        let est = truth
            + Vector3::new(
                pos.sample(&mut rng),
                pos.sample(&mut rng),
                yaw.sample(&mut rng),
            );
        let cmd = follower.step(&est, DT_S);
        if cmd.phase == TrackPhase::Arrived {
            let err = (truth.xy() - goal.coords).norm();
            assert!(err < 0.005, "stopped {err} m from the goal");
            assert!(worst_off < 0.006, "{worst_off} m off the path");
            return;
        }
        truth = drive(&truth, cmd.v_left_mps, cmd.v_right_mps, DT_S);
        let true_off = plan
            .path
            .nearest(&Point2::from(truth.xy()), 0, plan.path.samples.len())
            .unwrap()
            .2;
        worst_off = worst_off.max(true_off);
    }
    panic!("did not arrive; at {truth}");
}
