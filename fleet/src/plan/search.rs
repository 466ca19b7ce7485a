//! Shortest grid path (A*, 8-connected, octile heuristic) and its reduction to a few waypoints
//! by line-of-sight simplification. World metres; cells of a [`GridMap`].

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::Point2;

use super::map::{GridMap, Layer};

/// A path found on the grid: world points from the exact start to the exact goal, through cell
/// centres.
#[derive(Debug, Clone, PartialEq)]
pub struct GridPath {
    /// The points, start first, goal last.
    pub points: Vec<Point2<f64>>,
    /// Length along the points, metres.
    pub length_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    f: f64,
    g: f64,
    cell: usize,
}

impl Eq for Node {}

impl Ord for Node {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f, ties to the larger g (deeper first).
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| self.g.total_cmp(&other.g))
    }
}

impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

fn octile(a: (usize, usize), b: (usize, usize)) -> f64 {
    let dx = a.0.abs_diff(b.0) as f64;
    let dy = a.1.abs_diff(b.1) as f64;
    dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy)
}

/// A* from `start` to `goal` over cells unblocked in `layer`, 8-connected, no corner cutting. The start
/// may lie in the inflated margin (a robot parked near a wall): the search may leave it through
/// margin cells, but never re-enter the margin nor touch an occupied cell. `None` if the goal
/// cell is blocked, either point is off the grid, or no path exists.
pub fn astar(
    grid: &GridMap,
    start: &Point2<f64>,
    goal: &Point2<f64>,
    layer: Layer,
) -> Option<GridPath> {
    let s = grid.cell_of(start)?;
    let g = grid.cell_of(goal)?;
    if grid.cell_blocked_in(g, layer) || grid.cell_occupied(s) {
        return None;
    }
    let (w, h) = grid.size();
    let id = |c: (usize, usize)| c.1 * w + c.0;
    let cell = |k: usize| (k % w, k / w);
    let mut cost = vec![f64::INFINITY; w * h];
    let mut parent = vec![usize::MAX; w * h];
    let mut closed = vec![false; w * h];
    let mut open = BinaryHeap::new();
    cost[id(s)] = 0.0;
    open.push(Node {
        f: octile(s, g),
        g: 0.0,
        cell: id(s),
    });
    let mut found = false;
    while let Some(Node { g: gc, cell: k, .. }) = open.pop() {
        if closed[k] {
            continue;
        }
        closed[k] = true;
        let c = cell(k);
        if c == g {
            found = true;
            break;
        }
        let here_blocked = grid.cell_blocked_in(c, layer);
        for (di, dj) in [
            (1isize, 0isize),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (ni, nj) = (c.0 as isize + di, c.1 as isize + dj);
            if ni < 0 || nj < 0 || ni as usize >= w || nj as usize >= h {
                continue;
            }
            let n = (ni as usize, nj as usize);
            let passable = |q: (usize, usize)| {
                !grid.cell_occupied(q) && (!grid.cell_blocked_in(q, layer) || here_blocked)
            };
            if !passable(n) {
                continue;
            }
            if di != 0 && dj != 0 {
                let side_a = (n.0, c.1);
                let side_b = (c.0, n.1);
                if !passable(side_a) || !passable(side_b) {
                    continue;
                }
            }
            let step = if di != 0 && dj != 0 {
                std::f64::consts::SQRT_2
            } else {
                1.0
            };
            let ng = gc + step;
            let nk = id(n);
            if ng < cost[nk] {
                cost[nk] = ng;
                parent[nk] = k;
                open.push(Node {
                    f: ng + octile(n, g),
                    g: ng,
                    cell: nk,
                });
            }
        }
    }
    if !found {
        return None;
    }
    let mut cells = vec![id(g)];
    while let Some(&last) = cells.last() {
        let p = parent[last];
        if p == usize::MAX {
            break;
        }
        cells.push(p);
    }
    cells.reverse();
    let mut points = Vec::with_capacity(cells.len());
    points.push(*start);
    for &k in cells.iter().skip(1).take(cells.len().saturating_sub(2)) {
        points.push(grid.centre(cell(k)));
    }
    points.push(*goal);
    let length_m = points.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
    Some(GridPath { points, length_m })
}

/// Line-of-sight simplification: from each kept point, the farthest following point reachable
/// by a clear straight segment (scanning forward until the first blocked one). Returns the
/// indices into `points` of the kept points (first and last always kept).
pub fn simplify(grid: &GridMap, points: &[Point2<f64>], layer: Layer) -> Vec<usize> {
    if points.len() <= 2 {
        return (0..points.len()).collect();
    }
    let mut kept = vec![0];
    let mut i = 0;
    while i < points.len() - 1 {
        let mut best = i + 1;
        for j in i + 2..points.len() {
            // A start inside the margin: its first segment is allowed to leave it.
            let clear = if i == 0 && grid.is_blocked_in(&points[0], layer) {
                clear_leaving(grid, &points[0], &points[j], layer)
            } else {
                grid.segment_clear_in(&points[i], &points[j], layer)
            };
            if clear {
                best = j;
            } else {
                break;
            }
        }
        kept.push(best);
        i = best;
    }
    kept
}

/// Like [`GridMap::segment_clear`] but from a start inside the inflated margin: clear if the
/// segment touches no occupied cell and, once out of the margin, stays out.
fn clear_leaving(grid: &GridMap, a: &Point2<f64>, b: &Point2<f64>, layer: Layer) -> bool {
    let d = b - a;
    let n = ((d.norm() / (0.5 * grid.resolution_m())).ceil() as usize).max(1);
    let mut out = false;
    for k in 0..=n {
        let p = a + d * (k as f64 / n as f64);
        if grid.is_occupied(&p) {
            return false;
        }
        let blocked = grid.is_blocked_in(&p, layer);
        if out && blocked {
            return false;
        }
        out |= !blocked;
    }
    true
}
