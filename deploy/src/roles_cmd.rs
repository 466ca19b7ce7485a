//! The roles as commands: `lps fleet`, `lps edge`, `lps robot` (each its own process, for a
//! distributed deployment) and `lps up` (every role of a scenario in one process on an embedded
//! Zenoh network, with the simulated world).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::Args;
use schemas::beacon::{BeaconDesign, BeaconRegistry};
use schemas::clock::{Clock, HostClock};
use schemas::net::{DEFAULT_LISTEN, NetOptions};
use schemas::ros2::rmw::{self, HashMode};
use schemas::scenario::Scenario;
use schemas::timesync::{ClockSkew, RoleTime, SkewedClock};

/// How a role joins the Zenoh network.
#[derive(Debug, Clone, Args)]
pub struct NetArgs {
    /// Listen on this endpoint (a peer others can join), e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Connect to this endpoint (a router, or a listening peer).
    #[arg(long)]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 config file (router endpoints, user and password, ...).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Join as a peer of the endpoints given by --connect, not as a client of routers (a role
    /// that connects is a client unless told this).
    #[arg(long, default_value_t = false)]
    pub peer: bool,
}

impl NetArgs {
    pub fn options(&self) -> NetOptions {
        let (listen, connect) = (self.listen.clone(), self.connect.clone());
        NetOptions::of_role(listen, connect, self.config.clone(), self.peer)
    }
}

/// The simulated world's host clock: it reads the true time plus an offset and a drift, while
/// the physics (truth, rendering, exposure instants) keeps the true time.
#[derive(Debug, Clone, Args)]
pub struct ClockArgs {
    /// This host's clock reads the true time plus this many milliseconds (the simulated world).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub clock_offset_ms: f64,
    /// ... and runs this many parts per million fast (negative: slow), from the role's start.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub clock_drift_ppm: f64,
}

impl ClockArgs {
    /// The error, drifting from now.
    pub fn error(&self) -> Result<ClockSkew> {
        Ok(ClockSkew::new(
            self.clock_offset_ms,
            self.clock_drift_ppm,
            HostClock.now_ns(),
        )?)
    }

    /// The times of an edge or a robot agent: its host clock, set against the fleet's.
    pub fn role_time(&self) -> Result<Arc<RoleTime>> {
        Ok(Arc::new(RoleTime::synced(self.error()?)))
    }

    /// The fleet's clock: the host's, read through the error.
    pub fn fleet_clock(&self) -> Result<Arc<dyn Clock>> {
        Ok(SkewedClock::or_inner(Arc::new(HostClock), self.error()?))
    }
}

/// How a role speaks ROS 2 (rmw_zenoh's keys on the role's own Zenoh session).
#[derive(Debug, Clone, Args)]
pub struct Ros2Args {
    /// ROS 2 domain id
    #[arg(long, default_value_t = 0)]
    pub ros2_domain: u32,
    /// Humble's keys (TypeHashNotSupported) instead of Jazzy's RIHS01 hashes
    #[arg(long)]
    pub ros2_humble: bool,
}

impl Ros2Args {
    /// The fleet's ROS 2 options when `on` (`--ros2` given).
    pub fn options(&self, on: bool) -> Option<fleet::Ros2Options> {
        on.then(|| fleet::Ros2Options {
            domain: self.ros2_domain,
            mode: self.mode(),
        })
    }

    /// The key format to speak: Humble's or Jazzy's.
    pub fn mode(&self) -> HashMode {
        if self.ros2_humble {
            HashMode::Humble
        } else {
            HashMode::Rihs01
        }
    }
}

/// A ROS 2 topic given to `what` (a flag), fully qualified ([`rmw::full_topic`]).
fn ros2_topic(what: &str, topic: &str) -> Result<String> {
    rmw::full_topic(topic).map_err(|e| anyhow::anyhow!("{what}: {e}"))
}

/// `--method`: a fusion method by its name ([`fleet::localize::Method::NAMES`]).
pub fn method_parser() -> impl clap::builder::TypedValueParser<Value = fleet::localize::Method> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(fleet::localize::Method::NAMES)
        .try_map(|name| name.parse::<fleet::localize::Method>())
}

