//! The edge agent on the wire: the one module of `edge` that knows Zenoh.
//!
//! Captures frames (the simulated camera on the common trigger, or a directory replayed at a
//! rate), detects with windows of interest driven by `lps/robots/*/prediction`, publishes each
//! frame's observation on `lps/cameras/{cam}/observations` stamped with its capture time,
//! answers `lps/cameras/{cam}/info` with the camera file, learns robots' beacon designs from
//! `lps/robots/*/beacon`, and holds the liveliness token `lps/alive/edge/{cam}`.

use std::collections::BTreeMap;
use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use schemas::beacon::{BeaconDesign, BeaconRegistry};
use schemas::camera::Camera;
use schemas::clock::Clock;
use schemas::codec::{JSON_ENCODING, POSTCARD_ENCODING};
use schemas::keys::{self, Role};
use schemas::messages::{BeaconAdvert, Prediction, SimTruth};
use schemas::net::{Intake, NetError, NetOptions};
use zenoh::bytes::Encoding;

use crate::agent::EdgeCore;
use crate::detect::{DetectConfig, FrameView};
use crate::source::{DirSource, SimFrameRenderer, TruthSample, truth_at};

/// Truth samples kept per robot (≥ 1 s at 200 Hz).
const TRUTH_HISTORY: usize = 400;
/// How long a simulated capture waits, at most, for a robot's truth to be fresh enough
/// ([`TRUTH_EXTRAPOLATE_NS`]).
const TRUTH_WAIT: Duration = Duration::from_millis(200);
/// A robot whose latest truth sample is at most this much older than the trigger (sim ns) is
/// rendered at once, its pose carried along its arc at the sample's wheel speeds to the trigger
/// instant, instead of waiting for the first sample after the trigger (which, at a 400 Hz
/// physics rate, arrives up to 2.5 ms later plus the robot agent's own delay: measured, that
/// wait was the largest part of the capture-to-observation latency: 3.7 ms at the median).
/// The cost is the speed change over the gap, measured on the demo's simulated robot at its
/// acceleration limit (0.5 m/s²) while turning and slipping (`tests/tests/truth_extrapolation.rs`):
/// at most 4.8 µm for one 2.5 ms physics step, the usual gap, and 24 µm and 2.3e-4 rad at
/// 7.5 ms, near this bound; the localization's own error is 0.15 mm. A sample older than this
/// is waited for as before.
pub const TRUTH_EXTRAPOLATE_NS: u64 = 8_000_000;
/// The trigger is approached with the runtime's timer (1 ms resolution: it woke the capture
/// 1 ms late on average) until this close, then with a precise thread sleep.
const PRECISE_WAKE: Duration = Duration::from_millis(2);
/// A robot whose truth stream is this far behind the trigger is gone (its agent stopped): it
/// is neither waited for nor rendered.
const TRUTH_STALE_NS: u64 = 500_000_000;
/// How long to wait for the robots' beacon adverts when asked.
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);

/// Where an edge's frames come from.
#[derive(Debug)]
pub enum SourceSpec {
    /// The simulated camera, capturing every `frame_period_ns` of the clock on the common
    /// trigger (frame k at k·period), rendered from the truth on `lps/sim/truth/*`.
    Sim {
        renderer: Box<dyn SimFrameRenderer>,
        frame_period_ns: u64,
        /// Wheel base used to extrapolate a robot's truth a few ms ahead when needed.
        wheel_base_m: f64,
    },
    /// The images of a directory, one every `1/rate_hz` seconds of the clock.
    Dir {
        dir: PathBuf,
        rate_hz: f64,
        looping: bool,
    },
}

/// How to run one edge agent.
#[derive(Debug)]
pub struct EdgeOptions {
    pub camera: Camera,
    pub registry: BeaconRegistry,
    pub detect: DetectConfig,
    pub full_scan_every: u64,
    pub source: SourceSpec,
    pub net: NetOptions,
    pub clock: Arc<dyn Clock>,
}

/// Errors that stop the edge agent.
#[derive(Debug, thiserror::Error)]
pub enum EdgeError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("camera {camera}: {reason}")]
    Setup { camera: String, reason: String },
    #[error(transparent)]
    Source(#[from] crate::source::SourceError),
}

fn z(e: impl std::fmt::Display) -> EdgeError {
    EdgeError::Zenoh(e.to_string())
}

#[derive(Debug, Default)]
struct Shared {
    predictions: Vec<Prediction>,
    designs: Vec<BeaconDesign>,
    truth: BTreeMap<String, Vec<TruthSample>>,
}

