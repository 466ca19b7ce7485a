//! The robot agent's logic: setpoint intake with watchdog and limits, drive backends (the
//! simulated differential drive, a ROS 2 robot), odometry.

pub mod drive;
pub mod intake;
pub mod ros2_drive;
pub mod sim;
pub mod transport;
