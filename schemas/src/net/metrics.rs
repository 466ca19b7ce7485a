//! A role's metrics and health over HTTP (`--metrics ADDR`): Prometheus' text format at
//! `/metrics`, `/healthz` (the process is alive) and `/readyz` (connected and doing its work:
//! 503 with the reason otherwise), all from one [`Report`] a role makes when asked.
//!
//! [`Exposition`] writes the text format (version 0.0.4) as `promtool check metrics` reads it:
//! each family's `# HELP` and `# TYPE` once, before its samples; counters named `…_total`;
//! base units (seconds, metres, hertz); label values escaped.

use std::fmt::Write as _;
use std::future::Future;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;

use axum::http::{StatusCode, header};
use axum::response::IntoResponse;

/// What a role reports when scraped: its metrics as text, and whether it is ready.
#[derive(Debug, Clone)]
pub struct Report {
    /// The exposition ([`Exposition::finish`]).
    pub metrics: String,
    /// `Err(reason)` while the role is not ready (not connected, not localizing, …).
    pub ready: Result<(), String>,
}

/// How a role makes its [`Report`]: called on every request.
pub type Reporter = Arc<dyn Fn() -> Pin<Box<dyn Future<Output = Report> + Send>> + Send + Sync>;

/// A metric family's type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Counter,
    Gauge,
    Histogram,
}

impl Kind {
    fn word(self) -> &'static str {
        match self {
            Kind::Counter => "counter",
            Kind::Gauge => "gauge",
            Kind::Histogram => "histogram",
        }
    }
}

/// Prometheus' text format, written family by family.
#[derive(Debug, Default)]
pub struct Exposition {
    out: String,
    families: Vec<String>,
}

impl Exposition {
    pub fn new() -> Exposition {
        Exposition::default()
    }

    /// Start family `name` (its samples follow); a family started again is not repeated.
    pub fn family(&mut self, name: &str, kind: Kind, help: &str) -> &mut Exposition {
        if !self.families.iter().any(|f| f == name) {
            self.families.push(name.to_string());
            let help = help.replace('\\', "\\\\").replace('\n', "\\n");
            let _ = writeln!(self.out, "# HELP {name} {help}");
            let _ = writeln!(self.out, "# TYPE {name} {}", kind.word());
        }
        self
    }

    /// One sample of the family last started: `name` (the family's, or with a histogram's
    /// suffix), its labels and value.
    pub fn sample(&mut self, name: &str, labels: &[(&str, &str)], value: f64) -> &mut Exposition {
        self.out.push_str(name);
        if !labels.is_empty() {
            self.out.push('{');
            for (i, (k, v)) in labels.iter().enumerate() {
                if i > 0 {
                    self.out.push(',');
                }
                let v = v
                    .replace('\\', "\\\\")
                    .replace('"', "\\\"")
                    .replace('\n', "\\n");
                let _ = write!(self.out, "{k}=\"{v}\"");
            }
            self.out.push('}');
        }
        let _ = writeln!(self.out, " {}", number(value));
        self
    }

    /// A histogram family's samples: cumulative `counts` at the upper bounds `le` (seconds),
    /// then `+Inf`, the sum and the count.
    pub fn histogram(
        &mut self,
        name: &str,
        labels: &[(&str, &str)],
        le: &[f64],
        counts: &[u64],
        sum: f64,
        count: u64,
    ) -> &mut Exposition {
        let bucket = format!("{name}_bucket");
        for (bound, n) in le.iter().zip(counts) {
            let b = number(*bound);
            let mut with = labels.to_vec();
            with.push(("le", &b));
            self.sample(&bucket, &with, *n as f64);
        }
        let mut with = labels.to_vec();
        with.push(("le", "+Inf"));
        self.sample(&bucket, &with, count as f64);
        self.sample(&format!("{name}_sum"), labels, sum);
        self.sample(&format!("{name}_count"), labels, count as f64)
    }

    /// The text.
    pub fn finish(self) -> String {
        self.out
    }
}

/// A sample value as the format writes it (`NaN`, `+Inf`, `-Inf`, else the shortest form).
fn number(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v == f64::INFINITY {
        "+Inf".into()
    } else if v == f64::NEG_INFINITY {
        "-Inf".into()
    } else {
        format!("{v}")
    }
}

