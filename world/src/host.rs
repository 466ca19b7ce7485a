//! `lps fleet`: the fleet service on a host of its own, with the console, the Foxglove server
//! and a recorder beside it when asked for. Started as a role is: a [`HostConfig`] handed to
//! [`run`].

use std::future::Future;
use std::net::SocketAddr;

use anyhow::{Result, anyhow};
use viewers::record::{Pending, RecordTo};
use viewers::web::{SceneSource, WebOptions};

/// The fleet and what watches it.
#[derive(Debug)]
pub struct HostConfig {
    /// The fleet service (its `tap` is the recorder's when `record` is given).
    pub fleet: fleet::Config,
    /// The operator's console, when asked for.
    pub web: Option<WebOptions>,
    /// The Foxglove server's address, when asked for.
    pub foxglove: Option<SocketAddr>,
    /// The fleet's Prometheus metrics' address, when asked for.
    pub metrics: Option<SocketAddr>,
    /// The map and robots the viewers draw.
    pub scene: SceneSource,
    /// Record the fleet's inputs and every key family (`--record`).
    pub record: Option<RecordTo>,
}

/// Run the fleet of `config` until it stops or `shutdown` completes; then stop the viewers, the
/// fleet and the recorder, in that order. The recording is created before the fleet starts, so
/// that a path that cannot be written is said at once.
pub async fn run(config: HostConfig, shutdown: impl Future<Output = ()>) -> Result<()> {
    let HostConfig {
        mut fleet,
        web,
        foxglove,
        metrics,
        scene,
        record,
    } = config;
    let pending = match &record {
        Some(to) => Some(Pending::create(to)?),
        None => None,
    };
    fleet.tap = pending.as_ref().map(|p| p.tap());
    let (beside, clock, cameras) = (
        fleet.net.beside(),
        fleet.clock.clone(),
        fleet.cameras.clone(),
    );
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let mut service = tokio::spawn(fleet::run(fleet, async {
        let _ = stopped.await;
    }));
    let recorder = match pending {
        None => None,
        Some(p) => Some(p.start(&beside, clock.clone()).await?),
    };
    let viewers = viewers::Config {
        web,
        foxglove,
        metrics,
        board: None,
        net: beside,
        cameras,
        scene,
        clock,
        who: "lps fleet".into(),
    };
    let viewers = match viewers.start().await {
        Ok(v) => v,
        Err(e) => {
            let _ = stop.send(());
            let _ = service.await;
            return Err(e);
        }
    };
    let ended = tokio::select! {
        _ = shutdown => None,
        r = &mut service => Some(r),
    };
    viewers.stop().await;
    let result = match ended {
        Some(r) => r,
        None => {
            let _ = stop.send(());
            service.await
        }
    };
    if let Some(r) = recorder
        && let Err(e) = r.finish_and_say("lps fleet").await
    {
        tracing::warn!("{e:#}");
    }
    result.map_err(|e| anyhow!("the fleet service stopped: {e}"))??;
    Ok(())
}
