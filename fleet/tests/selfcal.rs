//! The self-calibration from the robots (`fleet::selfcal`): cameras perturbed from the truth
//! (or with no extrinsics at all) adjusted from synthetic views of robots standing anywhere in
//! a ring of cameras, one camera fixed.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::selfcal_scene::{camera_ring, perturbed, selfcal_captures};
use fleet::selfcal::{
    AdjustOptions, Adjustment, CameraResult, Capture, RefineIntrinsics, SelfcalError, adjust,
    adjust_with, bundle::rotation_angle_rad,
};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use schemas::beacon::{BeaconDesign, t_design};
use schemas::camera::{Camera, Intrinsics};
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

/// Robot poses anywhere in the middle 3 × 3 m, one entry per capture.
fn random_poses(captures: usize, robots: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<[f64; 3]>> {
    (0..captures)
        .map(|_| {
            (0..robots)
                .map(|_| {
                    [
                        rng.random_range(-1.5..1.5),
                        rng.random_range(-1.5..1.5),
                        rng.random_range(-3.1..3.1),
                    ]
                })
                .collect()
        })
        .collect()
}

/// `k` off as a rough calibration leaves it: fx 1 % long, cx 3 px right, k1 0.02 off.
fn intrinsics_off(k: &Intrinsics) -> Intrinsics {
    let mut off = *k;
    off.fx *= 1.01;
    off.cx += 3.0;
    off.distortion.k1 += 0.02;
    off
}

/// Robots of two beacon heights (0.3 m and 0.7 m): the discs are not on one plane.
fn two_heights() -> Vec<BeaconDesign> {
    vec![
        t_design("r1", 0.1, 0.06, 0.3),
        t_design("r2", 0.13, 0.085, 0.7),
    ]
}

/// The ring's cameras, c1 fixed and true, the others 2 cm and 0.5° off and c2's intrinsics
/// off too; captures of robots of `designs`.
fn intrinsics_scene(
    designs: &[BeaconDesign],
    captures: usize,
    seed: u64,
) -> (Vec<Camera>, Vec<Camera>, Vec<Capture>) {
    let truth = camera_ring(4, 4.5, 2.6);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let poses = random_poses(captures, designs.len(), &mut rng);
    let caps = selfcal_captures(&truth, designs, &poses, SIGMA_PX, &mut rng);
    let mut start = start_from(&truth, seed + 1);
    start[1].intrinsics = intrinsics_off(&truth[1].intrinsics);
    (truth, start, caps)
}

const REFINE_FREE: AdjustOptions = AdjustOptions {
    refine_intrinsics: RefineIntrinsics::Free,
};

/// `r`'s intrinsics are within `tolerance` (fx, cx in px; k1) of `truth`'s and within 5 σ.
fn assert_intrinsics_recovered(r: &CameraResult, truth: &Intrinsics, tolerance: [f64; 3]) {
    let k = &r.camera.intrinsics;
    let sd = r.intrinsics_std().expect("intrinsics refined");
    for (name, i, estimate, true_value, tol) in [
        ("fx", 0, k.fx, truth.fx, tolerance[0]),
        ("cx", 2, k.cx, truth.cx, tolerance[1]),
        ("k1", 4, k.distortion.k1, truth.distortion.k1, tolerance[2]),
    ] {
        let sd = sd[i].expect("estimated");
        let off = (estimate - true_value).abs();
        assert!(
            off < tol && off < 5.0 * sd,
            "{}: {name} {estimate} against {true_value} (σ {sd})",
            r.camera.name
        );
    }
}

#[test]
fn intrinsics_started_off_are_recovered_when_refined_and_spoil_the_pose_when_not() {
    let designs = two_heights();
    let (truth, start, captures) = intrinsics_scene(&designs, 300, 23);
    let held = adjust(&start, &designs, &[0], &captures).unwrap();
    let refined = adjust_with(&start, &designs, &[0], &captures, &REFINE_FREE).unwrap();
    let (de_held, dr_held) = errors(&held, &truth)[1];
    let (de, dr) = errors(&refined, &truth)[1];
    let c2 = &refined.cameras[1];
    let (k, t) = (&c2.camera.intrinsics, &truth[1].intrinsics);
    eprintln!(
        "held: centre {:.3} mm, rotation {:.4}°, RMS {:.3} px; refined: centre {:.3} mm, \
         rotation {:.4}°, RMS {:.3} px, fx {:+.3} px, cx {:+.3} px, k1 {:+.5}, σ {:?}",
        de_held * 1e3,
        dr_held.to_degrees(),
        held.cameras[1].rms_px,
        de * 1e3,
        dr.to_degrees(),
        c2.rms_px,
        k.fx - t.fx,
        k.cx - t.cx,
        k.distortion.k1 - t.distortion.k1,
        c2.intrinsics_std()
    );
    // From 9.9 px, 3 px and 0.02 off to within a pixel and a thousandth (σ: 0.13 px, 0.22 px,
    // 0.0009), every intrinsic estimated.
    assert_eq!(
        c2.intrinsics_estimated, [true; 8],
        "{:?}",
        c2.intrinsics_held
    );
    assert_intrinsics_recovered(c2, t, [0.5, 1.0, 3e-3]);
    assert!(c2.rms_px < 3.0 * SIGMA_PX, "RMS {} px", c2.rms_px);
    assert!(de < 1e-3, "centre {:.3} mm off", de * 1e3);
    assert!(
        dr.to_degrees() < 0.05,
        "rotation {:.4}° off",
        dr.to_degrees()
    );
    // Held, the pose makes up for the wrong lens: tens of times as far off, and the discs miss.
    assert!(de_held > 20.0 * de, "{de_held} m against {de} m");
    assert!(held.cameras[1].rms_px > 3.0 * c2.rms_px);
    // The other free cameras' true intrinsics stay near; the fixed camera keeps all.
    for (r, s) in refined.cameras.iter().zip(&start).skip(2) {
        assert!(r.intrinsics_std().is_some(), "{}", r.camera.name);
        assert!((r.camera.intrinsics.fx - s.intrinsics.fx).abs() < 0.5);
    }
    assert_eq!(refined.cameras[0].camera, start[0]);
    assert!(refined.cameras[0].intrinsics_covariance.is_none());
}

#[test]
fn a_fixed_camera_s_intrinsics_are_refined_with_its_pose_held() {
    let designs = two_heights();
    let (truth, mut start, captures) = intrinsics_scene(&designs, 300, 23);
    start[0].intrinsics = intrinsics_off(&truth[0].intrinsics);
    let all = AdjustOptions {
        refine_intrinsics: RefineIntrinsics::All,
    };
    let adj = adjust_with(&start, &designs, &[0], &captures, &all).unwrap();
    let c1 = &adj.cameras[0];
    assert_eq!(c1.camera.camera_from_world, start[0].camera_from_world);
    assert!(c1.covariance.is_none());
    assert_intrinsics_recovered(c1, &truth[0].intrinsics, [0.5, 1.0, 3e-3]);
    assert_intrinsics_recovered(&adj.cameras[1], &truth[1].intrinsics, [0.5, 1.0, 3e-3]);
    // The fixed camera's lens uncertain too, the robots' poses are a little less sure.
    let (de, _) = errors(&adj, &truth)[1];
    assert!(de < 2e-3, "c2's centre {:.3} mm off", de * 1e3);
}

#[test]
fn too_few_views_keep_the_intrinsics_and_say_why() {
    let designs = two_heights();
    let (_, start, captures) = intrinsics_scene(&designs, 6, 25);
    let adj = adjust_with(&start, &designs, &[0], &captures, &REFINE_FREE).unwrap();
    for r in adj.cameras.iter().skip(1) {
        assert!(
            r.intrinsics_held
                .iter()
                .any(|h| h.contains("views: at least 20")),
            "{}: {:?}",
            r.camera.name,
            r.intrinsics_held
        );
        assert!(r.intrinsics_covariance.is_none());
        let p = r.camera.camera_from_world.unwrap();
        assert!(p.translation.vector.iter().all(|x| x.is_finite()));
    }
    assert_eq!(adj.cameras[1].camera.intrinsics, start[1].intrinsics);
}

#[test]
fn intrinsics_the_views_do_not_determine_are_held() {
    // Enough views, but of one robot standing still: one T's four discs over and over.
    let designs: Vec<BeaconDesign> = designs().into_iter().take(1).collect();
    let truth = camera_ring(4, 4.5, 2.6);
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    let poses = vec![vec![[0.3, -0.2, 0.5]]; 40];
    let captures = selfcal_captures(&truth, &designs, &poses, SIGMA_PX, &mut rng);
    let mut start = start_from(&truth, 28);
    start[1].intrinsics = intrinsics_off(&truth[1].intrinsics);
    let adj = adjust_with(&start, &designs, &[0], &captures, &REFINE_FREE).unwrap();
    for (r, s) in adj.cameras.iter().zip(&start).skip(1) {
        assert!(!r.intrinsics_held.is_empty(), "{}", r.camera.name);
        // Whatever was not held is a finite estimate with a standard deviation.
        match r.intrinsics_std() {
            None => assert_eq!(r.camera.intrinsics, s.intrinsics),
            Some(sd) => {
                for (e, sd) in r.intrinsics_estimated.iter().zip(sd) {
                    assert_eq!(*e, sd.is_some_and(f64::is_finite));
                }
            }
        }
        let k = &r.camera.intrinsics;
        assert!(
            [k.fx, k.fy, k.cx, k.cy, k.distortion.k1]
                .iter()
                .all(|x| x.is_finite())
        );
    }
}

#[test]
fn one_beacon_height_holds_what_the_plane_leaves_undetermined() {
    // Every disc on one plane, seen by cameras with no roll: the tilt trades with fy and cy
    // (the homography leaves two of them to the distortion), so those are held and the rest
    // recovered.
    let designs: Vec<BeaconDesign> = designs().into_iter().take(2).collect();
    let (truth, start, captures) = intrinsics_scene(&designs, 300, 23);
    let adj = adjust_with(&start, &designs, &[0], &captures, &REFINE_FREE).unwrap();
    let c2 = &adj.cameras[1];
    assert!(
        c2.intrinsics_held.iter().any(|h| h.starts_with("cy held")),
        "{:?}",
        c2.intrinsics_held
    );
    assert!(!c2.intrinsics_estimated[3]);
    assert_intrinsics_recovered(c2, &truth[1].intrinsics, [0.5, 1.0, 3e-3]);
    let (de, dr) = errors(&adj, &truth)[1];
    assert!(de < 1.5e-3, "centre {:.3} mm off", de * 1e3);
    assert!(
        dr.to_degrees() < 0.05,
        "rotation {:.4}° off",
        dr.to_degrees()
    );
}
