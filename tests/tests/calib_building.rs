//! The four cameras of the paper's building calibrated from rendered images: each
//! camera's intrinsics from lab views, C1 and C2 placed from one surveyed target placement in the
//! room (eq. 5), the corridor cameras chained through target placements they share with a camera
//! already placed (eq. 6). Then the room's localization with those calibrations instead of the
//! true ones: the error the calibration adds (BENCHMARKS.md, beside the paper's Fig. 5).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use lps_tests::room::{self, POSES, settings};

use edge::calib::{
    IntrinsicsOptions, calibrate_intrinsics, chain_camera, detect_target, place_camera,
};
use edge::detect::FrameView;
use edge::sim::{RenderSettings, SimCamera, target_discs};
use nalgebra::{IsometryMatrix3, Matrix3, Point2, Point3, Rotation3, Translation3, Vector3};
use schemas::camera::Camera;
use schemas::scenario::{Scenario, camera_sees};
use schemas::target::Pattern;

const SCENARIO: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../deploy/scenarios/paper-test2.toml"
);

/// Grey level of a fully covered pixel of a target dot.
const DOT_RADIANCE: f64 = 200.0;
/// Dots must project this far inside the image (the detector drops blobs touching the edge).
const MARGIN_PX: f64 = 15.0;
/// A large target is detectable farther than the beacon's 8 m.
const TARGET_RANGE_M: f64 = 12.0;
/// Placements seen more obliquely than this are not used (dots foreshortened below a third).
const MAX_VIEW_ANGLE_DEG: f64 = 70.0;
/// Placements are at least this far from the cameras (a survey across the room, not at the lens).
const MIN_DISTANCE_M: f64 = 3.0;
/// The mean position error with the estimated calibrations stays below this (Fig. 5b: the
/// paper's active target gives errors of a few centimetres; ours must do at least as well as
/// a centimetre on rendered frames).
const MAX_MEAN_ERROR_CALIBRATED_M: f64 = 0.01;
/// Heights of the target's middle tried (a low stand to a tall tripod), metres.
const PLACEMENT_HEIGHTS_M: [f64; 5] = [0.15, 0.6, 1.0, 1.5, 2.0];

fn lab_pattern() -> Pattern {
    Pattern {
        rows: 9,
        cols: 8,
        spacing_m: 0.025,
        dot_diameter_m: 0.01,
    }
}

/// The target used in place: 7 × 6 dots, 10 cm apart, 3 cm across (1.1 × 0.6 m).
fn site_pattern() -> Pattern {
    Pattern {
        rows: 7,
        cols: 6,
        spacing_m: 0.1,
        dot_diameter_m: 0.03,
    }
}

fn middle(p: &Pattern) -> Vector3<f64> {
    Vector3::new(
        (2 * p.cols - 1) as f64 * p.spacing_m / 2.0,
        (p.rows - 1) as f64 * p.spacing_m / 2.0,
        0.0,
    )
}

fn dots(frame: FrameView<'_, u8>, pattern: &Pattern) -> Option<Vec<Point2<f64>>> {
    detect_target(&frame, pattern).ok()
}

/// Lab views of one camera (at the origin): the target tilted up to ~45°, backed off to fit.
fn lab_views(cam: &Camera, s: &RenderSettings, seed: u64) -> Vec<Vec<Point2<f64>>> {
    let p = lab_pattern();
    let at_origin = cam.clone().with_pose(IsometryMatrix3::identity());
    let sim = SimCamera::new(&at_origin, s).unwrap();
    let tilts = [
        (0.0, 0.0, 0.0),
        (0.8, 0.0, 0.1),
        (-0.8, 0.0, -0.1),
        (0.0, 0.8, 0.2),
        (0.0, -0.8, -0.2),
        (0.6, 0.6, 1.2),
        (-0.6, 0.6, -0.8),
        (0.6, -0.6, 0.5),
        (-0.6, -0.6, 2.8),
        (0.7, 0.3, -2.0),
    ];
    let (w, h) = (cam.width as f64, cam.height as f64);
    tilts
        .iter()
        .enumerate()
        .map(|(i, &(rx, ry, rz))| {
            let r = Rotation3::new(Vector3::new(rx, ry, rz));
            let mut z = 0.4;
            let pose = loop {
                let t = Vector3::new(0.0, 0.0, z) - r * middle(&p);
                let pose = IsometryMatrix3::from_parts(Translation3::from(t), r);
                if p.points().iter().all(|q| {
                    cam.project_camera_point(&(pose * q)).is_ok_and(|px| {
                        px.x > 20.0 && px.y > 20.0 && px.x < w - 21.0 && px.y < h - 21.0
                    })
                }) {
                    break pose;
                }
                z *= 1.05;
            };
            let img = sim
                .render(&target_discs(&p, &pose, DOT_RADIANCE), seed + i as u64)
                .unwrap();
            dots(FrameView::from(&img), &p).expect("a lab view shows the whole target")
        })
        .collect()
}

