//! What operations watch. `--metrics ADDR`: the fleet's Prometheus metrics and health on
//! `lps up`, checked by Debian's `promtool` and scraped by Debian's `prometheus` (`.ci/run`
//! installs them), whose query API must then give the latency histogram and the robot's mode;
//! the edge's and robot agent's own. `--log-format json`: log lines a collector reads.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::Write as _;
use std::net::SocketAddr;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{Running, free_port, get, lps};

const SCENARIO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper-test2.toml");

/// A tool Debian installs, or why the test cannot go on.
fn tool(name: &str) -> String {
    for dir in ["/usr/bin", "/usr/local/bin", "/bin"] {
        let p = format!("{dir}/{name}");
        if std::path::Path::new(&p).exists() {
            return p;
        }
    }
    panic!("{name} is not installed (apt-get install prometheus; .ci/run does)");
}

/// Wait until `get(addr, path)` answers `status`, at most `within`; its body.
async fn until(addr: SocketAddr, path: &str, status: u16, within: Duration) -> String {
    let deadline = Instant::now() + within;
    loop {
        match get(addr, path).await {
            Some((s, body)) if s == status => return body,
            other => assert!(
                Instant::now() < deadline,
                "{path} on {addr}: no {status} within {within:?}, last {other:?}"
            ),
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// The metrics at `addr` once they hold `needle` (at most 30 s).
async fn metrics_holding(addr: SocketAddr, needle: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let (_, body) = get(addr, "/metrics").await.unwrap();
        if body.contains(needle) {
            return body;
        }
        assert!(
            Instant::now() < deadline,
            "no {needle} within 30 s:\n{body}"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// `promtool check metrics` passes on `body`.
fn promtool_passes(body: &str) {
    let mut check = Command::new(tool("promtool"))
        .args(["check", "metrics"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    check
        .stdin
        .take()
        .unwrap()
        .write_all(body.as_bytes())
        .unwrap();
    let out = check.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "promtool check metrics: {}{}\n{body}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `lps ARGS` in the background, its output dropped.
fn spawn(args: &[&str]) -> Running {
    let child = Command::new(env!("CARGO_BIN_EXE_lps"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    Running(child)
}

#[tokio::test]
async fn an_edge_and_a_robot_agent_serve_their_own_metrics_and_readiness() {
    let (zenoh, edge, robot) = (free_port(), free_port(), free_port());
    let listen = format!("tcp/127.0.0.1:{zenoh}");
    let (edge_addr, robot_addr): (SocketAddr, SocketAddr) = (
        format!("127.0.0.1:{edge}").parse().unwrap(),
        format!("127.0.0.1:{robot}").parse().unwrap(),
    );
    let _fleet = spawn(&["fleet", "--scenario", SCENARIO, "--listen", &listen]);
    let peer = ["--connect", listen.as_str(), "--peer"];
    let (e, r) = (edge_addr.to_string(), robot_addr.to_string());
    let _robot = spawn(
        &[
            &[
                "robot",
                "--scenario",
                SCENARIO,
                "--id",
                "r1",
                "--metrics",
                &r,
            ][..],
            &peer,
        ]
        .concat(),
    );
    let _edge = spawn(
        &[
            &[
                "edge",
                "--scenario",
                SCENARIO,
                "--camera",
                "C1",
                "--metrics",
                &e,
            ][..],
            &peer,
        ]
        .concat(),
    );
    // Ready once each has set its clock against the fleet's, the edge's camera online too.
    for addr in [edge_addr, robot_addr] {
        until(addr, "/healthz", 200, Duration::from_secs(30)).await;
        let ready = until(addr, "/readyz", 200, Duration::from_secs(60)).await;
        assert_eq!(ready.trim(), "ready", "{addr}");
    }
    // The fleet's predictions reach the edge once it has localized r1 from the edge's views:
    // the edge's intake counts them.
    let predictions =
        r#"lps_agent_messages_received_total{role="edge",name="C1",stream="predictions"}"#;
    let edge_body = metrics_holding(edge_addr, predictions).await;
    promtool_passes(&edge_body);
    for line in [
        r#"lps_agent_clock_synced{role="edge",name="C1"} 1"#,
        r#"lps_agent_working{role="edge",name="C1"} 1"#,
    ] {
        assert!(
            edge_body.lines().any(|l| l == line),
            "no {line:?} in\n{edge_body}"
        );
    }
    let (_, robot_body) = get(robot_addr, "/metrics").await.unwrap();
    promtool_passes(&robot_body);
    assert!(
        robot_body
            .lines()
            .any(|l| l == r#"lps_agent_clock_synced{role="robot",name="r1"} 1"#),
        "{robot_body}"
    );
}

/// `systemd-analyze verify` on `unit` (a file): its complaints, empty when it passes.
fn verify(unit: &std::path::Path) -> String {
    let out = Command::new(tool("systemd-analyze"))
        .arg("verify")
        .arg(unit)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr).into_owned();
    if out.status.success() {
        said
    } else {
        format!("exit {:?}: {said}", out.status.code())
    }
}

#[test]
fn the_systemd_units_pass_systemd_analyze_verify() {
    let units = concat!(env!("CARGO_MANIFEST_DIR"), "/systemd");
    let zenohd = std::env::var("LPS_ZENOHD").unwrap_or_else(|_| {
        let home = std::env::var("CARGO_HOME")
            .unwrap_or_else(|_| format!("{}/.cargo", std::env::var("HOME").unwrap_or_default()));
        format!("{home}/bin/zenohd")
    });
    let dir = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(units).unwrap() {
        let path = entry.unwrap().path();
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        if !name.ends_with(".service") {
            continue;
        }
        // The binaries where this machine has them; a template as one of its instances.
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("/usr/local/bin/lps", env!("CARGO_BIN_EXE_lps"))
            .replace("/usr/local/bin/zenohd", &zenohd);
        let instance = name.replace("@.service", "@x1.service");
        let copy = dir.path().join(&instance);
        std::fs::write(&copy, text).unwrap();
        let said = verify(&copy);
        assert!(said.is_empty(), "{name}: {said}");
        checked += 1;
    }
    assert_eq!(checked, 4, "a unit per role and the router");
    // The check can fail: an unknown key is said.
    let bad = dir.path().join("bad.service");
    std::fs::write(&bad, "[Service]\nExecStart=/bin/true\nBogus=1\n").unwrap();
    assert!(verify(&bad).contains("Bogus"));
}

/// `lps GLOBAL up` of paper test 2 without the console on a free port, with `more`.
fn paper_up(more: &[&str], global: &[&str]) -> (bool, String, String) {
    common::lps_up(global, SCENARIO, more)
}

#[test]
fn json_logs_are_one_object_a_line_with_level_target_and_message() {
    let (ok, _, err) = paper_up(
        &["--duration", "0.5"],
        &["--log-format", "json", "--log", "info"],
    );
    assert!(ok, "{err}");
    let mut logged = 0;
    for line in err.lines() {
        // The command's own words to its user (where it listens) are not log lines.
        if line.starts_with("lps up:") {
            continue;
        }
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON ({e}): {line}"));
        for field in ["timestamp", "level", "target"] {
            assert!(v[field].is_string(), "no {field}: {line}");
        }
        assert!(v["fields"]["message"].is_string(), "no message: {line}");
        logged += 1;
    }
    assert!(logged > 0, "nothing logged at info: {err}");
}

#[test]
fn a_metrics_address_that_cannot_be_served_is_named() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let (ok, _, err) = paper_up(&["--metrics", &addr, "--duration", "30"], &[]);
    assert!(!ok);
    assert!(err.contains(&format!("--metrics {addr}")), "{err}");
    let (ok, _, err) = lps(&["up", "--metrics", "localhost"]);
    assert!(!ok);
    assert!(err.contains("--metrics"), "{err}");
}

#[tokio::test]
async fn prometheus_scrapes_lps_up_and_queries_its_latency_and_robot_mode() {
    let (zenoh, metrics, prom) = (free_port(), free_port(), free_port());
    let addr: SocketAddr = format!("127.0.0.1:{metrics}").parse().unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_lps"))
        .args([
            "up",
            "--scenario",
            SCENARIO,
            "--time-scale",
            "1",
            "--web",
            "off",
        ])
        .arg("--listen")
        .arg(format!("tcp/127.0.0.1:{zenoh}"))
        .args(["--metrics", &addr.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _up = Running(child);

    // Alive at once; ready once the fleet localizes r1.
    until(addr, "/healthz", 200, Duration::from_secs(30)).await;
    let ready = until(addr, "/readyz", 200, Duration::from_secs(60)).await;
    assert_eq!(ready.trim(), "ready");

    // The exposition passes Prometheus' own lint, once the edges count the fleet's
    // predictions (which follow its first fix).
    let body = metrics_holding(
        addr,
        "lps_agent_messages_received_total{role=\"edge\",name=\"C1\",stream=\"predictions\"}",
    )
    .await;
    promtool_passes(&body);
    assert!(
        body.contains("lps_robot_mode{robot=\"r1\",mode=\"vision\"} 1"),
        "{body}"
    );
    // The roles `lps up` runs beside the fleet: their own intake, and each camera's state.
    for line in [
        "lps_agent_working{role=\"edge\",name=\"C1\"} 1",
        "lps_agent_working{role=\"robot\",name=\"r1\"} 1",
        "lps_agent_clock_synced{role=\"robot\",name=\"r1\"} 1",
    ] {
        assert!(body.lines().any(|l| l == line), "no {line:?} in\n{body}");
    }

    // Debian's prometheus scrapes it every second.
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("prometheus.yml");
    std::fs::write(
        &config,
        format!(
            "global:\n  scrape_interval: 1s\n  scrape_timeout: 1s\nscrape_configs:\n  - job_name: lps\n    static_configs:\n      - targets: ['{addr}']\n"
        ),
    )
    .unwrap();
    let prom_addr: SocketAddr = format!("127.0.0.1:{prom}").parse().unwrap();
    let child = Command::new(tool("prometheus"))
        .arg(format!("--config.file={}", config.display()))
        .arg(format!(
            "--storage.tsdb.path={}",
            dir.path().join("data").display()
        ))
        .arg(format!("--web.listen-address={prom_addr}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _prometheus = Running(child);
    let query = |q: &str| {
        let q: String = q
            .bytes()
            .map(|b| match b {
                b'a'..=b'z' | b'A'..=b'Z' | b'0'..=b'9' | b'_' => (b as char).to_string(),
                _ => format!("%{b:02X}"),
            })
            .collect();
        format!("/api/v1/query?query={q}")
    };
    // The latency histogram: its buckets, and the p99 Prometheus computes from them.
    let p99 = query("histogram_quantile(0.99, lps_capture_to_estimate_seconds_bucket)");
    let mode = query("lps_robot_mode{robot=\"r1\",mode=\"vision\"}");
    let deadline = Instant::now() + Duration::from_secs(60);
    let (p99, mode) = loop {
        let a = get(prom_addr, &p99).await;
        let b = get(prom_addr, &mode).await;
        if let (Some((200, a)), Some((200, b))) = (&a, &b) {
            let a: serde_json::Value = serde_json::from_str(a).unwrap();
            let b: serde_json::Value = serde_json::from_str(b).unwrap();
            let value = |v: &serde_json::Value| {
                v["data"]["result"][0]["value"][1]
                    .as_str()
                    .map(str::to_string)
            };
            if let (Some(a), Some(b)) = (value(&a), value(&b)) {
                break (a, b);
            }
        }
        assert!(
            Instant::now() < deadline,
            "prometheus at {prom_addr} has no lps series within 60 s: {a:?} {b:?}"
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
    };
    let p99: f64 = p99.parse().unwrap();
    assert!(p99 > 0.0 && p99 < 1.0, "p99 capture to estimate {p99} s");
    assert_eq!(mode, "1");
}
