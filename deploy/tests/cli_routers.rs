//! The roles of a scenario started by hand, as a newcomer would, on two real `zenohd` routers in
//! a mesh (`deploy/zenoh/router.json5` and `router-2.json5`): the fleet on the first router,
//! the robot and the edges on the second, each a client with its own config and user; the
//! operator's `lps status` and `lps goto` on the first. The robot is localized and driven across
//! the mesh.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::lps;

#[path = "../../tests/src/zenohd.rs"]
#[allow(dead_code)]
mod zenohd;

use zenohd::{Zenohd, config};

const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper-test2.toml");

/// A role as its own `lps` process, a client of `router` with `client-{role}.json5`.
struct Role(Child);

impl Role {
    fn start(args: &[&str], role: &str, router: &Zenohd) -> Role {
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

fn operator(args: &[&str], router: &Zenohd) -> (bool, String, String) {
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

#[test]
fn roles_by_hand_on_two_routers_localize_and_drive_the_robot_across_the_mesh() {
    let first = Zenohd::start("router.json5", None);
    let second = Zenohd::start("router-2.json5", Some(&first.endpoint));
    let _fleet = Role::start(&["fleet", "--scenario", SCENARIO], "fleet", &first);
    let robot_args = [
        "robot",
        "--scenario",
        SCENARIO,
        "--id",
        "r1",
        "--drive",
        "sim",
    ];
    let _robot = Role::start(&robot_args, "robot", &second);
    let _edges: Vec<Role> = ["C1", "C2", "C3", "C4"]
        .iter()
        .map(|c| {
            Role::start(
                &["edge", "--scenario", SCENARIO, "--camera", c],
                "edge",
                &second,
            )
        })
        .collect();

    // The operator, on the first router, sees the robot localized by the cameras.
    let deadline = Instant::now() + Duration::from_secs(40);
    let state = loop {
        let (ok, out, err) = operator(&["status", "--json"], &first);
        if ok
            && let Ok(v) = serde_json::from_str::<serde_json::Value>(&out)
            && let Some(r) = v["robots"].as_array().and_then(|rs| rs.first())
            && r["estimate"].is_object()
            && r["mode"] != "odometry_only"
        {
            break v;
        }
        assert!(
            Instant::now() < deadline,
            "r1 not localized through the routers within 40 s: {out}{err}\n{}\n{}",
            first.log(),
            second.log()
        );
        std::thread::sleep(Duration::from_millis(500));
    };
    let cameras = state["cameras"].as_array().unwrap();
    assert!(
        cameras.iter().filter(|c| c["online"] == true).count() >= 2,
        "{state}"
    );
    // A mission from the operator: the fleet's setpoints cross the mesh to the robot.
    let (ok, out, err) = operator(&["goto", "r1", "0.5", "0.0", "--speed", "0.3"], &first);
    assert!(ok, "{out}{err}");
    assert!(out.contains("r1 Reached at"), "{out}{err}");
}
