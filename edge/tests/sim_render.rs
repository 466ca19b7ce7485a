//! The simulated camera's renderer: geometry (centroids, perspective, distortion, field of
//! view), photometry (falloff, saturation, spots), blur and noise, determinism.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use edge::sim::render::quantise;
use edge::sim::{
    Disc, RenderSettings, Signal, SimCamera, SimError, Spot, beacon_discs, render_frame,
    render_signal, target_discs,
};
use nalgebra::{IsometryMatrix3, Point2, Point3, Rotation3, Translation3, Vector3};
use schemas::beacon::t_design;
use schemas::camera::{Camera, Distortion, Intrinsics, look_at};
use schemas::geometry::Pose2;
use schemas::target::Pattern;

/// An XC-ST70CE-like camera (768×576, 8.5 mm lens on 8.6 × 8.3 µm cells) with a moderate
/// barrel distortion, mounted at the paper's C1 and looking into the room.
fn paper_camera(distortion: Distortion) -> Camera {
    let intrinsics = Intrinsics {
        fx: 988.0,
        fy: 1024.0,
        cx: 383.5,
        cy: 287.5,
        distortion,
    };
    let pose = look_at(
        &Point3::new(-1.8, 1.8, 2.6),
        &Point3::new(1.0, -1.0, 0.3),
        &Vector3::z(),
    )
    .unwrap();
    Camera::new("c1", 768, 576, intrinsics).with_pose(pose)
}

fn barrel() -> Distortion {
    Distortion {
        k1: -0.25,
        k2: 0.12,
        p1: 0.0008,
        p2: -0.0005,
        k3: 0.0,
    }
}

fn flat_disc(centre: Point3<f64>, diameter_m: f64, radiance: f64) -> Disc {
    Disc {
        centre_world: centre,
        normal_world: Vector3::z_axis(),
        diameter_m,
        radiance,
        beam_exponent: 0.0,
        velocity_world: Vector3::zeros(),
    }
}

/// Intensity centroid and total of the signal above `background` in a window around `near`.
fn centroid_signal(
    s: &Signal,
    near: Point2<f64>,
    half: i64,
    background: f64,
) -> (Point2<f64>, f64) {
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    for y in (near.y.round() as i64 - half)..=(near.y.round() as i64 + half) {
        for x in (near.x.round() as i64 - half)..=(near.x.round() as i64 + half) {
            if x < 0 || y < 0 {
                continue;
            }
            if let Some(v) = s.get(x as u32, y as u32) {
                let w = v as f64 - background;
                sx += w * x as f64;
                sy += w * y as f64;
                sw += w;
            }
        }
    }
    (Point2::new(sx / sw, sy / sw), sw)
}

fn centroid_image(
    img: &image::GrayImage,
    near: Point2<f64>,
    half: i64,
    background: f64,
) -> Point2<f64> {
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    for y in (near.y.round() as i64 - half)..=(near.y.round() as i64 + half) {
        for x in (near.x.round() as i64 - half)..=(near.x.round() as i64 + half) {
            if x < 0 || y < 0 || x >= img.width() as i64 || y >= img.height() as i64 {
                continue;
            }
            let w = img.get_pixel(x as u32, y as u32).0[0] as f64 - background;
            sx += w * x as f64;
            sy += w * y as f64;
            sw += w;
        }
    }
    Point2::new(sx / sw, sy / sw)
}

/// Beacon-height points over the paper's room, seen by C1 at 2.3 to 6 m.
fn room_points() -> Vec<Point3<f64>> {
    let mut pts = Vec::new();
    for x in [-1.0, 0.0, 1.0, 2.0, 3.0] {
        for y in [-3.5, -2.0, -0.5, 1.0] {
            pts.push(Point3::new(x, y, 0.3));
        }
    }
    pts
}

