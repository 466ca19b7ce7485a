//! Phase one of §2.2: intrinsics from several views of the target (Zhang's method).
//!
//! Homographies (normalised DLT) from the target plane to each view give Zhang's closed-form
//! focal lengths and principal point and each view's pose; Levenberg–Marquardt then refines
//! fx, fy, u0, v0, k1, k2, p1, p2 (k3 optional) and all poses together, minimising the
//! reprojection error in raw pixels. Units: pixels; target points in metres.

use nalgebra::{IsometryMatrix3, Point2};
use schemas::camera::Intrinsics;
use schemas::target::Pattern;

use super::CalibError;
use super::bundle::{Bundle, Link, Observation, covariance, sigma_px};
use super::geometry::{
    self, CX, CY, FX, FY, K1, K2, K3, N_INTRINSICS, P1, P2, homography, pose_from_homography,
    zhang_intrinsics,
};

/// Views needed. Each homography gives two constraints on the five unknowns of Zhang's B (up to
/// scale): three views in general, two with zero skew imposed (Zhang 2000, §3.1). Three leave
/// one redundant constraint, and are the minimum accepted.
pub const MIN_VIEWS: usize = 3;
/// A view is flagged as an outlier when its RMS exceeds this multiple of the median view's. Under
/// Gaussian noise the per-view RMS of n ≥ 15 points stays within ~±30 % of σ (χ² with 2n
/// degrees of freedom), so 3× the median is far outside what noise alone produces.
pub const OUTLIER_RATIO: f64 = 3.0;
/// ...and exceeds this absolute floor (pixels): below it, a view is good whatever the ratio.
pub const OUTLIER_FLOOR_PX: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntrinsicsOptions {
    /// Estimate k3 as well (off by default: the paper's model is k1, k2, b1, b2).
    pub estimate_k3: bool,
    pub max_iterations: usize,
}

impl Default for IntrinsicsOptions {
    fn default() -> Self {
        IntrinsicsOptions {
            estimate_k3: false,
            max_iterations: 200,
        }
    }
}

/// The result of phase one.
#[derive(Debug, Clone, PartialEq)]
pub struct IntrinsicsCalibration {
    pub intrinsics: Intrinsics,
    /// √(Σ|r|² / points) over all views (OpenCV's RMS), pixels.
    pub rms_px: f64,
    pub per_view_rms_px: Vec<f64>,
    /// Standard deviation of each parameter (`geometry::FX`…`K3` order), from (JᵀJ)⁻¹·σ²;
    /// `None` for a parameter that was not estimated.
    pub std_dev: [Option<f64>; N_INTRINSICS],
    /// Estimated noise per image coordinate, pixels: √(Σr² / (m − n)).
    pub sigma_px: f64,
    /// Each view's target pose.
    pub camera_from_target: Vec<IsometryMatrix3<f64>>,
    /// Views whose RMS is far above the others' (see [`OUTLIER_RATIO`]).
    pub outlier_views: Vec<usize>,
    pub iterations: usize,
}

fn check_views(pattern: &Pattern, views: &[Vec<Point2<f64>>]) -> Result<(), CalibError> {
    for (v, pixels) in views.iter().enumerate() {
        if pixels.len() != pattern.len() {
            return Err(CalibError::WrongPointCount {
                view: v,
                expected: pattern.len(),
                got: pixels.len(),
            });
        }
        if pixels.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return Err(CalibError::NotFinite { view: v });
        }
    }
    Ok(())
}

/// Calibrate a camera's intrinsics from views of the target: `views[v][n]` is the pixel of
/// `pattern.points()[n]` in view v.
pub fn calibrate_intrinsics(
    pattern: &Pattern,
    views: &[Vec<Point2<f64>>],
    width: u32,
    height: u32,
    options: &IntrinsicsOptions,
) -> Result<IntrinsicsCalibration, CalibError> {
    if views.len() < MIN_VIEWS {
        return Err(CalibError::TooFewViews {
            needed: MIN_VIEWS,
            got: views.len(),
        });
    }
    check_views(pattern, views)?;
    let points = pattern.points();
    let plane: Vec<Point2<f64>> = points.iter().map(|p| Point2::new(p.x, p.y)).collect();
    let homographies = views
        .iter()
        .map(|pixels| homography(&plane, pixels))
        .collect::<Result<Vec<_>, _>>()?;
    let k0 = zhang_intrinsics(&homographies, width, height)?;
    let k_inv = k0
        .matrix()
        .try_inverse()
        .ok_or_else(|| CalibError::Degenerate {
            what: "initial camera matrix is singular".into(),
        })?;
    let poses = homographies
        .iter()
        .map(|h| pose_from_homography(&(k_inv * h)))
        .collect::<Result<Vec<_>, _>>()?;

    let mut active = vec![FX, FY, CX, CY, K1, K2, P1, P2];
    if options.estimate_k3 {
        active.push(K3);
    }
    let observations = views
        .iter()
        .enumerate()
        .flat_map(|(v, pixels)| {
            points.iter().zip(pixels).map(move |(p, px)| Observation {
                camera: 0,
                chain: vec![Link::Free(v)],
                point: *p,
                pixel: *px,
                image: v,
            })
        })
        .collect();
    let bundle = Bundle {
        cameras: vec![k0],
        free_camera: Some(0),
        active: active.clone(),
        poses,
        fixed: vec![],
        observations,
    };
    let solution = bundle.solve(options.max_iterations)?;
    let covariance = covariance(&solution)?;
    let b = &solution.problem;
    let intrinsics = *b.cameras.first().ok_or_else(|| CalibError::NotConverged {
        what: "no camera".into(),
    })?;
    if !(intrinsics.fx > 0.0 && intrinsics.fy > 0.0) {
        return Err(CalibError::NotConverged {
            what: format!(
                "focal lengths went non-positive (fx = {}, fy = {})",
                intrinsics.fx, intrinsics.fy
            ),
        });
    }
    let mut std_dev = [None; N_INTRINSICS];
    for (i, &param) in active.iter().enumerate() {
        std_dev[param] = Some(covariance[(i, i)].max(0.0).sqrt());
    }
    let (rms_px, per_view_rms_px) = b.rms_px(views.len());
    let outlier_views = flag_outliers(&per_view_rms_px);
    Ok(IntrinsicsCalibration {
        intrinsics,
        rms_px,
        std_dev,
        sigma_px: sigma_px(&solution),
        camera_from_target: b.poses.clone(),
        outlier_views,
        iterations: solution.iterations,
        per_view_rms_px,
    })
}

/// Views whose RMS exceeds [`OUTLIER_RATIO`] × the median view's RMS and [`OUTLIER_FLOOR_PX`].
pub fn flag_outliers(per_view_rms_px: &[f64]) -> Vec<usize> {
    let mut sorted = per_view_rms_px.to_vec();
    sorted.sort_by(f64::total_cmp);
    let Some(median) = sorted.get(sorted.len() / 2).copied() else {
        return vec![];
    };
    per_view_rms_px
        .iter()
        .enumerate()
        .filter(|(_, r)| **r > OUTLIER_RATIO * median && **r > OUTLIER_FLOOR_PX)
        .map(|(i, _)| i)
        .collect()
}

/// Re-exported for the report's parameter names.
pub use geometry::INTRINSIC_NAMES;
