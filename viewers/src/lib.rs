//! What watches the fleet, each a Zenoh client of it: the operator's console (`web`), the live
//! Foxglove server (`foxglove`), the MCAP recorder (`record`), the replay of a recording
//! (`replay`), the fleet's state in words for a terminal (`status`) and as Prometheus metrics
//! (`metrics`). [`Viewers`]: the console, the Foxglove server and the metrics, each when asked for, started and stopped together (`lps up`,
//! `lps demo`, `lps fleet`). They are started as a role is: a [`Config`] handed to [`run`] (or
//! [`Config::start`] for a caller that holds them itself).

pub mod foxglove;
pub mod metrics;
pub mod record;
pub mod replay;
pub mod status;
pub mod web;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::Result;
use schemas::camera::Camera;
use schemas::clock::Clock;
use schemas::net::NetOptions;
use schemas::scenario::Scenario;

use crate::foxglove::FoxgloveServer;
use crate::web::{Running, SceneSource, WebOptions};

/// Which viewers to run, through which network, showing what.
#[derive(Debug, Clone)]
pub struct Config {
    /// The operator's console, when asked for.
    pub web: Option<WebOptions>,
    /// The Foxglove server's address, when asked for.
    pub foxglove: Option<SocketAddr>,
    /// The metrics' address, when asked for.
    pub metrics: Option<SocketAddr>,
    /// The metrics of the agents that run beside the fleet in this process, shown with its.
    pub board: Option<schemas::net::metrics::Board>,
    /// Their Zenoh session's options (beside the role they watch).
    pub net: NetOptions,
    /// The cameras they show.
    pub cameras: Vec<Camera>,
    /// The map and robots they draw.
    pub scene: SceneSource,
    /// What stamps what carries no stamp.
    pub clock: Arc<dyn Clock>,
    /// Who tells the user where they are (`lps up`, `lps fleet`, ...).
    pub who: String,
}

impl Config {
    /// The viewers of a run of `scenario` reached through `net`: its map and cameras, on
    /// `clock`.
    pub fn of_scenario(
        scenario: &Scenario,
        net: NetOptions,
        clock: Arc<dyn Clock>,
        (web, foxglove, metrics): (Option<WebOptions>, Option<SocketAddr>, Option<SocketAddr>),
        who: &str,
    ) -> Config {
        Config {
            web,
            foxglove,
            metrics,
            board: None,
            net,
            cameras: scenario.cameras.clone(),
            scene: SceneSource::of_scenario(scenario),
            clock,
            who: who.to_string(),
        }
    }

    /// Start them (see [`Viewers::beside`]).
    pub async fn start(self) -> Result<Viewers> {
        let Config {
            web,
            foxglove,
            metrics,
            board,
            net,
            cameras,
            scene,
            clock,
            who,
        } = self;
        let mut viewers =
            Viewers::beside(web.as_ref(), foxglove, &net, (cameras, scene), clock, &who).await?;
        if let Some(addr) = metrics {
            match crate::metrics::start(addr, &net, board).await {
                Ok(m) => {
                    eprintln!("{who}: Prometheus scrapes {}", m.url());
                    viewers.metrics = Some(m);
                }
                Err(e) => {
                    viewers.stop().await;
                    return Err(e);
                }
            }
        }
        Ok(viewers)
    }
}

/// Run the viewers of `config` until `shutdown` completes. When one cannot start, none is left
/// running and the error is returned at once.
pub async fn run(config: Config, shutdown: impl Future<Output = ()>) -> Result<()> {
    let viewers = config.start().await?;
    shutdown.await;
    viewers.stop().await;
    Ok(())
}

/// The viewers that run.
#[derive(Debug)]
pub struct Viewers {
    console: Option<Running>,
    foxglove: Option<FoxgloveServer>,
    metrics: Option<crate::metrics::MetricsServer>,
}

impl Viewers {
    /// Start the viewers asked for through `net`, with the cameras and scene they show and the
    /// clock that stamps what carries no stamp, telling the user (`who`: `lps up`, ...) where
    /// they are. When one cannot start, none is left running.
    pub async fn beside(
        web: Option<&WebOptions>,
        foxglove: Option<SocketAddr>,
        net: &NetOptions,
        (cameras, scene): (Vec<Camera>, SceneSource),
        clock: Arc<dyn Clock>,
        who: &str,
    ) -> Result<Viewers> {
        let console = match web {
            None => None,
            Some(w) => {
                let c = crate::web::start(w, net, cameras.clone(), scene.clone()).await?;
                eprintln!("{who}: the console is at {}", c.url());
                Some(c)
            }
        };
        let foxglove = match foxglove {
            None => None,
            Some(addr) => match crate::foxglove::start(addr, net, cameras, scene, clock).await {
                Ok(f) => {
                    eprintln!(
                        "{who}: Foxglove (or Lichtblick) connects to {} (see the README for the panels)",
                        f.url()
                    );
                    Some(f)
                }
                Err(e) => {
                    crate::web::stop_if_running(console).await;
                    return Err(e);
                }
            },
        };
        Ok(Viewers {
            console,
            foxglove,
            metrics: None,
        })
    }

    /// Stop them all (what goes wrong is logged: the run they watched is over).
    pub async fn stop(self) {
        crate::web::stop_if_running(self.console).await;
        crate::foxglove::stop_if_running(self.foxglove).await;
        crate::metrics::stop_if_running(self.metrics).await;
    }
}
