//! Planning every robot's route together, in space and time, so that no two robots are ever
//! given conflicting places at the same time and nobody waits for ever: prioritized planning
//! with space-time reservations (Silver 2005; Erdmann & Lozano-Pérez 1987), restarted with the
//! robot that could not be planned first (Bennewitz et al., "Finding and optimizing solvable
//! priority schemes for decoupled path planning", RAS 2002), executed through the plan's
//! dependencies rather than its clock ([`schedule`]).
//!
//! - [`roadmap`]: the lattice the robots drive on, and each robot's start, via points and goal.
//! - [`reserve`]: who holds which stretch when, and when two stretches conflict.
//! - [`spacetime`]: space-time A* of one robot against those planned before it.
//! - [`schedule`]: the order of the plan as dependencies between robots' progress.
//!
//! [`plan_fleet`] takes the robots on missions ([`Agent`]) and the robots that stand still
//! ([`Parked`]: no mission, finished, or no longer answering) and returns each agent's route or
//! why it must wait. Pure: no clock, no transport; the budget is a number of expanded states.
//! World frame, metres, seconds (docs/DESIGN.md).

pub mod reserve;
pub mod roadmap;
pub mod schedule;
pub mod spacetime;

use std::collections::BTreeMap;

use nalgebra::{Point2, Vector2};

use self::reserve::{FOREVER, Reservation, StepKind, Table, point_seg};
use self::roadmap::{Extra, Roadmap, VertexKind};
use self::schedule::{Holds, Schedule};
use self::spacetime::{Goal, Hop, Leg, SearchFail, Timing, distances_to, incoming};
use super::GridMap;

pub use self::roadmap::DEFAULT_SPACING_M;

/// Default tick of the plan, seconds.
pub const DEFAULT_TICK_S: f64 = 0.2;
/// Default planning turn rate, rad/s (a turn in place at a third of the wheels' top speed).
pub const DEFAULT_TURN_RADPS: f64 = 1.0;
/// Default most states one robot's search expands.
pub const DEFAULT_MAX_EXPANSIONS: usize = 10_000;
/// Default latest time a plan may reach, seconds.
pub const DEFAULT_HORIZON_S: f64 = 900.0;
/// Default number of priority orders tried before robots are told to wait.
pub const DEFAULT_MAX_ORDERS: usize = 3;
/// The place where each robot stands is kept free of those planned before it this long at the
/// start of a plan, seconds: it has that long to move out of their way.
const MAKE_WAY_S: f64 = 2.0;
/// Share of a robot's cruise speed the plan counts on (curves and starts are slower).
const SPEED_SHARE: f64 = 0.7;

/// Settings of the fleet's planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapfConfig {
    /// Lattice spacing, metres.
    pub spacing_m: f64,
    /// Closest two robots' planned stretches may come, metres (two radii and what the robots
    /// stray from the straight stretches).
    pub clearance_m: f64,
    pub tick_s: f64,
    pub turn_radps: f64,
    pub max_expansions: usize,
    pub horizon_s: f64,
    pub max_orders: usize,
}

impl MapfConfig {
    /// Defaults for robots of `radius_m` with `margin_m` to spare between them.
    pub fn new(radius_m: f64, margin_m: f64) -> Self {
        Self {
            spacing_m: DEFAULT_SPACING_M,
            clearance_m: 2.0 * radius_m + margin_m,
            tick_s: DEFAULT_TICK_S,
            turn_radps: DEFAULT_TURN_RADPS,
            max_expansions: DEFAULT_MAX_EXPANSIONS,
            horizon_s: DEFAULT_HORIZON_S,
            max_orders: DEFAULT_MAX_ORDERS,
        }
    }
}

/// A robot on a mission.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    pub id: String,
    pub start: Point2<f64>,
    pub heading_rad: f64,
    /// How far ahead along its heading it would stop if told to now, metres.
    pub stop_m: f64,
    /// Where it is now, if `start` is where it would stop on the path it follows (it is
    /// moving): the stretch in between is held from the start.
    pub held_from: Option<Point2<f64>>,
    /// Via points then the goal.
    pub targets: Vec<Point2<f64>>,
    /// Its cruise speed, m/s.
    pub cruise_mps: f64,
}

/// A robot that stands where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Parked {
    pub id: String,
    pub at: Point2<f64>,
}

/// One agent's route.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// The vertices, start first and goal last.
    pub points: Vec<Point2<f64>>,
    /// Index in `points` of each target (via points, then the goal).
    pub targets: Vec<usize>,
    /// Tick at which the plan has the robot leave each vertex ([`FOREVER`] for the goal).
    pub depart: Vec<u32>,
    /// The route does not reach the goal but only takes the robot out of the others' way (to a
    /// wide place, or nowhere if it may stay): why it cannot go to its goal yet.
    pub aside: Option<Held>,
}

