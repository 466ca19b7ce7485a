//! How to start an edge agent: [`Config`] (one camera, its frame source, its detector, its
//! network and clocks), built for a scenario's simulated camera ([`Config::simulated`]), its
//! projected camera ([`Config::projected`]), a directory of images ([`Config::directory`]) or a
//! ROS 2 camera ([`Config::ros2`]) or a GStreamer pipeline ([`Config::gstreamer`]), or field by
//! field; handed to [`crate::run`] (one camera) or
//! [`crate::run_many`] (the cameras of one host on one session).

use std::path::PathBuf;
use std::sync::Arc;

use schemas::beacon::BeaconRegistry;
use schemas::camera::Camera;
use schemas::clock::Clock;
use schemas::messages::DEFAULT_WHEEL_BASE_M;
use schemas::net::NetOptions;
use schemas::ros2::rmw::HashMode;
use schemas::scenario::{CameraTiming, Scenario};
use schemas::timesync::RoleTime;

use crate::agent::DEFAULT_FULL_SCAN_EVERY;
use crate::detect::DetectConfig;
use crate::sim::projected::ProjectedCamera;
use crate::sim::world::{SimWorld, WorldError};
use crate::source::{ScenarioCamera, SimFrameRenderer, SourceError};

/// Where an edge's frames come from.
#[derive(Debug)]
pub enum SourceSpec {
    /// The simulated camera, capturing as its `timing` says (on the shared trigger, frame k at
    /// k·period, or free-running at its own rate and phase; its driver's stamp latency and
    /// jitter, its dropped frames drawn from `seed`), rendered from the truth on
    /// `lps/sim/truth/*`.
    Sim {
        renderer: Box<dyn SimFrameRenderer>,
        timing: CameraTiming,
        seed: u64,
        /// Wheel base used to extrapolate a robot's truth a few ms ahead when needed.
        wheel_base_m: f64,
    },
    /// The simulated camera's observations without frames: each robot's discs projected from
    /// the truth with the detector's noise ([`crate::sim::projected`]), on the same trigger.
    Projected {
        camera: Box<ProjectedCamera>,
        timing: CameraTiming,
        seed: u64,
        wheel_base_m: f64,
    },
    /// The images of a directory, one every `1/rate_hz` seconds of the clock.
    Dir {
        dir: PathBuf,
        rate_hz: f64,
        looping: bool,
    },
    /// A ROS 2 camera: `sensor_msgs/msg/Image` (`mono8`, `mono16`) on `topic` (fully qualified,
    /// `/camera/image_raw`) in ROS 2 domain `domain`, each frame stamped with its header stamp.
    Ros2 {
        topic: String,
        domain: u32,
        mode: HashMode,
    },
    /// A GStreamer pipeline (`v4l2src device=/dev/video0 ! ...`), ended by the edge's own
    /// `videoconvert ! appsink` (feature `gstreamer`; without it the edge refuses to start),
    /// each frame stamped from its buffer's PTS less `stamp_latency_s`.
    Gst {
        pipeline: String,
        /// How long before its PTS a frame was exposed, s: the camera file's stamp latency.
        stamp_latency_s: f64,
    },
}

impl SourceSpec {
    /// The source as `lps edge --source` names it.
    pub fn name(&self) -> String {
        match self {
            SourceSpec::Sim { .. } => "sim".into(),
            SourceSpec::Projected { .. } => "projected".into(),
            SourceSpec::Dir { dir, .. } => dir.display().to_string(),
            SourceSpec::Ros2 { topic, .. } => format!("ros2:{topic}"),
            SourceSpec::Gst { pipeline, .. } => format!("gst:{pipeline}"),
        }
    }
}

/// How to run one edge agent.
#[derive(Debug)]
pub struct Config {
    pub camera: Camera,
    pub registry: BeaconRegistry,
    pub detect: DetectConfig,
    pub full_scan_every: u64,
    pub source: SourceSpec,
    pub net: NetOptions,
    /// The true time: the host's clock (the physics' clock in the simulated world), on which
    /// the camera is triggered.
    pub clock: Arc<dyn Clock>,
    /// The edge's times: how a capture instant is stamped in fleet time.
    pub time: Arc<RoleTime>,
    /// Serve the process's metrics here (`--metrics`; the first camera's of a host counts).
    pub metrics: Option<std::net::SocketAddr>,
    /// Where the agent adds its metrics (one board for the cameras of a process).
    pub board: schemas::net::metrics::Board,
}

