//! The roadmap the fleet's planner searches: the vertices of a square lattice (spacing
//! [`DEFAULT_SPACING_M`]) on which a robot's centre may stand, joined to their eight neighbours
//! where the straight segment between them stays clear of walls and obstacles at the robot's
//! radius, plus one vertex per robot start, via point and goal joined to the lattice around it.
//!
//! A segment is one directed edge (`from` → `to`, its end points `a`, `b`), or a vertex's own
//! segment (`from == to`): where a robot waits. A start's own segment is the stretch the robot
//! needs to stop in, from where it is along its heading ([`Extra::initial_to`]). World frame,
//! metres (docs/DESIGN.md).

use nalgebra::Point2;

use crate::plan::{GridMap, Layer};

/// Lattice spacing, metres: fine enough that every passage the robots fit through has a row of
/// vertices in it, coarse enough that a re-plan of the paper's building stays in milliseconds.
pub const DEFAULT_SPACING_M: f64 = 0.2;

/// A start, via point or goal joins the lattice vertices this close to it, metres.
const CONNECT_RADIUS_M: f64 = 0.45;

/// A passage at most this many lattice rows wide is narrow: robots keep to the right in it
/// (five rows: 1 m of room for the centres, a 1.5 m corridor for robots of 0.25 m radius).
const NARROW_ROWS: usize = 5;

/// What a vertex is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VertexKind {
    /// A lattice vertex, anyone's.
    Lattice,
    /// Where agent `n` starts (only it may use the vertex).
    Start(usize),
    /// A via point or the goal of agent `n` (only it may use the vertex).
    Target(usize),
}

/// One segment. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seg {
    pub from: u32,
    pub to: u32,
    pub a: Point2<f64>,
    pub b: Point2<f64>,
    pub len_m: f64,
    /// Direction from `a` to `b`, radians (NaN for a segment of no length).
    pub heading_rad: f64,
}

impl Seg {
    /// A segment from `a` to `b` between vertices `from` and `to`.
    pub fn new(from: u32, to: u32, a: Point2<f64>, b: Point2<f64>) -> Self {
        let d = b - a;
        let len_m = d.norm();
        Self {
            from,
            to,
            a,
            b,
            len_m,
            heading_rad: if len_m > 1e-9 {
                d.y.atan2(d.x)
            } else {
                f64::NAN
            },
        }
    }
}

/// A vertex to add to the lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extra {
    pub at: Point2<f64>,
    pub kind: VertexKind,
    /// For a start: the far end of its own segment (where the robot would stop if told to now).
    pub initial_to: Option<Point2<f64>>,
}

/// The roadmap. See the module docs.
#[derive(Debug, Clone)]
pub struct Roadmap {
    points: Vec<Point2<f64>>,
    kinds: Vec<VertexKind>,
    out: Vec<Vec<u32>>,
    own: Vec<u32>,
    segs: Vec<Seg>,
    origin: Point2<f64>,
    spacing_m: f64,
    cols: usize,
    rows: usize,
    buckets: Vec<Vec<u32>>,
    /// Longest lattice segment (own segments of the lattice have no length).
    max_seg_m: f64,
    /// The segments to or from an added vertex (starts, via points, goals), own ones included:
    /// they may be longer than a lattice step, so [`Roadmap::segs_near`] tests them apart.
    extra_segs: Vec<u32>,
    /// Vertices below this are the lattice's.
    lattice_len: u32,
    /// For each lattice segment, the lattice segments closer to it than the clearance it was
    /// indexed at ([`Roadmap::index_conflicts`]); shared by the roadmaps made from this one.
    conflicts: std::sync::Arc<Vec<Vec<u32>>>,
    /// Lattice segments are those below this.
    lattice_segs: u32,
    /// Per segment: it runs through a narrow passage off its right-hand side (see
    /// [`Roadmap::keeps_left`]).
    keeps_left: Vec<bool>,
    /// Per lattice vertex: more than [`NARROW_ROWS`] rows of room across both axes (a room or a
    /// wide place, where a robot may wait without blocking a passage).
    wide: Vec<bool>,
}

