//! The embedded world: every role of a scenario in one process (`lps up`, `lps demo`, the
//! end-to-end tests): a hub session listening where outside clients join and publishing
//! `lps/sim/clock`, the fleet, one robot agent per robot (simulated drive) and one edge agent per
//! camera (simulated camera), each with its own Zenoh session in peer mode on loopback (multicast
//! off, explicit endpoints). The roles meet only on the wire; they share the simulation's clock
//! the way processes on one host share the host clock. Each role is started as any caller
//! starts it: its library's `Config` (built from the scenario) handed to its `run`.
//!
//! Beside it: `lps up` (`up`), `lps fleet`'s fleet with its viewers (`host`), the demo run (`demo`), its report (`report`) and pictures
//! (`picture`), and the built-in demo scenario (`load_scenario`).

pub mod demo;
pub mod host;
pub mod picture;
pub mod report;
mod scenario_file;
pub mod up;
mod watched;

pub use scenario_file::{DEFAULT_SCENARIO, load_scenario, scenario_text};
pub use watched::{start_console, start_viewers, start_world};

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use edge::sim::world::SimWorld;
use schemas::clock::{Clock, SimClockSource};
use schemas::codec::POSTCARD_ENCODING;
use schemas::keys::{self, Role};
use schemas::messages::SimClock;
use schemas::net::NetOptions;
use schemas::net::metrics::Board;
use schemas::scenario::Scenario;
use schemas::timesync::RoleTime;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use zenoh::bytes::Encoding;

/// `lps/sim/clock` is announced this often (host time).
const CLOCK_PERIOD: Duration = Duration::from_millis(10);
/// Sim time starts here, so that stamps are never near zero (1 s).
pub const SIM_START_NS: u64 = 1_000_000_000;

/// A running embedded system.
#[derive(Debug)]
pub struct World {
    clock: Arc<SimClockSource>,
    stop: watch::Sender<bool>,
    roles: Vec<(String, JoinHandle<Result<()>>)>,
    /// Roles that can be stopped and restarted one by one (cameras, for failure tests).
    edge_stops: BTreeMap<String, watch::Sender<bool>>,
    listen: String,
    /// The simulated world every camera renders from, built once.
    sim: Arc<SimWorld>,
    /// Where the edges and robot agents add their metrics.
    board: Board,
}

fn stopper(rx: &watch::Receiver<bool>) -> impl std::future::Future<Output = ()> + Send + 'static {
    let mut rx = rx.clone();
    async move {
        let _ = rx.wait_for(|stop| *stop).await;
    }
}

impl World {
    /// Start every role of `scenario`, the hub listening on `listen`.
    pub async fn start(scenario: &Scenario, listen: &str) -> Result<World> {
        World::start_with(scenario, listen, None).await
    }

    /// [`World::start`], the fleet also speaking ROS 2 when `ros2` is given.
    pub async fn start_with(
        scenario: &Scenario,
        listen: &str,
        ros2: Option<fleet::Ros2Options>,
    ) -> Result<World> {
        World::start_recorded(scenario, listen, ros2, None).await
    }

