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

use std::collections::VecDeque;

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector3};
use schemas::geometry::{Pose2, wrap_angle};
use schemas::messages::{LocalizationMode, Odometry, PoseCov};

/// Mahalanobis gate for a 3-dof pose innovation: the 99.9 % quantile of χ²(3), from
/// `scipy.stats.chi2.ppf(0.999, 3)`. A correct measurement is rejected once in a thousand.
pub const CHI2_3DOF_P999: f64 = 16.266_236_196_238_13;

/// Default variance added per metre rolled by each wheel, m²/m: σ = 1 cm after 1 m. The error
/// model is Siegwart & Nourbakhsh, *Introduction to Autonomous Mobile Robots* §5.2.4
/// (σ²_wheel = k·|ΔS|); the value is a typical figure for a small indoor robot, to be fitted to
/// the drive's measured odometry error.
pub const DEFAULT_WHEEL_VARIANCE_PER_M: f64 = 1.0e-4;

/// Default yaw variance added per radian turned, rad²/rad (slip when turning in place; same
/// source and status as [`DEFAULT_WHEEL_VARIANCE_PER_M`]).
pub const DEFAULT_TURN_VARIANCE_PER_RAD: f64 = 1.0e-4;

/// Default yaw variance added per metre driven, rad²/m (an uncertain wheel base or unequal
/// wheel radii bend a straight path; same source and status).
pub const DEFAULT_DRIFT_VARIANCE_PER_M: f64 = 2.0e-5;

/// Default unmodelled acceleration for predictions ahead of the last odometry, m/s²: the robot
/// may change speed at up to this rate. A typical acceleration limit of a small indoor robot.
pub const DEFAULT_UNMODELLED_ACCEL_MPS2: f64 = 1.0;

/// Default time without an accepted vision update after which the robot counts as
/// odometry-only, ns: 0.5 s, fifteen frames at 30 Hz.
pub const DEFAULT_VISION_TIMEOUT_NS: u64 = 500_000_000;

/// Default span of history kept for late measurements, ns: 1 s, five times the 200 ms lag the
/// live-system tests delay observations by.
pub const DEFAULT_HISTORY_NS: u64 = 1_000_000_000;

/// Default bound on the number of events kept, whatever their span (memory bound: 1 s of
/// 100 Hz odometry and 4 cameras at 30 Hz is about 220).
pub const DEFAULT_MAX_HISTORY_EVENTS: usize = 2_048;

/// Default wheel speed above which an odometry increment is taken for an agent restart (its
/// cumulative counters went back to zero) rather than motion, m/s: twice any robot's top speed.
pub const DEFAULT_MAX_PLAUSIBLE_WHEEL_SPEED_MPS: f64 = 4.0;

/// Default number of consecutive gated-out vision poses after which the filter re-initializes
/// from the vision pose (the estimate, not the cameras, is then presumed lost: a robot lifted
/// and moved by hand).
pub const DEFAULT_REINIT_AFTER_REJECTIONS: u32 = 15;

/// Smallest wheel base accepted, metres (below, eq. 38's Δθ = ΔS/B blows up).
pub const MIN_WHEEL_BASE_M: f64 = 0.01;

const NS_PER_S: f64 = 1.0e9;

/// Errors of the filter: bad configuration or bad input, each naming what was wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EkfError {
    /// A configuration field out of range.
    #[error("EKF configuration: {field} {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A measurement with a non-finite number.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which value.
        what: &'static str,
    },
    /// A covariance that is not symmetric positive definite.
    #[error("{what} is not a symmetric positive-definite covariance")]
    BadCovariance {
        /// Which covariance.
        what: &'static str,
    },
    /// A measurement older than the history the filter keeps.
    #[error(
        "measurement at {stamp_ns} ns is older than the oldest kept state ({oldest_ns} ns); \
         history is {history_ns} ns"
    )]
    TooLate {
        /// The measurement's stamp.
        stamp_ns: u64,
        /// The oldest time the filter can still replay from.
        oldest_ns: u64,
        /// The configured history span.
        history_ns: u64,
    },
    /// A prediction asked for before the filter has a pose.
    #[error("the filter has no pose yet (no vision pose received)")]
    Uninitialized,
    /// A prediction asked for a time before the current estimate.
    #[error("cannot predict back in time: asked for {at_ns} ns, the estimate is at {state_ns} ns")]
    PredictInPast {
        /// Time asked for.
        at_ns: u64,
        /// Time of the current estimate.
        state_ns: u64,
    },
}