/// Whether a robot can drive from `a` to `b`: nowhere inside a wall or obstacle, and clear at
/// its radius except while it is still leaving the margin it started in.
fn drivable(grid: &GridMap, a: &Point2<f64>, b: &Point2<f64>) -> bool {
    let d = b - a;
    let n = ((d.norm() / (0.5 * grid.resolution_m())).ceil() as usize).max(1);
    let mut leaving = true;
    for k in 0..=n {
        let p = a + d * (k as f64 / n as f64);
        if grid.is_occupied(&p) {
            return false;
        }
        if grid.is_blocked_in(&p, Layer::Robot) {
            if !leaving {
                return false;
            }
        } else {
            leaving = false;
        }
    }
    !leaving
}

impl Roadmap {
    /// The lattice over `grid`'s map at `spacing_m`.
    pub fn lattice(grid: &GridMap, spacing_m: f64) -> Self {
        let (lo, hi) = grid.map().bounds();
        let origin = Point2::new(lo.x + 0.5 * spacing_m, lo.y + 0.5 * spacing_m);
        let cols = (((hi.x - origin.x) / spacing_m).floor().max(0.0) as usize) + 1;
        let rows = (((hi.y - origin.y) / spacing_m).floor().max(0.0) as usize) + 1;
        let mut map = Self {
            points: Vec::new(),
            kinds: Vec::new(),
            out: Vec::new(),
            own: Vec::new(),
            segs: Vec::new(),
            origin,
            spacing_m,
            cols,
            rows,
            buckets: vec![Vec::new(); cols * rows],
            max_seg_m: 0.0,
            extra_segs: Vec::new(),
            lattice_len: 0,
            conflicts: Default::default(),
            lattice_segs: 0,
            keeps_left: Vec::new(),
            wide: Vec::new(),
        };
        let mut index = vec![u32::MAX; cols * rows];
        for j in 0..rows {
            for i in 0..cols {
                let p = Point2::new(
                    origin.x + i as f64 * spacing_m,
                    origin.y + j as f64 * spacing_m,
                );
                if !grid.is_blocked_in(&p, Layer::Robot) {
                    index[j * cols + i] = map.add_vertex(p, VertexKind::Lattice, None);
                }
            }
        }
        const NEIGHBOURS: [(isize, isize); 4] = [(1, 0), (0, 1), (1, 1), (-1, 1)];
        for j in 0..rows as isize {
            for i in 0..cols as isize {
                let u = index[j as usize * cols + i as usize];
                if u == u32::MAX {
                    continue;
                }
                for (di, dj) in NEIGHBOURS {
                    let (ni, nj) = (i + di, j + dj);
                    if ni < 0 || nj < 0 || ni as usize >= cols || nj as usize >= rows {
                        continue;
                    }
                    let v = index[nj as usize * cols + ni as usize];
                    if v != u32::MAX
                        && grid.segment_clear_in(
                            &map.points[u as usize],
                            &map.points[v as usize],
                            Layer::Robot,
                        )
                    {
                        map.join(u, v);
                    }
                }
            }
        }
        // Keep right in narrow passages: a segment whose end has a free vertex to its right
        // in a passage at most NARROW_ROWS wide across the segment's direction is marked, and
        // the search makes it a little dearer, so that two robots meeting in a corridor plan
        // on opposite sides.
        let free = |i: isize, j: isize| -> bool {
            i >= 0
                && j >= 0
                && (i as usize) < cols
                && (j as usize) < rows
                && index[j as usize * cols + i as usize] != u32::MAX
        };
        let cell = |p: &Point2<f64>| -> (isize, isize) {
            (
                ((p.x - origin.x) / spacing_m).round() as isize,
                ((p.y - origin.y) / spacing_m).round() as isize,
            )
        };
        map.lattice_len = map.points.len() as u32;
        map.lattice_segs = map.segs.len() as u32;
        map.wide = map
            .points
            .iter()
            .map(|p| {
                let (i, j) = cell(p);
                let span = |di: isize, dj: isize| -> usize {
                    let run = |sign: isize| {
                        (1..=NARROW_ROWS as isize)
                            .take_while(|&n| free(i + sign * n * di, j + sign * n * dj))
                            .count()
                    };
                    run(1) + run(-1) + 1
                };
                span(1, 0) > NARROW_ROWS && span(0, 1) > NARROW_ROWS
            })
            .collect();
        map.keeps_left = vec![false; map.segs.len()];
        for (k, seg) in map.segs.iter().enumerate() {
            if seg.from == seg.to {
                continue;
            }
            let (a, b) = (cell(&seg.a), cell(&seg.b));
            let (di, dj) = (b.0 - a.0, b.1 - a.1);
            let right = (dj, -di);
            let reach = |sign: isize| -> usize {
                (1..=NARROW_ROWS as isize)
                    .take_while(|&n| free(b.0 + sign * n * right.0, b.1 + sign * n * right.1))
                    .count()
            };
            let (r, l) = (reach(1), reach(-1));
            map.keeps_left[k] = r > 0 && r + l < NARROW_ROWS;
        }
        map
    }

