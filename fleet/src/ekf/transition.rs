//! The filter's state between events ([`Snapshot`]) and its transition function: one odometry
//! reading or vision pose applied to it.

use nalgebra::{Matrix3, Vector3};
use schemas::geometry::wrap_angle;

use super::config::NS_PER_S;
use super::step::{UpdateStep, odometry_step, vision_update};
use super::{EkfConfig, OdometryReading, OdometryStatus, VisionPose, VisionStatus};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Event {
    Odometry(OdometryReading),
    Vision(VisionPose),
}

impl Event {
    pub(super) fn stamp_ns(&self) -> u64 {
        match self {
            Event::Odometry(o) => o.stamp_ns,
            Event::Vision(v) => v.stamp_ns,
        }
    }
    /// Order at equal stamps: odometry first.
    pub(super) fn rank(&self) -> u8 {
        match self {
            Event::Odometry(_) => 0,
            Event::Vision(_) => 1,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct WheelBase {
    stamp_ns: u64,
    left_m: f64,
    right_m: f64,
}

/// Everything the filter's future depends on: restoring one of these and re-applying the events
/// after it reproduces the filter exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Snapshot {
    /// Pose and covariance, if initialized.
    pub(super) est: Option<(Vector3<f64>, Matrix3<f64>)>,
    /// Time of the state, ns.
    pub(super) stamp_ns: u64,
    /// Wheel counters at `stamp_ns` (measured or extrapolated).
    pub(super) wheels: Option<WheelBase>,
    /// The last real reading, for wheel speeds.
    pub(super) last_real: Option<WheelBase>,
    /// Wheel speeds (left, right) from the last two real readings, m/s.
    pub(super) wheel_speed_mps: Option<(f64, f64)>,
    /// Stamp of the last accepted vision pose.
    pub(super) last_vision_ns: Option<u64>,
    pub(super) consecutive_rejections: u32,
}

impl Snapshot {
    /// The wheel counters (left, right) at `at_ns`: the last ones carried at the wheels' speeds
    /// (the motion model's extrapolation). `None` before the first odometry reading.
    pub(super) fn wheels_at(&self, at_ns: u64) -> Option<(f64, f64)> {
        let w = self.wheels?;
        let dt = (at_ns as f64 - w.stamp_ns as f64) / NS_PER_S;
        let (vl, vr) = self.wheel_speed_mps.unwrap_or((0.0, 0.0));
        Some((w.left_m + vl * dt, w.right_m + vr * dt))
    }

    /// The wheel counters (left, right) the pose is at.
    pub(super) fn wheels(&self) -> Option<(f64, f64)> {
        self.wheels.map(|w| (w.left_m, w.right_m))
    }

    pub(super) const EMPTY: Self = Self {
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
pub(super) enum Outcome {
    Odometry(OdometryStatus),
    Vision(VisionStatus, Option<f64>),
}

/// Applies one event to a snapshot (the filter's whole transition function).
pub(super) fn apply(config: &EkfConfig, s: &mut Snapshot, event: &Event) -> Outcome {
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
