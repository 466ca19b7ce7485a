//! Detection speed (BENCHMARKS.md, "Detection"): the default and the paper's pipeline on a full
//! 768×576 frame with three beacons and five bright spots, the default on a cluttered one (a
//! ramp, vignetting, eight spots), on the demo's camera C2 (a lit window's glow) and on a
//! 64×64 window of interest around one beacon. `cargo bench -p edge --bench detect`.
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
    // The demo's C2 at the robots' start: a lit window's glow over part of the frame, three
    // robots (`tests/detect_glow.rs`).
    let (glow_cam, glow, glow_reg, glow_config) = demo_c2();
    let glow_frame = FrameView::new(glow.width(), glow.height(), glow.as_raw()).unwrap();
    c.bench_function(
        "detect full frame 768x576, demo C2: a lit window's glow (default)",
        |b| {
            b.iter(|| {
                detect_beacons(
                    black_box(&glow_frame),
                    &glow_reg,
                    Some(&glow_cam),
                    &[],
                    &glow_config,
                )
                .unwrap()
            })
        },
    );
}

/// The demo's camera C2, its first frame at the robots' start poses, the robots' designs and
/// the edge's detector settings for the scenario.
fn demo_c2() -> (
    schemas::camera::Camera,
    image::GrayImage,
    schemas::beacon::BeaconRegistry,
    DetectConfig,
) {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/demo.toml");
    let s = schemas::scenario::Scenario::load(&path).unwrap();
    let world = edge::sim::SimWorld::new(&s).unwrap();
    let c2 = world.camera_index("C2").unwrap();
    let frame = world.render(c2, 0, &world.start_views()).unwrap();
    let registry = schemas::beacon::BeaconRegistry {
        designs: s.robots.iter().map(|r| r.beacon.clone()).collect(),
    };
    (
        world.cameras()[c2].camera().clone(),
        frame,
        registry,
        edge::config::detect_config(&s),
    )
}

criterion_group!(benches, bench);
criterion_main!(benches);
