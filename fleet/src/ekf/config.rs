//! The filter's configuration (noise model, gates, history bounds) with its defaults and
//! their sources, and the errors of the filter.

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

pub(super) const NS_PER_S: f64 = 1.0e9;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gate_is_the_chi2_quantile() {
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        let Ok(chi2) = ChiSquared::new(3.0) else {
            panic!("χ²(3) is a distribution");
        };
        assert!((chi2.inverse_cdf(0.999) / CHI2_3DOF_P999 - 1.0).abs() < 1e-9);
    }
}
