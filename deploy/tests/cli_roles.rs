//! The roles started by hand: `lps edge` takes a scenario's camera by name.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::lps;

const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper-test2.toml");

#[test]
fn edge_takes_a_scenarios_camera_by_name() {
    // The camera is found; what fails is the router that is not there (port 1 on loopback).
    let (ok, _, err) = lps(&[
        "edge",
        "--scenario",
        SCENARIO,
        "--camera",
        "C1",
        "--connect",
        "tcp/127.0.0.1:1",
    ]);
    assert!(!ok);
    assert!(err.contains("zenoh session"), "{err}");
    assert!(!err.contains("--camera"), "{err}");
}

#[test]
fn edge_names_the_scenarios_cameras_when_the_name_is_not_one() {
    let (ok, _, err) = lps(&["edge", "--scenario", SCENARIO, "--camera", "C9"]);
    assert!(!ok);
    assert!(err.contains("--camera C9"), "{err}");
    assert!(err.contains("C1, C2, C3, C4"), "{err}");
}

#[test]
fn edge_without_a_scenario_says_a_camera_name_needs_one() {
    let (ok, _, err) = lps(&["edge", "--camera", "C1"]);
    assert!(!ok);
    assert!(err.contains("no such camera file"), "{err}");
}
