//! Paper test 2's roles as `lps` processes over TLS with client certificates: a site's
//! certificates made with `lps certs` (checked by `openssl`), two real `zenohd` routers with
//! `deploy/zenoh/tls/`, each role with its certificate and `tls/client-{role}.json5`, robot r1
//! held to its own keys. The robot is localized and driven; the same run over plain TCP
//! (`deploy/zenoh/`) beside it, each with its capture → estimate latency and every role's CPU
//! (`cargo test -p deploy --test cli_tls test_2_runs -- --nocapture` prints them; BENCHMARKS.md).
//! And a robot added by a rolling restart of the two routers, with no mission stopped.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

#[path = "common/routers.rs"]
mod routers;

use common::{lps, s};
use routers::{Role, SCENARIO, Zenohd, config, zenohd};

/// `lps certs init` and `lps certs issue` of every name the TLS configs use, into `dir`.
fn make_site(dir: &Path) {
    let (ok, out, err) = lps(&["certs", "init", "--out", s(dir)]);
    assert!(ok, "{out}{err}");
    let (ok, _, err) = lps(&["certs", "init", "--out", s(dir)]);
    assert!(!ok && err.contains("ca.pem exists"), "{err}");
    let issue = |role: &str, name: &str, hosts: &[&str]| {
        let mut args = vec![
            "certs",
            "issue",
            "--ca",
            s(dir),
            "--role",
            role,
            "--name",
            name,
            "--out",
            s(dir),
        ];
        for h in hosts {
            args.extend(["--host", h]);
        }
        let (ok, out, err) = lps(&args);
        assert!(ok, "{out}{err}");
        assert!(out.contains(&format!("common name {role}-{name}")), "{out}");
    };
    for router in ["f1", "f2"] {
        issue("router", router, &["127.0.0.1", "localhost"]);
    }
    issue("fleet", "main", &[]);
    issue("edge", "cam1", &[]);
    issue("robot", "r1", &[]);
    issue("robot", "r2", &[]);
    issue("operator", "console", &[]);
    let (ok, _, err) = lps(&[
        "certs",
        "issue",
        "--ca",
        s(dir),
        "--role",
        "wizard",
        "--name",
        "x",
        "--out",
        s(dir),
    ]);
    assert!(
        !ok && err.contains("fleet, edge, robot, operator or router"),
        "{err}"
    );
    // OpenSSL takes them: signed by the CA, with the names they say.
    for cn in ["router-f1", "fleet-main", "robot-r1"] {
        let cert = dir.join(format!("{cn}.pem"));
        let verify = Command::new("openssl")
            .args(["verify", "-CAfile", s(&dir.join("ca.pem")), s(&cert)])
            .output()
            .expect("openssl");
        let said = String::from_utf8_lossy(&verify.stdout);
        assert!(verify.status.success() && said.contains(": OK"), "{said}");
        let subject = Command::new("openssl")
            .args([
                "x509",
                "-noout",
                "-subject",
                "-ext",
                "subjectAltName",
                "-in",
                s(&cert),
            ])
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&subject.stdout);
        assert!(said.contains(&format!("CN = {cn}")), "{said}");
        if cn.starts_with("router") {
            assert!(said.contains("IP Address:127.0.0.1"), "{said}");
        }
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir.join("robot-r1.key"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
    }
}

/// A role's TLS client config with the site's files (the certificate of common name `cn`
/// instead of the config's own, when given), connecting to `endpoints` in order, written where
/// `lps --config` reads it.
fn tls_config(
    role: &str,
    cn: Option<&str>,
    endpoints: &[&str],
    certs: &Path,
    dir: &Path,
) -> PathBuf {
    let mut c = zenohd::tls_client_config(role, endpoints[0], certs);
    c.insert_json5(
        "connect/endpoints",
        &serde_json::to_string(endpoints).unwrap(),
    )
    .unwrap();
    if let Some(cn) = cn {
        zenohd::with_certificate(&mut c, certs, cn);
    }
    let port = endpoints[0].rsplit(':').next().unwrap();
    let path = dir.join(format!("client-{role}-{}-{port}.json5", cn.unwrap_or(role)));
    std::fs::write(&path, serde_json::to_string(&c).unwrap()).unwrap();
    path
}

/// How a run went.
struct Run {
    localized_s: f64,
    p50_ms: f64,
    p99_ms: f64,
    samples: u64,
    /// CPU used per wall second over the measured window, per role.
    cpu: Vec<(String, f64)>,
}

