//! The tracking law: from the estimated pose and the path, the wheel speeds (V_L, V_R) for the
//! next control period (paper eq. 37–40, with feedback on the pose error).
//!
//! The paper computes the speeds that carry the robot from its pose to the next pose of the
//! path in one period t_m (eq. 40, the inverse of the odometry integration eq. 39): open loop,
//! so an error is never corrected, only not made worse. Here the next pose comes from a
//! Kanayama law (Kanayama et al., "A stable tracking control method for an autonomous mobile
//! robot", ICRA 1990) on the error to the nearest point of the path, expressed in the robot
//! frame (e_x forward, e_y left, e_θ = θ_ref − θ):
//!
//! v = v_ref·cos e_θ + k_x·e_x,  ω = ω_ref + v_ref·(k_y·e_y + k_θ·sin e_θ),  ω_ref = κ_ref·v_ref,
//!
//! then (v, ω) → (V_L, V_R) by eq. 40 with ΔD = v·t_m, Δθ = ω·t_m; both wheels are scaled
//! together to the speed limit (keeping the curvature) and each is rate-limited by the
//! acceleration limit. The robot turns in place first when it faces away from the path
//! (|e_θ| > [`PathFollowerConfig::turn_in_place_rad`]), stops on the goal within
//! [`PathFollowerConfig::goal_tolerance_m`] along its heading, then turns in place to the final
//! heading if the mission asked for one.
//!
//! Units: metres, radians, m/s, rad/s, seconds; world frame (docs/DESIGN.md).

use std::f64::consts::PI;

use nalgebra::{Point2, Vector3};
use schemas::geometry::wrap_angle;

use super::profile::Path;

/// Kanayama's gains, from the paper cited above (§5: K_x = 10 s⁻¹, K_y = 64 m⁻², K_θ = 16 m⁻¹
/// is their example; K_θ = 2√K_y is critically damped). K_x is lowered to 2 s⁻¹: at a 20 Hz
/// control rate k_x·t_m must stay well below 1.
pub const DEFAULT_K_X_PER_S: f64 = 2.0;
/// See [`DEFAULT_K_X_PER_S`].
pub const DEFAULT_K_Y_PER_M2: f64 = 64.0;
/// See [`DEFAULT_K_X_PER_S`].
pub const DEFAULT_K_THETA_PER_M: f64 = 16.0;

/// Default goal tolerance along the heading, metres (the guidance target: waypoints within a
/// few mm).
pub const DEFAULT_GOAL_TOLERANCE_M: f64 = 0.002;

/// Default final-heading tolerance, radians (0.5°).
pub const DEFAULT_HEADING_TOLERANCE_RAD: f64 = 0.5 * PI / 180.0;

/// Default slowest reference speed before the goal, m/s: the backward pass of the profile
/// reaches zero only at the goal, so without a floor the robot would creep forever.
pub const DEFAULT_CREEP_SPEED_MPS: f64 = 0.02;

/// Default heading error beyond which the robot turns in place before driving, radians (60°).
pub const DEFAULT_TURN_IN_PLACE_RAD: f64 = PI / 3.0;

/// Default gain of turns in place, 1/s.
pub const DEFAULT_TURN_GAIN_PER_S: f64 = 2.0;

/// Default slowest turn in place, rad/s (one 20 Hz period then turns 5 mrad, under the
/// heading tolerance).
pub const DEFAULT_MIN_TURN_RATE_RADPS: f64 = 0.1;

/// Default distance from the path beyond which the path follower asks for a new plan, metres.
pub const DEFAULT_REPLAN_DISTANCE_M: f64 = 0.25;

/// How far ahead of the last progress point the nearest-point search looks, metres.
const SEARCH_AHEAD_M: f64 = 1.0;
/// How far behind it looks, metres.
const SEARCH_BEHIND_M: f64 = 0.1;

