//! Levenberg–Marquardt over a dense parameter vector (Marquardt's diagonal scaling), for the
//! small problems of calibration (at most a few hundred parameters).
//!
//! A problem gives its normal equations `JᵀJ`, `Jᵀr` and cost `Σr²` at the current estimate, and
//! a retraction that applies an increment (poses are updated on the manifold, not additively).

use nalgebra::{DMatrix, DVector};

use super::CalibError;

/// Iterations stop when the relative cost decrease falls below this (far below any change in
/// the fitted parameters that matters: 1e-12 of the cost is 1e-6 of the RMS).
pub const RELATIVE_COST_TOLERANCE: f64 = 1e-12;
/// Or when the increment is this small relative to the parameters' scale.
pub const STEP_TOLERANCE: f64 = 1e-12;
/// Marquardt's initial damping (Madsen, Nielsen & Tingleff 2004, §3.2: τ = 1e-3 when the initial
/// guess is believed good, which Zhang's closed form is).
const INITIAL_DAMPING: f64 = 1e-3;
/// Damping beyond which no step can decrease the cost: the estimate is a minimum.
const MAX_DAMPING: f64 = 1e16;

/// The linearisation of a least-squares problem at its current estimate.
#[derive(Debug, Clone)]
pub struct Normal {
    pub jtj: DMatrix<f64>,
    pub jtr: DVector<f64>,
    /// Σ r², pixels².
    pub cost: f64,
    /// Number of scalar residuals.
    pub residuals: usize,
}

/// A nonlinear least-squares problem.
pub trait Problem: Sized {
    fn dim(&self) -> usize;
    fn normal_equations(&self) -> Result<Normal, CalibError>;
    /// Σ r² only (cheaper than the normal equations); `None` when the estimate is invalid (a
    /// point behind the camera).
    fn cost(&self) -> Option<f64>;
    fn retract(&self, delta: &DVector<f64>) -> Self;
}

/// The result of a solve: the problem at its minimum and the linearisation there.
#[derive(Debug)]
pub struct Solution<P> {
    pub problem: P,
    pub normal: Normal,
    pub iterations: usize,
}

impl<P> Solution<P> {
    /// The parameter covariance `(JᵀJ)⁻¹·σ²`, with σ² = Σr² / (m − n) the residual variance.
    pub fn covariance(&self) -> Result<DMatrix<f64>, CalibError> {
        let n = self.normal.jtj.nrows();
        let dof = self.normal.residuals.saturating_sub(n);
        if dof == 0 {
            return Err(CalibError::Degenerate {
                what: format!(
                    "{} residuals for {n} parameters: no redundancy to estimate the uncertainty",
                    self.normal.residuals
                ),
            });
        }
        let sigma2 = self.normal.cost / dof as f64;
        let inv = self
            .normal
            .jtj
            .clone()
            .cholesky()
            .map(|c| c.inverse())
            .ok_or_else(|| CalibError::Degenerate {
                what: "the normal matrix is singular: some parameter is not observable".into(),
            })?;
        Ok(inv * sigma2)
    }

    /// σ per scalar residual (pixels): √(Σr² / (m − n)).
    pub fn sigma(&self) -> f64 {
        let dof = self
            .normal
            .residuals
            .saturating_sub(self.normal.jtj.nrows())
            .max(1);
        (self.normal.cost / dof as f64).sqrt()
    }
}

/// Minimise the problem's cost from its current estimate.
pub fn solve<P: Problem>(mut problem: P, max_iterations: usize) -> Result<Solution<P>, CalibError> {
    let mut normal = problem.normal_equations()?;
    let mut damping = INITIAL_DAMPING;
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        let mut a = normal.jtj.clone();
        for i in 0..a.nrows() {
            let d = a[(i, i)];
            a[(i, i)] = d + damping * d.max(1e-12);
        }
        let Some(chol) = a.cholesky() else {
            damping *= 10.0;
            if damping > MAX_DAMPING {
                break;
            }
            continue;
        };
        let delta = chol.solve(&(-&normal.jtr));
        let candidate = problem.retract(&delta);
        match candidate.cost() {
            Some(c) if c.is_finite() && c < normal.cost => {
                let decrease = normal.cost - c;
                problem = candidate;
                normal = problem.normal_equations()?;
                damping = (damping / 3.0).max(1e-15);
                if decrease <= RELATIVE_COST_TOLERANCE * normal.cost.max(1e-300)
                    || delta.norm() < STEP_TOLERANCE
                {
                    break;
                }
            }
            _ => {
                damping *= 4.0;
                if damping > MAX_DAMPING || delta.norm() < STEP_TOLERANCE {
                    break;
                }
            }
        }
    }
    if !normal.cost.is_finite() {
        return Err(CalibError::NotConverged {
            what: "the cost is not finite".into(),
        });
    }
    Ok(Solution {
        problem,
        normal,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// Rosenbrock as least squares: r = (10(y − x²), 1 − x).
    struct Rosenbrock(f64, f64);

    impl Problem for Rosenbrock {
        fn dim(&self) -> usize {
            2
        }
        fn normal_equations(&self) -> Result<Normal, CalibError> {
            let r = DVector::from_vec(vec![10.0 * (self.1 - self.0 * self.0), 1.0 - self.0]);
            let j = DMatrix::from_row_slice(2, 2, &[-20.0 * self.0, 10.0, -1.0, 0.0]);
            Ok(Normal {
                jtj: j.transpose() * &j,
                jtr: j.transpose() * &r,
                cost: r.norm_squared(),
                residuals: 2,
            })
        }
        fn cost(&self) -> Option<f64> {
            Some((10.0 * (self.1 - self.0 * self.0)).powi(2) + (1.0 - self.0).powi(2))
        }
        fn retract(&self, d: &DVector<f64>) -> Self {
            Rosenbrock(self.0 + d[0], self.1 + d[1])
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum_from_a_far_start() {
        let s = solve(Rosenbrock(-1.2, 1.0), 200).unwrap();
        assert!((s.problem.0 - 1.0).abs() < 1e-8 && (s.problem.1 - 1.0).abs() < 1e-8);
    }
}
