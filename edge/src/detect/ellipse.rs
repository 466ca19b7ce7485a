//! Direct least-squares ellipse fitting (paper §3.3, eq. 7–13, after Fitzgibbon et al.) and
//! the paper's shape figures: algebraic distance, eccentricity (eq. 14–17) and the perimeter
//! ratio (eq. 18–19).
//!
//! Coordinates are pixels (u, v) of the frame. The fit minimises ‖X·w‖² (eq. 12) subject to
//! the ellipse-specific constraint 4ac − b² = 1 (eq. 10–11, sign flipped so that it reads
//! wᵀ·C·w = 1). It is solved the numerically stable way of Halíř & Flusser (1998): the points
//! are centred and scaled, the scatter matrix S = XᵀX is split into its quadratic and linear
//! blocks, the linear part is eliminated, and the remaining 3×3 generalised eigenproblem has
//! exactly one eigenvector with 4ac − b² > 0, which is the ellipse. This avoids the singular
//! 6×6 system of the original formulation.

use nalgebra::{Matrix2, Matrix3, Point2, SymmetricEigen, Vector3, Vector6};

/// Fewest points a fit accepts: five determine a conic, one more makes it a fit.
pub const MIN_FIT_POINTS: usize = 6;

/// An ellipse in pixel coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// Centre (u, v), px.
    pub centre: Point2<f64>,
    /// Semi-major axis, px.
    pub semi_major_px: f64,
    /// Semi-minor axis, px.
    pub semi_minor_px: f64,
    /// Angle of the major axis from +u towards +v, radians in (−π/2, π/2].
    pub angle_rad: f64,
    /// The conic a·u² + b·uv + c·v² + d·u + e·v + f = 0 (eq. 8), scaled so that 4ac − b² = 1,
    /// in the centred and scaled coordinates ((u − ū)/s, (v − v̄)/s) of [`Ellipse::frame`].
    pub conic: Vector6<f64>,
    /// (ū, v̄, s) of the normalised coordinates the conic is written in.
    pub frame: (f64, f64, f64),
}

impl Ellipse {
    /// Eccentricity E = √(1 − (e_m / e_M)²) (eq. 14) from the semi-axes.
    pub fn eccentricity(&self) -> f64 {
        let r = self.semi_minor_px / self.semi_major_px;
        (1.0 - r * r).max(0.0).sqrt()
    }

    /// Perimeter by Ramanujan's approximation (eq. 19), px.
    pub fn perimeter_px(&self) -> f64 {
        let (a, b) = (self.semi_major_px, self.semi_minor_px);
        let h = ((a - b) / (a + b)).powi(2);
        std::f64::consts::PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()))
    }

    /// The first-order (Sampson) distance of a point to the ellipse, px: the algebraic
    /// distance |g(p)| (eq. 7–8) divided by the gradient's length |∇g(p)|. Unlike the raw
    /// algebraic distance this is in pixels whatever the conic's scale, which gives the
    /// paper's 0.5 px threshold a meaning.
    pub fn distance_px(&self, p: &Point2<f64>) -> f64 {
        let (mu, mv, s) = self.frame;
        let (x, y) = ((p.x - mu) / s, (p.y - mv) / s);
        let w = &self.conic;
        let g = w[0] * x * x + w[1] * x * y + w[2] * y * y + w[3] * x + w[4] * y + w[5];
        let gx = 2.0 * w[0] * x + w[1] * y + w[3];
        let gy = w[1] * x + 2.0 * w[2] * y + w[4];
        let grad = (gx * gx + gy * gy).sqrt();
        if grad < 1e-300 {
            return f64::INFINITY;
        }
        (g / grad).abs() * s
    }

    /// Mean first-order distance of `points` to the ellipse, px (the figure the paper
    /// thresholds at 0.5 px).
    pub fn mean_distance_px(&self, points: &[Point2<f64>]) -> f64 {
        if points.is_empty() {
            return f64::INFINITY;
        }
        points.iter().map(|p| self.distance_px(p)).sum::<f64>() / points.len() as f64
    }
}

