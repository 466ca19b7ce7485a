//! `lps up`: every role of a scenario in one process ([`World`]), recorded from its start when
//! asked, watched by the console and the Foxglove server when asked, until a span of sim time
//! has passed or `shutdown` completes. Started as a role is: an [`UpConfig`] handed to [`run`].

use std::future::Future;
use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{Context, Result};
use schemas::scenario::Scenario;
use viewers::record::RecordTo;
use viewers::web::WebOptions;

use crate::{World, start_viewers, start_world};

/// How often the sim clock is read for `duration_s`, host time.
const DURATION_POLL: Duration = Duration::from_millis(50);

/// What `lps up` runs.
#[derive(Debug, Clone)]
pub struct UpConfig {
    pub scenario: Scenario,
    /// Where the hub listens for outside Zenoh clients.
    pub listen: String,
    /// The fleet speaks ROS 2 too.
    pub ros2: Option<fleet::Ros2Options>,
    /// Record from the start (`--record`).
    pub record: Option<RecordTo>,
    /// The operator's console and the Foxglove server, when asked for.
    pub web: Option<WebOptions>,
    pub foxglove: Option<SocketAddr>,
    /// The fleet's Prometheus metrics, when asked for.
    pub metrics: Option<SocketAddr>,
    /// Stop after this much sim time, seconds (`None`: at `shutdown`).
    pub duration_s: Option<f64>,
}

/// Run the world of `config` until its duration has passed or `shutdown` completes; then stop
/// the viewers, the roles and the recorder, in that order. Says on stderr what runs and where.
pub async fn run(config: UpConfig, shutdown: impl Future<Output = ()>) -> Result<()> {
    let UpConfig {
        scenario: sc,
        listen,
        ros2,
        record,
        web,
        foxglove,
        metrics,
        duration_s,
    } = config;
    let (world, recorder) = start_world(&sc, &listen, ros2, record.as_ref())
        .await
        .with_context(|| format!("starting scenario {}", sc.name))?;
    eprintln!(
        "lps up: scenario {} ({} cameras, {} robots) at ×{} on {listen}; `lps status` shows the fleet; Ctrl-C stops",
        sc.name,
        sc.cameras.len(),
        sc.robots.len(),
        sc.sim.time_scale,
    );
    let viewers =
        match start_viewers(web.as_ref(), (foxglove, metrics), &world, &sc, "lps up").await {
            Ok(v) => v,
            Err(e) => {
                let _ = world.stop().await;
                return Err(e);
            }
        };
    tokio::select! {
        _ = sim_time_passed(&world, duration_s) => {}
        _ = shutdown => {}
    }
    viewers.stop().await;
    world.stop().await?;
    if let Some(r) = recorder {
        r.finish_and_say("lps up").await?;
    }
    Ok(())
}

/// Completes once the world's clock reads `duration_s` seconds; never without one.
async fn sim_time_passed(world: &World, duration_s: Option<f64>) {
    let Some(d) = duration_s else {
        return std::future::pending().await;
    };
    let clock = world.clock();
    let stop_at = (d * 1e9) as u64;
    while clock.now_ns() < stop_at {
        tokio::time::sleep(DURATION_POLL).await;
    }
}
