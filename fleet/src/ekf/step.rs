//! The filter's maths, pure functions of a pose and covariance: the odometry prediction step
//! (eq. 38–39) with its Jacobians, and the vision update with its Mahalanobis gate.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use schemas::geometry::wrap_angle;

use super::{EkfConfig, EkfError};

fn symmetrize(m: &Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

/// One prediction step from wheel increments (eq. 38–39), with the covariance propagated
/// through the Jacobians of eq. 39 and the distance- and turn-proportional noise of
/// [`EkfConfig`]. `pose` is `[x, y, yaw]`; returns the new pose (yaw wrapped) and covariance.
pub fn odometry_step(
    pose: &Vector3<f64>,
    cov: &Matrix3<f64>,
    d_left_m: f64,
    d_right_m: f64,
    config: &EkfConfig,
) -> (Vector3<f64>, Matrix3<f64>) {
    let b = config.wheel_base_m;
    // eq. 38
    let dd = 0.5 * (d_right_m + d_left_m);
    let dth = (d_right_m - d_left_m) / b;
    // eq. 39, evaluated at the mean heading of the step
    let th_mid = pose.z + 0.5 * dth;
    let (s, c) = th_mid.sin_cos();
    let new_pose = Vector3::new(pose.x + dd * c, pose.y + dd * s, wrap_angle(pose.z + dth));

    let f = Matrix3::new(1.0, 0.0, -dd * s, 0.0, 1.0, dd * c, 0.0, 0.0, 1.0);
    // ∂(x, y, yaw)/∂(ΔS_R, ΔS_L)
    let g = Matrix3x2::new(
        0.5 * c - dd * s / (2.0 * b),
        0.5 * c + dd * s / (2.0 * b),
        0.5 * s + dd * c / (2.0 * b),
        0.5 * s - dd * c / (2.0 * b),
        1.0 / b,
        -1.0 / b,
    );
    let wheel = Matrix2::new(
        config.wheel_variance_per_m * d_right_m.abs(),
        0.0,
        0.0,
        config.wheel_variance_per_m * d_left_m.abs(),
    );
    let mut q = g * wheel * g.transpose();
    q[(2, 2)] += config.turn_variance_per_rad * dth.abs() + config.drift_variance_per_m * dd.abs();
    let new_cov = symmetrize(&(f * cov * f.transpose() + q));
    (new_pose, new_cov)
}

/// The result of one vision update step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStep {
    /// Squared Mahalanobis distance of the innovation.
    pub mahalanobis_sq: f64,
    /// The updated pose and covariance, or `None` if gated out.
    pub updated: Option<(Vector3<f64>, Matrix3<f64>)>,
}

/// One vision update (H = I): innovation with the yaw difference wrapped, gate on the squared
/// Mahalanobis distance, Kalman gain, Joseph-form covariance update.
pub fn vision_update(
    pose: &Vector3<f64>,
    cov: &Matrix3<f64>,
    meas: &Vector3<f64>,
    meas_cov: &Matrix3<f64>,
    gate_chi2: f64,
) -> Result<UpdateStep, EkfError> {
    let mut nu = meas - pose;
    nu.z = wrap_angle(nu.z);
    let s = cov + meas_cov;
    let chol = s.cholesky().ok_or(EkfError::BadCovariance {
        what: "innovation covariance",
    })?;
    let s_inv_nu = chol.solve(&nu);
    let d2 = nu.dot(&s_inv_nu);
    if d2.is_nan() || d2 > gate_chi2 {
        return Ok(UpdateStep {
            mahalanobis_sq: d2,
            updated: None,
        });
    }
    // K = P S⁻¹ (S symmetric: K = (S⁻¹ P)ᵀ)
    let k = chol.solve(cov).transpose();
    let mut x = pose + k * nu;
    x.z = wrap_angle(x.z);
    let i_k = Matrix3::identity() - k;
    let p = symmetrize(&(i_k * cov * i_k.transpose() + k * meas_cov * k.transpose()));
    Ok(UpdateStep {
        mahalanobis_sq: d2,
        updated: Some((x, p)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wraps_angles_into_half_open_interval() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn odometry_jacobian_matches_finite_differences() {
        let cfg = EkfConfig::new(0.3);
        let pose = Vector3::new(1.0, -2.0, 0.7);
        let (dl, dr) = (0.05, 0.08);
        let f = |p: &Vector3<f64>| odometry_step(p, &Matrix3::zeros(), dl, dr, &cfg).0;
        let (_, cov) = odometry_step(&pose, &Matrix3::identity(), dl, dr, &cfg);
        let (_, q) = odometry_step(&pose, &Matrix3::zeros(), dl, dr, &cfg);
        // F Fᵀ = cov − Q for P = I.
        let h = 1e-6;
        let mut fnum = Matrix3::zeros();
        for j in 0..3 {
            let mut p = pose;
            p[j] += h;
            let mut m = pose;
            m[j] -= h;
            let col = (f(&p) - f(&m)) / (2.0 * h);
            fnum.set_column(j, &col);
        }
        let ffn = fnum * fnum.transpose();
        assert!((ffn - (cov - q)).abs().max() < 1e-8);
    }
}