#[test]
fn disc_centroid_lies_within_0_02_px_of_projected_centre_at_zero_noise() {
    let camera = paper_camera(barrel());
    let settings = RenderSettings {
        blur_sigma_px: 0.6,
        ..RenderSettings::noiseless()
    };
    let sim = SimCamera::new(&camera, &settings).unwrap();
    let mut worst_signal: f64 = 0.0;
    let mut worst_frame: f64 = 0.0;
    let mut seen = 0;
    for p in room_points() {
        let projected = camera.project(&p).unwrap();
        if !camera.contains_pixel(&projected)
            || projected.x < 10.0
            || projected.y < 10.0
            || projected.x > 757.0
            || projected.y > 565.0
        {
            continue;
        }
        seen += 1;
        // 2 cm paper disc, below saturation so the centroid is unclipped.
        let disc = flat_disc(p, 0.02, 200.0);
        let signal = sim.signal(&[disc]).unwrap();
        let (c, _) = centroid_signal(&signal, projected, 8, 0.0);
        worst_signal = worst_signal.max((c - projected).norm());
        let frame = sim.render(&[disc], 1).unwrap();
        let c8 = centroid_image(&frame, projected, 8, 0.0);
        worst_frame = worst_frame.max((c8 - projected).norm());
    }
    println!(
        "{seen} discs: worst centroid offset {worst_signal:.4} px (signal), {worst_frame:.4} px (8-bit frame)"
    );
    assert!(seen >= 10, "only {seen} test points in view");
    assert!(
        worst_signal < 0.02,
        "signal centroid off by {worst_signal} px"
    );
    assert!(worst_frame < 0.02, "8-bit centroid off by {worst_frame} px");
}

#[test]
fn perspective_offset_of_disc_centroid_grows_as_the_disc_nears_the_camera() {
    // A large disc close to the camera, steeply inclined: the far half is foreshortened, so the
    // image centroid moves measurably from the projected centre; at the paper's distances
    // the same disc's offset is tiny.
    let camera = paper_camera(Distortion::default());
    let settings = RenderSettings {
        supersample: 16,
        blur_sigma_px: 0.6,
        ..RenderSettings::noiseless()
    };
    let sim = SimCamera::new(&camera, &settings).unwrap();
    let centre = camera.centre_in_world().unwrap();
    let far = Point3::new(2.0, -2.0, 0.3);
    let dir = (far - centre).normalize();
    let offset_at = |dist: f64, diameter: f64| {
        let p = centre + dir * dist;
        let projected = camera.project(&p).unwrap();
        let signal = sim.signal(&[flat_disc(p, diameter, 100.0)]).unwrap();
        let (c, _) = centroid_signal(&signal, projected, 40, 0.0);
        (c - projected).norm()
    };
    let near = offset_at(0.5, 0.05);
    let paper = offset_at(5.0, 0.02);
    println!("perspective offset: 5 cm disc at 0.5 m {near:.4} px; 2 cm disc at 5 m {paper:.5} px");
    assert!(near > 0.05, "near offset {near}");
    assert!(paper < 0.005, "paper-distance offset {paper}");
}

#[test]
fn face_on_disc_flux_falls_as_inverse_square_of_distance() {
    let camera = paper_camera(Distortion::default());
    let sim = SimCamera::new(&camera, &RenderSettings::noiseless()).unwrap();
    let pose = camera.pose().unwrap();
    let centre = camera.centre_in_world().unwrap();
    let axis = pose.inverse().rotation * Vector3::z();
    let normal = nalgebra::Unit::new_normalize(-axis);
    let flux = |d: f64| {
        let p = centre + axis * d;
        let disc = Disc {
            normal_world: normal,
            ..flat_disc(p, 0.03, 100.0)
        };
        let projected = camera.project(&p).unwrap();
        centroid_signal(&sim.signal(&[disc]).unwrap(), projected, 30, 0.0).1
    };
    let (f2, f4) = (flux(2.0), flux(4.0));
    let ratio = f2 / f4;
    assert!((ratio - 4.0).abs() < 0.04, "flux ratio {ratio}");
    // And the flux is radiance × the disc's image area (π r² f²/d² px²).
    let area = std::f64::consts::PI * (0.015f64 * 988.0 / 2.0) * (0.015 * 1024.0 / 2.0);
    assert!(
        (f2 / 100.0 - area).abs() / area < 0.01,
        "flux {f2} vs area {area}"
    );
}