/// Test 2 on two routers (the fleet on the first; the robot and the four edges on the second),
/// each role with `configs(role)`; the robot driven 0.5 m; the latency and CPU over `window`
/// once it is.
fn run(routers: (&Zenohd, &Zenohd), configs: &dyn Fn(&str) -> PathBuf, window: Duration) -> Run {
    let (first, second) = routers;
    let started = Instant::now();
    let logs = tempfile::tempdir().unwrap();
    let log = |n: &str| logs.path().join(format!("{n}.log"));
    let fleet = Role::start_logged(
        &["fleet", "--scenario", SCENARIO],
        &configs("fleet"),
        &first.endpoint,
        Some(&log("fleet")),
    );
    let robot = Role::start_logged(
        &routers::robot_args(SCENARIO, "r1"),
        &configs("robot"),
        &second.endpoint,
        Some(&log("robot")),
    );
    let said = || {
        ["fleet", "robot", "edge-C1"]
            .map(|n| {
                format!(
                    "{n}: {}",
                    std::fs::read_to_string(log(n)).unwrap_or_default()
                )
            })
            .join("\n")
    };
    let edges: Vec<Role> = ["C1", "C2", "C3", "C4"]
        .iter()
        .map(|c| {
            Role::start_logged(
                &["edge", "--scenario", SCENARIO, "--camera", c],
                &configs("edge"),
                &second.endpoint,
                Some(&log(&format!("edge-{c}"))),
            )
        })
        .collect();
    let operator_cfg = configs("operator");
    let operator = |args: &[&str]| {
        let mut all = args.to_vec();
        all.extend(["--config", s(&operator_cfg), "--connect", &first.endpoint]);
        lps(&all)
    };
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (ok, out, err) = operator(&["status", "--json"]);
        if ok
            && let Ok(v) = serde_json::from_str::<serde_json::Value>(&out)
            && v["robots"][0]["estimate"].is_object()
            && v["robots"][0]["mode"] == "vision"
        {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "r1 not localized within 60 s: {err}\n{}\n{}\n{}",
            said(),
            first.log(),
            second.log()
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let localized_s = started.elapsed().as_secs_f64();
    let (ok, out, err) = operator(&["goto", "r1", "0.5", "0.0", "--speed", "0.3"]);
    assert!(ok && out.contains("r1 Reached at"), "{out}{err}");
    // The measured window: the robot standing, every stream running.
    let mut named: Vec<(String, u32)> = vec![
        ("fleet".into(), fleet.0.id()),
        ("robot r1".into(), robot.0.id()),
    ];
    named.extend(
        edges
            .iter()
            .enumerate()
            .map(|(i, e)| (format!("edge C{}", i + 1), e.0.id())),
    );
    named.push(("router (fleet's)".into(), first.pid()));
    named.push(("router (field's)".into(), second.pid()));
    let before: Vec<f64> = named.iter().map(|(_, pid)| routers::cpu_s(*pid)).collect();
    let t0 = Instant::now();
    std::thread::sleep(window);
    let wall = t0.elapsed().as_secs_f64();
    let cpu = named
        .iter()
        .zip(before)
        .map(|((n, pid), b)| (n.clone(), (routers::cpu_s(*pid) - b) / wall))
        .collect();
    let (_, out, err) = operator(&["status", "--json"]);
    let v: serde_json::Value =
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}{err}"));
    let l = &v["latency"];
    let ms = |k: &str| l[k].as_f64().unwrap_or(f64::NAN) * 1e-6;
    Run {
        localized_s,
        p50_ms: ms("p50_ns"),
        p99_ms: ms("p99_ns"),
        samples: l["samples"].as_u64().unwrap_or(0),
        cpu,
    }
}

fn print(what: &str, r: &Run) {
    println!(
        "{what}: localized {:.1} s after start; capture → estimate p50 {:.2} ms, p99 {:.2} ms ({} samples)",
        r.localized_s, r.p50_ms, r.p99_ms, r.samples
    );
    for (role, share) in &r.cpu {
        println!("  {role:<18} {:>5.1} % of a core", 100.0 * share);
    }
}

#[test]
fn test_2_runs_over_tls_with_certificates_as_over_tcp() {
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path().join("certs");
    make_site(&certs);
    let window = Duration::from_secs(15);

    let ep1 = zenohd::free_tls_endpoint();
    let first = Zenohd::start_tls("router.json5", &certs, &ep1, None);
    let second = Zenohd::start_tls(
        "router-2.json5",
        &certs,
        &zenohd::free_tls_endpoint(),
        Some(&ep1),
    );
    let tls = run(
        (&first, &second),
        &|role| tls_config(role, None, &["tls/127.0.0.1:7447"], &certs, dir.path()),
        window,
    );
    drop((first, second));
    print("over TLS (mutual, by certificate)", &tls);

    let first = Zenohd::start("router.json5", None);
    let second = Zenohd::start("router-2.json5", Some(&first.endpoint));
    let tcp = run(
        (&first, &second),
        &|role| config(&format!("client-{role}.json5")),
        window,
    );
    print("over TCP (user and password)", &tcp);

    for r in [&tls, &tcp] {
        assert!(r.samples > 100, "{} samples", r.samples);
        assert!(r.p50_ms.is_finite() && r.p99_ms.is_finite());
    }
}