/// Noise model, gates and history bounds. [`EkfConfig::new`] gives the defaults above for a
/// wheel base.
#[derive(Debug, Clone, PartialEq)]
pub struct EkfConfig {
    /// Distance between the wheels B (eq. 37–38), metres.
    pub wheel_base_m: f64,
    /// Variance per metre rolled, each wheel, m²/m.
    pub wheel_variance_per_m: f64,
    /// Yaw variance per radian turned, rad²/rad.
    pub turn_variance_per_rad: f64,
    /// Yaw variance per metre driven, rad²/m.
    pub drift_variance_per_m: f64,
    /// Unmodelled acceleration for predictions past the last odometry, m/s².
    pub unmodelled_accel_mps2: f64,
    /// Mahalanobis² gate on vision innovations (3 dof).
    pub gate_chi2: f64,
    /// No accepted vision for this long → odometry-only mode, ns.
    pub vision_timeout_ns: u64,
    /// History span kept behind the newest event, ns.
    pub history_ns: u64,
    /// Most events kept.
    pub max_history_events: usize,
    /// Wheel speed above which an increment is a counter reset, m/s.
    pub max_plausible_wheel_speed_mps: f64,
    /// Consecutive rejections that re-initialize from vision (0 = never).
    pub reinit_after_rejections: u32,
}

impl EkfConfig {
    /// Defaults for a robot of wheel base `wheel_base_m`.
    pub fn new(wheel_base_m: f64) -> Self {
        Self {
            wheel_base_m,
            wheel_variance_per_m: DEFAULT_WHEEL_VARIANCE_PER_M,
            turn_variance_per_rad: DEFAULT_TURN_VARIANCE_PER_RAD,
            drift_variance_per_m: DEFAULT_DRIFT_VARIANCE_PER_M,
            unmodelled_accel_mps2: DEFAULT_UNMODELLED_ACCEL_MPS2,
            gate_chi2: CHI2_3DOF_P999,
            vision_timeout_ns: DEFAULT_VISION_TIMEOUT_NS,
            history_ns: DEFAULT_HISTORY_NS,
            max_history_events: DEFAULT_MAX_HISTORY_EVENTS,
            max_plausible_wheel_speed_mps: DEFAULT_MAX_PLAUSIBLE_WHEEL_SPEED_MPS,
            reinit_after_rejections: DEFAULT_REINIT_AFTER_REJECTIONS,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), EkfError> {
        let bad = |field, reason: &str| {
            Err(EkfError::Config {
                field,
                reason: reason.to_string(),
            })
        };
        if !self.wheel_base_m.is_finite() || self.wheel_base_m < MIN_WHEEL_BASE_M {
            return bad(
                "wheel_base_m",
                &format!(
                    "is {}, must be at least {MIN_WHEEL_BASE_M}",
                    self.wheel_base_m
                ),
            );
        }
        for (field, v) in [
            ("wheel_variance_per_m", self.wheel_variance_per_m),
            ("turn_variance_per_rad", self.turn_variance_per_rad),
            ("drift_variance_per_m", self.drift_variance_per_m),
            ("unmodelled_accel_mps2", self.unmodelled_accel_mps2),
        ] {
            if !v.is_finite() || v < 0.0 {
                return bad(field, &format!("is {v}, must be finite and ≥ 0"));
            }
        }
        if !self.gate_chi2.is_finite() || self.gate_chi2 <= 0.0 {
            return bad("gate_chi2", &format!("is {}, must be > 0", self.gate_chi2));
        }
        if !self.max_plausible_wheel_speed_mps.is_finite()
            || self.max_plausible_wheel_speed_mps <= 0.0
        {
            return bad("max_plausible_wheel_speed_mps", "must be finite and > 0");
        }
        if self.max_history_events == 0 {
            return bad("max_history_events", "must be at least 1");
        }
        Ok(())
    }
}

/// A cumulative odometry reading: total distance rolled by each wheel since the agent started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryReading {
    /// Time of the encoder read, ns.
    pub stamp_ns: u64,
    /// Cumulative left wheel distance, metres.
    pub left_m: f64,
    /// Cumulative right wheel distance, metres.
    pub right_m: f64,
}

impl From<&Odometry> for OdometryReading {
    fn from(o: &Odometry) -> Self {
        Self {
            stamp_ns: o.stamp_ns,
            left_m: o.left_m,
            right_m: o.right_m,
        }
    }
}

/// A vision pose: (x, y, yaw) in the world with its covariance, at the frame's capture time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionPose {
    /// Capture time, ns.
    pub stamp_ns: u64,
    /// `[x_m, y_m, yaw_rad]`.
    pub pose: Vector3<f64>,
    /// Covariance of `pose`, rows/columns (x, y, yaw).
    pub cov: Matrix3<f64>,
}

impl VisionPose {
    /// From the wire types.
    pub fn from_wire(stamp_ns: u64, pose: &Pose2, cov: &PoseCov) -> Self {
        Self {
            stamp_ns,
            pose: Vector3::new(pose.x_m, pose.y_m, pose.yaw_rad),
            cov: cov.to_matrix(),
        }
    }

