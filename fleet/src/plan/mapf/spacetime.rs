//! Space-time search of one robot against the reservations of those planned before it: safe
//! interval path planning (Phillips & Likhachev, "SIPP: Safe interval path planning for dynamic
//! environments", ICRA 2011), the search of prioritized planning without a state per tick.
//!
//! A robot holds one segment at a time: the one it last drove, at whose end it stands (or its
//! start's own segment before it first moves). Each segment's free time is a list of *safe
//! intervals* (the gaps between reservations). A state is (segment, safe interval) with the
//! earliest tick the robot can be there; from it the robot may leave for any segment out of the
//! vertex it stands at, at any tick before its own interval ends, if it can then drive that
//! segment (as many ticks as driving at the planning speed and turning onto it take) inside one
//! of that segment's safe intervals. A goal is reached in an interval that never ends. The cost
//! is the arrival time plus a tick for each segment driven on the left of a narrow passage
//! (robots keep right, so that two meeting in a corridor can pass); the heuristic is the roadmap
//! distance to the target at the planning speed (admissible: no move is faster).

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use schemas::geometry::wrap_angle;

use super::reserve::{FOREVER, Table};
use super::roadmap::{Roadmap, VertexKind};

/// How moves are timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Length of a tick, seconds.
    pub tick_s: f64,
    /// Planning speed, m/s.
    pub speed_mps: f64,
    /// Planning turn rate, rad/s.
    pub turn_radps: f64,
}

impl Timing {
    /// Ticks to turn by `turn_rad` and then drive `len_m` (at least one).
    pub fn ticks(&self, len_m: f64, turn_rad: f64) -> u32 {
        let s = len_m / self.speed_mps + turn_rad.abs() / self.turn_radps;
        ((s / self.tick_s - 1e-9).ceil().max(1.0)) as u32
    }
}

/// One hop of a found path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hop {
    /// The segment driven (the start's own segment for the first hop).
    pub seg: u32,
    /// Tick at which the robot left the previous vertex (0 for the first hop).
    pub depart: u32,
    /// Tick at which it reached the segment's end.
    pub arrive: u32,
}

/// Where a search ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Goal {
    /// At this vertex; with `settle`, able to stay there for ever.
    Vertex { v: u32, settle: bool },
    /// Anywhere out of the others' way: the agent's own start, a wide place, able to stay for
    /// ever (a robot that cannot reach its goal yet makes way for those that can).
    Aside,
}

/// Why no path was found.
#[derive(Debug, Clone, PartialEq)]
pub enum SearchFail {
    /// The target cannot be reached on the roadmap at all.
    Unreachable,
    /// Not within the budget: the owners whose reservations turned the search away, with how
    /// often.
    Blocked(BTreeMap<u32, u32>),
}

/// Every vertex's incoming segments as (from vertex, length): the roadmap run backwards, for
/// [`distances_to`].
pub fn incoming(map: &Roadmap) -> Vec<Vec<(u32, f64)>> {
    let mut into: Vec<Vec<(u32, f64)>> = vec![Vec::new(); map.num_vertices()];
    for v in 0..map.num_vertices() as u32 {
        for &s in map.out(v) {
            let seg = map.seg(s);
            into[seg.to as usize].push((v, seg.len_m));
        }
    }
    into
}

