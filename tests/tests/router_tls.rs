//! The TLS router configurations (`deploy/zenoh/tls/`) run unchanged by real `zenohd` routers
//! on loopback, with certificates made by the `certs` crate (`lps certs`): a client without a
//! certificate, with one of another CA, and with an expired one are refused, and say why; each
//! role, known by its certificate's common name, puts and hears only its own keys.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::{Duration, Instant};

use certs::{Request, Role, Validity};
use lps_tests::delivery::{delivered, listen, listen_on};
use lps_tests::zenohd::{Zenohd, free_tls_endpoint, tls_client_config};
use zenoh::Session;

/// A site: its CA, a router's certificate for 127.0.0.1, and certificates of the configs'
/// names (`fleet-main`, `edge-cam1`, `robot-r1`, `operator-console`), in `dir`.
fn site(dir: &Path) {
    certs::init(dir, Validity::days_from_now(30).unwrap()).unwrap();
    let issue = |role, name: &str, hosts: &[&str]| {
        let req = Request {
            role,
            name: name.to_string(),
            hosts: hosts.iter().map(|h| h.to_string()).collect(),
            validity: Validity::days_from_now(30).unwrap(),
        };
        certs::issue(dir, &req, dir).unwrap();
    };
    issue(Role::Router, "f1", &["127.0.0.1", "localhost"]);
    issue(Role::Router, "f2", &["127.0.0.1", "localhost"]);
    issue(Role::Fleet, "main", &[]);
    issue(Role::Edge, "cam1", &[]);
    issue(Role::Robot, "r1", &[]);
    issue(Role::Robot, "r2", &[]);
    issue(Role::Operator, "console", &[]);
}

