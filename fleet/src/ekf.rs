//! The per-robot extended Kalman filter (paper §5, Fig. 11): prediction from wheel odometry
//! (eq. 38–39), update from vision poses (§4's output), Mahalanobis gating of outliers, and
//! measurements that arrive late applied at their capture time by replaying a bounded,
//! time-ordered history (as robot_localization's `smooth_lagged_data`).
//!
//! - State: the robot's planar pose `[x_m, y_m, yaw_rad]` in the world frame (docs/DESIGN.md:
//!   x, y in metres, yaw from +X counter-clockwise in (−π, π]), with its 3×3 covariance (m²,
//!   m·rad, rad²).
//! - Odometry: **cumulative** left/right wheel distances in metres ([`OdometryReading`]); the
//!   filter differences consecutive readings, so a lost message loses nothing.
//! - Vision: a pose with its 3×3 covariance ([`VisionPose`]), stamped with the frame's capture
//!   time.
//! - Time: `u64` nanoseconds of the physical event, always passed in; nothing here reads a clock.
//!
//! Events are kept in stamp order (odometry before vision at equal stamps); one that arrives
//! out of order is inserted at its place and every later event is re-applied from the snapshot
//! before it, so the estimate does not depend on arrival order. Between odometry readings the
//! filter extrapolates the wheels at their last measured speeds (a vision frame captured 5 ms
//! after the last encoder read is applied at its own time); the next reading then contributes
//! only the remainder.
//!
//! The pure steps [`odometry_step`] and [`vision_update`] are public for tests and tools.
//!
//! The code, by subject: `config` (the noise model, gates and history bounds, and the errors),
//! `measurement` (what goes in and comes out), `step` (the filter's maths: the prediction and
//! update steps with their Jacobians and the gate), `transition` (one event applied to the
//! filter's state); this module keeps the time-ordered history and replays late events.

mod config;
mod measurement;
mod step;
mod transition;

use std::collections::VecDeque;

use nalgebra::Vector3;
use schemas::geometry::wrap_angle;
use schemas::messages::LocalizationMode;

pub use config::{
    CHI2_3DOF_P999, DEFAULT_DRIFT_VARIANCE_PER_M, DEFAULT_HISTORY_NS, DEFAULT_MAX_HISTORY_EVENTS,
    DEFAULT_MAX_PLAUSIBLE_WHEEL_SPEED_MPS, DEFAULT_REINIT_AFTER_REJECTIONS,
    DEFAULT_TURN_VARIANCE_PER_RAD, DEFAULT_UNMODELLED_ACCEL_MPS2, DEFAULT_VISION_TIMEOUT_NS,
    DEFAULT_WHEEL_VARIANCE_PER_M, EkfConfig, EkfError, MIN_WHEEL_BASE_M,
};
pub use measurement::{
    EkfEstimate, OdometryOutcome, OdometryReading, OdometryStatus, VisionOutcome, VisionPose,
    VisionStatus,
};
pub use step::{UpdateStep, odometry_step, vision_update};

use config::NS_PER_S;
use measurement::check_covariance;
use transition::{Event, Outcome, Snapshot, apply};

#[derive(Debug, Clone)]
struct Entry {
    event: Event,
    after: Snapshot,
}

/// The filter of one robot, with its history. See the module docs.
#[derive(Debug, Clone)]
pub struct RobotEkf {
    config: EkfConfig,
    /// State before the oldest entry of `history`.
    base: Snapshot,
    history: VecDeque<Entry>,
    rejected_total: u64,
    replays_total: u64,
}

