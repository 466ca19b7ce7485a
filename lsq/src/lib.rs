//! Levenberg–Marquardt for small dense nonlinear least-squares problems: the camera calibration
//! bundles (up to a few hundred parameters, `Dyn`), the triangulation of a point (`U3`) and the
//! fit of a beacon's pose (3 or 4 parameters).
//!
//! A [`Problem`] gives its normal equations `JᵀWJ`, `JᵀWr` and cost `rᵀWr` at its current
//! estimate (W the residuals' weight, the identity when unweighted), its cost alone at a
//! candidate, and a retraction that applies an increment (poses move on the manifold, not
//! additively). The damping is Marquardt's, scaled by the diagonal (Madsen, Nielsen & Tingleff
//! 2004, §3.2); each problem's starting damping, its factors and its tolerances are [`Settings`].

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, OMatrix, OVector};

/// Floor under a diagonal entry before it is damped, so that a parameter the residuals do not
/// see (a zero column of J) still gets a positive pivot and the damped matrix can be factored.
const DIAGONAL_FLOOR: f64 = 1e-12;
/// Factor on the damping when the damped matrix cannot be factored.
const SINGULAR_DAMPING_FACTOR: f64 = 10.0;

/// The linearisation of a least-squares problem at its current estimate.
#[derive(Debug, Clone)]
pub struct Normal<D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    /// JᵀWJ, the information matrix.
    pub jtj: OMatrix<f64, D, D>,
    /// JᵀWr, the gradient of half the cost.
    pub jtr: OVector<f64, D>,
    /// rᵀWr.
    pub cost: f64,
    /// Number of scalar residuals.
    pub residuals: usize,
}

/// A nonlinear least-squares problem at its current estimate.
pub trait Problem: Sized {
    /// Number of parameters: `Const<N>` for a fixed size, `Dyn` otherwise.
    type Dim: Dim;
    /// Why the problem cannot be linearised at an estimate.
    type Error;

    fn linearize(&self) -> Result<Normal<Self::Dim>, Self::Error>
    where
        DefaultAllocator: Allocator<Self::Dim, Self::Dim> + Allocator<Self::Dim>;
    /// rᵀWr only (cheaper than the normal equations); `None` when the estimate is invalid (a
    /// point behind a camera).
    fn cost(&self) -> Option<f64>;
    /// The problem at the estimate moved by `delta`.
    fn retract(&self, delta: &OVector<f64, Self::Dim>) -> Self
    where
        DefaultAllocator: Allocator<Self::Dim>;
}

/// The damping schedule and stopping rules of one kind of problem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    pub max_iterations: usize,
    /// Damping of the first step: small when the start is believed close to the minimum (0: a
    /// Gauss-Newton step).
    pub initial_damping: f64,
    /// Factor on the damping after a step that lowered the cost (below 1).
    pub accept_factor: f64,
    /// Factor on the damping after a step that did not (above 1).
    pub reject_factor: f64,
    /// The damping never falls below this after the first step.
    pub min_damping: f64,
    /// Damping beyond which no step can lower the cost: the estimate is a minimum.
    pub max_damping: f64,
    /// Stop when the increment's norm falls below this (in the parameters' units).
    pub step_tolerance: f64,
    /// Stop when a step lowers the cost, or promises to, by less than this fraction of it.
    pub relative_cost_tolerance: f64,
}

impl Settings {
    /// Marquardt's schedule for a start believed good (Madsen, Nielsen & Tingleff 2004, §3.2:
    /// τ = 1e-3), with tolerances far below any change that matters (1e-12 of the cost is 1e-6
    /// of the RMS).
    pub const MARQUARDT: Settings = Settings {
        max_iterations: 100,
        initial_damping: 1e-3,
        accept_factor: 1.0 / 3.0,
        reject_factor: 4.0,
        min_damping: 1e-15,
        max_damping: 1e16,
        step_tolerance: 1e-12,
        relative_cost_tolerance: 1e-12,
    };
}

/// The result of a solve: the problem at its minimum and the linearisation there.
#[derive(Debug)]
pub struct Solution<P: Problem>
where
    DefaultAllocator: Allocator<P::Dim, P::Dim> + Allocator<P::Dim>,
{
    pub problem: P,
    pub normal: Normal<P::Dim>,
    pub iterations: usize,
}

