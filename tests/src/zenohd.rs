//! Real Zenoh routers for the tests: `zenohd` (the registry binary at the workspace's Zenoh
//! version, which `.ci/run` installs when missing) running a config of `deploy/zenoh/` in a
//! directory of its own (with a copy of `users.txt.example` as its `users.txt`), on a free
//! loopback port. Stopped (killed) when dropped. Self-contained (std, tempfile, zenoh), so
//! that the `lps` command's own tests include it too (`#[path]`).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The `deploy/zenoh/` directory (from either crate that includes this file).
pub fn config_dir() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let own = here.join("zenoh");
    if own.join("router.json5").is_file() {
        own
    } else {
        here.join("../deploy/zenoh")
    }
}

/// A config file of `deploy/zenoh/`.
pub fn config(name: &str) -> PathBuf {
    config_dir().join(name)
}

/// The `zenohd` to run: `$LPS_ZENOHD`, else `zenohd` on the `PATH`, else Cargo's bin directory.
pub fn binary() -> PathBuf {
    if let Some(p) = std::env::var_os("LPS_ZENOHD") {
        return PathBuf::from(p);
    }
    let on_path = std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .map(|d| d.join("zenohd"))
        .find(|p| p.is_file());
    let cargo_bin = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))
        .map(|c| c.join("bin/zenohd"));
    on_path
        .or(cargo_bin.filter(|p| p.is_file()))
        .unwrap_or_else(|| {
            panic!(
                "no zenohd: `TCP_LINGER_TIMEOUT=1 cargo install zenohd@1.10.2 --locked` (.ci/run does), or set LPS_ZENOHD"
            )
        })
}

/// A running `zenohd`.
#[derive(Debug)]
pub struct Zenohd {
    child: Child,
    /// Where it listens (`tcp/127.0.0.1:PORT`).
    pub endpoint: String,
    _dir: tempfile::TempDir,
}

