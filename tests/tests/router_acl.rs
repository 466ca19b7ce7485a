//! The router configurations of a distributed deployment (`deploy/zenoh/router.json5`, and
//! `router-2.json5` joining it) run unchanged by real `zenohd` routers on loopback, every role a
//! client with its own config (`client-{role}.json5`) and user: what the access-control rules
//! let through and what they stop, on each router of a mesh; and a wrong password refused.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use lps_tests::delivery::{delivered, listen};
use lps_tests::zenohd::{Zenohd, client_as, config, password};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_router_lets_each_role_put_only_its_own_keys() {
    let router = Zenohd::start("router.json5", None);
    let ep = router.endpoint.as_str();
    let operator = client_as("operator", ep).await;
    let (inbox, _sub) = listen(&operator).await;
    let robot = client_as("robot", ep).await;
    let fleet = client_as("fleet", ep).await;
    let edge = client_as("edge", ep).await;
    // Let the subscription reach the router.
    tokio::time::sleep(Duration::from_millis(300)).await;

    let r1_odo = "lps/robots/r1/odometry";
    let fleet_marker = "lps/robots/r1/prediction";
    let edge_marker = "lps/cameras/C1/observations";
    // A robot: its own odometry, not another robot's, not setpoints.
    assert!(delivered(&robot, r1_odo, r1_odo, &inbox).await);
    assert!(!delivered(&robot, "lps/robots/r2/odometry", r1_odo, &inbox).await);
    assert!(!delivered(&robot, "lps/robots/r1/setpoint", r1_odo, &inbox).await);
    // The fleet: setpoints and predictions, not odometry or observations.
    assert!(delivered(&fleet, "lps/robots/r1/setpoint", fleet_marker, &inbox).await);
    assert!(!delivered(&fleet, r1_odo, fleet_marker, &inbox).await);
    assert!(!delivered(&fleet, edge_marker, fleet_marker, &inbox).await);
    // An edge: observations only.
    assert!(delivered(&edge, edge_marker, edge_marker, &inbox).await);
    assert!(!delivered(&edge, "lps/robots/r1/setpoint", edge_marker, &inbox).await);
    // Operators: missions, not setpoints (heard by the edge: a session's own subscribers get
    // its puts without the router).
    let (edge_inbox, _edge_sub) = listen(&edge).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mission = "lps/robots/r1/mission";
    assert!(delivered(&operator, mission, mission, &edge_inbox).await);
    assert!(!delivered(&operator, "lps/robots/r1/setpoint", mission, &edge_inbox).await);

    // An operator cannot put odometry either.
    assert!(!delivered(&operator, r1_odo, mission, &edge_inbox).await);

    for s in [edge, fleet, robot, operator] {
        s.close().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_password_is_refused_and_the_right_one_taken() {
    let router = Zenohd::start("router.json5", None);
    let with = |pw: &str| {
        let mut c = zenoh::Config::from_file(config("client-fleet.json5")).unwrap();
        c.insert_json5("connect/endpoints", &format!("[\"{}\"]", router.endpoint))
            .unwrap();
        c.insert_json5("transport/auth/usrpwd/password", &format!("\"{pw}\""))
            .unwrap();
        c
    };
    let refused = zenoh::open(with("not-the-password")).await;
    assert!(refused.is_err(), "a client with a wrong password connected");
    let taken = zenoh::open(with(&password("fleet"))).await;
    assert!(taken.is_ok(), "the fleet's own password was refused");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_routers_in_a_mesh_carry_each_role_s_keys_and_each_checks_its_own_clients() {
    let first = Zenohd::start("router.json5", None);
    let second = Zenohd::start("router-2.json5", Some(&first.endpoint));
    // An operator on the first floor's router, the robot and an edge on the second's.
    let operator = client_as("operator", &first.endpoint).await;
    let (inbox, _sub) = listen(&operator).await;
    let robot = client_as("robot", &second.endpoint).await;
    let edge = client_as("edge", &second.endpoint).await;
    let fleet = client_as("fleet", &first.endpoint).await;
    let (robot_inbox, _robot_sub) = listen(&robot).await;
    // Let the subscriptions reach both routers.
    tokio::time::sleep(Duration::from_millis(500)).await;

    let r1_odo = "lps/robots/r1/odometry";
    let obs = "lps/cameras/C1/observations";
    // Across the mesh: the robot's odometry and the edge's observations reach the first router.
    assert!(delivered(&robot, r1_odo, r1_odo, &inbox).await);
    assert!(delivered(&edge, obs, obs, &inbox).await);
    // The second router checks its own clients: no setpoints from the robot or an edge.
    assert!(!delivered(&robot, "lps/robots/r1/setpoint", r1_odo, &inbox).await);
    assert!(!delivered(&edge, "lps/robots/r1/setpoint", obs, &inbox).await);
    // The fleet's setpoints reach the robot on the other router; an operator's do not.
    let setpoint = "lps/robots/r1/setpoint";
    assert!(delivered(&fleet, setpoint, setpoint, &robot_inbox).await);
    let mission = "lps/robots/r1/mission";
    assert!(delivered(&operator, mission, mission, &robot_inbox).await);
    assert!(!delivered(&operator, setpoint, mission, &robot_inbox).await);

    for s in [edge, fleet, robot, operator] {
        s.close().await.unwrap();
    }
}

/// The two routers share one set of rules: each checks its own clients the same way.
#[test]
fn both_routers_have_the_same_users_and_access_control() {
    let read = |name: &str| {
        let c = zenoh::Config::from_file(config(name)).unwrap();
        let v: serde_json::Value = serde_json::to_value(&c).unwrap();
        (v["access_control"].clone(), v["transport"]["link"].clone())
    };
    assert_eq!(read("router.json5"), read("router-2.json5"));
}
