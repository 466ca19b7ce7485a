//! Paper test 2's roles as `lps` processes over TLS with client certificates: a site's
//! certificates made with `lps certs` (checked by `openssl`), two real `zenohd` routers with
//! `deploy/zenoh/tls/`, each role with its certificate and `tls/client-{role}.json5`, robot r1
//! held to its own keys. The robot is localized and driven; the same run over plain TCP
//! (`deploy/zenoh/`) beside it, each with its capture → estimate latency and every role's CPU
//! (`cargo test -p deploy --test cli_tls -- --nocapture` prints them; BENCHMARKS.md).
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

/// A role's TLS client config with the site's files, written where `lps --config` reads it.
fn tls_config(role: &str, certs: &Path, dir: &Path) -> PathBuf {
    let c = zenohd::tls_client_config(role, "tls/127.0.0.1:7447", certs);
    let path = dir.join(format!("client-{role}.json5"));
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
        &routers::ROBOT_ARGS,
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
        &|role| tls_config(role, &certs, dir.path()),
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
