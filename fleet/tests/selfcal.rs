//! The self-calibration from the robots (`fleet::selfcal`): cameras perturbed from the truth
//! (or with no extrinsics at all) adjusted from synthetic views of robots standing anywhere in
//! a ring of cameras, one camera fixed.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::selfcal_scene::{camera_ring, perturbed, selfcal_captures};
use fleet::selfcal::{Adjustment, Capture, SelfcalError, adjust, bundle::rotation_angle_rad};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;
use schemas::scenario::Scenario;

/// The perturbation of the measurement: 2 cm and 0.5°.
const SHIFT_M: f64 = 0.02;
const TURN_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;
/// Centroid noise: what the detector reaches on rendered frames (BENCHMARKS.md).
const SIGMA_PX: f64 = 0.05;

fn designs() -> Vec<BeaconDesign> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/scenarios/demo.toml");
    Scenario::load(std::path::Path::new(path))
        .unwrap()
        .beacon_registry()
        .designs
}

/// Captures of two robots anywhere in the middle 3 × 3 m of a ring of four cameras.
fn scene(captures: usize, seed: u64) -> (Vec<Camera>, Vec<BeaconDesign>, Vec<Capture>) {
    let truth = camera_ring(4, 4.5, 2.6);
    let designs: Vec<BeaconDesign> = designs().into_iter().take(2).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses: Vec<Vec<[f64; 3]>> = (0..captures)
        .map(|_| {
            (0..designs.len())
                .map(|_| {
                    [
                        rng.random_range(-1.5..1.5),
                        rng.random_range(-1.5..1.5),
                        rng.random_range(-3.1..3.1),
                    ]
                })
                .collect()
        })
        .collect();
    let caps = selfcal_captures(&truth, &designs, &poses, SIGMA_PX, &mut rng);
    (truth, designs, caps)
}

fn start_from(truth: &[Camera], seed: u64) -> Vec<Camera> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    truth
        .iter()
        .enumerate()
        .map(|(i, c)| {
            if i == 0 {
                c.clone()
            } else {
                perturbed(c, SHIFT_M, TURN_RAD, &mut rng)
            }
        })
        .collect()
}

/// Each camera's centre error (m) and rotation error (rad) against the truth.
fn errors(adj: &Adjustment, truth: &[Camera]) -> Vec<(f64, f64)> {
    adj.cameras
        .iter()
        .zip(truth)
        .map(|(r, t)| {
            let (a, b) = (
                r.camera.camera_from_world.unwrap(),
                t.camera_from_world.unwrap(),
            );
            let centre = (a.inverse() * Point3::origin() - b.inverse() * Point3::origin()).norm();
            (
                centre,
                rotation_angle_rad(&(a.rotation * b.rotation.inverse())),
            )
        })
        .collect()
}

/// Camera `i` is within 1 mm and 0.01° of the truth.
fn assert_recovered(adj: &Adjustment, truth: &[Camera], i: usize) {
    let (de, dr) = errors(adj, truth)[i];
    let name = &adj.cameras[i].camera.name;
    assert!(de < 1e-3, "{name}: centre {:.3} mm off", de * 1e3);
    assert!(
        dr.to_degrees() < 0.01,
        "{name}: rotation {:.4}° off",
        dr.to_degrees()
    );
}

#[test]
fn perturbed_cameras_come_back_to_the_truth_within_their_reported_uncertainty() {
    let (truth, designs, captures) = scene(200, 1);
    let start = start_from(&truth, 2);
    let adj = adjust(&start, &designs, &[0], &captures).unwrap();
    for (i, ((c, r), (de, _))) in adj
        .cameras
        .iter()
        .zip(&start)
        .zip(errors(&adj, &truth))
        .enumerate()
    {
        if c.fixed {
            assert_eq!(c.camera.camera_from_world, r.camera_from_world);
            continue;
        }
        let sd = c.centre_std_m().unwrap();
        // From 2 cm and 0.5° to a fraction of a millimetre and of a hundredth of a degree.
        assert_recovered(&adj, &truth, i);
        assert!(
            de < 5.0 * sd.norm(),
            "{}: centre {:.3} mm off, σ {:.3} mm",
            c.camera.name,
            de * 1e3,
            sd.norm() * 1e3
        );
        assert!(
            c.rms_px < 3.0 * SIGMA_PX,
            "{}: RMS {} px",
            c.camera.name,
            c.rms_px
        );
    }
    assert!(
        (0.5..2.0).contains(&adj.variance_factor),
        "variance factor {}",
        adj.variance_factor
    );
}

