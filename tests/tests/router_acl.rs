//! The router configuration of a distributed deployment (`deploy/zenoh/router.json5`) run by
//! the Zenoh library this workspace links, in router mode on loopback, with every role a client
//! that authenticates with its own user: what the access-control rules let through, and what
//! they stop. (`zenohd` is the same library behind a command line.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lps_tests::free_endpoint;
use zenoh::Session;

const ROUTER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/zenoh/router.json5");
const CLIENT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../deploy/zenoh/client-fleet.json5"
);
const USERS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../deploy/zenoh/users.txt.example"
);

/// The router config with its listen endpoint and users file replaced.
fn router_config(endpoint: &str, users: &Path) -> zenoh::Config {
    let mut c = zenoh::Config::from_file(ROUTER).expect("router.json5 parses");
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    c.insert_json5(
        "transport/auth/usrpwd/dictionary_file",
        &format!("\"{}\"", users.display()),
    )
    .unwrap();
    c
}

/// The fleet's client config, connected to `endpoint` as `user`.
fn client_config(endpoint: &str, user: &str, password: &str) -> zenoh::Config {
    let mut c = zenoh::Config::from_file(CLIENT).expect("client-fleet.json5 parses");
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    c.insert_json5("transport/auth/usrpwd/user", &format!("\"{user}\""))
        .unwrap();
    c.insert_json5("transport/auth/usrpwd/password", &format!("\"{password}\""))
        .unwrap();
    c
}

/// The example users file's password of `user`.
fn password(user: &str) -> String {
    std::fs::read_to_string(USERS)
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{user}:")).map(str::to_string))
        .unwrap_or_else(|| panic!("{user} in users.txt.example"))
}

async fn as_user(endpoint: &str, user: &str) -> Session {
    zenoh::open(client_config(endpoint, user, &password(user)))
        .await
        .unwrap_or_else(|e| panic!("{user} connects: {e}"))
}

/// Everything a session receives under `lps/**`, as (key, payload).
type Inbox = Arc<Mutex<Vec<(String, String)>>>;

async fn listen(session: &Session) -> (Inbox, zenoh::pubsub::Subscriber<()>) {
    let inbox: Inbox = Arc::default();
    let sink = inbox.clone();
    let sub = session
        .declare_subscriber("lps/**")
        .callback(move |s| {
            sink.lock().unwrap().push((
                s.key_expr().to_string(),
                s.payload().try_to_string().unwrap_or_default().to_string(),
            ))
        })
        .await
        .unwrap();
    (inbox, sub)
}

/// Put a tagged payload on `key` from `from`, then a marker on a key `from` may put; once the
/// marker has arrived in `inbox` (another session's: one session's puts reach a subscriber in
/// order), whether the payload did.
async fn delivered(from: &Session, key: &str, marker_key: &str, inbox: &Inbox) -> bool {
    let tag = format!("{key}@{:?}", Instant::now());
    from.put(key, tag.clone()).await.unwrap();
    let marker = format!("marker {tag}");
    from.put(marker_key, marker.clone()).await.unwrap();
    let t0 = Instant::now();
    loop {
        {
            let got = inbox.lock().unwrap();
            if got.iter().any(|(_, p)| *p == marker) {
                return got.iter().any(|(k, p)| k == key && *p == tag);
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the marker on {marker_key} never arrived"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

fn users_file() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lps-acl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("users.txt");
    std::fs::copy(USERS, &path).unwrap();
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_router_lets_each_role_put_only_its_own_keys() {
    let ep = free_endpoint();
    let router = zenoh::open(router_config(&ep, &users_file()))
        .await
        .expect("the router starts with router.json5");
    let operator = as_user(&ep, "operator").await;
    let (inbox, _sub) = listen(&operator).await;
    let robot = as_user(&ep, "robot-r1").await;
    let fleet = as_user(&ep, "fleet").await;
    let edge = as_user(&ep, "edge").await;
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

    for s in [edge, fleet, robot, operator, router] {
        s.close().await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_password_is_refused() {
    let ep = free_endpoint();
    let router = zenoh::open(router_config(&ep, &users_file()))
        .await
        .unwrap();
    let refused = zenoh::open(client_config(&ep, "fleet", "not-the-password")).await;
    assert!(refused.is_err(), "a client with a wrong password connected");
    router.close().await.unwrap();
}
