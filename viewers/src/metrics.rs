//! The fleet's metrics and health for Prometheus and a supervisor (`--metrics ADDR` on
//! `lps fleet`, `lps up`, `lps demo`): on every scrape the fleet's state is read through the
//! fleet client and written in Prometheus' text format (`schemas::net::metrics`), so what
//! `/metrics` says is what `lps status` and the console say.
//!
//! Families (all prefixed `lps_`): `fleet_reachable`; `capture_to_estimate_seconds` (a
//! histogram of every estimate since the fleet started); per robot `robot_mode{mode}` (1 for the
//! robot's mode, 0 for the others), `robot_position_sigma_meters`, `robot_estimate_age_seconds`;
//! `missions{status}` (robots by their mission's status); per camera `camera_online` and
//! `camera_frame_rate_hertz`; per stream `messages_received_total`, `messages_malformed_total`,
//! `messages_dropped_total`; per edge and robot agent `clock_offset_seconds` and
//! `clock_offset_uncertainty_seconds`. `/readyz`: the fleet answers and localizes a robot.

use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::{Context, Result};
use schemas::messages::{FleetState, LocalizationMode, MissionStatus};
use schemas::net::metrics::{
    Board, COUNTED, Exposition, Kind, Report, Reporter, Serving, clock_offsets,
};
use schemas::net::{FleetClient, NetOptions};

/// `--metrics ADDR`.
#[derive(Debug, Clone, clap::Args)]
pub struct MetricsArgs {
    /// Serve Prometheus metrics at http://ADDR/metrics, and /healthz and /readyz beside them
    /// (`HOST:PORT`; keep it on loopback or a trusted network: it is read-only, without a
    /// password).
    #[arg(long = "metrics", value_name = "ADDR")]
    pub metrics: Option<SocketAddr>,
}

/// The metrics server while it runs: its own client of the fleet.
#[derive(Debug)]
pub struct MetricsServer {
    serving: Serving,
    session: zenoh::Session,
}

impl MetricsServer {
    /// Where Prometheus scrapes it.
    pub fn url(&self) -> String {
        self.serving.url()
    }

    /// Stop serving and close its session.
    pub async fn stop(self) {
        self.serving.stop().await;
        if let Err(e) = self.session.close().await {
            tracing::debug!("the metrics' Zenoh session: {e}");
        }
    }
}

/// Serve the fleet's metrics at `addr`, reading its state through `net`, and with them those
/// of the agents on `board` (the edges and robot agents of the same process: `lps up`,
/// `lps demo`). An address that cannot be bound is an error at once.
pub async fn start(
    addr: SocketAddr,
    net: &NetOptions,
    board: Option<Board>,
) -> Result<MetricsServer> {
    let session = net.open().await.context("the metrics' Zenoh session")?;
    let client = Arc::new(FleetClient::new(session.clone()));
    let report: Reporter = Arc::new(move || {
        let (client, board) = (client.clone(), board.clone());
        Box::pin(async move {
            let state = client.fleet_state().await.map_err(|e| e.to_string());
            let mut e = Exposition::new();
            let mut ready = fleet_metrics(&mut e, state);
            if let Some(board) = &board {
                let agents = board.write(&mut e);
                ready = ready.and(agents);
            }
            Report {
                metrics: e.finish(),
                ready,
            }
        })
    });
    match Serving::start(addr, report).await {
        Ok(serving) => Ok(MetricsServer { serving, session }),
        Err(e) => {
            let _ = session.close().await;
            Err(e.into())
        }
    }
}

/// Stop a metrics server if one runs.
pub async fn stop_if_running(server: Option<MetricsServer>) {
    if let Some(s) = server {
        s.stop().await;
    }
}

const MODES: [(LocalizationMode, &str); 3] = [
    (LocalizationMode::Uninitialized, "uninitialized"),
    (LocalizationMode::Vision, "vision"),
    (LocalizationMode::OdometryOnly, "odometry_only"),
];

const STATUSES: [MissionStatus; 8] = [
    MissionStatus::Idle,
    MissionStatus::Queued,
    MissionStatus::Active,
    MissionStatus::Waiting,
    MissionStatus::Reached,
    MissionStatus::Aborted,
    MissionStatus::Refused,
    MissionStatus::Cancelled,
];