#[test]
fn beam_exponent_dims_a_disc_seen_off_axis() {
    let camera = paper_camera(Distortion::default());
    let sim = SimCamera::new(&camera, &RenderSettings::noiseless()).unwrap();
    let p = Point3::new(1.0, -1.0, 0.3);
    let projected = camera.project(&p).unwrap();
    let lambertian = centroid_signal(
        &sim.signal(&[flat_disc(p, 0.03, 100.0)]).unwrap(),
        projected,
        12,
        0.0,
    )
    .1;
    let narrow = Disc {
        beam_exponent: 2.0,
        ..flat_disc(p, 0.03, 100.0)
    };
    let dimmed = centroid_signal(&sim.signal(&[narrow]).unwrap(), projected, 12, 0.0).1;
    let to_cam = (camera.centre_in_world().unwrap() - p).normalize();
    let cos_theta = to_cam.z;
    let expected = cos_theta.powi(2);
    assert!(((dimmed / lambertian) - expected).abs() < 1e-3);
}

#[test]
fn disc_seen_from_behind_is_invisible() {
    let camera = paper_camera(Distortion::default());
    let sim = SimCamera::new(&camera, &RenderSettings::noiseless()).unwrap();
    let p = Point3::new(1.0, -1.0, 0.3);
    let down = Disc {
        normal_world: -Vector3::z_axis(),
        ..flat_disc(p, 0.02, 200.0)
    };
    let s = sim.signal(&[down]).unwrap();
    assert!(s.data.iter().all(|v| *v == 0.0));
}

#[test]
fn disc_outside_the_field_of_view_is_not_drawn_even_where_distortion_folds_back() {
    // Strong barrel distortion folds rays far outside the view back into the image; a disc
    // beside the camera must not appear.
    let strong = Distortion {
        k1: -0.45,
        k2: 0.1,
        ..Distortion::default()
    };
    let camera = paper_camera(strong);
    let sim = SimCamera::new(&camera, &RenderSettings::noiseless()).unwrap();
    let behind_the_edge = Point3::new(-4.5, 4.5, 0.3);
    let s = sim
        .signal(&[flat_disc(behind_the_edge, 0.05, 200.0)])
        .unwrap();
    assert!(s.data.iter().all(|v| *v == 0.0));
}

#[test]
fn motion_blur_smears_the_disc_along_its_velocity_about_its_mid_exposure_position() {
    let camera = paper_camera(Distortion::default());
    let settings = RenderSettings {
        exposure_s: 0.04,
        ..RenderSettings::noiseless()
    };
    let sim = SimCamera::new(&camera, &settings).unwrap();
    let p = Point3::new(1.0, -1.0, 0.3);
    let moving = Disc {
        velocity_world: Vector3::new(2.0, 0.0, 0.0),
        ..flat_disc(p, 0.02, 100.0)
    };
    let projected = camera.project(&p).unwrap();
    let still = sim.signal(&[flat_disc(p, 0.02, 100.0)]).unwrap();
    let smeared = sim.signal(&[moving]).unwrap();
    let (c_still, f_still) = centroid_signal(&still, projected, 30, 0.0);
    let (c_move, f_move) = centroid_signal(&smeared, projected, 30, 0.0);
    // Same flux, centroid (almost) unmoved, extent along the image of +X much larger.
    assert!((f_move - f_still).abs() / f_still < 0.01);
    assert!((c_move - c_still).norm() < 0.1, "{c_move} vs {c_still}");
    let motion = camera.project(&(p + Vector3::new(0.04, 0.0, 0.0))).unwrap()
        - camera.project(&(p - Vector3::new(0.04, 0.0, 0.0))).unwrap();
    let dir = motion.normalize();
    let spread = |s: &Signal, c: Point2<f64>| {
        let (mut along, mut across, mut w) = (0.0f64, 0.0f64, 0.0f64);
        for (i, v) in s.data.iter().enumerate() {
            if *v > 0.0 {
                let d = Point2::new((i % 768) as f64, (i / 768) as f64) - c;
                let a = d.dot(&dir);
                along += *v as f64 * a * a;
                across += *v as f64 * (d.norm_squared() - a * a);
                w += *v as f64;
            }
        }
        ((along / w).sqrt(), (across / w).sqrt())
    };
    let (along, across) = spread(&smeared, c_move);
    let (along0, _) = spread(&still, c_still);
    // A uniform smear of length L has standard deviation L/√12.
    let expected = (along0.powi(2) + motion.norm().powi(2) / 12.0).sqrt();
    assert!(
        (along - expected).abs() / expected < 0.05,
        "along {along} vs {expected}"
    );
    assert!(across < along / 2.0);
}

