//! Synthetic observations for the fleet's tests and benchmarks: a design at a pose, projected
//! through cameras, with Gaussian pixel noise of `sigma_px` (0 for exact centroids); and the
//! paper's room (cameras C1–C3 of §6). One home for the fleet's unit tests (`localize` includes
//! this file by path), integration tests and benchmarks.

use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use schemas::beacon::{BeaconDesign, Element};
use schemas::camera::{Camera, Distortion, Intrinsics, look_at};
use schemas::messages::{BeaconObservation, ElementCentroid, Observation, PixelCov, Scan};

/// A 768×576 camera (f = 988 px, mild distortion) at `centre` looking at `target`.
pub fn camera(name: &str, centre: [f64; 3], target: [f64; 3]) -> Camera {
    let pose = look_at(&Point3::from(centre), &Point3::from(target), &Vector3::z());
    let intrinsics = Intrinsics {
        fx: 988.0,
        fy: 1024.0,
        cx: 383.5,
        cy: 287.5,
        distortion: Distortion {
            k1: -0.2,
            k2: 0.05,
            ..Default::default()
        },
    };
    let cam = Camera::new(name, 768, 576, intrinsics);
    match pose {
        Some(p) => cam.with_pose(p),
        None => cam,
    }
}

/// A camera of the paper's room at `centre`, aimed at the middle of the room: 768×576 with an
/// 8.5 mm lens on a 2/3" CCD (≈ 740 px focal length).
pub fn paper_camera(name: &str, centre: [f64; 3], distortion: Distortion) -> Camera {
    let intrinsics = Intrinsics {
        fx: 740.0,
        fy: 740.0,
        cx: 383.5,
        cy: 287.5,
        distortion,
    };
    let cam = Camera::new(name, 768, 576, intrinsics);
    match look_at(
        &Point3::from(centre),
        &Point3::new(1.4, -0.8, 0.0),
        &Vector3::z(),
    ) {
        Some(pose) => cam.with_pose(pose),
        None => cam,
    }
}

/// Cameras C1–C3 of the paper's §6 at their positions, with barrel distortion.
pub fn paper_cameras() -> Vec<Camera> {
    let d = Distortion {
        k1: -0.25,
        k2: 0.08,
        p1: 0.0008,
        p2: -0.0005,
        k3: 0.0,
    };
    vec![
        paper_camera("c1", [-1.8, 1.8, 2.6], d),
        paper_camera("c2", [1.1, -4.4, 2.6], d),
        paper_camera("c3", [4.8, -1.3, 2.5], d),
    ]
}

/// The world positions of a design's four elements for a robot at (x, y, yaw), in A–D order.
pub fn design_world(design: &BeaconDesign, x: f64, y: f64, yaw: f64) -> [Point3<f64>; 4] {
    Element::ALL.map(|e| element_world(design, e, x, y, yaw))
}

/// The world position of a design's element for a robot at (x, y, yaw).
pub fn element_world(design: &BeaconDesign, e: Element, x: f64, y: f64, yaw: f64) -> Point3<f64> {
    let r = design.element(e);
    let (s, c) = yaw.sin_cos();
    Point3::new(x + c * r.x - s * r.y, y + s * r.x + c * r.y, r.z)
}

/// What `camera` would report at `stamp_ns` for robots at the given poses (robots it cannot
/// see are left out).
pub fn observation<R: Rng>(
    camera: &Camera,
    stamp_ns: u64,
    robots: &[(&BeaconDesign, [f64; 3])],
    sigma_px: f64,
    rng: &mut R,
) -> Observation {
    let noise = Normal::new(0.0, sigma_px.max(1e-12)).ok();
    let mut beacons = Vec::new();
    'robots: for (design, [x, y, yaw]) in robots {
        let mut elements = Vec::with_capacity(4);
        for e in Element::ALL {
            let Ok(px) = camera.project(&element_world(design, e, *x, *y, *yaw)) else {
                continue 'robots;
            };
            if !camera.contains_pixel(&px) {
                continue 'robots;
            }
            let (du, dv) = match (&noise, sigma_px > 0.0) {
                (Some(n), true) => (n.sample(rng), n.sample(rng)),
                _ => (0.0, 0.0),
            };
            elements.push(ElementCentroid {
                u_px: px.x + du,
                v_px: px.y + dv,
                cov: PixelCov::isotropic(sigma_px.max(0.01)),
            });
        }
        let Ok(elements) = <[ElementCentroid; 4]>::try_from(elements) else {
            continue;
        };
        beacons.push(BeaconObservation {
            robot: Some(design.robot.clone()),
            elements,
            score: 1.0,
        });
    }
    Observation {
        camera: camera.name.clone(),
        seq: stamp_ns / 1000,
        stamp_ns,
        image_width_px: camera.width,
        image_height_px: camera.height,
        scan: Scan::FullFrame,
        beacons,
        blobs: vec![],
    }
}
