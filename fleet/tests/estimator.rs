//! The fleet's estimator on synthetic observations: fusion of two cameras on one trigger and
//! free-running, a late observation, arrival order, a camera going quiet, a camera without
//! extrinsics.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;

use common::synthetic::{camera, observation};
use fleet::estimator::{Estimator, EstimatorConfig, FixOutcome, Now};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use schemas::beacon::{BeaconDesign, t_design};
use schemas::camera::Camera;
use schemas::messages::{CameraPlacement, LocalizationMode, Odometry};

const PERIOD_NS: u64 = 33_333_333;

fn estimator() -> (Estimator, Vec<Camera>, BeaconDesign) {
    let mut t = Estimator::new(EstimatorConfig::default());
    let cams = vec![
        camera("c1", [-1.8, 1.8, 2.6], [1.2, -1.4, 0.0]),
        camera("c2", [1.1, -4.4, 2.6], [1.2, -1.0, 0.0]),
    ];
    for c in &cams {
        t.add_camera(c.clone()).unwrap();
    }
    let d = t_design("r1", 0.10, 0.06, 0.30);
    t.add_robot(d.clone(), 0.35).unwrap();
    (t, cams, d)
}

fn feed(
    t: &mut Estimator,
    cams: &[Camera],
    d: &BeaconDesign,
    k: u64,
    pose: [f64; 3],
    rng: &mut ChaCha8Rng,
) -> Vec<FixOutcome> {
    let stamp = 1_000_000_000 + k * PERIOD_NS;
    let mut out = vec![];
    for c in cams {
        let obs = observation(c, stamp, &[(d, pose)], 0.05, rng);
        let now = Now {
            clock_ns: stamp + 2_000_000,
            wall_ns: stamp + 2_000_000,
        };
        out.push(t.on_observation(obs, now));
    }
    out
}

#[test]
fn fuses_two_cameras_into_an_estimate_and_predicts_the_next_capture() {
    let (mut t, cams, d) = estimator();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut outcomes = vec![];
    for k in 0..10 {
        outcomes.extend(feed(&mut t, &cams, &d, k, [1.0, -1.0, 0.3], &mut rng));
    }
    // Each view makes its fix at once: the first camera's of a capture with the other's view of
    // the capture before, carried to it; the second's makes that fix again with both views of
    // the capture.
    assert_eq!(outcomes.len(), 20);
    assert!(outcomes.iter().all(|o| o.updated == ["r1"]), "{outcomes:?}");
    assert!(
        outcomes
            .chunks(2)
            .all(|pair| pair[0].fixes == pair[1].fixes && pair[0].fixes == [pair[0].stamp_ns]),
        "one fix a capture, made again: {outcomes:?}"
    );
    let e = t.estimate("r1").unwrap();
    assert!(
        (e.pose.x - 1.0).abs() < 1e-3 && (e.pose.y + 1.0).abs() < 1e-3,
        "{e:?}"
    );
    // One prediction a capture, for the next: the fix made again predicts nothing twice.
    assert!(
        outcomes
            .iter()
            .skip(1)
            .step_by(2)
            .all(|o| o.predictions.is_empty())
    );
    let p = &outcomes[18].predictions[0];
    assert_eq!(p.estimate.stamp_ns, 1_000_000_000 + 10 * PERIOD_NS);
    let s = t.robot_state("r1", p.estimate.stamp_ns).unwrap();
    assert_eq!(s.mode, LocalizationMode::Vision);
    assert_eq!(s.cameras, ["c1", "c2"]);
    let last = 1_000_000_000 + 9 * PERIOD_NS;
    let views: Vec<(&str, u64)> = s
        .views
        .iter()
        .map(|v| (v.camera.as_str(), v.stamp_ns))
        .collect();
    assert_eq!(views, [("c1", last), ("c2", last)]);
}

/// What happens to camera c2's observation of one capture in [`drive_straight`].
#[derive(Debug, Clone, Copy, PartialEq)]
enum C2AtCapture {
    OnTime,
    /// It arrives 200 ms (six captures) late.
    Late(u64),
    /// It never arrives.
    Lost(u64),
}