/// `router.json5` with robot `id`'s rules and subject beside r1's, as a site adds a robot.
fn with_robot(router_json5: &str, id: &str) -> String {
    let start = router_json5
        .find("      // Robot r1 (one set per robot)")
        .unwrap();
    let end = router_json5
        .find("      // Every robot learns who subscribes")
        .unwrap();
    let rules = router_json5[start..end].replace("r1", id);
    let mut out = format!("{}{rules}{}", &router_json5[..end], &router_json5[end..]);
    out = out.replace(
        r#"{ id: "robot-r1", cert_common_names: ["robot-r1"] },"#,
        &format!(r#"{{ id: "robot-r1", cert_common_names: ["robot-r1"] }}, {{ id: "robot-{id}", cert_common_names: ["robot-{id}"] }},"#),
    );
    out = out.replace(
        r#"{ id: "robots", cert_common_names: ["robot-r1"] },"#,
        &format!(r#"{{ id: "robots", cert_common_names: ["robot-r1", "robot-{id}"] }},"#),
    );
    let policy = r#"{ rules: ["r1-put", "r1-serve", "r1-asked", "r1-hear", "r1-setpoints", "r1-alive"], subjects: ["robot-r1"] },"#;
    out.replace(
        policy,
        &format!("{policy}\n      {}", policy.replace("r1", id)),
    )
}

/// What is heard of robot r1 through each of `endpoints` (an operator's session on each),
/// merged: its true wheel speeds by stamp (|v_left| + |v_right|), and the stamps of the
/// setpoints the fleet sends it.
#[derive(Default)]
struct Heard {
    speeds: std::collections::BTreeMap<u64, f64>,
    setpoints: std::collections::BTreeSet<u64>,
}

type Shared = std::sync::Arc<std::sync::Mutex<Heard>>;

fn watch_r1(endpoints: &[String], certs: &Path) -> (tokio::runtime::Runtime, Shared) {
    let rt = tokio::runtime::Runtime::new().unwrap();
    let seen: Shared = Default::default();
    for ep in endpoints {
        let config = zenohd::tls_client_config("operator", ep, certs);
        let (truth_sink, setpoint_sink) = (seen.clone(), seen.clone());
        rt.block_on(async move {
            let session = zenoh::open(config).await.unwrap();
            let truth = session
                .declare_subscriber(schemas::keys::sim_truth("r1"))
                .callback(move |s| {
                    if let Ok(t) =
                        schemas::decode::<schemas::messages::SimTruth>(&s.payload().to_bytes())
                    {
                        let v = t.v_left_mps.abs() + t.v_right_mps.abs();
                        truth_sink.lock().unwrap().speeds.insert(t.stamp_ns, v);
                    }
                })
                .await
                .unwrap();
            let setpoints = session
                .declare_subscriber(schemas::keys::setpoint("r1"))
                .callback(move |s| {
                    if let Ok(p) =
                        schemas::decode::<schemas::messages::Setpoint>(&s.payload().to_bytes())
                    {
                        setpoint_sink.lock().unwrap().setpoints.insert(p.stamp_ns);
                    }
                })
                .await
                .unwrap();
            std::mem::forget((truth, setpoints));
            std::mem::forget(session);
        });
    }
    (rt, seen)
}

#[test]
fn a_robot_added_by_a_rolling_restart_of_the_routers_stops_no_mission() {
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path().join("certs");
    make_site(&certs);
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/traffic-corridor.toml"
    );
    let (ep1, ep2) = (zenohd::free_tls_endpoint(), zenohd::free_tls_endpoint());
    let mut first = Zenohd::start_tls("router.json5", &certs, &ep1, None);
    let mut second = Zenohd::start_tls("router-2.json5", &certs, &ep2, Some(&ep1));
    // Every role lists both routers: its own first, the other for while its own restarts.
    let client = |role: &str, own: &str, other: &str| {
        tls_config(role, None, &[own, other], &certs, dir.path())
    };
    let (fleet_cfg, field_cfg) = (client("fleet", &ep1, &ep2), client("edge", &ep2, &ep1));
    let robot_cfg = client("robot", &ep2, &ep1);
    let _fleet = Role::start_with(&["fleet", "--scenario", scenario], &fleet_cfg, &ep1);
    let _r1 = Role::start_with(&routers::robot_args(scenario, "r1"), &robot_cfg, &ep2);
    let _edges: Vec<Role> = ["C5", "C6", "C3", "C4"]
        .iter()
        .map(|c| {
            Role::start_with(
                &["edge", "--scenario", scenario, "--camera", c],
                &field_cfg,
                &ep2,
            )
        })
        .collect();
    let op_cfg = client("operator", &ep1, &ep2);
    let operator = |args: &[&str]| {
        let mut all = args.to_vec();
        all.extend(["--config", s(&op_cfg), "--connect", &ep1]);
        lps(&all)
    };
    let state = |robot: &str| -> serde_json::Value {
        let (_, out, _) = operator(&["status", "--json"]);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_default();
        v["robots"]
            .as_array()
            .and_then(|rs| rs.iter().find(|r| r["robot"] == robot).cloned())
            .unwrap_or_default()
    };
    let deadline = Instant::now() + Duration::from_secs(60);
    while state("r1")["mode"] != "vision" {
        assert!(
            Instant::now() < deadline,
            "r1 not localized: {}",
            state("r1")
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let (_rt, heard) = watch_r1(&[ep1.clone(), ep2.clone()], &certs);
    // A mission of some 15 s, and the routers restarted one after the other under it with the
    // rules of robot r2 added.
    let (ok, out, err) = operator(&["goto", "r1", "12.0", "-1.5", "--speed", "0.4", "--no-wait"]);
    assert!(ok, "{out}{err}");
    std::thread::sleep(Duration::from_secs(2));
    let [added, added_2] = ["router.json5", "router-2.json5"].map(|name| {
        let path = dir.path().join(format!("r2-{name}"));
        let site = std::fs::read_to_string(config(&format!("tls/{name}"))).unwrap();
        std::fs::write(&path, with_robot(&site, "r2")).unwrap();
        path
    });
    first.kill();
    first = Zenohd::start_tls_file(&added, &certs, &ep1, None);
    std::thread::sleep(Duration::from_secs(3));
    second.kill();
    second = Zenohd::start_tls_file(&added_2, &certs, &ep2, Some(&ep1));
    // The new robot, let in by the new rules.
    let r2_cfg = tls_config("robot", Some("robot-r2"), &[&ep2, &ep1], &certs, dir.path());
    let _r2 = Role::start_with(&routers::robot_args(scenario, "r2"), &r2_cfg, &ep2);
    let deadline = Instant::now() + Duration::from_secs(40);
    loop {
        let (r1, r2) = (state("r1"), state("r2"));
        if r1["mission"]["status"] == "reached" && r2["mode"] == "vision" {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "r1: {r1}\nr2: {r2}\n{}\n{}",
            first.log(),
            second.log()
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    // The longest the fleet's setpoints stopped while r1 drove (the robot brakes once its
    // setpoint's 150 ms deadline passes), and the longest it stood still.
    let heard = std::mem::take(&mut *heard.lock().unwrap());
    let speeds: Vec<(u64, f64)> = heard.speeds.into_iter().collect();
    let start = speeds.iter().position(|(_, v)| *v > 0.05).unwrap();
    let end = speeds.iter().rposition(|(_, v)| *v > 0.05).unwrap();
    let (t_start, t_end) = (speeds[start].0, speeds[end].0);
    let (mut still, mut since) = (0u64, None);
    for (t, v) in &speeds[start..=end] {
        match (since, *v < 0.01) {
            (None, true) => since = Some(*t),
            (Some(t0), false) => {
                still = still.max(t - t0);
                since = None;
            }
            _ => {}
        }
    }
    let stamps: Vec<u64> = heard.setpoints.range(t_start..=t_end).copied().collect();
    let gap = stamps
        .windows(2)
        .map(|w| w[1] - w[0])
        .max()
        .unwrap_or(u64::MAX);
    println!(
        "during the rolling restart: setpoints to r1 stopped for at most {:.2} s ({} heard), r1 stood still for at most {:.2} s",
        gap as f64 * 1e-9,
        stamps.len(),
        still as f64 * 1e-9
    );
    assert!(stamps.len() > 100, "{} setpoints heard", stamps.len());
    // Braked no longer than its deadline plus one second.
    assert!(
        gap < 1_150_000_000 + 150_000_000,
        "setpoints stopped for {:.2} s",
        gap as f64 * 1e-9
    );
    assert!(
        still < 1_150_000_000,
        "r1 stood still for {:.2} s",
        still as f64 * 1e-9
    );
}
