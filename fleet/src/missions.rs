//! The fleet's missions, without any transport: the scenario's map turned into the planner's,
//! one [`Guidance`] per robot with a mission, and each control tick's wheel setpoints from the
//! EKF poses (paper §5), with the traffic rule between robots.
//!
//! World frame, metres, radians, m/s; times are the fleet clock's nanoseconds (docs/DESIGN.md).
//! [`MissionControl::tick`] is called at the control rate; it returns the setpoints to publish (seq
//! increasing, deadline a few control periods ahead) and the mission progress of each robot.

use std::collections::BTreeMap;
use std::sync::Arc;

use nalgebra::{Point2, Vector2, Vector3};
use schemas::geometry::Pose2;
use schemas::messages::{Mission, MissionProgress, MissionStatus, Setpoint};

use crate::plan::guide::{DEFAULT_MAX_REPLANS, DEFAULT_TRAFFIC_HORIZON_M};
use crate::plan::{
    GridMap, Guidance, GuidanceConfig, Knots, Map, MapError, PathFollowerConfig, PlannerConfig,
    Region, RegionKind, SpeedLimits, TrafficRobot,
};

/// Default control rate, Hz (the scenarios' default `sim.control_rate_hz`; the paper's period was 0.6 s).
pub const DEFAULT_CONTROL_RATE_HZ: f64 = 20.0;
/// Setpoints are valid for this many control periods (a lost one is covered by the next).
pub const SETPOINT_VALID_PERIODS: u64 = 3;
/// Default robot radius for planning, metres: the paper's robot is about 0.45 m across.
pub const DEFAULT_ROBOT_RADIUS_M: f64 = 0.25;
/// Grid resolution of the planner, metres (the paper's building is 0.4 million cells).
pub const GRID_RESOLUTION_M: f64 = 0.025;
/// Half-thickness given to a partition wall of the scenario when it becomes an obstacle, metres.
pub const WALL_HALF_THICKNESS_M: f64 = 0.02;
/// Largest centripetal acceleration planned on curves, m/s² (keeps the wheels from slipping and
/// the tracking errors small).
pub const MAX_LATERAL_ACCEL_MPS2: f64 = 0.3;
/// Default robot limits for a robot the fleet learned from its advert only.
pub const DEFAULT_MAX_SPEED_MPS: f64 = 0.5;
/// See [`DEFAULT_MAX_SPEED_MPS`].
pub const DEFAULT_MAX_ACCEL_MPS2: f64 = 0.5;
/// Share of the robot's acceleration limit the plan uses (the rest is the path follower's, for
/// corrections).
const PLAN_ACCEL_SHARE: f64 = 0.8;

/// A robot's limits as guidance needs them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotLimits {
    pub wheel_base_m: f64,
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    pub radius_m: f64,
}

impl RobotLimits {
    /// Defaults for a robot of `wheel_base_m`.
    pub fn with_wheel_base(wheel_base_m: f64) -> Self {
        Self {
            wheel_base_m,
            max_speed_mps: DEFAULT_MAX_SPEED_MPS,
            max_accel_mps2: DEFAULT_MAX_ACCEL_MPS2,
            radius_m: DEFAULT_ROBOT_RADIUS_M,
        }
    }
}

/// Settings of the fleet's guidance.
#[derive(Debug, Clone, Default)]
pub struct MissionOptions {
    /// The map; without one every mission is refused.
    pub map: Option<Map>,
    /// Limits per robot id (others get [`RobotLimits::with_wheel_base`]).
    pub robots: BTreeMap<String, RobotLimits>,
    /// Control rate, Hz; 0 or absent means [`DEFAULT_CONTROL_RATE_HZ`].
    pub control_rate_hz: f64,
}

impl MissionOptions {
    /// A scenario's map, robots' limits and control rate.
    pub fn from_scenario(scenario: &schemas::scenario::Scenario) -> Result<Self, MapError> {
        Ok(Self {
            map: Some(plan_map(&scenario.map)?),
            robots: scenario
                .robots
                .iter()
                .map(|r| {
                    (
                        r.id.clone(),
                        RobotLimits {
                            wheel_base_m: r.wheel_base_m,
                            max_speed_mps: r.max_speed_mps,
                            max_accel_mps2: r.max_accel_mps2,
                            radius_m: DEFAULT_ROBOT_RADIUS_M,
                        },
                    )
                })
                .collect(),
            control_rate_hz: scenario.sim.control_rate_hz,
        })
    }

