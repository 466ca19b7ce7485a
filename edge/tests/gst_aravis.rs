//! A GigE Vision camera as an edge's frame source: `aravissrc` (Aravis' GStreamer element,
//! Debian's `libaravis-0.8-0`) against Debian's fake GigE camera, `arv-fake-gv-camera-0.8`
//! (`aravis-tools`), on loopback. `.ci/run` installs both.
//!
//! The fake camera and its client run in a network namespace of their own holding only a
//! loopback link: on a host with other links Aravis discovers the camera through them and, as
//! root, reads its stream through a packet socket, which on loopback receives nothing (nor
//! does Aravis' own `arv-camera-test-0.8`). So the test makes the namespace (root, as the
//! hosts tests do), starts the camera in it, and runs its other half there, a test of this
//! binary that is otherwise ignored.
#![cfg(feature = "gstreamer")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use edge::source::gst::{GstCamera, GstEvent, GstSettings};
use schemas::clock::{Clock, HostClock};

/// The fake camera's frames: 512 × 512 GRAY8 at 25 Hz.
const SIZE: u32 = 512;
const FRAMES: usize = 20;

/// A network namespace with a loopback link, deleted when dropped, with the processes started
/// in it killed first.
struct Namespace {
    name: String,
    children: Vec<Child>,
}

impl Namespace {
    fn new() -> Namespace {
        let name = format!("lps-arv-{}", std::process::id());
        let ip = |args: &[&str]| {
            let out = Command::new("ip")
                .args(args)
                .output()
                .expect("iproute2's ip");
            assert!(
                out.status.success(),
                "ip {}: {} (the test needs root, as the hosts tests do)",
                args.join(" "),
                String::from_utf8_lossy(&out.stderr)
            );
        };
        ip(&["netns", "add", &name]);
        let ns = Namespace {
            name,
            children: Vec::new(),
        };
        ip(&["netns", "exec", &ns.name, "ip", "link", "set", "lo", "up"]);
        ns
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.name, program]);
        c
    }
}

impl Drop for Namespace {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        let _ = Command::new("ip")
            .args(["netns", "del", &self.name])
            .status();
    }
}

fn installed(path: &str, package: &str) {
    assert!(
        std::path::Path::new(path).exists(),
        "{path} is missing: apt-get install {package} (.ci/run does)"
    );
}

#[test]
fn a_gige_camera_through_aravissrc_delivers_stamped_frames() {
    installed("/usr/bin/arv-fake-gv-camera-0.8", "aravis-tools");
    installed(
        "/usr/lib/x86_64-linux-gnu/gstreamer-1.0/libgstaravis.0.8.so",
        "libaravis-0.8-0",
    );
    let mut ns = Namespace::new();
    let camera = ns
        .command("arv-fake-gv-camera-0.8")
        .args(["-i", "127.0.0.1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    ns.children.push(camera);
    std::thread::sleep(Duration::from_millis(500));
    let me = std::env::current_exe().unwrap();
    let out = ns
        .command(me.to_str().unwrap())
        .args([
            "--exact",
            "frames_of_the_fake_gige_camera",
            "--ignored",
            "--nocapture",
        ])
        .output()
        .unwrap();
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "inside the namespace: {said}");
    assert!(said.contains("1 passed"), "{said}");
    assert!(said.contains(&format!("{FRAMES} frames of")), "{said}");
}

/// The other half, run inside the namespace by the test above.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "run inside a network namespace by a_gige_camera_through_aravissrc_delivers_stamped_frames"]
async fn frames_of_the_fake_gige_camera() {
    let clock: Arc<dyn Clock> = Arc::new(HostClock);
    let start = clock.now_ns();
    let settings = GstSettings {
        width: SIZE,
        height: SIZE,
        stamp_latency_ns: 0,
    };
    let pipeline = format!("aravissrc num-buffers={FRAMES}");
    let mut cam = GstCamera::open(&pipeline, settings, clock.clone()).unwrap();
    let next = async |cam: &mut GstCamera| {
        tokio::time::timeout(Duration::from_secs(20), cam.next())
            .await
            .expect("no event from the GigE camera within 20 s")
            .expect("the GStreamer camera's thread ended")
    };
    let mut stamps = Vec::new();
    loop {
        match next(&mut cam).await {
            GstEvent::Online => {}
            GstEvent::Frame(f) => {
                assert_eq!((f.image.width(), f.image.height()), (SIZE, SIZE));
                stamps.push(f.stamp_ns);
            }
            GstEvent::Offline { reason, .. } => {
                assert!(reason.contains("end of stream"), "{reason}");
                break;
            }
        }
    }
    assert_eq!(stamps.len(), FRAMES, "{stamps:?}");
    // Stamped from the PTS on the host's clock, within the run, 25 Hz apart.
    let now = clock.now_ns();
    assert!(stamps.iter().all(|&t| t > start && t < now), "{stamps:?}");
    let gaps: Vec<f64> = stamps
        .windows(2)
        .map(|p| (p[1] as f64 - p[0] as f64) * 1e-6)
        .collect();
    let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
    assert!(
        (mean - 40.0).abs() < 5.0,
        "mean {mean} ms between frames: {gaps:?}"
    );
    println!("{FRAMES} frames of {SIZE}×{SIZE}, {mean:.1} ms apart");
}