/// Roadmap distance (metres) from every vertex to `target` (Dijkstra over the segments into
/// it, `into` from [`incoming`]).
pub fn distances_to(into: &[Vec<(u32, f64)>], target: u32) -> Vec<f64> {
    let n = into.len();
    let mut dist = vec![f64::INFINITY; n];
    dist[target as usize] = 0.0;
    let mut heap = BinaryHeap::new();
    heap.push(Reverse((Key(0.0), target)));
    while let Some(Reverse((Key(d), v))) = heap.pop() {
        if d > dist[v as usize] {
            continue;
        }
        for &(u, len) in &into[v as usize] {
            let nd = d + len;
            if nd < dist[u as usize] {
                dist[u as usize] = nd;
                heap.push(Reverse((Key(nd), u)));
            }
        }
    }
    dist
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Key(f64);
impl Eq for Key {}
impl Ord for Key {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}
impl PartialOrd for Key {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}

/// The gaps between the reservations on `s` of owners other than `me`, in order.
fn safe_intervals(table: &Table, s: u32, me: u32) -> Vec<(u32, u32)> {
    let mut busy: Vec<(u32, u32)> = table
        .on(s)
        .iter()
        .filter(|r| r.owner != me)
        .map(|r| (r.t0, r.t1))
        .collect();
    busy.sort_unstable();
    let mut out = Vec::new();
    let mut from = 0u32;
    for (t0, t1) in busy {
        if t0 > from {
            out.push((from, t0));
        }
        from = from.max(t1);
        if from == FOREVER {
            return out;
        }
    }
    out.push((from, FOREVER));
    out
}

/// What driving a segment on the left of a narrow passage adds to its cost, ticks.
const KEEP_RIGHT_TICKS: u32 = 1;

#[derive(Debug, Clone, Copy)]
struct Node {
    hop: Hop,
    /// Arrival tick plus the keep-right costs on the way: what the search minimizes.
    cost: u32,
    /// End of the safe interval the robot is in at the hop's end.
    until: u32,
    parent: u32,
}

/// The search of one leg.
#[derive(Debug)]
pub struct Leg<'a> {
    pub map: &'a Roadmap,
    pub table: &'a Table,
    pub timing: Timing,
    /// The agent searched for (it may use only its own starts and targets).
    pub agent: usize,
    /// Heading to turn from at a standing start, radians.
    pub start_heading_rad: f64,
    /// Most states expanded.
    pub max_expansions: usize,
    /// Latest tick a path may reach.
    pub horizon: u32,
}

