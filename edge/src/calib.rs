//! Camera calibration (paper §2.2): target detection, intrinsics, extrinsics, chaining.
//!
//! Phase one ([`intrinsics`]): from several views of the target in the lab, Zhang's closed form
//! from plane homographies, then Levenberg–Marquardt over fx, fy, u0, v0, k1, k2, p1, p2 (k3
//! optional) and every view's pose, minimising the reprojection error in raw pixels.
//! Phase two ([`extrinsics`]): with the intrinsics fixed, the camera's pose in the world from one
//! view of the target at a surveyed pose (eq. 5), and chaining through a target placement that a
//! camera already placed also sees (eq. 6).
//! [`grid`] orders the target's dots among bright blob centres; [`target`] finds them in a frame.
//!
//! Frames: the target frame is the pattern file's (dot (i, j) at ((2j + i mod 2)·s, i·s, 0),
//! metres); camera and pixels are OpenCV's (docs/DESIGN.md). Poses are rigid transforms named
//! `a_from_b`. Rotation increments and rotation uncertainties are rotation vectors (radians) of a
//! left perturbation: `R ← exp([δ]×)·R`.
//!
//! All functions are pure: points in, results out. Images and files are the `lps calibrate`
//! command's business.

pub mod bundle;
pub mod extrinsics;
#[cfg(test)]
pub(crate) mod fixtures;
pub mod geometry;
pub mod grid;
pub mod intrinsics;
pub mod points;
pub mod target;

pub use extrinsics::{
    Placement, TargetPoseFit, chain_camera, compose_extrinsics, estimate_target_pose, place_camera,
    relative_pose,
};
pub use grid::{GridError, order_grid};
pub use intrinsics::{IntrinsicsCalibration, IntrinsicsOptions, calibrate_intrinsics};
pub use points::PointFile;
pub use target::detect_target;

use schemas::camera::CameraError;

/// The focal lengths and their σ, for [`CalibError::FocalUnconstrained`].
fn focal_evidence(fx: f64, fy: f64, sigma_fx: Option<f64>, sigma_fy: Option<f64>) -> String {
    let one = |name: &str, f: f64, sigma: Option<f64>| match sigma {
        Some(sd) => format!(
            "{name} = {f:.1} ± {sd:.1} px (σ/f = {:.1} %)",
            100.0 * sd / f.abs()
        ),
        None => format!("{name} = {f:.1} px with no σ (the normal matrix is singular)"),
    };
    format!(
        "{}, {} (a fit is refused above σ/f = {:.0} %)",
        one("fx", fx, sigma_fx),
        one("fy", fy, sigma_fy),
        100.0 * intrinsics::MAX_RELATIVE_SIGMA_F
    )
}

/// Why a calibration could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibError {
    #[error("too few views: {got} usable, at least {needed} needed")]
    TooFewViews { needed: usize, got: usize },
    #[error("view {view} has {got} points, the pattern has {expected}")]
    WrongPointCount {
        view: usize,
        expected: usize,
        got: usize,
    },
    #[error("view {view}: a pixel is not finite (NaN or infinite)")]
    NotFinite { view: usize },
    #[error("degenerate configuration: {what}")]
    Degenerate { what: String },
    #[error(
        "degenerate configuration: the views do not constrain the focal length: the target's \
         tilts from the optical axis are min {:.1}°, median {:.1}°, max {:.1}° (refused when none \
         exceeds {:.0}°), and {}",
        tilts_deg.min, tilts_deg.median, tilts_deg.max, intrinsics::MIN_TILT_DEG,
        focal_evidence(*fx, *fy, *sigma_fx, *sigma_fy)
    )]
    FocalUnconstrained {
        /// The spread of the views' tilts (angle between the target's normal and the optical
        /// axis), degrees.
        tilts_deg: intrinsics::TiltSpread,
        /// The fit's focal lengths, pixels.
        fx: f64,
        fy: f64,
        /// Their σ from the fit's covariance, pixels; `None` when the normal matrix is singular.
        sigma_fx: Option<f64>,
        sigma_fy: Option<f64>,
    },
    #[error("the optimisation failed: {what}")]
    NotConverged { what: String },
    #[error("camera model: {0}")]
    Camera(#[from] CameraError),
    #[error(
        "the camera comes out {below_m:.3} m below the floor (z = 0): behind the target as its \
         pose file places it. The pose file's z axis must point away from the camera, into the \
         target (OpenCV's convention); with z towards the camera the target is taken from \
         behind and the camera mirrored through its plane"
    )]
    BehindTarget { below_m: f64 },
}
