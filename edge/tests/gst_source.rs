//! A GStreamer pipeline as an edge's frame source (`edge::Config::gstreamer`, feature
//! `gstreamer`), through real GStreamer pipelines: rendered frames read by `multifilesrc` give
//! the beacons the directory source gives; a test pattern gives frames and no beacon; a pipeline
//! that ends, or changes size, is offline with its reason and back once retried; a pipeline that
//! does not parse is refused at start with GStreamer's message.
#![cfg(feature = "gstreamer")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use edge::agent::EdgeCore;
use edge::config::{detect_config, scenario_camera};
use edge::detect::{DetectConfig, FrameView};
use edge::sim::SimWorld;
use edge::source::gst::{GstCamera, GstEvent, GstSettings, RETRY_FIRST};
use image::GrayImage;
use schemas::beacon::BeaconRegistry;
use schemas::camera::Camera;
use schemas::clock::{Clock, HostClock};
use schemas::keys;
use schemas::messages::Observation;
use schemas::net::{FleetClient, NetOptions};
use schemas::scenario::Scenario;
use schemas::timesync::RoleTime;

const W: u32 = 64;
const H: u32 = 48;
const CAMERA: &str = r#"{ "camera_name": "g1", "image_width": 64, "image_height": 48,
  "camera_matrix": {"rows": 3, "cols": 3, "data": [60, 0, 31.5, 0, 60, 23.5, 0, 0, 1]} }"#;

fn small_camera() -> Camera {
    Camera::from_json_str(Path::new("g1.json"), CAMERA).unwrap()
}

fn settings(width: u32, height: u32) -> GstSettings {
    GstSettings {
        width,
        height,
        stamp_latency_ns: 0,
    }
}

/// A fresh directory under the system's temporary one.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lps-gst-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Each image as `frame-%05d.png` in `dir`.
fn write_frames(dir: &Path, frames: &[GrayImage]) {
    for (i, f) in frames.iter().enumerate() {
        f.save(dir.join(format!("frame-{i:05}.png"))).unwrap();
    }
}

/// The PNG files of `dir` as a GStreamer source, once through (no loop).
fn png_pipeline(dir: &Path) -> String {
    format!(
        "multifilesrc location={}/frame-%05d.png index=0 caps=image/png,framerate=30/1 ! pngdec ! videoconvert",
        dir.display()
    )
}

fn free_endpoint() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    drop(l);
    format!("tcp/127.0.0.1:{port}")
}

/// The next event, failing the test after `within`.
async fn next_event(cam: &mut GstCamera, within: Duration) -> GstEvent {
    tokio::time::timeout(within, cam.next())
        .await
        .expect("no event from the GStreamer camera in time")
        .expect("the GStreamer camera's thread ended")
}

