//! The fleet's missions of several robots (`fleet::missions::MissionControl`), driven here by
//! a kinematic differential drive at the control rate: missions refused with their reason,
//! setpoints with increasing seq and a deadline three periods ahead, the end of a mission,
//! driving around a robot in the way, waiting for one on the goal or in a passage, a queue of
//! missions.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;

mod common;

use fleet::missions::{
    MissionControl, MissionOptions, RETRY_PERIOD_NS, RobotLimits, SETPOINT_VALID_PERIODS,
};
use fleet::plan::{Map, Region, RegionKind};
use nalgebra::{Point2, Vector3};
use schemas::messages::{Mission, MissionStatus};

const B: f64 = 0.38;

fn options() -> MissionOptions {
    let map = Map::new(vec![Region::rectangle(
        RegionKind::Free,
        Point2::new(0.0, 0.0),
        Point2::new(6.0, 4.0),
    )])
    .unwrap();
    let limits = RobotLimits {
        wheel_base_m: B,
        max_speed_mps: 0.5,
        max_accel_mps2: 0.5,
        radius_m: 0.25,
    };
    MissionOptions {
        map: Some(map),
        robots: [("r1".to_string(), limits), ("r2".to_string(), limits)].into(),
        control_rate_hz: 20.0,
    }
}

fn drive(q: &Vector3<f64>, vl: f64, vr: f64, dt: f64) -> Vector3<f64> {
    let (v, w) = (0.5 * (vl + vr), (vr - vl) / B);
    let mid = q.z + 0.5 * w * dt;
    Vector3::new(
        q.x + v * dt * mid.cos(),
        q.y + v * dt * mid.sin(),
        q.z + w * dt,
    )
}

#[test]
fn refuses_every_mission_without_a_map() {
    let mut g = MissionControl::new(MissionOptions::default());
    let p = g.on_mission(
        "r1",
        B,
        Mission::to([1.0, 1.0]),
        Some(Vector3::new(0.5, 0.5, 0.0)),
    );
    assert_eq!(p.status, MissionStatus::Refused);
    assert!(p.reason.unwrap().contains("no map"));
}

#[test]
fn refuses_a_goal_off_the_map_or_by_the_wall_with_the_reason() {
    let mut g = MissionControl::new(options());
    let pose = Some(Vector3::new(1.0, 1.0, 0.0));
    let off = g.on_mission("r1", B, Mission::to([7.0, 1.0]), pose);
    assert_eq!(off.status, MissionStatus::Refused);
    assert!(off.reason.unwrap().contains("off the map"));
    let wall = g.on_mission("r1", B, Mission::to([5.9, 1.0]), pose);
    assert_eq!(wall.status, MissionStatus::Refused);
    assert!(wall.reason.unwrap().contains("radius"));
}

#[test]
fn drives_to_the_goal_with_increasing_seq_and_deadlines_then_stops_sending() {
    let mut g = MissionControl::new(options());
    let period_ns = g.control_period_ns();
    let mut pose = Vector3::new(1.0, 1.0, 0.0);
    let p = g.on_mission("r1", B, Mission::to([4.0, 2.0]), Some(pose));
    assert_eq!(p.status, MissionStatus::Active);
    let mut now = 1_000_000_000u64;
    let mut last_seq = 0;
    let mut reached_at = None;
    for k in 0..2000 {
        now += period_ns;
        let poses = BTreeMap::from([("r1".to_string(), pose)]);
        let (out, progress) = g.tick(now, &poses);
        if reached_at.is_some() {
            assert!(out.is_empty(), "setpoints after the end");
            break;
        }
        let sp = &out[0].setpoint;
        assert!(sp.seq > last_seq);
        last_seq = sp.seq;
        assert_eq!(sp.stamp_ns, now);
        assert_eq!(sp.valid_until_ns, now + SETPOINT_VALID_PERIODS * period_ns);
        pose = drive(
            &pose,
            sp.v_left_mps,
            sp.v_right_mps,
            period_ns as f64 * 1e-9,
        );
        if progress[0].1.status == MissionStatus::Reached {
            assert_eq!((sp.v_left_mps, sp.v_right_mps), (0.0, 0.0));
            reached_at = Some(k);
        }
    }
    assert!(reached_at.is_some(), "never reached");
    assert!(
        (pose.xy() - Vector3::new(4.0, 2.0, 0.0).xy()).norm() < 0.01,
        "{pose}"
    );
}

