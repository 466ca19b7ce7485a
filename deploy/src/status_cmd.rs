//! `lps status`: ask the fleet for its state (`lps/fleet/state`, through
//! [`schemas::net::FleetClient`]) and print it as a table, with the edges' word on a camera
//! whose source gives no frames (`lps/cameras/*/source`). It is a Zenoh client like any other.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Result, bail};
use clap::Args;
use schemas::net::{ClientError, FleetClient, NetOptions};

#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Zenoh endpoint to connect to (the embedded system's, or a router's).
    #[arg(long, default_value = schemas::net::DEFAULT_LISTEN)]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 config file instead of --connect.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Print the state as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// How long to wait for the fleet's answer, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub timeout: f64,
}

pub async fn run(args: StatusArgs) -> Result<ExitCode> {
    let mut net = NetOptions::client_of(args.connect.clone());
    net.config_file = args.config.clone();
    let timeout = Duration::from_secs_f64(args.timeout.clamp(0.1, 600.0));
    let client = FleetClient::connect(&net).await?.with_timeout(timeout);
    let asked = client.fleet_state().await;
    // Each edge's word on its frame source: why a camera gives no frames (a pipeline stalled,
    // ended, failed). An edge that does not answer is only not said.
    let sources = match asked {
        Ok(_) => client.camera_sources().await.unwrap_or_else(|e| {
            tracing::debug!("the edges' sources: {e}");
            vec![]
        }),
        Err(_) => vec![],
    };
    client.close().await;
    let state = match asked {
        Ok(state) => state,
        Err(ClientError::NoFleet { key, .. }) => bail!(
            "no fleet answered on {key} within {:.1} s (is `lps up` or `lps fleet` running, and is {} its endpoint?)",
            args.timeout,
            args.connect.join(", ")
        ),
        Err(e) => return Err(e.into()),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&state)?);
    } else {
        print!("{}", viewers::status::table(&state));
        for s in &sources {
            if let Some(line) = viewers::status::source_line(s) {
                print!("{line}");
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