#[derive(Debug, Args)]
pub struct FleetArgs {
    /// Take cameras and robots from a scenario (more are learned from the network).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Camera files to start with (placed cameras; edges' cameras are learned too).
    #[arg(long = "camera")]
    pub cameras: Vec<PathBuf>,
    /// A beacon registry to start with (robots' adverts are learned too).
    #[arg(long)]
    pub beacons: Option<PathBuf>,
    /// How to fuse the views.
    #[arg(long, default_value = "default", value_parser = method_parser())]
    pub method: fleet::localize::Method,
    /// The cameras' frame rate, for the predictions of the next capture.
    #[arg(long, default_value_t = 30.0)]
    pub frame_rate: f64,
    /// Speak ROS 2 too: poses, /tf and paths out, goal poses in (rmw_zenoh's format).
    #[arg(long)]
    pub ros2: bool,
    #[command(flatten)]
    pub ros2_args: Ros2Args,
    #[command(flatten)]
    pub net: NetArgs,
    /// The operator's console (off unless --web ADDR).
    #[command(flatten)]
    pub web: viewers::web::WebArgs,
    #[command(flatten)]
    pub foxglove: viewers::foxglove::FoxgloveArgs,
    #[command(flatten)]
    pub metrics: viewers::metrics::MetricsArgs,
    /// Keep accepted missions, and the cameras and robots learned, in an embedded database in
    /// this directory; a fleet restarted with it resumes every mission under way.
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    #[command(flatten)]
    pub record: crate::record_args::RecordArgs,
    #[command(flatten)]
    pub clock: ClockArgs,
}

#[derive(Debug, Args)]
pub struct EdgeArgs {
    /// The camera file (with extrinsics, to name robots by their metric T), or with --scenario
    /// the name of one of the scenario's cameras (`--camera C1`). With --source sim or
    /// projected, several (`--camera C1,C2` or `--camera C1 --camera C2`) run in one process on
    /// one session: a camera host.
    #[arg(long = "camera", required = true, value_delimiter = ',')]
    pub cameras: Vec<PathBuf>,
    /// `sim` (render from the simulator's truth; needs --scenario), `projected` (what the
    /// detector would report, projected from the truth with its noise, no frames: for scale;
    /// needs --scenario), a directory of images,
    /// `ros2:TOPIC`: a ROS 2 camera's sensor_msgs/msg/Image (mono8 or mono16, the camera file's
    /// size), each frame stamped with its header stamp, e.g. `ros2:/camera/image_raw`, or
    /// `gst:PIPELINE`: any GStreamer pipeline, ended by the edge's own appsink (GRAY8 and
    /// GRAY16_LE as they are, other formats through videoconvert), each frame stamped from its
    /// buffer's PTS, e.g. `gst:v4l2src device=/dev/video0 ! video/x-raw,format=GRAY8` (a build
    /// with `--features gstreamer`; `lps camera list` shows the cameras GStreamer finds).
    #[arg(long, default_value = "sim")]
    pub source: String,
    /// The scenario, for the simulated camera (lighting, sensor) and its robots.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// A beacon registry to start with (robots' adverts are learned too).
    #[arg(long)]
    pub beacons: Option<PathBuf>,
    /// Frame rate of a directory source, frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub rate: f64,
    /// Replay a directory source forever.
    #[arg(long)]
    pub r#loop: bool,
    /// A whole-frame scan every N frames, to find robots nobody predicted.
    #[arg(long, default_value_t = edge::agent::DEFAULT_FULL_SCAN_EVERY)]
    pub full_scan_every: u64,
    /// The camera's noise (a simulated camera takes its scenario's sensor unless told).
    #[command(flatten)]
    pub sensor: crate::detect_cmd::SensorArgs,
    /// The ROS 2 camera of `--source ros2:TOPIC`.
    #[command(flatten)]
    pub ros2: Ros2Args,
    /// The edge's own metrics: its cameras' intake, clock and whether each is online.
    #[command(flatten)]
    pub metrics: viewers::metrics::MetricsArgs,
    #[command(flatten)]
    pub net: NetArgs,
    #[command(flatten)]
    pub clock: ClockArgs,
}

