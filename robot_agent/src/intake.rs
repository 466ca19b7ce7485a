//! The setpoint intake: a pure state machine between the wire's setpoints and the wheels.
//!
//! It accepts a [`Setpoint`] (seq, stamp, wheel speeds V_L / V_R, valid-until deadline),
//! refuses one that is for another robot, already stale (deadline passed) or out of order (seq
//! not above the last accepted), and on each control tick ([`SetpointIntake::command`]) returns
//! the wheel speeds to apply: the current setpoint's speeds clamped to the robot's speed limit
//! and rate-limited by its acceleration limit over the time since the last tick, or **zero once
//! the current setpoint's deadline has passed** (the watchdog: fleet gone, network cut).
//!
//! Units: wheel ground speeds in m/s (positive forward), accelerations in m/s², times in `u64`
//! nanoseconds passed in by the caller (host or sim clock); nothing here reads a clock.
//!
//! The watchdog stop is immediate (not rate-limited): a stop must never wait on a ramp, and the
//! drive's own braking is the physical limit.

use schemas::messages::Setpoint;

const NS_PER_S: f64 = 1.0e9;

/// A robot's wheel limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelLimits {
    /// Largest wheel ground speed, either direction, m/s.
    pub max_speed_mps: f64,
    /// Largest change of a wheel's speed per second, m/s².
    pub max_accel_mps2: f64,
}

impl WheelLimits {
    /// Both limits finite and positive.
    pub fn validate(&self) -> Result<(), IntakeError> {
        for (field, v) in [
            ("max_speed_mps", self.max_speed_mps),
            ("max_accel_mps2", self.max_accel_mps2),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(IntakeError::BadLimit { field, value: v });
            }
        }
        Ok(())
    }
}

/// Errors building an intake.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntakeError {
    /// A limit that is not a positive finite number.
    #[error("wheel limit {field} is {value}, must be finite and > 0")]
    BadLimit {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
}

/// Why a setpoint was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// Addressed to another robot.
    #[error("setpoint for robot {got:?}, this is {ours:?}")]
    WrongRobot {
        /// The setpoint's robot.
        got: String,
        /// This intake's robot.
        ours: String,
    },
    /// Its deadline has already passed.
    #[error("stale setpoint: valid until {valid_until_ns} ns, now is {now_ns} ns")]
    Stale {
        /// The setpoint's deadline.
        valid_until_ns: u64,
        /// The time it was offered.
        now_ns: u64,
    },
    /// Its seq is not above the last accepted one.
    #[error("out-of-order setpoint: seq {seq} is not above the last accepted {last_seq}")]
    OutOfOrder {
        /// The setpoint's seq.
        seq: u64,
        /// The last accepted seq.
        last_seq: u64,
    },
    /// A wheel speed that is not finite.
    #[error("setpoint wheel speed is not finite")]
    NotFinite,
}

/// Why the wheels are commanded as they are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DriveState {
    /// No setpoint accepted yet: stopped.
    Idle,
    /// Following the current setpoint.
    Following,
    /// The current setpoint's deadline passed: stopped by the watchdog.
    Watchdog,
}

/// Wheel speeds to apply now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelCommand {
    /// Left wheel ground speed, m/s.
    pub v_left_mps: f64,
    /// Right wheel ground speed, m/s.
    pub v_right_mps: f64,
    /// Why.
    pub state: DriveState,
    /// The speeds were cut to the speed or acceleration limit.
    pub limited: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Current {
    seq: u64,
    v_left_mps: f64,
    v_right_mps: f64,
    valid_until_ns: u64,
}

/// The setpoint intake of one robot. See the module docs.
#[derive(Debug, Clone)]
pub struct SetpointIntake {
    robot: String,
    limits: WheelLimits,
    current: Option<Current>,
    last_output: (f64, f64),
    last_tick_ns: Option<u64>,
    refused_total: u64,
}