/// Twenty captures of r1 driving straight along +x seen by both cameras, with odometry; returns
/// the final estimate and the outcome of c2's late observation (if any).
fn drive_straight(c2: C2AtCapture) -> (fleet::ekf::EkfEstimate, Vec<FixOutcome>) {
    let pose_at = |k: u64| [0.5 + 0.01 * k as f64, -1.0, 0.0];
    let (mut t, cams, d) = estimator();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut delayed = vec![];
    let mut late_outcomes = vec![];
    for k in 0..20 {
        let stamp = 1_000_000_000 + k * PERIOD_NS;
        let now = Now {
            clock_ns: stamp + 1_000_000,
            wall_ns: stamp + 1_000_000,
        };
        // The robot drives straight along +x: both wheels cover the same distance.
        let travelled = pose_at(k)[0] - pose_at(0)[0];
        let odo = Odometry {
            robot: "r1".into(),
            seq: k + 1,
            stamp_ns: stamp,
            left_m: travelled,
            right_m: travelled,
        };
        t.on_odometry(&odo, now.clock_ns).unwrap();
        for c in &cams {
            // Drawn whatever becomes of it, so that every run sees the same noise.
            let obs = observation(c, stamp, &[(&d, pose_at(k))], 0.05, &mut rng);
            match c2 {
                C2AtCapture::Late(dk) if dk == k && c.name == "c2" => delayed.push(obs),
                C2AtCapture::Lost(dk) if dk == k && c.name == "c2" => {}
                _ => {
                    t.on_observation(obs, now);
                }
            }
        }
        if let C2AtCapture::Late(dk) = c2
            && k == dk + 6
        {
            for obs in delayed.drain(..) {
                let now = Now {
                    clock_ns: stamp + 2_000_000,
                    wall_ns: stamp + 2_000_000,
                };
                late_outcomes.push(t.on_observation(obs, now));
            }
        }
    }
    (t.estimate("r1").unwrap(), late_outcomes)
}

#[test]
fn a_late_observation_is_fused_and_gives_the_on_time_estimate_within_a_millimetre() {
    let distance = |a: &fleet::ekf::EkfEstimate, b: &fleet::ekf::EkfEstimate| {
        ((a.pose.x - b.pose.x).powi(2) + (a.pose.y - b.pose.y).powi(2)).sqrt()
    };
    let (on_time, none) = drive_straight(C2AtCapture::OnTime);
    assert!(none.is_empty());
    let (late, outcomes) = drive_straight(C2AtCapture::Late(8));
    let (lost, _) = drive_straight(C2AtCapture::Lost(8));
    // The late observation makes the fix of its own capture again, with both views...
    let stamp_8 = 1_000_000_000 + 8 * PERIOD_NS;
    assert!(
        outcomes
            .iter()
            .any(|o| o.fixes == [stamp_8] && o.updated == ["r1"]),
        "{outcomes:?}"
    );
    // ...and brings the estimate back to the on-time one, which losing it does not.
    let (d_late, d_lost) = (distance(&on_time, &late), distance(&on_time, &lost));
    assert!(
        d_late < 1e-3,
        "late observation moved the estimate by {d_late} m"
    );
    assert!(
        d_late < 0.5 * d_lost,
        "late observation: {d_late} m from the on-time estimate; lost: {d_lost} m"
    );
}

#[test]
fn keeps_tracking_with_one_camera_when_the_other_goes_quiet() {
    let (mut t, cams, d) = estimator();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for k in 0..5 {
        feed(&mut t, &cams, &d, k, [1.0, -1.0, 0.0], &mut rng);
    }
    for k in 5..40 {
        let stamp = 1_000_000_000 + k * PERIOD_NS;
        let now = Now {
            clock_ns: stamp + 1_000_000,
            wall_ns: stamp + 1_000_000,
        };
        let obs = observation(&cams[0], stamp, &[(&d, [1.0, -1.0, 0.0])], 0.05, &mut rng);
        t.on_observation(obs, now);
    }
    let now = 1_000_000_000 + 40 * PERIOD_NS;
    let s = t.robot_state("r1", now).unwrap();
    assert_eq!(s.mode, LocalizationMode::Vision);
    assert_eq!(s.cameras, ["c1"]);
    let fs = t.fleet_state(
        Now {
            clock_ns: now,
            wall_ns: now,
        },
        &BTreeMap::new(),
    );
    let c2 = fs.cameras.iter().find(|c| c.camera == "c2").unwrap();
    assert!(!c2.online, "a quiet camera is reported offline");
}

