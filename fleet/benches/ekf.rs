//! Cost of the per-robot EKF (`fleet::ekf`) per input, in steady state: odometry at 100 Hz,
//! vision at 30 Hz, one second of history held. Figures: the fleet's CPU per observation
//! (the live system's scaling targets, BENCHMARKS.md).
//!
//! Run: `cargo bench -p fleet --bench ekf -- --warm-up-time 1 --measurement-time 3`

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fleet::ekf::{EkfConfig, OdometryReading, RobotEkf, VisionPose};
use nalgebra::{Matrix3, Vector3};

const ODOM_NS: u64 = 10_000_000;
const WHEEL_BASE_M: f64 = 0.3;

/// Drives 0.3 m/s on a gentle curve: cumulative wheel distances at time `t_ns`.
fn wheels(t_ns: u64) -> (f64, f64) {
    let t = t_ns as f64 * 1e-9;
    (0.29 * t, 0.31 * t)
}

/// The true pose at `t_ns` for the wheels above (a circle), from (0, 0, 0).
fn pose(t_ns: u64) -> Vector3<f64> {
    let t = t_ns as f64 * 1e-9;
    let (v, w) = (0.3, 0.02 / WHEEL_BASE_M);
    let th = w * t;
    Vector3::new(v / w * th.sin(), v / w * (1.0 - th.cos()), th)
}

fn vision(t_ns: u64) -> VisionPose {
    VisionPose {
        stamp_ns: t_ns,
        pose: pose(t_ns),
        cov: Matrix3::from_diagonal(&Vector3::new(4e-6, 4e-6, 1e-4)),
    }
}

fn odom(t_ns: u64) -> OdometryReading {
    let (l, r) = wheels(t_ns);
    OdometryReading {
        stamp_ns: t_ns,
        left_m: l,
        right_m: r,
    }
}

/// A filter that has run for 2 s (history full), and the next odometry time.
fn warmed() -> (RobotEkf, u64) {
    let mut ekf = RobotEkf::new(EkfConfig::new(WHEEL_BASE_M)).unwrap();
    ekf.add_odometry(odom(0)).unwrap();
    ekf.add_vision(vision(0)).unwrap();
    let mut t = 0;
    for k in 1..=200u64 {
        t = k * ODOM_NS;
        ekf.add_odometry(odom(t)).unwrap();
        if k % 3 == 0 {
            ekf.add_vision(vision(t + 1_000_000)).unwrap();
        }
    }
    (ekf, t + ODOM_NS)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ekf");

    let (mut ekf, mut t) = warmed();
    g.bench_function("odometry reading (on time)", |b| {
        b.iter(|| {
            ekf.add_odometry(black_box(odom(t))).unwrap();
            t += ODOM_NS;
        })
    });

    let (mut ekf, mut t) = warmed();
    g.bench_function("vision pose (on time)", |b| {
        b.iter(|| {
            ekf.add_vision(black_box(vision(t))).unwrap();
            t += 1;
        })
    });

    // Each iteration: one odometry reading, and one vision pose captured 200 ms earlier (it
    // is inserted 20 odometry readings back and everything after it is replayed).
    let (mut ekf, mut t) = warmed();
    g.bench_function("odometry + vision 200 ms late (replay)", |b| {
        b.iter(|| {
            ekf.add_odometry(odom(t)).unwrap();
            let out = ekf
                .add_vision(black_box(vision(t - 200_000_000 + 500_000)))
                .unwrap();
            black_box(out);
            t += ODOM_NS;
        })
    });

    let (ekf, t) = warmed();
    g.bench_function("prediction 33 ms ahead", |b| {
        b.iter(|| black_box(ekf.predict(black_box(t + 33_000_000)).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
