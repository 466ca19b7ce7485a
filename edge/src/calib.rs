//! Camera calibration (paper §2.2): target detection, intrinsics, extrinsics, chaining.