    /// Works out, once, which lattice segments come closer than `clearance_m` to each other.
    /// The lattice is regular, so whether two of its segments conflict depends only on their
    /// directions and the offset between their starts: the offsets are found once per
    /// direction and looked up for every segment.
    pub fn index_conflicts(&mut self, clearance_m: f64) {
        let n = self.lattice_segs;
        let c = self.spacing_m;
        let cell = |p: &Point2<f64>| -> (isize, isize) {
            (
                ((p.x - self.origin.x) / c).round() as isize,
                ((p.y - self.origin.y) / c).round() as isize,
            )
        };
        let dir = |d: (isize, isize)| -> usize { ((d.0 + 1) * 3 + (d.1 + 1)) as usize };
        let step = |k: usize| -> (isize, isize) { (k as isize / 3 - 1, k as isize % 3 - 1) };
        // Every lattice segment by its start vertex's cell and its direction.
        let mut vertex_at = vec![u32::MAX; self.cols * self.rows];
        for v in 0..self.lattice_len {
            let (i, j) = cell(&self.points[v as usize]);
            vertex_at[j as usize * self.cols + i as usize] = v;
        }
        let mut seg_of = vec![[u32::MAX; 9]; self.lattice_len as usize];
        for s in 0..n {
            let g = &self.segs[s as usize];
            let (a, b) = (cell(&g.a), cell(&g.b));
            seg_of[g.from as usize][dir((b.0 - a.0, b.1 - a.1))] = s;
        }
        // The conflicting (offset, direction) pairs of each direction.
        let reach = (clearance_m / c).ceil() as isize + 2;
        let p = |i: isize, j: isize| Point2::new(i as f64 * c, j as f64 * c);
        let offsets: Vec<Vec<(isize, isize, usize)>> = (0..9)
            .map(|d1| {
                let (a1, b1) = (p(0, 0), p(step(d1).0, step(d1).1));
                let mut out = Vec::new();
                for di in -reach..=reach {
                    for dj in -reach..=reach {
                        for d2 in 0..9 {
                            let (sx, sy) = step(d2);
                            let (a2, b2) = (p(di, dj), p(di + sx, dj + sy));
                            if segment_segment_m(&a1, &b1, &a2, &b2) < clearance_m {
                                out.push((di, dj, d2));
                            }
                        }
                    }
                }
                out
            })
            .collect();
        let (cols, rows) = (self.cols as isize, self.rows as isize);
        let lists = (0..n)
            .map(|s| {
                let g = &self.segs[s as usize];
                let (a, b) = (cell(&g.a), cell(&g.b));
                let d1 = dir((b.0 - a.0, b.1 - a.1));
                offsets[d1]
                    .iter()
                    .filter_map(|&(di, dj, d2)| {
                        let (i, j) = (a.0 + di, a.1 + dj);
                        if i < 0 || j < 0 || i >= cols || j >= rows {
                            return None;
                        }
                        let v = vertex_at[(j * cols + i) as usize];
                        (v != u32::MAX)
                            .then(|| seg_of[v as usize][d2])
                            .filter(|&t| t != u32::MAX)
                    })
                    .collect()
            })
            .collect();
        self.conflicts = std::sync::Arc::new(lists);
    }

    /// The lattice segments closer to lattice segment `s` than the indexed clearance (`None`
    /// for a segment of an added vertex, or before [`Roadmap::index_conflicts`]).
    pub fn lattice_conflicts(&self, s: u32) -> Option<&[u32]> {
        self.conflicts.get(s as usize).map(|v| v.as_slice())
    }

    /// The segments to or from added vertices (own segments included).
    pub fn extra_segs(&self) -> &[u32] {
        &self.extra_segs
    }

