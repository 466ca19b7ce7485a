//! The map (free space as polygons, minus obstacles) and its occupancy grid inflated by the
//! robot's radius.
//!
//! World frame, metres (docs/DESIGN.md). The free space is the union of the [`RegionKind::Free`]
//! polygons (rooms, corridors) minus the [`RegionKind::Obstacle`] polygons (furniture,
//! pillars); everything else is wall. Grid cell (i, j) covers
//! `[origin.x + i·res, origin.x + (i+1)·res) × [origin.y + j·res, origin.y + (j+1)·res)` and is
//! free when its centre is.

use nalgebra::{Point2, Vector2};

/// Finest grid resolution accepted, metres.
pub const MIN_RESOLUTION_M: f64 = 0.01;

/// Most cells a grid may have (memory bound: A* keeps 17 bytes per cell, 68 MB at the limit;
/// the paper's building at 2.5 cm is 0.4 million).
pub const MAX_CELLS: usize = 4_000_000;

/// Default extra clearance the path search keeps from walls beyond the robot's radius, metres:
/// room for the spline to bend between waypoints (it overshoots the polyline by centimetres,
/// PAPER.md §5) and for tracking errors. Narrow passages fall back to the radius.
pub const DEFAULT_PLANNING_MARGIN_M: f64 = 0.05;

/// Which inflation of the grid to consult.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layer {
    /// Occupied or within the robot's radius: the robot's centre must never be there.
    Robot,
    /// Occupied or within radius + planning margin: where the search prefers not to go.
    Preferred,
}

/// What a polygon of the map is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RegionKind {
    /// Floor the robot may drive on.
    Free,
    /// An obstacle standing on free floor.
    Obstacle,
}

/// A simple polygon, vertices in order (either orientation), world metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    /// Free floor or obstacle.
    pub kind: RegionKind,
    /// The vertices; the last joins the first.
    pub vertices: Vec<Point2<f64>>,
}

impl Region {
    /// An axis-aligned rectangle between two corners.
    pub fn rectangle(kind: RegionKind, a: Point2<f64>, b: Point2<f64>) -> Self {
        let (x0, x1) = (a.x.min(b.x), a.x.max(b.x));
        let (y0, y1) = (a.y.min(b.y), a.y.max(b.y));
        Self {
            kind,
            vertices: vec![
                Point2::new(x0, y0),
                Point2::new(x1, y0),
                Point2::new(x1, y1),
                Point2::new(x0, y1),
            ],
        }
    }

    /// Even-odd point-in-polygon test.
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        let v = &self.vertices;
        let mut inside = false;
        let mut j = v.len() - 1;
        for i in 0..v.len() {
            let (a, b) = (v[i], v[j]);
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
                if p.x < x {
                    inside = !inside;
                }
            }
            j = i;
        }
        inside
    }
}

/// Errors building a map or its grid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// A polygon with fewer than three vertices.
    #[error("map region {index} has {len} vertices, needs at least 3")]
    TooFewVertices {
        /// Index of the region.
        index: usize,
        /// Its vertex count.
        len: usize,
    },
    /// A vertex that is not finite.
    #[error("map region {index} has a vertex that is not finite")]
    NotFinite {
        /// Index of the region.
        index: usize,
    },
    /// No free region at all.
    #[error("the map has no free region")]
    NoFreeSpace,
    /// A grid parameter out of range.
    #[error("grid {field} is {value}: {reason}")]
    BadGrid {
        /// The parameter.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
}

/// The map: free polygons minus obstacle polygons.
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    regions: Vec<Region>,
    min: Point2<f64>,
    max: Point2<f64>,
}

impl Map {
    /// A map from its regions; refuses degenerate polygons and a map with no free region.
    pub fn new(regions: Vec<Region>) -> Result<Self, MapError> {
        let mut min = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut max = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut any_free = false;
        for (index, r) in regions.iter().enumerate() {
            if r.vertices.len() < 3 {
                return Err(MapError::TooFewVertices {
                    index,
                    len: r.vertices.len(),
                });
            }
            if !r
                .vertices
                .iter()
                .all(|v| v.x.is_finite() && v.y.is_finite())
            {
                return Err(MapError::NotFinite { index });
            }
            if r.kind == RegionKind::Free {
                any_free = true;
                for v in &r.vertices {
                    min = Point2::new(min.x.min(v.x), min.y.min(v.y));
                    max = Point2::new(max.x.max(v.x), max.y.max(v.y));
                }
            }
        }
        if !any_free {
            return Err(MapError::NoFreeSpace);
        }
        Ok(Self { regions, min, max })
    }

