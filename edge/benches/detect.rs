//! Detection speed (BENCHMARKS.md, "Detection"): the default and the paper's pipeline on a full
//! 768×576 frame with three beacons and five bright spots, the default on a cluttered one (a
//! ramp, vignetting, eight spots) and on a 64×64 window of interest around one beacon. `cargo bench -p edge --bench detect`.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    missing_debug_implementations
)]

#[path = "../tests/detect_common/mod.rs"]
mod detect_common;

use criterion::{Criterion, criterion_group, criterion_main};
use edge::detect::{DetectConfig, FrameView, detect_beacons};
use schemas::messages::PixelWindow;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let (cam, img, truth) = detect_common::bench_scene();
    let reg = detect_common::three_designs();
    let frame = FrameView::from(&img);
    let default = DetectConfig::default();
    let paper = DetectConfig::paper();
    let found = detect_beacons(&frame, &reg, Some(&cam), &[], &default).unwrap();
    assert_eq!(
        found.beacons.len(),
        3,
        "the benchmark frame must hold three beacons"
    );

    // 64×64 around robot r1's C.
    let c0 = truth[0].1[2];
    let (u0, v0) = (
        (c0.x as u32).saturating_sub(32),
        (c0.y as u32).saturating_sub(32),
    );
    let window = PixelWindow {
        u_min_px: u0,
        v_min_px: v0,
        u_max_px: u0 + 64,
        v_max_px: v0 + 64,
    };
    let in_window = detect_beacons(&frame, &reg, Some(&cam), &[window], &default).unwrap();
    assert_eq!(in_window.beacons.len(), 1, "the window must hold robot r1");

    c.bench_function(
        "detect full frame 768x576, 3 beacons + spots (default)",
        |b| b.iter(|| detect_beacons(black_box(&frame), &reg, Some(&cam), &[], &default).unwrap()),
    );
    c.bench_function("detect window 64x64 (default)", |b| {
        b.iter(|| detect_beacons(black_box(&frame), &reg, Some(&cam), &[window], &default).unwrap())
    });
    // The cluttered frame: the same camera, a 40-level ramp across it, 30 % vignetting, noise
    // σ 2.5, blur σ 1.0, the three robots and eight lamps, reflections and cut sun spots.
    let cluttered = detect_common::cluttered_frame(&cam);
    let cluttered_frame = FrameView::new(cam.width, cam.height, &cluttered).unwrap();
    let found = detect_beacons(&cluttered_frame, &reg, Some(&cam), &[], &default).unwrap();
    assert!(
        found.beacons.len() >= 2,
        "the cluttered frame must hold two beacons or more"
    );
    c.bench_function(
        "detect full frame 768x576, ramp + vignetting + 8 spots (default)",
        |b| {
            b.iter(|| {
                detect_beacons(black_box(&cluttered_frame), &reg, Some(&cam), &[], &default)
                    .unwrap()
            })
        },
    );
    c.bench_function("detect full frame 768x576 (paper: Prewitt + Otsu)", |b| {
        b.iter(|| detect_beacons(black_box(&frame), &reg, Some(&cam), &[], &paper).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
