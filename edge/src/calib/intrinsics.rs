//! Phase one of §2.2: intrinsics from several views of the target (Zhang's method).
//!
//! Homographies (normalised DLT) from the target plane to each view give Zhang's closed-form
//! focal lengths and principal point and each view's pose; Levenberg–Marquardt then refines
//! fx, fy, u0, v0, k1, k2, p1, p2 (k3 optional) and all poses together, minimising the
//! reprojection error in raw pixels. Units: pixels; target points in metres.

use nalgebra::{IsometryMatrix3, Point2, Vector3};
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
/// A fit is refused when no view tilts the target more than this from the optical axis, degrees.
/// Fronto-parallel views leave the focal length and the target's distance trading off exactly
/// (with k1 ∝ f², k2 ∝ f⁴, p ∝ f compensating the distortion); the focal length comes from the
/// target's foreshortening alone. Measured (40 views of an 11 × 4 grid, 1920 × 1080, f 1400 px,
/// 0.3 px noise, `calib_synthetic`): tilts up to 1.7° leave σ/f at 16–26 %, up to 2.9° at
/// 4.5–9 %, up to 5.7° at 1.3–2 %.
pub const MIN_TILT_DEG: f64 = 2.0;
/// ...or when a focal length's σ from the fit's covariance exceeds this fraction of it: beyond
/// 10 % the focal length is the noise's, not the views' (the measurements above: views under 2°
/// land above it, views up to 3° below).
pub const MAX_RELATIVE_SIGMA_F: f64 = 0.1;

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
    /// Each view's tilt: the angle between the target's normal and the optical axis, degrees.
    pub tilts_deg: Vec<f64>,
    pub iterations: usize,
}

/// The smallest, median and largest of the views' tilts, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltSpread {
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

impl TiltSpread {
    pub fn of(tilts_deg: &[f64]) -> TiltSpread {
        let mut sorted = tilts_deg.to_vec();
        sorted.sort_by(f64::total_cmp);
        let at = |i: usize| sorted.get(i).copied().unwrap_or(f64::NAN);
        TiltSpread {
            min: at(0),
            median: at(sorted.len() / 2),
            max: at(sorted.len().saturating_sub(1)),
        }
    }
}

/// The angle between the target's normal and the camera's optical axis, degrees (0 for a
/// fronto-parallel view, whichever side of the target faces the camera).
pub fn tilt_deg(camera_from_target: &IsometryMatrix3<f64>) -> f64 {
    let normal = camera_from_target.rotation * Vector3::z();
    normal.z.abs().min(1.0).acos().to_degrees()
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
    let k0 = zhang_intrinsics(&homographies, width, height);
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
    let initial_tilts: Vec<f64> = bundle.poses.iter().map(tilt_deg).collect();
    let solution = match bundle.solve(options.max_iterations) {
        Ok(s) => s,
        // A fit from views that cannot constrain it may wander off (behind the camera, a
        // non-finite cost): say why, with the evidence there is.
        Err(_) if TiltSpread::of(&initial_tilts).max < MIN_TILT_DEG => {
            return Err(CalibError::FocalUnconstrained {
                tilts_deg: TiltSpread::of(&initial_tilts),
                fx: k0.fx,
                fy: k0.fy,
                sigma_fx: None,
                sigma_fy: None,
            });
        }
        Err(e) => return Err(e),
    };
    let b = &solution.problem;
    let intrinsics = *b.cameras.first().ok_or_else(|| CalibError::NotConverged {
        what: "no camera".into(),
    })?;
    let tilts_deg: Vec<f64> = b.poses.iter().map(tilt_deg).collect();
    // A singular normal matrix leaves the σ unknown: the conditioning check refuses the fit.
    let covariance = covariance(&solution).ok();
    let mut std_dev = [None; N_INTRINSICS];
    if let Some(cov) = &covariance {
        for (i, &param) in active.iter().enumerate() {
            std_dev[param] = Some(cov[(i, i)].max(0.0).sqrt()).filter(|sd| sd.is_finite());
        }
    }
    check_conditioning(&intrinsics, &std_dev, &tilts_deg)?;
    if !(intrinsics.fx > 0.0 && intrinsics.fy > 0.0) {
        return Err(CalibError::NotConverged {
            what: format!(
                "focal lengths went non-positive (fx = {}, fy = {})",
                intrinsics.fx, intrinsics.fy
            ),
        });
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
        tilts_deg,
        iterations: solution.iterations,
        per_view_rms_px,
    })
}

/// Refuse a fit whose focal length the views do not constrain: no view tilted more than
/// [`MIN_TILT_DEG`], or a focal length's σ unknown or above [`MAX_RELATIVE_SIGMA_F`] of it.
fn check_conditioning(
    k: &Intrinsics,
    std_dev: &[Option<f64>; N_INTRINSICS],
    tilts_deg: &[f64],
) -> Result<(), CalibError> {
    let tilts = TiltSpread::of(tilts_deg);
    let loose = |f: f64, sd: Option<f64>| sd.is_none_or(|sd| sd > MAX_RELATIVE_SIGMA_F * f.abs());
    if tilts.max < MIN_TILT_DEG || loose(k.fx, std_dev[FX]) || loose(k.fy, std_dev[FY]) {
        return Err(CalibError::FocalUnconstrained {
            tilts_deg: tilts,
            fx: k.fx,
            fy: k.fy,
            sigma_fx: std_dev[FX],
            sigma_fy: std_dev[FY],
        });
    }
    Ok(())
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