#[test]
fn a_camera_without_extrinsics_is_taken_but_not_fused_while_it_is_placed() {
    let mut t = Estimator::new(EstimatorConfig::default());
    let mut c = camera("c9", [0.0, 0.0, 2.5], [1.0, 0.0, 0.0]);
    c.camera_from_world = None;
    t.add_camera(c).unwrap();
    let fs = t.fleet_state(Now::default(), &BTreeMap::new());
    let c9 = fs.cameras.iter().find(|c| c.camera == "c9").unwrap();
    assert_eq!(c9.placement, CameraPlacement::Placing);
    assert_eq!(c9.centre_m, None);
}

/// r1 driving along +x at 1 m/s for 0.6 s, seen by both cameras, with odometry at 50 Hz whose
/// wheels read 2 % long (slip); each camera captures at `rate_hz` from `phase_s`. Returns every
/// observation in capture order, the odometry, and the truth at a time.
#[allow(clippy::type_complexity)]
fn drive_fast(
    rates_hz: [f64; 2],
    phases_s: [f64; 2],
    seed: u64,
) -> (Vec<schemas::messages::Observation>, Vec<Odometry>) {
    let (_, cams, d) = estimator();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obs = vec![];
    for (i, c) in cams.iter().enumerate() {
        let mut k = 0u64;
        loop {
            let t = phases_s[i] + k as f64 / rates_hz[i];
            if t > 0.6 {
                break;
            }
            let stamp = T0 + (t * 1e9) as u64;
            let o = observation(c, stamp, &[(&d, truth(stamp))], 0.1, &mut rng);
            assert_eq!(o.beacons.len(), 1, "{} sees r1 at {t}", c.name);
            obs.push(o);
            k += 1;
        }
    }
    obs.sort_by_key(|o| o.stamp_ns);
    let odometry = (0..=30)
        .map(|k| {
            let stamp = T0 + k * 20_000_000;
            let travelled = 1.02 * (truth(stamp)[0] - truth(T0)[0]);
            Odometry {
                robot: "r1".into(),
                seq: k + 1,
                stamp_ns: stamp,
                left_m: travelled,
                right_m: travelled,
            }
        })
        .collect();
    (obs, odometry)
}

const T0: u64 = 1_000_000_000;

fn truth(stamp_ns: u64) -> [f64; 3] {
    [0.5 + (stamp_ns - T0) as f64 * 1e-9, -1.0, 0.0]
}

