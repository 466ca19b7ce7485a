//! Space-time reservations: which robot holds which stretch of the roadmap, when.
//!
//! A robot's plan is a chain of *steps*: step −1 is where it stands (its start's own segment)
//! until it first leaves; step k is the segment from its k-th vertex to the next, held from the
//! moment it leaves the k-th vertex until it leaves the next one (the drive and any wait at the
//! far end). Each step is written, with its interval of ticks, onto every roadmap segment that
//! comes within the clearance of it ([`Table::reserve`]); a later robot's search asks one list
//! per segment it would use ([`Table::first_conflict`]). Two steps conflict when their
//! segments come closer than the clearance, except where robots already stand too close to
//! change it: the places two robots stand in at the start never conflict with each other, and a
//! robot's first move away from one conflicts only if it comes closer than it already is.

use nalgebra::Point2;

use super::roadmap::{Roadmap, Seg, VertexKind, point_segment_m, segment_segment_m};

/// An interval that never ends.
pub const FOREVER: u32 = u32::MAX;

/// Slack under the present distance for a first move away from a robot, metres.
const AWAY_SLACK_M: f64 = 0.01;

/// One holder of a stretch: ticks `[t0, t1)`, its owner (an agent, or a parked robot after the
/// agents) and the owner's step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reservation {
    pub t0: u32,
    pub t1: u32,
    pub owner: u32,
    pub step: i32,
}

/// What a step is, for the exceptions of the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepKind {
    /// Where `owner` stands at the start (its start's own segment, or a parked robot).
    Standing(u32),
    /// `owner`'s first move, away from its start.
    Leaving(u32),
    /// Anything else.
    Other,
}

/// The kind of roadmap segment `s`.
pub fn seg_kind(map: &Roadmap, s: u32) -> StepKind {
    let seg = map.seg(s);
    match map.kind(seg.from) {
        VertexKind::Start(n) if seg.to == seg.from => StepKind::Standing(n as u32),
        VertexKind::Start(n) => StepKind::Leaving(n as u32),
        _ => StepKind::Other,
    }
}

/// Below which distance two steps conflict (`None`: never).
fn threshold(a: StepKind, ga: &Seg, b: StepKind, gb: &Seg, clearance_m: f64) -> Option<f64> {
    use StepKind::*;
    match (a, b) {
        (Standing(x), Standing(y)) if x != y => None,
        (Standing(x), Leaving(y)) if x != y => {
            Some(clearance_m.min(point_segment_m(&gb.a, &ga.a, &ga.b) - AWAY_SLACK_M))
        }
        (Leaving(x), Standing(y)) if x != y => {
            Some(clearance_m.min(point_segment_m(&ga.a, &gb.a, &gb.b) - AWAY_SLACK_M))
        }
        _ => Some(clearance_m),
    }
}

/// Whether the steps `(a, ga)` and `(b, gb)` conflict at `clearance_m`.
pub fn conflict(a: StepKind, ga: &Seg, b: StepKind, gb: &Seg, clearance_m: f64) -> bool {
    threshold(a, ga, b, gb, clearance_m)
        .is_some_and(|t| segment_segment_m(&ga.a, &ga.b, &gb.a, &gb.b) < t)
}

/// The reservations on every segment of one roadmap.
#[derive(Debug, Clone)]
pub struct Table {
    lists: Vec<Vec<Reservation>>,
    clearance_m: f64,
}

impl Table {
    pub fn new(map: &Roadmap, clearance_m: f64) -> Self {
        Self {
            lists: vec![Vec::new(); map.num_segs()],
            clearance_m,
        }
    }

    /// Writes `r`, a step over roadmap segment `seg`, onto every segment it conflicts with.
    pub fn reserve_seg(&mut self, map: &Roadmap, seg: u32, r: Reservation) {
        let Some(lattice) = map.lattice_conflicts(seg) else {
            let g = *map.seg(seg);
            self.reserve(map, seg_kind(map, seg), &g, r);
            return;
        };
        for &s in lattice {
            self.lists[s as usize].push(r);
        }
        let g = map.seg(seg);
        let reach = self.clearance_m;
        for &s in map.extra_segs() {
            let h = map.seg(s);
            if h.a.x.min(h.b.x) > g.a.x.max(g.b.x) + reach
                || h.a.x.max(h.b.x) < g.a.x.min(g.b.x) - reach
                || h.a.y.min(h.b.y) > g.a.y.max(g.b.y) + reach
                || h.a.y.max(h.b.y) < g.a.y.min(g.b.y) - reach
            {
                continue;
            }
            let other = seg_kind(map, s);
            if matches!(other, StepKind::Standing(o) | StepKind::Leaving(o) if o == r.owner) {
                continue;
            }
            if conflict(StepKind::Other, g, other, h, self.clearance_m) {
                self.lists[s as usize].push(r);
            }
        }
    }

    /// Writes `r`, a step of kind `kind` over `geometry`, onto every segment it conflicts with.
    pub fn reserve(&mut self, map: &Roadmap, kind: StepKind, geometry: &Seg, r: Reservation) {
        for s in map.segs_near(&geometry.a, &geometry.b, self.clearance_m) {
            let other = seg_kind(map, s);
            if matches!(other, StepKind::Standing(o) | StepKind::Leaving(o) if o == r.owner) {
                continue;
            }
            if conflict(kind, geometry, other, map.seg(s), self.clearance_m) {
                self.lists[s as usize].push(r);
            }
        }
    }

    /// The reservations written on segment `s`.
    pub fn on(&self, s: u32) -> &[Reservation] {
        &self.lists[s as usize]
    }

    /// The first reservation on `s` of an owner other than `me` that overlaps ticks
    /// `[t0, t1)`.
    pub fn first_conflict(&self, s: u32, t0: u32, t1: u32, me: u32) -> Option<&Reservation> {
        self.lists[s as usize]
            .iter()
            .find(|r| r.owner != me && r.t0 < t1 && t0 < r.t1)
    }
}

/// A point as a segment of no length (a parked robot's place).
pub fn point_seg(p: Point2<f64>) -> Seg {
    Seg::new(u32::MAX, u32::MAX, p, p)
}
