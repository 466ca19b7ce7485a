//! The robot agent's logic: setpoint intake with watchdog and limits, drive backends (the
//! simulated differential drive first), odometry.

pub mod intake;
pub mod sim;