/// Limits and gains of the path follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathFollowerConfig {
    /// Distance between the wheels B, metres.
    pub wheel_base_m: f64,
    /// Largest wheel ground speed, m/s.
    pub max_wheel_speed_mps: f64,
    /// Largest change of a wheel's speed per second, m/s².
    pub max_wheel_accel_mps2: f64,
    /// Along-track gain, 1/s.
    pub k_x_per_s: f64,
    /// Cross-track gain, 1/m².
    pub k_y_per_m2: f64,
    /// Heading gain, 1/m.
    pub k_theta_per_m: f64,
    /// Goal reached when the along-heading error is below this, metres.
    pub goal_tolerance_m: f64,
    /// Final heading reached when within this, radians.
    pub heading_tolerance_rad: f64,
    /// Reference speed floor before the goal, m/s.
    pub creep_speed_mps: f64,
    /// Turn in place when the heading error exceeds this, radians.
    pub turn_in_place_rad: f64,
    /// Gain of turns in place, 1/s.
    pub turn_gain_per_s: f64,
    /// Slowest turn in place, rad/s.
    pub min_turn_rate_radps: f64,
    /// Ask for a new plan beyond this distance from the path, metres.
    pub replan_distance_m: f64,
}

impl PathFollowerConfig {
    /// Defaults for a robot's wheel base and limits.
    pub fn new(wheel_base_m: f64, max_wheel_speed_mps: f64, max_wheel_accel_mps2: f64) -> Self {
        Self {
            wheel_base_m,
            max_wheel_speed_mps,
            max_wheel_accel_mps2,
            k_x_per_s: DEFAULT_K_X_PER_S,
            k_y_per_m2: DEFAULT_K_Y_PER_M2,
            k_theta_per_m: DEFAULT_K_THETA_PER_M,
            goal_tolerance_m: DEFAULT_GOAL_TOLERANCE_M,
            heading_tolerance_rad: DEFAULT_HEADING_TOLERANCE_RAD,
            creep_speed_mps: DEFAULT_CREEP_SPEED_MPS,
            turn_in_place_rad: DEFAULT_TURN_IN_PLACE_RAD,
            turn_gain_per_s: DEFAULT_TURN_GAIN_PER_S,
            min_turn_rate_radps: DEFAULT_MIN_TURN_RATE_RADPS,
            replan_distance_m: DEFAULT_REPLAN_DISTANCE_M,
        }
    }
}

/// Paper eq. 37 inverted (and eq. 40 with ΔD = v·t_m, Δθ = ω·t_m): wheel speeds (V_L, V_R)
/// for a forward speed `v_mps` and a turn rate `omega_radps`.
pub fn wheel_speeds(v_mps: f64, omega_radps: f64, wheel_base_m: f64) -> (f64, f64) {
    let half = 0.5 * wheel_base_m * omega_radps;
    (v_mps - half, v_mps + half)
}

/// Paper eq. 40: the wheel speeds (V_L, V_R) that take the robot from pose `from` to pose `to`
/// (`[x, y, θ]`) in `t_m_s` seconds, inverting eq. 39. ΔD is the step projected on the mean
/// heading, which equals the paper's ΔX / cos((θ_k + θ_{k−1})/2) whenever the step follows
/// eq. 39 and, unlike it, is defined at headings of ±90°.
pub fn wheel_speeds_for_step(
    from: &Vector3<f64>,
    to: &Vector3<f64>,
    t_m_s: f64,
    wheel_base_m: f64,
) -> (f64, f64) {
    let dth = wrap_angle(to.z - from.z);
    let mid = from.z + 0.5 * dth;
    let dd = (to.x - from.x) * mid.cos() + (to.y - from.y) * mid.sin();
    let a = dd / t_m_s;
    let b = wheel_base_m * dth / (2.0 * t_m_s);
    (a - b, a + b)
}

/// What the path follower is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackPhase {
    /// Turning in place to face along the path.
    TurnToPath,
    /// Following the path.
    Following,
    /// On the goal, turning in place to the final heading.
    FinalTurn,
    /// Done: wheels stopped.
    Arrived,
}

/// One control output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackCommand {
    /// Left wheel speed V_L, m/s.
    pub v_left_mps: f64,
    /// Right wheel speed V_R, m/s.
    pub v_right_mps: f64,
    /// What the path follower is doing.
    pub phase: TrackPhase,
    /// Distance from the path (nearest point), metres.
    pub off_path_m: f64,
    /// Signed cross-track error e_y (path point left of the robot > 0), metres.
    pub cross_track_m: f64,
    /// Heading error e_θ, radians.
    pub heading_error_rad: f64,
    /// Arc length from the nearest point to the goal, metres.
    pub remaining_m: f64,
    /// The robot is further than [`PathFollowerConfig::replan_distance_m`] from the path.
    pub needs_replan: bool,
}

