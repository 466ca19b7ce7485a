//! The paper's building calibrated from its own robots (`fleet::selfcal`, what `lps calibrate
//! beacons` runs): the demo's four robots drive their missions, then random follow-up missions
//! (mission control and the simulated robots in the loop, `lps_tests::traffic`), for
//! `LPS_SELFCAL_DRIVE_S` sim seconds (default 30; BENCHMARKS.md: 120). Every 0.2 s all four
//! cameras' frames are rendered (motion blur included) and their beacons detected as `lps
//! calibrate beacons` does, each camera naming robots through the model it starts from. C1
//! stays at the truth and is fixed; C2 starts 2 cm and 0.5° off (three directions of the
//! perturbation), or with no extrinsics at all, or 2 cm and 0.5° off with its lens off too (fx
//! 1 % long, cx 3 px, k1 0.02: adjusted with its intrinsics held, then refined). Then the room's
//! localization (`lps_tests::room`) with the adjusted C2 against the true one.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::Instant;

use deploy::selfcal_views::beacon_views;
use edge::detect::{DetectConfig, FrameView, detect_beacons};
use edge::sim::SimWorld;
use fleet::selfcal::{
    AdjustOptions, Capture, RefineIntrinsics, SelfcalError, View, adjust, adjust_with,
    bundle::rotation_angle_rad,
};
use lps_tests::room::{self, POSES};
use lps_tests::traffic::{FollowUps, TrafficOptions, run};
use nalgebra::{Point3, Rotation3, Vector3};
use schemas::beacon::BeaconRegistry;
use schemas::camera::{Camera, Intrinsics};
use schemas::scenario::Scenario;

const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/scenarios/demo.toml");
/// Sim seconds of driving when `LPS_SELFCAL_DRIVE_S` does not say.
const DEFAULT_DRIVE_S: f64 = 30.0;
/// Frames every this many sim seconds (every fifth frame of the 25 Hz cameras).
const FRAME_EVERY_S: f64 = 0.2;
const SHIFT_M: f64 = 0.02;
const TURN_DEG: f64 = 0.5;
/// The goal: localization with the adjusted cameras within 1.3 times the error with the true
/// ones.
const MAX_ERROR_RATIO: f64 = 1.3;

fn drive_s() -> f64 {
    std::env::var("LPS_SELFCAL_DRIVE_S")
        .ok()
        .and_then(|s| s.parse().ok())
        .filter(|s: &f64| s.is_finite() && *s > 0.0)
        .unwrap_or(DEFAULT_DRIVE_S)
}

/// `camera` moved by 2 cm along `dir` and turned by 0.5° about `axis`.
fn perturbed(camera: &Camera, dir: Vector3<f64>, axis: Vector3<f64>) -> Camera {
    camera.moved(
        &(dir.normalize() * SHIFT_M),
        &Rotation3::new(axis.normalize() * TURN_DEG.to_radians()),
    )
}

/// `k` as a rough calibration leaves it: fx 1 % long, cx 3 px right, k1 0.02 off.
fn intrinsics_off(k: &Intrinsics) -> Intrinsics {
    let mut off = *k;
    off.fx *= 1.01;
    off.cx += 3.0;
    off.distortion.k1 += 0.02;
    off
}

/// Centre (m) and rotation (degrees) of `a` from `b`.
fn offset(a: &Camera, b: &Camera) -> (f64, f64) {
    let (pa, pb) = (a.camera_from_world.unwrap(), b.camera_from_world.unwrap());
    let centre = (pa.inverse() * Point3::origin() - pb.inverse() * Point3::origin()).norm();
    (
        centre,
        rotation_angle_rad(&(pa.rotation * pb.rotation.inverse())).to_degrees(),
    )
}