/// Run the edge agent until `shutdown` completes or a directory source runs out.
pub async fn run(opts: EdgeOptions, shutdown: impl Future<Output = ()>) -> Result<(), EdgeError> {
    keys::validate_id(&opts.camera.name).map_err(|e| EdgeError::Setup {
        camera: opts.camera.name.clone(),
        reason: e.to_string(),
    })?;
    if opts.camera.camera_from_world.is_none() {
        tracing::warn!(
            camera = opts.camera.name,
            "camera has no extrinsics: beacons are detected but robots are named only when the registry has a single design"
        );
    }
    let session = opts.net.open().await?;
    let result = serve(&session, opts, shutdown).await;
    let closed = session.close().await.map_err(z);
    result.and(closed)
}

async fn serve(
    session: &zenoh::Session,
    opts: EdgeOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<(), EdgeError> {
    let EdgeOptions {
        camera,
        registry,
        detect,
        full_scan_every,
        source,
        clock,
        ..
    } = opts;
    let cam_name = camera.name.clone();
    let intake = Arc::new(Intake::new());
    let shared = Arc::new(Mutex::new(Shared::default()));

    let _pred_sub = {
        let shared = shared.clone();
        schemas::net::subscribe(
            session,
            keys::all_predictions(),
            "predictions",
            &intake,
            move |_, p: Prediction| {
                if let Ok(mut sh) = shared.lock() {
                    sh.predictions.push(p);
                }
            },
        )
        .await?
    };
    let _beacon_sub = {
        let (shared, counters) = (shared.clone(), intake.clone());
        schemas::net::subscribe_json(
            session,
            keys::all_beacons(),
            "beacons",
            &intake,
            move |key, a: BeaconAdvert| match a.to_design() {
                Ok(d) => {
                    if let Ok(mut sh) = shared.lock() {
                        sh.designs.push(d);
                    }
                }
                Err(why) => counters.refuse("beacons", key, &why.to_string()),
            },
        )
        .await?
    };
    let _truth_sub = if matches!(source, SourceSpec::Sim { .. }) {
        let shared = shared.clone();
        Some(
            schemas::net::subscribe(
                session,
                keys::all_sim_truth(),
                "truth",
                &intake,
                move |_, t: SimTruth| {
                    if let Ok(mut sh) = shared.lock() {
                        let v = sh.truth.entry(t.robot.clone()).or_default();
                        if v.last().is_some_and(|l| l.stamp_ns >= t.stamp_ns) {
                            return;
                        }
                        v.push(TruthSample {
                            robot: t.robot,
                            stamp_ns: t.stamp_ns,
                            pose: t.pose,
                            v_left_mps: t.v_left_mps,
                            v_right_mps: t.v_right_mps,
                        });
                        if v.len() > TRUTH_HISTORY {
                            let excess = v.len() - TRUTH_HISTORY;
                            v.drain(..excess);
                        }
                    }
                },
            )
            .await?,
        )
    } else {
        None
    };
    let camera_json = camera.to_json_string();
    let _info_q = {
        let key = keys::camera_info(&cam_name);
        session
            .declare_queryable(keys::camera_info(&cam_name))
            .callback(move |q| {
                let _ = zenoh::Wait::wait(
                    q.reply(key.clone(), camera_json.clone().into_bytes())
                        .encoding(Encoding::from(JSON_ENCODING)),
                );
            })
            .await
            .map_err(z)?
    };
    let _token = session
        .liveliness()
        .declare_token(keys::alive(Role::Edge, &cam_name))
        .await
        .map_err(z)?;
    let publisher = session
        .declare_publisher(keys::observations(&cam_name))
        .encoding(Encoding::from(POSTCARD_ENCODING))
        .express(true)
        .await
        .map_err(z)?;

    // Robots already up answer their beacon queryable.
    if let Ok(replies) = session
        .get(keys::all_beacons())
        .timeout(QUERY_TIMEOUT)
        .await
    {
        let shared = shared.clone();
        tokio::spawn(async move {
            while let Ok(reply) = replies.recv_async().await {
                if let Ok(sample) = reply.result()
                    && let Ok(a) =
                        schemas::codec::decode_json::<BeaconAdvert>(&sample.payload().to_bytes())
                    && let Ok(d) = a.to_design()
                    && let Ok(mut sh) = shared.lock()
                {
                    sh.designs.push(d);
                }
            }
        });
    }

    let mut core = EdgeCore::new(camera, registry, detect).with_full_scan_every(full_scan_every);
    let (mut sim, mut dir, period_ns) = match source {
        SourceSpec::Sim {
            renderer,
            frame_period_ns,
            wheel_base_m,
        } => (Some((renderer, wheel_base_m)), None, frame_period_ns.max(1)),
        SourceSpec::Dir {
            dir,
            rate_hz,
            looping,
        } => {
            let mut d = DirSource::open(&dir, core.camera().width, core.camera().height)?;
            d.looping = looping;
            let period = if rate_hz.is_finite() && rate_hz > 0.0 {
                (1e9 / rate_hz) as u64
            } else {
                33_333_333
            };
            (None, Some(d), period.max(1))
        }
    };

    tokio::pin!(shutdown);
    // Frame k is captured at k·period on the clock (the common trigger).
    let mut k = clock.now_ns() / period_ns + 1;
    let mut seq: u64 = 0;
    loop {
        let stamp = k * period_ns;
        let now = clock.now_ns();
        if now < stamp {
            let left = clock.wall_duration(stamp - now);
            if left > PRECISE_WAKE {
                tokio::select! {
                    _ = &mut shutdown => break,
                    _ = tokio::time::sleep(left - PRECISE_WAKE) => {}
                }
            } else {
                tokio::task::block_in_place(|| std::thread::sleep(left));
            }
            continue;
        }
        k += 1;
        // Skip frames the host fell behind on rather than piling them up.
        let latest = clock.now_ns() / period_ns;
        if latest > k + 1 {
            tracing::debug!(camera = cam_name, "{} frames skipped", latest - k);
            k = latest;
        }

        // Take what the callbacks gathered.
        let (predictions, designs) = match shared.lock() {
            Ok(mut sh) => (
                std::mem::take(&mut sh.predictions),
                std::mem::take(&mut sh.designs),
            ),
            Err(_) => (vec![], vec![]),
        };
        for d in designs {
            let robot = d.robot.clone();
            if core.registry().get(&robot) != Some(&d)
                && let Err(why) = core.add_design(d)
            {
                tracing::warn!(camera = cam_name, robot, "beacon design not used: {why}");
            }
        }
        for p in predictions {
            core.on_prediction(p);
        }

        let image = if let Some((renderer, wheel_base)) = sim.as_mut() {
            let truth = wait_for_truth(&shared, stamp, *wheel_base, &mut shutdown).await;
            let Some(truth) = truth else { break };
            // Rendering and detection are CPU work: hand this worker's other tasks to the
            // runtime's other threads while they run.
            match tokio::task::block_in_place(|| renderer.render(stamp, &truth)) {
                Ok(img) => img,
                Err(e) => {
                    tracing::warn!(camera = cam_name, "frame at {stamp} not rendered: {e}");
                    continue;
                }
            }
        } else if let Some(d) = dir.as_mut() {
            match d.next_frame(stamp) {
                None => break,
                Some(Ok(f)) => f.image,
                Some(Err(e)) => {
                    tracing::warn!(camera = cam_name, "{e}");
                    continue;
                }
            }
        } else {
            break;
        };
        let Ok(frame) = FrameView::new(image.width(), image.height(), image.as_raw()) else {
            continue;
        };
        seq += 1;
        match tokio::task::block_in_place(|| core.process(&frame, seq, stamp)) {
            Ok(obs) => match schemas::encode(&obs) {
                Ok(bytes) => {
                    if let Err(e) = publisher.put(bytes).await {
                        tracing::warn!(camera = cam_name, "observation not sent: {e}");
                    }
                }
                Err(e) => tracing::warn!(camera = cam_name, "observation not encodable: {e}"),
            },
            Err(e) => tracing::warn!(camera = cam_name, "frame {seq}: {e}"),
        }
    }
    Ok(())
}

/// Every known robot's truth at `stamp_ns`, waiting (bounded) only while a robot's latest truth
/// is more than [`TRUTH_EXTRAPOLATE_NS`] older than it. `None` when shut down while waiting.
async fn wait_for_truth(
    shared: &Arc<Mutex<Shared>>,
    stamp_ns: u64,
    wheel_base_m: f64,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> Option<Vec<TruthSample>> {
    let deadline = tokio::time::Instant::now() + TRUTH_WAIT;
    loop {
        let ready = shared.lock().ok().is_some_and(|sh| {
            sh.truth.values().all(|v| {
                v.last().is_some_and(|l| {
                    l.stamp_ns + TRUTH_EXTRAPOLATE_NS >= stamp_ns
                        || l.stamp_ns + TRUTH_STALE_NS < stamp_ns
                })
            })
        });
        if ready || tokio::time::Instant::now() >= deadline {
            break;
        }
        tokio::select! {
            _ = shutdown.as_mut() => return None,
            _ = tokio::time::sleep(Duration::from_millis(1)) => {}
        }
    }
    let sh = shared.lock().ok()?;
    Some(
        sh.truth
            .values()
            .filter(|v| {
                v.last()
                    .is_some_and(|l| l.stamp_ns + TRUTH_STALE_NS >= stamp_ns)
            })
            .filter_map(|v| truth_at(v, stamp_ns, wheel_base_m))
            .collect(),
    )
}
