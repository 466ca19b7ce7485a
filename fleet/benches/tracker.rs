//! The fleet's CPU per observation as robots and cameras grow: the estimator with R
//! robots seen by C cameras (each robot by two of them, as in the paper's rooms), fed one
//! trigger's observations; the figure is per observation (one camera's frame report).
//!
//! `cargo bench -p fleet --bench tracker -- --warm-up-time 1 --measurement-time 3`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use fleet::estimator::{Estimator, EstimatorConfig, Now};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use schemas::beacon::{BeaconDesign, t_design};
use schemas::camera::Camera;
use schemas::messages::{Observation, Odometry};
use synthetic::{camera, observation};

#[path = "../tests/common/synthetic.rs"]
#[allow(dead_code)]
mod synthetic;

const PERIOD_NS: u64 = 33_333_333;

/// C cameras in rooms of 4 m along x, two per room facing each other across it; R robots
/// spread over the rooms, each in view of its room's two cameras.
fn fleet(robots: usize, cameras: usize) -> (Vec<Camera>, Vec<(BeaconDesign, [f64; 3])>) {
    let rooms = cameras / 2;
    let mut cams = Vec::new();
    for r in 0..rooms {
        let x0 = r as f64 * 10.0;
        cams.push(camera(
            &format!("c{}", 2 * r),
            [x0 - 1.8, 1.8, 2.6],
            [x0 + 1.2, -1.2, 0.0],
        ));
        cams.push(camera(
            &format!("c{}", 2 * r + 1),
            [x0 + 1.1, -4.4, 2.6],
            [x0 + 1.2, -1.0, 0.0],
        ));
    }
    let mut rs = Vec::new();
    for i in 0..robots {
        let room = i % rooms;
        let slot = i / rooms;
        // designs differ by 2 cm steps in the stem and the bar (told apart by shape)
        let d = t_design(
            &format!("r{i}"),
            0.08 + 0.02 * (i % 8) as f64,
            0.05 + 0.02 * ((i / 8) % 8) as f64,
            0.30,
        );
        let x = room as f64 * 10.0 + 0.4 + 0.25 * (slot % 8) as f64;
        let y = -0.3 - 0.25 * (slot / 8) as f64;
        rs.push((d, [x, y, 0.1 * i as f64]));
    }
    (cams, rs)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("tracker_per_observation");
    for &(robots, cameras) in &[(10, 4), (50, 16), (200, 32), (200, 4), (10, 32)] {
        let (cams, rs) = fleet(robots, cameras);
        let mut estimator = Estimator::new(EstimatorConfig::default());
        for cam in &cams {
            estimator.add_camera(cam.clone()).unwrap();
        }
        for (d, _) in &rs {
            estimator.add_robot(d.clone(), 0.35).unwrap();
        }
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let poses: Vec<(&BeaconDesign, [f64; 3])> = rs.iter().map(|(d, p)| (d, *p)).collect();
        // Observations of 30 triggers, made once.
        let triggers: Vec<Vec<Observation>> = (0..30u64)
            .map(|k| {
                let stamp = 1_000_000_000 + k * PERIOD_NS;
                cams.iter()
                    .map(|cam| observation(cam, stamp, &poses, 0.05, &mut rng))
                    .collect()
            })
            .collect();
        let per_trigger = cams.len() as u64;
        g.throughput(Throughput::Elements(per_trigger));
        let mut k: u64 = 0;
        g.bench_with_input(
            BenchmarkId::from_parameter(format!("{robots}r_{cameras}c")),
            &triggers,
            |b, triggers| {
                b.iter(|| {
                    // one trigger: every camera's report, plus each robot's odometry
                    let obs = &triggers[(k % 30) as usize];
                    let shift = (k / 30) * 30 * PERIOD_NS;
                    let stamp = obs[0].stamp_ns + shift;
                    let now = Now {
                        clock_ns: stamp + 2_000_000,
                        wall_ns: stamp + 2_000_000,
                    };
                    for (d, _) in &rs {
                        let odo = Odometry {
                            robot: d.robot.clone(),
                            seq: k + 1,
                            stamp_ns: stamp,
                            left_m: 0.0,
                            right_m: 0.0,
                        };
                        let _ = estimator.on_odometry(&odo, now.clock_ns);
                    }
                    for o in obs {
                        let mut o = o.clone();
                        o.stamp_ns += shift;
                        black_box(estimator.on_observation(o, now));
                    }
                    k += 1;
                })
            },
        );
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
