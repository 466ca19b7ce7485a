//! Window of interest from a predicted pose (paper §3.1).
//!
//! The beacon's four discs are projected at the predicted pose (x, y, yaw in the world frame,
//! metres and radians); the pose covariance (3×3, m² / m·rad / rad²) is carried to each disc's
//! pixel position through the Jacobian of the projection, and the window is the rectangle
//! holding every disc ± k·σ, grown by the disc's radius and a margin. After `misses`
//! consecutive frames without the beacon it is grown ×2 per miss about its centre, up to the
//! whole frame; a miss counts only where the frame should hold the beacon
//! ([`predicted_in_frame`]). Pixels (u, v) raw, OpenCV convention; the window is half-open.

use nalgebra::{Matrix3, Matrix3x2, Point3, RowVector3};
use schemas::beacon::{BeaconDesign, Element};
use schemas::camera::Camera;
use schemas::messages::PixelWindow;

use super::DetectError;

/// Three standard deviations: the beacon falls inside the window with probability > 99 % per
/// axis under the prediction's Gaussian.
pub const DEFAULT_WINDOW_K_SIGMA: f64 = 3.0;
/// Extra pixels around each disc's extent: the blur and the centroid margin of
/// [`super::blobs::CENTROID_MARGIN_PX`], plus the ring the local background is read from.
pub const WINDOW_MARGIN_PX: f64 = 5.0;
/// After this many misses the window is the whole frame whatever its size (2¹² = 4096 ×).
pub const MAX_GROWTH_STEPS: u32 = 12;

/// A planar pose prediction: position of C (m), yaw (rad), and the 3×3 covariance of
/// (x, y, yaw).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosePrediction {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub cov: Matrix3<f64>,
}

impl PosePrediction {
    /// From the wire's prediction message.
    pub fn from_message(p: &schemas::messages::Prediction) -> Self {
        let e = &p.estimate;
        PosePrediction {
            x_m: e.pose.x_m,
            y_m: e.pose.y_m,
            yaw_rad: e.pose.yaw_rad,
            cov: e.cov.to_matrix(),
        }
    }
}

/// Whether all four of `design`'s discs at `prediction` (its mean) project into `camera`'s
/// frame, in front of it. Only then is a beacon not found in its window a miss: one predicted
/// beyond the frame's edge, its window overlapping the frame by its σ, is not expected there,
/// and growing its window on each frame it is not seen (it is not there) would soon scan the
/// whole frame on every frame while the robot drives outside the view.
pub fn predicted_in_frame(
    camera: &Camera,
    design: &BeaconDesign,
    prediction: &PosePrediction,
) -> bool {
    let p = prediction;
    let (s, c) = p.yaw_rad.sin_cos();
    Element::ALL.iter().all(|&e| {
        let r = design.element(e);
        let world = Point3::new(p.x_m + c * r.x - s * r.y, p.y_m + s * r.x + c * r.y, r.z);
        camera.project(&world).is_ok_and(|px| {
            px.x >= -0.5
                && px.y >= -0.5
                && px.x < camera.width as f64 - 0.5
                && px.y < camera.height as f64 - 0.5
        })
    })
}

/// The window of interest for `design` at `prediction` seen by `camera`, grown ×2 per miss.
/// `Ok(None)` when the predicted beacon is behind the camera or its window misses the frame
/// (the camera cannot see it). Errors: a camera without extrinsics, a non-finite prediction.
pub fn window_of_interest(
    camera: &Camera,
    design: &BeaconDesign,
    prediction: &PosePrediction,
    k_sigma: f64,
    misses: u32,
) -> Result<Option<PixelWindow>, DetectError> {
    let p = prediction;
    if !(p.x_m.is_finite() && p.y_m.is_finite() && p.yaw_rad.is_finite())
        || p.cov.iter().any(|c| !c.is_finite())
    {
        return Err(DetectError::BadPrediction);
    }
    camera.pose().map_err(DetectError::Camera)?;
    let full = PixelWindow {
        u_min_px: 0,
        v_min_px: 0,
        u_max_px: camera.width,
        v_max_px: camera.height,
    };
    if misses >= MAX_GROWTH_STEPS {
        return Ok(Some(full));
    }
    let (s, c) = p.yaw_rad.sin_cos();
    let radius_m = design.element_diameter_m / 2.0;
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for e in Element::ALL {
        let r = design.element(e);
        let world = Point3::new(p.x_m + c * r.x - s * r.y, p.y_m + s * r.x + c * r.y, r.z);
        let Ok((px, j)) = camera.project_with_jacobian(&world) else {
            return Ok(None);
        };
        // ∂world/∂(x, y, yaw).
        let dw = Matrix3::from_rows(&[
            RowVector3::new(1.0, 0.0, -s * r.x - c * r.y),
            RowVector3::new(0.0, 1.0, c * r.x - s * r.y),
            RowVector3::new(0.0, 0.0, 0.0),
        ]);
        let jp = j * dw;
        let cov_px = jp * p.cov * jp.transpose();
        let (su, sv) = (
            cov_px[(0, 0)].max(0.0).sqrt(),
            cov_px[(1, 1)].max(0.0).sqrt(),
        );
        // Disc radius in pixels along its largest image extent (horizontal disc).
        let jxy: Matrix3x2<f64> = Matrix3x2::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let jd = j * jxy;
        let r_px = radius_m * jd.column(0).norm().max(jd.column(1).norm());
        let ext_u = k_sigma * su + r_px + WINDOW_MARGIN_PX;
        let ext_v = k_sigma * sv + r_px + WINDOW_MARGIN_PX;
        u0 = u0.min(px.x - ext_u);
        u1 = u1.max(px.x + ext_u);
        v0 = v0.min(px.y - ext_v);
        v1 = v1.max(px.y + ext_v);
    }
    let grow = f64::from(1u32 << misses);
    let (cu, cv) = ((u0 + u1) / 2.0, (v0 + v1) / 2.0);
    let (hu, hv) = ((u1 - u0) / 2.0 * grow, (v1 - v0) / 2.0 * grow);
    // Pixel u covers [u − ½, u + ½]: the window holds every pixel touching [cu − hu, cu + hu].
    let lo = |x: f64| (x + 0.5).floor().max(0.0);
    let hi = |x: f64, max: u32| ((x + 0.5).floor() + 1.0).min(max as f64);
    let w = PixelWindow {
        u_min_px: lo(cu - hu) as u32,
        v_min_px: lo(cv - hv) as u32,
        u_max_px: hi(cu + hu, camera.width).max(0.0) as u32,
        v_max_px: hi(cv + hv, camera.height).max(0.0) as u32,
    };
    if w.u_min_px >= w.u_max_px || w.v_min_px >= w.v_max_px || w.u_min_px >= full.u_max_px {
        return Ok(None);
    }
    Ok(Some(w))
}
