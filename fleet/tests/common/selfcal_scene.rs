//! Scenes for the self-calibration's tests and benchmarks: a ring of cameras, cameras
//! perturbed from the truth, and the views of robots at given poses.

use nalgebra::Vector3;
use rand::Rng;
use rand_distr::{Distribution, Normal};
use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;

use super::synthetic::{camera, design_world};

/// `n` cameras on a circle of `radius_m` around the origin at `height_m`, each looking at the
/// middle of the floor (a motion-capture ring; 768×576, f ≈ 1000 px).
pub fn camera_ring(n: usize, radius_m: f64, height_m: f64) -> Vec<Camera> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let (s, c) = a.sin_cos();
            camera(
                &format!("c{}", i + 1),
                [radius_m * c, radius_m * s, height_m],
                [0.0, 0.0, 0.0],
            )
        })
        .collect()
}

/// `camera` moved by `shift_m` in a random direction and turned by `turn_rad` about a random
/// axis (both exactly those sizes).
pub fn perturbed<R: Rng>(camera: &Camera, shift_m: f64, turn_rad: f64, rng: &mut R) -> Camera {
    let unit = |rng: &mut R| loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        if let Some(u) = v.try_normalize(0.1) {
            break u;
        }
    };
    let shift = unit(rng) * shift_m;
    camera.moved(&shift, &nalgebra::Rotation3::new(unit(rng) * turn_rad))
}

/// The self-calibration's captures of robots at the given poses (one capture per entry: each
/// robot's (x, y, yaw)), every camera that sees all four discs in its image reporting them with
/// Gaussian noise `sigma_px` and the robot's name.
pub fn selfcal_captures<R: Rng>(
    cameras: &[Camera],
    designs: &[BeaconDesign],
    poses: &[Vec<[f64; 3]>],
    sigma_px: f64,
    rng: &mut R,
) -> Vec<fleet::selfcal::Capture> {
    let noise = Normal::new(0.0, sigma_px).ok();
    poses
        .iter()
        .enumerate()
        .map(|(k, robots)| {
            let mut views = Vec::new();
            for (c, camera) in cameras.iter().enumerate() {
                'robots: for (r, [x, y, yaw]) in robots.iter().enumerate() {
                    let mut elements = Vec::with_capacity(4);
                    for w in design_world(&designs[r], *x, *y, *yaw) {
                        let Ok(px) = camera.project(&w) else {
                            continue 'robots;
                        };
                        if !camera.contains_pixel(&px) {
                            continue 'robots;
                        }
                        let (du, dv) = match &noise {
                            Some(n) => (n.sample(rng), n.sample(rng)),
                            None => (0.0, 0.0),
                        };
                        elements.push(fleet::localize::Centroid::isotropic(
                            nalgebra::Point2::new(px.x + du, px.y + dv),
                            sigma_px,
                        ));
                    }
                    if let Ok(elements) = elements.try_into() {
                        views.push(fleet::selfcal::View {
                            camera: c,
                            robot: Some(r),
                            elements,
                        });
                    }
                }
            }
            fleet::selfcal::Capture {
                label: format!("capture {}", k + 1),
                views,
            }
        })
        .collect()
}
