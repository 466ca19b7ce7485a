//! Roles of a scenario as `lps` processes on real `zenohd` routers, as a newcomer starts them:
//! each a client of its router with its role's config and user; the operator's commands; the
//! simulator's truth heard on a router. Shared by the router and clock tests.
#![allow(dead_code)] // each test binary uses its own part

use std::process::{Child, Command, Stdio};
use std::time::Instant;

use crate::common::lps;

#[path = "../../../tests/src/zenohd.rs"]
pub mod zenohd;

pub use zenohd::{Zenohd, config};

/// Test 2 of the paper: robot r1 and four cameras.
pub const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper-test2.toml");

/// A role as its own `lps` process, a client of `router` with `client-{role}.json5`.
pub struct Role(pub Child);

impl Role {
    pub fn start(args: &[&str], role: &str, router: &Zenohd) -> Role {
        let cfg = config(&format!("client-{role}.json5"));
        let child = Command::new(env!("CARGO_BIN_EXE_lps"))
            .args(args)
            .arg("--config")
            .arg(&cfg)
            .args(["--connect", &router.endpoint])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        Role(child)
    }
}

impl Drop for Role {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub fn operator(args: &[&str], router: &Zenohd) -> (bool, String, String) {
    let cfg = config("client-operator.json5");
    let mut all: Vec<&str> = args.to_vec();
    all.extend([
        "--config",
        cfg.to_str().unwrap(),
        "--connect",
        &router.endpoint,
    ]);
    lps(&all)
}

/// Robot r1 of test 2 as a role of its own on `router`.
pub fn robot_role(router: &Zenohd) -> Role {
    let robot = [
        "robot",
        "--scenario",
        SCENARIO,
        "--id",
        "r1",
        "--drive",
        "sim",
    ];
    Role::start(&robot, "robot", router)
}

/// Test 2's camera `camera` as an edge of its own on `router`.
pub fn edge_role(camera: &str, router: &Zenohd) -> Role {
    let edge = ["edge", "--scenario", SCENARIO, "--camera", camera];
    Role::start(&edge, "edge", router)
}

/// Robot r1's true poses as the simulator puts them, each with when it was heard.
pub type Truth = std::sync::Arc<std::sync::Mutex<Vec<(Instant, schemas::messages::SimTruth)>>>;

/// Robot r1's true poses heard on `router` (on the returned runtime, for as long as it lives).
pub fn watch_truth(router: &Zenohd) -> (tokio::runtime::Runtime, Truth) {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let sink = seen.clone();
    let endpoint = router.endpoint.clone();
    rt.block_on(async move {
        let mut c = zenoh::Config::from_file(config("client-operator.json5")).unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
            .unwrap();
        let session = zenoh::open(c).await.unwrap();
        let sub = session
            .declare_subscriber(schemas::keys::sim_truth("r1"))
            .callback(move |s| {
                if let Ok(t) =
                    schemas::decode::<schemas::messages::SimTruth>(&s.payload().to_bytes())
                {
                    sink.lock().unwrap().push((Instant::now(), t));
                }
            })
            .await
            .unwrap();
        // Held for the runtime's life.
        std::mem::forget(sub);
        std::mem::forget(session);
    });
    (rt, seen)
}