#[derive(Debug, Args)]
pub struct RobotArgs {
    /// The robot's id (a Zenoh key chunk). With --drive sim, several (`--id r1,r2` or `--id r1
    /// --id r2`) run in one process on one session; `--id all`: every robot of the scenario.
    #[arg(long = "id", required = true, value_delimiter = ',')]
    pub ids: Vec<String>,
    /// The robot's beacon design (one registry entry, or a registry holding only it).
    #[arg(long)]
    pub beacon: Option<PathBuf>,
    /// `sim`: the simulated differential drive (needs --scenario, which has the robot);
    /// `ros2`: a ROS 2 robot base, geometry_msgs/msg/Twist out on --cmd-vel and
    /// nav_msgs/msg/Odometry in on --odom (its header stamps must be on this host's clock).
    #[arg(long, default_value = "sim")]
    pub drive: String,
    /// The scenario with the robot: the simulated robot (--drive sim); for --drive ros2, its
    /// beacon, wheel base and limits.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// --drive ros2: the topic of the velocity commands [default: /cmd_vel]
    #[arg(long)]
    pub cmd_vel: Option<String>,
    /// --drive ros2: the topic of the robot's odometry [default: /odom]
    #[arg(long)]
    pub odom: Option<String>,
    /// --drive ros2: send geometry_msgs/msg/TwistStamped (frame base_link) instead of Twist.
    #[arg(long)]
    pub twist_stamped: bool,
    /// --drive ros2: the wheel base, metres [default: the scenario's robot's, else 0.35]
    #[arg(long)]
    pub wheel_base: Option<f64>,
    /// --drive sim: publish the simulator's truth this often, Hz [default: every physics
    /// step]; fewer truth messages for many robots, the cameras carrying each robot along its
    /// arc in between.
    #[arg(long)]
    pub truth_rate: Option<f64>,
    /// The ROS 2 robot of `--drive ros2`.
    #[command(flatten)]
    pub ros2: Ros2Args,
    /// The robot agent's own metrics: its intake and clock.
    #[command(flatten)]
    pub metrics: viewers::metrics::MetricsArgs,
    #[command(flatten)]
    pub net: NetArgs,
    #[command(flatten)]
    pub clock: ClockArgs,
}

#[derive(Debug, Args)]
pub struct UpArgs {
    /// The scenario to run (default: the built-in demo when the file is not there).
    #[arg(long, default_value = world::DEFAULT_SCENARIO)]
    pub scenario: PathBuf,
    /// Where the embedded system listens for outside Zenoh clients.
    #[arg(long, default_value = DEFAULT_LISTEN)]
    pub listen: String,
    /// Override the scenario's time scale (1 = real time).
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// Stop after this many seconds of sim time (default: run until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The fleet speaks ROS 2 too (see `lps fleet --ros2`).
    #[arg(long)]
    pub ros2: bool,
    #[command(flatten)]
    pub ros2_args: Ros2Args,
    /// The operator's console (on by default at 127.0.0.1:8080).
    #[command(flatten)]
    pub web: viewers::web::WebArgs,
    #[command(flatten)]
    pub foxglove: viewers::foxglove::FoxgloveArgs,
    #[command(flatten)]
    pub metrics: viewers::metrics::MetricsArgs,
    #[command(flatten)]
    pub record: crate::record_args::RecordArgs,
}

fn load_scenario(path: &std::path::Path) -> Result<Scenario> {
    Ok(world::load_scenario(path)?)
}

async fn ctrl_c() {
    if tokio::signal::ctrl_c().await.is_err() {
        std::future::pending::<()>().await;
    }
}

