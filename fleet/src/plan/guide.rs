//! One robot's mission from start to end, as a pure state machine: plan it (alone, or along a
//! route the fleet's planner gave it), follow the path, stop where the fleet says another robot
//! must pass first, re-plan when pushed off the path, and report progress as the wire's
//! [`MissionProgress`].
//!
//! Alone: [`Guidance::start`] with a mission and the current pose plans on the map and re-plans
//! by itself. In a fleet: [`Guidance::assign`] takes the mission, [`Guidance::follow`] the
//! route the fleet planned ([`super::mapf`]), and a re-plan is asked of the caller
//! ([`GuidanceOutput::wants_replan`]). Then [`Guidance::tick`] at the control rate with the EKF
//! pose and, in a fleet, the point of the path to stop at ([`Hold`]); each tick gives the wheel
//! speeds (V_L, V_R) for the next period. World frame, metres, radians, m/s, seconds
//! (docs/DESIGN.md).

use std::sync::Arc;

use nalgebra::{Point2, Vector2, Vector3};
use schemas::geometry::wrap_angle;
use schemas::messages::{Mission, MissionProgress, MissionStatus};

use super::profile::Path;
use super::spline::Spline;
use super::track::{PathFollower, PathFollowerConfig, TrackPhase};
use super::{GridMap, PlannerConfig, Refusal, plan_mission, plan_path};

/// Default number of re-plans after which a mission is aborted (a robot that keeps being pushed
/// off its path, or cannot follow it).
pub const DEFAULT_MAX_REPLANS: u32 = 10;

/// A robot this close to its hold point (or past it) is waiting there, metres.
const AT_HOLD_M: f64 = 0.05;

/// Settings of a robot's guidance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceConfig {
    /// Path planning.
    pub planner: PlannerConfig,
    /// Path tracking.
    pub follower: PathFollowerConfig,
    /// Re-plans allowed per mission.
    pub max_replans: u32,
}

/// One tick's output.
#[derive(Debug, Clone, PartialEq)]
pub struct GuidanceOutput {
    /// Left wheel speed V_L, m/s.
    pub v_left_mps: f64,
    /// Right wheel speed V_R, m/s.
    pub v_right_mps: f64,
    /// The mission's progress after this tick.
    pub progress: MissionProgress,
    /// Following a fleet route, the robot was pushed off it: the fleet should plan again.
    pub wants_replan: bool,
}

/// Where a robot in a fleet must stop until another has passed, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Hold {
    /// Arc length along the path, metres.
    pub at_m: f64,
    /// Who it waits for, for people (`waiting for r3 to pass (4.20, -1.50)`).
    pub reason: String,
}

#[derive(Debug, Clone)]
enum State {
    Idle,
    Active {
        follower: Box<PathFollower>,
        /// Arc length of each remaining via point along the current path (from the start of
        /// the first leg).
        via_s: Vec<f64>,
        waiting_for: Option<String>,
        /// The legs after this one (a fleet route reverses at a cusp: the robot stops there
        /// and turns in place), and where this one starts along the whole route, metres.
        later: std::collections::VecDeque<Path>,
        offset_m: f64,
    },
    /// A mission without a path yet (the fleet is planning, or has told it to wait).
    Held {
        reason: String,
        wheels: (f64, f64),
    },
    Done {
        status: MissionStatus,
        reason: Option<String>,
    },
}

/// The guidance of one robot. See the module docs.
#[derive(Debug, Clone)]
pub struct Guidance {
    grid: Arc<GridMap>,
    config: GuidanceConfig,
    mission: Option<Mission>,
    state: State,
    replans: u32,
    /// +1 each time a path is planned (a start or a re-plan): tells a new path from the last.
    plan_id: u64,
    /// Routes come from the fleet (re-plans are asked of it).
    routed: bool,
    /// The route followed only takes the robot out of the way, for this reason.
    aside: Option<String>,
    /// Via points of the mission passed so far (following fleet routes).
    vias_passed: usize,
}

impl Guidance {
    /// Idle guidance on `grid`.
    pub fn new(grid: Arc<GridMap>, config: GuidanceConfig) -> Self {
        Self {
            grid,
            config,
            mission: None,
            state: State::Idle,
            replans: 0,
            plan_id: 0,
            routed: false,
            aside: None,
            vias_passed: 0,
        }
    }

    /// Takes `mission` for the fleet to route (see [`Guidance::follow`]); until then the
    /// robot stops, with the wheels now at `wheels_mps`.
    pub fn assign(&mut self, mission: Mission, wheels_mps: (f64, f64)) {
        self.replans = 0;
        self.routed = true;
        self.vias_passed = 0;
        self.mission = Some(mission);
        self.state = State::Held {
            reason: "planning a route".to_string(),
            wheels: wheels_mps,
        };
    }

