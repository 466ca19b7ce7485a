//! How a role joins the Zenoh network ([`NetOptions`]) and the one role runner ([`run_role`]):
//! open the session, serve on it, close it.

use std::future::Future;
use std::path::PathBuf;

use zenoh::Session;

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

/// A lost router is tried again after this, then twice as long each time up to
/// [`RETRY_MAX_MS`].
pub const RETRY_INIT_MS: u64 = 250;
/// The longest wait between two tries to reach a lost router.
pub const RETRY_MAX_MS: u64 = 1000;
/// A client's lease, ms, as the routers' (`deploy/zenoh/router.json5`): a router gives a cut
/// client's session up after it, and so takes the client back at once when the link returns
/// (with Zenoh's 10 s default it still holds the old session and refuses the new one).
pub const CLIENT_LEASE_MS: u64 = 3000;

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
    #[error("cannot close the zenoh session: {0}")]
    Close(String),
    #[error("cannot declare the {what} on {key}: {message}")]
    Declare {
        what: &'static str,
        key: String,
        message: String,
    },
    #[error("cannot query {selector}: {message}")]
    Get { selector: String, message: String },
    #[error("cannot encode the message for {key}: {message}")]
    Encode { key: String, message: String },
    #[error("cannot send on {key}: {message}")]
    Put { key: String, message: String },
    #[error("an agent's task ended: {0}")]
    Task(String),
}

impl NetError {
    pub(super) fn declare(what: &'static str, key: &str, e: impl std::fmt::Display) -> Self {
        NetError::Declare {
            what,
            key: key.to_string(),
            message: e.to_string(),
        }
    }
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

    /// A role's session as a user describes it (`lps fleet|edge|robot`): a client of the
    /// routers it connects to, unless `peer` (or it connects to nothing: then a peer);
    /// listening on [`DEFAULT_LISTEN`] when nothing at all is given.
    pub fn of_role(
        listen: Vec<String>,
        connect: Vec<String>,
        config_file: Option<PathBuf>,
        peer: bool,
    ) -> Self {
        let mode = if connect.is_empty() || peer {
            NetMode::Peer
        } else {
            NetMode::Client
        };
        let listen = if listen.is_empty() && connect.is_empty() && config_file.is_none() {
            vec![DEFAULT_LISTEN.to_string()]
        } else {
            listen
        };
        NetOptions {
            mode,
            listen,
            connect,
            config_file,
        }
    }

    /// A second session of the process that runs a role with these options (its console, its
    /// recorder): the same routers (or config) in the same mode, or, when the role only listens,
    /// a peer of its first listening endpoint; never listening on the role's own port.
    pub fn beside(&self) -> NetOptions {
        if self.connect.is_empty() && self.config_file.is_none() {
            let listen = self
                .listen
                .first()
                .cloned()
                .unwrap_or_else(|| DEFAULT_LISTEN.to_string());
            return NetOptions::peer_of(listen);
        }
        let mut net = self.clone();
        net.listen = match net.mode {
            NetMode::Peer => vec![LOOPBACK_ANY_PORT.to_string()],
            NetMode::Client => Vec::new(),
        };
        net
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
        if self.config_file.is_none() {
            // Back within a second of a router's return (Zenoh's default waits up to 4 s).
            set(
                "connect/retry",
                format!(
                    "{{period_init_ms: {RETRY_INIT_MS}, period_max_ms: {RETRY_MAX_MS}, period_increase_factor: 2}}"
                ),
            )?;
            if self.mode == NetMode::Client {
                set("transport/link/tx/lease", CLIENT_LEASE_MS.to_string())?;
            }
        }
        Ok(c)
    }

    /// Open a session with these options.
    ///
    /// A refused TLS session says what is wrong with its own certificate, where its files tell
    /// (Zenoh says only that it could not connect; the router logs the cause).
    pub async fn open(&self) -> Result<zenoh::Session, NetError> {
        let config = self.to_config()?;
        let tls = tls_files(&config);
        zenoh::open(config).await.map_err(|e| {
            let why = tls.and_then(|f| certs::diagnose(&f, time::OffsetDateTime::now_utc()));
            match why {
                Some(why) => NetError::Open(format!("{e}: {why}")),
                None => NetError::Open(e.to_string()),
            }
        })
    }
}

