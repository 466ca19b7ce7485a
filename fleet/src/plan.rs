//! Guidance (paper §5): from a mission (goal, via points, final heading, speed) and the robot's
//! pose, a path through the map and the wheel speeds that follow it.
//!
//! - [`map`]: the map as free polygons minus obstacles, and its occupancy grid inflated by the
//!   robot's radius.
//! - [`search`]: A* (8-connected) on the grid and line-of-sight reduction to a few waypoints.
//! - [`spline`]: the parametric cubic spline through the waypoints (eq. 35–36), C¹ and C² at
//!   every joint, start heading fixed, final heading fixed or free.
//! - [`profile`]: the spline sampled by arc length with a speed profile (cruise, curvature,
//!   acceleration limits, stop at the goal).
//! - [`track`]: the tracking law giving wheel speeds (eq. 37–40 with pose feedback).
//! - [`mapf`]: every robot's route planned together in space and time, and the order in which
//!   robots pass each contested place.
//! - [`guide`]: one robot's mission from start to end (plan or take a route, follow, wait,
//!   re-plan, progress).
//!
//! [`plan_path`] and [`plan_mission`] chain the first four; [`validate_mission`] refuses a goal
//! in a wall or off the map with the reason. World frame, metres, radians from +X (docs/DESIGN.md);
//! everything is pure: no clock, no transport.

pub mod guide;
pub mod map;
pub mod mapf;
pub mod profile;
pub mod search;
pub mod spline;
pub mod track;

use std::f64::consts::PI;

use nalgebra::{Point2, Vector3};
use schemas::geometry::wrap_angle;
use schemas::messages::Mission;

pub use guide::{Guidance, GuidanceConfig, GuidanceOutput, Hold};
pub use map::{GridMap, Layer, Map, MapError, Region, RegionKind};
pub use profile::{Path, PathSample, SpeedLimits};
pub use spline::{Knots, Spline, SplineError};
pub use track::{PathFollower, PathFollowerConfig, TrackCommand, TrackPhase};

/// Most waypoints the planner adds to pull spline sections off obstacles before it gives up
/// (each halves a section; a handful per corner is typical).
pub const MAX_SPLINE_REFINEMENTS: usize = 64;

/// Why a mission (or a point of it) was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// A coordinate that is not finite.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which point.
        what: String,
    },
    /// Outside the map's extent.
    #[error("{what} ({:.3}, {:.3}) is off the map", .point.x, .point.y)]
    OffMap {
        /// Which point.
        what: String,
        /// The point.
        point: Point2<f64>,
    },
    /// Inside an obstacle.
    #[error("{what} ({:.3}, {:.3}) is inside an obstacle", .point.x, .point.y)]
    InObstacle {
        /// Which point.
        what: String,
        /// The point.
        point: Point2<f64>,
    },
    /// In a wall (on the map's extent but not on free floor).
    #[error("{what} ({:.3}, {:.3}) is in a wall", .point.x, .point.y)]
    InWall {
        /// Which point.
        what: String,
        /// The point.
        point: Point2<f64>,
    },
    /// On free floor but closer to a wall or obstacle than the robot's radius.
    #[error(
        "{what} ({:.3}, {:.3}) is closer than the robot's radius ({radius_m} m) to a wall or obstacle",
        .point.x, .point.y
    )]
    TooClose {
        /// Which point.
        what: String,
        /// The point.
        point: Point2<f64>,
        /// The robot's radius.
        radius_m: f64,
    },
    /// No path between two points.
    #[error("no path from ({:.3}, {:.3}) to ({:.3}, {:.3})", .from.x, .from.y, .to.x, .to.y)]
    Unreachable {
        /// Start of the leg.
        from: Point2<f64>,
        /// End of the leg.
        to: Point2<f64>,
    },
    /// The start pose is inside a wall or obstacle.
    #[error("the robot's position ({:.3}, {:.3}) is not on free floor", .point.x, .point.y)]
    StartNotFree {
        /// The start.
        point: Point2<f64>,
    },
    /// A spline that could not be kept off the obstacles.
    #[error("could not fit a spline clear of obstacles near ({:.3}, {:.3})", .near.x, .near.y)]
    SplineBlocked {
        /// Where it kept colliding.
        near: Point2<f64>,
    },
    /// A bad spline input (should not happen after validation).
    #[error("spline: {0}")]
    Spline(#[from] SplineError),
}

/// Checks that the robot's centre may stand at `p` (`what` names it in the refusal).
pub fn validate_point(grid: &GridMap, p: &Point2<f64>, what: &str) -> Result<(), Refusal> {
    let what = what.to_string();
    if !p.x.is_finite() || !p.y.is_finite() {
        return Err(Refusal::NotFinite { what });
    }
    let point = *p;
    let m = grid.map();
    if !m.within_bounds(p) {
        return Err(Refusal::OffMap { what, point });
    }
    if m.in_obstacle(p) {
        return Err(Refusal::InObstacle { what, point });
    }
    if !m.is_free(p) {
        return Err(Refusal::InWall { what, point });
    }
    if grid.is_blocked(p) {
        return Err(Refusal::TooClose {
            what,
            point,
            radius_m: grid.robot_radius_m(),
        });
    }
    Ok(())
}

/// Checks a mission's goal and via points against the map (finite, on the map, on free floor
/// at the robot's radius from walls and obstacles). Reachability is [`plan_mission`]'s.
pub fn validate_mission(grid: &GridMap, mission: &Mission) -> Result<(), Refusal> {
    for (i, v) in mission.via.iter().enumerate() {
        validate_point(grid, &Point2::new(v[0], v[1]), &format!("via point {i}"))?;
    }
    validate_point(grid, &Point2::new(mission.goal[0], mission.goal[1]), "goal")?;
    if let Some(h) = mission.heading_rad
        && !h.is_finite()
    {
        return Err(Refusal::NotFinite {
            what: "heading".to_string(),
        });
    }
    Ok(())
}