/// The views of one frame: each robot's best T, named through `model`.
fn views(
    frame: &FrameView<'_, u8>,
    camera: usize,
    model: &Camera,
    registry: &BeaconRegistry,
    config: &DetectConfig,
) -> Vec<View> {
    let found = detect_beacons(frame, registry, Some(model), &[], config).unwrap();
    beacon_views(&found, camera, registry)
}

#[test]
fn the_building_calibrated_from_its_robots_localizes_as_with_the_true_cameras() {
    let scenario = Scenario::load(Path::new(SCENARIO)).unwrap();
    let truth = scenario.cameras.clone();
    let registry = scenario.beacon_registry();
    let config = DetectConfig::default();
    let drive = drive_s();
    let traffic = run(
        &scenario,
        &TrafficOptions {
            run_s: drive,
            physics_rate_hz: None,
            follow_ups: Some(FollowUps::seeded(1)),
            single_robot_times: false,
            truth_every_s: Some(FRAME_EVERY_S),
        },
    )
    .unwrap();
    let world = SimWorld::new(&scenario).unwrap();
    let starts = [
        perturbed(
            &truth[1],
            Vector3::new(0.6, -0.5, 0.62),
            Vector3::new(0.3, -0.5, 0.8),
        ),
        perturbed(
            &truth[1],
            Vector3::new(-1.0, 0.2, -0.3),
            Vector3::new(0.9, 0.4, -0.1),
        ),
        perturbed(
            &truth[1],
            Vector3::new(0.1, 1.0, 0.1),
            Vector3::new(-0.2, 0.1, 1.0),
        ),
    ];
    let unplaced = Camera::new("C2", truth[1].width, truth[1].height, truth[1].intrinsics);
    let mut lens_off = starts[0].clone();
    lens_off.intrinsics = intrinsics_off(&truth[1].intrinsics);
    // C2's views through each start model: (start index, 3 = unplaced, 4 = lens off) × capture.
    let c2_models: Vec<&Camera> = starts.iter().chain([&unplaced, &lens_off]).collect();
    let started = Instant::now();
    let mut fixed_views: Vec<Vec<View>> = Vec::new();
    let mut c2_views: Vec<Vec<Vec<View>>> = vec![Vec::new(); c2_models.len()];
    for (seq, (_, truths)) in traffic.truth.iter().enumerate() {
        let robots: Vec<_> = truths
            .iter()
            .map(|t| (t.robot.clone(), world.view_from_truth(t).unwrap()))
            .collect();
        let frames = world.render_all(seq as u64, &robots).unwrap();
        let mut others = Vec::new();
        for k in [0, 2, 3] {
            others.extend(views(
                &FrameView::from(&frames[k]),
                k,
                &truth[k],
                &registry,
                &config,
            ));
        }
        fixed_views.push(others);
        for (m, model) in c2_models.iter().enumerate() {
            c2_views[m].push(views(
                &FrameView::from(&frames[1]),
                1,
                model,
                &registry,
                &config,
            ));
        }
    }
    let captures_of = |m: usize, cams: &[usize]| -> Vec<Capture> {
        fixed_views
            .iter()
            .zip(&c2_views[m])
            .enumerate()
            .map(|(k, (o, c2))| Capture {
                label: format!("frame {k}"),
                views: o
                    .iter()
                    .chain(c2)
                    .filter(|v| cams.contains(&v.camera))
                    .copied()
                    .collect(),
            })
            .collect()
    };
    eprintln!(
        "{} s of driving: {} captures × 4 cameras rendered and detected in {:.1} s",
        drive,
        traffic.truth.len(),
        started.elapsed().as_secs_f64()
    );

    // The whole building. Over a short drive the corridor cameras see no robot any room camera
    // sees at the same instant, and the command says so; over a longer one a robot far down
    // the corridor may be seen by two of them, and they are adjusted from those views: started
    // at the truth, each must then end within 4 σ of it (its covariance honest).
    let all = [
        truth[0].clone(),
        starts[0].clone(),
        truth[2].clone(),
        truth[3].clone(),
    ];
    match adjust(
        &all,
        &registry.designs,
        &[0],
        &captures_of(0, &[0, 1, 2, 3]),
    ) {
        Err(e @ SelfcalError::NotLinked { .. }) => {
            let text = e.to_string();
            eprintln!("all four cameras, C1 fixed: {text}");
            assert!(text.contains("C3") && text.contains("C4") && !text.contains("C2"));
        }
        Ok(adj) => {
            for (c, truth_c) in adj.cameras.iter().zip(&truth).skip(2) {
                let (d, a) = offset(&c.camera, truth_c);
                let sd = c.centre_std_m().unwrap_or_default();
                eprintln!(
                    "all four cameras, C1 fixed: {} linked by {} views, {:.2} mm and {:.4}° \
                     from the truth, centre σ {:.2?} mm",
                    c.camera.name,
                    c.views,
                    d * 1e3,
                    a,
                    sd * 1e3
                );
                assert!(
                    d <= 4.0 * sd.norm(),
                    "{}: {d} m from the truth, σ {sd:?}",
                    c.camera.name
                );
            }
        }
        other => panic!("expected C3 and C4 unlinked or adjusted, got {other:?}"),
    }

    // The room: C1 fixed, C2 from each start.
    let poses = room::test_poses(&scenario, POSES);
    let found = room::detect_at(&scenario, &poses);
    let errors_with = |cams: &[Camera]| -> Vec<Option<f64>> {
        room::positions(&scenario, cams, &found)
            .iter()
            .zip(&poses)
            .map(|(p, pose)| p.map(|p| (p - room::truth_at(&scenario, pose)).norm()))
            .collect()
    };
    let e_true = errors_with(&truth[..2]);
    // The poses both the true C2 and `c2` localize: how many, and the mean and max error with
    // each.
    let room_against_true = |c2: &Camera| {
        let e_adj = errors_with(&[truth[0].clone(), c2.clone()]);
        let (both_true, both_adj): (Vec<f64>, Vec<f64>) = e_true
            .iter()
            .zip(&e_adj)
            .filter_map(|(a, b)| Some(((*a)?, (*b)?)))
            .unzip();
        (
            both_true.len(),
            room::mean_max(&both_true),
            room::mean_max(&both_adj),
        )
    };
    for (m, start) in c2_models.iter().enumerate().take(starts.len() + 1) {
        let cams = [truth[0].clone(), (*start).clone()];
        let captures = captures_of(m, &[0, 1]);
        let t0 = Instant::now();
        let adj = adjust(&cams, &registry.designs, &[0], &captures).unwrap();
        let solve_s = t0.elapsed().as_secs_f64();
        let c2 = &adj.cameras[1];
        let (d, a) = offset(&c2.camera, &truth[1]);
        let sd = c2.centre_std_m().unwrap() * 1e3;
        let (localized, (mt, xt), (ma, xa)) = room_against_true(&c2.camera);
        let from = if m < starts.len() {
            let (d0, a0) = offset(start, &truth[1]);
            format!("started {:.1} mm, {:.2}° off", d0 * 1e3, a0)
        } else {
            "started without extrinsics".to_string()
        };
        eprintln!(
            "C2 {from}: {} robot poses, {} views of C2 ({} left out, {} unnamed): centre error \
             {:.3} mm (σ {:.3?} mm), rotation error {:.4}°, RMS {:.4} px, χ²/dof {:.2}, solved \
             in {:.2} s; room localization ({} poses) mean {:.3} mm (max {:.3}) against {:.3} \
             mm (max {:.3}) with the true C2: ×{:.2}",
            adj.robot_poses,
            c2.views,
            c2.dropped_views,
            adj.unnamed_views,
            d * 1e3,
            sd,
            a,
            c2.rms_px,
            adj.variance_factor,
            solve_s,
            localized,
            ma * 1e3,
            xa * 1e3,
            mt * 1e3,
            xt * 1e3,
            ma / mt
        );
        assert!(localized >= POSES * 2 / 3, "too few poses localized");
        assert!(d < 0.5e-3, "C2's centre {:.3} mm off", d * 1e3);
        assert!(a < 0.01, "C2's rotation {a:.4}° off");
        assert!(
            ma <= MAX_ERROR_RATIO * mt,
            "localization with the adjusted C2 {:.3} mm against {:.3} mm with the true one",
            ma * 1e3,
            mt * 1e3
        );
    }

    // C2's lens off too: held, the pose makes up for it; refined, it comes back.
    let m = c2_models.len() - 1;
    let cams = [truth[0].clone(), lens_off.clone()];
    let captures = captures_of(m, &[0, 1]);
    let (t, k0) = (&truth[1].intrinsics, &lens_off.intrinsics);
    let mut by_option = Vec::new();
    for refine in [RefineIntrinsics::Held, RefineIntrinsics::Free] {
        let options = AdjustOptions {
            refine_intrinsics: refine,
        };
        let t0 = Instant::now();
        let adj = adjust_with(&cams, &registry.designs, &[0], &captures, &options).unwrap();
        let solve_s = t0.elapsed().as_secs_f64();
        let c2 = &adj.cameras[1];
        let (d, a) = offset(&c2.camera, &truth[1]);
        let k = &c2.camera.intrinsics;
        let (localized, (mt, _), (ma, xa)) = room_against_true(&c2.camera);
        eprintln!(
            "C2 started 20 mm, 0.5° and its lens off (fx {:+.2} px, cx {:+.2} px, k1 {:+.4}), \
             intrinsics {refine:?}: {} views of C2, centre error {:.3} mm, rotation error \
             {:.4}°, fx {:+.3} px, cx {:+.3} px, k1 {:+.5} off (σ {:?}; held: {:?}), RMS {:.4} \
             px, χ²/dof {:.2}, solved in {:.2} s; room localization ({} poses) mean {:.3} mm \
             (max {:.3}) against {:.3} mm with the true C2: ×{:.2}",
            k0.fx - t.fx,
            k0.cx - t.cx,
            k0.distortion.k1 - t.distortion.k1,
            c2.views,
            d * 1e3,
            a,
            k.fx - t.fx,
            k.cx - t.cx,
            k.distortion.k1 - t.distortion.k1,
            c2.intrinsics_std(),
            c2.intrinsics_held,
            c2.rms_px,
            adj.variance_factor,
            solve_s,
            localized,
            ma * 1e3,
            xa * 1e3,
            mt * 1e3,
            ma / mt
        );
        by_option.push((d, *k, ma, c2.intrinsics_held.clone()));
    }
    let ((d_held, _, room_held, _), (d, k, room_refined, held)) =
        (by_option[0].clone(), by_option[1].clone());
    assert!(
        d < 0.1 * d_held,
        "C2's centre {d} m refined, {d_held} m held"
    );
    assert!(
        room_refined < room_held,
        "room {room_refined} m refined, {room_held} m held"
    );
    assert!(
        (k.fx - t.fx).abs() < 0.2 * (k0.fx - t.fx).abs(),
        "fx {}",
        k.fx
    );
    // cx comes back, or is held with its reason: over 30 s of driving (the CI run) its σ moves
    // the image's corner by about a pixel, the limit of what is refined.
    assert!(
        (k.cx - t.cx).abs() < 0.5 * (k0.cx - t.cx).abs()
            || (k.cx == k0.cx && held.iter().any(|why| why.starts_with("cx held"))),
        "cx {} (held: {held:?})",
        k.cx
    );
    let dk1 = |k: &Intrinsics| (k.distortion.k1 - t.distortion.k1).abs();
    assert!(dk1(&k) < 0.2 * dk1(k0), "k1 {}", k.distortion.k1);
}