/// Frames until the next state change: how many, and the change.
async fn frames_then_change(cam: &mut GstCamera, within: Duration) -> (Vec<u64>, GstEvent) {
    let mut stamps = Vec::new();
    loop {
        match next_event(cam, within).await {
            GstEvent::Frame(f) => stamps.push(f.stamp_ns),
            other => return (stamps, other),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_test_pattern_gives_its_frames_and_no_beacon() {
    let pipeline = format!("videotestsrc num-buffers=30 ! video/x-raw,width={W},height={H}");
    let clock: Arc<dyn Clock> = Arc::new(HostClock);
    let start = clock.now_ns();
    let mut cam = GstCamera::open(&pipeline, settings(W, H), clock.clone()).unwrap();
    assert!(matches!(
        next_event(&mut cam, Duration::from_secs(10)).await,
        GstEvent::Online
    ));
    let mut core = EdgeCore::new(
        small_camera(),
        BeaconRegistry::default(),
        DetectConfig::default(),
    )
    .with_full_scan_every(1);
    let mut stamps = Vec::new();
    let change = loop {
        match next_event(&mut cam, Duration::from_secs(10)).await {
            GstEvent::Frame(f) => {
                assert_eq!((f.image.width(), f.image.height()), (W, H));
                let view = FrameView::new(W, H, f.image.as_raw()).unwrap();
                let obs = core
                    .process(&view, stamps.len() as u64, f.stamp_ns)
                    .unwrap();
                assert!(obs.beacons.is_empty(), "{:?}", obs.beacons);
                stamps.push(f.stamp_ns);
            }
            other => break other,
        }
    };
    // All 30, then the end of the stream (and nothing went wrong before it).
    assert_eq!(stamps.len(), 30, "{stamps:?}");
    match change {
        GstEvent::Offline { reason, retry_in } => {
            assert!(reason.contains("end of stream"), "{reason}");
            assert_eq!(retry_in, RETRY_FIRST);
        }
        other => panic!("not offline at the end: {other:?}"),
    }
    // Stamped from the PTS, 30 Hz apart, on the host's clock (within the run).
    let now = clock.now_ns();
    assert!(stamps.iter().all(|&t| t > start && t < now), "{stamps:?}");
    for pair in stamps.windows(2) {
        let gap_ms = (pair[1] as f64 - pair[0] as f64) * 1e-6;
        assert!((gap_ms - 33.33).abs() < 5.0, "{gap_ms} ms between frames");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pipeline_that_ends_is_offline_with_its_reason_and_back_when_retried() {
    let dir = temp_dir("ends");
    write_frames(
        &dir,
        &vec![GrayImage::from_pixel(W, H, image::Luma([40])); 5],
    );
    let mut cam =
        GstCamera::open(&png_pipeline(&dir), settings(W, H), Arc::new(HostClock)).unwrap();
    let within = Duration::from_secs(10);
    assert!(matches!(
        next_event(&mut cam, within).await,
        GstEvent::Online
    ));
    let (first, change) = frames_then_change(&mut cam, within).await;
    assert_eq!(first.len(), 5);
    let GstEvent::Offline { reason, retry_in } = change else {
        panic!("{change:?}");
    };
    assert!(reason.contains("end of stream"), "{reason}");
    // Retried after the back-off (its first step: the run gave frames), and back.
    let offline_at = Instant::now();
    assert_eq!(retry_in, RETRY_FIRST);
    assert!(matches!(
        next_event(&mut cam, within).await,
        GstEvent::Online
    ));
    let waited = offline_at.elapsed();
    assert!(
        waited >= RETRY_FIRST - Duration::from_millis(50),
        "{waited:?}"
    );
    let (again, _) = frames_then_change(&mut cam, within).await;
    assert_eq!(again.len(), 5);
    assert!(again[0] > first[4], "{again:?} after {first:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pipeline_that_changes_size_mid_stream_or_differs_from_the_camera_is_offline() {
    let dir = temp_dir("resized");
    let mut frames = vec![GrayImage::from_pixel(W, H, image::Luma([40])); 3];
    frames.extend(vec![
        GrayImage::from_pixel(W / 2, H / 2, image::Luma([40]));
        3
    ]);
    write_frames(&dir, &frames);
    let within = Duration::from_secs(10);
    let mut cam =
        GstCamera::open(&png_pipeline(&dir), settings(W, H), Arc::new(HostClock)).unwrap();
    assert!(matches!(
        next_event(&mut cam, within).await,
        GstEvent::Online
    ));
    let (got, change) = frames_then_change(&mut cam, within).await;
    assert_eq!(got.len(), 3);
    let GstEvent::Offline { reason, .. } = change else {
        panic!("{change:?}");
    };
    assert_eq!(
        reason,
        "pipeline changed from GRAY8 64×48 px to GRAY8 32×24 px mid-stream"
    );
    drop(cam);

    // A camera file of another size: offline from the first frame, and the back-off grows.
    let mut cam = GstCamera::open(
        &png_pipeline(&dir),
        settings(2 * W, 2 * H),
        Arc::new(HostClock),
    )
    .unwrap();
    let GstEvent::Offline { reason, retry_in } = next_event(&mut cam, within).await else {
        panic!("not offline");
    };
    assert_eq!(
        reason,
        "pipeline gives 64×48 px frames but the camera file says 128×96 px"
    );
    assert_eq!(retry_in, RETRY_FIRST);
    let GstEvent::Offline { retry_in, .. } = next_event(&mut cam, within).await else {
        panic!("not offline");
    };
    assert_eq!(retry_in, 2 * RETRY_FIRST);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pipeline_that_gives_no_frame_is_offline_as_stalled() {
    // The valve lets nothing through: the pipeline runs but no frame comes.
    let mut cam = GstCamera::open(
        &format!("videotestsrc ! video/x-raw,width={W},height={H} ! valve drop=true"),
        settings(W, H),
        Arc::new(HostClock),
    )
    .unwrap();
    let started = Instant::now();
    let GstEvent::Offline { reason, .. } = next_event(&mut cam, Duration::from_secs(15)).await
    else {
        panic!("not offline");
    };
    assert_eq!(reason, "pipeline stalled: no first frame for 5.0 s");
    assert!(started.elapsed() >= edge::source::gst::FIRST_FRAME_TIMEOUT);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pipeline_that_fails_to_start_is_offline_with_gstreamers_reason() {
    let mut cam = GstCamera::open(
        "filesrc location=/no/such/file.png ! pngdec",
        settings(W, H),
        Arc::new(HostClock),
    )
    .unwrap();
    let GstEvent::Offline { reason, .. } = next_event(&mut cam, Duration::from_secs(10)).await
    else {
        panic!("not offline");
    };
    assert!(reason.starts_with("pipeline failed to start:"), "{reason}");
    assert!(reason.contains("/no/such/file.png"), "{reason}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_malformed_pipeline_is_refused_at_start_with_gstreamers_message() {
    let e = GstCamera::open(
        "videotestsrc ! nosuchelement",
        settings(W, H),
        Arc::new(HostClock),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no element \"nosuchelement\""), "{e}");
    // The edge refuses to start, saying so.
    let config = edge::Config::gstreamer(
        small_camera(),
        "videotestsrc ! ! fakesink".into(),
        NetOptions::peer_of(free_endpoint()),
        Arc::new(HostClock),
        Arc::new(RoleTime::shared()),
    );
    let e = edge::run(config, std::future::pending())
        .await
        .unwrap_err()
        .to_string();
    assert!(e.contains("GStreamer pipeline"), "{e}");
    assert!(e.contains("refused"), "{e}");
}

/// The observations of camera `cam` on `hub`, as they come.
async fn observations_of(
    hub: &zenoh::Session,
    cam: &str,
) -> (Arc<Mutex<Vec<Observation>>>, zenoh::pubsub::Subscriber<()>) {
    let observations = Arc::new(Mutex::new(Vec::<Observation>::new()));
    let sub = {
        let observations = observations.clone();
        let intake = Arc::new(schemas::net::Intake::new());
        schemas::net::subscribe::<Observation, _>(
            hub,
            &keys::observations(cam),
            "test",
            &intake,
            move |_, o| observations.lock().unwrap().push(o),
        )
        .await
        .unwrap()
    };
    (observations, sub)
}

fn paper_test2() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/scenarios/paper-test2.toml");
    Scenario::load(&path).unwrap()
}

/// An edge of the scenario's camera `C1` on `source`, its registry and detector the scenario's.
fn c1_edge(sc: &Scenario, ep: &str, source: edge::SourceSpec) -> edge::Config {
    let camera = scenario_camera(sc, "C1").unwrap();
    let mut config = edge::Config::new(
        camera,
        source,
        NetOptions::peer_of(ep),
        Arc::new(HostClock),
        Arc::new(RoleTime::shared()),
    );
    config.registry = sc.beacon_registry();
    config.detect = detect_config(sc);
    config.full_scan_every = 1;
    config
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rendered_frames_through_gstreamer_give_the_beacons_the_directory_source_gives() {
    let sc = paper_test2();
    let world = SimWorld::new(&sc).unwrap();
    let index = world.camera_index("C1").unwrap();
    let frame = world.render(index, 0, &world.start_views()).unwrap();
    let dir = temp_dir("rendered");
    write_frames(&dir, &vec![frame; 20]);
    let ep = free_endpoint();
    let hub = NetOptions::hub(&ep).open().await.unwrap();
    let (observations, _sub) = observations_of(&hub, "C1").await;

    // Through the directory source, to its end.
    let source = edge::SourceSpec::Dir {
        dir: dir.clone(),
        rate_hz: 30.0,
        looping: false,
    };
    tokio::time::timeout(
        Duration::from_secs(30),
        edge::run(c1_edge(&sc, &ep, source), std::future::pending()),
    )
    .await
    .expect("the directory source did not end")
    .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let by_dir = std::mem::take(&mut *observations.lock().unwrap());
    let want = by_dir.first().expect("no observation from the directory");
    assert!(
        want.beacons
            .iter()
            .any(|b| b.robot.as_deref() == Some("r1")),
        "{:?}",
        want.beacons
    );

    // Through GStreamer.
    let source = edge::SourceSpec::Gst {
        pipeline: png_pipeline(&dir),
        stamp_latency_s: 0.0,
    };
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let run = tokio::spawn(edge::run(c1_edge(&sc, &ep, source), async {
        let _ = stopped.await;
    }));
    let client = FleetClient::new(hub.clone()).with_timeout(Duration::from_millis(500));
    let deadline = Instant::now() + Duration::from_secs(30);
    while observations.lock().unwrap().len() < 3 {
        assert!(
            Instant::now() < deadline,
            "no observation through GStreamer"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let by_gst = observations.lock().unwrap().clone();
    // The same frames: the same beacons, to the last bit of their centroids.
    let elements =
        |o: &Observation| -> Vec<_> { o.beacons.iter().flat_map(|b| b.elements).collect() };
    for got in &by_gst[..3] {
        assert_eq!(got.beacons.len(), want.beacons.len(), "{:?}", got.beacons);
        for (g, w) in got.beacons.iter().zip(&want.beacons) {
            assert_eq!(g.robot, w.robot);
        }
        for (g, w) in elements(got).iter().zip(&elements(want)) {
            assert!(
                (g.u_px - w.u_px).abs() < 1e-9 && (g.v_px - w.v_px).abs() < 1e-9,
                "({}, {}) against ({}, {})",
                g.u_px,
                g.v_px,
                w.u_px,
                w.v_px
            );
        }
    }

    // The edge says its source is online; at the end of the files, offline with the reason,
    // and online again once retried.
    let source_state = || async {
        let all = client.camera_sources().await.unwrap();
        all.into_iter().find(|s| s.camera == "C1")
    };
    let mut seen_offline = None;
    let mut online_after = false;
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline && !online_after {
        if let Some(s) = source_state().await {
            assert!(s.source.starts_with("gst:multifilesrc"), "{}", s.source);
            match (&seen_offline, s.online) {
                (None, false) if s.reason.as_deref() != Some("no frame yet") => {
                    seen_offline = Some(s)
                }
                (Some(_), true) => online_after = true,
                _ => {}
            }
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let offline = seen_offline.expect("never offline at the end of the files");
    assert_eq!(
        offline.reason.as_deref(),
        Some("pipeline reached end of stream")
    );
    assert_eq!(offline.retry_in_s, Some(RETRY_FIRST.as_secs_f64()));
    assert!(online_after, "not online again after the retry");
    let _ = stop.send(());
    run.await.unwrap().unwrap();
}
