//! Consistency of the pose covariance on synthetic centroids: the normalized estimation error
//! squared (NEES) of (x, y, yaw), averaged over noisy frames, is its degrees of freedom (3)
//! when the covariance is honest. Centroids are the exact projections of the discs plus
//! Gaussian noise of the stated σ, so this tests the fusion alone (no image, no detector).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::synthetic::{design_world, paper_cameras};
use fleet::localize::{BeaconView, Centroid, Method, locate};
use nalgebra::{Point2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use schemas::beacon::t_design;
use schemas::geometry::wrap_angle;

/// Mean NEES of (x, y, yaw) over `poses` × `frames`, with anisotropic per-disc noise.
fn mean_nees(method: Method, n_cameras: usize, seed: u64) -> f64 {
    let cams = paper_cameras();
    let design = t_design("r1", 0.10, 0.06, 0.30);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let (poses, frames) = (12, 150);
    let mut sum = 0.0;
    let mut count = 0;
    for _ in 0..poses {
        let (x, y, yaw) = (
            rng.random_range(0.0..2.8),
            rng.random_range(-1.6..0.0),
            rng.random_range(-3.1..3.1),
        );
        let truth = design_world(&design, x, y, yaw);
        // Per camera and disc: σ between 0.03 and 0.1 px, a little anisotropic (what a detector
        // reports for discs of different sizes).
        let sigmas: Vec<[(f64, f64); 4]> = (0..n_cameras)
            .map(|_| [(); 4].map(|_| (rng.random_range(0.03..0.1), rng.random_range(0.03..0.1))))
            .collect();
        for _ in 0..frames {
            let views: Vec<BeaconView> = cams[..n_cameras]
                .iter()
                .zip(&sigmas)
                .map(|(cam, s)| {
                    let mut elements = [Centroid::isotropic(Point2::origin(), 1.0); 4];
                    for k in 0..4 {
                        let px = cam.project(&truth[k]).unwrap();
                        let (su, sv) = s[k];
                        elements[k] = Centroid {
                            pixel: Point2::new(
                                px.x + su * unit.sample(&mut rng),
                                px.y + sv * unit.sample(&mut rng),
                            ),
                            cov_px2: nalgebra::Matrix2::new(su * su, 0.0, 0.0, sv * sv),
                        };
                    }
                    BeaconView {
                        camera: cam,
                        elements,
                    }
                })
                .collect();
            let pose = locate(&design, &views, method).unwrap();
            let e = Vector3::new(
                pose.position_m.x - x,
                pose.position_m.y - y,
                wrap_angle(pose.yaw_rad - yaw),
            );
            sum += e.dot(&(pose.covariance.try_inverse().unwrap() * e));
            count += 1;
        }
    }
    sum / count as f64
}

/// NEES of 3 dof over 1800 frames: the mean has a standard error of √(6/1800) ≈ 0.06, so the
/// [0.8, 1.25] × 3 band is more than 4σ wide on either side.
fn assert_consistent(name: &str, nees: f64) {
    println!("{name}: mean NEES {nees:.3} (dof 3)");
    assert!(
        (0.8 * 3.0..=1.25 * 3.0).contains(&nees),
        "{name}: mean NEES {nees:.3}, expected 3 within [2.4, 3.75]"
    );
}

#[test]
fn default_method_covariance_is_consistent_with_two_and_three_cameras() {
    assert_consistent("default, 2 cameras", mean_nees(Method::Default, 2, 1));
    assert_consistent("default, 3 cameras", mean_nees(Method::Default, 3, 2));
}

#[test]
fn paper_method_covariance_is_consistent() {
    assert_consistent("paper, 2 cameras", mean_nees(Method::Paper, 2, 3));
}

#[test]
fn plane_method_covariance_is_consistent_with_one_camera() {
    assert_consistent("plane, 1 camera", mean_nees(Method::Plane, 1, 4));
}

/// The paper takes the heading from C→A alone (§2.1); fitting the whole T uses B and D too.
#[test]
fn fitting_all_four_discs_gives_a_better_yaw_than_c_to_a_alone() {
    use fleet::localize::{PointView, fit_t_3d, triangulate};
    use schemas::beacon::Element;
    let cams = paper_cameras();
    let design = t_design("r1", 0.10, 0.06, 0.30);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let sigma = 0.05;
    let unit = Normal::new(0.0, sigma).unwrap();
    let (mut fit_sq, mut ca_sq, mut n) = (0.0, 0.0, 0);
    for _ in 0..8 {
        let (x, y, yaw) = (
            rng.random_range(0.0..2.8),
            rng.random_range(-1.6..0.0),
            rng.random_range(-3.1..3.1),
        );
        let truth = design_world(&design, x, y, yaw);
        for _ in 0..100 {
            let mut points = Vec::new();
            for p in &truth {
                let views: Vec<PointView> = cams[..2]
                    .iter()
                    .map(|cam| {
                        let px = cam.project(p).unwrap();
                        PointView {
                            camera: cam,
                            centroid: Centroid::isotropic(
                                Point2::new(
                                    px.x + unit.sample(&mut rng),
                                    px.y + unit.sample(&mut rng),
                                ),
                                sigma,
                            ),
                        }
                    })
                    .collect();
                points.push(triangulate(&views).unwrap());
            }
            let points = [points[0], points[1], points[2], points[3]];
            let fit = fit_t_3d(&design, &points).unwrap();
            let ca = points[Element::A.index()].point - points[Element::C.index()].point;
            fit_sq += wrap_angle(fit.yaw_rad - yaw).powi(2);
            ca_sq += wrap_angle(ca.y.atan2(ca.x) - yaw).powi(2);
            n += 1;
        }
    }
    let (fit_rms, ca_rms) = ((fit_sq / n as f64).sqrt(), (ca_sq / n as f64).sqrt());
    println!(
        "RMS yaw error, 2 cameras, σ = {sigma} px: T fit {:.4}°, C→A {:.4}°",
        fit_rms.to_degrees(),
        ca_rms.to_degrees()
    );
    // 800 draws: each RMS is good to 2.5 %.
    assert!(fit_rms < 0.9 * ca_rms, "fit {fit_rms} vs C→A {ca_rms}");
}
