//! Calibration cost (BENCHMARKS.md, "Calibration"): finding and ordering the target's dots in a
//! rendered 768×576 lab frame, intrinsics from 12 views of 72 dots, and one placement (eq. 5).
//! `cargo bench -p edge --bench calib`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    missing_debug_implementations
)]

#[path = "../tests/calib_common/mod.rs"]
mod calib_common;

use calib_common::*;
use criterion::{Criterion, criterion_group, criterion_main};
use edge::calib::{IntrinsicsOptions, calibrate_intrinsics, detect_target, place_camera};
use edge::detect::FrameView;
use nalgebra::Point3;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let cam = truth();
    let lab = lab_pattern();
    let poses = lab_poses(&cam, &lab, 20.0);
    let frames: Vec<_> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| render_lab(&cam, &lab, p, i as u64))
        .collect();
    let views: Vec<_> = frames.iter().map(|f| detect(f, &lab)).collect();
    let options = IntrinsicsOptions::default();

    let site = site_pattern();
    let survey = standing_target(Point3::new(4.0, 0.3, 1.2), -std::f64::consts::FRAC_PI_2);
    let mid = survey * middle(&site);
    let placed = looking(
        &cam,
        mid + (Point3::new(0.2, 1.0, 2.5) - mid).normalize() * 4.0,
        mid,
    );
    let site_view = detect(&render(&placed, &site, &survey, 1), &site);

    let mut g = c.benchmark_group("calib");
    g.bench_function("detect_target 768x576, 72 dots", |b| {
        let frame = FrameView::from(&frames[1]);
        b.iter(|| detect_target(black_box(&frame), &lab).unwrap())
    });
    g.bench_function("calibrate_intrinsics 12 views x 72 dots", |b| {
        b.iter(|| calibrate_intrinsics(&lab, black_box(&views), 768, 576, &options).unwrap())
    });
    g.bench_function("place_camera 42 dots", |b| {
        b.iter(|| place_camera(&cam.intrinsics, &site, black_box(&site_view), &survey).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
