//! Beacon detection and tagging (paper §3).