#[test]
fn same_seed_gives_the_same_frame_and_another_seed_another() {
    let camera = paper_camera(barrel());
    let design = t_design("r1", 0.10, 0.06, 0.30);
    let discs = beacon_discs(
        &design,
        &Pose2 {
            x_m: 1.0,
            y_m: -1.0,
            yaw_rad: 0.3,
        },
        0.3,
        0.1,
        400.0,
    );
    let settings = RenderSettings::default();
    let a = render_frame(&camera, &discs, &settings, 42).unwrap();
    let b = render_frame(&camera, &discs, &settings, 42).unwrap();
    let c = render_frame(&camera, &discs, &settings, 43).unwrap();
    assert_eq!(a.as_raw(), b.as_raw());
    assert_ne!(a.as_raw(), c.as_raw());
}

#[test]
fn rendered_frame_is_the_quantised_signal_of_the_same_seed() {
    // Overlapping moving discs (two robots' beacons a few mm apart, blurred into each other)
    // over a floor spot, default noise: `render` takes a shortcut (noise over the cached
    // background, then only the discs' pixels again); it must give exactly the frame that
    // quantising the full float signal gives.
    let camera = paper_camera(barrel());
    let settings = RenderSettings {
        spots: vec![Spot {
            centre_world: Point3::new(1.2, -1.0, 0.0),
            normal_world: Vector3::z_axis(),
            radius_m: 0.3,
            level: 60.0,
        }],
        ..RenderSettings::default()
    };
    let design = t_design("r1", 0.10, 0.06, 0.30);
    let pose = |x_m: f64| Pose2 {
        x_m,
        y_m: -1.0,
        yaw_rad: 0.3,
    };
    let mut discs = beacon_discs(&design, &pose(1.0), 0.3, 0.1, 400.0).to_vec();
    discs.extend(beacon_discs(&design, &pose(1.004), 0.3, -0.1, 900.0));
    let sim = SimCamera::new(&camera, &settings).unwrap();
    let signal = sim.signal(&discs).unwrap();
    for seed in [1, 2, 99] {
        let frame = sim.render(&discs, seed).unwrap();
        let reference = quantise(&signal, &settings, seed);
        assert_eq!(frame.as_raw(), reference.as_raw(), "seed {seed}");
    }
}

#[test]
fn noise_is_independent_from_frame_to_frame_at_each_pixel() {
    // The noise is read from a shared buffer at a per-frame offset (edge::sim::render docs):
    // at one pixel, successive frames must still look like independent draws.
    let camera = paper_camera(Distortion::default());
    let settings = RenderSettings {
        ambient: 100.0,
        read_noise_sigma: 3.0,
        ..RenderSettings::noiseless()
    };
    let sim = SimCamera::new(&camera, &settings).unwrap();
    let frames: Vec<Vec<f64>> = (0..40)
        .map(|seed| {
            let f = sim.render(&[], seed).unwrap();
            // Every 97th pixel: 4 561 pixels per frame.
            f.as_raw()
                .iter()
                .step_by(97)
                .map(|&v| v as f64 - 100.0)
                .collect()
        })
        .collect();
    let var = 9.0 + 1.0 / 12.0;
    let pairs = |lag: usize| {
        let mut sum = 0.0;
        let mut n = 0.0;
        for k in 0..frames.len() - lag {
            for (a, b) in frames[k].iter().zip(&frames[k + lag]) {
                sum += a * b;
                n += 1.0;
            }
        }
        sum / n / var
    };
    // 40 frames × 4 561 pixels: a correlation's sampling σ is about 1/√(39·4561) = 0.0024.
    for lag in [1, 2, 7] {
        let c = pairs(lag);
        assert!(c.abs() < 0.012, "frame lag {lag}: correlation {c}");
    }
    let same = pairs(0);
    assert!((same - 1.0).abs() < 0.03, "variance ratio {same}");
}

#[test]
fn background_noise_has_the_variance_of_read_plus_shot_noise() {
    let camera = paper_camera(Distortion::default());
    let settings = RenderSettings {
        ambient: 50.0,
        read_noise_sigma: 2.0,
        shot_noise_gain: 0.25,
        ..RenderSettings::noiseless()
    };
    let frame = render_frame(&camera, &[], &settings, 7).unwrap();
    let n = frame.as_raw().len() as f64;
    let mean = frame.as_raw().iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = frame
        .as_raw()
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    // 2² read + 0.25·50 shot + 1/12 quantisation.
    let expected = 4.0 + 12.5 + 1.0 / 12.0;
    assert!((mean - 50.0).abs() < 0.05, "mean {mean}");
    assert!(
        (var - expected).abs() / expected < 0.02,
        "variance {var} vs {expected}"
    );
}