pub async fn fleet(args: FleetArgs) -> Result<ExitCode> {
    let clock = args.clock.fleet_clock()?;
    let record = match (&args.record.record, &args.scenario) {
        (None, _) => None,
        (Some(_), None) => {
            bail!("--record needs --scenario FILE (a replay rebuilds the fleet from it)")
        }
        (Some(_), Some(_)) if !args.cameras.is_empty() || args.beacons.is_some() => {
            bail!(
                "--record takes the fleet's cameras and robots from --scenario alone: leave out --camera and --beacons"
            )
        }
        (Some(_), Some(sc)) => args.record.to(sc, args.method.name())?,
    };
    let net = args.net.options();
    let (mut config, scene) = match &args.scenario {
        Some(path) => {
            let sc = load_scenario(path)?;
            let config = fleet::Config::from_scenario(&sc, net, clock)
                .with_context(|| path.display().to_string())?;
            (config, viewers::web::SceneSource::of_scenario(&sc))
        }
        None => {
            let mut config = fleet::Config::new(net, clock);
            config.estimator.frame_period_ns = (1e9 / args.frame_rate.max(0.1)) as u64;
            (config, viewers::web::SceneSource::without_map())
        }
    };
    config = config.with_files(&args.cameras, args.beacons.as_deref())?;
    config.estimator.method = args.method;
    config.ros2 = args.ros2_args.options(args.ros2);
    config.state_dir = args.state_dir.clone();
    let host = world::host::HostConfig {
        fleet: config,
        web: args.web.options(None)?,
        foxglove: args.foxglove.addr()?,
        metrics: args.metrics.metrics,
        scene,
        record,
    };
    world::host::run(host, ctrl_c()).await?;
    Ok(ExitCode::SUCCESS)
}

pub async fn edge(args: EdgeArgs) -> Result<ExitCode> {
    let source = edge::host::SourceName::parse(&args.source)?;
    // Loaded once for every camera of the process; a simulated host's cameras share one world.
    let scenario = match &args.scenario {
        Some(path) => Some((path.clone(), load_scenario(path)?)),
        None => None,
    };
    let registry = match &args.beacons {
        Some(p) => Some(BeaconRegistry::load(p)?),
        None => None,
    };
    let host = edge::host::HostSpec {
        cameras: args.cameras.clone(),
        source,
        scenario,
        registry,
        rate_hz: args.rate,
        looping: args.r#loop,
        ros2: (args.ros2.ros2_domain, args.ros2.mode()),
        net: args.net.options(),
        clock: Arc::new(HostClock),
        // The cameras of one host share its clock, and its exchanges with the fleet's.
        time: args.clock.role_time()?,
    };
    let mut all = host.configs()?;
    for config in &mut all {
        config.detect = args.sensor.apply(std::mem::take(&mut config.detect))?;
        config.full_scan_every = args.full_scan_every;
        config.metrics = args.metrics.metrics;
    }
    edge::run_many(all, ctrl_c()).await?;
    Ok(ExitCode::SUCCESS)
}

pub async fn robot(args: RobotArgs) -> Result<ExitCode> {
    match args.drive.as_str() {
        "sim" => {}
        "ros2" => return robot_ros2(args).await,
        other => bail!(
            "--drive {other}: `sim` (the simulated differential drive) or `ros2` (a ROS 2 robot base)"
        ),
    }
    let ros2_only = [
        ("--cmd-vel", args.cmd_vel.is_some()),
        ("--odom", args.odom.is_some()),
        ("--twist-stamped", args.twist_stamped),
        ("--wheel-base", args.wheel_base.is_some()),
    ];
    if let Some((flag, _)) = ros2_only.iter().find(|(_, given)| *given) {
        bail!("{flag} is for --drive ros2; --drive sim takes its robot from --scenario");
    }
    let Some(path) = &args.scenario else {
        bail!("--drive sim needs --scenario FILE (the robot's start pose and error model)");
    };
    let sc = load_scenario(path)?;
    let beacon = args.beacon.as_deref().map(BeaconDesign::load).transpose()?;
    let specs = robot_agent::config::scenario_robots(&sc, &args.ids, beacon.as_ref())
        .with_context(|| path.display().to_string())?;
    // The robots of one host share its clock, and its exchanges with the fleet's.
    let time = args.clock.role_time()?;
    let mut all = Vec::with_capacity(specs.len());
    for spec in &specs {
        let (net, clock) = (args.net.options(), Arc::new(HostClock));
        let mut config = robot_agent::Config::simulated(&sc, spec, net, clock, time.clone())?;
        if let Some(hz) = args.truth_rate {
            config = config.with_truth_rate(hz)?;
        }
        config.metrics = args.metrics.metrics;
        all.push(config);
    }
    robot_agent::run_many(all, ctrl_c()).await?;
    Ok(ExitCode::SUCCESS)
}

