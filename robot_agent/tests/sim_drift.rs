//! The simulated robot drifts from its truth as its odometry error model says: wheel radius
//! and wheel base errors give the predicted systematic drift, slip the predicted random one.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use robot_agent::sim::{SimRobot, SimRobotError};
use schemas::beacon::t_design;
use schemas::geometry::Pose2;
use schemas::scenario::{OdometryErrorModel, RobotSpec};

const S: u64 = 1_000_000_000;
const RATE_HZ: f64 = 400.0;

fn spec(model: OdometryErrorModel) -> RobotSpec {
    RobotSpec {
        id: "r1".into(),
        beacon: t_design("r1", 0.10, 0.06, 0.30),
        start: Pose2 {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: 0.0,
        },
        wheel_base_m: 0.38,
        wheel_radius_m: 0.0825,
        max_speed_mps: 0.5,
        max_accel_mps2: 0.5,
        odometry: model,
    }
}

/// Dead reckoning from odometry increments with the nominal model (what the fleet does).
fn dead_reckon(robot: &mut SimRobot, until_ns: u64, period_ns: u64, base_m: f64) -> Pose2 {
    let mut pose = robot.pose();
    let (mut l0, mut r0) = robot.read_encoders();
    let mut t = robot.time_ns();
    while t < until_ns {
        t += period_ns;
        robot.advance_to(t);
        let (l, r) = robot.read_encoders();
        pose = pose.after_wheel_travel(l - l0, r - r0, base_m);
        (l0, r0) = (l, r);
    }
    pose
}

#[test]
fn unequal_wheel_radii_curve_a_straight_command_by_the_predicted_angle() {
    let model = OdometryErrorModel {
        left_radius_error: 0.004,
        right_radius_error: -0.003,
        ..OdometryErrorModel::perfect()
    };
    let spec = spec(model);
    let mut robot = SimRobot::new(&spec, RATE_HZ, 0, 1).unwrap();
    robot.command(0.3, 0.3);
    let believed = dead_reckon(&mut robot, 20 * S, S / 50, spec.wheel_base_m);
    let truth = robot.pose();
    // Both wheels turn through the same angle; the true heading turns by
    // (d_R − d_L)/b = d_nominal (e_R − e_L)/b, and the odometry sees none of it.
    let (l, r) = robot.read_encoders();
    let d = (l + r) / 2.0;
    let predicted_yaw =
        d * (model.right_radius_error - model.left_radius_error) / spec.wheel_base_m;
    assert!(
        believed.yaw_rad.abs() < 1e-3,
        "odometry yaw {}",
        believed.yaw_rad
    );
    assert!(
        (truth.yaw_rad - predicted_yaw).abs() < 1e-4,
        "true yaw {} vs predicted {predicted_yaw}",
        truth.yaw_rad
    );
    // Lateral drift of an arc: d²·κ/2 with curvature κ = yaw/d.
    let lateral = d * predicted_yaw / 2.0;
    assert!(
        (truth.y_m - believed.y_m - lateral).abs() < 2e-3,
        "lateral {} vs {lateral}",
        truth.y_m
    );
    assert!(predicted_yaw.abs() > 0.05, "the test must see a real drift");
}

#[test]
fn wheel_base_error_scales_the_true_turn() {
    let model = OdometryErrorModel {
        wheel_base_error: 0.02,
        ..OdometryErrorModel::perfect()
    };
    let spec = spec(model);
    let mut robot = SimRobot::new(&spec, RATE_HZ, 0, 1).unwrap();
    robot.command(-0.1, 0.1);
    let believed = dead_reckon(&mut robot, 3 * S, S / 50, spec.wheel_base_m);
    let truth = robot.pose();
    let ratio = believed.yaw_rad / truth.yaw_rad;
    assert!((ratio - 1.02).abs() < 1e-3, "believed/true turn {ratio}");
}

