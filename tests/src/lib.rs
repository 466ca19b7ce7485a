//! Support code shared by the cross-crate tests in `tests/tests/`: free loopback endpoints, a
//! Zenoh client of the system under test and its fleet (through [`FleetClient`]), recorders of the truth and the fleet's state;
//! [`traffic`], the multi-robot harness without transport; and [`browser`], a driver of a
//! headless Chromium for the web console's tests, and [`http`], a small HTTP client for them;
//! [`room`], the paper's room as a localization benchmark for camera calibrations.
#![allow(clippy::unwrap_used, clippy::expect_used)]

pub mod browser;
pub mod delivery;
pub mod foxglove;
pub mod http;
pub mod room;
pub mod traffic;
pub mod zenohd;

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use schemas::geometry::Pose2;
use schemas::keys;
use schemas::messages::{FleetState, RobotState, SimTruth};
use schemas::net::{FleetClient, NetOptions};

/// A free TCP endpoint on loopback (bind port 0, read it, let it go).
pub fn free_endpoint() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    drop(l);
    format!("tcp/127.0.0.1:{port}")
}

/// One test at a time drives a whole simulated building: they would only slow each other down
/// on a 2-core machine and blur the timing each of them measures.
pub static WORLD_LOCK: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// A Zenoh client of the system listening at `endpoint`. A client fails at once when nothing
/// listens yet (a role spawned just before may still be opening its session): it retries for
/// up to 10 s.
pub async fn client(endpoint: &str) -> zenoh::Session {
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        match NetOptions::client_of(vec![endpoint.to_string()])
            .open()
            .await
        {
            Ok(session) => return session,
            Err(e) if std::time::Instant::now() >= deadline => {
                panic!("no Zenoh session at {endpoint} within 10 s: {e}")
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
        }
    }
}

/// The fleet's state of one robot, if it answers within a second.
pub async fn robot_state(session: &zenoh::Session, robot: &str) -> Option<RobotState> {
    FleetClient::new(session.clone())
        .with_timeout(Duration::from_secs(1))
        .find_robot_state(robot)
        .await
        .ok()
        .flatten()
}

/// The fleet's state, if it answers within 2 s.
pub async fn fleet_state(session: &zenoh::Session) -> Option<FleetState> {
    FleetClient::new(session.clone())
        .with_timeout(Duration::from_secs(2))
        .fleet_state()
        .await
        .ok()
}

/// Every robot's ground truth as the simulated robots publish it.
#[derive(Debug, Clone, Default)]
pub struct TruthLog {
    inner: Arc<Mutex<BTreeMap<String, Vec<SimTruth>>>>,
}

impl TruthLog {
    /// Subscribe to `lps/sim/truth/*` on `session`; the subscriber lives as long as the session.
    pub async fn record(session: &zenoh::Session) -> TruthLog {
        let log = TruthLog::default();
        let inner = log.inner.clone();
        session
            .declare_subscriber(keys::all_sim_truth())
            .callback(move |s| {
                if let Ok(t) = schemas::decode::<SimTruth>(&s.payload().to_bytes()) {
                    inner
                        .lock()
                        .unwrap()
                        .entry(t.robot.clone())
                        .or_default()
                        .push(t);
                }
            })
            .background()
            .await
            .unwrap();
        log
    }

    pub fn latest(&self, robot: &str) -> Option<SimTruth> {
        self.inner
            .lock()
            .unwrap()
            .get(robot)
            .and_then(|v| v.last().cloned())
    }

    /// The truth at `stamp_ns`, interpolated between the samples around it.
    pub fn at(&self, robot: &str, stamp_ns: u64) -> Option<Pose2> {
        let m = self.inner.lock().unwrap();
        let v = m.get(robot)?;
        let i = v.iter().position(|t| t.stamp_ns >= stamp_ns)?;
        if v[i].stamp_ns == stamp_ns || i == 0 {
            return (v[i].stamp_ns == stamp_ns).then_some(v[i].pose);
        }
        let (a, b) = (&v[i - 1], &v[i]);
        let f = (stamp_ns - a.stamp_ns) as f64 / (b.stamp_ns - a.stamp_ns) as f64;
        Some(a.pose.lerp(&b.pose, f))
    }
}

/// Load a scenario of `deploy/scenarios/`.
pub fn scenario(name: &str) -> schemas::scenario::Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/scenarios")
        .join(name);
    schemas::scenario::Scenario::load(&path).unwrap()
}

/// The options of a console on a free loopback port with `auth`.
pub fn console_options(auth: viewers::web::Auth) -> viewers::web::WebOptions {
    viewers::web::WebOptions {
        addr: "127.0.0.1:0".parse().unwrap(),
        is_default: false,
        auth,
    }
}

/// Anyone on the host may watch and command.
pub fn open_console() -> viewers::web::Auth {
    viewers::web::Auth {
        token: None,
        private: false,
    }
}

/// A console on `world` as `lps up` serves it, on a free loopback port.
pub async fn console_of(
    world: &world::World,
    sc: &schemas::scenario::Scenario,
    auth: viewers::web::Auth,
) -> viewers::web::Running {
    world::start_console(&console_options(auth), world, sc)
        .await
        .unwrap()
}

/// Wait (up to `timeout`) until the console serves a state in which every robot of `sc` is
/// localized; the state.
pub async fn console_localized(
    addr: std::net::SocketAddr,
    sc: &schemas::scenario::Scenario,
    timeout: Duration,
) -> serde_json::Value {
    let deadline = std::time::Instant::now() + timeout;
    loop {
        let r = http::get(addr, "/api/state").await;
        if r.status == 200 {
            let state = r.json();
            let localized = sc.robots.iter().all(|spec| {
                state["robots"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .any(|s| s["robot"] == spec.id.as_str() && s["estimate"].is_object())
            });
            if localized {
                return state;
            }
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the console did not show every robot localized within {timeout:?}: {} {}",
            r.status,
            r.body
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