    /// The control period, ns.
    pub fn control_period_ns(&self) -> u64 {
        let hz = if self.control_rate_hz.is_finite() && self.control_rate_hz > 0.0 {
            self.control_rate_hz
        } else {
            DEFAULT_CONTROL_RATE_HZ
        };
        (1e9 / hz).round().max(1.0) as u64
    }
}

/// The scenario's map as the planner's: free space polygons, obstacles, and the extra
/// (partition) walls as thin obstacles.
pub fn plan_map(map: &schemas::scenario::Map) -> Result<Map, MapError> {
    let mut regions: Vec<Region> = map
        .free_space
        .iter()
        .map(|r| Region {
            kind: RegionKind::Free,
            vertices: r.polygon.clone(),
        })
        .collect();
    regions.extend(map.obstacles.iter().map(|o| Region {
        kind: RegionKind::Obstacle,
        vertices: o.region.polygon.clone(),
    }));
    for w in &map.extra_walls {
        let d = w.b - w.a;
        let Some(dir) = d.try_normalize(1e-9) else {
            continue;
        };
        let n = Vector2::new(-dir.y, dir.x) * WALL_HALF_THICKNESS_M;
        let t = dir * WALL_HALF_THICKNESS_M;
        let (a, b): (Point2<f64>, Point2<f64>) = (w.a - t, w.b + t);
        regions.push(Region {
            kind: RegionKind::Obstacle,
            vertices: vec![a - n, b - n, b + n, a + n],
        });
    }
    Map::new(regions)
}

#[derive(Debug)]
struct RobotGuide {
    guidance: Guidance,
    /// A mission received before the robot had a pose.
    pending: Option<Mission>,
    last_wheels: (f64, f64),
    last_seq: u64,
    last_tick_ns: Option<u64>,
    /// Whether setpoints are being sent (a mission is under way, or its final stop is due).
    driving: bool,
    /// The plan id of the last path handed out by [`MissionControl::new_paths`].
    shown_plan: u64,
}

/// One setpoint to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutput {
    pub setpoint: Setpoint,
    pub progress: MissionProgress,
}

/// Every robot's guidance. See the module docs.
/// Spacing of the poses of a path handed out for display (RViz, the console): 5 cm, ten times
/// the planner's sampling, fine enough for any curve the robots can follow.
pub const SHOWN_PATH_STEP_M: f64 = 0.05;

#[derive(Debug)]
pub struct MissionControl {
    options: MissionOptions,
    grids: BTreeMap<u64, Arc<GridMap>>,
    robots: BTreeMap<String, RobotGuide>,
    map_error: Option<String>,
}

fn refused(mission: &Mission, reason: String) -> MissionProgress {
    MissionProgress {
        status: MissionStatus::Refused,
        id: mission.id.clone(),
        goal: Some(mission.goal),
        remaining_m: None,
        eta_s: None,
        reason: Some(reason),
    }
}

impl MissionControl {
    pub fn new(options: MissionOptions) -> Self {
        let map_error = match &options.map {
            None => Some("the fleet has no map".to_string()),
            Some(_) => None,
        };
        Self {
            options,
            grids: BTreeMap::new(),
            robots: BTreeMap::new(),
            map_error,
        }
    }

    /// The control period, ns.
    pub fn control_period_ns(&self) -> u64 {
        self.options.control_period_ns()
    }

    fn limits(&self, robot: &str, wheel_base_m: f64) -> RobotLimits {
        self.options
            .robots
            .get(robot)
            .copied()
            .unwrap_or_else(|| RobotLimits::with_wheel_base(wheel_base_m))
    }

