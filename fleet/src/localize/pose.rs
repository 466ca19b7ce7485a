//! The pose from the T: fit the robot's registered design to its four measured discs.
//!
//! Model (robot on the floor, beacon level): disc e of the design (robot frame, metres) sits
//! in the world at m_e = c + R_z(θ)·(e − C_design), where c is the position of disc C and θ
//! the yaw. With triangulated discs ([`fit_t_3d`]) the parameters are (x, y, z, θ) of c and the
//! residuals are 3D; on the beacon plane ([`fit_t_plane`]) they are (x, y, θ) and 2D, z being the
//! design's height of C. Weighted least squares, each disc weighted by the inverse of its
//! covariance (m⁻²): Gauss-Newton (`lsq`) from a Procrustes start. The covariance of (x, y, θ) is the
//! corresponding block of the inverse information matrix; the minimum χ² (12 − 4 = 8 or
//! 8 − 3 = 5 degrees of freedom) tests the shape: above [`super::shape_gate_chi2`] the four
//! discs are not this robot's T (a misdetection), and the fit is refused.

use lsq::{Normal, Problem, Settings};
use nalgebra::{DMatrix, DVector, Dyn, Matrix3, Point3, Vector2};
use schemas::beacon::{BeaconDesign, Element};

use super::{LocalizeError, PlanePoint, PointEstimate, shape_gate_chi2, wrap_angle};

/// Gauss-Newton as long as its steps lower the cost: the model is linear in the position and
/// nearly so in θ for sub-degree starts, and converges in 2–3 steps.
const SETTINGS: Settings = Settings {
    max_iterations: 20,
    initial_damping: 0.0,
    accept_factor: 0.1,
    reject_factor: 10.0,
    min_damping: 1e-12,
    max_damping: 1e12,
    // Metres and radians.
    step_tolerance: 1e-12,
    // Once converged, the steps the rounding of χ² leaves promise less than this.
    relative_cost_tolerance: 1e-12,
};

/// The fitted pose of a T.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFit {
    /// Disc C in the world, metres.
    pub position_m: Point3<f64>,
    /// Heading C→A, radians in (−π, π].
    pub yaw_rad: f64,
    /// Covariance of (x, y, yaw): m², m·rad, rad².
    pub cov_xy_yaw: Matrix3<f64>,
    /// Variance of z, m² (0 on the plane, where z is known).
    pub var_z_m2: f64,
    /// Minimum χ² of the shape fit, and its degrees of freedom.
    pub chi2: f64,
    pub dof: usize,
}

/// Fit the design to four triangulated discs (A, B, C, D).
pub fn fit_t_3d(
    design: &BeaconDesign,
    points: &[PointEstimate; 4],
) -> Result<PoseFit, LocalizeError> {
    let measured: Vec<DVector<f64>> = points
        .iter()
        .map(|p| DVector::from_column_slice(p.point.coords.as_slice()))
        .collect();
    let covs: Vec<DMatrix<f64>> = points
        .iter()
        .map(|p| DMatrix::from_column_slice(3, 3, p.cov_m2.as_slice()))
        .collect();
    let fit = fit(design, &measured, &covs, 3)?;
    let x = &fit.params;
    let c = &fit.cov;
    let sel = [0, 1, 3];
    Ok(PoseFit {
        position_m: Point3::new(x[0], x[1], x[2]),
        yaw_rad: wrap_angle(x[3]),
        cov_xy_yaw: Matrix3::from_fn(|i, j| c[(sel[i], sel[j])]),
        var_z_m2: c[(2, 2)],
        chi2: fit.chi2,
        dof: fit.dof,
    })
}

/// Fit the design to four discs on the beacon plane (A, B, C, D).
pub fn fit_t_plane(
    design: &BeaconDesign,
    points: &[PlanePoint; 4],
) -> Result<PoseFit, LocalizeError> {
    let measured: Vec<DVector<f64>> = points
        .iter()
        .map(|p| DVector::from_column_slice(&[p.point.x, p.point.y]))
        .collect();
    let covs: Vec<DMatrix<f64>> = points
        .iter()
        .map(|p| DMatrix::from_column_slice(2, 2, p.cov_xy_m2.as_slice()))
        .collect();
    let fit = fit(design, &measured, &covs, 2)?;
    let x = &fit.params;
    Ok(PoseFit {
        position_m: Point3::new(x[0], x[1], design.height_m()),
        yaw_rad: wrap_angle(x[2]),
        cov_xy_yaw: Matrix3::from_fn(|i, j| fit.cov[(i, j)]),
        var_z_m2: 0.0,
        chi2: fit.chi2,
        dof: fit.dof,
    })
}

struct Fit {
    /// (x, y, [z,] θ)
    params: DVector<f64>,
    cov: DMatrix<f64>,
    chi2: f64,
    dof: usize,
}

