//! The central fleet service's logic: multi-view fusion (paper §4), one EKF per robot and one
//! planner and tracking controller per robot (paper §5). Pure functions and structs over
//! nalgebra types; the Zenoh transport lives in its own module.

pub mod ekf;
pub mod grouping;
pub mod guide;
pub mod localize;
pub mod plan;
pub mod stats;
pub mod tracker;
pub mod transport;
