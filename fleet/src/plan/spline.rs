//! The parametric cubic spline of paper eq. 35–36: Q(Λ) = (f_X(Λ), f_Y(Λ)) through waypoints
//! P_0 … P_{n−1}, one cubic per section with 0 ≤ Λ ≤ 1, first and second derivatives continuous
//! at every joint, the start heading fixed and the final heading fixed or free (free: zero
//! second derivative at the end, the "natural" condition).
//!
//! World metres, headings in radians from +X. Knots: with [`Knots::Uniform`] (the paper's, the
//! default) every section spans one unit of the global parameter u = i + Λ, so continuity is
//! in Λ itself. [`Knots::ChordLength`] (h_i = |P_{i+1} − P_i|) and [`Knots::Centripetal`]
//! (h_i = √|P_{i+1} − P_i|) are selectable: each section is still the paper's cubic in its own
//! Λ (t = t_i + h_i·Λ) and continuity holds for the derivatives with respect to the global
//! parameter t: dQ/dt = (dQ/dΛ)/h_i, d²Q/dt² = (d²Q/dΛ²)/h_i². Measured (PAPER.md §5), the
//! uniform knots overshoot no more than chord-length ones on the routes A* produces, so they
//! stay the default.
//!
//! The end derivatives are the heading's unit vector times the end section's chord (in Λ for
//! uniform knots; scaled by 1/h for the others).

use nalgebra::{Point2, Vector2};

/// Waypoints closer than this are merged, metres (a zero-length section has no direction).
pub const MIN_SECTION_M: f64 = 1.0e-6;

/// How the global parameter is spread over the sections.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Knots {
    /// One unit per section (paper eq. 36 with C¹/C² in Λ across joints).
    #[default]
    Uniform,
    /// Section span equal to its chord.
    ChordLength,
    /// Section span equal to the square root of its chord.
    Centripetal,
}

/// Errors fitting a spline.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplineError {
    /// Fewer than two distinct waypoints.
    #[error("a spline needs at least two distinct waypoints, got {0}")]
    TooFewPoints(usize),
    /// A waypoint or heading that is not finite.
    #[error("spline input is not finite")]
    NotFinite,
}

/// One section: f(Λ) = a + bΛ + cΛ² + dΛ³ for X and Y (eq. 36), and its span h of the global
/// parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    /// (a, b, c, d) of f_X.
    pub x: [f64; 4],
    /// (a, b, c, d) of f_Y.
    pub y: [f64; 4],
    /// Span of the global parameter (1 for uniform knots, the chord for chord-length).
    pub h: f64,
}

impl Section {
    fn from_hermite(
        p0: Vector2<f64>,
        p1: Vector2<f64>,
        m0: Vector2<f64>,
        m1: Vector2<f64>,
        h: f64,
    ) -> Self {
        let b = m0 * h;
        let c = (p1 - p0) * 3.0 - m0 * (2.0 * h) - m1 * h;
        let d = (p0 - p1) * 2.0 + m0 * h + m1 * h;
        Self {
            x: [p0.x, b.x, c.x, d.x],
            y: [p0.y, b.y, c.y, d.y],
            h,
        }
    }

    /// Q(Λ).
    pub fn point(&self, l: f64) -> Point2<f64> {
        let f = |c: &[f64; 4]| c[0] + l * (c[1] + l * (c[2] + l * c[3]));
        Point2::new(f(&self.x), f(&self.y))
    }

    /// dQ/dΛ.
    pub fn d1(&self, l: f64) -> Vector2<f64> {
        let f = |c: &[f64; 4]| c[1] + l * (2.0 * c[2] + l * 3.0 * c[3]);
        Vector2::new(f(&self.x), f(&self.y))
    }

    /// d²Q/dΛ².
    pub fn d2(&self, l: f64) -> Vector2<f64> {
        let f = |c: &[f64; 4]| 2.0 * c[2] + 6.0 * l * c[3];
        Vector2::new(f(&self.x), f(&self.y))
    }

    /// Signed curvature at Λ, 1/m (positive turning left).
    pub fn curvature(&self, l: f64) -> f64 {
        let (d1, d2) = (self.d1(l), self.d2(l));
        let n = d1.norm();
        if n < 1e-12 {
            return 0.0;
        }
        (d1.x * d2.y - d1.y * d2.x) / (n * n * n)
    }
}

/// The spline: sections Q_0 … Q_{n−2}.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline {
    /// The sections, in order.
    pub sections: Vec<Section>,
    /// The (merged) waypoints it passes through.
    pub waypoints: Vec<Point2<f64>>,
}

fn unit(heading_rad: f64) -> Vector2<f64> {
    Vector2::new(heading_rad.cos(), heading_rad.sin())
}

