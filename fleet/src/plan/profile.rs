//! The path as the controller sees it: the spline sampled by arc length (position, heading,
//! curvature) with a speed profile: cruise speed, slower on tight curves (lateral acceleration,
//! the outer wheel's speed limit, and the wheels' acceleration when the curvature changes),
//! acceleration-limited by a forward and a backward pass,
//! starting at the robot's current speed and stopping at the goal.
//!
//! World metres, radians, m/s, m/s², curvature in 1/m (positive turning left).

use nalgebra::Point2;
use schemas::geometry::wrap_angle;

use super::spline::Spline;

/// Arc-length sampling step of a path, metres: 5 mm, below the few-mm goal tolerance.
pub const PATH_STEP_M: f64 = 0.005;
/// The slowest speed an ETA counts with, m/s: the profile's speed is zero at the very end, where
/// the path follower creeps ([`super::track::DEFAULT_CREEP_SPEED_MPS`]).
pub const MIN_ETA_SPEED_MPS: f64 = 0.02;

/// Half-width, in samples, of the window over which the curvature's rate of change is taken
/// (±5 samples = ±25 mm).
const KAPPA_RATE_WINDOW: usize = 5;

/// Share of the acceleration limit left to the wheels' speed difference changing with the
/// curvature (the rest is for speeding up and slowing down along the path).
pub const CURVATURE_RATE_ACCEL_SHARE: f64 = 0.5;

/// Limits that shape the speed profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimits {
    /// Cruise speed (the mission's, capped by the robot's), m/s.
    pub cruise_mps: f64,
    /// Largest wheel ground speed, m/s.
    pub max_wheel_speed_mps: f64,
    /// Largest tangential acceleration (and deceleration), m/s².
    pub max_accel_mps2: f64,
    /// Largest lateral (centripetal) acceleration on curves, m/s².
    pub max_lateral_accel_mps2: f64,
    /// Wheel base B, metres (the outer wheel runs at v·(1 + |κ|B/2)).
    pub wheel_base_m: f64,
}

/// One sample of the path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    /// Arc length from the start, metres.
    pub s_m: f64,
    /// Position.
    pub point: Point2<f64>,
    /// Tangent heading, radians.
    pub heading_rad: f64,
    /// Signed curvature, 1/m.
    pub curvature_per_m: f64,
    /// Planned speed here, m/s.
    pub speed_mps: f64,
}

/// A path with its speed profile.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// The samples, `s_m` increasing from 0.
    pub samples: Vec<PathSample>,
    /// Final heading to turn to on arrival, if the mission asked for one.
    pub final_heading_rad: Option<f64>,
}

impl Path {
    /// Time to drive from arc length `s_m` to the end at the planned speeds, seconds (each
    /// sample step at the mean of its ends' speeds, at least [`MIN_ETA_SPEED_MPS`]).
    pub fn time_left_s(&self, s_m: f64) -> f64 {
        self.samples
            .windows(2)
            .filter(|w| w[1].s_m > s_m)
            .map(|w| {
                let ds = w[1].s_m - w[0].s_m.max(s_m);
                let v = (0.5 * (w[0].speed_mps + w[1].speed_mps)).max(MIN_ETA_SPEED_MPS);
                ds.max(0.0) / v
            })
            .sum()
    }

    /// Samples `spline` every [`PATH_STEP_M`] (about) and computes the speed profile from
    /// `start_speed_mps` to a stop at the end.
    pub fn from_spline(
        spline: &Spline,
        limits: &SpeedLimits,
        start_speed_mps: f64,
        final_heading_rad: Option<f64>,
    ) -> Self {
        let raw = spline.sample(PATH_STEP_M);
        let mut samples = Vec::with_capacity(raw.len());
        let mut s = 0.0;
        let mut prev: Option<Point2<f64>> = None;
        for (i, l, p) in raw {
            let sec = &spline.sections[i];
            if let Some(q) = prev {
                let step = (p - q).norm();
                if step < 1e-9 {
                    continue;
                }
                s += step;
            }
            let d = sec.d1(l);
            samples.push(PathSample {
                s_m: s,
                point: p,
                heading_rad: d.y.atan2(d.x),
                curvature_per_m: sec.curvature(l),
                speed_mps: 0.0,
            });
            prev = Some(p);
        }
        let mut path = Self {
            samples,
            final_heading_rad,
        };
        path.profile(limits, start_speed_mps);
        path
    }