/// A simulated camera that cannot be set up.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(transparent)]
    Source(#[from] SourceError),
    #[error(transparent)]
    World(#[from] WorldError),
}

impl Config {
    /// The edge of `camera` taking its frames from `source`: an empty registry (robots' designs
    /// are learned from their adverts), the detector's defaults (a real camera: the simulated
    /// XC-ST70CE-like sensor's gain), a whole-frame scan every [`DEFAULT_FULL_SCAN_EVERY`].
    pub fn new(
        camera: Camera,
        source: SourceSpec,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Config {
        Config {
            camera,
            registry: BeaconRegistry::default(),
            detect: DetectConfig::default(),
            full_scan_every: DEFAULT_FULL_SCAN_EVERY,
            source,
            net,
            clock,
            time,
            metrics: None,
            board: Default::default(),
        }
    }

    /// The simulated camera `camera` of `world` (one world may serve a host's cameras), rendering
    /// its frames: the scenario's registry and its sensor's detector settings. `camera` is the
    /// camera file the edge is given (see [`scenario_camera`]).
    pub fn simulated(
        world: &Arc<SimWorld>,
        camera: Camera,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Result<Config, ConfigError> {
        let scenario = world.scenario();
        let renderer = ScenarioCamera::new(world.clone(), &camera.name)?;
        let source = SourceSpec::Sim {
            renderer: Box::new(renderer),
            timing: scenario.timing(&camera.name),
            seed: scenario.seed_of(&format!("{}/stamps", camera.name)),
            wheel_base_m: first_wheel_base(scenario),
        };
        Ok(Config::of_scenario(
            scenario, camera, source, net, clock, time,
        ))
    }

    /// The projected camera `camera` of `world`: the detector's observations without frames,
    /// its noise seeded from the scenario's seed and the camera's name.
    pub fn projected(
        world: &Arc<SimWorld>,
        camera: Camera,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Result<Config, ConfigError> {
        let scenario = world.scenario();
        let seed = scenario.seed_of(&camera.name);
        let projected = ProjectedCamera::new(world.clone(), &camera.name, seed)?;
        let source = SourceSpec::Projected {
            camera: Box::new(projected),
            timing: scenario.timing(&camera.name),
            seed: scenario.seed_of(&format!("{}/stamps", camera.name)),
            wheel_base_m: first_wheel_base(scenario),
        };
        Ok(Config::of_scenario(
            scenario, camera, source, net, clock, time,
        ))
    }

    /// The images of `dir`, one every `1/rate_hz` seconds (again from the first after the last
    /// when `looping`).
    pub fn directory(
        camera: Camera,
        dir: PathBuf,
        rate_hz: f64,
        looping: bool,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Config {
        let source = SourceSpec::Dir {
            dir,
            rate_hz,
            looping,
        };
        Config::new(camera, source, net, clock, time)
    }

    /// A ROS 2 camera's images on `topic` (fully qualified) in ROS 2 `domain`, keys in `mode`.
    pub fn ros2(
        camera: Camera,
        topic: String,
        domain: u32,
        mode: HashMode,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Config {
        let source = SourceSpec::Ros2 {
            topic,
            domain,
            mode,
        };
        Config::new(camera, source, net, clock, time)
    }

    /// A camera through the GStreamer pipeline `pipeline` (the user's part, without the sink).
    pub fn gstreamer(
        camera: Camera,
        pipeline: String,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Config {
        let source = SourceSpec::Gst {
            pipeline,
            stamp_latency_s: camera.stamp_latency_s,
        };
        Config::new(camera, source, net, clock, time)
    }

    fn of_scenario(
        scenario: &Scenario,
        camera: Camera,
        source: SourceSpec,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        time: Arc<RoleTime>,
    ) -> Config {
        let mut config = Config::new(camera, source, net, clock, time);
        config.registry = scenario.beacon_registry();
        config.detect = detect_config(scenario);
        config
    }
}

/// The camera file an edge of `scenario`'s camera `name` (any case) is given: without its pose
/// when the scenario says it was not surveyed (the simulation still renders it where it is).
pub fn scenario_camera(scenario: &Scenario, name: &str) -> Option<Camera> {
    scenario
        .system_cameras()
        .into_iter()
        .find(|c| c.name.eq_ignore_ascii_case(name))
}

/// The detector's configuration for a scenario's simulated sensor: its shot-noise gain and
/// clipping level set the centroid covariances.
pub fn detect_config(scenario: &Scenario) -> DetectConfig {
    let mut config = DetectConfig::default();
    config.blobs.shot_noise_gain = scenario.sensor.shot_noise_gain;
    config.blobs.saturation = Some(scenario.sensor.saturation.clamp(0.0, 255.0).floor() as u32);
    config
}

/// The wheel base used to extrapolate a robot's truth a few ms ahead.
fn first_wheel_base(scenario: &Scenario) -> f64 {
    scenario
        .robots
        .first()
        .map(|r| r.wheel_base_m)
        .unwrap_or(DEFAULT_WHEEL_BASE_M)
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

    fn host() -> (NetOptions, Arc<dyn Clock>, Arc<RoleTime>) {
        (
            NetOptions::peer_of("tcp/127.0.0.1:7447"),
            Arc::new(HostClock),
            Arc::new(RoleTime::shared()),
        )
    }

    #[test]
    fn a_simulated_camera_takes_the_scenario_registry_sensor_and_frame_rate() {
        let sc = demo();
        let world = Arc::new(SimWorld::new(&sc).unwrap());
        let camera = scenario_camera(&sc, &sc.cameras[0].name.to_lowercase()).unwrap();
        let (net, clock, time) = host();
        let c = Config::simulated(&world, camera, net, clock, time).unwrap();
        assert_eq!(c.registry, sc.beacon_registry());
        assert_eq!(c.detect.blobs.shot_noise_gain, sc.sensor.shot_noise_gain);
        match c.source {
            SourceSpec::Sim {
                timing,
                wheel_base_m,
                ..
            } => {
                assert_eq!(timing, sc.timing(&sc.cameras[0].name));
                assert_eq!(wheel_base_m, sc.robots[0].wheel_base_m);
            }
            other => panic!("not a simulated source: {other:?}"),
        }
    }

    #[test]
    fn a_camera_the_world_does_not_have_is_refused() {
        let sc = demo();
        let world = Arc::new(SimWorld::new(&sc).unwrap());
        let mut camera = sc.system_cameras()[0].clone();
        camera.name = "nowhere".into();
        let (net, clock, time) = host();
        assert!(Config::projected(&world, camera, net, clock, time).is_err());
        assert!(scenario_camera(&sc, "nowhere").is_none());
    }
}
