//! Shared scenes of the calibration tests: a strongly distorted camera, the lab and site
//! targets, lab views and upright target placements.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use edge::calib::detect_target;
use edge::detect::GrayFrame;
use edge::sim::{RenderSettings, SimCamera, target_discs};
use nalgebra::{IsometryMatrix3, Matrix3, Point2, Point3, Rotation3, Translation3, Vector3};
use schemas::camera::{Camera, look_at};
use schemas::target::Pattern;

/// Grey level of a fully covered pixel of a target dot (bright, below saturation).
pub const DOT_RADIANCE: f64 = 200.0;

#[path = "../../src/calib/fixtures.rs"]
mod lab;

/// The lab camera the calibration scenes are rendered with.
pub fn truth() -> Camera {
    lab::lab_camera()
}

pub fn lab_pattern() -> Pattern {
    Pattern {
        rows: 9,
        cols: 8,
        spacing_m: 0.025,
        dot_diameter_m: 0.01,
    }
}

pub fn site_pattern() -> Pattern {
    Pattern {
        rows: 7,
        cols: 6,
        spacing_m: 0.1,
        dot_diameter_m: 0.03,
    }
}

/// The middle of a pattern, target frame.
pub fn middle(pattern: &Pattern) -> Point3<f64> {
    Point3::new(
        (2 * pattern.cols - 1) as f64 * pattern.spacing_m / 2.0,
        (pattern.rows - 1) as f64 * pattern.spacing_m / 2.0,
        0.0,
    )
}

/// Lab views (camera_from_target): the target tilted up to ~45° and moved around the image,
/// backed off until every dot is `margin_px` inside the image.
pub fn lab_poses(cam: &Camera, pattern: &Pattern, margin_px: f64) -> Vec<IsometryMatrix3<f64>> {
    let middle = middle(pattern).coords;
    let tilts = [
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.4),
        (0.8, 0.0, 0.1, 0.04, 0.0, 0.45),
        (-0.8, 0.0, -0.1, -0.04, 0.02, 0.45),
        (0.0, 0.8, 0.2, 0.0, -0.04, 0.45),
        (0.0, -0.8, -0.2, 0.03, 0.04, 0.45),
        (0.6, 0.6, 1.2, -0.06, -0.05, 0.5),
        (-0.6, 0.6, -0.8, 0.07, 0.05, 0.5),
        (0.6, -0.6, 0.5, -0.07, 0.06, 0.5),
        (-0.6, -0.6, 2.8, 0.08, -0.06, 0.5),
        (0.7, 0.3, -2.0, 0.0, 0.07, 0.5),
        (-0.3, 0.7, 1.6, 0.05, 0.0, 0.5),
        (0.2, -0.75, -1.0, -0.05, 0.03, 0.5),
    ];
    let (w, h) = (cam.width as f64, cam.height as f64);
    tilts
        .iter()
        .map(|&(rx, ry, rz, x, y, z)| {
            let r = Rotation3::new(Vector3::new(rx, ry, rz));
            let mut z = z;
            loop {
                let t = Vector3::new(x, y, z) - r * middle;
                let pose = IsometryMatrix3::from_parts(Translation3::from(t), r);
                let inside = pattern.points().iter().all(|p| {
                    cam.project_camera_point(&(pose * p)).is_ok_and(|px| {
                        px.x > margin_px
                            && px.y > margin_px
                            && px.x < w - 1.0 - margin_px
                            && px.y < h - 1.0 - margin_px
                    })
                });
                if inside {
                    return pose;
                }
                z *= 1.05;
            }
        })
        .collect()
}

/// The target standing upright: its x axis horizontal at `yaw_rad` from world +X, its y axis
/// (the rows) pointing down, its z axis (away from the cameras that see it) horizontal.
pub fn standing_target(at: Point3<f64>, yaw_rad: f64) -> IsometryMatrix3<f64> {
    let x = Vector3::new(yaw_rad.cos(), yaw_rad.sin(), 0.0);
    let y = -Vector3::z();
    let z = x.cross(&y);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    IsometryMatrix3::from_parts(Translation3::from(at.coords), r)
}

/// A copy of `cam` at `centre` looking at `target`.
pub fn looking(cam: &Camera, centre: Point3<f64>, target: Point3<f64>) -> Camera {
    cam.clone()
        .with_pose(look_at(&centre, &target, &Vector3::z()).unwrap())
}

/// The frame `cam` (placed) captures of the target at `world_from_target`.
pub fn render(
    cam: &Camera,
    pattern: &Pattern,
    world_from_target: &IsometryMatrix3<f64>,
    seed: u64,
) -> image::GrayImage {
    let sim = SimCamera::new(cam, &RenderSettings::default()).unwrap();
    sim.render(
        &target_discs(pattern, world_from_target, DOT_RADIANCE),
        seed,
    )
    .unwrap()
}

/// A lab view rendered with the camera at the world origin.
pub fn render_lab(
    cam: &Camera,
    pattern: &Pattern,
    camera_from_target: &IsometryMatrix3<f64>,
    seed: u64,
) -> image::GrayImage {
    let at_origin = cam.clone().with_pose(IsometryMatrix3::identity());
    render(&at_origin, pattern, camera_from_target, seed)
}

pub fn detect(img: &image::GrayImage, pattern: &Pattern) -> Vec<Point2<f64>> {
    let frame = GrayFrame::new(img.width(), img.height(), img.as_raw()).unwrap();
    detect_target(&frame, pattern).unwrap()
}
