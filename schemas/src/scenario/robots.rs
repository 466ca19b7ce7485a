//! The robots of a scenario and their missions.

use crate::beacon::BeaconDesign;
use crate::geometry::Pose2;
use crate::messages::Mission;

/// A robot of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    pub id: String,
    pub beacon: BeaconDesign,
    pub start: Pose2,
    /// Distance between the wheels' contact points, metres (nominal: what the robot believes).
    pub wheel_base_m: f64,
    /// Nominal wheel radius, metres.
    pub wheel_radius_m: f64,
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    pub odometry: OdometryErrorModel,
}

/// How the true robot differs from its nominal model, and how its encoders read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryErrorModel {
    /// True left wheel radius = nominal × (1 + this).
    pub left_radius_error: f64,
    /// True right wheel radius = nominal × (1 + this).
    pub right_radius_error: f64,
    /// True wheel base = nominal × (1 + this).
    pub wheel_base_error: f64,
    /// Slip: each wheel's ground speed is its rim speed × (1 − s), s a Gauss–Markov process
    /// of this standard deviation (relative) ...
    pub slip_sigma: f64,
    /// ... and this correlation time, seconds.
    pub slip_correlation_s: f64,
    /// Encoder resolution, ticks per wheel revolution.
    pub encoder_ticks_per_rev: u32,
    /// Encoder read noise, ticks (1σ, white, not accumulated).
    pub encoder_noise_ticks: f64,
}

impl OdometryErrorModel {
    /// A perfect robot: no error, fine encoders.
    pub fn perfect() -> Self {
        OdometryErrorModel {
            left_radius_error: 0.0,
            right_radius_error: 0.0,
            wheel_base_error: 0.0,
            slip_sigma: 0.0,
            slip_correlation_s: 0.5,
            encoder_ticks_per_rev: 1 << 20,
            encoder_noise_ticks: 0.0,
        }
    }
}

/// A mission of the scenario: a robot goes through waypoints (the last is the goal).
#[derive(Debug, Clone, PartialEq)]
pub struct MissionSpec {
    pub robot: String,
    pub waypoints: Vec<[f64; 2]>,
    pub final_heading_rad: Option<f64>,
    pub speed_mps: Option<f64>,
    /// Sim time at which the mission is sent, seconds.
    pub start_s: f64,
}

impl MissionSpec {
    /// The wire mission (`lps/robots/{id}/mission`).
    pub fn to_mission(&self, id: Option<String>) -> Mission {
        let (goal, via) = match self.waypoints.split_last() {
            Some((goal, via)) => (*goal, via.to_vec()),
            None => ([0.0, 0.0], Vec::new()),
        };
        Mission {
            goal,
            heading_rad: self.final_heading_rad,
            via,
            speed_mps: self.speed_mps,
            id,
            queue: false,
        }
    }
}