    /// Whether vertex `v` is a wide place to wait in (see [`Roadmap::wide`]); an added vertex
    /// is as wide as the lattice vertex nearest to it.
    pub fn is_wide(&self, v: u32) -> bool {
        if v < self.lattice_len {
            return self.wide.get(v as usize).copied().unwrap_or(false);
        }
        let p = self.points[v as usize];
        self.vertices_near(&p, self.spacing_m)
            .into_iter()
            .filter(|&u| u < self.lattice_len)
            .min_by(|&a, &b| {
                (self.points[a as usize] - p)
                    .norm()
                    .total_cmp(&(self.points[b as usize] - p).norm())
            })
            .is_some_and(|u| self.wide[u as usize])
    }

    /// Whether segment `s` runs through a narrow passage with room to its right (lattice
    /// segments only): a robot should keep right there.
    pub fn keeps_left(&self, s: u32) -> bool {
        self.keeps_left.get(s as usize).copied().unwrap_or(false)
    }

    fn bucket_of(&self, p: &Point2<f64>) -> Option<usize> {
        let i = ((p.x - self.origin.x) / self.spacing_m).round();
        let j = ((p.y - self.origin.y) / self.spacing_m).round();
        let i = i.clamp(0.0, (self.cols - 1) as f64) as usize;
        let j = j.clamp(0.0, (self.rows - 1) as f64) as usize;
        (self.cols > 0 && self.rows > 0).then_some(j * self.cols + i)
    }

    fn add_vertex(
        &mut self,
        p: Point2<f64>,
        kind: VertexKind,
        initial_to: Option<Point2<f64>>,
    ) -> u32 {
        let v = self.points.len() as u32;
        self.points.push(p);
        self.kinds.push(kind);
        self.out.push(Vec::new());
        let b = initial_to.unwrap_or(p);
        self.own.push(self.segs.len() as u32);
        if kind != VertexKind::Lattice {
            self.extra_segs.push(self.segs.len() as u32);
        }
        let mut own = Seg::new(v, v, p, b);
        own.len_m = 0.0;
        self.segs.push(own);
        if let Some(k) = self.bucket_of(&p) {
            self.buckets[k].push(v);
        }
        v
    }

    fn add_seg(&mut self, u: u32, v: u32) {
        let (a, b) = (self.points[u as usize], self.points[v as usize]);
        let len_m = (b - a).norm();
        self.out[u as usize].push(self.segs.len() as u32);
        let extra = self.kinds[u as usize] != VertexKind::Lattice
            || self.kinds[v as usize] != VertexKind::Lattice;
        if extra {
            self.extra_segs.push(self.segs.len() as u32);
        } else {
            self.max_seg_m = self.max_seg_m.max(len_m);
        }
        self.segs.push(Seg::new(u, v, a, b));
    }

    fn join(&mut self, u: u32, v: u32) {
        self.add_seg(u, v);
        self.add_seg(v, u);
    }

    /// This roadmap with `extras` added, each joined to the vertices within reach that a robot
    /// can drive to from it (and back). Returns the new roadmap and each extra's vertex.
    pub fn with_extras(&self, grid: &GridMap, extras: &[Extra]) -> (Self, Vec<u32>) {
        let mut map = self.clone();
        let base = self.points.len() as u32;
        let ids: Vec<u32> = extras
            .iter()
            .map(|e| map.add_vertex(e.at, e.kind, e.initial_to))
            .collect();
        for (k, e) in extras.iter().enumerate() {
            let u = ids[k];
            for reach in [
                CONNECT_RADIUS_M,
                2.0 * CONNECT_RADIUS_M,
                4.0 * CONNECT_RADIUS_M,
            ] {
                let near: Vec<u32> = map
                    .vertices_near(&e.at, reach)
                    .into_iter()
                    .filter(|&v| v != u)
                    .filter(|&v| {
                        v < base
                            || matches!(
                                (e.kind, map.kinds[v as usize]),
                                (VertexKind::Start(a), VertexKind::Target(b)) if a == b
                            )
                    })
                    .collect();
                let mut joined = false;
                for v in near {
                    let q = map.points[v as usize];
                    let there = drivable(grid, &e.at, &q);
                    let back = grid.segment_clear_in(&q, &e.at, Layer::Robot);
                    if there {
                        map.add_seg(u, v);
                        joined = true;
                    }
                    if back {
                        map.add_seg(v, u);
                    }
                }
                if joined {
                    break;
                }
            }
        }
        (map, ids)
    }