/// What the fleet's state (or why it could not be read) says as metrics and readiness.
pub fn fleet_report(state: Result<FleetState, String>) -> Report {
    let mut e = Exposition::new();
    let ready = fleet_metrics(&mut e, state);
    Report {
        metrics: e.finish(),
        ready,
    }
}

/// [`fleet_report`] into `e`; whether the fleet is ready.
fn fleet_metrics(e: &mut Exposition, state: Result<FleetState, String>) -> Result<(), String> {
    e.family(
        "lps_fleet_reachable",
        Kind::Gauge,
        "1 when the fleet answered this scrape's state query, else 0.",
    );
    let state = match state {
        Ok(s) => s,
        Err(why) => {
            e.sample("lps_fleet_reachable", &[], 0.0);
            return Err(format!("the fleet does not answer: {why}"));
        }
    };
    e.sample("lps_fleet_reachable", &[], 1.0);
    if let Some(h) = &state.latency_histogram {
        let le: Vec<f64> = h.le_ns.iter().map(|&n| n as f64 / 1e9).collect();
        e.family(
            "lps_capture_to_estimate_seconds",
            Kind::Histogram,
            "Capture stamp to estimate published, every estimate since the fleet started.",
        )
        .histogram(
            "lps_capture_to_estimate_seconds",
            &[],
            &le,
            &h.counts,
            h.sum_ns as f64 / 1e9,
            h.count,
        );
    }
    robots(e, &state);
    cameras(e, &state);
    streams(e, &state);
    clocks(e, &state);
    if state.robots.iter().any(|r| r.estimate.is_some()) {
        Ok(())
    } else if state.robots.is_empty() {
        Err("the fleet knows no robot yet".into())
    } else {
        Err("no robot localized yet".into())
    }
}

fn robots(e: &mut Exposition, state: &FleetState) {
    e.family(
        "lps_robot_mode",
        Kind::Gauge,
        "1 for where the robot's estimate comes from (its mode), 0 for the other modes.",
    );
    for r in &state.robots {
        for (mode, name) in MODES {
            let on = if r.mode == mode { 1.0 } else { 0.0 };
            e.sample("lps_robot_mode", &[("robot", &r.robot), ("mode", name)], on);
        }
    }
    e.family(
        "lps_robot_position_sigma_meters",
        Kind::Gauge,
        "The robot's position uncertainty, sqrt(var x + var y), metres.",
    );
    for r in &state.robots {
        if let Some(est) = &r.estimate {
            let s = (est.cov.xx.max(0.0) + est.cov.yy.max(0.0)).sqrt();
            e.sample("lps_robot_position_sigma_meters", &[("robot", &r.robot)], s);
        }
    }
    e.family(
        "lps_robot_estimate_age_seconds",
        Kind::Gauge,
        "Time since the robot's estimate was last updated, seconds.",
    );
    for r in &state.robots {
        if let Some(age) = r.last_update_age_ns {
            let labels = [("robot", r.robot.as_str())];
            e.sample("lps_robot_estimate_age_seconds", &labels, age as f64 / 1e9);
        }
    }
    e.family(
        "lps_missions",
        Kind::Gauge,
        "Robots by the status of their mission.",
    );
    for status in STATUSES {
        let n = state
            .robots
            .iter()
            .filter(|r| r.mission.status == status)
            .count();
        e.sample("lps_missions", &[("status", status.as_str())], n as f64);
    }
}

fn cameras(e: &mut Exposition, state: &FleetState) {
    e.family(
        "lps_camera_online",
        Kind::Gauge,
        "1 while the camera's observations reach the fleet, else 0.",
    );
    for c in &state.cameras {
        let on = if c.online { 1.0 } else { 0.0 };
        e.sample("lps_camera_online", &[("camera", &c.camera)], on);
    }
    e.family(
        "lps_camera_frame_rate_hertz",
        Kind::Gauge,
        "The camera's observations reaching the fleet, per second.",
    );
    for c in &state.cameras {
        e.sample(
            "lps_camera_frame_rate_hertz",
            &[("camera", &c.camera)],
            c.rate_hz,
        );
    }
}