    /// Whether a mission is under way (driving, waiting, or waiting for a route).
    pub fn is_underway(&self) -> bool {
        matches!(self.state, State::Active { .. } | State::Held { .. })
    }

    /// The mission under way, if any.
    pub fn mission(&self) -> Option<&Mission> {
        self.mission.as_ref().filter(|_| self.is_underway())
    }

    /// The mission's via points not yet passed, then its goal.
    pub fn targets_left(&self) -> Vec<Point2<f64>> {
        let Some(m) = &self.mission else {
            return Vec::new();
        };
        let passed = if self.routed {
            self.vias_passed.min(m.via.len())
        } else {
            match &self.state {
                State::Active { via_s, .. } => m.via.len() - via_s.len().min(m.via.len()),
                _ => 0,
            }
        };
        m.via[passed..]
            .iter()
            .chain(std::iter::once(&m.goal))
            .map(|v| Point2::new(v[0], v[1]))
            .collect()
    }

    /// Follows the fleet's `route` (vertices from the robot's position to the goal, through
    /// the via points left) from `pose`: the spline through every vertex. With `aside`, the
    /// route only takes the robot out of the others' way and it waits at its end, for that
    /// reason. Returns the arc length of each vertex along the path. A route that cannot be
    /// fitted aborts the mission.
    pub fn follow(
        &mut self,
        route: &[Point2<f64>],
        pose: &Vector3<f64>,
        wheels_mps: (f64, f64),
        aside: Option<&str>,
    ) -> Result<Vec<f64>, Refusal> {
        self.aside = aside.map(str::to_string);
        let Some(mission) = &self.mission else {
            return Ok(Vec::new());
        };
        let mut cfg = self.config.planner;
        cfg.limits.cruise_mps = cfg
            .limits
            .cruise_mps
            .min(self.config.follower.max_wheel_speed_mps);
        if let Some(s) = mission.speed_mps
            && s.is_finite()
            && s > 0.0
        {
            cfg.limits.cruise_mps = cfg.limits.cruise_mps.min(s);
        }
        let heading = mission
            .heading_rad
            .map(wrap_angle)
            .filter(|_| self.aside.is_none());
        let speed = (0.5 * (wheels_mps.0 + wheels_mps.1)).max(0.0);
        let legs = split_at_cusps(route);
        let mut paths = Vec::with_capacity(legs.len());
        let mut vertex_s: Vec<f64> = Vec::with_capacity(route.len());
        let mut offset = 0.0;
        for (k, leg) in legs.iter().enumerate() {
            let last = k + 1 == legs.len();
            let (from, v0) = if k == 0 {
                (*pose, speed)
            } else {
                let d = leg[1] - leg[0];
                (Vector3::new(leg[0].x, leg[0].y, d.y.atan2(d.x)), 0.0)
            };
            let path = match route_path(leg, &from, v0, heading.filter(|_| last), &cfg) {
                Ok(p) => p,
                Err(e) => {
                    self.abort(&format!("could not follow the fleet's route: {e}"));
                    return Err(e);
                }
            };
            let at = vertex_positions(&path, leg);
            vertex_s.extend(at.iter().skip(usize::from(k > 0)).map(|s| s + offset));
            offset += path.length_m();
            paths.push(path);
        }
        // The via points left, at the first route vertex on each.
        let mut via_s = Vec::new();
        let mut from = 0;
        let targets = self.targets_left();
        for t in targets.iter().take(targets.len().saturating_sub(1)) {
            if let Some(k) = (from..route.len()).find(|&k| (route[k] - t).norm() < 1e-3) {
                via_s.push(vertex_s.get(k).copied().unwrap_or(0.0));
                from = k + 1;
            }
        }
        let mut later: std::collections::VecDeque<Path> = paths.into();
        let Some(first) = later.pop_front() else {
            return Ok(vertex_s);
        };
        self.plan_id += 1;
        self.state = State::Active {
            follower: Box::new(PathFollower::new(self.config.follower, first, wheels_mps)),
            via_s,
            waiting_for: None,
            later,
            offset_m: 0.0,
        };
        Ok(vertex_s)
    }

    /// Stops and waits without a route, for `reason` (the fleet found none yet).
    pub fn wait_unrouted(&mut self, reason: &str) {
        let wheels = match &self.state {
            State::Active { follower, .. } => follower.last_wheels(),
            State::Held { wheels, .. } => *wheels,
            _ => return,
        };
        self.aside = None;
        self.state = State::Held {
            reason: reason.to_string(),
            wheels,
        };
    }

