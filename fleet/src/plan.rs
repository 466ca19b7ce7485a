//! Guidance (paper §5): map, path, cubic spline, speed profile, tracking law.
