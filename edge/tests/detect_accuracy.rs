//! The accuracy benchmark (BENCHMARKS.md, "Detection"): RMS centroid error against the true
//! disc centre, per centroid method and disc size, at noise σ = 2 grey levels, with fixed seeds.
//! Run `cargo test -p edge --test detect_accuracy -- --nocapture` to print the table.
//! Also validates the covariance: normalised squared errors eᵀΣ⁻¹e/2 average ≈ 1.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod detect_common;

use detect_common::{PxDisc, Rng, Scene, render};
use edge::detect::{BlobStats, CentroidMethod, DetectConfig, FrameView, Method, segment};
use nalgebra::Point2;

const SIZES_PX: [f64; 7] = [3.0, 4.0, 5.0, 6.0, 8.0, 12.0, 20.0];
const GRID: usize = 8;
const FRAMES_PER_SIZE: u64 = 4;
/// Disc level above the background: a bright LED that does not saturate (contrast 180).
const LEVEL: f64 = 180.0;

struct Row {
    size: f64,
    found: usize,
    total: usize,
    rms: [f64; 4],
    nees: f64,
}

fn nearest<'a>(blobs: &'a [BlobStats], p: &Point2<f64>, reach: f64) -> Option<&'a BlobStats> {
    blobs
        .iter()
        .filter(|b| (b.centroid - p).norm() < reach)
        .min_by(|a, b| (a.centroid - p).norm().total_cmp(&(b.centroid - p).norm()))
}

/// `config` for these scenes' sensor: uniform noise, no shot noise.
fn uniform_noise(mut config: DetectConfig) -> DetectConfig {
    config.blobs.shot_noise_gain = 0.0;
    config
}

fn run(size: f64, scene: &Scene) -> Row {
    let spacing = (size * 2.5 + 12.0).ceil();
    let dim = (spacing * GRID as f64 + spacing) as u32;
    let default = uniform_noise(DetectConfig::default());
    let paper = uniform_noise(DetectConfig::paper());
    let methods = [
        (&default, CentroidMethod::Intensity),
        (&default, CentroidMethod::EllipseCentre),
        (&default, CentroidMethod::BoxCentre),
        (&paper, CentroidMethod::BoxCentre),
    ];
    let mut sq = [0.0; 4];
    let mut n = [0usize; 4];
    let (mut nees, mut nees_n) = (0.0, 0usize);
    let mut total = 0;
    for frame_no in 0..FRAMES_PER_SIZE {
        let mut rng = Rng::new(1000 * size as u64 + frame_no);
        let discs: Vec<PxDisc> = (0..GRID * GRID)
            .map(|i| {
                let (gx, gy) = ((i % GRID) as f64, (i / GRID) as f64);
                PxDisc::round(
                    spacing * (gx + 1.0) + rng.range(-0.5, 0.5),
                    spacing * (gy + 1.0) + rng.range(-0.5, 0.5),
                    size,
                    LEVEL,
                )
            })
            .collect();
        total += discs.len();
        let data = render(dim, dim, &discs, scene, 7 + frame_no);
        let frame = FrameView::new(dim, dim, &data).unwrap();
        let blob_sets: Vec<Vec<BlobStats>> = [&default, &paper]
            .iter()
            .map(|c| {
                segment(&frame, &[], c)
                    .0
                    .into_iter()
                    .filter(|b| c.is_disc(b))
                    .collect()
            })
            .collect();
        for d in &discs {
            for (k, (cfg, cm)) in methods.iter().enumerate() {
                let set = if cfg.method == Method::Paper {
                    &blob_sets[1]
                } else {
                    &blob_sets[0]
                };
                let Some(b) = nearest(set, &d.centre, size / 2.0 + 1.5) else {
                    continue;
                };
                let c = DetectConfig {
                    centroid: Some(*cm),
                    ..(*cfg).clone()
                };
                let e = c.element_of(b);
                let err = e.centroid - d.centre;
                sq[k] += err.norm_squared();
                n[k] += 1;
                if k == 0 {
                    let inv = e.cov.try_inverse().unwrap();
                    nees += (err.transpose() * inv * err)[(0, 0)] / 2.0;
                    nees_n += 1;
                }
            }
        }
    }
    Row {
        size,
        found: n[0],
        total,
        rms: std::array::from_fn(|k| {
            if n[k] > 0 {
                (sq[k] / n[k] as f64).sqrt()
            } else {
                f64::NAN
            }
        }),
        nees: nees / nees_n.max(1) as f64,
    }
}

