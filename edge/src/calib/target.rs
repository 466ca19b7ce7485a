//! The target's dots in a grey frame: bright blobs from [`crate::detect::extract_blobs`]
//! (intensity-weighted subpixel centroids, the same machinery as the beacons'), ordered as the
//! pattern by [`super::grid::order_grid`].
//!
//! Pixels raw (distorted), OpenCV's convention. A blob cut by the frame's edge is not a dot
//! centre to trust: it is left out, so a target running off the image is refused as partial.

use nalgebra::Point2;
use schemas::target::Pattern;

use super::grid::{GridError, order_grid};
use crate::detect::{BlobConfig, GrayFrame, extract_blobs};

/// The largest dot kept, px: a lab view of a 1 cm dot at 0.3 m with f ≈ 1500 px is ~50 px
/// across (~2000 px); this leaves room for blur and larger dots.
pub const MAX_DOT_AREA_PX: u32 = 20_000;

/// The pixel of each `pattern.points()` entry in `frame`.
pub fn detect_target(
    frame: &GrayFrame<'_>,
    pattern: &Pattern,
) -> Result<Vec<Point2<f64>>, GridError> {
    let config = BlobConfig {
        max_area_px: MAX_DOT_AREA_PX,
        ..BlobConfig::default()
    };
    let centres: Vec<Point2<f64>> = extract_blobs(frame, None, &config)
        .iter()
        .filter(|b| !b.touches_frame_edge)
        .map(|b| b.centroid)
        .collect();
    order_grid(pattern, &centres)
}