    /// Recomputes the speed profile.
    pub fn profile(&mut self, limits: &SpeedLimits, start_speed_mps: f64) {
        let n = self.samples.len();
        if n == 0 {
            return;
        }
        // Rate of change of curvature, 1/m², over a centred window of samples.
        let kappa_rate: Vec<f64> = (0..n)
            .map(|k| {
                let lo = k.saturating_sub(KAPPA_RATE_WINDOW);
                let hi = (k + KAPPA_RATE_WINDOW).min(n - 1);
                let ds = self.samples[hi].s_m - self.samples[lo].s_m;
                if ds > 0.0 {
                    ((self.samples[hi].curvature_per_m - self.samples[lo].curvature_per_m) / ds)
                        .abs()
                } else {
                    0.0
                }
            })
            .collect();
        let half_base = limits.wheel_base_m / 2.0;
        let cap: Vec<f64> = self
            .samples
            .iter()
            .zip(&kappa_rate)
            .map(|(p, &dk)| {
                let k = p.curvature_per_m.abs();
                let lateral = if k > 1e-9 {
                    (limits.max_lateral_accel_mps2 / k).sqrt()
                } else {
                    f64::INFINITY
                };
                let wheel = limits.max_wheel_speed_mps / (1.0 + k * half_base);
                // Entering or leaving a curve changes the wheels' speed difference at
                // v²·(dκ/ds)·B/2 even at constant v: keep that within half the acceleration
                // limit so the wheels can follow.
                let entry = if dk > 1e-9 {
                    (CURVATURE_RATE_ACCEL_SHARE * limits.max_accel_mps2 / (dk * half_base)).sqrt()
                } else {
                    f64::INFINITY
                };
                limits.cruise_mps.min(lateral).min(wheel).min(entry)
            })
            .collect();
        let a = limits.max_accel_mps2;
        let mut v = cap.clone();
        v[0] = start_speed_mps.clamp(0.0, cap[0]);
        for k in 1..n {
            let ds = self.samples[k].s_m - self.samples[k - 1].s_m;
            v[k] = v[k].min((v[k - 1] * v[k - 1] + 2.0 * a * ds).sqrt());
        }
        v[n - 1] = 0.0;
        for k in (0..n - 1).rev() {
            let ds = self.samples[k + 1].s_m - self.samples[k].s_m;
            v[k] = v[k].min((v[k + 1] * v[k + 1] + 2.0 * a * ds).sqrt());
        }
        for (p, vk) in self.samples.iter_mut().zip(v) {
            p.speed_mps = vk;
        }
    }

    /// Total length, metres.
    pub fn length_m(&self) -> f64 {
        self.samples.last().map_or(0.0, |p| p.s_m)
    }

    /// The last point.
    pub fn end(&self) -> Option<&PathSample> {
        self.samples.last()
    }

    /// Time to drive the profile, seconds (trapezoid in 1/v over each step).
    pub fn duration_s(&self) -> f64 {
        self.samples
            .windows(2)
            .map(|w| {
                let ds = w[1].s_m - w[0].s_m;
                let v = w[0].speed_mps + w[1].speed_mps;
                if v > 0.0 { 2.0 * ds / v } else { 0.0 }
            })
            .sum()
    }

    /// The sample nearest `p` among indices `[from, to)`, refined by projection on the
    /// neighbouring segment: (index of the segment start, arc length of the foot point,
    /// distance).
    pub fn nearest(&self, p: &Point2<f64>, from: usize, to: usize) -> Option<(usize, f64, f64)> {
        let to = to.min(self.samples.len());
        let mut best: Option<(usize, f64, f64)> = None;
        for k in from..to {
            let a = &self.samples[k];
            let (s, d) = match self.samples.get(k + 1) {
                Some(b) => {
                    let seg = b.point - a.point;
                    let len2 = seg.norm_squared();
                    let t = if len2 > 0.0 {
                        ((p - a.point).dot(&seg) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let foot = a.point + seg * t;
                    (a.s_m + t * (b.s_m - a.s_m), (p - foot).norm())
                }
                None => (a.s_m, (p - a.point).norm()),
            };
            if best.is_none_or(|(_, _, bd)| d < bd) {
                best = Some((k, s, d));
            }
        }
        best
    }

    /// Interpolated sample at arc length `s_m` (clamped to the path), starting the search at
    /// segment `hint`.
    pub fn at(&self, s_m: f64, hint: usize) -> Option<PathSample> {
        let n = self.samples.len();
        let first = self.samples.first()?;
        if n == 1 || s_m <= first.s_m {
            return Some(*first);
        }
        let mut k = hint.min(n - 2);
        while k > 0 && self.samples[k].s_m > s_m {
            k -= 1;
        }
        while k + 1 < n - 1 && self.samples[k + 1].s_m < s_m {
            k += 1;
        }
        let (a, b) = (&self.samples[k], &self.samples[k + 1]);
        let span = b.s_m - a.s_m;
        let t = if span > 0.0 {
            ((s_m - a.s_m) / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dh = wrap_angle(b.heading_rad - a.heading_rad);
        Some(PathSample {
            s_m: a.s_m + t * span,
            point: a.point + (b.point - a.point) * t,
            heading_rad: wrap_angle(a.heading_rad + t * dh),
            curvature_per_m: a.curvature_per_m + t * (b.curvature_per_m - a.curvature_per_m),
            speed_mps: a.speed_mps + t * (b.speed_mps - a.speed_mps),
        })
    }

    /// Points of the path from arc length `from_s_m` for `horizon_m`, every `step_m`.
    pub fn upcoming(&self, from_s_m: f64, horizon_m: f64, step_m: f64) -> Vec<Point2<f64>> {
        let end = (from_s_m + horizon_m).min(self.length_m());
        let mut out = Vec::new();
        let mut s = from_s_m.max(0.0);
        let mut hint = 0;
        while s <= end {
            if let Some(p) = self.at(s, hint) {
                out.push(p.point);
                hint = self
                    .samples
                    .partition_point(|q| q.s_m < s)
                    .saturating_sub(1);
            }
            s += step_m.max(1e-3);
        }
        if let Some(p) = self.at(end, hint) {
            out.push(p.point);
        }
        out
    }
}
