//! How to start a robot agent: [`Config`] (the robot, its wheels, its network and clocks),
//! built for a scenario's simulated robot ([`Config::simulated`]), a ROS 2 robot base
//! ([`Config::ros2`]), or field by field; handed to [`crate::run`] (one robot) or
//! [`crate::run_many`] (the robots of one host on one session).

use std::sync::Arc;

use schemas::beacon::BeaconDesign;
use schemas::clock::Clock;
use schemas::messages::{DEFAULT_MAX_ACCEL_MPS2, DEFAULT_MAX_SPEED_MPS, DEFAULT_WHEEL_BASE_M};
use schemas::net::NetOptions;
use schemas::scenario::{RobotSpec, Scenario};
use schemas::timesync::RoleTime;

use crate::drive::Drive;
use crate::intake::WheelLimits;
use crate::ros2_drive::{Ros2DriveConfig, Ros2DriveError};
use crate::sim::{SimRobot, SimRobotError};

/// The drive's integration step: 200 Hz (the simulated robot integrates at 200 Hz or more).
pub const DEFAULT_STEP_NS: u64 = 5_000_000;
/// Odometry every other step: 100 Hz (docs/DESIGN.md: at least 50 Hz).
pub const DEFAULT_ODOMETRY_EVERY: u64 = 2;

/// The wheels a robot agent drives.
#[derive(Debug)]
pub enum DriveSpec {
    /// A drive of its own (the simulated drive, a local motor controller).
    Local(Box<dyn Drive>),
    /// A ROS 2 robot reached over the agent's Zenoh session: `cmd_vel` out, `odom` in
    /// ([`crate::ros2_drive`]).
    Ros2(Ros2DriveConfig),
}

/// How to run one robot agent.
#[derive(Debug)]
pub struct Config {
    pub id: String,
    pub beacon: BeaconDesign,
    pub wheel_base_m: f64,
    pub limits: WheelLimits,
    pub drive: DriveSpec,
    pub net: NetOptions,
    /// The true time: the host's clock (the physics' clock in the simulated world), on which
    /// the drive is stepped.
    pub clock: Arc<dyn Clock>,
    /// The agent's times: its odometry stamps and its reading of setpoint deadlines, in fleet
    /// time.
    pub time: Arc<RoleTime>,
    pub step_ns: u64,
    pub odometry_every: u64,
    /// Publish ground truth (simulated drives).
    pub publish_truth: bool,
    /// Publish the truth every this many steps (1: every step); a camera carries a robot along
    /// its arc between two samples.
    pub truth_every: u64,
    /// Serve the process's metrics here (`--metrics`; the first robot's of a host counts).
    pub metrics: Option<std::net::SocketAddr>,
    /// Where the agent adds its metrics (one board for the robots of a process).
    pub board: schemas::net::metrics::Board,
}

