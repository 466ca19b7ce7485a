//! The simulated differential-drive robot: a drive backend with wheel slip and noisy encoders.
