//! The per-robot extended Kalman filter (paper §5): odometry prediction, vision update.
