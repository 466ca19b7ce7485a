//! Calibration on synthetic dot centres: the target's points projected through a known camera
//! with strong distortion, plus Gaussian noise. Checks the calibration accuracy targets
//! (BENCHMARKS.md, "Calibration").
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod calib_common;

use calib_common::{lab_pattern, lab_poses, site_pattern, standing_target, truth};
use edge::calib::{
    self, IntrinsicsOptions, calibrate_intrinsics, chain_camera, place_camera, relative_pose,
};
use nalgebra::{IsometryMatrix3, Point2, Point3, Rotation3, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use schemas::camera::{Camera, Distortion, Intrinsics, look_at};
use schemas::target::Pattern;

const NOISE_PX: f64 = 0.1;

fn project(
    cam: &Camera,
    camera_from_target: &IsometryMatrix3<f64>,
    pattern: &Pattern,
    rng: &mut ChaCha8Rng,
    noise_px: f64,
) -> Vec<Point2<f64>> {
    let n = Normal::new(0.0, noise_px.max(1e-300)).unwrap();
    pattern
        .points()
        .iter()
        .map(|p| {
            let px = cam.project_camera_point(&(camera_from_target * p)).unwrap();
            assert!(cam.contains_pixel(&px), "{px} off the image");
            Point2::new(px.x + n.sample(rng), px.y + n.sample(rng))
        })
        .collect()
}

/// Lab views ([`lab_poses`], every dot 10 px inside the image), projected with noise.
fn lab_views(
    cam: &Camera,
    pattern: &Pattern,
    rng: &mut ChaCha8Rng,
    noise_px: f64,
) -> Vec<Vec<Point2<f64>>> {
    lab_poses(cam, pattern, 10.0)
        .iter()
        .map(|pose| project(cam, pose, pattern, rng, noise_px))
        .collect()
}

#[test]
fn recovers_strongly_distorted_intrinsics_within_the_calibration_targets() {
    let cam = truth();
    let pattern = lab_pattern();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let views = lab_views(&cam, &pattern, &mut rng, NOISE_PX);
    let c =
        calibrate_intrinsics(&pattern, &views, 768, 576, &IntrinsicsOptions::default()).unwrap();
    let (k, t) = (&c.intrinsics, &cam.intrinsics);
    eprintln!(
        "intrinsics: fx {:.3} fy {:.3} u0 {:.3} v0 {:.3} k1 {:.5} rms {:.4} px, {} iterations, sd {:?}",
        k.fx, k.fy, k.cx, k.cy, k.distortion.k1, c.rms_px, c.iterations, c.std_dev
    );
    let rel_fx = (k.fx / t.fx - 1.0).abs();
    let rel_fy = (k.fy / t.fy - 1.0).abs();
    assert!(
        rel_fx < 0.002 && rel_fy < 0.002,
        "fx {} fy {} vs {} {}",
        k.fx,
        k.fy,
        t.fx,
        t.fy
    );
    assert!(
        (k.cx - t.cx).abs() < 0.5 && (k.cy - t.cy).abs() < 0.5,
        "u0 {} v0 {}",
        k.cx,
        k.cy
    );
    assert!(
        (k.distortion.k1 - t.distortion.k1).abs() < 0.01,
        "k1 {}",
        k.distortion.k1
    );
    // Noise floor of the 2-D RMS: √2·σ·√((m − n)/m).
    let m = 2.0 * (views.len() * pattern.len()) as f64;
    let n = 8.0 + 6.0 * views.len() as f64;
    let floor = std::f64::consts::SQRT_2 * NOISE_PX * ((m - n) / m).sqrt();
    assert!(
        (c.rms_px / floor - 1.0).abs() < 0.1,
        "rms {} vs floor {floor}",
        c.rms_px
    );
    assert!(
        (c.sigma_px / NOISE_PX - 1.0).abs() < 0.1,
        "sigma {}",
        c.sigma_px
    );
    assert!(c.outlier_views.is_empty(), "{:?}", c.outlier_views);
    assert_eq!(c.per_view_rms_px.len(), views.len());
    // The reported standard deviations cover the actual errors (within 4σ).
    let sd = c.std_dev;
    assert!(
        (k.fx - t.fx).abs() < 4.0 * sd[0].unwrap(),
        "fx err vs sd {:?}",
        sd[0]
    );
    assert!((k.cx - t.cx).abs() < 4.0 * sd[2].unwrap());
    assert!(sd[8].is_none(), "k3 is not estimated by default");
}

#[test]
fn estimates_k3_when_asked() {
    let mut cam = truth();
    cam.intrinsics.distortion.k3 = -0.05;
    let pattern = lab_pattern();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let views = lab_views(&cam, &pattern, &mut rng, 0.0);
    let options = IntrinsicsOptions {
        estimate_k3: true,
        ..Default::default()
    };
    let c = calibrate_intrinsics(&pattern, &views, 768, 576, &options).unwrap();
    assert!(c.rms_px < 1e-6, "noise-free fit leaves {} px", c.rms_px);
    assert!((c.intrinsics.distortion.k3 + 0.05).abs() < 1e-6);
    assert!(c.std_dev[8].is_some());
}

#[test]
fn flags_a_view_with_a_misdetected_dot() {
    let cam = truth();
    let pattern = lab_pattern();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut views = lab_views(&cam, &pattern, &mut rng, NOISE_PX);
    views[4][10].x += 6.0;
    let c =
        calibrate_intrinsics(&pattern, &views, 768, 576, &IntrinsicsOptions::default()).unwrap();
    assert_eq!(c.outlier_views, vec![4], "per view {:?}", c.per_view_rms_px);
}

#[test]
fn refuses_too_few_views_and_wrong_point_counts() {
    let cam = truth();
    let pattern = lab_pattern();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut views = lab_views(&cam, &pattern, &mut rng, NOISE_PX);
    let two = views[..2].to_vec();
    assert_eq!(
        calibrate_intrinsics(&pattern, &two, 768, 576, &IntrinsicsOptions::default()),
        Err(calib::CalibError::TooFewViews { needed: 3, got: 2 })
    );
    views[2].pop();
    assert!(matches!(
        calibrate_intrinsics(&pattern, &views, 768, 576, &IntrinsicsOptions::default()),
        Err(calib::CalibError::WrongPointCount { view: 2, .. })
    ));
}

/// A 1920 × 1080 camera (f 1400 px, principal point 20 px off centre, k1 `k1`) and 40 views of
/// an 11 × 4 grid, each tilted by a random angle below `max_tilt_rad` about a random axis, moved
/// around the image, with 0.3 px of noise.
fn hd_views(max_tilt_rad: f64, k1: f64, seed: u64) -> (Pattern, Vec<Vec<Point2<f64>>>) {
    let pattern = Pattern {
        rows: 11,
        cols: 4,
        spacing_m: 0.02,
        dot_diameter_m: 0.01,
    };
    let f = 1400.0;
    let k = Intrinsics {
        fx: f,
        fy: f * 1.001,
        cx: 979.5,
        cy: 529.5,
        distortion: Distortion {
            k1,
            ..Distortion::default()
        },
    };
    let cam = Camera::new("hd", 1920, 1080, k);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.3).unwrap();
    let middle = Vector3::new(3.5 * 0.02, 5.0 * 0.02, 0.0);
    let mut views = vec![];
    while views.len() < 40 {
        let axis: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let tilt: f64 = rng.random_range(0.0..max_tilt_rad);
        let spin = rng.random_range(-0.3..0.3);
        let r = Rotation3::new(Vector3::new(axis.cos() * tilt, axis.sin() * tilt, spin));
        let z = rng.random_range(0.25..0.6);
        let t = Vector3::new(
            rng.random_range(-0.15..0.15) * z,
            rng.random_range(-0.08..0.08) * z,
            z,
        ) - r * middle;
        let pose = IsometryMatrix3::from_parts(Translation3::from(t), r);
        // A view with a dot off the image is drawn again.
        let pixels: Option<Vec<Point2<f64>>> = pattern
            .points()
            .iter()
            .map(|p| {
                let px = cam.project_camera_point(&(pose * p)).ok()?;
                cam.contains_pixel(&px).then(|| {
                    Point2::new(px.x + noise.sample(&mut rng), px.y + noise.sample(&mut rng))
                })
            })
            .collect();
        views.extend(pixels);
    }
    (pattern, views)
}