    fn validate(&self) -> Result<(), EkfError> {
        if !self.pose.iter().all(|v| v.is_finite()) {
            return Err(EkfError::NotFinite {
                what: "vision pose",
            });
        }
        check_covariance(&self.cov, "vision pose covariance")
    }
}

/// A pose estimate with its covariance at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfEstimate {
    /// Time the estimate is for, ns.
    pub stamp_ns: u64,
    /// `[x_m, y_m, yaw_rad]`, yaw in (−π, π].
    pub pose: Vector3<f64>,
    /// Covariance, rows/columns (x, y, yaw).
    pub cov: Matrix3<f64>,
}

impl EkfEstimate {
    /// As the wire's pose type.
    pub fn pose2(&self) -> Pose2 {
        Pose2 {
            x_m: self.pose.x,
            y_m: self.pose.y,
            yaw_rad: self.pose.z,
        }
    }

    /// As the wire's covariance type.
    pub fn pose_cov(&self) -> PoseCov {
        PoseCov::from_matrix(&self.cov)
    }
}

/// What happened to a vision pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VisionStatus {
    /// The filter had no pose: it starts from this one.
    Initialized,
    /// Fused.
    Accepted,
    /// Outside the Mahalanobis gate: ignored (kept in history, re-gated on replay).
    Rejected,
    /// Too many consecutive rejections: the filter restarted from this pose.
    Reinitialized,
}

/// The result of [`RobotEkf::add_vision`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionOutcome {
    /// What the filter did with it.
    pub status: VisionStatus,
    /// Squared Mahalanobis distance of the innovation, if the filter had a pose.
    pub mahalanobis_sq: Option<f64>,
    /// Events re-applied after it because it arrived late (0 when on time).
    pub replayed: usize,
}

/// What happened to an odometry reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OdometryStatus {
    /// The first reading (or the first after a reset): a baseline, no motion yet.
    Baseline,
    /// Applied as a prediction step.
    Applied,
    /// The increment was implausibly large (an agent restart): taken as a new baseline.
    Rebased,
    /// A reading with the same stamp and values as one already held: ignored.
    Duplicate,
}

/// The result of [`RobotEkf::add_odometry`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OdometryOutcome {
    /// What the filter did with it.
    pub status: OdometryStatus,
    /// Events re-applied after it because it arrived late.
    pub replayed: usize,
}

fn check_covariance(m: &Matrix3<f64>, what: &'static str) -> Result<(), EkfError> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(EkfError::NotFinite { what });
    }
    let asym = (m - m.transpose()).abs().max();
    if asym > 1e-9 * m.abs().max().max(1e-300) {
        return Err(EkfError::BadCovariance { what });
    }
    if m.cholesky().is_none() {
        return Err(EkfError::BadCovariance { what });
    }
    Ok(())
}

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

#[derive(Debug, Clone, Copy, PartialEq)]
enum Event {
    Odometry(OdometryReading),
    Vision(VisionPose),
}