    /// Where the robot would stop if told to now, `stop_m` further along the path it follows
    /// (no further than where it was told to stop, nor the path's end), with the path's heading
    /// there; `None` without a path.
    pub fn stop_point(&self, stop_m: f64) -> Option<(Point2<f64>, f64)> {
        let State::Active { follower, .. } = &self.state else {
            return None;
        };
        let path = follower.path();
        let here = follower.progress_m();
        let mut s = here + stop_m.max(0.0);
        if let Some(limit) = follower.limit_m() {
            s = s.min(limit.max(here));
        }
        path.at(s.min(path.length_m()), follower.progress())
            .map(|p| (p.point, p.heading_rad))
    }

    /// Arc length reached along the path, metres (0 without one).
    pub fn progress_m(&self) -> f64 {
        match &self.state {
            State::Active {
                follower, offset_m, ..
            } => offset_m + follower.progress_m(),
            _ => 0.0,
        }
    }

    /// Starts `mission` from `pose` (`[x, y, θ]`) with the wheels at `wheels_mps`. A refused
    /// mission leaves the guidance in the refused state with the reason (and returns it).
    pub fn start(
        &mut self,
        mission: Mission,
        pose: &Vector3<f64>,
        wheels_mps: (f64, f64),
    ) -> Result<(), Refusal> {
        let speed = 0.5 * (wheels_mps.0 + wheels_mps.1);
        self.routed = false;
        let mut cfg = self.config.planner;
        cfg.limits.cruise_mps = cfg
            .limits
            .cruise_mps
            .min(self.config.follower.max_wheel_speed_mps);
        self.replans = 0;
        let planned = plan_mission(&self.grid, pose, speed.max(0.0), &mission, &cfg);
        self.mission = Some(mission);
        match planned {
            Ok(plan) => {
                let via_s = self.via_positions(&plan.path);
                self.plan_id += 1;
                self.state = State::Active {
                    follower: Box::new(PathFollower::new(
                        self.config.follower,
                        plan.path,
                        wheels_mps,
                    )),
                    via_s,
                    waiting_for: None,
                    later: Default::default(),
                    offset_m: 0.0,
                };
                Ok(())
            }
            Err(e) => {
                self.state = State::Done {
                    status: MissionStatus::Refused,
                    reason: Some(e.to_string()),
                };
                Err(e)
            }
        }
    }

    /// Ends the current mission at a client's request (reported as cancelled); the robot
    /// stops. Whether there was an active mission to cancel.
    pub fn cancel(&mut self) -> bool {
        let active = self.is_underway();
        if active {
            self.state = State::Done {
                status: MissionStatus::Cancelled,
                reason: Some("cancelled by a client".to_string()),
            };
        }
        active
    }

    /// Abandons the current mission (reported as aborted with `reason`).
    pub fn abort(&mut self, reason: &str) {
        if self.is_underway() {
            self.state = State::Done {
                status: MissionStatus::Aborted,
                reason: Some(reason.to_string()),
            };
        }
    }

    fn via_positions(&self, path: &super::Path) -> Vec<f64> {
        let Some(m) = &self.mission else {
            return Vec::new();
        };
        m.via
            .iter()
            .filter_map(|v| {
                path.nearest(&Point2::new(v[0], v[1]), 0, path.samples.len())
                    .map(|(_, s, _)| s)
            })
            .collect()
    }

    /// The path being followed, with its plan id (+1 per start or re-plan); `None` without an
    /// active mission.
    pub fn plan(&self) -> Option<(u64, &super::Path)> {
        match &self.state {
            State::Active { follower, .. } => Some((self.plan_id, follower.path())),
            _ => None,
        }
    }

    /// Re-plans made for the current mission.
    pub fn replans(&self) -> u32 {
        self.replans
    }