/// `lps robot --drive ros2`: the robot agent driving a ROS 2 base over the agent's session.
async fn robot_ros2(args: RobotArgs) -> Result<ExitCode> {
    let [id] = args.ids.as_slice() else {
        bail!("--drive ros2 drives one robot: give one --id");
    };
    if args.truth_rate.is_some() {
        bail!("--truth-rate is for --drive sim: a ROS 2 robot has no simulator's truth");
    }
    let spec = match &args.scenario {
        Some(path) => Some(
            robot_agent::config::scenario_robot(&load_scenario(path)?, id)
                .with_context(|| path.display().to_string())?,
        ),
        None => None,
    };
    let beacon = match (&args.beacon, &spec) {
        (Some(b), _) => robot_agent::config::own_design(&BeaconDesign::load(b)?, id)
            .with_context(|| b.display().to_string())?,
        (None, Some(spec)) => spec.beacon.clone(),
        (None, None) => bail!(
            "--drive ros2 needs the robot's beacon design: --beacon FILE, or --scenario FILE with robot {id:?}"
        ),
    };
    let (wheel_base_m, limits) =
        robot_agent::config::ros2_base(args.wheel_base, spec.as_ref()).context("--wheel-base")?;
    let mut drive = robot_agent::ros2_drive::Ros2DriveConfig::new(id, wheel_base_m);
    if let Some(t) = &args.cmd_vel {
        drive.cmd_vel_topic = ros2_topic("--cmd-vel", t)?;
    }
    if let Some(t) = &args.odom {
        drive.odom_topic = ros2_topic("--odom", t)?;
    }
    drive.twist_stamped = args.twist_stamped;
    drive.domain = args.ros2.ros2_domain;
    drive.mode = args.ros2.mode();
    let (net, clock, time) = (
        args.net.options(),
        Arc::new(HostClock),
        args.clock.role_time()?,
    );
    let mut config = robot_agent::Config::ros2(beacon, limits, drive, net, clock, time)?;
    config.metrics = args.metrics.metrics;
    robot_agent::run(config, ctrl_c()).await?;
    Ok(ExitCode::SUCCESS)
}

pub async fn up(args: UpArgs) -> Result<ExitCode> {
    let mut scenario = load_scenario(&args.scenario)?;
    if let Some(s) = args.time_scale {
        if !(s.is_finite() && s > 0.0) {
            bail!("--time-scale must be a positive number, not {s}");
        }
        scenario.sim.time_scale = s;
    }
    let config = world::up::UpConfig {
        scenario,
        listen: args.listen.clone(),
        ros2: args.ros2_args.options(args.ros2),
        record: args.record.to(&args.scenario, "default")?,
        web: args.web.options(Some(viewers::web::DEFAULT_WEB))?,
        foxglove: args.foxglove.addr()?,
        metrics: args.metrics.metrics,
        duration_s: args.duration,
    };
    world::up::run(config, ctrl_c())
        .await
        .with_context(|| args.scenario.display().to_string())?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        ros2: Ros2Args,
    }

    #[test]
    fn ros2_args_choose_the_domain_and_key_format() {
        let c = Cli::try_parse_from(["x"]).unwrap();
        assert_eq!((c.ros2.ros2_domain, c.ros2.mode()), (0, HashMode::Rihs01));
        let c = Cli::try_parse_from(["x", "--ros2-domain", "7", "--ros2-humble"]).unwrap();
        assert_eq!((c.ros2.ros2_domain, c.ros2.mode()), (7, HashMode::Humble));
    }
}