/// Why the metrics server did not start.
#[derive(Debug, thiserror::Error)]
#[error("--metrics {addr}: {reason}")]
pub struct MetricsError {
    pub addr: SocketAddr,
    pub reason: String,
}

/// Bind `addr` (an error at once if it cannot be bound) and serve `/metrics`, `/healthz` and
/// `/readyz` from `report` until `shutdown` completes. The returned future is the server.
pub async fn bind(
    addr: SocketAddr,
    report: Reporter,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<impl Future<Output = ()> + Send, MetricsError> {
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| MetricsError {
            addr,
            reason: e.to_string(),
        })?;
    let (metrics, ready) = (report.clone(), report);
    let app = axum::Router::new()
        .route(
            "/metrics",
            axum::routing::get(move || {
                let report = metrics.clone();
                async move {
                    (
                        [(
                            header::CONTENT_TYPE,
                            "text/plain; version=0.0.4; charset=utf-8",
                        )],
                        report().await.metrics,
                    )
                }
            }),
        )
        .route("/healthz", axum::routing::get(|| async { "ok\n" }))
        .route(
            "/readyz",
            axum::routing::get(move || {
                let report = ready.clone();
                async move {
                    match report().await.ready {
                        Ok(()) => (StatusCode::OK, "ready\n".to_string()).into_response(),
                        Err(why) => (
                            StatusCode::SERVICE_UNAVAILABLE,
                            format!("not ready: {why}\n"),
                        )
                            .into_response(),
                    }
                }
            }),
        );
    Ok(async move {
        if let Err(e) = axum::serve(listener, app)
            .with_graceful_shutdown(shutdown)
            .await
        {
            tracing::warn!("the metrics server at {addr} stopped: {e}");
        }
    })
}

/// Whether an agent does its work: `Err(reason)` when not (a camera offline).
pub type Working = Arc<dyn Fn() -> Result<(), String> + Send + Sync>;

/// The metrics of one process's agents (an edge host's cameras, a robot host's robots), each
/// added as it starts: its intake's counters, its clock against the fleet's and whether it
/// works. Ready when every agent's clock is set against the fleet's and every agent works.
#[derive(Clone, Default)]
pub struct Board {
    agents: Arc<std::sync::Mutex<Vec<Agent>>>,
}

struct Agent {
    role: crate::keys::Role,
    name: String,
    intake: Arc<super::Intake>,
    time: Arc<crate::timesync::RoleTime>,
    working: Option<Working>,
}

impl std::fmt::Debug for Board {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.agents.lock().map(|a| a.len()).unwrap_or(0);
        write!(f, "Board({n} agents)")
    }
}

impl Board {
    pub fn new() -> Board {
        Board::default()
    }