#[test]
fn a_camera_without_extrinsics_is_placed_from_the_robots_it_sees() {
    let (truth, designs, captures) = scene(150, 3);
    let mut start = start_from(&truth, 4);
    start[2].camera_from_world = None;
    let adj = adjust(&start, &designs, &[0], &captures).unwrap();
    assert!(adj.cameras[2].placed_from_robots);
    assert_recovered(&adj, &truth, 2);
}

#[test]
fn a_camera_without_extrinsics_or_robot_names_is_placed_by_consensus() {
    let (truth, designs, mut captures) = scene(150, 13);
    let mut start = start_from(&truth, 14);
    start[3].camera_from_world = None;
    for k in &mut captures {
        for v in &mut k.views {
            if v.camera == 3 {
                v.robot = None;
            }
        }
    }
    let adj = adjust(&start, &designs, &[0], &captures).unwrap();
    assert!(adj.cameras[3].placed_from_robots);
    assert!(adj.cameras[3].views > 100, "{} views", adj.cameras[3].views);
    assert_recovered(&adj, &truth, 3);
}

#[test]
fn views_without_a_robot_name_are_named_by_where_the_robots_project() {
    let (truth, designs, mut captures) = scene(150, 5);
    // Views of robots no other camera saw then have no robot to be named after.
    let alone = captures
        .iter()
        .flat_map(|k| {
            k.views.iter().filter(|v| {
                v.camera == 1 && !k.views.iter().any(|o| o.camera != 1 && o.robot == v.robot)
            })
        })
        .count();
    for k in &mut captures {
        for v in &mut k.views {
            if v.camera == 1 {
                v.robot = None;
            }
        }
    }
    let start = start_from(&truth, 6);
    let adj = adjust(&start, &designs, &[0], &captures).unwrap();
    assert_eq!(
        adj.unnamed_views, alone,
        "every unnamed view another camera's robot explains is named"
    );
    assert_recovered(&adj, &truth, 1);
}

#[test]
fn views_of_look_alikes_are_left_out() {
    let (truth, designs, mut captures) = scene(150, 7);
    // Ten views of camera 2 where one disc is a reflection 12 px away.
    let mut spoiled = 0;
    for k in captures.iter_mut().step_by(7) {
        if let Some(v) = k.views.iter_mut().find(|v| v.camera == 2) {
            v.elements[1].pixel.x += 12.0;
            spoiled += 1;
        }
        if spoiled == 10 {
            break;
        }
    }
    assert_eq!(spoiled, 10);
    let start = start_from(&truth, 8);
    let adj = adjust(&start, &designs, &[0], &captures).unwrap();
    assert!(
        adj.cameras[2].dropped_views >= 10,
        "{} views of camera 2 dropped",
        adj.cameras[2].dropped_views
    );
    assert_recovered(&adj, &truth, 2);
}

#[test]
fn a_camera_no_capture_links_to_the_fixed_one_is_named() {
    let (truth, designs, mut captures) = scene(100, 9);
    // Camera 4 keeps only the robots no other camera saw at that instant: none.
    for k in &mut captures {
        let others: Vec<(usize, Option<usize>)> = k
            .views
            .iter()
            .filter(|v| v.camera != 3)
            .map(|v| (v.camera, v.robot))
            .collect();
        k.views
            .retain(|v| v.camera != 3 || !others.iter().any(|(_, r)| *r == v.robot));
    }
    let start = start_from(&truth, 10);
    match adjust(&start, &designs, &[0], &captures) {
        Err(e @ SelfcalError::NotLinked { .. }) => {
            let text = e.to_string();
            assert!(text.contains("c4") && text.contains("c1"), "{text}");
            assert!(!text.contains("c2") && !text.contains("c3"), "{text}");
        }
        other => panic!("expected NotLinked, got {other:?}"),
    }
}

#[test]
fn refuses_no_fixed_camera_and_a_centroid_that_is_not_a_number() {
    let (truth, designs, mut captures) = scene(20, 11);
    assert_eq!(
        adjust(&truth, &designs, &[], &captures),
        Err(SelfcalError::NoFixedCamera)
    );
    captures[3].views[0].elements[2].pixel.y = f64::NAN;
    let err = adjust(&truth, &designs, &[0], &captures).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("capture 4") && text.contains("disc C"),
        "{text}"
    );
}
