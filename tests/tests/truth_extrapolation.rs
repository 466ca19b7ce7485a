//! The simulated camera renders a robot at its latest truth sample carried along its arc to the
//! trigger instant when that sample is at most `edge::sim::TRUTH_EXTRAPOLATE_NS` old,
//! instead of waiting for the next one. How far that puts the rendered beacon from where the
//! simulated robot really is, measured on the simulated robot of `demo.toml` while it speeds up
//! at its acceleration limit, turns and slips.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use edge::sim::{TRUTH_EXTRAPOLATE_NS, truth_at};
use lps_tests::scenario;
use robot_agent::sim::SimRobot;

#[test]
fn a_truth_sample_carried_to_the_trigger_is_within_microns_of_the_simulated_robot() {
    let sc = scenario("demo.toml");
    let spec = sc.robots.first().unwrap();
    let rate_hz = sc.sim.physics_rate_hz;
    let step_ns = (1e9 / rate_hz).floor() as u64;
    let mut robot = SimRobot::new(spec, rate_hz, 0, 7).unwrap();
    // Speed up from rest to a turning run, then brake: the acceleration limit is active for
    // most of the run, which is the worst case for carrying a speed forward.
    let mut samples = vec![robot.truth()];
    for k in 1..=2000u64 {
        let t = k * step_ns;
        let (l, r) = match t {
            t if t < 1_500_000_000 => (0.45, 0.30),
            t if t < 3_000_000_000 => (-0.2, 0.4),
            _ => (0.0, 0.0),
        };
        robot.command(l, r);
        robot.advance_to(t);
        samples.push(robot.truth());
    }
    let max_gap_steps = (TRUTH_EXTRAPOLATE_NS / step_ns) as usize;
    let mut worst = vec![0.0f64; max_gap_steps + 1];
    let mut worst_yaw = 0.0f64;
    for (k, s) in samples.iter().enumerate() {
        for (gap, w) in worst.iter_mut().enumerate().skip(1) {
            let Some(later) = samples.get(k + gap) else {
                continue;
            };
            let carried = truth_at(std::slice::from_ref(s), later.stamp_ns, spec.wheel_base_m)
                .expect("a sample");
            let e = (carried.pose.x_m - later.pose.x_m).hypot(carried.pose.y_m - later.pose.y_m);
            *w = w.max(e);
            if gap == max_gap_steps {
                let dyaw = schemas::geometry::wrap_angle(carried.pose.yaw_rad - later.pose.yaw_rad);
                worst_yaw = worst_yaw.max(dyaw.abs());
            }
        }
    }
    for (gap, w) in worst.iter().enumerate().skip(1) {
        println!(
            "truth carried {:.1} ms: worst position error {:.2} µm",
            gap as f64 * step_ns as f64 * 1e-6,
            w * 1e6
        );
    }
    println!(
        "worst yaw error at {:.1} ms: {:.2e} rad",
        max_gap_steps as f64 * step_ns as f64 * 1e-6,
        worst_yaw
    );
    // The speed moves by a·dt each step, so carrying it n steps misses by a·dt²·n(n+1)/2
    // (3.1 µm for one 2.5 ms step at 0.5 m/s²); the slip and the turn rate, carried with the
    // nominal wheel base (the true one is 1 % off), add to it: allow as much again.
    let a = spec.max_accel_mps2;
    let dt = step_ns as f64 * 1e-9;
    let bound = |n: f64| 2.0 * a * dt * dt * n * (n + 1.0) / 2.0;
    assert!(worst[1] < bound(1.0), "one step: {} µm", worst[1] * 1e6);
    let n = max_gap_steps as f64;
    assert!(
        worst[max_gap_steps] < bound(n),
        "{max_gap_steps} steps: {} µm against {} µm",
        worst[max_gap_steps] * 1e6,
        bound(n) * 1e6
    );
    // Heading: at most the turn rate's change over the gap (2a/b) plus 1 % of the turn rate.
    assert!(worst_yaw < 5e-4, "yaw {worst_yaw} rad");
    // Against the localization's 0.15 mm mean error: a small part, even at the bound.
    assert!(worst[max_gap_steps] < 0.15e-3 / 4.0);
}