/// The design's discs placed at (x, y, [z,] θ) against the measured ones, each residual
/// weighted by the inverse of its disc's covariance; `measured[k].len()` = 3 (x, y, z, θ) or 2
/// (x, y, θ).
struct ShapeFit<'a> {
    /// Each disc minus C in the design, horizontal and vertical, metres.
    arms: &'a [Vector2<f64>],
    arm_z: &'a [f64],
    measured: &'a [DVector<f64>],
    weights: &'a [DMatrix<f64>],
    /// (x, y, [z,] θ)
    params: DVector<f64>,
}

impl ShapeFit<'_> {
    fn dim(&self) -> usize {
        self.params.len() - 1
    }

    /// Model minus measurement for disc `k`, with the yaw's (sin, cos).
    fn residual(&self, k: usize, (s, c): (f64, f64)) -> DVector<f64> {
        let dim = self.dim();
        let a = self.arms[k];
        let mut model = DVector::zeros(dim);
        model[0] = self.params[0] + c * a.x - s * a.y;
        model[1] = self.params[1] + s * a.x + c * a.y;
        if dim == 3 {
            model[2] = self.params[2] + self.arm_z[k];
        }
        model - &self.measured[k]
    }
}

impl Problem for ShapeFit<'_> {
    type Dim = Dyn;
    type Error = LocalizeError;

    fn linearize(&self) -> Result<Normal<Dyn>, LocalizeError> {
        let dim = self.dim();
        let n_params = dim + 1;
        let (s, c) = self.params[dim].sin_cos();
        let mut h = DMatrix::zeros(n_params, n_params);
        let mut g = DVector::zeros(n_params);
        let mut chi2 = 0.0;
        for (k, (a, w)) in self.arms.iter().zip(self.weights).enumerate() {
            let r = self.residual(k, (s, c));
            let mut j = DMatrix::zeros(dim, n_params);
            for i in 0..dim {
                j[(i, i)] = 1.0;
            }
            j[(0, dim)] = -s * a.x - c * a.y;
            j[(1, dim)] = c * a.x - s * a.y;
            let wj = w * &j;
            chi2 += r.dot(&(w * &r));
            h += j.transpose() * &wj;
            g += wj.transpose() * &r;
        }
        Ok(Normal {
            jtj: h,
            jtr: g,
            cost: chi2,
            residuals: dim * self.arms.len(),
        })
    }

    fn cost(&self) -> Option<f64> {
        let yaw = self.params[self.dim()].sin_cos();
        let chi2: f64 = (0..self.arms.len())
            .map(|k| {
                let r = self.residual(k, yaw);
                r.dot(&(&self.weights[k] * &r))
            })
            .sum();
        Some(chi2)
    }

    fn retract(&self, delta: &DVector<f64>) -> Self {
        ShapeFit {
            params: &self.params + delta,
            ..*self
        }
    }
}