#[test]
fn bright_disc_saturates_at_the_sensor_clip() {
    let camera = paper_camera(Distortion::default());
    let settings = RenderSettings {
        saturation: 230.0,
        ..RenderSettings::noiseless()
    };
    let p = Point3::new(1.0, -1.0, 0.3);
    let frame = render_frame(&camera, &[flat_disc(p, 0.05, 1000.0)], &settings, 0).unwrap();
    let peak = frame.as_raw().iter().max().copied().unwrap();
    assert_eq!(peak, 230);
    let projected = camera.project(&p).unwrap();
    let centre = frame
        .get_pixel(projected.x.round() as u32, projected.y.round() as u32)
        .0[0];
    assert_eq!(centre, 230);
}

#[test]
fn floor_spot_brightens_the_background_around_its_image_only() {
    let camera = paper_camera(Distortion::default());
    let spot_at = Point3::new(1.5, -2.0, 0.0);
    let settings = RenderSettings {
        ambient: 10.0,
        spots: vec![Spot {
            centre_world: spot_at,
            normal_world: Vector3::z_axis(),
            radius_m: 0.2,
            level: 100.0,
        }],
        ..RenderSettings::noiseless()
    };
    let s = render_signal(&camera, &[], &settings).unwrap();
    let c = camera.project(&spot_at).unwrap();
    let at_centre = s.get(c.x.round() as u32, c.y.round() as u32).unwrap();
    assert!((at_centre - 110.0).abs() < 3.0, "{at_centre}");
    assert_eq!(s.get(5, 5).unwrap(), 10.0);
}

#[test]
fn beacon_discs_place_the_t_at_the_robot_pose() {
    let design = t_design("r1", 0.10, 0.06, 0.30);
    let discs = beacon_discs(
        &design,
        &Pose2 {
            x_m: 2.0,
            y_m: 1.0,
            yaw_rad: std::f64::consts::FRAC_PI_2,
        },
        0.3,
        0.0,
        400.0,
    );
    let [a, b, c, d] = discs.map(|d| d.centre_world);
    assert!((c - Point3::new(2.0, 1.0, 0.3)).norm() < 1e-12);
    assert!(
        (a - Point3::new(2.0, 1.1, 0.3)).norm() < 1e-12,
        "A ahead (+y)"
    );
    assert!(
        (b - Point3::new(1.94, 1.0, 0.3)).norm() < 1e-12,
        "B on the left (−x)"
    );
    assert!((d - Point3::new(2.06, 1.0, 0.3)).norm() < 1e-12);
    assert!((discs[0].velocity_world - Vector3::new(0.0, 0.3, 0.0)).norm() < 1e-12);
}

#[test]
fn target_dots_face_a_camera_that_looks_along_the_target_z_axis() {
    let pattern = Pattern {
        rows: 5,
        cols: 6,
        spacing_m: 0.03,
        dot_diameter_m: 0.01,
    };
    // Camera at the world origin looking along +Z; target 0.6 m ahead, axes aligned.
    let camera = Camera::new(
        "t",
        768,
        576,
        Intrinsics {
            fx: 988.0,
            fy: 1024.0,
            cx: 383.5,
            cy: 287.5,
            distortion: Distortion::default(),
        },
    )
    .with_pose(IsometryMatrix3::identity());
    let world_from_target =
        IsometryMatrix3::from_parts(Translation3::new(-0.15, -0.06, 0.6), Rotation3::identity());
    let discs = target_discs(&pattern, &world_from_target, 150.0);
    assert_eq!(discs.len(), 30);
    let s = render_signal(&camera, &discs, &RenderSettings::noiseless()).unwrap();
    for disc in &discs {
        let p = camera.project(&disc.centre_world).unwrap();
        let (c, flux) = centroid_signal(&s, p, 14, 0.0);
        assert!(flux > 0.0);
        assert!((c - p).norm() < 0.02, "dot at {p}: centroid {c}");
    }
}

#[test]
fn camera_without_extrinsics_is_refused_with_its_name() {
    let camera = paper_camera(Distortion::default());
    let unplaced = Camera::new("c9", 768, 576, camera.intrinsics);
    let err = render_frame(&unplaced, &[], &RenderSettings::default(), 0).unwrap_err();
    assert!(matches!(err, SimError::Camera { ref camera, .. } if camera == "c9"));
}

