//! Maps shared by the fleet's integration tests.

use fleet::plan::{Map, Region, RegionKind};
use nalgebra::Point2;

/// Two 3 × 3 m rooms, x ∈ [0, 3] and [7, 10], joined by a 4 m × 0.8 m passage at
/// y ∈ [1.1, 1.9]: two robots of 0.25 m radius cannot pass in it.
pub fn rooms_and_passage() -> Map {
    Map::new(vec![
        Region::rectangle(
            RegionKind::Free,
            Point2::new(0.0, 0.0),
            Point2::new(3.0, 3.0),
        ),
        Region::rectangle(
            RegionKind::Free,
            Point2::new(3.0, 1.1),
            Point2::new(7.0, 1.9),
        ),
        Region::rectangle(
            RegionKind::Free,
            Point2::new(7.0, 0.0),
            Point2::new(10.0, 3.0),
        ),
    ])
    .expect("a valid map")
}