/// Shared fit: `dim` = 3 (x, y, z, θ) or 2 (x, y, θ).
fn fit(
    design: &BeaconDesign,
    measured: &[DVector<f64>],
    covs: &[DMatrix<f64>],
    dim: usize,
) -> Result<Fit, LocalizeError> {
    let n_params = dim + 1;
    let singular = LocalizeError::Singular { what: "T pose fit" };
    let c_design = design.element(Element::C);
    let arms: Vec<Vector2<f64>> = Element::ALL
        .iter()
        .map(|&e| (design.element(e) - c_design).xy())
        .collect();
    let arm_z: Vec<f64> = Element::ALL
        .iter()
        .map(|&e| design.element(e).z - c_design.z)
        .collect();
    let mut weights = Vec::with_capacity(4);
    for (k, c) in covs.iter().enumerate() {
        if !c.iter().all(|v| v.is_finite()) {
            return Err(LocalizeError::Element {
                element: Element::ALL[k].name(),
                source: Box::new(singular.clone()),
            });
        }
        let w = c
            .clone()
            .try_inverse()
            .ok_or_else(|| LocalizeError::Element {
                element: Element::ALL[k].name(),
                source: Box::new(singular.clone()),
            })?;
        weights.push(w);
    }

    // Procrustes start on the horizontal components.
    let mean_m: Vector2<f64> = measured
        .iter()
        .map(|m| Vector2::new(m[0], m[1]))
        .sum::<Vector2<f64>>()
        / 4.0;
    let mean_a: Vector2<f64> = arms.iter().sum::<Vector2<f64>>() / 4.0;
    let (mut cross, mut dot) = (0.0, 0.0);
    for (m, a) in measured.iter().zip(&arms) {
        let b = Vector2::new(m[0], m[1]) - mean_m;
        let a = a - mean_a;
        cross += a.x * b.y - a.y * b.x;
        dot += a.dot(&b);
    }
    let yaw0 = cross.atan2(dot);
    let mut params = DVector::zeros(n_params);
    for i in 0..dim {
        params[i] = measured[Element::C.index()][i];
    }
    params[dim] = yaw0;

    let solution = lsq::solve(
        ShapeFit {
            arms: &arms,
            arm_z: &arm_z,
            measured,
            weights: &weights,
            params,
        },
        &SETTINGS,
    )?;
    let cov = solution.inverse_information().ok_or(singular)?;
    let chi2 = solution.normal.cost;
    let params = solution.problem.params;
    let dof = 4 * dim - n_params;
    let gate = shape_gate_chi2(dof);
    if chi2.is_nan() || chi2 > gate {
        return Err(LocalizeError::ShapeMismatch {
            robot: design.robot.clone(),
            chi2,
            dof,
            gate,
        });
    }
    Ok(Fit {
        params,
        cov,
        chi2,
        dof,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use nalgebra::Matrix2;
    use schemas::beacon::t_design;

    fn placed(design: &BeaconDesign, x: f64, y: f64, yaw: f64) -> [Point3<f64>; 4] {
        let (s, c) = yaw.sin_cos();
        design
            .elements
            .map(|e| Point3::new(x + c * e.x - s * e.y, y + s * e.x + c * e.y, e.z))
    }

    fn estimates(points: [Point3<f64>; 4], sigma_m: f64) -> [PointEstimate; 4] {
        points.map(|p| PointEstimate {
            point: p,
            cov_m2: Matrix3::identity() * sigma_m * sigma_m,
            chi2: 0.0,
            dof: 1,
        })
    }

    #[test]
    fn recovers_position_of_c_and_yaw_from_exact_discs() {
        let d = t_design("r1", 0.10, 0.06, 0.30);
        for &yaw in &[0.0, 1.0, -2.9, std::f64::consts::PI] {
            let f = fit_t_3d(&d, &estimates(placed(&d, 1.0, -2.0, yaw), 1e-4)).unwrap();
            assert!((f.position_m - Point3::new(1.0, -2.0, 0.3)).norm() < 1e-12);
            assert!(
                wrap_angle(f.yaw_rad - yaw).abs() < 1e-12,
                "{yaw}: {}",
                f.yaw_rad
            );
            assert!(f.chi2 < 1e-12 && f.dof == 8);
        }
    }

    #[test]
    fn covariance_of_isotropic_discs_matches_the_closed_form() {
        // Isotropic σ on every disc: Var(x) = σ²/4 (the mean of four) and Var(θ) = σ² / Σ|a_e − ā|²
        // at the centroid; C is not the centroid, so compare the yaw variance only.
        let d = t_design("r1", 0.10, 0.06, 0.30);
        let sigma = 1e-4;
        let f = fit_t_3d(&d, &estimates(placed(&d, 0.0, 0.0, 0.0), sigma)).unwrap();
        let arms: Vec<Vector2<f64>> = d.elements.iter().map(|e| e.xy().coords).collect();
        let mean: Vector2<f64> = arms.iter().sum::<Vector2<f64>>() / 4.0;
        let spread: f64 = arms.iter().map(|a| (a - mean).norm_squared()).sum();
        let var_yaw = sigma * sigma / spread;
        assert!((f.cov_xy_yaw[(2, 2)] - var_yaw).abs() < 1e-9 * var_yaw);
        assert!((f.var_z_m2 - sigma * sigma / 4.0).abs() < 1e-20);
    }

    #[test]
    fn rejects_a_t_with_a_moved_disc() {
        let d = t_design("r1", 0.10, 0.06, 0.30);
        let mut p = placed(&d, 1.0, -2.0, 0.4);
        p[Element::A.index()].x += 0.005; // 5 mm = 50 σ
        let e = fit_t_3d(&d, &estimates(p, 1e-4)).unwrap_err();
        assert!(
            matches!(e, LocalizeError::ShapeMismatch { dof: 8, .. }),
            "{e}"
        );
        // The same displacement is within the noise of a 5 mm σ.
        assert!(fit_t_3d(&d, &estimates(p, 5e-3)).is_ok());
    }

    #[test]
    fn plane_fit_uses_the_design_height() {
        let d = t_design("r1", 0.12, 0.07, 0.25);
        let p = placed(&d, 2.0, 0.5, -1.2).map(|q| PlanePoint {
            point: q,
            cov_xy_m2: Matrix2::identity() * 1e-8,
            chi2: 0.0,
            dof: 0,
        });
        let f = fit_t_plane(&d, &p).unwrap();
        assert!((f.position_m - Point3::new(2.0, 0.5, 0.25)).norm() < 1e-12);
        assert!((f.yaw_rad + 1.2).abs() < 1e-12);
        assert_eq!(f.dof, 5);
    }
}