impl Leg<'_> {
    fn heading_of(&self, s: u32) -> Option<f64> {
        let h = self.map.seg(s).heading_rad;
        (!h.is_nan()).then_some(h)
    }

    /// The hops from `from` (included: the hop that brought the robot where it stands) to
    /// `goal` (`dist_m`: the roadmap distance of every vertex to the goal, for the heuristic and
    /// to skip what cannot lead there). Also returns the number of states expanded.
    pub fn search(
        &self,
        from: Hop,
        goal: Goal,
        dist_m: &[f64],
    ) -> (Result<Vec<Hop>, SearchFail>, usize) {
        let here = self.map.seg(from.seg).to;
        if !dist_m[here as usize].is_finite() {
            return (Err(SearchFail::Unreachable), 0);
        }
        let aside = goal == Goal::Aside;
        let h = |v: u32| -> u32 {
            if aside {
                return 0;
            }
            (dist_m[v as usize] / (self.timing.speed_mps * self.timing.tick_s)).floor() as u32
        };
        let (target, settle) = match goal {
            Goal::Vertex { v, settle } => (v, settle),
            Goal::Aside => (u32::MAX, true),
        };
        let done = |v: u32, until: u32| -> bool {
            if aside {
                until == FOREVER
                    && (self.map.kind(v) == VertexKind::Start(self.agent)
                        || self.map.kind(v) == VertexKind::Lattice)
                    && self.map.is_wide(v)
            } else {
                v == target && (!settle || until == FOREVER)
            }
        };
        let mut blockers: BTreeMap<u32, u32> = BTreeMap::new();
        let me = self.agent as u32;
        let mut intervals = Intervals {
            table: self.table,
            me,
            cache: vec![None; self.map.num_segs()],
        };
        let Some(&(_, until)) = intervals
            .of(from.seg)
            .iter()
            .find(|(a, b)| *a <= from.arrive && from.arrive < *b)
        else {
            if let Some(r) = self
                .table
                .first_conflict(from.seg, from.arrive, from.arrive + 1, me)
            {
                *blockers.entry(r.owner).or_default() += 1;
            }
            return (Err(SearchFail::Blocked(blockers)), 0);
        };
        let mut nodes = vec![Node {
            hop: from,
            cost: from.arrive,
            until,
            parent: u32::MAX,
        }];
        // Best arrival per (segment, interval start).
        let mut best: HashMap<(u32, u32), u32, BuildHasherDefault<PairHasher>> = HashMap::default();
        let mut open = BinaryHeap::new();
        open.push(Reverse((from.arrive + h(here), Reverse(from.arrive), 0u32)));
        let mut expansions = 0usize;
        let result = loop {
            let Some(Reverse((_, _, idx))) = open.pop() else {
                break Err(SearchFail::Blocked(blockers));
            };
            let node = nodes[idx as usize];
            let v = self.map.seg(node.hop.seg).to;
            if done(v, node.until) {
                let mut out = Vec::new();
                let mut k = idx;
                while k != u32::MAX {
                    out.push(nodes[k as usize].hop);
                    k = nodes[k as usize].parent;
                }
                out.reverse();
                break Ok(out);
            }
            if v == target
                && let Some(r) = self
                    .table
                    .first_conflict(node.hop.seg, node.until, FOREVER, me)
            {
                *blockers.entry(r.owner).or_default() += 1;
            }
            expansions += 1;
            if expansions > self.max_expansions {
                break Err(SearchFail::Blocked(blockers));
            }
            let t = node.hop.arrive;
            let facing = self
                .heading_of(node.hop.seg)
                .unwrap_or(self.start_heading_rad);
            for &s in self.map.out(v) {
                let seg = self.map.seg(s);
                match self.map.kind(seg.to) {
                    VertexKind::Start(a) | VertexKind::Target(a) if a != self.agent => continue,
                    _ => {}
                }
                if !dist_m[seg.to as usize].is_finite() {
                    continue;
                }
                let turn = self.heading_of(s).map_or(0.0, |hd| wrap_angle(hd - facing));
                let d = self.timing.ticks(seg.len_m, turn);
                let mut found = false;
                for &(c, e) in intervals.of(s) {
                    if c > node.until {
                        break;
                    }
                    let depart = t.max(c);
                    let arrive = depart.saturating_add(d);
                    if depart > node.until || arrive > e || arrive > self.horizon {
                        continue;
                    }
                    found = true;
                    let key = (s, c);
                    if best.get(&key).is_some_and(|&b| b <= arrive) {
                        continue;
                    }
                    best.insert(key, arrive);
                    let cost = node.cost
                        + (arrive - t)
                        + if self.map.keeps_left(s) {
                            KEEP_RIGHT_TICKS
                        } else {
                            0
                        };
                    nodes.push(Node {
                        hop: Hop {
                            seg: s,
                            depart,
                            arrive,
                        },
                        cost,
                        until: e,
                        parent: idx,
                    });
                    open.push(Reverse((
                        cost + h(seg.to),
                        Reverse(arrive),
                        nodes.len() as u32 - 1,
                    )));
                }
                if !found
                    && let Some(r) =
                        self.table
                            .first_conflict(s, t, node.until.saturating_add(d), me)
                {
                    *blockers.entry(r.owner).or_default() += 1;
                }
            }
        };
        (result, expansions)
    }
}

/// Ticks `[t0, t1)`.
type Span = (u32, u32);

/// Each segment's safe intervals, worked out when first asked for.
struct Intervals<'a> {
    table: &'a Table,
    /// Whose own reservations do not count.
    me: u32,
    cache: Vec<Option<Box<[Span]>>>,
}

impl Intervals<'_> {
    fn of(&mut self, s: u32) -> &[Span] {
        let (table, me) = (self.table, self.me);
        self.cache[s as usize]
            .get_or_insert_with(|| safe_intervals(table, s, me).into_boxed_slice())
    }
}

/// A hasher for pairs of small integers (multiply and rotate: the search's map needs no
/// protection from chosen keys).
#[derive(Debug, Default, Clone, Copy)]
struct PairHasher(u64);

impl Hasher for PairHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(u64::from(*b));
        }
    }
    fn write_u32(&mut self, n: u32) {
        self.write_u64(u64::from(n));
    }
    fn write_u64(&mut self, n: u64) {
        self.0 = (self.0.rotate_left(5) ^ n).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}
