//! `lps demo`: run a scenario end to end in one process (embedded Zenoh, simulated world,
//! accelerated), show progress, print per robot the paper's Table 1 and its localization error,
//! and write `report.json` and `trajectories.png` (see `world::report`, `world::picture`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use world::demo::{RunOptions, run};

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// The scenario to run (default: the built-in demo when the file is not there).
    #[arg(long, default_value = world::DEFAULT_SCENARIO)]
    pub scenario: PathBuf,
    /// Where to write report.json and trajectories.png.
    #[arg(long, default_value = "lps-demo-out")]
    pub out: PathBuf,
    /// Where the embedded system listens (outside clients, `lps status`, may join there).
    #[arg(long, default_value = schemas::net::DEFAULT_LISTEN)]
    pub listen: String,
    /// Sim time per host time (default: the scenario's).
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// The fleet speaks ROS 2 too (see `lps fleet --ros2`).
    #[arg(long)]
    pub ros2: bool,
    #[command(flatten)]
    pub ros2_args: crate::roles_cmd::Ros2Args,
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

pub async fn run_demo(args: DemoArgs) -> Result<ExitCode> {
    let web = args.web.options(Some(viewers::web::DEFAULT_WEB))?;
    let foxglove = args.foxglove.addr()?;
    let mut scenario = world::load_scenario(&args.scenario)?;
    if let Some(x) = args.time_scale {
        if !(x.is_finite() && x > 0.0 && x <= 100.0) {
            bail!("--time-scale must be in (0, 100], not {x}");
        }
        scenario.sim.time_scale = x;
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    eprintln!(
        "lps demo: scenario {} ({} robots, {} cameras, {} missions) at {}× real time, listening on {}",
        scenario.name,
        scenario.robots.len(),
        scenario.cameras.len(),
        scenario.missions.len(),
        scenario.sim.time_scale,
        args.listen
    );
    let wall = Instant::now();
    let opts = RunOptions {
        listen: args.listen.clone(),
        progress: true,
        ros2: args.ros2_args.options(args.ros2),
        web,
        foxglove,
        metrics: args.metrics.metrics,
        record: args.record.to(&args.scenario, "default")?,
    };
    let rec = run(&scenario, &opts).await?;
    let all_reached = world::demo::say_and_write(&scenario, &rec, &args.out, wall)?;
    Ok(if all_reached {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