/// Planner settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// Knot spacing of the spline.
    pub knots: Knots,
    /// Speed profile limits.
    pub limits: SpeedLimits,
}

/// A planned path: the waypoints, the spline through them and its sampled, speed-profiled form.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPath {
    /// Waypoints the spline passes through (start first, goal last).
    pub waypoints: Vec<Point2<f64>>,
    /// The spline.
    pub spline: Spline,
    /// The sampled path with its speed profile.
    pub path: Path,
    /// Length of the grid path (A*), metres, for comparison.
    pub grid_length_m: f64,
}

/// Plans from `start` (`[x, y, θ]`, moving at `start_speed_mps`) through `via` to `goal`,
/// arriving with `goal_heading_rad` if given.
pub fn plan_path(
    grid: &GridMap,
    start: &Vector3<f64>,
    start_speed_mps: f64,
    via: &[Point2<f64>],
    goal: &Point2<f64>,
    goal_heading_rad: Option<f64>,
    config: &PlannerConfig,
) -> Result<PlannedPath, Refusal> {
    let p0 = Point2::new(start.x, start.y);
    if !start.iter().all(|v| v.is_finite()) {
        return Err(Refusal::NotFinite {
            what: "start pose".to_string(),
        });
    }
    if grid.is_occupied(&p0) {
        return Err(Refusal::StartNotFree { point: p0 });
    }
    for (i, v) in via.iter().enumerate() {
        validate_point(grid, v, &format!("via point {i}"))?;
    }
    validate_point(grid, goal, "goal")?;

    // A* per leg; each leg simplified on its own so that via points stay waypoints. Keep the
    // raw grid path to refine the spline from.
    let mut raw: Vec<Point2<f64>> = vec![p0];
    let mut kept: Vec<usize> = vec![0];
    let mut grid_length_m = 0.0;
    let mut from = p0;
    for to in via.iter().chain(std::iter::once(goal)) {
        // Keep the planning margin if the way allows, else only the robot's radius.
        let (leg, layer) = match search::astar(grid, &from, to, Layer::Preferred) {
            Some(leg) => (leg, Layer::Preferred),
            None => (
                search::astar(grid, &from, to, Layer::Robot)
                    .ok_or(Refusal::Unreachable { from, to: *to })?,
                Layer::Robot,
            ),
        };
        grid_length_m += leg.length_m;
        let idx = search::simplify(grid, &leg.points, layer);
        let base = raw.len() - 1;
        raw.extend_from_slice(&leg.points[1..]);
        kept.extend(idx.iter().skip(1).map(|i| base + i));
        from = *to;
    }

    // Start heading: the robot's, unless it faces away from the first section (then the
    // follower turns in place first and the curve leaves along the section).
    let first_dir = {
        let d = raw[kept[1.min(kept.len() - 1)]] - p0;
        d.y.atan2(d.x)
    };
    let start_heading = if wrap_angle(start.z - first_dir).abs() <= 0.5 * PI {
        start.z
    } else {
        first_dir
    };

    let mut refinements = 0;
    loop {
        let waypoints: Vec<Point2<f64>> = kept.iter().map(|&i| raw[i]).collect();
        let spline = Spline::fit(&waypoints, start_heading, goal_heading_rad, config.knots)?;
        match first_collision(grid, &spline, &p0) {
            None => {
                let path =
                    Path::from_spline(&spline, &config.limits, start_speed_mps, goal_heading_rad);
                return Ok(PlannedPath {
                    waypoints,
                    spline,
                    path,
                    grid_length_m,
                });
            }
            Some((section, at)) => {
                let (a, b) = (kept[section], kept[section + 1]);
                if refinements >= MAX_SPLINE_REFINEMENTS || b - a < 2 {
                    return Err(Refusal::SplineBlocked { near: at });
                }
                kept.insert(section + 1, (a + b) / 2);
                refinements += 1;
            }
        }
    }
}

/// The first section of `spline` that enters a blocked cell (ignoring the start's own margin:
/// a robot parked near a wall must be able to leave), and where.
fn first_collision(
    grid: &GridMap,
    spline: &Spline,
    start: &Point2<f64>,
) -> Option<(usize, Point2<f64>)> {
    let step = 0.5 * grid.resolution_m();
    let mut leaving = grid.is_blocked(start);
    for (i, _, p) in spline.sample(step) {
        if grid.is_occupied(&p) {
            return Some((i, p));
        }
        if grid.is_blocked(&p) {
            if !leaving {
                return Some((i, p));
            }
        } else {
            leaving = false;
        }
    }
    None
}

/// Validates and plans a mission from the robot's pose: via points, goal, final heading, and
/// the cruise speed (the mission's, capped by `config.limits.cruise_mps`).
pub fn plan_mission(
    grid: &GridMap,
    start: &Vector3<f64>,
    start_speed_mps: f64,
    mission: &Mission,
    config: &PlannerConfig,
) -> Result<PlannedPath, Refusal> {
    validate_mission(grid, mission)?;
    let mut cfg = *config;
    if let Some(s) = mission.speed_mps
        && s.is_finite()
        && s > 0.0
    {
        cfg.limits.cruise_mps = s.min(config.limits.cruise_mps);
    }
    let via: Vec<Point2<f64>> = mission
        .via
        .iter()
        .map(|v| Point2::new(v[0], v[1]))
        .collect();
    let goal = Point2::new(mission.goal[0], mission.goal[1]);
    plan_path(
        grid,
        start,
        start_speed_mps,
        &via,
        &goal,
        mission.heading_rad.map(wrap_angle),
        &cfg,
    )
}