#[test]
fn fits_slightly_tilted_views_that_the_closed_form_start_alone_refused() {
    // Tilts below 5.7°, strong barrel distortion: both closed-form starts go unphysical on
    // these two seeds (the former check refused them: "all fronto-parallel?"), while the fit
    // pins the focal length to 2 %.
    for seed in [6, 16] {
        let (pattern, views) = hd_views(0.1, -0.3, seed);
        let c = calibrate_intrinsics(&pattern, &views, 1920, 1080, &IntrinsicsOptions::default())
            .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let sd = c.std_dev[0].unwrap();
        assert!(sd < 0.03 * c.intrinsics.fx, "seed {seed}: σ {sd}");
        assert!(
            (c.intrinsics.fx - 1400.0).abs() < 3.0 * sd,
            "seed {seed}: fx {} ± {sd}",
            c.intrinsics.fx
        );
        assert!(c.rms_px < 0.45, "seed {seed}: {} px", c.rms_px);
        let tilt_max = c.tilts_deg.iter().copied().fold(0.0, f64::max);
        assert!((2.0..6.0).contains(&tilt_max), "{:?}", c.tilts_deg);
    }
}

#[test]
fn refuses_fronto_parallel_views_with_their_tilts_and_the_focal_sigma() {
    let (pattern, views) = hd_views(1e-9, -0.1, 0);
    let e = calibrate_intrinsics(&pattern, &views, 1920, 1080, &IntrinsicsOptions::default())
        .unwrap_err();
    assert!(
        matches!(e, calib::CalibError::FocalUnconstrained { .. }),
        "{e:?}"
    );
    let said = e.to_string();
    for part in [
        "the views do not constrain the focal length",
        "tilts from the optical axis are min ",
        "median ",
        "max ",
        "fx = ",
        "σ/f = ",
    ] {
        assert!(said.contains(part), "{said}");
    }
    // The lab camera, noise-free and square on: the tilts alone say it.
    let cam = truth();
    let pattern = lab_pattern();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let square_on: Vec<Vec<Point2<f64>>> =
        [(0.0, 0.0, 0.4), (0.05, -0.03, 0.5), (-0.04, 0.02, 0.45)]
            .iter()
            .map(|&(x, y, z)| {
                let pose = IsometryMatrix3::from_parts(
                    Translation3::new(x, y, z)
                        * Translation3::from(-calib_common::middle(&pattern).coords),
                    Rotation3::identity(),
                );
                project(&cam, &pose, &pattern, &mut rng, 0.0)
            })
            .collect();
    let e = calibrate_intrinsics(
        &pattern,
        &square_on,
        768,
        576,
        &IntrinsicsOptions::default(),
    )
    .unwrap_err();
    match e {
        calib::CalibError::FocalUnconstrained { tilts_deg, .. } => {
            assert!(tilts_deg.max < 2.0, "{tilts_deg:?}")
        }
        other => panic!("{other}"),
    }
}

