//! The simulation's streams (postcard): `lps/sim/truth/{id}` and `lps/sim/clock`.

use serde::{Deserialize, Serialize};

use super::validate::{Check, at_least, finite, id};
use crate::geometry::Pose2;

/// `lps/sim/truth/{id}`: the simulated robot's true pose, for the simulated camera and for
/// scoring. Never used by estimation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimTruth {
    /// Robot id.
    pub robot: String,
    /// Sim time of this pose, ns.
    pub stamp_ns: u64,
    /// True pose.
    pub pose: Pose2,
    /// True left wheel ground speed, m/s.
    pub v_left_mps: f64,
    /// True right wheel ground speed, m/s.
    pub v_right_mps: f64,
}

impl SimTruth {
    /// Valid id, pose and speeds.
    pub fn validate(&self) -> Check {
        id("robot", &self.robot)?;
        self.pose.validate().map_err(|e| e.within("pose"))?;
        finite("v_left_mps", self.v_left_mps)?;
        finite("v_right_mps", self.v_right_mps)
    }
}

/// `lps/sim/clock`: simulation time (ROS `use_sim_time` pattern).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimClock {
    /// Current sim time, ns.
    pub stamp_ns: u64,
    /// Sim seconds per wall second (1 = real time, 10 = accelerated, 0 = paused).
    pub time_scale: f64,
}

impl SimClock {
    /// Time scale finite and non-negative.
    pub fn validate(&self) -> Check {
        at_least("time_scale", self.time_scale, 0.0)
    }
}