    /// The first of `boards` (a new one unless its caller shares one), made every other's: the
    /// agents of one process on one board.
    pub fn shared<'a>(mut boards: impl Iterator<Item = &'a mut Board>) -> Board {
        let first = boards.next().cloned().unwrap_or_default();
        for b in boards {
            *b = first.clone();
        }
        first
    }

    /// Add an agent as it starts.
    pub fn add(
        &self,
        (role, name): (crate::keys::Role, &str),
        intake: Arc<super::Intake>,
        time: Arc<crate::timesync::RoleTime>,
        working: Option<Working>,
    ) {
        if let Ok(mut a) = self.agents.lock() {
            // An agent started again (a camera's edge restarted) replaces its old self.
            a.retain(|old| (old.role, old.name.as_str()) != (role, name));
            a.push(Agent {
                role,
                name: name.to_string(),
                intake,
                time,
                working,
            });
        }
    }

    /// Its agents' metrics, and whether they are ready.
    pub fn report(&self) -> Report {
        let mut e = Exposition::new();
        let ready = self.write(&mut e);
        Report {
            metrics: e.finish(),
            ready,
        }
    }

    /// Its agents' metrics into `e` (families `lps_agent_…`, labelled by role and name), and
    /// whether they are ready.
    pub fn write(&self, e: &mut Exposition) -> Result<(), String> {
        let Ok(agents) = self.agents.lock() else {
            return Err("the agents' board is poisoned".into());
        };
        let mut ready = if agents.is_empty() {
            Err("no agent has started yet".to_string())
        } else {
            Ok(())
        };
        for (family, help, of) in COUNTED {
            let family = format!("lps_agent_{family}");
            e.family(&family, Kind::Counter, help);
            for a in agents.iter() {
                for (stream, c) in a.intake.counters() {
                    let labels = [
                        ("role", a.role.as_str()),
                        ("name", &a.name),
                        ("stream", &stream),
                    ];
                    e.sample(&family, &labels, of(&c) as f64);
                }
            }
        }
        e.family(
            "lps_agent_clock_synced",
            Kind::Gauge,
            "1 once the agent's clock is set against the fleet's (or shares it), else 0.",
        );
        for a in agents.iter() {
            let labels = [("role", a.role.as_str()), ("name", a.name.as_str())];
            e.sample(
                "lps_agent_clock_synced",
                &labels,
                if a.time.ready() { 1.0 } else { 0.0 },
            );
        }
        let reports: Vec<_> = agents
            .iter()
            .filter_map(|a| Some((a.role.as_str(), a.name.as_str(), a.time.report()?)))
            .collect();
        clock_offsets(e, "lps_agent_", reports);
        e.family(
            "lps_agent_working",
            Kind::Gauge,
            "1 while the agent does its work (a camera online), else 0.",
        );
        for a in agents.iter() {
            let works = a.working.as_ref().map_or(Ok(()), |w| w());
            let labels = [("role", a.role.as_str()), ("name", a.name.as_str())];
            e.sample(
                "lps_agent_working",
                &labels,
                if works.is_ok() { 1.0 } else { 0.0 },
            );
            if ready.is_ok() {
                if let Err(why) = works {
                    ready = Err(format!("{} {}: {why}", a.role.as_str(), a.name));
                } else if !a.time.ready() {
                    ready = Err(format!(
                        "{} {}: its clock is not set against the fleet's yet (no fleet answered)",
                        a.role.as_str(),
                        a.name
                    ));
                }
            }
        }
        ready
    }

    /// [`Board::report`] as a server asks for it.
    pub fn reporter(&self) -> Reporter {
        let board = self.clone();
        Arc::new(move || {
            let report = board.report();
            Box::pin(async move { report })
        })
    }
}

/// One figure of a clock report, in seconds.
type Reading = fn(&crate::messages::ClockReport) -> f64;

/// Each role's clock offset against the fleet's and its uncertainty: (role, name, report).
pub fn clock_offsets<'a>(
    e: &mut Exposition,
    prefix: &str,
    reports: impl IntoIterator<Item = (&'a str, &'a str, crate::messages::ClockReport)>,
) {
    let reports: Vec<_> = reports.into_iter().collect();
    let families: [(&str, &str, Reading); 2] = [
        (
            "clock_offset_seconds",
            "An edge's or robot agent's clock minus the fleet's at its last exchange, seconds.",
            |r| r.offset_ns as f64 / 1e9,
        ),
        (
            "clock_offset_uncertainty_seconds",
            "How far the true clock offset may be from the one given, seconds.",
            |r| r.uncertainty_ns as f64 / 1e9,
        ),
    ];
    for (family, help, of) in families {
        let family = format!("{prefix}{family}");
        e.family(&family, Kind::Gauge, help);
        for (role, name, r) in &reports {
            e.sample(&family, &[("role", role), ("name", name)], of(r));
        }
    }
}

/// One of a stream's counts.
pub type Count = fn(&crate::messages::MessageCounters) -> u64;

/// The intake's three counters as families: name (after its prefix), help, which count.
pub const COUNTED: [(&str, &str, Count); 3] = [
    (
        "messages_received_total",
        "Payloads received, by stream.",
        |c| c.received,
    ),
    (
        "messages_malformed_total",
        "Payloads that did not decode or validate, by stream.",
        |c| c.malformed,
    ),
    (
        "messages_dropped_total",
        "Well-formed messages not used (stale, out of order, gated, too late, refused), by stream.",
        |c| c.dropped,
    ),
];

/// Serve `board` at `addr` while `run` runs (an address that cannot be bound: an error
/// before `run` starts); `None`: just `run`.
pub async fn beside<T>(
    addr: Option<SocketAddr>,
    board: &Board,
    run: impl Future<Output = T>,
) -> Result<T, MetricsError> {
    let Some(addr) = addr else {
        return Ok(run.await);
    };
    let server = Serving::start(addr, board.reporter()).await?;
    let out = run.await;
    server.stop().await;
    Ok(out)
}