#[test]
fn non_finite_disc_and_bad_setting_are_refused_naming_them() {
    let camera = paper_camera(Distortion::default());
    let mut bad = flat_disc(Point3::new(1.0, -1.0, 0.3), 0.02, 100.0);
    bad.diameter_m = f64::NAN;
    let ok = flat_disc(Point3::new(1.0, -1.0, 0.3), 0.02, 100.0);
    let err = render_frame(&camera, &[ok, bad], &RenderSettings::default(), 0).unwrap_err();
    assert!(matches!(err, SimError::Disc { index: 1, .. }), "{err}");
    let settings = RenderSettings {
        supersample: 0,
        ..RenderSettings::default()
    };
    let err = render_frame(&camera, &[], &settings, 0).unwrap_err();
    assert!(
        matches!(
            err,
            SimError::Setting {
                field: "supersample",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn beacon_disc_at_the_papers_8_m_limit_stands_out_of_the_background() {
    // Camera 2.3 m above the beacon plane, beacon 8 m away (paper §2.1's limit), default
    // sensor and BEACON_RADIANCE: the disc's brightest pixel is far above the noise.
    let centre = Point3::new(0.0, 0.0, 2.6);
    let horizontal = (8.0f64 * 8.0 - 2.3 * 2.3).sqrt();
    let p = Point3::new(horizontal, 0.0, 0.3);
    let camera = Camera::new(
        "far",
        768,
        576,
        Intrinsics {
            fx: 748.0,
            fy: 759.0,
            cx: 383.5,
            cy: 287.5,
            distortion: Distortion::default(),
        },
    )
    .with_pose(look_at(&centre, &p, &Vector3::z()).unwrap());
    let design = t_design("r1", 0.10, 0.06, 0.30);
    let discs = beacon_discs(
        &design,
        &Pose2 {
            x_m: p.x,
            y_m: p.y,
            yaw_rad: 0.0,
        },
        0.0,
        0.0,
        edge::sim::render::BEACON_RADIANCE,
    );
    let settings = RenderSettings {
        read_noise_sigma: 0.0,
        shot_noise_gain: 0.0,
        ..RenderSettings::default()
    };
    let s = render_signal(&camera, &discs[2..3], &settings).unwrap();
    let peak = s.data.iter().copied().fold(0.0f32, f32::max) - settings.ambient as f32;
    println!("2 cm beacon disc at 8 m: peak {peak:.1} grey levels above ambient");
    // Ten standard deviations of the default noise at that level (read 1.5, gain 0.25).
    let sigma = (1.5f32 * 1.5 + 0.25 * (peak + 12.0)).sqrt();
    assert!(peak > 10.0 * sigma, "peak {peak} vs σ {sigma}");
}

#[test]
fn sharp_disc_centroid_shows_pixel_locking_that_the_optical_blur_removes() {
    // The intensity centroid of a disc only 1.5–4 px across is biased towards pixel centres
    // ("pixel locking") when nothing blurs it; a physical blur of 0.6 px applied before the
    // pixels integrate removes it. Same discs as the 0.02 px test, blur off and on.
    let camera = paper_camera(barrel());
    let worst = |blur: f64| {
        let settings = RenderSettings {
            blur_sigma_px: blur,
            ..RenderSettings::noiseless()
        };
        let sim = SimCamera::new(&camera, &settings).unwrap();
        let mut worst: f64 = 0.0;
        for p in room_points() {
            let projected = camera.project(&p).unwrap();
            if projected.x < 10.0
                || projected.y < 10.0
                || projected.x > 757.0
                || projected.y > 565.0
            {
                continue;
            }
            let signal = sim.signal(&[flat_disc(p, 0.02, 200.0)]).unwrap();
            let (c, _) = centroid_signal(&signal, projected, 8, 0.0);
            worst = worst.max((c - projected).norm());
        }
        worst
    };
    let (sharp, blurred) = (worst(0.0), worst(0.6));
    println!("worst centroid offset: {sharp:.4} px without blur, {blurred:.4} px with σ = 0.6 px");
    assert!(sharp > 0.03, "sharp {sharp}");
    assert!(blurred < sharp / 5.0, "blurred {blurred}");
}