/// Why an agent was not given a route.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Held {
    /// Its goal is where another robot stands or will stay.
    GoalTaken { by: String },
    /// Its goal cannot be reached on the map from where it is.
    Unreachable,
    /// No conflict-free route within the budget: these robots were in the way.
    NoWay { blockers: Vec<String> },
}

impl std::fmt::Display for Held {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Held::GoalTaken { by } => write!(f, "waiting for {by} to leave the goal"),
            Held::Unreachable => write!(f, "the goal cannot be reached from here"),
            Held::NoWay { blockers } if blockers.is_empty() => {
                write!(f, "waiting for a way through")
            }
            Held::NoWay { blockers } => write!(f, "waiting for a way past {}", blockers.join(", ")),
        }
    }
}

/// How the planning went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlanStats {
    /// Priority orders tried.
    pub orders: usize,
    /// Searches run.
    pub searches: usize,
    /// States expanded, over all searches.
    pub expansions: usize,
    /// Most states one search expanded.
    pub max_expansions: usize,
}

/// The fleet's plan.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetPlan {
    /// Per agent, in the order given.
    pub outcomes: Vec<Result<Route, Held>>,
    pub schedule: Schedule,
    pub tick_s: f64,
    pub stats: PlanStats,
}

/// The planner's lattice for one grid (built once per map and robot radius).
#[derive(Debug, Clone)]
pub struct Planner {
    lattice: Roadmap,
    config: MapfConfig,
}

struct Attempt {
    outcomes: Vec<Option<Result<(Route, Holds), Held>>>,
    table: Table,
    failed: Option<usize>,
}

impl Planner {
    pub fn new(grid: &GridMap, config: MapfConfig) -> Self {
        let mut lattice = Roadmap::lattice(grid, config.spacing_m);
        lattice.index_conflicts(config.clearance_m);
        Self { lattice, config }
    }

    pub fn config(&self) -> &MapfConfig {
        &self.config
    }

    /// Lattice vertices (for the figures).
    pub fn lattice_size(&self) -> usize {
        self.lattice.num_vertices()
    }