/// A metrics server running on a task of its own until stopped.
#[derive(Debug)]
pub struct Serving {
    addr: SocketAddr,
    stop: tokio::sync::oneshot::Sender<()>,
    task: tokio::task::JoinHandle<()>,
}

impl Serving {
    /// Bind `addr` (an error at once if it cannot be bound) and serve `report` there.
    pub async fn start(addr: SocketAddr, report: Reporter) -> Result<Serving, MetricsError> {
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let server = bind(addr, report, async {
            let _ = stopped.await;
        })
        .await?;
        Ok(Serving {
            addr,
            stop,
            task: tokio::spawn(server),
        })
    }

    /// Where Prometheus scrapes it.
    pub fn url(&self) -> String {
        format!("http://{}/metrics", self.addr)
    }

    /// Stop serving, once the requests under way are answered.
    pub async fn stop(self) {
        let _ = self.stop.send(());
        let _ = self.task.await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn families_are_declared_once_and_label_values_escaped() {
        let mut e = Exposition::new();
        e.family("lps_x_total", Kind::Counter, "Things.\nCounted.")
            .sample("lps_x_total", &[("stream", "a\"b\\c")], 3.0);
        e.family("lps_x_total", Kind::Counter, "Things.").sample(
            "lps_x_total",
            &[("stream", "d")],
            4.5,
        );
        e.family("lps_y_seconds", Kind::Histogram, "Latency.")
            .histogram("lps_y_seconds", &[], &[0.001, 0.01], &[1, 3], 0.02, 4);
        assert_eq!(
            e.finish(),
            "# HELP lps_x_total Things.\\nCounted.\n\
             # TYPE lps_x_total counter\n\
             lps_x_total{stream=\"a\\\"b\\\\c\"} 3\n\
             lps_x_total{stream=\"d\"} 4.5\n\
             # HELP lps_y_seconds Latency.\n\
             # TYPE lps_y_seconds histogram\n\
             lps_y_seconds_bucket{le=\"0.001\"} 1\n\
             lps_y_seconds_bucket{le=\"0.01\"} 3\n\
             lps_y_seconds_bucket{le=\"+Inf\"} 4\n\
             lps_y_seconds_sum 0.02\n\
             lps_y_seconds_count 4\n"
        );
    }

    #[test]
    fn a_board_is_ready_only_when_every_agent_is_synced_and_works() {
        use crate::keys::Role;
        use crate::timesync::{ClockSkew, RoleTime};
        let board = Board::new();
        assert_eq!(board.report().ready, Err("no agent has started yet".into()));
        let intake = Arc::new(super::super::Intake::new());
        board.add(
            (Role::Robot, "r1"),
            intake.clone(),
            Arc::new(RoleTime::shared()),
            None,
        );
        assert_eq!(board.report().ready, Ok(()));
        let offline: Working = Arc::new(|| Err("the camera is offline: end of stream".into()));
        board.add(
            (Role::Edge, "C1"),
            intake.clone(),
            Arc::new(RoleTime::shared()),
            Some(offline),
        );
        let r = board.report();
        assert_eq!(
            r.ready,
            Err("edge C1: the camera is offline: end of stream".into())
        );
        assert!(
            r.metrics
                .contains("lps_agent_working{role=\"edge\",name=\"C1\"} 0\n")
        );
        let board = Board::new();
        let unsynced = Arc::new(RoleTime::synced(ClockSkew::default()));
        board.add((Role::Robot, "r2"), intake, unsynced, None);
        let r = board.report();
        assert!(
            r.ready
                .as_ref()
                .is_err_and(|e| e.contains("robot r2: its clock")),
            "{r:?}"
        );
        assert!(
            r.metrics
                .contains("lps_agent_clock_synced{role=\"robot\",name=\"r2\"} 0\n")
        );
    }

    #[test]
    fn values_that_are_not_finite_are_written_as_the_format_says() {
        assert_eq!(
            (
                number(f64::NAN),
                number(f64::INFINITY),
                number(-f64::INFINITY)
            ),
            ("NaN".into(), "+Inf".into(), "-Inf".into())
        );
        assert_eq!(number(1e-3), "0.001");
    }
}
