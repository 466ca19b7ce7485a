//! Robot pose from one, two or many cameras (paper §4).