impl Event {
    fn stamp_ns(&self) -> u64 {
        match self {
            Event::Odometry(o) => o.stamp_ns,
            Event::Vision(v) => v.stamp_ns,
        }
    }
    /// Order at equal stamps: odometry first.
    fn rank(&self) -> u8 {
        match self {
            Event::Odometry(_) => 0,
            Event::Vision(_) => 1,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct WheelBase {
    stamp_ns: u64,
    left_m: f64,
    right_m: f64,
}

/// Everything the filter's future depends on: restoring one of these and re-applying the events
/// after it reproduces the filter exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Snapshot {
    /// Pose and covariance, if initialized.
    est: Option<(Vector3<f64>, Matrix3<f64>)>,
    /// Time of the state, ns.
    stamp_ns: u64,
    /// Wheel counters at `stamp_ns` (measured or extrapolated).
    wheels: Option<WheelBase>,
    /// The last real reading, for wheel speeds.
    last_real: Option<WheelBase>,
    /// Wheel speeds (left, right) from the last two real readings, m/s.
    wheel_speed_mps: Option<(f64, f64)>,
    /// Stamp of the last accepted vision pose.
    last_vision_ns: Option<u64>,
    consecutive_rejections: u32,
}

impl Snapshot {
    const EMPTY: Self = Self {
        est: None,
        stamp_ns: 0,
        wheels: None,
        last_real: None,
        wheel_speed_mps: None,
        last_vision_ns: None,
        consecutive_rejections: 0,
    };
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Outcome {
    Odometry(OdometryStatus),
    Vision(VisionStatus, Option<f64>),
}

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

/// Applies one event to a snapshot (the filter's whole transition function).
fn apply(config: &EkfConfig, s: &mut Snapshot, event: &Event) -> Outcome {
    match event {
        Event::Odometry(o) => Outcome::Odometry(apply_odometry(config, s, o)),
        Event::Vision(v) => {
            let (st, d) = apply_vision(config, s, v);
            Outcome::Vision(st, d)
        }
    }
}

fn apply_odometry(config: &EkfConfig, s: &mut Snapshot, o: &OdometryReading) -> OdometryStatus {
    let reading = WheelBase {
        stamp_ns: o.stamp_ns,
        left_m: o.left_m,
        right_m: o.right_m,
    };
    let Some(base) = s.wheels else {
        s.wheels = Some(reading);
        s.last_real = Some(reading);
        s.stamp_ns = s.stamp_ns.max(o.stamp_ns);
        return OdometryStatus::Baseline;
    };
    let dl = o.left_m - base.left_m;
    let dr = o.right_m - base.right_m;
    // Plausibility over the time since the last real reading.
    let last_real = s.last_real.unwrap_or(base);
    let dt_real = o.stamp_ns.saturating_sub(last_real.stamp_ns) as f64 / NS_PER_S;
    let real_dl = o.left_m - last_real.left_m;
    let real_dr = o.right_m - last_real.right_m;
    let limit = config.max_plausible_wheel_speed_mps * dt_real + 0.01;
    if real_dl.abs() > limit || real_dr.abs() > limit {
        s.wheels = Some(reading);
        s.last_real = Some(reading);
        s.wheel_speed_mps = None;
        s.stamp_ns = s.stamp_ns.max(o.stamp_ns);
        return OdometryStatus::Rebased;
    }
    if let Some((pose, cov)) = s.est {
        s.est = Some(odometry_step(&pose, &cov, dl, dr, config));
    }
    if dt_real > 0.0 {
        s.wheel_speed_mps = Some((real_dl / dt_real, real_dr / dt_real));
    }
    s.wheels = Some(reading);
    s.last_real = Some(reading);
    s.stamp_ns = s.stamp_ns.max(o.stamp_ns);
    OdometryStatus::Applied
}

fn apply_vision(
    config: &EkfConfig,
    s: &mut Snapshot,
    v: &VisionPose,
) -> (VisionStatus, Option<f64>) {
    // Bring the state (and the wheel counters) to the capture time by extrapolating the wheels.
    if let Some(base) = s.wheels
        && v.stamp_ns > base.stamp_ns
    {
        let dt = (v.stamp_ns - base.stamp_ns) as f64 / NS_PER_S;
        let (vl, vr) = s.wheel_speed_mps.unwrap_or((0.0, 0.0));
        let (dl, dr) = (vl * dt, vr * dt);
        if let Some((pose, cov)) = s.est {
            s.est = Some(odometry_step(&pose, &cov, dl, dr, config));
        }
        s.wheels = Some(WheelBase {
            stamp_ns: v.stamp_ns,
            left_m: base.left_m + dl,
            right_m: base.right_m + dr,
        });
    }
    s.stamp_ns = s.stamp_ns.max(v.stamp_ns);
    let mut meas = v.pose;
    meas.z = wrap_angle(meas.z);
    let Some((pose, cov)) = s.est else {
        s.est = Some((meas, v.cov));
        s.last_vision_ns = Some(v.stamp_ns);
        s.consecutive_rejections = 0;
        return (VisionStatus::Initialized, None);
    };
    match vision_update(&pose, &cov, &meas, &v.cov, config.gate_chi2) {
        Ok(UpdateStep {
            mahalanobis_sq,
            updated: Some(est),
        }) => {
            s.est = Some(est);
            s.last_vision_ns = Some(v.stamp_ns);
            s.consecutive_rejections = 0;
            (VisionStatus::Accepted, Some(mahalanobis_sq))
        }
        Ok(UpdateStep {
            mahalanobis_sq,
            updated: None,
        }) => {
            s.consecutive_rejections += 1;
            if config.reinit_after_rejections > 0
                && s.consecutive_rejections >= config.reinit_after_rejections
            {
                s.est = Some((meas, v.cov));
                s.last_vision_ns = Some(v.stamp_ns);
                s.consecutive_rejections = 0;
                (VisionStatus::Reinitialized, Some(mahalanobis_sq))
            } else {
                (VisionStatus::Rejected, Some(mahalanobis_sq))
            }
        }
        // P + R not positive definite (R was checked; P is kept SPD): treat as a rejection.
        Err(_) => {
            s.consecutive_rejections += 1;
            (VisionStatus::Rejected, None)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn gate_is_the_chi2_quantile() {
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        let Ok(chi2) = ChiSquared::new(3.0) else {
            panic!("χ²(3) is a distribution");
        };
        assert!((chi2.inverse_cdf(0.999) / CHI2_3DOF_P999 - 1.0).abs() < 1e-9);
    }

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
