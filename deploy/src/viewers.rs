//! What watches an embedded system (`lps up`, `lps demo`): the operator's console and the live
//! Foxglove server, each when asked for, started and stopped together.

use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::Result;
use schemas::camera::Camera;
use schemas::clock::HostClock;
use schemas::net::NetOptions;
use schemas::scenario::Scenario;

use crate::foxglove::FoxgloveServer;
use crate::web::{Running, SceneSource, WebOptions};
use crate::world::World;

/// The viewers that run.
#[derive(Debug)]
pub struct Viewers {
    console: Option<Running>,
    foxglove: Option<FoxgloveServer>,
}

impl Viewers {
    /// Start the console (`web`) and the Foxglove server (`foxglove`) that are asked for, on
    /// `world`, telling the user (`who`: `lps up`, ...) where they are. When one cannot start,
    /// none is left running.
    pub async fn start(
        web: Option<&WebOptions>,
        foxglove: Option<SocketAddr>,
        world: &World,
        scenario: &Scenario,
        who: &str,
    ) -> Result<Viewers> {
        let console = crate::web::start_asked(web, world, scenario, who).await?;
        match crate::foxglove::start_asked(foxglove, world, scenario, who).await {
            Ok(foxglove) => Ok(Viewers { console, foxglove }),
            Err(e) => {
                crate::web::stop_if_running(console).await;
                Err(e)
            }
        }
    }

    /// Start the viewers asked for beside a role (`lps fleet`), through `net`, with the role's
    /// cameras and scene.
    pub async fn beside(
        web: Option<&WebOptions>,
        foxglove: Option<SocketAddr>,
        net: &NetOptions,
        (cameras, scene): (Vec<Camera>, SceneSource),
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
        let clock = Arc::new(HostClock);
        let foxglove = match foxglove {
            None => None,
            Some(addr) => match crate::foxglove::start(addr, net, cameras, scene, clock).await {
                Ok(f) => {
                    eprintln!("{who}: Foxglove (or Lichtblick) connects to {}", f.url());
                    Some(f)
                }
                Err(e) => {
                    crate::web::stop_if_running(console).await;
                    return Err(e);
                }
            },
        };
        Ok(Viewers { console, foxglove })
    }

    /// Stop them all (what goes wrong is logged: the run they watched is over).
    pub async fn stop(self) {
        crate::web::stop_if_running(self.console).await;
        crate::foxglove::stop_if_running(self.foxglove).await;
    }
}