    /// The regions.
    pub fn regions(&self) -> &[Region] {
        &self.regions
    }

    /// Lower-left and upper-right corners of the free space's bounding box.
    pub fn bounds(&self) -> (Point2<f64>, Point2<f64>) {
        (self.min, self.max)
    }

    /// Whether `p` is inside the bounding box of the free space.
    pub fn within_bounds(&self, p: &Point2<f64>) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    /// Whether `p` is on free floor (in a free region and in no obstacle).
    pub fn is_free(&self, p: &Point2<f64>) -> bool {
        let mut free = false;
        for r in &self.regions {
            if r.contains(p) {
                match r.kind {
                    RegionKind::Obstacle => return false,
                    RegionKind::Free => free = true,
                }
            }
        }
        free
    }

    /// Whether `p` is inside an obstacle polygon.
    pub fn in_obstacle(&self, p: &Point2<f64>) -> bool {
        self.regions
            .iter()
            .any(|r| r.kind == RegionKind::Obstacle && r.contains(p))
    }
}

/// The occupancy grid: `occupied` (wall, obstacle, off the map) and `blocked` (occupied, or
/// closer than the robot's radius to an occupied cell).
#[derive(Debug, Clone, PartialEq)]
pub struct GridMap {
    map: Map,
    origin: Point2<f64>,
    resolution_m: f64,
    width: usize,
    height: usize,
    robot_radius_m: f64,
    occupied: Vec<bool>,
    blocked: Vec<bool>,
    preferred: Vec<bool>,
}

impl GridMap {
    /// Rasterizes `map` at `resolution_m` and inflates it by `robot_radius_m`.
    pub fn new(map: Map, resolution_m: f64, robot_radius_m: f64) -> Result<Self, MapError> {
        if !resolution_m.is_finite() || resolution_m < MIN_RESOLUTION_M {
            return Err(MapError::BadGrid {
                field: "resolution_m",
                value: resolution_m,
                reason: "must be finite and at least 0.01",
            });
        }
        if !robot_radius_m.is_finite() || robot_radius_m < 0.0 {
            return Err(MapError::BadGrid {
                field: "robot_radius_m",
                value: robot_radius_m,
                reason: "must be finite and ≥ 0",
            });
        }
        let (min, max) = map.bounds();
        // One spare cell of wall on every side so the free space is always bordered.
        let origin = Point2::new(min.x - resolution_m, min.y - resolution_m);
        let wf = ((max.x - min.x) / resolution_m).ceil() + 2.0;
        let hf = ((max.y - min.y) / resolution_m).ceil() + 2.0;
        if wf * hf > MAX_CELLS as f64 {
            return Err(MapError::BadGrid {
                field: "resolution_m",
                value: resolution_m,
                reason: "too fine for this map (over 4 million cells)",
            });
        }
        let (width, height) = (wf as usize, hf as usize);
        let mut occupied = vec![true; width * height];
        for j in 0..height {
            for i in 0..width {
                let c = Point2::new(
                    origin.x + (i as f64 + 0.5) * resolution_m,
                    origin.y + (j as f64 + 0.5) * resolution_m,
                );
                occupied[j * width + i] = !map.is_free(&c);
            }
        }
        let blocked = dilate(&occupied, width, height, robot_radius_m, resolution_m);
        let preferred = dilate(
            &occupied,
            width,
            height,
            robot_radius_m + DEFAULT_PLANNING_MARGIN_M,
            resolution_m,
        );
        Ok(Self {
            map,
            origin,
            resolution_m,
            width,
            height,
            robot_radius_m,
            occupied,
            blocked,
            preferred,
        })
    }

    /// The map it was made from.
    pub fn map(&self) -> &Map {
        &self.map
    }

    /// Cell size, metres.
    pub fn resolution_m(&self) -> f64 {
        self.resolution_m
    }

    /// The inflation radius, metres.
    pub fn robot_radius_m(&self) -> f64 {
        self.robot_radius_m
    }

    /// Grid size in cells (width, height).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The cell containing `p`, if on the grid.
    pub fn cell_of(&self, p: &Point2<f64>) -> Option<(usize, usize)> {
        let fi = (p.x - self.origin.x) / self.resolution_m;
        let fj = (p.y - self.origin.y) / self.resolution_m;
        if !(fi >= 0.0 && fj >= 0.0) {
            return None;
        }
        let (i, j) = (fi as usize, fj as usize);
        (i < self.width && j < self.height).then_some((i, j))
    }

