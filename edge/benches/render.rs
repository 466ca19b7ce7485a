//! Render speed of the simulated camera. Budget: four cameras at 30 Hz on one core,
//! i.e. one trigger of four 768×576 frames in under 33.3 ms (8.3 ms per frame).
//!
//! - `trigger_4_cameras_demo`: `SimWorld::render_all` on `deploy/scenarios/demo.toml` (the
//!   paper's building, four cameras, four robots moving at 0.3 m/s, window, floor reflection
//!   and lamp, default sensor noise): the figure the budget is about.
//! - `frame_c1_16_discs`: one frame of C1 with four robots in its view, then its parts: the
//!   noise-free signal and the noise + quantisation pass of that signal (`quantise`, which
//!   `SimCamera::render` does not use: it noises the cached background and redoes only the
//!   discs' pixels).
//! - `frame_{camera}_no_robots`: each camera's frame with nothing in view (the fixed cost of a
//!   frame: noise and quantisation over the background).
//!
//! The machine is shared, so wall-clock times swing with its load. To get CPU time per
//! iteration, run one benchmark in profile mode under `perf stat` and divide its task-clock by
//! the iteration count printed at the end:
//! `perf stat -e task-clock target/release/deps/render-* --bench trigger --profile-time 10`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicU64, Ordering};

use std::path::Path;

use criterion::{Criterion, criterion_group};
use edge::sim::render::quantise;
use edge::sim::{RobotView, SimWorld};
use schemas::geometry::Pose2;
use schemas::scenario::Scenario;

fn demo() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/demo.toml");
    Scenario::load(&path).unwrap()
}

/// Four robots in the room, all in C1's view, moving (motion blur on).
fn four_in_c1(s: &Scenario) -> Vec<(String, RobotView)> {
    let poses = [
        (0.5, -0.5, 0.0),
        (1.5, -1.5, 1.0),
        (2.5, -0.5, 2.0),
        (1.0, -2.5, -1.0),
    ];
    s.robots
        .iter()
        .zip(poses)
        .map(|(r, (x, y, yaw))| {
            (
                r.id.clone(),
                RobotView {
                    pose: Pose2 {
                        x_m: x,
                        y_m: y,
                        yaw_rad: yaw,
                    },
                    v_mps: 0.3,
                    omega_rad_s: 0.2,
                },
            )
        })
        .collect()
}

/// Iterations run by each benchmark, printed at exit (for CPU time per iteration).
static ITERATIONS: [AtomicU64; 4] = [const { AtomicU64::new(0) }; 4];

fn count(i: usize) {
    ITERATIONS[i].fetch_add(1, Ordering::Relaxed);
}

fn bench(c: &mut Criterion) {
    let scenario = demo();
    let world = SimWorld::new(&scenario).unwrap();
    let robots = four_in_c1(&scenario);
    assert_eq!(world.visible_discs(0, &robots).unwrap().len(), 16);
    let mut seq = 0u64;
    c.bench_function("trigger_4_cameras_demo", |b| {
        b.iter(|| {
            seq += 1;
            count(0);
            world.render_all(seq, &robots).unwrap()
        })
    });
    c.bench_function("frame_c1_16_discs", |b| {
        b.iter(|| {
            seq += 1;
            count(1);
            world.render(0, seq, &robots).unwrap()
        })
    });
    let discs = world.visible_discs(0, &robots).unwrap();
    let camera = &world.cameras()[0];
    c.bench_function("frame_c1_16_discs_signal_only", |b| {
        b.iter(|| {
            count(2);
            camera.signal(&discs).unwrap()
        })
    });
    let signal = camera.signal(&discs).unwrap();
    c.bench_function("frame_c1_noise_and_quantise", |b| {
        b.iter(|| {
            seq += 1;
            count(3);
            quantise(&signal, camera.settings(), seq)
        })
    });
    // Each camera's frame with no robot in it: the readout's fixed cost (background, noise,
    // quantisation), which depends on how much of the background the spots cover.
    for (index, cam) in world.cameras().iter().enumerate() {
        let name = format!("frame_{}_no_robots", cam.camera().name);
        c.bench_function(&name, |b| {
            b.iter(|| {
                seq += 1;
                world.render(index, seq, &[]).unwrap()
            })
        });
    }
    c.bench_function("sim_world_new_demo", |b| {
        b.iter(|| SimWorld::new(&scenario).unwrap())
    });
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    let names = [
        "trigger_4_cameras_demo",
        "frame_c1_16_discs",
        "signal_only",
        "noise_and_quantise",
    ];
    for (name, n) in names.iter().zip(&ITERATIONS) {
        eprintln!("iterations {name}: {}", n.load(Ordering::Relaxed));
    }
}