impl RobotEkf {
    /// A filter with no pose yet.
    pub fn new(config: EkfConfig) -> Result<Self, EkfError> {
        config.validate()?;
        Ok(Self {
            config,
            base: Snapshot::EMPTY,
            history: VecDeque::new(),
            rejected_total: 0,
            replays_total: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EkfConfig {
        &self.config
    }

    fn current(&self) -> &Snapshot {
        self.history.back().map_or(&self.base, |e| &e.after)
    }

    /// The current estimate (at the newest event's time), if the filter has a pose.
    pub fn estimate(&self) -> Option<EkfEstimate> {
        let s = self.current();
        s.est.map(|(pose, cov)| EkfEstimate {
            stamp_ns: s.stamp_ns,
            pose,
            cov,
        })
    }

    /// Where the estimate comes from at time `now_ns`: no pose yet, vision (an accepted vision
    /// pose within `vision_timeout_ns`), or odometry only.
    pub fn mode(&self, now_ns: u64) -> LocalizationMode {
        let s = self.current();
        match (s.est, s.last_vision_ns) {
            (None, _) => LocalizationMode::Uninitialized,
            (Some(_), Some(t)) if now_ns.saturating_sub(t) <= self.config.vision_timeout_ns => {
                LocalizationMode::Vision
            }
            _ => LocalizationMode::OdometryOnly,
        }
    }

    /// Stamp of the last accepted vision pose.
    pub fn last_vision_ns(&self) -> Option<u64> {
        self.current().last_vision_ns
    }

    /// Vision poses gated out since the start (counting each arrival once, not replays).
    pub fn rejected_total(&self) -> u64 {
        self.rejected_total
    }

    /// Late events that caused a replay since the start.
    pub fn replays_total(&self) -> u64 {
        self.replays_total
    }

    /// Events held in the history.
    pub fn history_len(&self) -> usize {
        self.history.len()
    }

    /// Starts (or restarts) the filter from a known pose, e.g. the mission's start pose. Clears
    /// the history.
    pub fn initialize(&mut self, at: &EkfEstimate) -> Result<(), EkfError> {
        if !at.pose.iter().all(|v| v.is_finite()) {
            return Err(EkfError::NotFinite {
                what: "initial pose",
            });
        }
        check_covariance(&at.cov, "initial covariance")?;
        let mut pose = at.pose;
        pose.z = wrap_angle(pose.z);
        let prev = *self.current();
        self.history.clear();
        self.base = Snapshot {
            est: Some((pose, at.cov)),
            stamp_ns: at.stamp_ns,
            wheels: None,
            last_real: None,
            wheel_speed_mps: None,
            last_vision_ns: prev.last_vision_ns,
            consecutive_rejections: 0,
        };
        Ok(())
    }

    /// Takes a cumulative odometry reading.
    pub fn add_odometry(&mut self, reading: OdometryReading) -> Result<OdometryOutcome, EkfError> {
        if !reading.left_m.is_finite() || !reading.right_m.is_finite() {
            return Err(EkfError::NotFinite {
                what: "odometry wheel distance",
            });
        }
        let first = self
            .history
            .partition_point(|e| e.event.stamp_ns() < reading.stamp_ns);
        let dup = self
            .history
            .range(first..)
            .take_while(|e| e.event.stamp_ns() == reading.stamp_ns)
            .any(|e| e.event == Event::Odometry(reading));
        if dup {
            return Ok(OdometryOutcome {
                status: OdometryStatus::Duplicate,
                replayed: 0,
            });
        }
        let (outcome, replayed) = self.insert(Event::Odometry(reading))?;
        let status = match outcome {
            Outcome::Odometry(s) => s,
            Outcome::Vision(..) => OdometryStatus::Applied,
        };
        Ok(OdometryOutcome { status, replayed })
    }

    /// Takes a vision pose, applied at its capture time.
    pub fn add_vision(&mut self, meas: VisionPose) -> Result<VisionOutcome, EkfError> {
        meas.validate()?;
        let (outcome, replayed) = self.insert(Event::Vision(meas))?;
        let (status, mahalanobis_sq) = match outcome {
            Outcome::Vision(s, d) => (s, d),
            Outcome::Odometry(_) => (VisionStatus::Accepted, None),
        };
        if status == VisionStatus::Rejected {
            self.rejected_total += 1;
        }
        Ok(VisionOutcome {
            status,
            mahalanobis_sq,
            replayed,
        })
    }

    /// Takes a vision pose in place of the one applied at `replaces_ns`: a fix made again when
    /// more views of its instant came (docs/DESIGN.md, "Fusion"). Without one there (`None`, or
    /// it left the history) this is [`RobotEkf::add_vision`].
    pub fn replace_vision(
        &mut self,
        replaces_ns: Option<u64>,
        meas: VisionPose,
    ) -> Result<VisionOutcome, EkfError> {
        meas.validate()?;
        if let Some(old) = replaces_ns {
            self.remove_vision(old);
        }
        self.add_vision(meas)
    }

    /// Removes the vision pose applied at `stamp_ns` and re-applies every event after it.
    fn remove_vision(&mut self, stamp_ns: u64) -> bool {
        let Some(idx) = self
            .history
            .iter()
            .position(|e| matches!(e.event, Event::Vision(v) if v.stamp_ns == stamp_ns))
        else {
            return false;
        };
        self.history.remove(idx);
        let mut state = if idx == 0 {
            self.base
        } else {
            self.history[idx - 1].after
        };
        for i in idx..self.history.len() {
            let ev = self.history[i].event;
            apply(&self.config, &mut state, &ev);
            self.history[i].after = state;
        }
        true
    }

    /// The state in force at `at_ns`: after the last event at or before it.
    fn state_at(&self, at_ns: u64) -> &Snapshot {
        let idx = self
            .history
            .partition_point(|e| e.event.stamp_ns() <= at_ns);
        if idx == 0 {
            &self.base
        } else {
            &self.history[idx - 1].after
        }
    }

    /// The robot's motion between two instants as the filter's motion model has it (eq. 38–39
    /// on the wheels, measured or carried at their speeds): its pose `[x, y, θ]` at `from_ns`,
    /// and the pose the wheels take it to at `to_ns` (either may be the earlier). `None` while
    /// uninitialized or without odometry, or when the wheels' counters jumped between them (a
    /// rebased reading): no motion that can be trusted.
    pub fn motion(&self, from_ns: u64, to_ns: u64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let from = self.state_at(from_ns);
        let (pose, cov) = from.est?;
        let own = from.wheels()?;
        let start = from.wheels_at(from_ns)?;
        let (pose_from, _) =
            odometry_step(&pose, &cov, start.0 - own.0, start.1 - own.1, &self.config);
        let end = self.state_at(to_ns).wheels_at(to_ns)?;
        let (dl, dr) = (end.0 - start.0, end.1 - start.1);
        let dt = (to_ns as f64 - from_ns as f64).abs() / NS_PER_S;
        let limit = self.config.max_plausible_wheel_speed_mps * dt + 0.01;
        if dl.abs() > limit || dr.abs() > limit {
            return None;
        }
        let (pose_to, _) = odometry_step(&pose_from, &cov, dl, dr, &self.config);
        Some((pose_from, pose_to))
    }

    /// Inserts an event at its place in time and (re)applies it and everything after it.
    fn insert(&mut self, event: Event) -> Result<(Outcome, usize), EkfError> {
        let key = (event.stamp_ns(), event.rank());
        if key.0 < self.base.stamp_ns {
            return Err(EkfError::TooLate {
                stamp_ns: key.0,
                oldest_ns: self.base.stamp_ns,
                history_ns: self.config.history_ns,
            });
        }
        // Index of the first entry strictly after the new one (equal keys keep arrival order).
        let idx = self
            .history
            .partition_point(|e| (e.event.stamp_ns(), e.event.rank()) <= key);
        let mut state = if idx == 0 {
            self.base
        } else {
            self.history[idx - 1].after
        };
        let outcome = apply(&self.config, &mut state, &event);
        self.history.insert(
            idx,
            Entry {
                event,
                after: state,
            },
        );
        let replayed = self.history.len() - idx - 1;
        if replayed > 0 {
            self.replays_total += 1;
        }
        for i in idx + 1..self.history.len() {
            let ev = self.history[i].event;
            apply(&self.config, &mut state, &ev);
            self.history[i].after = state;
        }
        self.trim();
        Ok((outcome, replayed))
    }

    fn trim(&mut self) {
        let newest = self.history.back().map_or(0, |e| e.event.stamp_ns());
        let horizon = newest.saturating_sub(self.config.history_ns);
        while self.history.len() > self.config.max_history_events
            || self
                .history
                .front()
                .is_some_and(|e| e.event.stamp_ns() < horizon)
        {
            match self.history.pop_front() {
                Some(e) => self.base = e.after,
                None => break,
            }
        }
    }

    /// The pose and covariance predicted at `at_ns` (≥ the estimate's time), extrapolating the
    /// wheels at their last measured speeds, with the odometry noise of that motion plus an
    /// unmodelled acceleration. For the edges' window of interest.
    pub fn predict(&self, at_ns: u64) -> Result<EkfEstimate, EkfError> {
        let s = self.current();
        let (pose, cov) = s.est.ok_or(EkfError::Uninitialized)?;
        if at_ns < s.stamp_ns {
            return Err(EkfError::PredictInPast {
                at_ns,
                state_ns: s.stamp_ns,
            });
        }
        let dt = (at_ns - s.stamp_ns) as f64 / NS_PER_S;
        let (vl, vr) = s.wheel_speed_mps.unwrap_or((0.0, 0.0));
        let (p, mut c) = odometry_step(&pose, &cov, vl * dt, vr * dt, &self.config);
        let sigma_pos = 0.5 * self.config.unmodelled_accel_mps2 * dt * dt;
        let sigma_yaw = self.config.unmodelled_accel_mps2 * dt * dt / self.config.wheel_base_m;
        c[(0, 0)] += sigma_pos * sigma_pos;
        c[(1, 1)] += sigma_pos * sigma_pos;
        c[(2, 2)] += sigma_yaw * sigma_yaw;
        Ok(EkfEstimate {
            stamp_ns: at_ns,
            pose: p,
            cov: c,
        })
    }
}