fn table(scene: &Scene) -> Vec<Row> {
    SIZES_PX.iter().map(|&s| run(s, scene)).collect()
}

fn print(title: &str, rows: &[Row]) {
    println!("\n{title}");
    println!(
        "| disc px | found | intensity (default) | ellipse centre | box centre | paper (Prewitt+Otsu, box) | mean eᵀΣ⁻¹e/2 |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    for r in rows {
        println!(
            "| {} | {}/{} | {:.4} | {:.4} | {:.4} | {:.4} | {:.2} |",
            r.size, r.found, r.total, r.rms[0], r.rms[1], r.rms[2], r.rms[3], r.nees
        );
    }
}

#[test]
fn intensity_centroid_is_within_five_hundredths_of_a_pixel_at_noise_two() {
    let scene = Scene {
        ambient: 20.0,
        blur_sigma: 0.8,
        noise_sigma: 2.0,
        gradient_per_px: 0.0,
    };
    let rows = table(&scene);
    print(
        "RMS centroid error, px (noise σ = 2, blur σ = 0.8 px, contrast 180)",
        &rows,
    );
    for r in &rows {
        assert_eq!(r.found, r.total, "size {}: missed discs", r.size);
        if r.size >= 4.0 {
            assert!(
                r.rms[0] <= 0.05,
                "size {}: intensity RMS {}",
                r.size,
                r.rms[0]
            );
            // The default is the best of the methods measured.
            for k in 1..4 {
                assert!(
                    r.rms[0] <= r.rms[k],
                    "size {}: method {k} beats the default",
                    r.size
                );
            }
            assert!(
                (0.6..1.6).contains(&r.nees),
                "size {}: covariance off, NEES {}",
                r.size,
                r.nees
            );
        }
    }
}

#[test]
fn covariance_tracks_the_noise_level() {
    // At σ = 4 the errors double and the covariance follows: NEES stays near 1.
    let scene = Scene {
        ambient: 40.0,
        blur_sigma: 1.2,
        noise_sigma: 4.0,
        gradient_per_px: 0.0,
    };
    let rows: Vec<Row> = [4.0, 8.0].iter().map(|&s| run(s, &scene)).collect();
    print(
        "RMS centroid error, px (noise σ = 4, blur σ = 1.2 px, contrast 180)",
        &rows,
    );
    for r in &rows {
        assert!(
            (0.6..1.6).contains(&r.nees),
            "size {}: NEES {}",
            r.size,
            r.nees
        );
    }
}

#[test]
fn sixteen_bit_frames_keep_the_precision_that_eight_bits_round_away() {
    // One analog frame of dim 4 px discs (40 grey levels above 10, analog noise 0.15), quantised
    // once to 8 bits and once to 16 bits: the 16-bit centroids are the better ones.
    let (size, spacing) = (4.0, 20.0);
    let dim = (spacing * (GRID as f64 + 1.0)) as u32;
    let mut rng = Rng::new(77);
    let discs: Vec<PxDisc> = (0..GRID * GRID)
        .map(|i| {
            let (gx, gy) = ((i % GRID) as f64 + 1.0, (i / GRID) as f64 + 1.0);
            PxDisc::round(
                spacing * gx + rng.range(-0.5, 0.5),
                spacing * gy + rng.range(-0.5, 0.5),
                size,
                40.0,
            )
        })
        .collect();
    let signal = detect_common::signal(dim, dim, &discs, 0.8);
    let analog: Vec<f64> = signal
        .iter()
        .map(|&s| 10.0 + s as f64 + 0.15 * rng.normal())
        .collect();
    let eight: Vec<u8> = analog
        .iter()
        .map(|v| v.round().clamp(0.0, 255.0) as u8)
        .collect();
    let sixteen: Vec<u16> = analog
        .iter()
        .map(|v| (v * 257.0).round().clamp(0.0, 65535.0) as u16)
        .collect();
    let config = uniform_noise(DetectConfig::default());
    let rms = |blobs: Vec<BlobStats>| {
        let mut sq = 0.0;
        for d in &discs {
            let b = nearest(&blobs, &d.centre, 3.0).expect("disc found");
            sq += (b.centroid - d.centre).norm_squared();
        }
        (sq / discs.len() as f64).sqrt()
    };
    let r8 = rms(segment(&FrameView::new(dim, dim, &eight).unwrap(), &[], &config).0);
    let r16 = rms(segment(&FrameView::new(dim, dim, &sixteen).unwrap(), &[], &config).0);
    println!("dim 4 px discs: RMS {r8:.4} px from 8 bits, {r16:.4} px from 16 bits");
    assert!(r16 < 0.7 * r8, "8-bit {r8}, 16-bit {r16}");
}