/// Run one role: open a session with `net`, `serve` on it until it returns, then close the
/// session. The serving error, if any, wins over the closing one.
pub async fn run_role<E, Fut>(net: &NetOptions, serve: impl FnOnce(Session) -> Fut) -> Result<(), E>
where
    Fut: Future<Output = Result<(), E>>,
    E: From<NetError>,
{
    let session = net.open().await?;
    let served = serve(session.clone()).await;
    let closed = session
        .close()
        .await
        .map_err(|e| E::from(NetError::Close(e.to_string())));
    served.and(closed)
}

/// A future that completes when the agents of [`run_agents`] are to stop.
pub type Stop = std::pin::Pin<Box<dyn Future<Output = ()> + Send>>;

/// Run several agents of one role kind (the cameras of a camera host, the robots of a robot
/// host) on one session opened with `net`, each as `serve(session, agent, stop)`, until
/// `shutdown` completes or one of them ends (which stops the others). The first error wins.
pub async fn run_agents<A, E, Fut>(
    net: &NetOptions,
    agents: Vec<A>,
    serve: impl Fn(Session, A, Stop) -> Fut,
    shutdown: impl Future<Output = ()>,
) -> Result<(), E>
where
    Fut: Future<Output = Result<(), E>> + Send + 'static,
    E: From<NetError> + Send + 'static,
{
    run_role(net, |session| async move {
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let mut running = tokio::task::JoinSet::new();
        for agent in agents {
            let mut stopped = stopped.clone();
            let stop: Stop = Box::pin(async move {
                let _ = stopped.wait_for(|s| *s).await;
            });
            running.spawn(serve(session.clone(), agent, stop));
        }
        let joined = |ended: Result<Result<(), E>, tokio::task::JoinError>| {
            ended.unwrap_or_else(|e| Err(E::from(NetError::Task(e.to_string()))))
        };
        tokio::pin!(shutdown);
        let mut result = Ok(());
        tokio::select! {
            _ = &mut shutdown => {}
            Some(ended) = running.join_next() => result = joined(ended),
        }
        let _ = stop.send(true);
        while let Some(ended) = running.join_next().await {
            result = result.and(joined(ended));
        }
        result
    })
    .await
}

/// The TLS files of `config`, when it connects over TLS.
fn tls_files(config: &zenoh::Config) -> Option<certs::ClientFiles> {
    fn get<T: serde::de::DeserializeOwned>(config: &zenoh::Config, key: &str) -> Option<T> {
        serde_json::from_str(&config.get_json(key).ok()?).ok()
    }
    let connect: Vec<String> = get(config, "connect/endpoints")?;
    if !connect.iter().any(|e| e.starts_with("tls/")) {
        return None;
    }
    let tls = |key: &str| format!("transport/link/tls/{key}");
    let path = |key: &str| get::<Option<std::path::PathBuf>>(config, &tls(key)).flatten();
    Some(certs::ClientFiles {
        root_ca_certificate: path("root_ca_certificate"),
        connect_certificate: path("connect_certificate"),
        enable_mtls: get::<Option<bool>>(config, &tls("enable_mtls"))
            .flatten()
            .unwrap_or(false),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn embedded_options_turn_multicast_off_and_set_endpoints() {
        let c = NetOptions::hub("tcp/127.0.0.1:17447").to_config().unwrap();
        let s = format!("{c}");
        assert!(s.contains("17447"), "{s}");
        let client = NetOptions::client_of(vec!["tcp/10.0.0.1:7447".into()]);
        let c: serde_json::Value = serde_json::to_value(client.to_config().unwrap()).unwrap();
        let retry = &c["connect"]["retry"];
        assert_eq!(retry["period_init_ms"], RETRY_INIT_MS, "{retry}");
        assert_eq!(retry["period_max_ms"], RETRY_MAX_MS, "{retry}");
    }

    #[test]
    fn a_session_beside_a_role_never_takes_its_listening_port() {
        let hub = NetOptions::hub("tcp/127.0.0.1:17447").beside();
        assert_eq!(hub, NetOptions::peer_of("tcp/127.0.0.1:17447"));
        let client = NetOptions::client_of(vec!["tcp/10.0.0.1:7447".into()]).beside();
        assert_eq!(
            client,
            NetOptions::client_of(vec!["tcp/10.0.0.1:7447".into()])
        );
        let mut peer = NetOptions::hub("tcp/127.0.0.1:17447");
        peer.connect = vec!["tcp/10.0.0.1:7447".into()];
        assert_eq!(peer.beside().listen, vec![LOOPBACK_ANY_PORT.to_string()]);
        assert_eq!(peer.beside().connect, peer.connect);
    }
}