/// Fit an ellipse to points by direct least squares (eq. 7–13). `None` for fewer than
/// [`MIN_FIT_POINTS`] points, collinear or otherwise degenerate points, and non-finite input.
pub fn fit_ellipse(points: &[Point2<f64>]) -> Option<Ellipse> {
    if points.len() < MIN_FIT_POINTS {
        return None;
    }
    // Centre and scale the points so the monomials are all of order one (conditioning).
    let n = points.len() as f64;
    let (mut mu, mut mv) = (0.0, 0.0);
    for p in points {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return None;
        }
        mu += p.x;
        mv += p.y;
    }
    mu /= n;
    mv /= n;
    let spread = points
        .iter()
        .map(|p| (p.x - mu).powi(2) + (p.y - mv).powi(2))
        .sum::<f64>()
        / n;
    let s = spread.sqrt();
    if s < 1e-9 {
        return None;
    }
    // Scatter blocks: D1 = [x², xy, y²], D2 = [x, y, 1]; S1 = D1ᵀD1, S2 = D1ᵀD2, S3 = D2ᵀD2.
    let mut s1 = Matrix3::zeros();
    let mut s2 = Matrix3::zeros();
    let mut s3 = Matrix3::zeros();
    for p in points {
        let (x, y) = ((p.x - mu) / s, (p.y - mv) / s);
        let d1 = Vector3::new(x * x, x * y, y * y);
        let d2 = Vector3::new(x, y, 1.0);
        s1 += d1 * d1.transpose();
        s2 += d1 * d2.transpose();
        s3 += d2 * d2.transpose();
    }
    let s3_inv = s3.try_inverse()?;
    // Linear part in terms of the quadratic part: a2 = T·a1.
    let t = -s3_inv * s2.transpose();
    let m = s1 + s2 * t;
    // Premultiply by C1⁻¹ for C1 = [[0, 0, 2], [0, −1, 0], [2, 0, 0]] (4ac − b²).
    let reduced = Matrix3::from_rows(&[
        (m.row(2) / 2.0).into_owned(),
        (-m.row(1)).into_owned(),
        (m.row(0) / 2.0).into_owned(),
    ]);
    let a1 = ellipse_eigenvector(&reduced)?;
    let a2 = t * a1;
    let mut w = Vector6::new(a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]);
    let constraint = 4.0 * w[0] * w[2] - w[1] * w[1];
    if constraint <= 0.0 || !constraint.is_finite() {
        return None;
    }
    w /= constraint.sqrt();
    geometric(&w, (mu, mv, s))
}

/// The eigenvector of the reduced 3×3 problem whose conic is an ellipse (4ac − b² > 0); of
/// several such (numerically), the one of smallest non-negative eigenvalue.
fn ellipse_eigenvector(m: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for lambda in real_eigenvalues(m) {
        let Some(v) = null_vector(&(m - Matrix3::identity() * lambda)) else {
            continue;
        };
        let c = 4.0 * v[0] * v[2] - v[1] * v[1];
        if c > 0.0 && best.as_ref().is_none_or(|(l, _)| lambda.abs() < l.abs()) {
            best = Some((lambda, v));
        }
    }
    best.map(|(_, v)| v)
}

