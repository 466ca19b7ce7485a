//! What the `lps` command-line tests share: running the binary, and the 768×576 camera they
//! render with (a PAL frame like the paper's cameras, f = 740 px, principal point at the image
//! centre).
#![allow(dead_code)] // each test binary uses its own part

use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Command};
use std::time::Duration;

use schemas::camera::{Camera, Distortion, Intrinsics};

/// The tests' one HTTP client (`lps_tests::http`), taken by its source: `lps-tests` depends on
/// this crate, so this crate's tests cannot depend on it without an import circle.
#[path = "../../../tests/src/http.rs"]
pub mod http;

/// `GET path` on `addr`: the status and body (`None` while nothing listens).
pub async fn get(addr: SocketAddr, path: &str) -> Option<(u16, String)> {
    let r = http::try_request(addr, "GET", path, &[], b"", Duration::from_secs(5))
        .await
        .ok()?;
    Some((r.status, r.body))
}

/// A process of the test's, killed when dropped.
pub struct Running(pub Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Runs `lps` with `args`: whether it succeeded, its stdout, its stderr.
pub fn lps(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lps"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A loopback TCP port nothing listens on (at the time of asking).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `lps GLOBAL up` of `scenario` without the console on a free loopback port, with `more`.
pub fn lps_up(global: &[&str], scenario: &str, more: &[&str]) -> (bool, String, String) {
    let listen = format!("tcp/127.0.0.1:{}", free_port());
    let up = [
        "up",
        "--scenario",
        scenario,
        "--web",
        "off",
        "--listen",
        &listen,
    ];
    lps(&[global, &up[..], more].concat())
}

/// `lps up` of `scenario` for `duration` sim seconds on a free loopback port, recorded to
/// `file` (with the frames when `frames`); panics with its stderr when it fails.
pub fn record_up(scenario: &str, file: &Path, duration: &str, frames: bool) {
    let mut args = vec!["--duration", duration, "--record", s(file)];
    if frames {
        args.push("--record-frames");
    }
    let (ok, _, err) = lps_up(&[], scenario, &args);
    assert!(ok, "{err}");
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Intrinsics of the tests' 768×576 camera with `distortion` (OpenCV's order `[k1, k2, p1, p2, k3]`).
pub fn intrinsics_768x576(distortion: [f64; 5]) -> Intrinsics {
    Intrinsics {
        fx: 740.0,
        fy: 740.0,
        cx: 383.5,
        cy: 287.5,
        distortion: Distortion::from_array(distortion),
    }
}

/// The tests' 768×576 camera named `name`, intrinsics only.
pub fn camera_768x576(name: &str, distortion: [f64; 5]) -> Camera {
    Camera::new(name, 768, 576, intrinsics_768x576(distortion))
}