#[test]
fn drives_around_a_robot_standing_on_the_straight_line() {
    let mut g = MissionControl::new(options());
    let period_ns = g.control_period_ns();
    let dt = period_ns as f64 * 1e-9;
    let mut r1 = Vector3::new(1.0, 2.0, 0.0);
    let r2 = Vector3::new(3.0, 2.0, 0.0);
    g.on_mission("r1", B, Mission::to([5.0, 2.0]), Some(r1));
    let mut now = 1_000_000_000u64;
    let mut closest = f64::INFINITY;
    for _ in 0..3000 {
        now += period_ns;
        let poses = BTreeMap::from([("r1".to_string(), r1), ("r2".to_string(), r2)]);
        let (out, progress) = g.tick(now, &poses);
        if progress[0].1.status == MissionStatus::Reached {
            assert!(closest >= 0.5, "came within {closest:.3} m of r2");
            assert!((r1.xy() - Vector3::new(5.0, 2.0, 0.0).xy()).norm() < 0.01);
            return;
        }
        let sp = &out[0].setpoint;
        r1 = drive(&r1, sp.v_left_mps, sp.v_right_mps, dt);
        closest = closest.min((r1.xy() - r2.xy()).norm());
    }
    panic!("never reached; at {r1}");
}

#[test]
fn waits_with_the_name_of_the_robot_on_its_goal_and_goes_once_it_leaves() {
    let mut g = MissionControl::new(options());
    let period_ns = g.control_period_ns();
    let r1 = Vector3::new(1.0, 2.0, 0.0);
    let mut r2 = Vector3::new(5.1, 2.0, 0.0);
    g.on_mission("r1", B, Mission::to([5.0, 2.0]), Some(r1));
    let mut now = 1_000_000_000u64;
    for _ in 0..10 {
        now += period_ns;
        let poses = BTreeMap::from([("r1".to_string(), r1), ("r2".to_string(), r2)]);
        let (out, progress) = g.tick(now, &poses);
        assert_eq!(progress[0].1.status, MissionStatus::Waiting);
        assert_eq!(
            progress[0].1.reason.as_deref(),
            Some("waiting for r2 to leave the goal")
        );
        let sp = &out[0].setpoint;
        assert_eq!((sp.v_left_mps, sp.v_right_mps), (0.0, 0.0));
    }
    // r2 drives off; within the retry period r1 is under way.
    r2 = Vector3::new(3.0, 0.5, 0.0);
    let mut active = false;
    for _ in 0..(2 * RETRY_PERIOD_NS / period_ns) {
        now += period_ns;
        let poses = BTreeMap::from([("r1".to_string(), r1), ("r2".to_string(), r2)]);
        let (_, progress) = g.tick(now, &poses);
        if progress[0].1.status == MissionStatus::Active {
            active = true;
            break;
        }
    }
    assert!(active, "{:?}", g.progress("r1"));
}

#[test]
fn a_queued_mission_starts_when_the_one_before_it_is_reached() {
    let mut g = MissionControl::new(options());
    let period_ns = g.control_period_ns();
    let dt = period_ns as f64 * 1e-9;
    let mut pose = Vector3::new(1.0, 1.0, 0.0);
    let mut first = Mission::to([3.0, 1.0]);
    first.id = Some("a".into());
    let mut second = Mission::to([3.0, 3.0]);
    second.id = Some("b".into());
    second.queue = true;
    assert_eq!(
        g.on_mission("r1", B, first, Some(pose)).status,
        MissionStatus::Active
    );
    let q = g.on_mission("r1", B, second, Some(pose));
    assert_eq!(q.status, MissionStatus::Queued);
    assert!(
        q.reason.unwrap().contains("behind a"),
        "queued behind the one under way"
    );
    let mut now = 1_000_000_000u64;
    let mut seen = Vec::new();
    for _ in 0..4000 {
        now += period_ns;
        let (out, progress) = g.tick(now, &BTreeMap::from([("r1".to_string(), pose)]));
        let p = &progress[0].1;
        let tag = (p.id.clone().unwrap_or_default(), p.status);
        if seen.last() != Some(&tag) {
            seen.push(tag);
        }
        if p.id.as_deref() == Some("b") && p.status == MissionStatus::Reached {
            assert!((pose.xy() - Vector3::new(3.0, 3.0, 0.0).xy()).norm() < 0.01);
            assert!(
                seen.contains(&("a".to_string(), MissionStatus::Reached)),
                "{seen:?}"
            );
            return;
        }
        if let Some(o) = out.first() {
            pose = drive(&pose, o.setpoint.v_left_mps, o.setpoint.v_right_mps, dt);
        }
    }
    panic!("the queue did not run: {seen:?}");
}