#[test]
fn slip_spreads_the_travelled_distance_as_the_gauss_markov_model_predicts() {
    let (sigma, tau, v, secs) = (0.02, 0.5, 0.3, 10.0);
    let model = OdometryErrorModel {
        slip_sigma: sigma,
        slip_correlation_s: tau,
        ..OdometryErrorModel::perfect()
    };
    let spec = spec(model);
    let runs = 300;
    let mut errors = Vec::with_capacity(runs);
    for seed in 0..runs as u64 {
        let mut robot = SimRobot::new(&spec, 200.0, 0, seed).unwrap();
        // Start at speed so the ramp does not enter the statistics.
        robot.command(v, v);
        robot.advance_to(S);
        let (l0, r0) = robot.read_encoders();
        let (tl0, tr0) = robot.true_travel_m();
        robot.advance_to(S + (secs * 1e9) as u64);
        let (l, r) = robot.read_encoders();
        let (tl, tr) = robot.true_travel_m();
        let odo = ((l - l0) + (r - r0)) / 2.0;
        errors.push(odo - ((tl - tl0) + (tr - tr0)) / 2.0);
    }
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    let std = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    // Var ∫s dt over T for a Gauss–Markov s: 2σ²τ²(T/τ − 1 + e^{−T/τ}); the robot's distance is
    // the mean of two independent wheels, halving the variance.
    let var_one = 2.0 * sigma * sigma * tau * tau * (secs / tau - 1.0 + (-secs / tau).exp());
    let predicted = v * (var_one / 2.0).sqrt();
    println!("slip: distance error std {std:.5} m, predicted {predicted:.5} m, mean {mean:.5} m");
    assert!(
        (std - predicted).abs() / predicted < 0.15,
        "std {std} vs {predicted}"
    );
    assert!(
        mean.abs() < 3.0 * predicted / n.sqrt() + 1e-4,
        "mean {mean}"
    );
}

#[test]
fn encoders_count_whole_ticks_with_their_noise() {
    let model = OdometryErrorModel {
        encoder_ticks_per_rev: 500,
        encoder_noise_ticks: 0.0,
        ..OdometryErrorModel::perfect()
    };
    let spec = spec(model);
    let mut robot = SimRobot::new(&spec, RATE_HZ, 0, 1).unwrap();
    robot.command(0.2, 0.25);
    robot.advance_to(2 * S);
    let per_tick = std::f64::consts::TAU * spec.wheel_radius_m / 500.0;
    let (l, r) = robot.read_encoders();
    for d in [l, r] {
        let ticks = d / per_tick;
        assert!((ticks - ticks.round()).abs() < 1e-6, "{ticks} ticks");
    }
    // With read noise, repeated reads of a standing robot scatter by about the noise.
    let noisy = OdometryErrorModel {
        encoder_noise_ticks: 2.0,
        ..model
    };
    let mut robot = SimRobot::new(&self::spec(noisy), RATE_HZ, 0, 3).unwrap();
    let reads: Vec<f64> = (0..2000)
        .map(|_| robot.read_encoders().0 / per_tick)
        .collect();
    let mean = reads.iter().sum::<f64>() / reads.len() as f64;
    let std = (reads.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / reads.len() as f64).sqrt();
    // Floor of (noise) has std ≈ sqrt(2² + 1/12).
    assert!(
        (std - (4.0f64 + 1.0 / 12.0).sqrt()).abs() < 0.15,
        "std {std} ticks"
    );
}

#[test]
fn wheels_reach_a_commanded_speed_at_the_acceleration_limit() {
    let spec = spec(OdometryErrorModel::perfect());
    let mut robot = SimRobot::new(&spec, RATE_HZ, 0, 1).unwrap();
    robot.command(0.4, 0.4);
    robot.advance_to(S / 2);
    let (v, _) = robot.twist();
    assert!((v - 0.25).abs() < 0.01, "after 0.5 s at 0.5 m/s²: {v}");
    robot.advance_to(2 * S);
    assert!((robot.twist().0 - 0.4).abs() < 1e-9);
    robot.command(5.0, 5.0);
    robot.advance_to(4 * S);
    assert!((robot.twist().0 - 0.5).abs() < 1e-9, "speed limit");
}

