//! Behaviour of the setpoint intake (`robot_agent::intake`): watchdog, ordering, limits.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use robot_agent::intake::{DriveState, Refusal, SetpointIntake, WheelLimits};
use schemas::messages::Setpoint;

const MS: u64 = 1_000_000;
const LIMITS: WheelLimits = WheelLimits {
    max_speed_mps: 0.5,
    max_accel_mps2: 1.0,
};

fn setpoint(seq: u64, stamp_ns: u64, vl: f64, vr: f64, valid_until_ns: u64) -> Setpoint {
    Setpoint {
        robot: "r1".to_string(),
        seq,
        stamp_ns,
        v_left_mps: vl,
        v_right_mps: vr,
        valid_until_ns,
    }
}

/// An intake already rolling at (vl, vr) by time `t` (ramped up from standstill).
fn rolling(vl: f64, vr: f64, t: u64, valid_until_ns: u64) -> SetpointIntake {
    let mut intake = SetpointIntake::new("r1", LIMITS).unwrap();
    intake
        .offer(&setpoint(1, 0, vl, vr, valid_until_ns), 0)
        .unwrap();
    intake.command(0);
    let cmd = intake.command(t);
    assert_eq!((cmd.v_left_mps, cmd.v_right_mps), (vl, vr));
    intake
}

#[test]
fn stops_when_deadline_passes() {
    let mut intake = rolling(0.2, 0.3, 500 * MS, 600 * MS);
    let before = intake.command(599 * MS);
    assert_eq!(before.state, DriveState::Following);
    assert_eq!((before.v_left_mps, before.v_right_mps), (0.2, 0.3));
    let after = intake.command(600 * MS);
    assert_eq!(after.state, DriveState::Watchdog);
    assert_eq!((after.v_left_mps, after.v_right_mps), (0.0, 0.0));
    // And stays stopped with no new setpoint.
    assert_eq!(intake.command(5_000 * MS).state, DriveState::Watchdog);
    // A fresh setpoint restarts it, ramping from zero.
    intake
        .offer(&setpoint(2, 5_000 * MS, 0.2, 0.2, 5_500 * MS), 5_000 * MS)
        .unwrap();
    let cmd = intake.command(5_100 * MS);
    assert_eq!(cmd.state, DriveState::Following);
    assert!((cmd.v_left_mps - 0.1).abs() < 1e-12, "{}", cmd.v_left_mps);
}

#[test]
fn idle_until_a_setpoint_arrives() {
    let mut intake = SetpointIntake::new("r1", LIMITS).unwrap();
    let cmd = intake.command(123);
    assert_eq!(cmd.state, DriveState::Idle);
    assert_eq!((cmd.v_left_mps, cmd.v_right_mps), (0.0, 0.0));
}

#[test]
fn ignores_out_of_order_setpoints() {
    let mut intake = rolling(0.1, 0.1, 200 * MS, 1_000 * MS);
    intake
        .offer(&setpoint(5, 210 * MS, 0.2, 0.2, 1_000 * MS), 210 * MS)
        .unwrap();
    for seq in [5, 4, 1] {
        let err = intake
            .offer(&setpoint(seq, 220 * MS, -0.3, 0.3, 1_000 * MS), 220 * MS)
            .unwrap_err();
        assert_eq!(err, Refusal::OutOfOrder { seq, last_seq: 5 });
    }
    assert_eq!(intake.last_seq(), Some(5));
    assert_eq!(intake.refused_total(), 3);
    // Still following seq 5's speeds.
    let cmd = intake.command(400 * MS);
    assert_eq!((cmd.v_left_mps, cmd.v_right_mps), (0.2, 0.2));
}

#[test]
fn refuses_stale_and_foreign_setpoints() {
    let mut intake = SetpointIntake::new("r1", LIMITS).unwrap();
    let err = intake
        .offer(&setpoint(1, 0, 0.1, 0.1, 100 * MS), 100 * MS)
        .unwrap_err();
    assert_eq!(
        err,
        Refusal::Stale {
            valid_until_ns: 100 * MS,
            now_ns: 100 * MS
        }
    );
    let mut other = setpoint(2, 0, 0.1, 0.1, 500 * MS);
    other.robot = "r2".to_string();
    assert!(matches!(
        intake.offer(&other, 0),
        Err(Refusal::WrongRobot { .. })
    ));
    let nan = setpoint(3, 0, f64::NAN, 0.1, 500 * MS);
    assert_eq!(intake.offer(&nan, 0), Err(Refusal::NotFinite));
    assert_eq!(intake.last_seq(), None);
    assert_eq!(intake.command(0).state, DriveState::Idle);
}

#[test]
fn clamps_to_speed_limit() {
    let mut intake = SetpointIntake::new("r1", LIMITS).unwrap();
    intake
        .offer(&setpoint(1, 0, 2.0, -3.0, 10_000 * MS), 0)
        .unwrap();
    intake.command(0);
    let cmd = intake.command(5_000 * MS);
    assert_eq!((cmd.v_left_mps, cmd.v_right_mps), (0.5, -0.5));
    assert!(cmd.limited);
}

#[test]
fn clamps_acceleration_over_the_elapsed_time() {
    let mut intake = SetpointIntake::new("r1", LIMITS).unwrap();
    intake
        .offer(&setpoint(1, 0, 0.4, -0.4, 10_000 * MS), 0)
        .unwrap();
    let mut last = intake.command(0);
    assert_eq!((last.v_left_mps, last.v_right_mps), (0.0, 0.0));
    // 50 ms ticks at 1 m/s²: 0.05 m/s per tick until 0.4 is reached after 8 ticks.
    for k in 1..=10u64 {
        let cmd = intake.command(k * 50 * MS);
        let expected = (0.05 * k as f64).min(0.4);
        assert!(
            (cmd.v_left_mps - expected).abs() < 1e-12,
            "tick {k}: {}",
            cmd.v_left_mps
        );
        assert!((cmd.v_right_mps + expected).abs() < 1e-12);
        assert!((cmd.v_left_mps - last.v_left_mps).abs() <= 0.05 + 1e-12);
        last = cmd;
    }
    // Braking is rate-limited too (a setpoint of zero is a controlled stop, unlike the watchdog).
    intake
        .offer(&setpoint(2, 520 * MS, 0.0, 0.0, 10_000 * MS), 520 * MS)
        .unwrap();
    let cmd = intake.command(550 * MS);
    assert!((cmd.v_left_mps - 0.35).abs() < 1e-12);
    // A clock that goes backwards changes nothing.
    let again = intake.command(10 * MS);
    assert_eq!(again.v_left_mps, cmd.v_left_mps);
}

#[test]
fn refuses_limits_that_are_not_positive() {
    let bad = WheelLimits {
        max_speed_mps: 0.0,
        max_accel_mps2: 1.0,
    };
    let err = SetpointIntake::new("r1", bad).unwrap_err();
    assert!(err.to_string().contains("max_speed_mps"), "{err}");
}