    /// Centre of a cell, world metres.
    pub fn centre(&self, cell: (usize, usize)) -> Point2<f64> {
        Point2::new(
            self.origin.x + (cell.0 as f64 + 0.5) * self.resolution_m,
            self.origin.y + (cell.1 as f64 + 0.5) * self.resolution_m,
        )
    }

    fn index(&self, cell: (usize, usize)) -> usize {
        cell.1 * self.width + cell.0
    }

    /// Whether a cell is wall, obstacle or off the map.
    pub fn cell_occupied(&self, cell: (usize, usize)) -> bool {
        self.occupied.get(self.index(cell)).copied().unwrap_or(true)
    }

    /// Whether a cell is occupied or too close to an occupied one for the robot's centre.
    pub fn cell_blocked(&self, cell: (usize, usize)) -> bool {
        self.cell_blocked_in(cell, Layer::Robot)
    }

    /// Whether a cell is blocked in `layer`.
    pub fn cell_blocked_in(&self, cell: (usize, usize), layer: Layer) -> bool {
        let cells = match layer {
            Layer::Robot => &self.blocked,
            Layer::Preferred => &self.preferred,
        };
        cells.get(self.index(cell)).copied().unwrap_or(true)
    }

    /// Whether `p` is blocked in `layer` (off the grid counts as blocked).
    pub fn is_blocked_in(&self, p: &Point2<f64>, layer: Layer) -> bool {
        self.cell_of(p)
            .is_none_or(|c| self.cell_blocked_in(c, layer))
    }

    /// Whether the robot's centre may be at `p` (off the grid counts as blocked).
    pub fn is_blocked(&self, p: &Point2<f64>) -> bool {
        self.cell_of(p).is_none_or(|c| self.cell_blocked(c))
    }

    /// Whether `p` is occupied (off the grid counts as occupied).
    pub fn is_occupied(&self, p: &Point2<f64>) -> bool {
        self.cell_of(p).is_none_or(|c| self.cell_occupied(c))
    }

    /// Whether the straight segment a→b crosses no blocked cell (sampled every half cell).
    pub fn segment_clear(&self, a: &Point2<f64>, b: &Point2<f64>) -> bool {
        self.segment_clear_in(a, b, Layer::Robot)
    }

    /// Whether the straight segment a→b crosses no cell blocked in `layer`.
    pub fn segment_clear_in(&self, a: &Point2<f64>, b: &Point2<f64>, layer: Layer) -> bool {
        let d = b - a;
        let n = ((d.norm() / (0.5 * self.resolution_m)).ceil() as usize).max(1);
        (0..=n).all(|k| !self.is_blocked_in(&(a + d * (k as f64 / n as f64)), layer))
    }
}

/// Marks every cell whose centre is within `radius_m` + half a cell of an occupied cell's
/// centre, dilating from the border cells of the occupied space only.
fn dilate(occupied: &[bool], width: usize, height: usize, radius_m: f64, res_m: f64) -> Vec<bool> {
    let mut out = occupied.to_vec();
    if radius_m <= 0.0 {
        return out;
    }
    let reach = radius_m + 0.5 * res_m;
    let r_cells = (reach / res_m).ceil() as isize;
    let offsets: Vec<(isize, isize)> = (-r_cells..=r_cells)
        .flat_map(|dj| (-r_cells..=r_cells).map(move |di| (di, dj)))
        .filter(|&(di, dj)| (Vector2::new(di as f64, dj as f64) * res_m).norm() <= reach)
        .collect();
    let idx = |i: isize, j: isize| -> Option<usize> {
        (i >= 0 && j >= 0 && (i as usize) < width && (j as usize) < height)
            .then(|| j as usize * width + i as usize)
    };
    for j in 0..height as isize {
        for i in 0..width as isize {
            let Some(k) = idx(i, j) else { continue };
            if !occupied[k] {
                continue;
            }
            let border = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|&(di, dj)| idx(i + di, j + dj).is_some_and(|n| !occupied[n]));
            if !border {
                continue;
            }
            for &(di, dj) in &offsets {
                if let Some(n) = idx(i + di, j + dj) {
                    out[n] = true;
                }
            }
        }
    }
    out
}