#[test]
fn same_seed_gives_the_same_run() {
    let model = OdometryErrorModel {
        slip_sigma: 0.02,
        encoder_noise_ticks: 1.0,
        ..OdometryErrorModel::perfect()
    };
    let run = |seed| {
        let mut robot = SimRobot::new(&spec(model), RATE_HZ, 0, seed).unwrap();
        robot.command(0.3, 0.2);
        robot.advance_to(5 * S);
        (robot.pose(), robot.odometry(1))
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7).0, run(8).0);
}

#[test]
fn truth_and_odometry_carry_the_sim_time() {
    let mut robot = SimRobot::new(&spec(OdometryErrorModel::perfect()), RATE_HZ, 3 * S, 1).unwrap();
    robot.command(0.1, 0.1);
    robot.advance_to(4 * S + 1234);
    assert_eq!(robot.truth().stamp_ns, 4 * S + 1234);
    assert_eq!(robot.odometry(5).stamp_ns, 4 * S + 1234);
    assert!(robot.truth().validate().is_ok());
}

#[test]
fn physics_rate_below_200_hz_is_refused() {
    let e = SimRobot::new(&spec(OdometryErrorModel::perfect()), 100.0, 0, 1).unwrap_err();
    assert!(matches!(e, SimRobotError::PhysicsRate { .. }), "{e}");
}

#[test]
fn robot_behind_the_intake_stops_when_the_setpoint_deadline_passes() {
    use robot_agent::intake::{SetpointIntake, WheelLimits};
    use schemas::messages::Setpoint;
    let spec = spec(OdometryErrorModel::perfect());
    let mut robot = SimRobot::new(&spec, RATE_HZ, 0, 1).unwrap();
    let mut intake = SetpointIntake::new(
        "r1",
        WheelLimits {
            max_speed_mps: spec.max_speed_mps,
            max_accel_mps2: spec.max_accel_mps2,
        },
    )
    .unwrap();
    intake
        .offer(
            &Setpoint {
                robot: "r1".into(),
                seq: 1,
                stamp_ns: 0,
                v_left_mps: 0.3,
                v_right_mps: 0.3,
                valid_until_ns: 2 * S,
            },
            0,
        )
        .unwrap();
    // 20 Hz control loop for 4 s.
    for k in 1..=80u64 {
        let t = k * S / 20;
        robot.apply(&intake.command(t));
        robot.advance_to(t);
        if t == 2 * S {
            assert!(robot.twist().0 > 0.25, "moving before the deadline");
        }
    }
    assert!(robot.twist().0.abs() < 1e-9, "stopped after the deadline");
    let x = robot.pose().x_m;
    assert!(x > 0.4 && x < 0.7, "travelled {x} m");
}

#[test]
fn scenario_robots_start_at_their_poses_and_run_reproducibly() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/demo.toml");
    let scenario = schemas::scenario::Scenario::load(&path).unwrap();
    let robots = robot_agent::sim::robots_from_scenario(&scenario).unwrap();
    assert_eq!(robots.len(), scenario.robots.len());
    for (r, spec) in robots.iter().zip(&scenario.robots) {
        assert_eq!(r.id(), spec.id);
        assert_eq!(r.pose(), spec.start);
    }
    // The same scenario gives the same slip draws.
    let mut a = robots[1].clone();
    let mut b = robots_from_scenario_again(&scenario)[1].clone();
    a.command(0.3, 0.3);
    b.command(0.3, 0.3);
    a.advance_to(5 * S);
    b.advance_to(5 * S);
    assert_eq!(a.pose(), b.pose(), "reproducible from the scenario seed");
}

fn robots_from_scenario_again(s: &schemas::scenario::Scenario) -> Vec<SimRobot> {
    robot_agent::sim::robots_from_scenario(s).unwrap()
}