#[test]
fn the_eta_counts_down_with_the_drive_and_ends_near_the_time_it_took() {
    let mut g = MissionControl::new(options());
    let period_ns = g.control_period_ns();
    let dt = period_ns as f64 * 1e-9;
    let mut pose = Vector3::new(1.0, 1.0, 0.0);
    let p = g.on_mission("r1", B, Mission::to([4.0, 2.0]), Some(pose));
    assert_eq!(p.status, MissionStatus::Active);
    let first_eta = p.eta_s.expect("an active mission has an ETA");
    let mut now = 1_000_000_000u64;
    let mut ticks = 0;
    let mut last_eta = first_eta;
    loop {
        now += period_ns;
        let (out, progress) = g.tick(now, &BTreeMap::from([("r1".to_string(), pose)]));
        let p = &progress[0].1;
        if p.status == MissionStatus::Reached {
            assert_eq!(p.eta_s, Some(0.0));
            break;
        }
        let eta = p.eta_s.unwrap();
        // Counting down (a little slack: the follower is a few mm ahead or behind the plan).
        assert!(eta <= last_eta + 0.05, "ETA rose from {last_eta} to {eta}");
        last_eta = eta;
        let sp = &out[0].setpoint;
        pose = drive(&pose, sp.v_left_mps, sp.v_right_mps, dt);
        ticks += 1;
        assert!(ticks < 2000, "never reached");
    }
    let took = ticks as f64 * dt;
    println!("ETA at the start {first_eta:.2} s, took {took:.2} s");
    // The plan's own time, give or take the final creep and the follower's corrections.
    assert!(
        (took - first_eta).abs() < 0.05 * first_eta + 0.3,
        "{first_eta} vs {took}"
    );
}

#[test]
fn a_cancel_stops_the_robot_at_once_and_says_cancelled() {
    let mut g = MissionControl::new(options());
    let period_ns = g.control_period_ns();
    let mut pose = Vector3::new(1.0, 1.0, 0.0);
    let mut mission = Mission::to([4.0, 2.0]);
    mission.id = Some("m7".into());
    g.on_mission("r1", B, mission, Some(pose));
    let mut now = 1_000_000_000u64;
    for _ in 0..20 {
        now += period_ns;
        let (out, _) = g.tick(now, &BTreeMap::from([("r1".to_string(), pose)]));
        let sp = &out[0].setpoint;
        pose = drive(
            &pose,
            sp.v_left_mps,
            sp.v_right_mps,
            period_ns as f64 * 1e-9,
        );
    }
    // Another mission's id does not cancel this one; nor does a robot without one.
    assert!(g.cancel("r1", Some("m8")).is_err());
    assert!(g.cancel("r2", None).is_err());
    let p = g.cancel("r1", Some("m7")).unwrap();
    assert_eq!(p.status, MissionStatus::Cancelled);
    assert_eq!(p.id.as_deref(), Some("m7"));
    // One stop setpoint, then none; a second cancel has nothing left to end.
    now += period_ns;
    let (out, progress) = g.tick(now, &BTreeMap::from([("r1".to_string(), pose)]));
    assert_eq!(out.len(), 1);
    assert_eq!(
        (out[0].setpoint.v_left_mps, out[0].setpoint.v_right_mps),
        (0.0, 0.0)
    );
    assert_eq!(progress[0].1.status, MissionStatus::Cancelled);
    now += period_ns;
    let (out, _) = g.tick(now, &BTreeMap::from([("r1".to_string(), pose)]));
    assert!(out.is_empty());
    assert!(g.cancel("r1", None).is_err());
}

#[test]
fn a_robot_told_to_wait_for_a_way_keeps_its_via_points_for_when_the_way_opens() {
    // Two rooms joined by a one-lane passage; r9 stands in the passage.
    let mut opts = options();
    opts.map = Some(common::maps::rooms_and_passage());
    let mut g = MissionControl::new(opts);
    let period_ns = g.control_period_ns();
    let dt = period_ns as f64 * 1e-9;
    let mut r1 = Vector3::new(1.0, 1.5, 0.0);
    let mut r9 = Vector3::new(5.0, 1.5, 0.0);
    let mut mission = Mission::to([8.5, 1.5]);
    mission.via = vec![[8.0, 2.5]];
    g.on_mission("r1", B, mission, Some(r1));
    let mut now = 1_000_000_000u64;
    let mut closest_to_via = f64::INFINITY;
    let mut waited = false;
    for k in 0..6000 {
        if k == 100 {
            // r9 leaves the passage for a corner of the first room.
            r9 = Vector3::new(0.5, 0.5, 0.0);
        }
        now += period_ns;
        let poses = BTreeMap::from([("r1".to_string(), r1), ("r9".to_string(), r9)]);
        let (out, progress) = g.tick(now, &poses);
        let p = &progress[0].1;
        if k < 100 {
            assert_eq!(p.status, MissionStatus::Waiting, "{p:?}");
            assert!(p.reason.as_deref().unwrap().contains("r9"), "{p:?}");
            waited = true;
        }
        if p.status == MissionStatus::Reached {
            assert!(waited);
            assert!(
                closest_to_via < 0.01,
                "passed {closest_to_via:.3} m from the via point"
            );
            return;
        }
        if let Some(o) = out.first() {
            r1 = drive(&r1, o.setpoint.v_left_mps, o.setpoint.v_right_mps, dt);
        }
        closest_to_via = closest_to_via.min((r1.xy() - Vector3::new(8.0, 2.5, 0.0).xy()).norm());
    }
    panic!("never reached; at {r1}");
}
