//! The lighting of the paper's Fig. 17 on frames of the simulated camera (`edge::sim`):
//! artificial light, low light, sunlight and bright spots, three robots in view. Every robot is
//! found and named, every element within 4σ of
//! its projected centre (σ from its own covariance, and never more than 0.4 px), nothing else reported.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::needless_range_loop)]

mod detect_common;

use detect_common::{bright_spots, floor_spot, lighting_camera, three_designs};
use edge::detect::{DetectConfig, FrameView, detect_beacons};
use edge::sim::{RenderSettings, SimCamera, beacon_discs};
use schemas::geometry::Pose2;

fn check(settings: RenderSettings, radiance: f64, seed: u64) {
    let cam = lighting_camera();
    let reg = three_designs();
    let robots = [
        ("r1", 2.5, 0.0, 0.3),
        ("r2", 3.2, 0.9, 2.0),
        ("r3", 2.0, -0.6, -1.2),
    ];
    let sim = SimCamera::new(&cam, &settings).unwrap();
    let mut discs = Vec::new();
    let mut truth = Vec::new();
    for &(id, x, y, yaw) in &robots {
        let pose = Pose2 {
            x_m: x,
            y_m: y,
            yaw_rad: yaw,
        };
        let d = beacon_discs(reg.get(id).unwrap(), &pose, 0.0, 0.0, radiance);
        truth.push((id, d.map(|disc| cam.project(&disc.centre_world).unwrap())));
        discs.extend(d);
    }
    let img = sim.render(&discs, seed).unwrap();
    let frame = FrameView::from(&img);
    let r = detect_beacons(&frame, &reg, Some(&cam), &[], &DetectConfig::default()).unwrap();
    assert_eq!(
        r.beacons.len(),
        3,
        "{:#?}",
        r.beacons.iter().map(|b| &b.robot).collect::<Vec<_>>()
    );
    for (id, centres) in &truth {
        let b = r
            .beacons
            .iter()
            .find(|b| b.robot.as_deref() == Some(*id))
            .unwrap();
        for k in 0..4 {
            // Within 4 σ of its own covariance (plus 0.05 px of model bias: the projected centre
            // is not exactly the centroid of the disc's image).
            let e = &b.elements[k];
            let err = (e.centroid - centres[k]).norm();
            let bound = 0.05 + 4.0 * e.sigma_px();
            assert!(
                err < bound.min(0.4),
                "{id} element {k}: {err} px, σ {} px",
                e.sigma_px()
            );
        }
    }
}

#[test]
fn artificial_light() {
    let s = RenderSettings {
        ambient: 30.0,
        read_noise_sigma: 2.0,
        ..RenderSettings::default()
    };
    check(s, 400.0, 1);
}

#[test]
fn low_light_with_dim_leds() {
    let s = RenderSettings {
        ambient: 4.0,
        read_noise_sigma: 1.0,
        ..RenderSettings::default()
    };
    check(s, 90.0, 2);
}

#[test]
fn sunlight_bright_background_and_strong_noise() {
    let s = RenderSettings {
        ambient: 150.0,
        read_noise_sigma: 3.0,
        blur_sigma_px: 1.0,
        spots: vec![floor_spot(4.0, -1.2, 0.6, 60.0)],
        ..RenderSettings::default()
    };
    check(s, 400.0, 3);
}

#[test]
fn bright_spots_and_reflections() {
    let s = RenderSettings {
        ambient: 20.0,
        read_noise_sigma: 2.0,
        spots: bright_spots(),
        ..RenderSettings::default()
    };
    check(s, 400.0, 4);
}

#[test]
fn direct_sun_ambient_two_hundred_leaves_the_leds_fifty_five_levels() {
    // The LEDs clip at 255 over a background of 200: the contrast left is 55 grey levels.
    let s = RenderSettings {
        ambient: 200.0,
        read_noise_sigma: 3.0,
        blur_sigma_px: 0.8,
        ..RenderSettings::default()
    };
    check(s, 400.0, 5);
}