async fn open(role: &str, endpoint: &str, certs: &Path) -> Session {
    zenoh::open(tls_client_config(role, endpoint, certs))
        .await
        .unwrap_or_else(|e| panic!("{role} over TLS to {endpoint}: {e}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_without_a_good_certificate_is_refused_and_told_why() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("site");
    site(&good);
    let endpoint = free_tls_endpoint();
    let router = Zenohd::start_tls("router.json5", &good, &endpoint, None);
    // The site's own fleet certificate is let in.
    let fleet = open("fleet", &endpoint, &good).await;
    fleet.close().await.unwrap();

    // Another CA's certificate, under the name the router knows.
    let other = dir.path().join("other");
    certs::init(&other, Validity::days_from_now(30).unwrap()).unwrap();
    let req = Request {
        role: Role::Fleet,
        name: "main".into(),
        hosts: vec![],
        validity: Validity::days_from_now(30).unwrap(),
    };
    certs::issue(&other, &req, &other).unwrap();
    std::fs::copy(good.join("ca.pem"), other.join("ca.pem")).unwrap();
    // The site's CA, a certificate that expired yesterday.
    let expired = dir.path().join("expired");
    std::fs::create_dir(&expired).unwrap();
    std::fs::copy(good.join("ca.pem"), expired.join("ca.pem")).unwrap();
    let now = time::OffsetDateTime::now_utc();
    let old = Request {
        validity: Validity {
            not_before: now - time::Duration::days(30),
            not_after: now - time::Duration::days(1),
        },
        ..req.clone()
    };
    let ca_dir = good.clone();
    certs::issue(&ca_dir, &old, &expired).unwrap();
    // No certificate at all.
    let none = {
        let mut c = tls_client_config("fleet", &endpoint, &good);
        c.insert_json5("transport/link/tls/connect_certificate", "null")
            .unwrap();
        c.insert_json5("transport/link/tls/connect_private_key", "null")
            .unwrap();
        // A TLS client that trusts the router but has nothing to show.
        c.insert_json5("transport/link/tls/enable_mtls", "false")
            .unwrap();
        c
    };
    // Each through the LPS roles' own way in (a role's `--config FILE`).
    let cases = [
        (
            "another CA's",
            tls_client_config("fleet", &endpoint, &other),
            "not signed by the CA it trusts",
            "invalid peer certificate: BadSignature",
        ),
        (
            "an expired",
            tls_client_config("fleet", &endpoint, &expired),
            "expired on",
            "certificate expired",
        ),
        (
            "no",
            none,
            "no certificate of its own",
            "peer sent no certificates",
        ),
    ];
    for (i, (what, config, client_says, router_says)) in cases.into_iter().enumerate() {
        let file = dir.path().join(format!("client-{i}.json5"));
        std::fs::write(&file, serde_json::to_string(&config).unwrap()).unwrap();
        let net = schemas::net::NetOptions {
            config_file: Some(file),
            ..schemas::net::NetOptions::client_of(vec![])
        };
        let err = match net.open().await {
            Ok(s) => {
                let _ = s.close().await;
                panic!("{what} certificate: a session opened");
            }
            Err(e) => e.to_string(),
        };
        assert!(err.contains(client_says), "{what} certificate: {err}");
        // The router's log says it too, at its default level.
        let deadline = Instant::now() + Duration::from_secs(5);
        while !router.log().contains(router_says) {
            assert!(Instant::now() < deadline, "{what}: {}", router.log());
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
}

/// A session of robot `r2`: robot r1's client config with r2's certificate.
async fn robot_r2(endpoint: &str, certs: &Path) -> Session {
    let mut c = tls_client_config("robot", endpoint, certs);
    lps_tests::zenohd::with_certificate(&mut c, certs, "robot-r2");
    zenoh::open(c).await.unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_certificate_puts_and_hears_only_its_own_keys() {
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path();
    site(certs);
    let endpoint = free_tls_endpoint();
    let _router = Zenohd::start_tls("router.json5", certs, &endpoint, None);
    let fleet = open("fleet", &endpoint, certs).await;
    let (fleet_inbox, _fleet_sub) = listen(&fleet).await;
    let r1 = open("robot", &endpoint, certs).await;
    // r1 asks for its own setpoints, every robot's, r2's and everything: the router lets only
    // the first through.
    let r1_keys = [
        "lps/robots/r1/setpoint",
        "lps/robots/*/setpoint",
        "lps/robots/r2/setpoint",
        "lps/**",
    ];
    let (r1_inbox, _r1_subs) = listen_on(&r1, &r1_keys).await;
    let operator = open("operator", &endpoint, certs).await;
    let edge = open("edge", &endpoint, certs).await;
    // r2 holds a good certificate of the site, but the router has no rules for its name.
    let r2 = robot_r2(&endpoint, certs).await;
    let (r2_inbox, _r2_sub) = listen(&r2).await;
    tokio::time::sleep(Duration::from_millis(300)).await;

    let r1_odo = "lps/robots/r1/odometry";
    // r1: its own odometry reaches the fleet; r2's odometry and setpoints from it do not.
    assert!(delivered(&r1, r1_odo, r1_odo, &fleet_inbox).await);
    assert!(!delivered(&r1, "lps/robots/r2/odometry", r1_odo, &fleet_inbox).await);
    assert!(!delivered(&r1, "lps/robots/r1/setpoint", r1_odo, &fleet_inbox).await);
    // The fleet's setpoints: r1 hears its own, not r2's (though it subscribed to lps/**).
    let r1_set = "lps/robots/r1/setpoint";
    assert!(delivered(&fleet, r1_set, r1_set, &r1_inbox).await);
    assert!(!delivered(&fleet, "lps/robots/r2/setpoint", r1_set, &r1_inbox).await);
    // Nor does r1 hear another robot's predictions or the edges' observations.
    assert!(!delivered(&fleet, "lps/robots/r2/prediction", r1_set, &r1_inbox).await);
    let obs = "lps/cameras/C1/observations";
    assert!(delivered(&edge, obs, obs, &fleet_inbox).await);
    // An operator: missions, never setpoints.
    let mission = "lps/robots/r1/mission";
    assert!(delivered(&operator, mission, mission, &fleet_inbox).await);
    assert!(!delivered(&operator, r1_set, mission, &fleet_inbox).await);
    // Nor at the robot: the operator's setpoint, then its mission (which the router passes on
    // after it), then a setpoint of the fleet's at the robot: the operator's has not come.
    operator
        .put(r1_set, "forged by the operator")
        .await
        .unwrap();
    assert!(delivered(&operator, mission, mission, &fleet_inbox).await);
    assert!(delivered(&fleet, r1_set, r1_set, &r1_inbox).await);
    let inbox = r1_inbox.lock().unwrap().clone();
    assert!(
        inbox.iter().all(|(_, p)| p != "forged by the operator"),
        "{inbox:?}"
    );
    // A robot the router has no rules for: nothing in, nothing out.
    // (It cannot put a marker: what it put is looked for after r1's next odometry, put after
    // half a second.)
    r2.put("lps/robots/r2/odometry", "forged by r2")
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert!(delivered(&r1, r1_odo, r1_odo, &fleet_inbox).await);
    assert!(!delivered(&fleet, "lps/robots/r2/setpoint", r1_set, &r1_inbox).await);
    let heard = fleet_inbox.lock().unwrap().clone();
    assert!(heard.iter().all(|(_, p)| p != "forged by r2"), "{heard:?}");
    // r2 hears nothing but its own put (a session's subscribers get its puts without the router).
    let r2_heard = r2_inbox.lock().unwrap().clone();
    assert!(
        r2_heard.iter().all(|(_, p)| p == "forged by r2"),
        "{r2_heard:?}"
    );

    for s in [fleet, r1, operator, edge, r2] {
        s.close().await.unwrap();
    }
}

/// The two TLS routers share one set of rules, and the TCP ones' link settings.
#[test]
fn both_tls_routers_have_the_same_access_control() {
    let read = |name: &str| {
        let c = zenoh::Config::from_file(lps_tests::zenohd::config(name)).unwrap();
        let v: serde_json::Value = serde_json::to_value(&c).unwrap();
        (
            v["access_control"].clone(),
            v["transport"]["link"]["tx"].clone(),
        )
    };
    assert_eq!(read("tls/router.json5"), read("tls/router-2.json5"));
    assert_eq!(read("tls/router.json5").1, read("router.json5").1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_link_is_closed_when_its_certificate_expires() {
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path();
    site(certs);
    // r1's certificate, good for a few seconds more.
    let now = time::OffsetDateTime::now_utc();
    let short = Request {
        role: Role::Robot,
        name: "r1".into(),
        hosts: vec![],
        validity: Validity {
            not_before: now - time::Duration::hours(1),
            not_after: now + time::Duration::seconds(4),
        },
    };
    certs::issue(certs, &short, certs).unwrap();
    let endpoint = free_tls_endpoint();
    let router = Zenohd::start_tls("router.json5", certs, &endpoint, None);
    let fleet = open("fleet", &endpoint, certs).await;
    let (inbox, _sub) = listen(&fleet).await;
    let r1 = open("robot", &endpoint, certs).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let odo = "lps/robots/r1/odometry";
    assert!(delivered(&r1, odo, odo, &inbox).await, "before it expires");
    // Past its expiry: the router has closed the link, and what r1 puts goes nowhere.
    tokio::time::sleep(Duration::from_secs(6)).await;
    r1.put(odo, "after the expiry").await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let heard = inbox.lock().unwrap().clone();
    assert!(
        heard.iter().all(|(_, p)| p != "after the expiry"),
        "{heard:?}"
    );
    // Nor does it come back: its certificate is refused now.
    assert!(
        zenoh::open(tls_client_config("robot", &endpoint, certs))
            .await
            .is_err()
    );
    assert!(
        router.log().contains("certificate expired"),
        "{}",
        router.log()
    );
}