impl SetpointIntake {
    /// An intake for `robot`, stopped, with no setpoint.
    pub fn new(robot: impl Into<String>, limits: WheelLimits) -> Result<Self, IntakeError> {
        limits.validate()?;
        Ok(Self {
            robot: robot.into(),
            limits,
            current: None,
            last_output: (0.0, 0.0),
            last_tick_ns: None,
            refused_total: 0,
        })
    }

    /// The limits.
    pub fn limits(&self) -> WheelLimits {
        self.limits
    }

    /// Seq of the last accepted setpoint.
    pub fn last_seq(&self) -> Option<u64> {
        self.current.map(|c| c.seq)
    }

    /// Setpoints refused since the start.
    pub fn refused_total(&self) -> u64 {
        self.refused_total
    }

    /// Offers a setpoint received at `now_ns`. Accepted, it replaces the current one; refused,
    /// nothing changes.
    pub fn offer(&mut self, sp: &Setpoint, now_ns: u64) -> Result<(), Refusal> {
        let r = self.check(sp, now_ns);
        match r {
            Ok(()) => {
                self.current = Some(Current {
                    seq: sp.seq,
                    v_left_mps: sp.v_left_mps,
                    v_right_mps: sp.v_right_mps,
                    valid_until_ns: sp.valid_until_ns,
                });
            }
            Err(_) => self.refused_total += 1,
        }
        r
    }

    fn check(&self, sp: &Setpoint, now_ns: u64) -> Result<(), Refusal> {
        if sp.robot != self.robot {
            return Err(Refusal::WrongRobot {
                got: sp.robot.clone(),
                ours: self.robot.clone(),
            });
        }
        if !sp.v_left_mps.is_finite() || !sp.v_right_mps.is_finite() {
            return Err(Refusal::NotFinite);
        }
        if let Some(c) = self.current
            && sp.seq <= c.seq
        {
            return Err(Refusal::OutOfOrder {
                seq: sp.seq,
                last_seq: c.seq,
            });
        }
        if sp.valid_until_ns <= now_ns {
            return Err(Refusal::Stale {
                valid_until_ns: sp.valid_until_ns,
                now_ns,
            });
        }
        Ok(())
    }

    /// The wheel speeds to apply at `now_ns` (call at the control rate). A `now_ns` earlier than
    /// the last tick counts as no time elapsed.
    pub fn command(&mut self, now_ns: u64) -> WheelCommand {
        let elapsed_s = self
            .last_tick_ns
            .map_or(0.0, |t| now_ns.saturating_sub(t) as f64 / NS_PER_S);
        self.last_tick_ns = Some(self.last_tick_ns.map_or(now_ns, |t| t.max(now_ns)));
        let (target, state) = match self.current {
            None => {
                self.last_output = (0.0, 0.0);
                return WheelCommand {
                    v_left_mps: 0.0,
                    v_right_mps: 0.0,
                    state: DriveState::Idle,
                    limited: false,
                };
            }
            Some(c) if now_ns >= c.valid_until_ns => {
                self.last_output = (0.0, 0.0);
                return WheelCommand {
                    v_left_mps: 0.0,
                    v_right_mps: 0.0,
                    state: DriveState::Watchdog,
                    limited: false,
                };
            }
            Some(c) => ((c.v_left_mps, c.v_right_mps), DriveState::Following),
        };
        let max_step = self.limits.max_accel_mps2 * elapsed_s;
        let vmax = self.limits.max_speed_mps;
        let mut limited = false;
        let mut limit = |target: f64, last: f64| {
            let clamped = target.clamp(-vmax, vmax);
            let stepped = clamped.clamp(last - max_step, last + max_step);
            if stepped != target {
                limited = true;
            }
            stepped
        };
        let v_left_mps = limit(target.0, self.last_output.0);
        let v_right_mps = limit(target.1, self.last_output.1);
        self.last_output = (v_left_mps, v_right_mps);
        WheelCommand {
            v_left_mps,
            v_right_mps,
            state,
            limited,
        }
    }
}
