//! The seam between the robot agent and its wheels: a [`Drive`] takes wheel-speed commands and
//! gives encoder readings. The simulated differential drive is one backend, a ROS 2 robot
//! ([`crate::ros2_drive`]) another; a local motor controller is one more, one trait away.
//!
//! Units: wheel speeds m/s at the wheel rim, distances metres (cumulative since start), times ns
//! on the agent's clock.

use schemas::geometry::Pose2;

/// Errors a drive reports.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriveError {
    #[error("drive time went backwards: {now_ns} ns after {last_ns} ns")]
    TimeBackwards { now_ns: u64, last_ns: u64 },
    #[error("drive fault: {0}")]
    Fault(String),
}

/// When the reading [`Drive::wheel_distances_m`] last returned was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadingStamp {
    /// At the step the agent just ran the drive to (a drive read on each step: the simulated
    /// drive, a local encoder): the agent stamps it with that step's time.
    Step,
    /// At this time, ns on the agent's clock: the drive's own stamp (a ROS 2 odometry header's).
    /// The agent publishes a reading once, not again while the stamp stays the same.
    At(u64),
    /// No reading yet (a remote robot that has not reported): nothing to publish.
    NotYet,
}

/// A robot's wheels.
pub trait Drive: Send + std::fmt::Debug {
    /// Command wheel speeds from now on (the drive applies its own acceleration limits).
    fn command(&mut self, v_left_mps: f64, v_right_mps: f64);
    /// Run the wheels up to `now_ns` (a simulated drive integrates; a real one reads encoders).
    fn advance_to(&mut self, now_ns: u64) -> Result<(), DriveError>;
    /// Cumulative wheel distances as the encoders measure them now, metres (a read: noisy
    /// encoders give a fresh reading each time).
    fn wheel_distances_m(&mut self) -> (f64, f64);
    /// When the reading `wheel_distances_m` last returned was taken: by default at the step.
    fn reading_stamp(&self) -> ReadingStamp {
        ReadingStamp::Step
    }
    /// Ground truth pose and wheel speeds, for simulated drives only.
    fn truth(&self) -> Option<(Pose2, f64, f64)> {
        None
    }
}

/// The simulated differential drive (paper eq. 37–39 with wheel-size error, slip, encoder
/// quantisation and noise) as a drive backend.
impl Drive for crate::sim::SimRobot {
    fn command(&mut self, v_left_mps: f64, v_right_mps: f64) {
        crate::sim::SimRobot::command(self, v_left_mps, v_right_mps);
    }

    fn advance_to(&mut self, now_ns: u64) -> Result<(), DriveError> {
        let last_ns = self.time_ns();
        if now_ns < last_ns {
            return Err(DriveError::TimeBackwards { now_ns, last_ns });
        }
        crate::sim::SimRobot::advance_to(self, now_ns);
        Ok(())
    }

    fn wheel_distances_m(&mut self) -> (f64, f64) {
        self.read_encoders()
    }

    fn truth(&self) -> Option<(Pose2, f64, f64)> {
        let t = crate::sim::SimRobot::truth(self);
        Some((t.pose, t.v_left_mps, t.v_right_mps))
    }
}
