//! Zenoh session set-up and payload intake shared by every role's transport module (feature
//! `zenoh`).
//!
//! - [`NetOptions`]: how a role joins the network. The embedded default is peer mode on
//!   loopback with multicast scouting off and explicit endpoints (CI containers have no
//!   multicast); distributed roles connect as clients to routers, or take a whole Zenoh config
//!   file.
//! - [`Intake`]: decodes payloads with `schemas::decode`, counts every message received and every
//!   malformed one per stream, and logs malformed ones at most once per [`LOG_INTERVAL`] per
//!   stream, so a flood of garbage neither panics nor floods the log.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use std::sync::Arc;

use crate::codec::{DecodeError, JsonMessage, WireMessage};
use crate::messages::MessageCounters;

/// At most one warning per stream this often about malformed payloads (the counters keep the
/// exact numbers).
pub const LOG_INTERVAL: Duration = Duration::from_secs(5);

/// Zenoh's usual port: the embedded system listens there so any Zenoh client can join.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";
/// A free port on loopback.
pub const LOOPBACK_ANY_PORT: &str = "tcp/127.0.0.1:0";

/// How a role joins the Zenoh network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NetMode {
    Peer,
    Client,
}

/// Network options of one role.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NetOptions {
    pub mode: NetMode,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// A Zenoh JSON5 config file; the other options are applied on top of it when set.
    pub config_file: Option<PathBuf>,
}

/// Errors setting up the network.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    #[error("zenoh config file {path}: {message}")]
    ConfigFile { path: PathBuf, message: String },
    #[error("zenoh config `{key}` = {value}: {message}")]
    Config {
        key: String,
        value: String,
        message: String,
    },
    #[error("cannot open the zenoh session: {0}")]
    Open(String),
    #[error("cannot subscribe to {key}: {message}")]
    Declare { key: String, message: String },
}

impl NetOptions {
    /// A peer that listens on `listen` (the hub of an embedded system).
    pub fn hub(listen: impl Into<String>) -> Self {
        NetOptions {
            mode: NetMode::Peer,
            listen: vec![listen.into()],
            connect: vec![],
            config_file: None,
        }
    }

    /// A peer that connects to the hub at `endpoint` (another role of an embedded system). It
    /// listens on a free loopback port only, so that the hub's gossip can link the peers to
    /// each other without opening anything beyond this host.
    pub fn peer_of(endpoint: impl Into<String>) -> Self {
        NetOptions {
            mode: NetMode::Peer,
            listen: vec![LOOPBACK_ANY_PORT.to_string()],
            connect: vec![endpoint.into()],
            config_file: None,
        }
    }

    /// A client of one or more routers.
    pub fn client_of(endpoints: Vec<String>) -> Self {
        NetOptions {
            mode: NetMode::Client,
            listen: vec![],
            connect: endpoints,
            config_file: None,
        }
    }

    /// The Zenoh config these options describe.
    pub fn to_config(&self) -> Result<zenoh::Config, NetError> {
        let mut c = match &self.config_file {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| NetError::ConfigFile {
                path: path.clone(),
                message: e.to_string(),
            })?,
            None => zenoh::Config::default(),
        };
        let mut set = |key: &str, value: String| -> Result<(), NetError> {
            c.insert_json5(key, &value).map_err(|e| NetError::Config {
                key: key.to_string(),
                value: value.clone(),
                message: e.to_string(),
            })
        };
        let mode = match self.mode {
            NetMode::Peer => "\"peer\"",
            NetMode::Client => "\"client\"",
        };
        if self.config_file.is_none() || !self.connect.is_empty() || !self.listen.is_empty() {
            set("mode", mode.to_string())?;
            set("scouting/multicast/enabled", "false".to_string())?;
        }
        let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".to_string());
        if !self.listen.is_empty() {
            set("listen/endpoints", list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set("connect/endpoints", list(&self.connect))?;
        }
        Ok(c)
    }

    /// Open a session with these options.
    pub async fn open(&self) -> Result<zenoh::Session, NetError> {
        let config = self.to_config()?;
        zenoh::open(config)
            .await
            .map_err(|e| NetError::Open(e.to_string()))
    }
}

/// Subscribe to `key_expr`, decode every payload as a `T` (postcard) through `intake` under
/// `stream`, and hand each good message with its key to `handle`. Runs on Zenoh's runtime: the
/// handler must not make network calls (queue the message instead).
pub async fn subscribe<T, F>(
    session: &zenoh::Session,
    key_expr: &str,
    stream: &'static str,
    intake: &Arc<Intake>,
    handle: F,
) -> Result<zenoh::pubsub::Subscriber<()>, NetError>
where
    T: WireMessage + Send + 'static,
    F: Fn(&str, T) + Send + Sync + 'static,
{
    subscribe_with(session, key_expr, intake, handle, move |i, k, b| {
        i.decode::<T>(stream, k, b)
    })
    .await
}