    /// The vertices within `radius_m` of `p`.
    pub fn vertices_near(&self, p: &Point2<f64>, radius_m: f64) -> Vec<u32> {
        let mut out = Vec::new();
        self.for_buckets(p, p, radius_m, |v| {
            if (self.points[v as usize] - p).norm() <= radius_m {
                out.push(v);
            }
        });
        out
    }

    fn for_buckets(&self, a: &Point2<f64>, b: &Point2<f64>, reach: f64, mut f: impl FnMut(u32)) {
        if self.cols == 0 || self.rows == 0 {
            return;
        }
        let cell = |x: f64, o: f64, n: usize| -> usize {
            (((x - o) / self.spacing_m).round().max(0.0) as usize).min(n - 1)
        };
        // A vertex sits in the bucket of its nearest lattice point: half a spacing of slack.
        let r = reach + 0.75 * self.spacing_m;
        let (i0, i1) = (
            cell(a.x.min(b.x) - r, self.origin.x, self.cols),
            cell(a.x.max(b.x) + r, self.origin.x, self.cols),
        );
        let (j0, j1) = (
            cell(a.y.min(b.y) - r, self.origin.y, self.rows),
            cell(a.y.max(b.y) + r, self.origin.y, self.rows),
        );
        for j in j0..=j1 {
            for i in i0..=i1 {
                for &v in &self.buckets[j * self.cols + i] {
                    f(v);
                }
            }
        }
    }

    /// Every segment (own segments included) that may come within `reach_m` of the segment
    /// `a`–`b`: the lattice's leaving a vertex near it, and the added vertices' whose bounding
    /// box is near it (a superset; callers test the distance).
    pub fn segs_near(&self, a: &Point2<f64>, b: &Point2<f64>, reach_m: f64) -> Vec<u32> {
        let mut out = Vec::new();
        let lattice = self.lattice_len;
        self.for_buckets(a, b, reach_m + self.max_seg_m, |v| {
            if v >= lattice {
                return;
            }
            out.push(self.own[v as usize]);
            out.extend(
                self.out[v as usize]
                    .iter()
                    .filter(|&&s| self.segs[s as usize].to < lattice),
            );
        });
        let (lo_x, hi_x) = (a.x.min(b.x) - reach_m, a.x.max(b.x) + reach_m);
        let (lo_y, hi_y) = (a.y.min(b.y) - reach_m, a.y.max(b.y) + reach_m);
        out.extend(self.extra_segs.iter().filter(|&&s| {
            let g = &self.segs[s as usize];
            g.a.x.max(g.b.x) >= lo_x
                && g.a.x.min(g.b.x) <= hi_x
                && g.a.y.max(g.b.y) >= lo_y
                && g.a.y.min(g.b.y) <= hi_y
        }));
        out
    }

    pub fn point(&self, v: u32) -> Point2<f64> {
        self.points[v as usize]
    }

    pub fn kind(&self, v: u32) -> VertexKind {
        self.kinds[v as usize]
    }

    /// The segments leaving `v` (its own excluded).
    pub fn out(&self, v: u32) -> &[u32] {
        &self.out[v as usize]
    }

    /// `v`'s own segment (where a robot waits at `v`).
    pub fn own(&self, v: u32) -> u32 {
        self.own[v as usize]
    }

    pub fn seg(&self, s: u32) -> &Seg {
        &self.segs[s as usize]
    }

    pub fn num_vertices(&self) -> usize {
        self.points.len()
    }

    pub fn num_segs(&self) -> usize {
        self.segs.len()
    }
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_m(p: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let d = b - a;
    let l2 = d.norm_squared();
    if l2 < 1e-18 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&d) / l2).clamp(0.0, 1.0);
    (p - (a + d * t)).norm()
}

/// Distance between the segments `a`–`b` and `c`–`d`.
pub fn segment_segment_m(
    a: &Point2<f64>,
    b: &Point2<f64>,
    c: &Point2<f64>,
    d: &Point2<f64>,
) -> f64 {
    let cross = |o: &Point2<f64>, p: &Point2<f64>, q: &Point2<f64>| {
        (p.x - o.x) * (q.y - o.y) - (p.y - o.y) * (q.x - o.x)
    };
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return 0.0;
    }
    point_segment_m(a, c, d)
        .min(point_segment_m(b, c, d))
        .min(point_segment_m(c, a, b))
        .min(point_segment_m(d, a, b))
}