    /// [`World::start_with`], the fleet's inputs and estimates handed to `tap` (a recorder).
    pub async fn start_recorded(
        scenario: &Scenario,
        listen: &str,
        ros2: Option<fleet::Ros2Options>,
        tap: Option<tokio::sync::mpsc::Sender<fleet::tap::Tapped>>,
    ) -> Result<World> {
        let clock = Arc::new(SimClockSource::new(SIM_START_NS, scenario.sim.time_scale));
        let (stop, stop_rx) = watch::channel(false);
        let mut roles: Vec<(String, JoinHandle<Result<()>>)> = Vec::new();

        // The hub: the network's meeting point and the simulator's clock.
        let hub = NetOptions::hub(listen)
            .open()
            .await
            .with_context(|| format!("listening on {listen}"))?;
        {
            let clock = clock.clone();
            let stopped = stopper(&stop_rx);
            roles.push((
                "sim-clock".into(),
                tokio::spawn(async move {
                    let _token = hub
                        .liveliness()
                        .declare_token(keys::alive(Role::Sim, "clock"))
                        .await
                        .map_err(|e| anyhow!("{e}"))?;
                    let publisher = hub
                        .declare_publisher(keys::SIM_CLOCK)
                        .encoding(Encoding::from(POSTCARD_ENCODING))
                        .await
                        .map_err(|e| anyhow!("{e}"))?;
                    tokio::pin!(stopped);
                    loop {
                        let msg = SimClock {
                            stamp_ns: clock.now_ns(),
                            time_scale: clock.time_scale(),
                        };
                        if let Ok(b) = schemas::encode(&msg) {
                            let _ = publisher.put(b).await;
                        }
                        tokio::select! {
                            _ = &mut stopped => break,
                            _ = tokio::time::sleep(CLOCK_PERIOD) => {}
                        }
                    }
                    drop(publisher);
                    hub.close().await.map_err(|e| anyhow!("{e}"))?;
                    Ok(())
                }),
            ));
        }
        let peer = || NetOptions::peer_of(listen);

        let mut fleet = fleet::Config::from_scenario(scenario, peer(), clock.clone())?;
        fleet.ros2 = ros2;
        fleet.tap = tap;
        let stopped = stopper(&stop_rx);
        roles.push((
            "fleet".into(),
            tokio::spawn(async move { Ok(fleet::run(fleet, stopped).await?) }),
        ));

        let board = Board::new();
        for spec in &scenario.robots {
            let mut robot = robot_agent::Config::simulated(
                scenario,
                spec,
                peer(),
                clock.clone(),
                Arc::new(RoleTime::shared()),
            )?;
            robot.board = board.clone();
            let stopped = stopper(&stop_rx);
            roles.push((
                format!("robot {}", spec.id),
                tokio::spawn(async move { Ok(robot_agent::run(robot, stopped).await?) }),
            ));
        }

        let mut world = World {
            clock,
            stop,
            roles,
            edge_stops: BTreeMap::new(),
            listen: listen.to_string(),
            sim: Arc::new(SimWorld::new(scenario)?),
            board,
        };
        for cam in &scenario.cameras {
            world.start_edge(&cam.name)?;
        }
        Ok(world)
    }

    /// Start (or restart) the edge agent of one of the scenario's cameras.
    pub fn start_edge(&mut self, camera: &str) -> Result<()> {
        let scenario = self.sim.scenario();
        let cam = edge::config::scenario_camera(scenario, camera)
            .ok_or_else(|| anyhow!("no camera {camera} in scenario {}", scenario.name))?;
        let mut config = edge::Config::simulated(
            &self.sim,
            cam,
            NetOptions::peer_of(&self.listen),
            self.clock.clone(),
            Arc::new(RoleTime::shared()),
        )?;
        config.board = self.board.clone();
        let (tx, rx) = watch::channel(false);
        let mut all = self.stop.subscribe();
        let stopped = async move {
            let mut rx = rx;
            tokio::select! {
                _ = rx.wait_for(|s| *s) => {}
                _ = all.wait_for(|s| *s) => {}
            }
        };
        self.edge_stops.insert(camera.to_string(), tx);
        self.roles.push((
            format!("edge {camera}"),
            tokio::spawn(async move { Ok(edge::run(config, stopped).await?) }),
        ));
        Ok(())
    }

    /// Stop the edge agent of one camera (the camera "goes off").
    pub fn stop_edge(&mut self, camera: &str) {
        if let Some(tx) = self.edge_stops.remove(camera) {
            let _ = tx.send(true);
        }
    }

    pub fn clock(&self) -> Arc<dyn Clock> {
        self.clock.clone()
    }

    /// The metrics of its edges and robot agents.
    pub fn board(&self) -> Board {
        self.board.clone()
    }

    pub fn listen(&self) -> &str {
        &self.listen
    }

    /// Stop every role and wait for them; the first role error is returned.
    pub async fn stop(self) -> Result<()> {
        let _ = self.stop.send(true);
        let mut first_err = None;
        for (name, handle) in self.roles {
            match tokio::time::timeout(Duration::from_secs(10), handle).await {
                Ok(Ok(Ok(()))) => {}
                Ok(Ok(Err(e))) => {
                    first_err.get_or_insert(e.context(name));
                }
                Ok(Err(join)) => {
                    first_err.get_or_insert(anyhow!("{name} panicked: {join}"));
                }
                Err(_) => {
                    first_err.get_or_insert(anyhow!("{name} did not stop within 10 s"));
                }
            }
        }
        match first_err {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
