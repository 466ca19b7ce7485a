//! `lps`: one command for every LPS role and tool. Thin: each subcommand parses its arguments
//! and calls into the libraries (`schemas`, `edge`, `fleet`, `robot_agent`).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod beacons_cmd;
mod calibrate_cmd;
mod camera_cmd;
mod certs_cmd;
mod demo_cmd;
mod goto_cmd;
mod record_args;
mod replay_cmd;
mod roles_cmd;
mod status_cmd;

mod detect_cmd;
mod locate_cmd;
mod sim_cmd;

/// LPS: localize and guide fleets of mobile robots from static cameras and IR beacons.
#[derive(Debug, Parser)]
#[command(name = "lps", version, about, long_about = None)]
struct Cli {
    /// Log filter (tracing's EnvFilter syntax), e.g. `info`, `edge=debug`. Default: `RUST_LOG`, else `warn`.
    #[arg(long, global = true)]
    log: Option<String>,
    /// How log lines are written on stderr: `text` for people, `json` (one object a line:
    /// `timestamp`, `level`, `target`, `fields` with the `message`) for a log collector.
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Camera files: check one.
    #[command(subcommand)]
    Camera(camera_cmd::CameraCommand),
    /// TLS certificates: a site's private CA, and each role's certificate.
    #[command(subcommand)]
    Certs(certs_cmd::CertsCommand),
    /// Print the fleet's state (robots, modes, cameras, latency) as a table; a Zenoh client.
    Status(status_cmd::StatusArgs),
    /// Run a scenario end to end (default: four robots in the paper's building), print the
    /// paper's Table 1 per robot, write report.json and trajectories.png.
    Demo(demo_cmd::DemoArgs),
    /// Send a robot to a point (a mission on `lps/robots/{id}/mission`) and follow it.
    Goto(goto_cmd::GotoArgs),
    /// Run every role of a scenario in one process (simulated world, embedded Zenoh) until
    /// Ctrl-C.
    Up(roles_cmd::UpArgs),
    /// Run the fleet service (fusion, one EKF per robot, state queries).
    Fleet(roles_cmd::FleetArgs),
    /// Run an edge agent for one camera (detect beacons, publish observations).
    Edge(roles_cmd::EdgeArgs),
    /// Run a robot agent (setpoints in, odometry out; the simulated drive or a ROS 2 robot).
    Robot(roles_cmd::RobotArgs),
    /// Detect and tag beacons in grey images (paper §3).
    Detect(detect_cmd::DetectArgs),
    /// Calibrate cameras from images of the target (paper §2.2): intrinsics in the lab,
    /// extrinsics in place, chaining through shared target placements.
    #[command(subcommand)]
    Calibrate(calibrate_cmd::CalibrateCommand),
    /// Locate robots: detect their beacons in one image per calibrated camera and fuse the
    /// views into each robot's pose (paper §4).
    Locate(locate_cmd::LocateArgs),
    /// Run the fleet's core again on a recording (`--record`, one file or a split run's parts):
    /// its estimates, with --check how they differ from the live ones, with --channels what
    /// each channel costs.
    Replay(replay_cmd::ReplayArgs),
    /// The simulated world: render a camera's frame, draw a scenario's camera coverage.
    #[command(subcommand)]
    Sim(sim_cmd::SimCommand),
}

/// `--log-format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LogFormat {
    Text,
    Json,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.log.as_deref(), cli.log_format);
    let result = match cli.command {
        Command::Camera(cmd) => camera_cmd::run(cmd),
        Command::Certs(cmd) => certs_cmd::run(cmd),
        Command::Status(args) => block_on(status_cmd::run(args)),
        Command::Demo(args) => block_on(demo_cmd::run_demo(args)),
        Command::Goto(args) => block_on(goto_cmd::run(args)),
        Command::Up(args) => block_on(roles_cmd::up(args)),
        Command::Fleet(args) => block_on(roles_cmd::fleet(args)),
        Command::Edge(args) => block_on(roles_cmd::edge(args)),
        Command::Robot(args) => block_on(roles_cmd::robot(args)),
        Command::Detect(args) => detect_cmd::run(args),
        Command::Calibrate(cmd) => calibrate_cmd::run(cmd),
        Command::Locate(args) => locate_cmd::run(args),
        Command::Sim(cmd) => sim_cmd::run(cmd),
        Command::Replay(args) => replay_cmd::run(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Run an async command on a multi-threaded runtime (Zenoh needs one).
fn block_on<F: std::future::Future<Output = anyhow::Result<ExitCode>>>(
    f: F,
) -> anyhow::Result<ExitCode> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(f)
}

/// Warnings, but not Zenoh's start-up notice that scouting found nothing (scouting is off by
/// design: endpoints are explicit).
const DEFAULT_LOG: &str = "warn,zenoh::net::runtime::orchestrator=error";

fn init_logging(filter: Option<&str>, format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = match filter {
        Some(f) => EnvFilter::new(f),
        None => EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_LOG)),
    };
    let fmt = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => fmt.init(),
        LogFormat::Json => fmt.json().init(),
    }
}