/// The real eigenvalues of a 3×3 matrix: the real roots of its characteristic polynomial
/// λ³ − tλ² + mλ − d (t the trace, m the sum of principal 2×2 minors, d the determinant), by
/// the trigonometric method when all three are real, Cardano's otherwise. Closed form: no
/// iterative decomposition for a matrix this small.
fn real_eigenvalues(a: &Matrix3<f64>) -> Vec<f64> {
    let t = a.trace();
    let m = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(1, 0)] + a[(0, 0)] * a[(2, 2)]
        - a[(0, 2)] * a[(2, 0)]
        + a[(1, 1)] * a[(2, 2)]
        - a[(1, 2)] * a[(2, 1)];
    let d = a.determinant();
    // λ = x + t/3: x³ + px + q = 0.
    let p = m - t * t / 3.0;
    let q = -2.0 * t * t * t / 27.0 + t * m / 3.0 - d;
    let shift = t / 3.0;
    if !(p.is_finite() && q.is_finite()) {
        return Vec::new();
    }
    let disc = q * q / 4.0 + p * p * p / 27.0;
    if disc < 0.0 && p < 0.0 {
        let r = 2.0 * (-p / 3.0).sqrt();
        let arg = (3.0 * q / (p * r)).clamp(-1.0, 1.0);
        let phi = arg.acos() / 3.0;
        (0..3)
            .map(|k| shift + r * (phi - 2.0 * std::f64::consts::PI * k as f64 / 3.0).cos())
            .collect()
    } else {
        let sq = disc.max(0.0).sqrt();
        vec![shift + (-q / 2.0 + sq).cbrt() + (-q / 2.0 - sq).cbrt()]
    }
}

/// A unit vector spanning the (numerical) null space of a rank-2 3×3 matrix: the longest cross
/// product of two of its rows.
fn null_vector(a: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let r: [Vector3<f64>; 3] = [
        a.row(0).transpose(),
        a.row(1).transpose(),
        a.row(2).transpose(),
    ];
    let candidates = [r[0].cross(&r[1]), r[0].cross(&r[2]), r[1].cross(&r[2])];
    let best = candidates
        .iter()
        .max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
    best.try_normalize(1e-300)
}

/// Centre, semi-axes and angle of the ellipse conic `w` written in the normalised frame.
fn geometric(w: &Vector6<f64>, frame: (f64, f64, f64)) -> Option<Ellipse> {
    let (a, b, c, d, e, f) = (w[0], w[1], w[2], w[3], w[4], w[5]);
    // Centre: ∇g = 0.
    let hess = Matrix2::new(2.0 * a, b, b, 2.0 * c);
    let centre = hess.try_inverse()? * nalgebra::Vector2::new(-d, -e);
    let f0 = f + 0.5 * (d * centre.x + e * centre.y);
    // Quadratic form M (eq. 16); its eigenvalues μ1, μ2 give the axes (eq. 15).
    let q = Matrix2::new(a, b / 2.0, b / 2.0, c);
    let eig = SymmetricEigen::new(q);
    let (mu1, mu2) = (eig.eigenvalues[0], eig.eigenvalues[1]);
    if !(mu1 > 0.0 && mu2 > 0.0 && f0 < 0.0) {
        return None;
    }
    let ax1 = (-f0 / mu1).sqrt();
    let ax2 = (-f0 / mu2).sqrt();
    let (major, minor, major_dir) = if ax1 >= ax2 {
        (ax1, ax2, eig.eigenvectors.column(0).into_owned())
    } else {
        (ax2, ax1, eig.eigenvectors.column(1).into_owned())
    };
    let mut angle = major_dir[1].atan2(major_dir[0]);
    if angle > std::f64::consts::FRAC_PI_2 {
        angle -= std::f64::consts::PI;
    } else if angle <= -std::f64::consts::FRAC_PI_2 {
        angle += std::f64::consts::PI;
    }
    let (mu, mv, s) = frame;
    let ellipse = Ellipse {
        centre: Point2::new(mu + s * centre.x, mv + s * centre.y),
        semi_major_px: major * s,
        semi_minor_px: minor * s,
        angle_rad: angle,
        conic: *w,
        frame,
    };
    (ellipse.centre.x.is_finite() && ellipse.semi_major_px.is_finite()).then_some(ellipse)
}

/// Perimeter of the closed polygon through `points` taken in order of their angle about
/// `centre`, px: the contour length P_c of eq. 18 for a star-shaped blob.
pub fn contour_length_px(points: &[Point2<f64>], centre: &Point2<f64>) -> f64 {
    contour_length_in(points, centre, &mut Vec::new())
}