/// Follows one path. See the module docs.
#[derive(Debug, Clone)]
pub struct PathFollower {
    config: PathFollowerConfig,
    path: Path,
    progress: usize,
    last: (f64, f64),
    phase: TrackPhase,
    limit_m: Option<f64>,
}

/// Share of the wheels' acceleration limit used to stop at a hold point.
const HOLD_DECEL_SHARE: f64 = 0.8;

impl PathFollower {
    /// A path follower on `path`, the wheels currently at `current_wheels_mps` (V_L, V_R).
    pub fn new(config: PathFollowerConfig, path: Path, current_wheels_mps: (f64, f64)) -> Self {
        Self {
            config,
            path,
            progress: 0,
            last: current_wheels_mps,
            phase: TrackPhase::Following,
            limit_m: None,
        }
    }

    /// Stop at arc length `limit_m` and wait there (another robot must pass first), or go on
    /// (`None`). The reference speed is capped so that the robot can stop there within
    /// [`HOLD_DECEL_SHARE`] of its acceleration limit.
    pub fn set_limit(&mut self, limit_m: Option<f64>) {
        self.limit_m = limit_m;
    }

    /// The arc length it stops at, if told to ([`PathFollower::set_limit`]).
    pub fn limit_m(&self) -> Option<f64> {
        self.limit_m
    }

    /// The path followed.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The phase after the last step.
    pub fn phase(&self) -> TrackPhase {
        self.phase
    }

    /// Index of the path sample reached.
    pub fn progress(&self) -> usize {
        self.progress
    }

    /// The wheel speeds of the last command (V_L, V_R).
    pub fn last_wheels(&self) -> (f64, f64) {
        self.last
    }

    /// Arc length reached along the path, metres.
    pub fn progress_m(&self) -> f64 {
        self.path.samples.get(self.progress).map_or(0.0, |p| p.s_m)
    }

    /// Brings the wheels to a stop within the acceleration limit (waiting for another robot):
    /// the speeds for the next `dt_s` seconds. The path and progress are kept.
    pub fn hold(&mut self, dt_s: f64) -> (f64, f64) {
        let dv = self.config.max_wheel_accel_mps2 * dt_s.max(0.0);
        self.last = (
            self.last.0 - self.last.0.clamp(-dv, dv),
            self.last.1 - self.last.1.clamp(-dv, dv),
        );
        self.last
    }

    fn turn_rate(&self, err: f64) -> f64 {
        let c = &self.config;
        let w = c.turn_gain_per_s * err;
        let w = if w.abs() < c.min_turn_rate_radps {
            c.min_turn_rate_radps.copysign(err)
        } else {
            w
        };
        // A turn in place runs each wheel at ω·B/2.
        let w_max = 2.0 * c.max_wheel_speed_mps / c.wheel_base_m;
        w.clamp(-w_max, w_max)
    }