/// Feeds odometry and observations as they would arrive (each observation `delay_ns(i)` after
/// its capture, odometry at once); returns the estimator, the outcomes in arrival order, and
/// the position error of the estimate after each fix, m.
fn run(
    obs: &[schemas::messages::Observation],
    odometry: &[Odometry],
    delay_ns: impl Fn(usize) -> u64,
) -> (Estimator, Vec<FixOutcome>, Vec<f64>) {
    let (mut t, _, _) = estimator();
    let mut events: Vec<(u64, Option<usize>, Option<&Odometry>)> = obs
        .iter()
        .enumerate()
        .map(|(i, o)| (o.stamp_ns + delay_ns(i), Some(i), None))
        .collect();
    events.extend(odometry.iter().map(|o| (o.stamp_ns, None, Some(o))));
    events.sort_by_key(|e| (e.0, e.1.is_some()));
    let mut outcomes = vec![];
    let mut errors = vec![];
    for (at, i, odo) in events {
        let now = Now {
            clock_ns: at,
            wall_ns: at,
        };
        if let Some(o) = odo {
            t.on_odometry(o, at).unwrap();
        }
        if let Some(i) = i {
            let out = t.on_observation(obs[i].clone(), now);
            if !out.updated.is_empty() {
                let e = t.estimate("r1").unwrap();
                let p = truth(e.stamp_ns);
                errors.push(((e.pose.x - p[0]).powi(2) + (e.pose.y - p[1]).powi(2)).sqrt());
            }
            outcomes.push(out);
        }
    }
    (t, outcomes, errors)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn free_running_cameras_fuse_two_views_in_every_fix_at_once() {
    let (obs, odometry) = drive_fast([25.0, 30.0], [0.003, 0.021], 5);
    let (t, outcomes, _) = run(&obs, &odometry, |_| 2_000_000);
    // Every view gives its fix at once (no wait, nothing to poll): the fix of its own capture.
    assert_eq!(outcomes.len(), obs.len());
    for (o, view) in outcomes.iter().zip(&obs) {
        assert_eq!(o.fixes, [view.stamp_ns], "{o:?}");
    }
    // After the first view, each fix took both cameras: the other's latest view carried along
    // the robot's motion to the fix's time.
    let s = t.robot_state("r1", T0 + 700_000_000).unwrap();
    assert_eq!(s.cameras, ["c1", "c2"]);
    assert_eq!(s.views.len(), 2);
    assert!(s.views[0].stamp_ns != s.views[1].stamp_ns, "{:?}", s.views);
    let counters = &s.counters["vision views"];
    assert_eq!(counters.received, 2 * obs.len() as u64 - 1, "{counters:?}");
    assert_eq!(
        counters.dropped, 0,
        "a carried view did not fit: {counters:?}"
    );
    // ...and the predictions for the edges go forward in time, one per fix.
    let stamps: Vec<u64> = outcomes
        .iter()
        .flat_map(|o| o.predictions.iter().map(|p| p.estimate.stamp_ns))
        .collect();
    assert!(stamps.windows(2).all(|w| w[0] < w[1]), "{stamps:?}");
}

#[test]
fn free_running_cameras_at_one_metre_a_second_are_as_accurate_as_a_shared_trigger() {
    // Seeds and phases not tuned on: the mean error of the estimate after each fix, free
    // against shared, within 10 %.
    for (seed, phases) in [
        (11, [0.003, 0.021]),
        (12, [0.017, 0.002]),
        (13, [0.0, 0.035]),
    ] {
        let (free, odo) = drive_fast([25.0, 30.0], phases, seed);
        let (shared, _) = drive_fast([30.0, 30.0], [0.0, 0.0], seed);
        let (_, _, e_free) = run(&free, &odo, |_| 2_000_000);
        let (_, _, e_shared) = run(&shared, &odo, |_| 2_000_000);
        // Skip the start, while the filter settles.
        let (m_free, m_shared) = (mean(&e_free[10..]), mean(&e_shared[10..]));
        eprintln!(
            "seed {seed}: mean error free {:.3} mm ({} fixes), shared {:.3} mm ({} fixes)",
            m_free * 1e3,
            e_free.len(),
            m_shared * 1e3,
            e_shared.len()
        );
        assert!(
            m_free <= 1.1 * m_shared,
            "seed {seed}: free {:.2} mm, shared {:.2} mm",
            m_free * 1e3,
            m_shared * 1e3
        );
    }
}

#[test]
fn the_arrival_order_of_free_cameras_views_does_not_change_the_estimate() {
    let (obs, odometry) = drive_fast([25.0, 30.0], [0.003, 0.021], 9);
    let (in_order, _, _) = run(&obs, &odometry, |_| 2_000_000);
    // Each view delayed by 1–60 ms, so that views overtake each other (c2's before c1's).
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let delays: Vec<u64> = (0..obs.len())
        .map(|_| rand::Rng::random_range(&mut rng, 1_000_000..60_000_000u64))
        .collect();
    let (shuffled, _, _) = run(&obs, &odometry, |i| delays[i]);
    let (a, b) = (
        in_order.estimate("r1").unwrap(),
        shuffled.estimate("r1").unwrap(),
    );
    assert_eq!(a.stamp_ns, b.stamp_ns);
    assert!(
        (a.pose - b.pose).norm() < 1e-9 && (a.cov - b.cov).norm() < 1e-12,
        "in order {a:?}, overtaken {b:?}"
    );
}
