//! The roles as commands: `lps fleet`, `lps edge`, `lps robot` (each its own process, for a
//! distributed deployment) and `lps up` (every role of a scenario in one process on an embedded
//! Zenoh network, with the simulated world).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use schemas::beacon::{BeaconDesign, BeaconRegistry};
use schemas::camera::Camera;
use schemas::clock::HostClock;
use schemas::net::{DEFAULT_LISTEN, NetMode, NetOptions};
use schemas::scenario::Scenario;

use deploy::world::{self, World};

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
    /// Join as a client of the routers given by --connect (the default when connecting).
    #[arg(long, default_value_t = false)]
    pub peer: bool,
}

impl NetArgs {
    pub fn options(&self) -> NetOptions {
        let mode = if self.connect.is_empty() || self.peer {
            NetMode::Peer
        } else {
            NetMode::Client
        };
        let listen = if self.listen.is_empty() && self.connect.is_empty() && self.config.is_none() {
            vec![DEFAULT_LISTEN.to_string()]
        } else {
            self.listen.clone()
        };
        NetOptions {
            mode,
            listen,
            connect: self.connect.clone(),
            config_file: self.config.clone(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FuseMethod {
    Default,
    Paper,
    Plane,
}

impl FuseMethod {
    pub fn method(self) -> fleet::localize::Method {
        match self {
            FuseMethod::Default => fleet::localize::Method::Default,
            FuseMethod::Paper => fleet::localize::Method::Paper,
            FuseMethod::Plane => fleet::localize::Method::Plane,
        }
    }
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
    #[arg(long, value_enum, default_value_t = FuseMethod::Default)]
    pub method: FuseMethod,
    /// The cameras' frame rate, for the predictions of the next capture.
    #[arg(long, default_value_t = 30.0)]
    pub frame_rate: f64,
    #[command(flatten)]
    pub net: NetArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SourceKind {
    Sim,
}

#[derive(Debug, Args)]
pub struct EdgeArgs {
    /// The camera file (with extrinsics, to name robots by their metric T).
    #[arg(long)]
    pub camera: PathBuf,
    /// `sim` (render from the simulator's truth; needs --scenario) or a directory of images.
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
    #[command(flatten)]
    pub net: NetArgs,
}

#[derive(Debug, Args)]
pub struct RobotArgs {
    /// The robot's id (a Zenoh key chunk).
    #[arg(long)]
    pub id: String,
    /// The robot's beacon design (one registry entry, or a registry holding only it).
    #[arg(long)]
    pub beacon: Option<PathBuf>,
    /// `sim`: the simulated differential drive (needs --scenario, which has the robot).
    #[arg(long, default_value = "sim")]
    pub drive: String,
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub net: NetArgs,
}

#[derive(Debug, Args)]
pub struct UpArgs {
    /// The scenario to run (default: the built-in demo when the file is not there).
    #[arg(long, default_value = deploy::DEFAULT_SCENARIO)]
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
}

fn load_scenario(path: &std::path::Path) -> Result<Scenario> {
    Ok(deploy::load_scenario(path)?)
}

async fn ctrl_c() {
    if tokio::signal::ctrl_c().await.is_err() {
        std::future::pending::<()>().await;
    }
}

pub async fn fleet(args: FleetArgs) -> Result<ExitCode> {
    let mut cameras: Vec<Camera> = Vec::new();
    let mut robots: Vec<(BeaconDesign, f64)> = Vec::new();
    let mut frame_period_ns = (1e9 / args.frame_rate.max(0.1)) as u64;
    let mut missions = fleet::missions::MissionOptions::default();
    if let Some(path) = &args.scenario {
        let sc = load_scenario(path)?;
        missions = fleet::missions::MissionOptions::from_scenario(&sc)
            .with_context(|| format!("{}: the map", path.display()))?;
        cameras.extend(sc.cameras.iter().cloned());
        robots.extend(sc.robots.iter().map(|r| (r.beacon.clone(), r.wheel_base_m)));
        frame_period_ns = sc.frame_period_ns();
    }
    for path in &args.cameras {
        cameras.push(Camera::load(path)?);
    }
    if let Some(path) = &args.beacons {
        for d in BeaconRegistry::load(path)?.designs {
            robots.push((d, fleet::service::DEFAULT_WHEEL_BASE_M));
        }
    }
    let opts = fleet::transport::FleetOptions {
        net: args.net.options(),
        estimator: fleet::estimator::EstimatorConfig {
            method: args.method.method(),
            frame_period_ns,
            ..Default::default()
        },
        cameras,
        robots,
        clock: Arc::new(HostClock),
        missions,
    };
    fleet::transport::run(opts, ctrl_c()).await?;
    Ok(ExitCode::SUCCESS)
}

pub async fn edge(args: EdgeArgs) -> Result<ExitCode> {
    let camera = Camera::load(&args.camera)?;
    let mut registry = match &args.beacons {
        Some(p) => BeaconRegistry::load(p)?,
        None => BeaconRegistry::default(),
    };
    // A real camera: the detector's defaults (the simulated XC-ST70CE-like sensor's gain).
    let mut detect = edge::detect::DetectConfig::default();
    let source = if args.source == "sim" {
        let Some(path) = &args.scenario else {
            bail!("--source sim needs --scenario FILE (its lighting, sensor and robots)");
        };
        let sc = load_scenario(path)?;
        if registry.designs.is_empty() {
            registry = sc.beacon_registry();
        }
        detect = world::detect_config(&sc);
        world::sim_source(&sc, &camera)?
    } else {
        let dir = PathBuf::from(&args.source);
        if !dir.is_dir() {
            bail!(
                "--source {}: neither `sim` nor a directory of images",
                args.source
            );
        }
        edge::transport::SourceSpec::Dir {
            dir,
            rate_hz: args.rate,
            looping: args.r#loop,
        }
    };
    let detect = args.sensor.apply(detect)?;
    let opts = edge::transport::EdgeOptions {
        camera,
        registry,
        detect,
        full_scan_every: args.full_scan_every,
        source,
        net: args.net.options(),
        clock: Arc::new(HostClock),
    };
    edge::transport::run(opts, ctrl_c()).await?;
    Ok(ExitCode::SUCCESS)
}

pub async fn robot(args: RobotArgs) -> Result<ExitCode> {
    if args.drive != "sim" {
        bail!(
            "--drive {}: only `sim` (the simulated differential drive) exists here",
            args.drive
        );
    }
    let Some(path) = &args.scenario else {
        bail!("--drive sim needs --scenario FILE (the robot's start pose and error model)");
    };
    let sc = load_scenario(path)?;
    let Some(spec) = sc.robot(&args.id) else {
        bail!("{}: no robot {:?} in the scenario", path.display(), args.id);
    };
    let mut spec = spec.clone();
    if let Some(b) = &args.beacon {
        spec.beacon = BeaconDesign::load(b)?;
        if spec.beacon.robot != args.id {
            bail!(
                "{}: the design is robot {}'s, not {}'s",
                b.display(),
                spec.beacon.robot,
                args.id
            );
        }
    }
    let opts = world::robot_options(&sc, &spec, args.net.options(), Arc::new(HostClock))?;
    robot_agent::transport::run(opts, ctrl_c()).await?;
    Ok(ExitCode::SUCCESS)
}

pub async fn up(args: UpArgs) -> Result<ExitCode> {
    let mut sc = load_scenario(&args.scenario)?;
    if let Some(s) = args.time_scale {
        if !(s.is_finite() && s > 0.0) {
            bail!("--time-scale must be a positive number, not {s}");
        }
        sc.sim.time_scale = s;
    }
    let world = World::start(&sc, &args.listen)
        .await
        .with_context(|| format!("starting {}", args.scenario.display()))?;
    eprintln!(
        "lps up: scenario {} ({} cameras, {} robots) at ×{} on {}; `lps status` shows the fleet; Ctrl-C stops",
        sc.name,
        sc.cameras.len(),
        sc.robots.len(),
        sc.sim.time_scale,
        args.listen
    );
    let clock = world.clock();
    let stop_at = args.duration.map(|d| (d * 1e9) as u64);
    let until = async {
        match stop_at {
            Some(t) => loop {
                if clock.now_ns() >= t {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            },
            None => ctrl_c().await,
        }
    };
    tokio::select! {
        _ = until => {}
        _ = ctrl_c() => {}
    }
    world.stop().await?;
    Ok(ExitCode::SUCCESS)
}