/// [`contour_length_px`], sorting in `by_angle` (a buffer kept from call to call).
pub(crate) fn contour_length_in(
    points: &[Point2<f64>],
    centre: &Point2<f64>,
    by_angle: &mut Vec<(f64, Point2<f64>)>,
) -> f64 {
    if points.len() < 2 {
        return 0.0;
    }
    by_angle.clear();
    by_angle.extend(
        points
            .iter()
            .map(|p| (pseudo_angle(p.x - centre.x, p.y - centre.y), *p)),
    );
    by_angle.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut len = 0.0;
    for i in 0..by_angle.len() {
        let j = (i + 1) % by_angle.len();
        len += (by_angle[j].1 - by_angle[i].1).norm();
    }
    len
}

/// A number in [0, 4) that grows with the angle of (x, y) from the +x axis, as the angle does
/// over [0, 2π): the "diamond angle" y / (|x| + |y|) carried round the quadrants. It orders
/// points about a centre as the angle does, without a trigonometric function.
fn pseudo_angle(x: f64, y: f64) -> f64 {
    let l1 = x.abs() + y.abs();
    if l1 == 0.0 {
        return 0.0;
    }
    let p = y / l1;
    if x < 0.0 {
        2.0 - p
    } else if y < 0.0 {
        4.0 + p
    } else {
        p
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn ellipse_points(c: Point2<f64>, a: f64, b: f64, angle: f64, n: usize) -> Vec<Point2<f64>> {
        (0..n)
            .map(|i| {
                let t = i as f64 / n as f64 * std::f64::consts::TAU;
                let (x, y) = (a * t.cos(), b * t.sin());
                Point2::new(
                    c.x + x * angle.cos() - y * angle.sin(),
                    c.y + x * angle.sin() + y * angle.cos(),
                )
            })
            .collect()
    }

    #[test]
    fn recovers_an_exact_ellipse_far_from_the_origin() {
        let c = Point2::new(612.37, 401.91);
        let pts = ellipse_points(c, 7.5, 3.2, 0.6, 40);
        let e = fit_ellipse(&pts).unwrap();
        assert!((e.centre - c).norm() < 1e-8, "{:?}", e.centre);
        assert!((e.semi_major_px - 7.5).abs() < 1e-8);
        assert!((e.semi_minor_px - 3.2).abs() < 1e-8);
        assert!((e.angle_rad - 0.6).abs() < 1e-8);
        assert!(e.mean_distance_px(&pts) < 1e-8);
        let want_e = (1.0f64 - (3.2f64 / 7.5).powi(2)).sqrt();
        assert!((e.eccentricity() - want_e).abs() < 1e-12);
    }

    #[test]
    fn fits_an_ellipse_to_points_of_a_short_arc() {
        // Only a third of the ellipse: the constraint still forces an ellipse (not a hyperbola).
        let all = ellipse_points(Point2::new(10.0, 20.0), 6.0, 4.0, 0.0, 60);
        let e = fit_ellipse(&all[..20]).unwrap();
        assert!(e.eccentricity() < 1.0);
        assert!((e.centre - Point2::new(10.0, 20.0)).norm() < 1e-6);
    }

    #[test]
    fn refuses_collinear_and_too_few_points() {
        let line: Vec<_> = (0..10)
            .map(|i| Point2::new(i as f64, 2.0 * i as f64))
            .collect();
        assert!(fit_ellipse(&line).is_none());
        let few = ellipse_points(Point2::new(0.0, 0.0), 3.0, 2.0, 0.0, 5);
        assert!(fit_ellipse(&few).is_none());
        let mut bad = ellipse_points(Point2::new(0.0, 0.0), 3.0, 2.0, 0.0, 8);
        bad[3].x = f64::NAN;
        assert!(fit_ellipse(&bad).is_none());
    }

    #[test]
    fn ramanujan_perimeter_of_a_circle_is_two_pi_r() {
        let pts = ellipse_points(Point2::new(0.0, 0.0), 5.0, 5.0, 0.0, 30);
        let e = fit_ellipse(&pts).unwrap();
        assert!((e.perimeter_px() - std::f64::consts::TAU * 5.0).abs() < 1e-6);
        // A 2:1 ellipse: Ramanujan's II is within 1e-5 relative of the exact 48.4422 px.
        let e2 = fit_ellipse(&ellipse_points(Point2::new(0.0, 0.0), 10.0, 5.0, 0.3, 30)).unwrap();
        assert!(
            (e2.perimeter_px() - 48.442_2).abs() < 1e-3,
            "{}",
            e2.perimeter_px()
        );
    }

    #[test]
    fn point_distance_is_geometric_near_the_curve() {
        let e = fit_ellipse(&ellipse_points(Point2::new(0.0, 0.0), 8.0, 8.0, 0.0, 30)).unwrap();
        let d = e.distance_px(&Point2::new(8.3, 0.0));
        assert!((d - 0.3).abs() < 0.02, "{d}");
    }

    #[test]
    fn closed_form_eigenvalues_match_a_known_spectrum() {
        // S·diag(2, −1, 5)·S⁻¹ has eigenvalues 2, −1, 5 whatever the (invertible) S.
        let s = Matrix3::new(1.0, 2.0, 0.5, 0.0, 1.0, -1.0, 3.0, 0.2, 1.0);
        let m =
            s * Matrix3::from_diagonal(&Vector3::new(2.0, -1.0, 5.0)) * s.try_inverse().unwrap();
        let mut ev = real_eigenvalues(&m);
        ev.sort_by(f64::total_cmp);
        assert_eq!(ev.len(), 3);
        for (got, want) in ev.iter().zip([-1.0, 2.0, 5.0]) {
            assert!((got - want).abs() < 1e-9, "{ev:?}");
        }
        // A rotation block: one real eigenvalue (3), two complex.
        let r = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 3.0);
        let ev = real_eigenvalues(&r);
        assert_eq!(ev.len(), 1);
        assert!((ev[0] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn contour_of_a_square_is_its_perimeter() {
        let pts = [
            Point2::new(0.0, 0.0),
            Point2::new(2.0, 0.0),
            Point2::new(2.0, 2.0),
            Point2::new(0.0, 2.0),
        ];
        assert!((contour_length_px(&pts, &Point2::new(1.0, 1.0)) - 8.0).abs() < 1e-12);
    }

    /// The pseudo-angle orders points about a centre as their angle does (the same cycle,
    /// started at another point): the contour length is the one the angles give.
    #[test]
    fn points_by_pseudo_angle_are_in_the_order_of_their_angles() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..200 {
            let centre = Point2::new(next(), next());
            let points: Vec<Point2<f64>> = (0..25)
                .map(|_| Point2::new((10.0 * next()).round(), (10.0 * next()).round()))
                .filter(|p| *p != centre)
                .collect();
            let order = |key: &dyn Fn(f64, f64) -> f64| {
                let mut idx: Vec<usize> = (0..points.len()).collect();
                idx.sort_by(|&a, &b| {
                    let (pa, pb) = (points[a] - centre, points[b] - centre);
                    key(pa.x, pa.y).total_cmp(&key(pb.x, pb.y))
                });
                idx
            };
            let by_angle = order(&|x, y| y.atan2(x).rem_euclid(std::f64::consts::TAU));
            let by_pseudo = order(&pseudo_angle);
            assert_eq!(by_angle, by_pseudo);
        }
        assert!(pseudo_angle(1.0, 0.0) < pseudo_angle(1.0, 1e-9));
        assert!(pseudo_angle(-1.0, 1e-9) < pseudo_angle(-1.0, 0.0));
        assert!(pseudo_angle(-1.0, 0.0) < pseudo_angle(-1.0, -1e-9));
        assert!(pseudo_angle(1e-9, -1.0) < pseudo_angle(1.0, -1e-9));
    }
}