    /// The mission's progress.
    pub fn progress(&self) -> MissionProgress {
        let (id, goal) = match &self.mission {
            Some(m) => (m.id.clone(), Some(m.goal)),
            None => (None, None),
        };
        match &self.state {
            State::Idle => MissionProgress::idle(),
            State::Active { .. } if self.aside.is_some() => MissionProgress {
                status: MissionStatus::Waiting,
                id,
                goal,
                remaining_m: None,
                eta_s: None,
                reason: self
                    .aside
                    .as_ref()
                    .map(|r| format!("{r}; making way meanwhile")),
            },
            State::Active {
                follower,
                waiting_for,
                later,
                ..
            } => MissionProgress {
                status: if waiting_for.is_some() {
                    MissionStatus::Waiting
                } else {
                    MissionStatus::Active
                },
                id,
                goal,
                remaining_m: Some(
                    (follower.path().length_m() - follower.progress_m()).max(0.0)
                        + later.iter().map(Path::length_m).sum::<f64>(),
                ),
                eta_s: Some(
                    follower.path().time_left_s(follower.progress_m())
                        + later.iter().map(Path::duration_s).sum::<f64>(),
                ),
                reason: waiting_for.clone(),
            },
            State::Held { reason, .. } => MissionProgress {
                status: MissionStatus::Waiting,
                id,
                goal,
                remaining_m: None,
                eta_s: None,
                reason: Some(reason.clone()),
            },
            State::Done { status, reason } => MissionProgress {
                status: *status,
                id,
                goal,
                remaining_m: (*status == MissionStatus::Reached).then_some(0.0),
                eta_s: (*status == MissionStatus::Reached).then_some(0.0),
                reason: reason.clone(),
            },
        }
    }

    /// One control period: the wheel speeds for the next `dt_s` seconds from the estimated
    /// `pose`, stopping at `hold` if the fleet gives one.
    pub fn tick(&mut self, pose: &Vector3<f64>, dt_s: f64, hold: Option<&Hold>) -> GuidanceOutput {
        let mut replan = false;
        let mut finished = false;
        let wheels = match &mut self.state {
            State::Active {
                follower,
                via_s,
                waiting_for,
                later,
                offset_m,
            } => {
                // A hold beyond this leg's end is the next leg's business.
                let length = follower.path().length_m();
                follower.set_limit(
                    hold.map(|h| h.at_m - *offset_m)
                        .filter(|s| *s <= length + 1e-9),
                );
                let cmd = follower.step(pose, dt_s);
                let reached = *offset_m + follower.progress_m();
                *waiting_for = hold
                    .filter(|h| h.at_m - reached < AT_HOLD_M)
                    .map(|h| h.reason.clone());
                let before = via_s.len();
                via_s.retain(|s| *s > reached + 1e-6);
                self.vias_passed += before - via_s.len();
                if cmd.needs_replan {
                    replan = true;
                }
                if cmd.phase == TrackPhase::Arrived {
                    match later.pop_front() {
                        // On a cusp: the next leg, from a stop.
                        Some(next) => {
                            *offset_m += length;
                            **follower = PathFollower::new(self.config.follower, next, (0.0, 0.0));
                        }
                        None => finished = true,
                    }
                }
                (cmd.v_left_mps, cmd.v_right_mps)
            }
            State::Held { wheels, .. } => {
                // Stop within the acceleration limit.
                let dv = self.config.follower.max_wheel_accel_mps2 * dt_s.max(0.0);
                *wheels = (
                    wheels.0 - wheels.0.clamp(-dv, dv),
                    wheels.1 - wheels.1.clamp(-dv, dv),
                );
                *wheels
            }
            _ => (0.0, 0.0),
        };
        let mut wants_replan = false;
        if finished && let Some(reason) = self.aside.take() {
            // Out of the way: wait there until the fleet finds the way.
            self.state = State::Held {
                reason,
                wheels: (0.0, 0.0),
            };
        } else if finished {
            self.state = State::Done {
                status: MissionStatus::Reached,
                reason: None,
            };
        } else if replan {
            if self.routed {
                wants_replan = self.count_replan();
            } else {
                self.replan(pose, wheels);
            }
        }
        let wheels = if self.is_underway() {
            wheels
        } else {
            (0.0, 0.0)
        };
        GuidanceOutput {
            v_left_mps: wheels.0,
            v_right_mps: wheels.1,
            progress: self.progress(),
            wants_replan,
        }
    }

    /// Counts a re-plan; aborts the mission past the limit. Whether to re-plan.
    fn count_replan(&mut self) -> bool {
        self.replans += 1;
        if self.replans > self.config.max_replans {
            self.abort(&format!(
                "pushed off the path more than {} times",
                self.config.max_replans
            ));
            return false;
        }
        true
    }