    /// Plans `agents` (earlier ones first, as far as the plan allows) around `parked`.
    pub fn plan(&self, grid: &GridMap, agents: &[Agent], parked: &[Parked]) -> FleetPlan {
        let c = self.config;
        let mut extras = Vec::new();
        let mut first_extra = Vec::new();
        for (n, a) in agents.iter().enumerate() {
            first_extra.push(extras.len());
            let dir = Vector2::new(a.heading_rad.cos(), a.heading_rad.sin());
            extras.push(Extra {
                at: a.start,
                kind: VertexKind::Start(n),
                initial_to: Some(
                    a.held_from
                        .unwrap_or_else(|| a.start + dir * a.stop_m.max(0.0)),
                ),
            });
            for t in &a.targets {
                extras.push(Extra {
                    at: *t,
                    kind: VertexKind::Target(n),
                    initial_to: None,
                });
            }
        }
        let (map, ids) = self.lattice.with_extras(grid, &extras);
        let start_v = |n: usize| ids[first_extra[n]];
        let target_vs = |n: usize| -> Vec<u32> {
            (0..agents[n].targets.len())
                .map(|k| ids[first_extra[n] + 1 + k])
                .collect()
        };
        let into = incoming(&map);
        let dists: Vec<Vec<Vec<f64>>> = (0..agents.len())
            .map(|n| {
                target_vs(n)
                    .into_iter()
                    .map(|t| distances_to(&into, t))
                    .collect()
            })
            .collect();

        // Goals where a parked robot stands, or where an earlier agent will stay.
        let mut held: BTreeMap<usize, Held> = BTreeMap::new();
        for (n, a) in agents.iter().enumerate() {
            let Some(goal) = a.targets.last() else {
                continue;
            };
            let by = parked
                .iter()
                .find(|p| (p.at - goal).norm() < c.clearance_m)
                .map(|p| p.id.clone())
                .or_else(|| {
                    agents[..n]
                        .iter()
                        .enumerate()
                        .find(|(m, b)| {
                            !held.contains_key(m)
                                && b.targets
                                    .last()
                                    .is_some_and(|g| (g - goal).norm() < c.clearance_m)
                        })
                        .map(|(_, b)| b.id.clone())
                });
            if let Some(by) = by {
                held.insert(n, Held::GoalTaken { by });
            } else if !legs_connected(&dists[n], start_v(n), &target_vs(n)) {
                held.insert(n, Held::Unreachable);
            }
        }

        let mut stats = PlanStats::default();
        let mut order: Vec<usize> = (0..agents.len())
            .filter(|n| !held.contains_key(n))
            .collect();
        let mut attempt = None;
        for k in 0..c.max_orders.max(1) {
            stats.orders += 1;
            // The last order lets a robot that cannot reach its goal step aside instead.
            let last = k + 1 == c.max_orders.max(1);
            let a = self.attempt(
                &map, agents, parked, &held, &order, start_v, &target_vs, &dists, &mut stats, last,
            );
            match a.failed {
                None => {
                    attempt = Some(a);
                    break;
                }
                Some(f) => {
                    if k + 1 == c.max_orders.max(1) {
                        attempt = Some(a);
                        break;
                    }
                    order.retain(|&x| x != f);
                    order.insert(0, f);
                }
            }
        }
        // Still failing: those that cannot be planned stand still, and the rest plan around
        // them (each round holds one more, so this ends).
        let mut attempt = attempt.unwrap_or_else(|| Attempt {
            outcomes: Vec::new(),
            table: Table::new(&map, c.clearance_m),
            failed: None,
        });
        while let Some(f) = attempt.failed {
            let blockers = match &attempt.outcomes[f] {
                Some(Err(h)) => h.clone(),
                _ => Held::NoWay {
                    blockers: Vec::new(),
                },
            };
            held.insert(f, blockers);
            order.retain(|&x| x != f);
            stats.orders += 1;
            attempt = self.attempt(
                &map, agents, parked, &held, &order, start_v, &target_vs, &dists, &mut stats, true,
            );
        }
        let holds: Vec<Option<Holds>> = attempt
            .outcomes
            .iter()
            .map(|o| match o {
                Some(Ok((_, h))) => Some(h.clone()),
                _ => None,
            })
            .collect();
        let schedule = Schedule::build(&attempt.table, &holds);
        let outcomes = (0..agents.len())
            .map(|n| match (held.get(&n), attempt.outcomes.get(n)) {
                (Some(h), _) => Err(h.clone()),
                (None, Some(Some(Ok((r, _))))) => Ok(r.clone()),
                (None, Some(Some(Err(h)))) => Err(h.clone()),
                _ => Err(Held::NoWay {
                    blockers: Vec::new(),
                }),
            })
            .collect();
        FleetPlan {
            outcomes,
            schedule,
            tick_s: c.tick_s,
            stats,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn attempt(
        &self,
        map: &Roadmap,
        agents: &[Agent],
        parked: &[Parked],
        held: &BTreeMap<usize, Held>,
        order: &[usize],
        start_v: impl Fn(usize) -> u32,
        target_vs: &impl Fn(usize) -> Vec<u32>,
        dists: &[Vec<Vec<f64>>],
        stats: &mut PlanStats,
        aside_ok: bool,
    ) -> Attempt {
        let c = self.config;
        let n_agents = agents.len() as u32;
        let mut table = Table::new(map, c.clearance_m);
        // Parked robots stand where they are for ever.
        for (k, p) in parked.iter().enumerate() {
            let owner = n_agents + k as u32;
            table.reserve(
                map,
                StepKind::Standing(owner),
                &point_seg(p.at),
                Reservation {
                    t0: 0,
                    t1: FOREVER,
                    owner,
                    step: 0,
                },
            );
        }
        // Agents told to wait stand where they are for ever; those still to plan stand there
        // for a while, so that the ones planned first do not drive onto a robot before it
        // could have moved.
        let stand = |table: &mut Table, n: usize, t1: u32| {
            let own = map.own(start_v(n));
            let reservation = Reservation {
                t0: 0,
                t1,
                owner: n as u32,
                step: 0,
            };
            table.reserve(map, StepKind::Standing(n as u32), map.seg(own), reservation);
        };
        for &n in held.keys() {
            stand(&mut table, n, FOREVER);
        }
        let make_way = (MAKE_WAY_S / c.tick_s).ceil() as u32;
        for &n in order {
            stand(&mut table, n, make_way);
        }
        let names = |owner: u32| -> String {
            if owner < n_agents {
                agents[owner as usize].id.clone()
            } else {
                parked
                    .get((owner - n_agents) as usize)
                    .map_or_else(|| "?".to_string(), |p| p.id.clone())
            }
        };
        let mut outcomes: Vec<Option<Result<(Route, Holds), Held>>> = vec![None; agents.len()];
        let horizon = (c.horizon_s / c.tick_s) as u32;
        for &n in order {
            let a = &agents[n];
            let timing = Timing {
                tick_s: c.tick_s,
                speed_mps: (SPEED_SHARE * a.cruise_mps).max(0.05),
                turn_radps: c.turn_radps,
            };
            let leg = Leg {
                map,
                table: &table,
                timing,
                agent: n,
                start_heading_rad: a.heading_rad,
                max_expansions: c.max_expansions,
                horizon,
            };
            let targets = target_vs(n);
            let mut hops = vec![Hop {
                seg: map.own(start_v(n)),
                depart: 0,
                arrive: 0,
            }];
            let mut target_at = Vec::new();
            let mut fail = None;
            for (k, &t) in targets.iter().enumerate() {
                stats.searches += 1;
                let from = *hops.last().unwrap_or(&hops[0]);
                let goal = Goal::Vertex {
                    v: t,
                    settle: k + 1 == targets.len(),
                };
                let (found, expanded) = leg.search(from, goal, &dists[n][k]);
                stats.expansions += expanded;
                stats.max_expansions = stats.max_expansions.max(expanded);
                match found {
                    Ok(s) => {
                        hops.extend_from_slice(&s[1..]);
                        target_at.push(hops.len() - 1);
                    }
                    Err(e) => {
                        fail = Some(e);
                        break;
                    }
                }
            }
            if let Some(e) = fail {
                let held = match e {
                    SearchFail::Unreachable => Held::Unreachable,
                    SearchFail::Blocked(b) => {
                        let mut b: Vec<(u32, u32)> = b.into_iter().collect();
                        b.sort_by_key(|x| std::cmp::Reverse(x.1));
                        Held::NoWay {
                            blockers: b.into_iter().take(3).map(|(o, _)| names(o)).collect(),
                        }
                    }
                };
                // Out of the way instead, if allowed: from the start, to a place it can stay.
                let aside = if aside_ok && held != Held::Unreachable {
                    stats.searches += 1;
                    let (found, expanded) = leg.search(hops[0], Goal::Aside, &dists[n][0]);
                    stats.expansions += expanded;
                    stats.max_expansions = stats.max_expansions.max(expanded);
                    found.ok()
                } else {
                    None
                };
                let Some(aside) = aside else {
                    outcomes[n] = Some(Err(held));
                    return Attempt {
                        outcomes,
                        table,
                        failed: Some(n),
                    };
                };
                hops = aside;
                target_at.clear();
                let (mut route, holds) = route_of(map, &hops, &target_at);
                route.aside = Some(held);
                self.reserve_route(map, &mut table, n, &holds);
                outcomes[n] = Some(Ok((route, holds)));
                continue;
            }
            let (route, holds) = route_of(map, &hops, &target_at);
            self.reserve_route(map, &mut table, n, &holds);
            outcomes[n] = Some(Ok((route, holds)));
        }
        Attempt {
            outcomes,
            table,
            failed: None,
        }
    }

    /// Writes agent `n`'s holds into `table`.
    fn reserve_route(&self, map: &Roadmap, table: &mut Table, n: usize, holds: &Holds) {
        for (i, (&seg, &(t0, t1))) in holds.segs.iter().zip(&holds.spans).enumerate() {
            table.reserve_seg(
                map,
                seg,
                Reservation {
                    t0,
                    t1,
                    owner: n as u32,
                    step: i as i32,
                },
            );
        }
    }
}

/// Whether every leg (start to the first target, each target to the next) is connected.
fn legs_connected(dists: &[Vec<f64>], start: u32, targets: &[u32]) -> bool {
    let froms = std::iter::once(start).chain(targets.iter().copied());
    dists
        .iter()
        .zip(froms)
        .all(|(d, from)| d[from as usize].is_finite())
}

/// The route and holds of a found path.
fn route_of(map: &Roadmap, hops: &[Hop], target_hops: &[usize]) -> (Route, Holds) {
    let points = hops.iter().map(|h| map.point(map.seg(h.seg).to)).collect();
    let segs = hops.iter().map(|h| h.seg).collect();
    let depart: Vec<u32> = (0..hops.len())
        .map(|i| hops.get(i + 1).map_or(FOREVER, |h| h.depart))
        .collect();
    let spans = (0..hops.len())
        .map(|i| (if i == 0 { 0 } else { depart[i - 1] }, depart[i]))
        .collect();
    (
        Route {
            points,
            targets: target_hops.to_vec(),
            depart,
            aside: None,
        },
        Holds { segs, spans },
    )
}
