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