impl<P: Problem> Solution<P>
where
    DefaultAllocator: Allocator<P::Dim, P::Dim> + Allocator<P::Dim>,
{
    /// `(JᵀWJ)⁻¹`, symmetrised: the parameters' covariance when W is the inverse covariance of
    /// the residuals. `None` when the information matrix is singular (a parameter is not
    /// observable).
    pub fn inverse_information(&self) -> Option<OMatrix<f64, P::Dim, P::Dim>> {
        let inv = self.normal.jtj.clone().cholesky()?.inverse();
        Some((&inv + inv.transpose()) * 0.5)
    }

    /// Degrees of freedom of the residuals, m − n.
    pub fn redundancy(&self) -> usize {
        self.normal
            .residuals
            .saturating_sub(self.normal.jtj.nrows())
    }

    /// The residual variance σ² = rᵀWr / (m − n); `None` without redundancy.
    pub fn residual_variance(&self) -> Option<f64> {
        match self.redundancy() {
            0 => None,
            dof => Some(self.normal.cost / dof as f64),
        }
    }
}

/// Minimise the problem's cost from its current estimate. Stops at `max_iterations`, when the
/// increment or the relative decrease of the cost (achieved or promised) falls below its
/// tolerance, or when the damping exceeds its maximum; the returned cost may be non-finite if the start's was.
pub fn solve<P: Problem>(mut problem: P, settings: &Settings) -> Result<Solution<P>, P::Error>
where
    DefaultAllocator: Allocator<P::Dim, P::Dim> + Allocator<P::Dim>,
{
    let mut normal = problem.linearize()?;
    let mut damping = settings.initial_damping;
    let mut iterations = 0;
    while iterations < settings.max_iterations && normal.cost.is_finite() {
        iterations += 1;
        let mut damped = normal.jtj.clone();
        for i in 0..damped.nrows() {
            let d = damped[(i, i)];
            damped[(i, i)] = d + damping * d.max(DIAGONAL_FLOOR);
        }
        let Some(cholesky) = damped.cholesky() else {
            damping *= SINGULAR_DAMPING_FACTOR;
            if damping > settings.max_damping {
                break;
            }
            continue;
        };
        let delta = -cholesky.solve(&normal.jtr);
        // The decrease of the cost the linearisation promises for this step: at rounding level
        // the step is noise, and trying it would only raise the damping until the cap.
        let promised = -(2.0 * delta.dot(&normal.jtr) + delta.dot(&(&normal.jtj * &delta)));
        if delta.norm() < settings.step_tolerance
            || promised <= settings.relative_cost_tolerance * normal.cost
        {
            break;
        }
        let candidate = problem.retract(&delta);
        match candidate.cost() {
            Some(cost) if cost < normal.cost => {
                let decrease = normal.cost - cost;
                problem = candidate;
                normal = problem.linearize()?;
                damping = (damping * settings.accept_factor).max(settings.min_damping);
                if decrease <= settings.relative_cost_tolerance * normal.cost {
                    break;
                }
            }
            _ => {
                damping = (damping * settings.reject_factor).max(settings.min_damping);
                if damping > settings.max_damping {
                    break;
                }
            }
        }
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
    use nalgebra::{Matrix2, U2, Vector2};

    const SETTINGS: Settings = Settings {
        max_iterations: 200,
        ..Settings::MARQUARDT
    };

    /// Rosenbrock as least squares: r = (10(y − x²), 1 − x).
    struct Rosenbrock(Vector2<f64>);

    impl Rosenbrock {
        fn residuals(&self) -> Vector2<f64> {
            let (x, y) = (self.0.x, self.0.y);
            Vector2::new(10.0 * (y - x * x), 1.0 - x)
        }
    }

    impl Problem for Rosenbrock {
        type Dim = U2;
        type Error = std::convert::Infallible;

        fn linearize(&self) -> Result<Normal<U2>, Self::Error> {
            let r = self.residuals();
            let j = Matrix2::new(-20.0 * self.0.x, 10.0, -1.0, 0.0);
            Ok(Normal {
                jtj: j.transpose() * j,
                jtr: j.transpose() * r,
                cost: r.norm_squared(),
                residuals: 2,
            })
        }
        fn cost(&self) -> Option<f64> {
            Some(self.residuals().norm_squared())
        }
        fn retract(&self, delta: &Vector2<f64>) -> Self {
            Rosenbrock(self.0 + delta)
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum_from_a_far_start() {
        let s = solve(Rosenbrock(Vector2::new(-1.2, 1.0)), &SETTINGS).unwrap();
        assert!((s.problem.0 - Vector2::new(1.0, 1.0)).amax() < 1e-8);
        assert!(s.iterations < SETTINGS.max_iterations);
    }

    #[test]
    fn two_residuals_for_two_parameters_have_no_residual_variance() {
        let s = solve(Rosenbrock(Vector2::new(0.5, 0.5)), &SETTINGS).unwrap();
        assert_eq!(s.redundancy(), 0);
        assert!(s.residual_variance().is_none());
        assert!(s.inverse_information().is_some());
    }
}