/// A wall camera 4 m from the target, in the direction of `from`, looking at it.
fn placed(from: Point3<f64>, target: Point3<f64>) -> Camera {
    let centre = target + (from - target).normalize() * 4.0;
    truth().with_pose(look_at(&centre, &target, &Vector3::z()).unwrap())
}

#[test]
fn places_a_camera_4_m_away_within_5_mm() {
    let pattern = site_pattern();
    let world_from_target =
        standing_target(Point3::new(4.0, 0.3, 1.2), -std::f64::consts::FRAC_PI_2);
    let middle = world_from_target * Point3::new(0.55, 0.3, 0.0);
    let cam = placed(Point3::new(0.2, 1.0, 2.5), middle);
    let distance = (cam.centre_in_world().unwrap() - middle).norm();
    assert!((distance - 4.0).abs() < 1e-9, "{distance}");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let camera_from_target = cam.pose().unwrap() * world_from_target;
    let pixels = project(&cam, &camera_from_target, &pattern, &mut rng, NOISE_PX);
    let p = place_camera(&cam.intrinsics, &pattern, &pixels, &world_from_target).unwrap();
    let est = p.camera_from_world.inverse() * Point3::origin();
    let err = (est - cam.centre_in_world().unwrap()).norm();
    assert!(err < 0.005, "position error {err} m");
    let sd = p.centre_std_m();
    assert!(err < 4.0 * sd.norm(), "error {err} vs sd {sd}");
    assert!(p.rms_px < 2.0 * NOISE_PX);
    eprintln!(
        "placement at {distance:.2} m: error {:.2} mm, centre sd {:.2?} mm",
        err * 1e3,
        sd * 1e3
    );
}

