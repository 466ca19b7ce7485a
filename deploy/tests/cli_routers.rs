//! The roles of a scenario started by hand, as a newcomer would, on two real `zenohd` routers in
//! a mesh (`deploy/zenoh/router.json5` and `router-2.json5`): the fleet on the first router,
//! the robot and the edges on the second, each a client with its own config and user; the
//! operator's `lps status` and `lps goto` on the first. The robot is localized and driven across
//! the mesh; the first router killed mid-mission and restarted, every role comes back by itself
//! within 10 s and the mission goes on to its goal.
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

    // The first router killed mid-mission and restarted where it was: every role comes back
    // by itself, and the mission goes on to its goal.
    let (ok, out, err) = operator(
        &["goto", "r1", "1.5", "0.0", "--speed", "0.3", "--no-wait"],
        &first,
    );
    assert!(ok, "{out}{err}");
    std::thread::sleep(Duration::from_millis(1500));
    let mut first = first;
    let endpoint = first.endpoint.clone();
    first.kill();
    std::thread::sleep(Duration::from_secs(2));
    let first = Zenohd::start_on("router.json5", &endpoint, None);
    let back = Instant::now();
    loop {
        let (ok, out, _) = operator(&["status", "--json"], &first);
        let fresh = ok
            && serde_json::from_str::<serde_json::Value>(&out).is_ok_and(|v| {
                let online = v["cameras"]
                    .as_array()
                    .map_or(0, |cs| cs.iter().filter(|c| c["online"] == true).count());
                let r = &v["robots"][0];
                online == 4
                    && r["mode"] == "vision"
                    && r["last_update_age_ns"].as_u64() < Some(500_000_000)
            });
        if fresh {
            break;
        }
        assert!(
            back.elapsed() < Duration::from_secs(10),
            "the roles did not come back within 10 s of the router's restart: {out}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    println!(
        "every role back {:.1} s after the restart",
        back.elapsed().as_secs_f64()
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let (_, out, _) = operator(&["status", "--json"], &first);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_default();
        let r = &v["robots"][0];
        if r["mission"]["status"] == "reached" {
            let x = r["estimate"]["pose"]["x_m"].as_f64().unwrap();
            assert!((x - 1.5).abs() < 0.02, "reached at x = {x}");
            break;
        }
        assert!(Instant::now() < deadline, "the mission did not go on: {r}");
        std::thread::sleep(Duration::from_millis(250));
    }
}
