//! The building of a scenario: free space, walls and obstacles, and what they block.

use nalgebra::{Point2, Point3};

use crate::geometry::{Wall, boundary_crossings, point_in_polygon, segment_crossing};

/// A named polygon on the floor (x, y), metres, counter-clockwise or not.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    pub name: String,
    pub polygon: Vec<Point2<f64>>,
}

/// An obstacle: a polygon on the floor with a height. It blocks paths, and blocks a line of
/// sight that passes over it lower than its height.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    pub region: Region,
    pub height_m: f64,
}

/// The building: free space (rooms and corridors), walls and obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    /// Rooms and corridors. Their union is where robots may drive. Where two touch or
    /// overlap, they are connected (a doorway): their boundaries are walls elsewhere.
    pub free_space: Vec<Region>,
    /// Extra walls (partitions) besides the boundaries of free space.
    pub extra_walls: Vec<Wall>,
    pub obstacles: Vec<Obstacle>,
    /// Every wall segment: free-space boundaries outside other free space, and extra walls.
    pub walls: Vec<Wall>,
}

impl Map {
    /// Whether a floor point is in free space (inside a room or corridor, outside obstacles).
    pub fn is_free(&self, p: &Point2<f64>) -> bool {
        self.free_space
            .iter()
            .any(|r| point_in_polygon(p, &r.polygon))
            && !self
                .obstacles
                .iter()
                .any(|o| point_in_polygon(p, &o.region.polygon))
    }

    /// Whether the straight line between two 3D points is clear of walls (floor to ceiling)
    /// and of obstacles lower than it where it passes over them.
    pub fn line_of_sight(&self, from: &Point3<f64>, to: &Point3<f64>) -> bool {
        let (a, b) = (from.xy(), to.xy());
        if self
            .walls
            .iter()
            .any(|w| segment_crossing(&a, &b, &w.a, &w.b).is_some())
        {
            return false;
        }
        for o in &self.obstacles {
            let poly = &o.region.polygon;
            // Entering or leaving the footprint below its top: blocked. Endpoints inside it
            // (the camera or the point above the obstacle) count as a crossing at t = 0 or 1.
            let mut ts = boundary_crossings(&a, &b, poly);
            if point_in_polygon(&a, poly) {
                ts.push(0.0);
            }
            if point_in_polygon(&b, poly) {
                ts.push(1.0);
            }
            if ts.iter().any(|t| from.z + (to.z - from.z) * t < o.height_m) {
                return false;
            }
        }
        true
    }

    /// The axis-aligned bounds (min, max) of the free space.
    pub fn bounds(&self) -> Option<(Point2<f64>, Point2<f64>)> {
        let mut pts = self.free_space.iter().flat_map(|r| r.polygon.iter());
        let first = pts.next()?;
        let (mut lo, mut hi) = (*first, *first);
        for p in pts {
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        Some((lo, hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::boundary_walls;

    fn square(x0: f64, y0: f64, x1: f64, y1: f64, name: &str) -> Region {
        Region {
            name: name.into(),
            polygon: crate::geometry::tests::square(x0, y0, x1, y1),
        }
    }

    #[test]
    fn touching_room_and_corridor_open_where_they_share_an_edge() {
        let room = square(0.0, 0.0, 4.0, 4.0, "room");
        let corridor = square(4.0, 1.0, 10.0, 2.0, "corridor");
        let walls = boundary_walls(&[&room.polygon, &corridor.polygon]);
        let map = Map {
            free_space: vec![],
            extra_walls: vec![],
            obstacles: vec![],
            walls,
        };
        // Through the doorway: clear. Through the room's east wall beside it: blocked.
        assert!(map.line_of_sight(&Point3::new(2.0, 1.5, 1.0), &Point3::new(8.0, 1.5, 1.0)));
        assert!(!map.line_of_sight(&Point3::new(2.0, 3.0, 1.0), &Point3::new(8.0, 1.5, 1.0)));
    }

    #[test]
    fn low_obstacle_blocks_a_low_line_but_not_a_high_one() {
        let map = Map {
            free_space: vec![],
            extra_walls: vec![],
            obstacles: vec![Obstacle {
                region: square(1.0, -0.5, 2.0, 0.5, "table"),
                height_m: 0.8,
            }],
            walls: vec![],
        };
        assert!(!map.line_of_sight(&Point3::new(0.0, 0.0, 0.3), &Point3::new(3.0, 0.0, 0.3)));
        assert!(map.line_of_sight(&Point3::new(0.0, 0.0, 2.5), &Point3::new(3.0, 0.0, 2.0)));
    }
}