impl Zenohd {
    /// `zenohd -c CONFIG` in a fresh directory holding `users.txt`, listening on a free
    /// loopback port and, when `connect` is given, connecting there (a second router of a mesh).
    pub fn start(config_name: &str, connect: Option<&str>) -> Zenohd {
        let endpoint = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port())
        };
        Zenohd::start_on(config_name, &endpoint, connect)
    }

    /// [`Zenohd::start`] on a given `endpoint` (a router restarted where it was).
    pub fn start_on(config_name: &str, endpoint: &str, connect: Option<&str>) -> Zenohd {
        let dir = tempfile::tempdir().unwrap();
        std::fs::copy(config("users.txt.example"), dir.path().join("users.txt")).unwrap();
        Zenohd::spawn(&config(config_name), endpoint, connect, dir)
    }

    /// `zenohd -c tls/CONFIG` (`deploy/zenoh/tls/`) in a fresh directory whose `certs/` holds
    /// the files of `certs` (`lps certs` output), on `endpoint` (`tls/127.0.0.1:PORT`; see
    /// [`free_tls_endpoint`]), joining `connect` when given.
    pub fn start_tls(
        config_name: &str,
        certs: &Path,
        endpoint: &str,
        connect: Option<&str>,
    ) -> Zenohd {
        let path = config(&format!("tls/{config_name}"));
        Zenohd::start_tls_file(&path, certs, endpoint, connect)
    }

    /// [`Zenohd::start_tls`] of a config file anywhere (a site's edited copy).
    pub fn start_tls_file(
        config_path: &Path,
        certs: &Path,
        endpoint: &str,
        connect: Option<&str>,
    ) -> Zenohd {
        let dir = tempfile::tempdir().unwrap();
        let own = dir.path().join("certs");
        std::fs::create_dir(&own).unwrap();
        for f in std::fs::read_dir(certs).unwrap() {
            let f = f.unwrap();
            if f.file_type().unwrap().is_file() {
                std::fs::copy(f.path(), own.join(f.file_name())).unwrap();
            }
        }
        Zenohd::spawn(config_path, endpoint, connect, dir)
    }

    fn spawn(
        config_path: &Path,
        endpoint: &str,
        connect: Option<&str>,
        dir: tempfile::TempDir,
    ) -> Zenohd {
        let endpoint = endpoint.to_string();
        let mut cmd = Command::new(binary());
        cmd.current_dir(dir.path())
            .arg("-c")
            .arg(config_path)
            .arg("--cfg")
            .arg(format!("listen/endpoints:[\"{endpoint}\"]"))
            .env(
                "RUST_LOG",
                std::env::var("LPS_ZENOHD_LOG").unwrap_or_else(|_| "warn".into()),
            );
        // zenohd logs on stdout.
        let log = std::fs::File::create(dir.path().join("zenohd.log")).unwrap();
        cmd.stdout(Stdio::from(log.try_clone().unwrap()))
            .stderr(Stdio::from(log));
        if let Some(c) = connect {
            cmd.arg("--cfg").arg(format!("connect/endpoints:[\"{c}\"]"));
        }
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("{}: {e}", binary().display()));
        let z = Zenohd {
            child,
            endpoint,
            _dir: dir,
        };
        z.wait_listening(Duration::from_secs(10));
        z
    }

    fn wait_listening(&self, timeout: Duration) {
        let addr = self
            .endpoint
            .trim_start_matches("tcp/")
            .trim_start_matches("tls/");
        let deadline = Instant::now() + timeout;
        while std::net::TcpStream::connect(addr).is_err() {
            assert!(
                Instant::now() < deadline,
                "zenohd did not listen on {addr} within {timeout:?}: {}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// What it logged.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self._dir.path().join("zenohd.log")).unwrap_or_default()
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Kill it (SIGKILL) and wait for it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Zenohd {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The example users file's password of `user`.
pub fn password(user: &str) -> String {
    std::fs::read_to_string(config("users.txt.example"))
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{user}:")).map(str::to_string))
        .unwrap_or_else(|| panic!("{user} in users.txt.example"))
}

/// A session as `role`'s client config (`client-{role}.json5`) says, connected to `endpoint`.
pub async fn client_as(role: &str, endpoint: &str) -> zenoh::Session {
    let mut c = zenoh::Config::from_file(config(&format!("client-{role}.json5")))
        .unwrap_or_else(|e| panic!("client-{role}.json5: {e}"));
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    zenoh::open(c)
        .await
        .unwrap_or_else(|e| panic!("{role} connects to {endpoint}: {e}"))
}

/// A free loopback TLS endpoint, `tls/127.0.0.1:PORT`.
pub fn free_tls_endpoint() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    format!("tls/127.0.0.1:{}", l.local_addr().unwrap().port())
}

/// `tls/client-{role}.json5` connecting to `endpoint`, its certificate files taken from `certs`
/// (`ca.pem`, and the role's `{cn}.pem` and `{cn}.key`, the config's own names): a client
/// config as a site would have it.
pub fn tls_client_config(role: &str, endpoint: &str, certs: &Path) -> zenoh::Config {
    let path = config(&format!("tls/client-{role}.json5"));
    let mut c =
        zenoh::Config::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    for key in [
        "root_ca_certificate",
        "connect_certificate",
        "connect_private_key",
    ] {
        let rel: String =
            serde_json::from_str(&c.get_json(&format!("transport/link/tls/{key}")).unwrap())
                .unwrap();
        let file = Path::new(&rel).file_name().unwrap();
        set_tls_file(&mut c, key, &certs.join(file));
    }
    c
}

/// `config` holding the certificate and key of common name `cn` from `certs` instead of its own
/// (another robot with the same role's config).
pub fn with_certificate(config: &mut zenoh::Config, certs: &Path, cn: &str) {
    for (key, ext) in [
        ("connect_certificate", "pem"),
        ("connect_private_key", "key"),
    ] {
        set_tls_file(config, key, &certs.join(format!("{cn}.{ext}")));
    }
}

/// Point `config`'s TLS setting `key` (`connect_certificate`, ...) at `file`.
fn set_tls_file(config: &mut zenoh::Config, key: &str, file: &Path) {
    config
        .insert_json5(
            &format!("transport/link/tls/{key}"),
            &format!("{:?}", file.display().to_string()),
        )
        .unwrap();
}
