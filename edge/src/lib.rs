//! The camera host agent's logic: frame sources (the simulated camera first), beacon detection
//! and tagging (paper §3), and camera calibration (paper §2.2). Pure functions over image
//! buffers; the Zenoh transport lives in its own module.

pub mod agent;
pub mod calib;
pub mod detect;
pub mod photon;
pub mod sim;
pub mod source;
pub mod transport;