/// A robot agent that cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(transparent)]
    Sim(#[from] SimRobotError),
    #[error(transparent)]
    Ros2(#[from] Ros2DriveError),
    #[error("robot {robot}: the truth rate must be a positive number of Hz, not {hz}")]
    TruthRate { robot: String, hz: f64 },
    #[error("no robot {robot:?} in the scenario (its robots: {known})")]
    UnknownRobot { robot: String, known: String },
    #[error("a beacon design is one robot's: give one robot with it, not {0}")]
    DesignOfMany(usize),
    #[error("the design is robot {design}'s, not {robot}'s")]
    DesignOfOther { design: String, robot: String },
    #[error("the wheel base must be a number of metres > 0, not {0}")]
    WheelBase(f64),
}

impl Config {
    /// The robot `spec` of `scenario` on the simulated drive: its physics on `clock` at the
    /// scenario's rate, its random processes seeded from the scenario's seed and its id, its
    /// odometry at the scenario's rate, its truth published every step; its stamps in `time`.
    pub fn simulated(
        scenario: &Scenario,
        spec: &RobotSpec,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Result<Config, ConfigError> {
        let seed = scenario.seed_of(&spec.id);
        let drive = SimRobot::new(spec, scenario.sim.physics_rate_hz, clock.now_ns(), seed)?;
        let step_ns = (1e9 / scenario.sim.physics_rate_hz).round().max(1.0) as u64;
        let odometry_every = (scenario.sim.physics_rate_hz / scenario.sim.odometry_rate_hz)
            .round()
            .max(1.0) as u64;
        Ok(Config {
            id: spec.id.clone(),
            beacon: spec.beacon.clone(),
            wheel_base_m: spec.wheel_base_m,
            limits: limits_of(spec),
            drive: DriveSpec::Local(Box::new(drive)),
            net,
            clock,
            time,
            step_ns,
            odometry_every,
            publish_truth: true,
            truth_every: 1,
            metrics: None,
            board: Default::default(),
        })
    }

    /// The robot of `beacon` (its id the design's robot) on a ROS 2 base driven as `drive`
    /// says, stepped every [`DEFAULT_STEP_NS`], odometry every [`DEFAULT_ODOMETRY_EVERY`]
    /// steps, no truth.
    pub fn ros2(
        beacon: BeaconDesign,
        limits: WheelLimits,
        drive: Ros2DriveConfig,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Result<Config, ConfigError> {
        drive.validate()?;
        Ok(Config {
            id: beacon.robot.clone(),
            wheel_base_m: drive.wheel_base_m,
            beacon,
            limits,
            drive: DriveSpec::Ros2(drive),
            net,
            clock,
            time,
            step_ns: DEFAULT_STEP_NS,
            odometry_every: DEFAULT_ODOMETRY_EVERY,
            publish_truth: false,
            truth_every: 1,
            metrics: None,
            board: Default::default(),
        })
    }

    /// Publish the truth `hz` times a second of the drive's steps (at most every step).
    pub fn with_truth_rate(mut self, hz: f64) -> Result<Config, ConfigError> {
        if !(hz.is_finite() && hz > 0.0) {
            return Err(ConfigError::TruthRate {
                robot: self.id.clone(),
                hz,
            });
        }
        let steps_per_s = 1e9 / self.step_ns.max(1) as f64;
        self.truth_every = (steps_per_s / hz).round().max(1.0) as u64;
        Ok(self)
    }
}

/// The robots of `scenario` a host runs: `ids` (`["all"]`: every one), the one robot's beacon
/// design replaced by `beacon` when given (it must be that robot's).
pub fn scenario_robots(
    scenario: &Scenario,
    ids: &[String],
    beacon: Option<&BeaconDesign>,
) -> Result<Vec<RobotSpec>, ConfigError> {
    let ids: Vec<&str> = if ids == ["all"] {
        scenario.robots.iter().map(|r| r.id.as_str()).collect()
    } else {
        ids.iter().map(String::as_str).collect()
    };
    if beacon.is_some() && ids.len() != 1 {
        return Err(ConfigError::DesignOfMany(ids.len()));
    }
    let mut specs = Vec::with_capacity(ids.len());
    for id in ids {
        let mut spec = scenario_robot(scenario, id)?;
        if let Some(b) = beacon {
            spec.beacon = own_design(b, id)?;
        }
        specs.push(spec);
    }
    Ok(specs)
}

/// The robot `id` of `scenario`.
pub fn scenario_robot(scenario: &Scenario, id: &str) -> Result<RobotSpec, ConfigError> {
    scenario
        .robot(id)
        .cloned()
        .ok_or_else(|| ConfigError::UnknownRobot {
            robot: id.to_string(),
            known: (scenario.robots.iter())
                .map(|r| r.id.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// `design`, when it is robot `id`'s.
pub fn own_design(design: &BeaconDesign, id: &str) -> Result<BeaconDesign, ConfigError> {
    if design.robot != id {
        return Err(ConfigError::DesignOfOther {
            design: design.robot.clone(),
            robot: id.to_string(),
        });
    }
    Ok(design.clone())
}

/// What a ROS 2 robot base is driven with when no scenario says: the wheel base given, else the
/// scenario robot's, else the fleet's default; the scenario robot's limits, else the fleet's
/// defaults for a robot known by its advert only.
pub fn ros2_base(
    wheel_base_m: Option<f64>,
    spec: Option<&RobotSpec>,
) -> Result<(f64, WheelLimits), ConfigError> {
    let wheel_base_m =
        (wheel_base_m.or(spec.map(|s| s.wheel_base_m))).unwrap_or(DEFAULT_WHEEL_BASE_M);
    if !(wheel_base_m.is_finite() && wheel_base_m > 0.0) {
        return Err(ConfigError::WheelBase(wheel_base_m));
    }
    let limits = match spec {
        Some(s) => limits_of(s),
        None => WheelLimits {
            max_speed_mps: DEFAULT_MAX_SPEED_MPS,
            max_accel_mps2: DEFAULT_MAX_ACCEL_MPS2,
        },
    };
    Ok((wheel_base_m, limits))
}

/// The wheel limits of a scenario's robot.
pub fn limits_of(spec: &RobotSpec) -> WheelLimits {
    WheelLimits {
        max_speed_mps: spec.max_speed_mps,
        max_accel_mps2: spec.max_accel_mps2,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use schemas::clock::HostClock;

    fn demo() -> Scenario {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/scenarios/demo.toml");
        Scenario::load(std::path::Path::new(path)).unwrap()
    }

    fn simulated(sc: &Scenario) -> Config {
        Config::simulated(
            sc,
            &sc.robots[0],
            NetOptions::peer_of("tcp/127.0.0.1:7447"),
            Arc::new(HostClock),
            Arc::new(RoleTime::shared()),
        )
        .unwrap()
    }

    #[test]
    fn a_simulated_robot_steps_and_reports_at_the_scenario_rates() {
        let sc = demo();
        let c = simulated(&sc);
        assert_eq!(c.id, sc.robots[0].id);
        assert_eq!(c.step_ns, (1e9 / sc.sim.physics_rate_hz).round() as u64);
        assert_eq!(
            c.odometry_every,
            (sc.sim.physics_rate_hz / sc.sim.odometry_rate_hz).round() as u64
        );
        assert!(c.publish_truth && c.truth_every == 1);
        assert!(matches!(c.drive, DriveSpec::Local(_)));
    }

    #[test]
    fn a_truth_rate_decimates_the_steps_and_must_be_positive() {
        let sc = demo();
        let c = simulated(&sc)
            .with_truth_rate(sc.sim.physics_rate_hz / 4.0)
            .unwrap();
        assert_eq!(c.truth_every, 4);
        let e = simulated(&sc).with_truth_rate(0.0).unwrap_err();
        assert!(e.to_string().contains("truth rate"), "{e}");
    }

    #[test]
    fn a_ros2_robot_is_named_by_its_design_and_its_wheel_base_checked() {
        let sc = demo();
        let design = sc.robots[0].beacon.clone();
        let limits = limits_of(&sc.robots[0]);
        let host = || {
            (
                NetOptions::peer_of("tcp/127.0.0.1:7447"),
                Arc::new(HostClock) as Arc<dyn Clock>,
                Arc::new(RoleTime::shared()),
            )
        };
        let (net, clock, time) = host();
        let drive = Ros2DriveConfig::new(&design.robot, 0.4);
        let c = Config::ros2(design.clone(), limits, drive, net, clock, time).unwrap();
        assert_eq!(
            (c.id.as_str(), c.wheel_base_m),
            (design.robot.as_str(), 0.4)
        );
        assert!(!c.publish_truth);
        let (net, clock, time) = host();
        let drive = Ros2DriveConfig::new(&design.robot, -1.0);
        assert!(Config::ros2(design, limits, drive, net, clock, time).is_err());
    }
}
