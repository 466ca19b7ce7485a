//! Cost of one robot's pose from its four discs (`fleet::localize::locate`): the fleet's CPU
//! per robot per trigger instant, for each method and camera count.
//!
//! Run: `cargo bench -p fleet --bench localize -- --warm-up-time 1 --measurement-time 3`

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use fleet::localize::{BeaconView, Centroid, Method, locate};
use nalgebra::{Point2, Point3};
use schemas::beacon::t_design;
use synthetic::camera;

#[path = "../tests/common/synthetic.rs"]
#[allow(dead_code)]
mod synthetic;

fn bench(c: &mut Criterion) {
    // Cameras C1–C3 of the paper's §6 at f = 988 px, aimed at the robot's side of the room.
    let cams: Vec<_> = [
        ("c1", [-1.8, 1.8, 2.6]),
        ("c2", [1.1, -4.4, 2.6]),
        ("c3", [4.8, -1.3, 2.5]),
    ]
    .iter()
    .map(|(name, centre)| camera(name, *centre, [1.2, -1.0, 0.3]))
    .collect();
    let design = t_design("r1", 0.12, 0.07, 0.30);
    let (x, y, yaw) = (1.2_f64, -0.7_f64, 0.6_f64);
    let (s, co) = yaw.sin_cos();
    // Centroids off their exact projections by a few hundredths of a pixel, as measured.
    let views: Vec<BeaconView> = cams
        .iter()
        .enumerate()
        .map(|(k, cam)| BeaconView {
            camera: cam,
            elements: std::array::from_fn(|i| {
                let e = design.elements[i];
                let w = Point3::new(x + co * e.x - s * e.y, y + s * e.x + co * e.y, e.z);
                let px = cam.project(&w).unwrap();
                let jitter = 0.03 * (((k * 4 + i) as f64) * 1.7).sin();
                Centroid::isotropic(Point2::new(px.x + jitter, px.y - jitter), 0.05)
            }),
        })
        .collect();
    let mut g = c.benchmark_group("locate");
    for (name, n, method) in [
        ("default_2_cameras", 2, Method::Default),
        ("paper_2_cameras", 2, Method::Paper),
        ("default_3_cameras", 3, Method::Default),
        ("plane_1_camera", 1, Method::Plane),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| locate(black_box(&design), black_box(&views[..n]), method).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