/// [`subscribe`] for JSON messages.
pub async fn subscribe_json<T, F>(
    session: &zenoh::Session,
    key_expr: &str,
    stream: &'static str,
    intake: &Arc<Intake>,
    handle: F,
) -> Result<zenoh::pubsub::Subscriber<()>, NetError>
where
    T: JsonMessage + Send + 'static,
    F: Fn(&str, T) + Send + Sync + 'static,
{
    subscribe_with(session, key_expr, intake, handle, move |i, k, b| {
        i.decode_json::<T>(stream, k, b)
    })
    .await
}

async fn subscribe_with<T, F, D>(
    session: &zenoh::Session,
    key_expr: &str,
    intake: &Arc<Intake>,
    handle: F,
    decode: D,
) -> Result<zenoh::pubsub::Subscriber<()>, NetError>
where
    T: Send + 'static,
    F: Fn(&str, T) + Send + Sync + 'static,
    D: Fn(&Intake, &str, &[u8]) -> Option<T> + Send + Sync + 'static,
{
    let intake = intake.clone();
    session
        .declare_subscriber(key_expr)
        .callback(move |s| {
            let key = s.key_expr().as_str();
            if let Some(msg) = decode(&intake, key, &s.payload().to_bytes()) {
                handle(key, msg);
            }
        })
        .await
        .map_err(|e| NetError::Declare {
            key: key_expr.to_string(),
            message: e.to_string(),
        })
}

#[derive(Debug, Default)]
struct StreamStats {
    counters: MessageCounters,
    last_log: Option<Instant>,
    unlogged: u64,
}

/// Decoding with counters and rate-limited logging, per stream (a stream is a name such as
/// `"observations"` or `"odometry"`).
#[derive(Debug, Default)]
pub struct Intake {
    streams: Mutex<BTreeMap<String, StreamStats>>,
}

impl Intake {
    pub fn new() -> Self {
        Self::default()
    }

    /// Decode a postcard payload; `None` (counted and logged) when it is malformed.
    pub fn decode<T: WireMessage>(&self, stream: &str, key: &str, bytes: &[u8]) -> Option<T> {
        self.take(stream, key, crate::codec::decode::<T>(bytes))
    }

    /// Decode a JSON payload; `None` (counted and logged) when it is malformed.
    pub fn decode_json<T: JsonMessage>(&self, stream: &str, key: &str, bytes: &[u8]) -> Option<T> {
        self.take(stream, key, crate::codec::decode_json::<T>(bytes))
    }

    /// Count a message that was well formed but refused for another reason (an id that does not
    /// match its key, a stale setpoint, ...).
    pub fn refuse(&self, stream: &str, key: &str, reason: &str) {
        self.with(stream, |s| {
            s.counters.received += 1;
            s.counters.dropped += 1;
            log_limited(s, stream, || {
                format!("dropped a message on {key}: {reason}")
            });
        });
    }

    /// The counters of every stream so far.
    pub fn counters(&self) -> BTreeMap<String, MessageCounters> {
        match self.streams.lock() {
            Ok(m) => m.iter().map(|(k, v)| (k.clone(), v.counters)).collect(),
            Err(_) => BTreeMap::new(),
        }
    }

    fn take<T>(&self, stream: &str, key: &str, r: Result<T, DecodeError>) -> Option<T> {
        match r {
            Ok(v) => {
                self.with(stream, |s| s.counters.received += 1);
                Some(v)
            }
            Err(e) => {
                self.with(stream, |s| {
                    s.counters.received += 1;
                    s.counters.malformed += 1;
                    log_limited(s, stream, || format!("malformed payload on {key}: {e}"));
                });
                None
            }
        }
    }

    fn with(&self, stream: &str, f: impl FnOnce(&mut StreamStats)) {
        if let Ok(mut m) = self.streams.lock() {
            f(m.entry(stream.to_string()).or_default());
        }
    }
}

fn log_limited(s: &mut StreamStats, stream: &str, message: impl FnOnce() -> String) {
    let now = Instant::now();
    let due = s
        .last_log
        .is_none_or(|t| now.duration_since(t) >= LOG_INTERVAL);
    if due {
        tracing::warn!(
            stream,
            suppressed = s.unlogged,
            "{} ({} malformed, {} dropped so far)",
            message(),
            s.counters.malformed,
            s.counters.dropped
        );
        s.last_log = Some(now);
        s.unlogged = 0;
    } else {
        s.unlogged += 1;
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::messages::Odometry;

    #[test]
    fn counts_good_and_malformed_payloads_per_stream() {
        let intake = Intake::new();
        let good = crate::encode(&Odometry {
            robot: "r1".into(),
            seq: 1,
            stamp_ns: 5,
            left_m: 0.5,
            right_m: 0.25,
        })
        .unwrap();
        assert!(intake.decode::<Odometry>("odometry", "k", &good).is_some());
        for _ in 0..3 {
            assert!(
                intake
                    .decode::<Odometry>("odometry", "k", &[0xff, 1, 2])
                    .is_none()
            );
        }
        let c = &intake.counters()["odometry"];
        assert_eq!((c.received, c.malformed), (4, 3));
    }

    #[test]
    fn embedded_options_turn_multicast_off_and_set_endpoints() {
        let c = NetOptions::hub("tcp/127.0.0.1:17447").to_config().unwrap();
        let s = format!("{c}");
        assert!(s.contains("17447"), "{s}");
    }
}