impl Spline {
    /// Fits the spline through `points` leaving the first with `start_heading_rad` and, if
    /// given, arriving at the last with `end_heading_rad`.
    pub fn fit(
        points: &[Point2<f64>],
        start_heading_rad: f64,
        end_heading_rad: Option<f64>,
        knots: Knots,
    ) -> Result<Self, SplineError> {
        if !start_heading_rad.is_finite()
            || end_heading_rad.is_some_and(|h| !h.is_finite())
            || !points.iter().all(|p| p.x.is_finite() && p.y.is_finite())
        {
            return Err(SplineError::NotFinite);
        }
        let mut pts: Vec<Point2<f64>> = Vec::with_capacity(points.len());
        for p in points {
            if pts.last().is_none_or(|q| (p - q).norm() >= MIN_SECTION_M) {
                pts.push(*p);
            }
        }
        let n = pts.len();
        if n < 2 {
            return Err(SplineError::TooFewPoints(n));
        }
        let chords: Vec<f64> = pts.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        let h: Vec<f64> = match knots {
            Knots::Uniform => vec![1.0; n - 1],
            Knots::ChordLength => chords.clone(),
            Knots::Centripetal => chords.iter().map(|c| c.sqrt()).collect(),
        };
        // Derivative dQ/dt at the ends: the heading's unit vector times the end chord, per unit
        // of the end section's span.
        let m_start = unit(start_heading_rad) * (chords[0] / h[0]);
        let m_end = end_heading_rad.map(|e| unit(e) * (chords[n - 2] / h[n - 2]));
        let dp = |i: usize| pts[i + 1].coords - pts[i].coords;

        // Tridiagonal system in m_0 … m_{n−1} (first derivatives at the waypoints).
        let mut sub = vec![0.0; n];
        let mut diag = vec![0.0; n];
        let mut sup = vec![0.0; n];
        let mut rhs = vec![Vector2::zeros(); n];
        diag[0] = 1.0;
        rhs[0] = m_start;
        for i in 1..n - 1 {
            // C² at joint i: m_{i−1}/h_{i−1} + 2(1/h_{i−1} + 1/h_i) m_i + m_{i+1}/h_i
            //              = 3 (ΔP_{i−1}/h_{i−1}² + ΔP_i/h_i²)
            sub[i] = 1.0 / h[i - 1];
            diag[i] = 2.0 * (1.0 / h[i - 1] + 1.0 / h[i]);
            sup[i] = 1.0 / h[i];
            rhs[i] = (dp(i - 1) / (h[i - 1] * h[i - 1]) + dp(i) / (h[i] * h[i])) * 3.0;
        }
        match m_end {
            Some(m) => {
                diag[n - 1] = 1.0;
                rhs[n - 1] = m;
            }
            None => {
                // Natural end: Q''(end) = 0 ⇔ m_{n−2} + 2 m_{n−1} = 3 ΔP_{n−2}/h_{n−2}.
                sub[n - 1] = 1.0;
                diag[n - 1] = 2.0;
                rhs[n - 1] = dp(n - 2) * (3.0 / h[n - 2]);
            }
        }
        // Thomas algorithm (diagonally dominant: stable without pivoting).
        let mut c = vec![0.0; n];
        let mut d = vec![Vector2::zeros(); n];
        c[0] = sup[0] / diag[0];
        d[0] = rhs[0] / diag[0];
        for i in 1..n {
            let den = diag[i] - sub[i] * c[i - 1];
            c[i] = if i < n - 1 { sup[i] / den } else { 0.0 };
            d[i] = (rhs[i] - d[i - 1] * sub[i]) / den;
        }
        let mut m = vec![Vector2::zeros(); n];
        m[n - 1] = d[n - 1];
        for i in (0..n - 1).rev() {
            m[i] = d[i] - m[i + 1] * c[i];
        }
        let sections = (0..n - 1)
            .map(|i| Section::from_hermite(pts[i].coords, pts[i + 1].coords, m[i], m[i + 1], h[i]))
            .collect();
        Ok(Self {
            sections,
            waypoints: pts,
        })
    }

    /// Heading of the curve at the start, radians.
    pub fn start_heading_rad(&self) -> f64 {
        let d = self.sections[0].d1(0.0);
        d.y.atan2(d.x)
    }

    /// Heading of the curve at the end, radians.
    pub fn end_heading_rad(&self) -> f64 {
        let d = self.sections[self.sections.len() - 1].d1(1.0);
        d.y.atan2(d.x)
    }

    /// Points sampled along the curve, at least `per_section` per section and no further than
    /// `max_step_m` apart (by chord estimate): (section, Λ, point).
    pub fn sample(&self, max_step_m: f64) -> Vec<(usize, f64, Point2<f64>)> {
        let mut out = Vec::new();
        for (i, s) in self.sections.iter().enumerate() {
            // Bound the arc length by the control polygon of the Bézier form.
            let b = [
                s.point(0.0),
                s.point(0.0) + s.d1(0.0) / 3.0,
                s.point(1.0) - s.d1(1.0) / 3.0,
                s.point(1.0),
            ];
            let len: f64 = b.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            let k = ((len / max_step_m).ceil() as usize).clamp(4, 1_000_000);
            let first = if i == 0 { 0 } else { 1 };
            for j in first..=k {
                let l = j as f64 / k as f64;
                out.push((i, l, s.point(l)));
            }
        }
        out
    }
}