fn streams(e: &mut Exposition, state: &FleetState) {
    for (name, help, of) in COUNTED {
        let name = format!("lps_{name}");
        e.family(&name, Kind::Counter, help);
        for (stream, c) in &state.counters {
            e.sample(&name, &[("stream", stream)], of(c) as f64);
        }
    }
    e.family(
        "lps_stream_rate_hertz",
        Kind::Gauge,
        "Messages the fleet receives per second, by stream.",
    );
    for (stream, hz) in &state.rates_hz {
        e.sample("lps_stream_rate_hertz", &[("stream", stream)], *hz);
    }
}

fn clocks(e: &mut Exposition, state: &FleetState) {
    let reports = state
        .clocks
        .iter()
        .filter_map(|c| Some((c.role.as_str(), c.id.as_str(), c.report?)));
    clock_offsets(e, "lps_", reports);
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn state(json: &str) -> FleetState {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn a_fleet_that_does_not_answer_is_not_ready_and_says_so() {
        let r = fleet_report(Err("timed out".into()));
        assert!(
            r.metrics.contains("lps_fleet_reachable 0\n"),
            "{}",
            r.metrics
        );
        assert_eq!(r.ready, Err("the fleet does not answer: timed out".into()));
        let r = fleet_report(Ok(state(r#"{"stamp_ns": 1}"#)));
        assert_eq!(r.ready, Err("the fleet knows no robot yet".into()));
    }

    #[test]
    fn each_robots_mode_is_one_of_its_three_and_missions_are_counted_by_status() {
        let pose = r#"{"stamp_ns": 1, "pose": {"x_m": 1.0, "y_m": 2.0, "yaw_rad": 0.0},
            "cov": {"xx": 9e-6, "xy": 0.0, "xyaw": 0.0, "yy": 16e-6, "yyaw": 0.0, "yawyaw": 1e-6}}"#;
        let s = state(&format!(
            r#"{{"stamp_ns": 1, "robots": [
                {{"robot": "r1", "mode": "vision", "estimate": {pose},
                  "mission": {{"status": "active"}}, "last_update_age_ns": 5000000}},
                {{"robot": "r2", "mode": "uninitialized", "mission": {{"status": "waiting"}}}}],
              "cameras": [{{"camera": "C1", "online": true, "rate_hz": 25.0}}],
              "counters": {{"odometry": {{"received": 7, "malformed": 1, "dropped": 2}}}},
              "latency_histogram": {{"le_ns": [1000000, 5000000], "counts": [3, 9],
                "count": 10, "sum_ns": 30000000}}}}"#
        ));
        let r = fleet_report(Ok(s));
        assert_eq!(r.ready, Ok(()));
        let m = &r.metrics;
        for line in [
            "lps_fleet_reachable 1",
            r#"lps_robot_mode{robot="r1",mode="vision"} 1"#,
            r#"lps_robot_mode{robot="r1",mode="uninitialized"} 0"#,
            r#"lps_robot_mode{robot="r2",mode="uninitialized"} 1"#,
            r#"lps_robot_position_sigma_meters{robot="r1"} 0.005"#,
            r#"lps_robot_estimate_age_seconds{robot="r1"} 0.005"#,
            r#"lps_missions{status="active"} 1"#,
            r#"lps_missions{status="waiting"} 1"#,
            r#"lps_missions{status="reached"} 0"#,
            r#"lps_camera_online{camera="C1"} 1"#,
            r#"lps_camera_frame_rate_hertz{camera="C1"} 25"#,
            r#"lps_messages_malformed_total{stream="odometry"} 1"#,
            r#"lps_capture_to_estimate_seconds_bucket{le="0.005"} 9"#,
            r#"lps_capture_to_estimate_seconds_bucket{le="+Inf"} 10"#,
            "lps_capture_to_estimate_seconds_sum 0.03",
        ] {
            assert!(m.lines().any(|l| l == line), "no {line:?} in\n{m}");
        }
        // r2 has no estimate: no σ, no age.
        assert!(!m.contains(r#"sigma_meters{robot="r2"}"#), "{m}");
    }
}