    fn grid(&mut self, radius_m: f64) -> Result<Arc<GridMap>, String> {
        if let Some(e) = &self.map_error {
            return Err(e.clone());
        }
        let key = (radius_m * 1e6).round() as u64;
        if let Some(g) = self.grids.get(&key) {
            return Ok(g.clone());
        }
        let map = self.options.map.clone().ok_or("the fleet has no map")?;
        let grid = GridMap::new(map, GRID_RESOLUTION_M, radius_m).map_err(|e| e.to_string())?;
        let grid = Arc::new(grid);
        self.grids.insert(key, grid.clone());
        Ok(grid)
    }

    fn config(limits: &RobotLimits) -> GuidanceConfig {
        GuidanceConfig {
            planner: PlannerConfig {
                knots: Knots::Uniform,
                limits: SpeedLimits {
                    cruise_mps: limits.max_speed_mps,
                    max_wheel_speed_mps: limits.max_speed_mps,
                    max_accel_mps2: PLAN_ACCEL_SHARE * limits.max_accel_mps2,
                    max_lateral_accel_mps2: MAX_LATERAL_ACCEL_MPS2,
                    wheel_base_m: limits.wheel_base_m,
                },
            },
            follower: PathFollowerConfig::new(
                limits.wheel_base_m,
                limits.max_speed_mps,
                limits.max_accel_mps2,
            ),
            // Two robots' radii and 0.1 m to spare.
            safety_radius_m: 2.0 * limits.radius_m + 0.1,
            traffic_horizon_m: DEFAULT_TRAFFIC_HORIZON_M,
            max_replans: DEFAULT_MAX_REPLANS,
        }
    }

    /// Take a mission for `robot` (wheel base `wheel_base_m`) whose pose is `pose` (None while
    /// it is not localized: the mission then starts at its first pose). Returns its progress
    /// (refused with the reason, or active).
    pub fn on_mission(
        &mut self,
        robot: &str,
        wheel_base_m: f64,
        mission: Mission,
        pose: Option<Vector3<f64>>,
    ) -> MissionProgress {
        let limits = self.limits(robot, wheel_base_m);
        let grid = match self.grid(limits.radius_m) {
            Ok(g) => g,
            Err(reason) => return refused(&mission, reason),
        };
        if let Err(e) = crate::plan::validate_mission(&grid, &mission) {
            return refused(&mission, e.to_string());
        }
        let entry = self
            .robots
            .entry(robot.to_string())
            .or_insert_with(|| RobotGuide {
                guidance: Guidance::new(grid.clone(), Self::config(&limits)),
                pending: None,
                last_wheels: (0.0, 0.0),
                last_seq: 0,
                last_tick_ns: None,
                driving: false,
                shown_plan: 0,
            });
        match pose {
            None => {
                let progress = MissionProgress {
                    status: MissionStatus::Active,
                    id: mission.id.clone(),
                    goal: Some(mission.goal),
                    remaining_m: None,
                    eta_s: None,
                    reason: Some("waiting for the robot's first pose".to_string()),
                };
                entry.pending = Some(mission);
                progress
            }
            Some(pose) => {
                entry.pending = None;
                let wheels = entry.last_wheels;
                let _ = entry.guidance.start(mission, &pose, wheels);
                entry.driving = true;
                entry.guidance.progress()
            }
        }
    }

    /// The paths planned since the last call (a mission started or re-planned), each robot's
    /// as poses (x, y, tangent heading) at least [`SHOWN_PATH_STEP_M`] apart, ends included.
    pub fn new_paths(&mut self) -> Vec<(String, Vec<Pose2>)> {
        let mut out = Vec::new();
        for (id, r) in self.robots.iter_mut() {
            let Some((plan_id, path)) = r.guidance.plan() else {
                continue;
            };
            if plan_id == r.shown_plan {
                continue;
            }
            r.shown_plan = plan_id;
            let mut poses: Vec<Pose2> = Vec::new();
            let mut last_s = f64::NEG_INFINITY;
            let n = path.samples.len();
            for (i, p) in path.samples.iter().enumerate() {
                if p.s_m - last_s >= SHOWN_PATH_STEP_M || i + 1 == n {
                    poses.push(Pose2 {
                        x_m: p.point.x,
                        y_m: p.point.y,
                        yaw_rad: p.heading_rad,
                    });
                    last_s = p.s_m;
                }
            }
            out.push((id.clone(), poses));
        }
        out
    }

