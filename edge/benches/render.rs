//! Render speed of the simulated camera: one 768×576 frame of the paper's camera with four
//! robots' beacons in view (16 discs), at the default sensor settings. Budget: 4 cameras at
//! 30 Hz on one core = 120 frames/s = 8.3 ms per frame.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use edge::sim::{Disc, RenderSettings, SimCamera, Spot, beacon_discs};
use nalgebra::{Point3, Vector3};
use schemas::beacon::t_design;
use schemas::camera::{Camera, Distortion, Intrinsics, look_at};
use schemas::messages::Pose2;

fn paper_camera() -> Camera {
    let intrinsics = Intrinsics {
        fx: 988.0,
        fy: 1024.0,
        cx: 383.5,
        cy: 287.5,
        distortion: Distortion {
            k1: -0.25,
            k2: 0.12,
            p1: 0.0008,
            p2: -0.0005,
            k3: 0.0,
        },
    };
    let pose = look_at(
        &Point3::new(-1.8, 1.8, 2.6),
        &Point3::new(1.0, -1.0, 0.3),
        &Vector3::z(),
    )
    .unwrap();
    Camera::new("c1", 768, 576, intrinsics).with_pose(pose)
}

fn four_robots() -> Vec<Disc> {
    let poses = [
        (0.5, -0.5, 0.0),
        (1.5, -1.5, 1.0),
        (2.5, -0.5, 2.0),
        (1.0, -2.5, -1.0),
    ];
    poses
        .iter()
        .enumerate()
        .flat_map(|(i, &(x, y, yaw))| {
            let design = t_design(&format!("r{i}"), 0.10 + 0.02 * i as f64, 0.06, 0.30);
            beacon_discs(
                &design,
                &Pose2 {
                    x_m: x,
                    y_m: y,
                    yaw_rad: yaw,
                },
                0.3,
                0.2,
                400.0,
            )
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let camera = paper_camera();
    let settings = RenderSettings {
        spots: vec![Spot {
            centre_world: Point3::new(1.0, -2.0, 0.0),
            normal_world: Vector3::z_axis(),
            radius_m: 0.4,
            level: 60.0,
        }],
        ..RenderSettings::default()
    };
    let sim = SimCamera::new(&camera, &settings).unwrap();
    let discs = four_robots();
    let mut seed = 0u64;
    c.bench_function("render_768x576_16_discs_noise", |b| {
        b.iter(|| {
            seed += 1;
            sim.render(&discs, seed).unwrap()
        })
    });
    c.bench_function("signal_768x576_16_discs_no_noise", |b| {
        b.iter(|| sim.signal(&discs).unwrap())
    });
    c.bench_function("sim_camera_new_with_spot", |b| {
        b.iter(|| SimCamera::new(&camera, &settings).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
