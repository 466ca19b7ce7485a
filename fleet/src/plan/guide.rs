//! One robot's mission from start to end, as a pure state machine: validate and plan it, follow
//! the path, wait while another robot is in the way ([`super::traffic`]), re-plan when pushed
//! off the path, and report progress as the wire's [`MissionProgress`].
//!
//! Call [`Guidance::start`] with a mission and the current pose, then [`Guidance::tick`] at the
//! control rate with the EKF pose and the other robots; each tick gives the wheel speeds
//! (V_L, V_R) for the next period. World frame, metres, radians, m/s, seconds (docs/DESIGN.md).

use std::sync::Arc;

use nalgebra::{Point2, Vector3};
use schemas::geometry::wrap_angle;
use schemas::messages::{Mission, MissionProgress, MissionStatus};

use super::track::{PathFollower, PathFollowerConfig, TrackPhase};
use super::traffic::{TrafficRobot, must_wait};
use super::{GridMap, PlannerConfig, Refusal, plan_mission, plan_path};

/// Default safety radius between robot centres, metres: two robots of 0.2 m radius with 0.1 m
/// to spare.
pub const DEFAULT_SAFETY_RADIUS_M: f64 = 0.5;

/// Default length of path ahead another robot must keep clear of, metres.
pub const DEFAULT_TRAFFIC_HORIZON_M: f64 = 1.0;

/// Default number of re-plans after which a mission is aborted (a robot that keeps being pushed
/// off its path, or cannot follow it).
pub const DEFAULT_MAX_REPLANS: u32 = 10;

/// Spacing of the points of the path ahead shared with other robots, metres.
const TRAFFIC_STEP_M: f64 = 0.05;

/// Settings of a robot's guidance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceConfig {
    /// Path planning.
    pub planner: PlannerConfig,
    /// Path tracking.
    pub follower: PathFollowerConfig,
    /// Closest allowed approach of two robot centres, metres.
    pub safety_radius_m: f64,
    /// Path ahead that must be clear, metres.
    pub traffic_horizon_m: f64,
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
}

#[derive(Debug, Clone)]
enum State {
    Idle,
    Active {
        follower: Box<PathFollower>,
        /// Arc length of each remaining via point along the current path.
        via_s: Vec<f64>,
        waiting_for: Option<String>,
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
        let active = matches!(self.state, State::Active { .. });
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
        if matches!(self.state, State::Active { .. }) {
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
            State::Active {
                follower,
                waiting_for,
                ..
            } => MissionProgress {
                status: if waiting_for.is_some() {
                    MissionStatus::Waiting
                } else {
                    MissionStatus::Active
                },
                id,
                goal,
                remaining_m: Some((follower.path().length_m() - follower.progress_m()).max(0.0)),
                eta_s: Some(follower.path().time_left_s(follower.progress_m())),
                reason: waiting_for.as_ref().map(|o| format!("waiting for {o}")),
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

    /// This robot as the traffic rule sees it.
    pub fn traffic(&self, id: &str, pose: &Vector3<f64>) -> TrafficRobot {
        let (upcoming, waiting) = match &self.state {
            State::Active {
                follower,
                waiting_for,
                ..
            } => (
                follower.path().upcoming(
                    follower.progress_m(),
                    self.config.traffic_horizon_m,
                    TRAFFIC_STEP_M,
                ),
                waiting_for.is_some(),
            ),
            _ => (Vec::new(), false),
        };
        TrafficRobot {
            id: id.to_string(),
            position: Point2::new(pose.x, pose.y),
            upcoming,
            waiting,
        }
    }

    /// One control period: the wheel speeds for the next `dt_s` seconds from the estimated
    /// `pose`, given the other robots (`me` is this robot's id, skipped among `others`).
    pub fn tick(
        &mut self,
        me: &str,
        pose: &Vector3<f64>,
        dt_s: f64,
        others: &[TrafficRobot],
    ) -> GuidanceOutput {
        let mine = self.traffic(me, pose);
        let mut replan = false;
        let mut finished = false;
        let wheels = match &mut self.state {
            State::Active {
                follower,
                via_s,
                waiting_for,
            } => {
                let blocked = must_wait(&mine, others, self.config.safety_radius_m);
                *waiting_for = blocked.map(|w| w.other);
                if waiting_for.is_some() {
                    follower.hold(dt_s)
                } else {
                    let cmd = follower.step(pose, dt_s);
                    let reached = follower.progress_m();
                    via_s.retain(|s| *s > reached + 1e-6);
                    if cmd.needs_replan {
                        replan = true;
                    }
                    if cmd.phase == TrackPhase::Arrived {
                        finished = true;
                    }
                    (cmd.v_left_mps, cmd.v_right_mps)
                }
            }
            _ => (0.0, 0.0),
        };
        if finished {
            self.state = State::Done {
                status: MissionStatus::Reached,
                reason: None,
            };
        } else if replan {
            self.replan(pose, wheels);
        }
        let wheels = if matches!(self.state, State::Active { .. }) {
            wheels
        } else {
            (0.0, 0.0)
        };
        GuidanceOutput {
            v_left_mps: wheels.0,
            v_right_mps: wheels.1,
            progress: self.progress(),
        }
    }

    fn replan(&mut self, pose: &Vector3<f64>, wheels: (f64, f64)) {
        let (Some(mission), State::Active { via_s, .. }) = (&self.mission, &self.state) else {
            return;
        };
        self.replans += 1;
        if self.replans > self.config.max_replans {
            self.abort(&format!(
                "pushed off the path more than {} times",
                self.config.max_replans
            ));
            return;
        }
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
                };
            }
            Err(e) => self.abort(&format!("re-plan failed: {e}")),
        }
    }
}
