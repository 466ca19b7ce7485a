//! The embedded world watched: recorded from its start (`--record`), with the console and the
//! Foxglove server as peers of its hub.

use std::net::SocketAddr;

use anyhow::Result;
use schemas::net::NetOptions;
use schemas::scenario::Scenario;
use viewers::Viewers;
use viewers::record::{Pending, RecordTo, Recorder};
use viewers::web::{Running, SceneSource, WebOptions};

use crate::World;

/// Start the embedded system of `scenario`, recorded when `record` says where.
pub async fn start_world(
    scenario: &Scenario,
    listen: &str,
    ros2: Option<fleet::Ros2Options>,
    record: Option<&RecordTo>,
) -> Result<(World, Option<Recorder>)> {
    let Some(to) = record else {
        return Ok((World::start_with(scenario, listen, ros2).await?, None));
    };
    let pending = Pending::create(to)?;
    let world = World::start_recorded(scenario, listen, ros2, Some(pending.tap())).await?;
    match pending
        .start(&NetOptions::peer_of(world.listen()), world.clock())
        .await
    {
        Ok(r) => Ok((world, Some(r))),
        Err(e) => {
            let _ = world.stop().await;
            Err(e)
        }
    }
}

/// Start the console (`web`) and the Foxglove server (`foxglove`) that are asked for, on
/// `world`: peers of its hub, with its scenario's map and cameras, on its clock.
pub async fn start_viewers(
    web: Option<&WebOptions>,
    (foxglove, metrics): (Option<SocketAddr>, Option<SocketAddr>),
    world: &World,
    scenario: &Scenario,
    who: &str,
) -> Result<Viewers> {
    viewers_of(world, scenario, web.cloned(), (foxglove, metrics), who)
        .start()
        .await
}

/// The viewers of `world` ([`viewers::Config`]): peers of its hub, with `scenario`'s map and
/// cameras, on its clock.
pub fn viewers_of(
    world: &World,
    scenario: &Scenario,
    web: Option<WebOptions>,
    (foxglove, metrics): (Option<SocketAddr>, Option<SocketAddr>),
    who: &str,
) -> viewers::Config {
    let net = NetOptions::peer_of(world.listen());
    let watch = (web, foxglove, metrics);
    let mut config = viewers::Config::of_scenario(scenario, net, world.clock(), watch, who);
    config.board = Some(world.board());
    config
}

/// The console of an embedded system (`lps up`, `lps demo`): a peer of its hub, the scenario's
/// map and cameras.
pub async fn start_console(
    opts: &WebOptions,
    world: &World,
    scenario: &Scenario,
) -> Result<Running> {
    let net = NetOptions::peer_of(world.listen());
    let scene = SceneSource::of_scenario(scenario);
    viewers::web::start(opts, &net, scenario.cameras.clone(), scene).await
}