/// The target placement, facing the given (true) cameras together, that they see best: on a
/// grid over the free space at three heights, every dot seen by every camera, and the largest
/// distance / cos(view angle) over the cameras as small as possible.
fn placement_for(
    s: &Scenario,
    pattern: &Pattern,
    cams: &[&Camera],
) -> Option<IsometryMatrix3<f64>> {
    let (lo, hi) = s.map.bounds()?;
    let mut best: Option<(f64, IsometryMatrix3<f64>)> = None;
    let step = 0.25;
    let (nx, ny) = (
        ((hi.x - lo.x) / step) as usize,
        ((hi.y - lo.y) / step) as usize,
    );
    for j in 0..=ny {
        for i in 0..=nx {
            let xy = Point2::new(lo.x + i as f64 * step, lo.y + j as f64 * step);
            if !s.map.is_free(&xy) {
                continue;
            }
            for height in PLACEMENT_HEIGHTS_M {
                let centre = Point3::new(xy.x, xy.y, height);
                let n = cams.iter().fold(Vector3::zeros(), |a, c| {
                    a + (c.centre_in_world().unwrap() - centre).normalize()
                });
                let Some(n) = n.try_normalize(1e-9) else {
                    continue;
                };
                let z = -n;
                let x = n
                    .cross(&Vector3::z())
                    .try_normalize(1e-3)
                    .unwrap_or(Vector3::x());
                let y = z.cross(&x);
                let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
                let t = centre.coords - r * middle(pattern);
                let pose = IsometryMatrix3::from_parts(Translation3::from(t), r);
                let world: Vec<Point3<f64>> = pattern.points().iter().map(|p| pose * p).collect();
                if world.iter().any(|p| p.z < 0.02 || !s.map.is_free(&p.xy())) {
                    continue;
                }
                let mut score: f64 = 0.0;
                let mut ok = true;
                for c in cams {
                    let to = c.centre_in_world().unwrap() - centre;
                    let cos = to.normalize().dot(&n);
                    if cos < MAX_VIEW_ANGLE_DEG.to_radians().cos()
                        || to.norm() < MIN_DISTANCE_M
                        || !world
                            .iter()
                            .all(|p| camera_sees(c, &s.map, p, TARGET_RANGE_M, MARGIN_PX))
                    {
                        ok = false;
                        break;
                    }
                    score = score.max(to.norm() / cos);
                }
                if ok && best.as_ref().is_none_or(|b| score < b.0) {
                    best = Some((score, pose));
                }
            }
        }
    }
    best.map(|b| b.1)
}

fn centre_error_m(est: &Camera, truth: &Camera) -> f64 {
    (est.centre_in_world().unwrap() - truth.centre_in_world().unwrap()).norm()
}

fn rotation_error_deg(est: &Camera, truth: &Camera) -> f64 {
    let (a, b) = (est.pose().unwrap().rotation, truth.pose().unwrap().rotation);
    (a * b.inverse()).scaled_axis().norm().to_degrees()
}

