//! The seam between the robot agent and its wheels: a [`Drive`] takes wheel-speed commands and
//! gives encoder readings. The simulated differential drive is one backend; a real motor
//! controller is another, one trait away.
//!
//! Units: wheel speeds m/s at the wheel rim, distances metres (cumulative since start), times ns
//! on the agent's clock.

use schemas::messages::Pose2;

/// Errors a drive reports.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriveError {
    #[error("drive time went backwards: {now_ns} ns after {last_ns} ns")]
    TimeBackwards { now_ns: u64, last_ns: u64 },
    #[error("drive fault: {0}")]
    Fault(String),
}

/// A robot's wheels.
pub trait Drive: Send + std::fmt::Debug {
    /// Command wheel speeds from now on (the drive applies its own acceleration limits).
    fn command(&mut self, v_left_mps: f64, v_right_mps: f64);
    /// Run the wheels up to `now_ns` (a simulated drive integrates; a real one reads encoders).
    fn advance_to(&mut self, now_ns: u64) -> Result<(), DriveError>;
    /// Cumulative wheel distances as the encoders measure them, metres.
    fn wheel_distances_m(&self) -> (f64, f64);
    /// Ground truth pose and wheel speeds, for simulated drives only.
    fn truth(&self) -> Option<(Pose2, f64, f64)> {
        None
    }
}
