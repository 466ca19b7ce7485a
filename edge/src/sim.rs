//! The simulated camera: renders the frames a camera would capture from ground-truth poses.