#[test]
fn calibrated_building_cameras_localize_the_robot_close_to_the_true_calibration() {
    let scenario = Scenario::load(Path::new(SCENARIO)).unwrap();
    let truth = &scenario.cameras;
    assert_eq!(truth.len(), 4, "the paper's building has four cameras");
    let render = settings(&scenario);
    let site = site_pattern();

    // Phase one: every camera's intrinsics from its own lab views.
    let mut estimated: Vec<Camera> = Vec::new();
    for (k, cam) in truth.iter().enumerate() {
        let views = lab_views(cam, &render, 100 * k as u64);
        let c = calibrate_intrinsics(
            &lab_pattern(),
            &views,
            cam.width,
            cam.height,
            &IntrinsicsOptions::default(),
        )
        .unwrap();
        let (e, t) = (&c.intrinsics, &cam.intrinsics);
        eprintln!(
            "{}: intrinsics from {} views, RMS {:.4} px: fx {:+.3} %, fy {:+.3} %, u0 {:+.3} px, v0 {:+.3} px",
            cam.name,
            views.len(),
            c.rms_px,
            (e.fx / t.fx - 1.0) * 100.0,
            (e.fy / t.fy - 1.0) * 100.0,
            e.cx - t.cx,
            e.cy - t.cy
        );
        assert!((e.fx / t.fx - 1.0).abs() < 0.002 && (e.fy / t.fy - 1.0).abs() < 0.002);
        assert!((e.cx - t.cx).abs() < 0.5 && (e.cy - t.cy).abs() < 0.5);
        let mut est = Camera::new(cam.name.clone(), cam.width, cam.height, c.intrinsics);
        est.camera_from_world = None;
        estimated.push(est);
    }

    // Phase two (eq. 5): C1 from a surveyed placement that C2 does not see; C3 and C4 (which face
    // each other down the corridor: a one-sided target cannot face both) from surveyed
    // placements of their own.
    let survey_for = |k: usize| {
        placement_for(&scenario, &site, &[&truth[k]])
            .unwrap_or_else(|| panic!("a placement {} sees", truth[k].name))
    };
    let image_of = |k: usize, pose: &IsometryMatrix3<f64>, seed: u64| {
        let sim = SimCamera::new(&truth[k], &render).unwrap();
        let img = sim
            .render(&target_discs(&site, pose, DOT_RADIANCE), seed)
            .unwrap();
        dots(FrameView::from(&img), &site)
    };
    let mut report = Vec::new();
    for k in [0, 2, 3] {
        let survey = survey_for(k);
        let mid = survey * Point3::from(middle(&site));
        let px = image_of(k, &survey, 7 + k as u64).expect("the surveyed target is detected");
        let p = place_camera(&estimated[k].intrinsics, &site, &px, &survey).unwrap();
        estimated[k].camera_from_world = Some(p.camera_from_world);
        let others: Vec<&str> = (0..4)
            .filter(|&o| o != k && image_of(o, &survey, 50).is_some())
            .map(|o| truth[o].name.as_str())
            .collect();
        let line = format!(
            "{}: surveyed target at {:.2} m (also seen by: {:?}), RMS {:.3} px: centre error {:.2} mm (sd {:.2?} mm), rotation error {:.4}°",
            truth[k].name,
            (truth[k].centre_in_world().unwrap() - mid).norm(),
            others,
            p.rms_px,
            centre_error_m(&estimated[k], &truth[k]) * 1e3,
            p.centre_std_m() * 1e3,
            rotation_error_deg(&estimated[k], &truth[k])
        );
        eprintln!("{line}");
        if k == 0 {
            assert!(
                !others.contains(&"C2"),
                "C2 must not see C1's survey for the chaining test"
            );
        }
        assert!(centre_error_m(&estimated[k], &truth[k]) < 0.01);
        report.push(line);
    }

    // Chaining (eq. 6): C2 through a placement it shares with C1.
    let shared = placement_for(&scenario, &site, &[&truth[1], &truth[0]])
        .expect("a placement C1 and C2 see");
    let new_px = image_of(1, &shared, 21).expect("C2 detects the shared placement");
    let ref_px = image_of(0, &shared, 22).expect("C1 detects the shared placement");
    let p = chain_camera(
        &estimated[1].intrinsics,
        &estimated[0],
        &site,
        &[(new_px, ref_px)],
    )
    .unwrap();
    estimated[1].camera_from_world = Some(p.camera_from_world);
    let line = format!(
        "C2: chained via C1 (eq. 6), RMS {:.3} px: centre error {:.2} mm (sd {:.2?} mm, C1's own error not included), rotation error {:.4}°",
        p.rms_px,
        centre_error_m(&estimated[1], &truth[1]) * 1e3,
        p.centre_std_m() * 1e3,
        rotation_error_deg(&estimated[1], &truth[1])
    );
    eprintln!("{line}");
    assert!(centre_error_m(&estimated[1], &truth[1]) < 0.02);
    report.push(line);

    // The room's localization (two cameras, default method) on the same detections, with the
    // true cameras and with the calibrated ones.
    let poses = room::test_poses(&scenario, POSES);
    let found = room::detect_at(&scenario, &poses);
    let with_truth = room::positions(&scenario, &truth[..2], &found);
    let with_estimate = room::positions(&scenario, &estimated[..2], &found);
    let (mut e_true, mut e_cal, mut added) = (Vec::new(), Vec::new(), Vec::new());
    for (n, pose) in poses.iter().enumerate() {
        if found[n].is_none() {
            eprintln!("pose {n}: the T is not found by both cameras");
            continue;
        }
        let (Some(a), Some(b)) = (with_truth[n], with_estimate[n]) else {
            eprintln!("pose {n}: localization refused the views");
            continue;
        };
        let t = room::truth_at(&scenario, pose);
        e_true.push((a - t).norm());
        e_cal.push((b - t).norm());
        added.push((b - a).norm());
    }
    let stats = room::mean_max;
    let ((mt, xt), (mc, xc), (ma, xa)) = (stats(&e_true), stats(&e_cal), stats(&added));
    eprintln!(
        "room localization, {} poses, C1 + C2: e_p with the true calibration mean {:.2} mm (max {:.2}); \
         with the estimated calibration mean {:.2} mm (max {:.2}); displacement due to calibration mean {:.2} mm (max {:.2})",
        e_true.len(),
        mt * 1e3,
        xt * 1e3,
        mc * 1e3,
        xc * 1e3,
        ma * 1e3,
        xa * 1e3
    );
    // Detection misses some T's at the room's far edges (the localization benchmark's concern,
    // not calibration's): two thirds of the poses must be localized.
    assert!(
        e_true.len() >= POSES * 2 / 3,
        "only {} poses localized",
        e_true.len()
    );
    assert!(
        mc < MAX_MEAN_ERROR_CALIBRATED_M,
        "mean error with the calibration {mc} m"
    );
}
