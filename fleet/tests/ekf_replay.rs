//! Arrival order does not matter (`fleet::ekf::RobotEkf`): any shuffling of odometry and vision
//! within the history window gives the estimate of the time-ordered stream.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fleet::ekf::{EkfConfig, OdometryReading, RobotEkf, VisionPose};
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

const WHEEL_BASE_M: f64 = 0.3;

#[derive(Debug, Clone, Copy)]
enum Input {
    Odometry(OdometryReading),
    Vision(VisionPose),
}

impl Input {
    fn stamp_ns(&self) -> u64 {
        match self {
            Input::Odometry(o) => o.stamp_ns,
            Input::Vision(v) => v.stamp_ns,
        }
    }
}

/// 3 s of a robot on a circle: odometry at 100 Hz, vision at 30 Hz off the odometry grid,
/// with a few centimetres of made-up disagreement so that updates move the estimate.
fn stream() -> Vec<Input> {
    let mut out = Vec::new();
    for k in 0..=300u64 {
        let t = k as f64 * 0.01;
        out.push(Input::Odometry(OdometryReading {
            stamp_ns: k * 10_000_000,
            left_m: 0.28 * t,
            right_m: 0.32 * t + 0.001 * (7.0 * t).sin(),
        }));
    }
    for k in 0..90u64 {
        let stamp_ns = k * 33_333_333 + 1_234_567;
        let t = stamp_ns as f64 * 1e-9;
        let w = 0.04 / WHEEL_BASE_M;
        let th = w * t;
        out.push(Input::Vision(VisionPose {
            stamp_ns,
            pose: Vector3::new(
                0.3 / w * th.sin() + 0.002 * (3.0 * t).cos(),
                0.3 / w * (1.0 - th.cos()),
                th + 0.01 * (5.0 * t).sin(),
            ),
            cov: Matrix3::from_diagonal(&Vector3::new(4e-6, 4e-6, 1e-4)),
        }));
    }
    out.sort_by_key(|i| (i.stamp_ns(), matches!(i, Input::Vision(_))));
    out
}

fn feed(inputs: &[Input]) -> RobotEkf {
    let mut ekf = RobotEkf::new(EkfConfig::new(WHEEL_BASE_M)).unwrap();
    for i in inputs {
        match i {
            Input::Odometry(o) => {
                ekf.add_odometry(*o).unwrap();
            }
            Input::Vision(v) => {
                ekf.add_vision(*v).unwrap();
            }
        }
    }
    ekf
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn any_arrival_order_within_the_window_gives_the_in_order_estimate(
        delays_ms in proptest::collection::vec(0u64..400, 391),
    ) {
        let ordered = stream();
        let reference = feed(&ordered).estimate().unwrap();
        // Each input arrives at its stamp plus a delay below the 1 s history; the very first
        // two stay first so that the filter starts from the same reading and pose.
        let mut arrivals: Vec<(u64, usize)> = ordered
            .iter()
            .enumerate()
            .map(|(k, i)| {
                let delay = if k < 2 { 0 } else { delays_ms[k % delays_ms.len()] * 1_000_000 };
                (i.stamp_ns() + delay + 1_000_000_000 * u64::from(k >= 2), k)
            })
            .collect();
        arrivals.sort();
        let shuffled: Vec<Input> = arrivals.iter().map(|&(_, k)| ordered[k]).collect();
        let got = feed(&shuffled).estimate().unwrap();
        prop_assert_eq!(got.stamp_ns, reference.stamp_ns);
        prop_assert!((got.pose - reference.pose).abs().max() < 1e-9, "{} vs {}", got.pose, reference.pose);
        prop_assert!((got.cov - reference.cov).abs().max() < 1e-12);
    }
}