    /// Cancel `robot`'s mission (only if its id is `id`, when given): it stops at the next tick
    /// (one stop setpoint) and its progress says `cancelled`. Returns that progress, or why there
    /// was nothing to cancel.
    pub fn cancel(&mut self, robot: &str, id: Option<&str>) -> Result<MissionProgress, String> {
        let Some(r) = self.robots.get_mut(robot) else {
            return Err(format!("robot {robot} has no mission to cancel"));
        };
        let current = match &r.pending {
            Some(m) => m.id.clone(),
            None => r.guidance.progress().id,
        };
        if let Some(want) = id
            && current.as_deref() != Some(want)
        {
            return Err(format!(
                "cancel of mission {want}, but robot {robot}'s mission is {}",
                current.as_deref().unwrap_or("unnamed")
            ));
        }
        if let Some(m) = r.pending.take() {
            return Ok(MissionProgress {
                status: MissionStatus::Cancelled,
                id: m.id,
                goal: Some(m.goal),
                remaining_m: None,
                eta_s: None,
                reason: Some("cancelled by a client".to_string()),
            });
        }
        if r.guidance.cancel() {
            Ok(r.guidance.progress())
        } else {
            Err(format!("robot {robot}'s mission has already ended"))
        }
    }

    /// The mission progress of `robot`, if it ever had a mission.
    pub fn progress(&self, robot: &str) -> Option<MissionProgress> {
        self.robots.get(robot).map(|r| r.guidance.progress())
    }

    /// One control tick at `now_ns` with every robot's current pose. Returns the setpoints to
    /// publish and the progress of every robot with a mission.
    pub fn tick(
        &mut self,
        now_ns: u64,
        poses: &BTreeMap<String, Vector3<f64>>,
    ) -> (Vec<TickOutput>, Vec<(String, MissionProgress)>) {
        let period_ns = self.control_period_ns();
        // Start the missions that waited for a pose.
        for (id, r) in self.robots.iter_mut() {
            if let (Some(pose), true) = (poses.get(id), r.pending.is_some())
                && let Some(m) = r.pending.take()
            {
                let _ = r.guidance.start(m, pose, r.last_wheels);
                r.driving = true;
            }
        }
        let traffic: Vec<TrafficRobot> = poses
            .iter()
            .map(|(id, pose)| match self.robots.get(id) {
                Some(r) => r.guidance.traffic(id, pose),
                None => TrafficRobot {
                    id: id.clone(),
                    position: Point2::new(pose.x, pose.y),
                    upcoming: Vec::new(),
                    waiting: false,
                },
            })
            .collect();
        let mut out = Vec::new();
        let mut progress = Vec::new();
        for (id, r) in self.robots.iter_mut() {
            let Some(pose) = poses.get(id) else {
                if r.pending.is_none() {
                    progress.push((id.clone(), r.guidance.progress()));
                }
                continue;
            };
            if !r.driving {
                progress.push((id.clone(), r.guidance.progress()));
                r.last_tick_ns = Some(now_ns);
                continue;
            }
            let dt_ns = r
                .last_tick_ns
                .map(|t| now_ns.saturating_sub(t))
                .unwrap_or(period_ns)
                .clamp(1, SETPOINT_VALID_PERIODS * period_ns);
            r.last_tick_ns = Some(now_ns);
            let g = r.guidance.tick(id, pose, dt_ns as f64 * 1e-9, &traffic);
            let still = matches!(
                g.progress.status,
                MissionStatus::Active | MissionStatus::Waiting
            );
            r.last_wheels = (g.v_left_mps, g.v_right_mps);
            r.last_seq = (r.last_seq + 1).max(now_ns);
            out.push(TickOutput {
                setpoint: Setpoint {
                    robot: id.clone(),
                    seq: r.last_seq,
                    stamp_ns: now_ns,
                    v_left_mps: g.v_left_mps,
                    v_right_mps: g.v_right_mps,
                    valid_until_ns: now_ns + SETPOINT_VALID_PERIODS * period_ns,
                },
                progress: g.progress.clone(),
            });
            // After the end, one stop setpoint (this one) and no more.
            r.driving = still;
            progress.push((id.clone(), g.progress));
        }
        (out, progress)
    }
}
