//! `--web`: the console's address as `lps fleet`, `lps up` and `lps demo` take it, and
//! `lps fleet --web` serving its map and state.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::net::SocketAddr;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{Running, free_port, get, lps};

const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper-test2.toml");

#[test]
fn a_console_beyond_loopback_needs_a_token_file() {
    let (ok, _, err) = lps(&["fleet", "--scenario", SCENARIO, "--web", "0.0.0.0:0"]);
    assert!(!ok);
    assert!(err.contains("not a loopback address"), "{err}");
    assert!(err.contains("--web-token-file"), "{err}");
}

#[test]
fn a_web_address_that_is_not_one_is_named() {
    for cmd in ["up", "demo", "fleet"] {
        let (ok, _, err) = lps(&[cmd, "--web", "localhost"]);
        assert!(!ok, "{cmd}");
        assert!(err.contains("--web localhost"), "{cmd}: {err}");
    }
    let (ok, _, err) = lps(&["fleet", "--web-private"]);
    assert!(!ok);
    assert!(err.contains("need --web"), "{err}");
}

#[tokio::test]
async fn lps_fleet_serves_its_map_and_state_on_the_web() {
    let (zenoh, web) = (free_port(), free_port());
    let addr: SocketAddr = format!("127.0.0.1:{web}").parse().unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_lps"))
        .args(["fleet", "--scenario", SCENARIO, "--listen"])
        .arg(format!("tcp/127.0.0.1:{zenoh}"))
        .args(["--web", &addr.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _fleet = Running(child);
    let deadline = Instant::now() + Duration::from_secs(20);
    let state = loop {
        if let Some((200, body)) = get(addr, "/api/state").await {
            break body;
        }
        assert!(Instant::now() < deadline, "no state on {addr} within 20 s");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let state: serde_json::Value = serde_json::from_str(&state).unwrap();
    // The scenario's robot, not localized: no edge nor robot runs.
    assert_eq!(state["robots"][0]["robot"], "r1");
    assert_eq!(state["robots"][0]["mode"], "uninitialized");
    let (status, map) = get(addr, "/api/map").await.unwrap();
    assert_eq!(status, 200);
    let map: serde_json::Value = serde_json::from_str(&map).unwrap();
    assert_eq!(map["map"]["free_space"].as_array().unwrap().len(), 2);
    assert_eq!(map["cameras"].as_array().unwrap().len(), 4);
    let (status, page) = get(addr, "/").await.unwrap();
    assert_eq!(status, 200);
    assert!(page.contains("LPS console"), "{page}");
}