#[test]
fn a_pose_file_with_z_towards_the_camera_is_refused_not_placed_below_the_floor() {
    use nalgebra::{Rotation3, Translation3};
    let pattern = site_pattern();
    // A target on the floor, face up: seen from its front, its z axis points down (away from
    // the camera above).
    let face_up = IsometryMatrix3::from_parts(
        Translation3::new(1.0, -0.5, 0.0),
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let middle = face_up * Point3::new(0.55, 0.3, 0.0);
    let cam = truth().with_pose(
        schemas::camera::look_at(
            &(middle + Vector3::new(0.5, 0.8, 2.8)),
            &middle,
            &Vector3::y(),
        )
        .unwrap(),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pixels = project(
        &cam,
        &(cam.pose().unwrap() * face_up),
        &pattern,
        &mut rng,
        NOISE_PX,
    );
    let p = place_camera(&cam.intrinsics, &pattern, &pixels, &face_up).unwrap();
    let centre = p.camera_from_world.inverse() * Point3::origin();
    assert!((centre - cam.centre_in_world().unwrap()).norm() < 0.005);
    // The same survey written with z up (towards the camera): the target turned over about its
    // x axis, which mirrors the camera through the floor.
    let z_up =
        IsometryMatrix3::from_parts(Translation3::new(1.0, -0.5, 0.0), Rotation3::identity());
    let e = place_camera(&cam.intrinsics, &pattern, &pixels, &z_up).unwrap_err();
    let below = match &e {
        calib::CalibError::BehindTarget { below_m } => *below_m,
        other => panic!("{other}"),
    };
    assert!(
        (below - centre.z).abs() < 0.05,
        "{below} m below, {} m above",
        centre.z
    );
    assert!(
        e.to_string()
            .contains("z axis must point away from the camera"),
        "{e}"
    );
}

#[test]
fn chains_a_camera_through_a_shared_target_placement() {
    let pattern = site_pattern();
    let middle = Point3::new(0.55, 0.3, 0.0);
    let survey = standing_target(Point3::new(4.0, 0.3, 1.2), -std::f64::consts::FRAC_PI_2);
    // A second placement, seen by both the reference and the new camera.
    let shared = standing_target(
        Point3::new(3.5, 1.2, 1.2),
        -std::f64::consts::FRAC_PI_2 + 0.4,
    );
    let (survey_mid, shared_mid) = (survey * middle, shared * middle);
    let between = Point3::from((survey_mid.coords + shared_mid.coords) / 2.0);
    let reference =
        truth().with_pose(look_at(&Point3::new(0.2, 1.0, 2.5), &between, &Vector3::z()).unwrap());
    let new = placed(shared_mid + Vector3::new(-0.956, 0.292, 0.3), shared_mid);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let ref_view = project(
        &reference,
        &(reference.pose().unwrap() * shared),
        &pattern,
        &mut rng,
        NOISE_PX,
    );
    let new_view = project(
        &new,
        &(new.pose().unwrap() * shared),
        &pattern,
        &mut rng,
        NOISE_PX,
    );
    let p = chain_camera(
        &new.intrinsics,
        &reference,
        &pattern,
        &[(new_view, ref_view)],
    )
    .unwrap();
    let est = p.camera_from_world.inverse() * Point3::origin();
    let err = (est - new.centre_in_world().unwrap()).norm();
    assert!(err < 0.01, "chained position error {err} m");
    assert!(
        err < 4.0 * p.centre_std_m().norm(),
        "error {err} vs sd {}",
        p.centre_std_m()
    );
    assert_eq!(p.per_image_rms_px.len(), 2);
    // Eq. 6: the relative pose of the two cameras follows.
    let rel = relative_pose(&p.camera_from_world, reference.pose().unwrap());
    let rel_true = relative_pose(new.pose().unwrap(), reference.pose().unwrap());
    assert!((rel.translation.vector - rel_true.translation.vector).norm() < 0.01);
    eprintln!(
        "chained: error {:.2} mm, sd {:.2?} mm",
        err * 1e3,
        p.centre_std_m() * 1e3
    );
}