    fn replan(&mut self, pose: &Vector3<f64>, wheels: (f64, f64)) {
        if !matches!(self.state, State::Active { .. }) || !self.count_replan() {
            return;
        }
        let (Some(mission), State::Active { via_s, .. }) = (&self.mission, &self.state) else {
            return;
        };
        // The via points not yet passed.
        let skip = mission.via.len() - via_s.len().min(mission.via.len());
        let via: Vec<Point2<f64>> = mission.via[skip..]
            .iter()
            .map(|v| Point2::new(v[0], v[1]))
            .collect();
        let goal = Point2::new(mission.goal[0], mission.goal[1]);
        let heading = mission.heading_rad;
        let mut cfg = self.config.planner;
        if let Some(s) = mission.speed_mps {
            cfg.limits.cruise_mps = cfg.limits.cruise_mps.min(s);
        }
        let speed = (0.5 * (wheels.0 + wheels.1)).max(0.0);
        match plan_path(
            &self.grid,
            pose,
            speed,
            &via,
            &goal,
            heading.map(wrap_angle),
            &cfg,
        ) {
            Ok(plan) => {
                let via_s = self.via_positions(&plan.path);
                let via_s = via_s[skip.min(via_s.len())..].to_vec();
                self.plan_id += 1;
                self.state = State::Active {
                    follower: Box::new(PathFollower::new(self.config.follower, plan.path, wheels)),
                    via_s,
                    waiting_for: None,
                    later: Default::default(),
                    offset_m: 0.0,
                };
            }
            Err(e) => self.abort(&format!("re-plan failed: {e}")),
        }
    }
}

/// The path through a fleet route from `pose`: the robot's heading at the start unless the
/// route leaves behind it (then it turns in place first), `goal_heading_rad` at the end.
fn route_path(
    route: &[Point2<f64>],
    pose: &Vector3<f64>,
    start_speed_mps: f64,
    goal_heading_rad: Option<f64>,
    config: &PlannerConfig,
) -> Result<Path, Refusal> {
    let here = Point2::new(pose.x, pose.y);
    let mut points = vec![here];
    // The route starts where the robot is, or where it stops (it is moving): keep that point.
    let skip = usize::from(route.first().is_some_and(|p| (p - here).norm() < 0.01));
    points.extend(route.iter().skip(skip).copied());
    if points.len() < 2 {
        points.push(here);
    }
    let first = points
        .iter()
        .skip(1)
        .find(|p| (*p - here).norm() > 1e-3)
        .copied();
    let Some(first) = first else {
        // Already at the goal: a path of no length (the follower only turns to the heading).
        let spline = Spline::fit(
            &[here, here + Vector2::new(pose.z.cos(), pose.z.sin()) * 1e-3],
            pose.z,
            goal_heading_rad,
            config.knots,
        )?;
        return Ok(Path::from_spline(
            &spline,
            &config.limits,
            0.0,
            goal_heading_rad,
        ));
    };
    let d = first - here;
    let first_dir = d.y.atan2(d.x);
    let start_heading = if wrap_angle(pose.z - first_dir).abs() <= 0.5 * std::f64::consts::PI {
        pose.z
    } else {
        first_dir
    };
    let spline = Spline::fit(&points, start_heading, goal_heading_rad, config.knots)?;
    Ok(Path::from_spline(
        &spline,
        &config.limits,
        start_speed_mps,
        goal_heading_rad,
    ))
}

/// The arc length of each route vertex along `path` (in order, never decreasing).
fn vertex_positions(path: &Path, route: &[Point2<f64>]) -> Vec<f64> {
    let mut from = 0;
    let n = path.samples.len();
    let step_m = (path.length_m() / n.max(1) as f64).max(1e-4);
    let window = (1.5 / step_m) as usize + 2;
    route
        .iter()
        .map(|p| match path.nearest(p, from, from + window) {
            Some((k, s, _)) => {
                from = k;
                s
            }
            None => path.length_m(),
        })
        .scan(0.0f64, |last, s| {
            *last = last.max(s);
            Some(*last)
        })
        .collect()
}

/// Turns sharper than this at a route vertex are cusps: the robot stops and turns in place
/// there, radians (100°).
const CUSP_RAD: f64 = 100.0 * std::f64::consts::PI / 180.0;

/// The route cut at its cusps into legs (each shares its first vertex with the previous leg's
/// last), so that each leg is a spline the robot can follow forwards.
fn split_at_cusps(route: &[Point2<f64>]) -> Vec<Vec<Point2<f64>>> {
    let mut legs = vec![Vec::new()];
    for (k, p) in route.iter().enumerate() {
        if let Some(leg) = legs.last_mut() {
            leg.push(*p);
        }
        if k == 0 || k + 1 >= route.len() {
            continue;
        }
        let (a, b) = (p - route[k - 1], route[k + 1] - p);
        let (na, nb) = (a.norm(), b.norm());
        if na < 1e-6 || nb < 1e-6 {
            continue;
        }
        if (a.dot(&b) / (na * nb)).clamp(-1.0, 1.0).acos() > CUSP_RAD {
            legs.push(vec![*p]);
        }
    }
    legs
}
