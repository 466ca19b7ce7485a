//! The second look (`edge::detect::faint`): a far T whose discs stand only a few noise
//! deviations above their background, so that the frame's threshold finds some of its discs
//! and not the others, is still found with paper test 2's calibrated camera C1; and a frame of
//! noise alone gives it nothing to complete.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod detect_common;

use std::path::Path;

use detect_common::{Light, NoiseTable, PxDisc, beacon_px_discs, expose, signal_ss, three_designs};
use edge::detect::{DetectConfig, FrameView, detect_beacons, segment};
use schemas::camera::Camera;
use schemas::scenario::Scenario;

fn camera() -> Camera {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/paper-test2.toml");
    Scenario::load(&path).unwrap().camera("C1").unwrap().clone()
}

/// Noise σ 2.5, blur σ 0.9, an even background: the frame threshold stands 15 levels above it.
const LIGHT: Light = Light {
    ambient: 30.0,
    ramp: 0.0,
    ramp_angle: 0.0,
    vignetting: 0.0,
    noise_sigma: 2.5,
    blur_sigma: 0.9,
};

/// Robot r2 seen far down the room by C1: its discs under a pixel across their narrowest.
fn far_discs(cam: &Camera, level: f64) -> [PxDisc; 4] {
    let reg = three_designs();
    let discs = beacon_px_discs(cam, &reg.designs[1], 0.6, -3.5, 2.4, level);
    let narrowest = discs
        .iter()
        .map(|d| 2.0 * d.semi_a.min(d.semi_b))
        .fold(f64::INFINITY, f64::min);
    assert!(
        narrowest < 1.5,
        "the T's discs are {narrowest:.2} px across"
    );
    discs
}

/// How many of `discs` the frame's threshold finds as discs (a disc blob within 1 px).
fn discs_found_by_the_threshold(frame: &FrameView<'_, u8>, discs: &[PxDisc]) -> usize {
    let config = DetectConfig::default();
    let (blobs, _) = segment(frame, &[], &config);
    discs
        .iter()
        .filter(|d| {
            blobs
                .iter()
                .any(|b| config.is_disc(b) && (b.centroid - d.centre).norm() < 1.0)
        })
        .count()
}

#[test]
fn a_far_t_whose_discs_the_threshold_finds_only_in_part_is_completed() {
    let cam = camera();
    let reg = three_designs();
    let noise = NoiseTable::new(7);
    let (w, h) = (cam.width, cam.height);
    // Dim LEDs: the discs' peaks (without noise) stand 7–8 noise deviations above the
    // background, and the frame's threshold 6: noise decides how many of their pixels cross it.
    let discs = far_discs(&cam, 75.0);
    let signal = signal_ss(w, h, &discs, LIGHT.blur_sigma, 4);
    let (mut partial, mut completed) = (0, 0);
    for seed in 0..60 {
        let data = expose(w, h, &signal, &LIGHT, &noise, seed);
        let frame = FrameView::new(w, h, &data).unwrap();
        let seen = discs_found_by_the_threshold(&frame, &discs);
        if seen == 4 {
            continue;
        }
        partial += 1;
        let result =
            detect_beacons(&frame, &reg, Some(&cam), &[], &DetectConfig::default()).unwrap();
        // Never a T other than the robot's.
        for b in &result.beacons {
            assert!(
                b.robot.as_deref().is_none_or(|r| r == "r2")
                    && (0..4).all(|k| (b.elements[k].centroid - discs[k].centre).norm() < 2.0),
                "frame {seed}: a false T {b:?}"
            );
        }
        completed += (!result.beacons.is_empty()) as usize;
    }
    println!(
        "{partial} frames with fewer than four discs over the threshold: {completed} T's found"
    );
    assert!(partial >= 20, "only {partial} frames hid a disc");
    assert!(
        completed * 10 >= partial * 9,
        "{completed} of {partial} T's found"
    );
}

#[test]
fn the_second_look_finds_no_t_in_noise() {
    let cam = camera();
    let reg = three_designs();
    let noise = NoiseTable::new(8);
    let (w, h) = (cam.width, cam.height);
    let signal = vec![0.0_f32; (w * h) as usize];
    let noisy = Light {
        noise_sigma: 3.0,
        ..LIGHT
    };
    for seed in 0..20 {
        let data = expose(w, h, &signal, &noisy, &noise, seed);
        let frame = FrameView::new(w, h, &data).unwrap();
        let result =
            detect_beacons(&frame, &reg, Some(&cam), &[], &DetectConfig::default()).unwrap();
        assert!(
            result.beacons.is_empty(),
            "frame {seed}: {:?}",
            result.beacons
        );
    }
}