    /// The wheel speeds for the next `dt_s` seconds from pose `[x, y, θ]`.
    pub fn step(&mut self, pose: &Vector3<f64>, dt_s: f64) -> TrackCommand {
        let c = self.config;
        let here = Point2::new(pose.x, pose.y);
        let step_m = (self.path.length_m() / self.path.samples.len().max(1) as f64).max(1e-4);
        let from = self
            .progress
            .saturating_sub((SEARCH_BEHIND_M / step_m) as usize);
        let to = self.progress + (SEARCH_AHEAD_M / step_m) as usize + 2;
        let Some((k, s_ref, off_path_m)) = self.path.nearest(&here, from, to) else {
            return self.output(0.0, 0.0, dt_s, 0.0, 0.0, 0.0, 0.0, true);
        };
        self.progress = k;
        let Some(r) = self.path.at(s_ref, k) else {
            return self.output(0.0, 0.0, dt_s, 0.0, 0.0, 0.0, 0.0, true);
        };
        let remaining_m = (self.path.length_m() - s_ref).max(0.0);
        let (s, co) = pose.z.sin_cos();
        let (dx, dy) = (r.point.x - pose.x, r.point.y - pose.y);
        let e_x = co * dx + s * dy;
        let e_y = -s * dx + co * dy;
        let e_th = wrap_angle(r.heading_rad - pose.z);
        let at_end = remaining_m < 1e-9;
        let needs_replan = off_path_m > c.replan_distance_m;

        let (v, w) = match self.phase {
            TrackPhase::Arrived => (0.0, 0.0),
            TrackPhase::FinalTurn => {
                let err = wrap_angle(self.path.final_heading_rad.unwrap_or(pose.z) - pose.z);
                if err.abs() <= c.heading_tolerance_rad {
                    self.phase = TrackPhase::Arrived;
                    self.last = (0.0, 0.0);
                    (0.0, 0.0)
                } else {
                    (0.0, self.turn_rate(err))
                }
            }
            TrackPhase::Following | TrackPhase::TurnToPath => {
                if at_end && e_x.abs() <= c.goal_tolerance_m {
                    let wants_turn = self
                        .path
                        .final_heading_rad
                        .is_some_and(|h| wrap_angle(h - pose.z).abs() > c.heading_tolerance_rad);
                    self.phase = if wants_turn {
                        TrackPhase::FinalTurn
                    } else {
                        TrackPhase::Arrived
                    };
                    (0.0, 0.0)
                } else if !at_end && e_th.abs() > c.turn_in_place_rad {
                    self.phase = TrackPhase::TurnToPath;
                    (0.0, self.turn_rate(e_th))
                } else {
                    self.phase = TrackPhase::Following;
                    let mut v_ref = if at_end {
                        0.0
                    } else {
                        r.speed_mps.max(c.creep_speed_mps)
                    };
                    if let Some(limit) = self.limit_m {
                        let left = limit - s_ref;
                        let a = HOLD_DECEL_SHARE * c.max_wheel_accel_mps2;
                        v_ref = if left <= c.goal_tolerance_m {
                            0.0
                        } else {
                            v_ref.min((2.0 * a * left).sqrt())
                        };
                    }
                    let w_ref = r.curvature_per_m * v_ref;
                    let v = v_ref * e_th.cos() + c.k_x_per_s * e_x;
                    let w = w_ref + v_ref * (c.k_y_per_m2 * e_y + c.k_theta_per_m * e_th.sin());
                    (v, w)
                }
            }
        };
        if self.phase == TrackPhase::Arrived {
            // A stop is applied at once (as the robot agent's watchdog does).
            self.last = (0.0, 0.0);
            return TrackCommand {
                v_left_mps: 0.0,
                v_right_mps: 0.0,
                phase: TrackPhase::Arrived,
                off_path_m,
                cross_track_m: e_y,
                heading_error_rad: e_th,
                remaining_m,
                needs_replan: false,
            };
        }
        self.output(v, w, dt_s, off_path_m, e_y, e_th, remaining_m, needs_replan)
    }

    #[allow(clippy::too_many_arguments)]
    fn output(
        &mut self,
        v: f64,
        w: f64,
        dt_s: f64,
        off_path_m: f64,
        cross_track_m: f64,
        heading_error_rad: f64,
        remaining_m: f64,
        needs_replan: bool,
    ) -> TrackCommand {
        let c = self.config;
        let (mut vl, mut vr) = wheel_speeds(v, w, c.wheel_base_m);
        let peak = vl.abs().max(vr.abs());
        if peak > c.max_wheel_speed_mps {
            let k = c.max_wheel_speed_mps / peak;
            vl *= k;
            vr *= k;
        }
        let dv = c.max_wheel_accel_mps2 * dt_s.max(0.0);
        vl = vl.clamp(self.last.0 - dv, self.last.0 + dv);
        vr = vr.clamp(self.last.1 - dv, self.last.1 + dv);
        self.last = (vl, vr);
        TrackCommand {
            v_left_mps: vl,
            v_right_mps: vr,
            phase: self.phase,
            off_path_m,
            cross_track_m,
            heading_error_rad,
            remaining_m,
            needs_replan,
        }
    }
}
