//! Which cameras of a scenario see a point: range, line of sight, field of view and image.

use nalgebra::{Point2, Point3};

use super::{Map, Scenario};
use crate::camera::Camera;

/// Whether `camera` sees the world point `p`: within `max_range_m` of it, with a clear line of
/// sight through `map`, in front of it, inside its field of view (the undistorted ray within
/// the image corners' cone, so the distortion polynomial's fold beyond the image is never
/// mistaken for a view) and projecting at least `margin_px` inside the image.
pub fn camera_sees(
    camera: &Camera,
    map: &Map,
    p: &Point3<f64>,
    max_range_m: f64,
    margin_px: f64,
) -> bool {
    let (Ok(pose), Ok(centre)) = (camera.pose(), camera.centre_in_world()) else {
        return false;
    };
    if (p - centre).norm() > max_range_m {
        return false;
    }
    let q = pose * p;
    if q.z <= 0.0 {
        return false;
    }
    let (w, h) = (camera.width as f64 - 0.5, camera.height as f64 - 0.5);
    let corner_r2 = [(-0.5, -0.5), (w, -0.5), (-0.5, h), (w, h)]
        .iter()
        .filter_map(|&(u, v)| camera.pixel_to_normalized(Point2::new(u, v)).ok())
        .map(|n| n.norm_squared())
        .fold(0.0, f64::max);
    if (q.x * q.x + q.y * q.y) / (q.z * q.z) > corner_r2 {
        return false;
    }
    let Ok(px) = camera.project_camera_point(&q) else {
        return false;
    };
    let inside = px.x >= margin_px - 0.5
        && px.y >= margin_px - 0.5
        && px.x <= w - margin_px
        && px.y <= h - margin_px;
    inside && map.line_of_sight(&centre, p)
}

impl Scenario {
    /// Indices of the cameras that see the world point `p` (see [`camera_sees`]), with the
    /// scenario's range limit.
    pub fn cameras_seeing(&self, p: &Point3<f64>, margin_px: f64) -> Vec<usize> {
        self.cameras
            .iter()
            .enumerate()
            .filter(|(_, c)| camera_sees(c, &self.map, p, self.sim.max_range_m, margin_px))
            .map(|(i, _)| i)
            .collect()
    }
}
