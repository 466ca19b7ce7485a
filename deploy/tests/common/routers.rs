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
        Role::start_with(
            args,
            &config(&format!("client-{role}.json5")),
            &router.endpoint,
        )
    }

    /// `lps ARGS --config CONFIG --connect ENDPOINT`.
    pub fn start_with(args: &[&str], cfg: &std::path::Path, endpoint: &str) -> Role {
        Role::start_logged(args, cfg, endpoint, None)
    }

    /// [`Role::start_with`], its stderr into `log` when given.
    pub fn start_logged(
        args: &[&str],
        cfg: &std::path::Path,
        endpoint: &str,
        log: Option<&std::path::Path>,
    ) -> Role {
        let stderr = match log {
            Some(p) => Stdio::from(std::fs::File::create(p).unwrap()),
            None => Stdio::null(),
        };
        let child = Command::new(env!("CARGO_BIN_EXE_lps"))
            .args(args)
            .arg("--config")
            .arg(cfg)
            .args(["--connect", endpoint])
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .unwrap();
        Role(child)
    }

    /// CPU seconds it has used (user and system), from /proc.
    pub fn cpu_s(&self) -> f64 {
        cpu_s(self.0.id())
    }
}

/// CPU seconds process `pid` has used (user and system), from /proc/PID/stat (ticks of 10 ms).
pub fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // The fields after the command's closing parenthesis: utime and stime are the 12th and 13th.
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<u64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|x| x.parse().ok())
        .collect();
    f.iter().sum::<u64>() as f64 / 100.0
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

/// The arguments of `scenario`'s simulated robot `id` as a role of its own.
pub fn robot_args<'a>(scenario: &'a str, id: &'a str) -> [&'a str; 7] {
    [
        "robot",
        "--scenario",
        scenario,
        "--id",
        id,
        "--drive",
        "sim",
    ]
}

/// Robot r1 of test 2 as a role of its own on `router`.
pub fn robot_role(router: &Zenohd) -> Role {
    Role::start(&robot_args(SCENARIO, "r1"), "robot", router)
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