#[test]
fn through_the_simulated_camera_against_the_projected_centres() {
    // Discs of the registry's 2 cm facing the camera at the range that makes them `size` px
    // across (f = 740 px, distortion on), rendered by `edge::sim` (noise σ = 2, blur 0.8 px);
    // the truth is each disc centre projected through the camera model.
    use edge::sim::{Disc, RenderSettings, SimCamera};
    use nalgebra::{Point3, Vector3};
    use schemas::camera::Camera;
    let intr = detect_common::intrinsics_740(detect_common::LIGHTING_DISTORTION);
    // Camera at the origin looking along +Z (world = camera frame).
    let cam = Camera::new("c1", 768, 576, intr).with_pose(nalgebra::IsometryMatrix3::identity());
    let settings = RenderSettings {
        ambient: 20.0,
        read_noise_sigma: 2.0,
        shot_noise_gain: 0.0,
        blur_sigma_px: 0.8,
        ..RenderSettings::default()
    };
    let sim = SimCamera::new(&cam, &settings).unwrap();
    let config = uniform_noise(DetectConfig::default());
    println!("\nThrough edge::sim: RMS error against the projected disc centre, px (σ = 2)");
    println!("| disc px | range m | found | intensity (default) | ellipse centre | box centre |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for size in [3.0f64, 4.0, 6.0, 10.0, 20.0] {
        let range = 740.0 * 0.02 / size;
        let mut rng = Rng::new(500 + size as u64);
        let step = (size * 2.5 + 14.0).max(24.0);
        let mut discs = Vec::new();
        let mut v = 40.0;
        while v < 536.0 {
            let mut u = 40.0;
            while u < 728.0 {
                let (pu, pv) = (u + rng.range(-0.5, 0.5), v + rng.range(-0.5, 0.5));
                let n = cam
                    .pixel_to_camera_ray(nalgebra::Point2::new(pu, pv))
                    .unwrap();
                let centre = Point3::from(n.into_inner() * (range / n.z));
                discs.push(Disc {
                    centre_world: centre,
                    normal_world: -n,
                    diameter_m: 0.02,
                    radiance: 180.0,
                    beam_exponent: 0.0,
                    velocity_world: Vector3::zeros(),
                });
                u += step;
            }
            v += step;
        }
        let img = sim.render(&discs, 11).unwrap();
        let blobs: Vec<BlobStats> = segment(&FrameView::from(&img), &[], &config)
            .0
            .into_iter()
            .filter(|b| config.is_disc(b))
            .collect();
        let mut sq = [0.0; 3];
        let mut found = 0;
        for d in &discs {
            let truth = cam.project(&d.centre_world).unwrap();
            let Some(b) = nearest(&blobs, &truth, size / 2.0 + 1.5) else {
                continue;
            };
            found += 1;
            for (k, cm) in [
                CentroidMethod::Intensity,
                CentroidMethod::EllipseCentre,
                CentroidMethod::BoxCentre,
            ]
            .into_iter()
            .enumerate()
            {
                let c = DetectConfig {
                    centroid: Some(cm),
                    ..config.clone()
                };
                sq[k] += (c.element_of(b).centroid - truth).norm_squared();
            }
        }
        let rms = sq.map(|s| (s / found.max(1) as f64).sqrt());
        println!(
            "| {size} | {range:.2} | {found}/{} | {:.4} | {:.4} | {:.4} |",
            discs.len(),
            rms[0],
            rms[1],
            rms[2]
        );
        assert!(
            found as f64 >= 0.98 * discs.len() as f64,
            "size {size}: {found}/{}",
            discs.len()
        );
        if size >= 4.0 {
            assert!(rms[0] <= 0.05, "size {size}: intensity RMS {}", rms[0]);
        }
    }
}
