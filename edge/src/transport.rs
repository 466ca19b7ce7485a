//! The edge agent on the wire: the one module of `edge` that knows Zenoh.
//!
//! Captures frames (the simulated camera on the common trigger, a directory replayed at a
//! rate, a ROS 2 camera's `sensor_msgs/msg/Image` topic or a GStreamer pipeline as their frames
//! come), detects with
//! windows of interest driven by `lps/robots/*/prediction`, publishes each frame's observation
//! on `lps/cameras/{cam}/observations` stamped with its capture time, answers
//! `lps/cameras/{cam}/info` with the camera file, learns robots' beacon designs from
//! `lps/robots/*/beacon`, answers `lps/cameras/{cam}/source` with whether its source gives
//! frames (and why not: a GStreamer pipeline that stalled, ended or failed, retried with
//! back-off), and holds the liveliness token `lps/alive/edge/{cam}`.
//!
//! A ROS 2 camera's images are decoded in the subscription's callback and queued (at most
//! [`ROS2_QUEUE_DEPTH`]: when the edge falls behind the oldest is dropped for the newest, and
//! counted); the capture loop converts them ([`crate::source::gray_from_ros_image`]) and stamps
//! each with its header's stamp. A frame refused (encoding, size, layout, stamp) is counted
//! under [`ROS2_IMAGE_STREAM`] and logged at a limited rate; the edge runs on.

use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use image::GrayImage;
use schemas::beacon::BeaconDesign;
use schemas::keys::{self, Role};
use schemas::messages::{BeaconAdvert, CameraSource, Prediction, SimTruth};
use schemas::net::{self, Intake, NetError, Urgency};

use crate::agent::EdgeCore;
use crate::config::Config;
pub use crate::config::SourceSpec;
use crate::detect::FrameView;
use crate::sim::TruthBoard;

mod frames;
use frames::{Capture, Frames};

/// The trigger is approached with the runtime's timer (1 ms resolution: it woke the capture
/// 1 ms late on average) until this close, then with a precise thread sleep.
const PRECISE_WAKE: Duration = Duration::from_millis(2);
/// How long a simulated capture waits, at most, for the robots' truth to be fresh enough
/// ([`TruthBoard::ready_for`]).
const TRUTH_WAIT: Duration = Duration::from_millis(200);
/// How long to wait for the robots' beacon adverts when asked.
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);
/// ROS 2 images waiting for the capture loop, at most: only the newest is kept.
pub const ROS2_QUEUE_DEPTH: usize = 1;
/// The counters' stream of a ROS 2 camera's images (decoded, refused, dropped for newer ones).
pub const ROS2_IMAGE_STREAM: &str = "ros2_image";

/// Errors that stop the edge agent.
#[derive(Debug, thiserror::Error)]
pub enum EdgeError {
    #[error(transparent)]
    Net(#[from] NetError),
    #[error("camera {camera}: {reason}")]
    Setup { camera: String, reason: String },
    #[error(transparent)]
    Source(#[from] crate::source::SourceError),
    #[error(transparent)]
    Metrics(#[from] schemas::net::metrics::MetricsError),
}

/// What the callbacks gather between two captures.
#[derive(Debug, Default)]
struct Shared {
    predictions: Vec<Prediction>,
    designs: Vec<BeaconDesign>,
    truth: TruthBoard,
}

/// Run the edge agent until `shutdown` completes or a directory source runs out.
pub async fn run(config: Config, shutdown: impl Future<Output = ()>) -> Result<(), EdgeError> {
    run_many(vec![config], shutdown).await
}

/// Run the edge agents of several cameras (one camera host) on one session, the first one's
/// `net`, until `shutdown` completes or one of them ends (which stops the others).
pub async fn run_many(
    mut all: Vec<Config>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), EdgeError> {
    all.iter().try_for_each(check)?;
    let Some((net, metrics)) = all.first().map(|o| (o.net.clone(), o.metrics)) else {
        return Ok(());
    };
    let board = schemas::net::metrics::Board::shared(all.iter_mut().map(|c| &mut c.board));
    schemas::net::metrics::beside(metrics, &board, net::run_agents(&net, all, serve, shutdown))
        .await?
}

/// A valid camera id; a camera without extrinsics is said.
fn check(opts: &Config) -> Result<(), EdgeError> {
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
    Ok(())
}

async fn serve(
    session: zenoh::Session,
    opts: Config,
    shutdown: impl Future<Output = ()>,
) -> Result<(), EdgeError> {
    let Config {
        camera,
        registry,
        detect,
        full_scan_every,
        source,
        clock,
        time,
        board,
        ..
    } = opts;
    let session = &session;
    let cam_name = camera.name.clone();
    let intake = Arc::new(Intake::new());
    let shared = Arc::new(Mutex::new(Shared::default()));

    // Predictions make the detector's windows of interest; the projected camera has no
    // detector to give them to.
    let _pred_sub = if matches!(source, SourceSpec::Projected { .. }) {
        None
    } else {
        let shared = shared.clone();
        let sub = net::subscribe(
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
        .await?;
        Some(sub)
    };
    let _beacon_sub = {
        let (shared, counters) = (shared.clone(), intake.clone());
        net::subscribe_json(
            session,
            keys::all_beacons(),
            net::BEACONS_STREAM,
            &intake,
            move |key, a: BeaconAdvert| learn(&counters, &shared, key, &a),
        )
        .await?
    };
    let _truth_sub = if matches!(
        source,
        SourceSpec::Sim { .. } | SourceSpec::Projected { .. }
    ) {
        let shared = shared.clone();
        let sub = net::subscribe(
            session,
            keys::all_sim_truth(),
            "truth",
            &intake,
            move |_, t: SimTruth| {
                if let Ok(mut sh) = shared.lock() {
                    sh.truth.update(t);
                }
            },
        )
        .await?;
        Some(sub)
    } else {
        None
    };
    let info = camera.to_json_string().into_bytes();
    let _info_q = net::serve_json(session, keys::camera_info(&cam_name), info).await?;
    let _counters_q = net::serve_counters(
        session,
        keys::camera_counters(&cam_name),
        Role::Edge,
        &cam_name,
        intake.clone(),
    )
    .await?;
    let source_state = Arc::new(Mutex::new(CameraSource {
        camera: cam_name.clone(),
        source: source.name(),
        online: false,
        reason: Some("no frame yet".into()),
        retry_in_s: None,
    }));
    let _source_q = {
        let state = source_state.clone();
        net::serve_json_of(session, keys::camera_source(&cam_name), move || {
            state.lock().map(|s| s.clone()).unwrap_or_default()
        })
        .await?
    };
    let working: schemas::net::metrics::Working = {
        let state = source_state.clone();
        std::sync::Arc::new(move || match state.lock() {
            Ok(s) if s.online => Ok(()),
            Ok(s) => Err(format!(
                "the camera is offline: {}",
                s.reason.as_deref().unwrap_or("no reason given")
            )),
            Err(_) => Err("the camera's state is poisoned".into()),
        })
    };
    board.add(
        (Role::Edge, &cam_name),
        intake.clone(),
        time.clone(),
        Some(working),
    );
    let _token = net::token(session, Role::Edge, &cam_name).await?;
    let publisher =
        net::publisher(session, keys::observations(&cam_name), Urgency::Express).await?;
    let frames_out = FramesOut::declare(session, &cam_name).await?;
    spawn_advert_queries(session, &intake, &shared);
    let _clock_sync = time.claim_exchanges().then(|| {
        net::clock::spawn_clock_sync(
            session,
            Role::Edge,
            &cam_name,
            clock.clone(),
            time.clone(),
            intake.clone(),
        )
    });

    let mut core = EdgeCore::new(camera, registry, detect).with_full_scan_every(full_scan_every);
    let mut frames = Frames::open(source, core.camera(), session, &intake, &clock, &shared).await?;
    tokio::pin!(shutdown);
    let mut seq: u64 = 0;
    loop {
        let (stamp, image) = match frames
            .next(clock.as_ref(), &time, &shared, &intake, &mut shutdown)
            .await
        {
            Capture::Frame(stamp, image) => (stamp, image),
            Capture::Observed(obs) => {
                take_gathered(&shared, &mut core);
                if time.ready() {
                    seq += 1;
                    let obs = core.observed(obs, seq);
                    if let Err(e) = net::publish(&publisher, &obs).await {
                        tracing::warn!(camera = cam_name, "{e}");
                    }
                }
                continue;
            }
            Capture::Skip(why) => {
                tracing::warn!(camera = cam_name, "{why}");
                continue;
            }
            Capture::Offline { reason, retry_in } => {
                tracing::warn!(
                    camera = cam_name,
                    "camera offline: {reason}; trying again in {:.1} s",
                    retry_in.as_secs_f64()
                );
                if let Ok(mut s) = source_state.lock() {
                    s.online = false;
                    s.reason = Some(reason);
                    s.retry_in_s = Some(retry_in.as_secs_f64());
                }
                continue;
            }
            Capture::End => break,
        };
        if let Ok(mut s) = source_state.lock()
            && !s.online
        {
            s.online = true;
            s.reason = None;
            s.retry_in_s = None;
        }
        take_gathered(&shared, &mut core);
        if !time.ready() {
            // No fleet time yet (no fleet has answered): a stamp would be a guess.
            continue;
        }
        frames_out.send(&cam_name, stamp, &image).await;
        let Ok(frame) = FrameView::new(image.width(), image.height(), image.as_raw()) else {
            continue;
        };
        seq += 1;
        match tokio::task::block_in_place(|| core.process(&frame, seq, stamp)) {
            Ok(obs) => {
                if let Err(e) = net::publish(&publisher, &obs).await {
                    tracing::warn!(camera = cam_name, "{e}");
                }
            }
            Err(e) => tracing::warn!(camera = cam_name, "frame {seq}: {e}"),
        }
    }
    frames_out.close(&cam_name).await;
    Ok(())
}

/// The camera's frames on `lps/cameras/{id}/image`, sent only while someone subscribes (a
/// viewer, a recorder with `--record-frames`): Zenoh tells the publisher when subscribers match.
///
/// The listener is undeclared before its publisher ([`FramesOut::close`]; dropped first too, by
/// field order): a publisher undeclared first takes its listeners with it, and the listener's own
/// undeclaration then fails with an ERROR line.
struct FramesOut {
    listener: zenoh::matching::MatchingListener<()>,
    publisher: zenoh::pubsub::Publisher<'static>,
    watched: Arc<std::sync::atomic::AtomicBool>,
}

impl FramesOut {
    async fn declare(session: &zenoh::Session, camera: &str) -> Result<FramesOut, EdgeError> {
        let publisher = net::publisher(session, keys::image(camera), Urgency::Bulk).await?;
        let (watched, listener) = net::watched(&publisher).await?;
        Ok(FramesOut {
            listener,
            publisher,
            watched,
        })
    }

    /// Undeclare the listener, then the publisher.
    async fn close(self, camera: &str) {
        if let Err(e) = self.listener.undeclare().await {
            tracing::debug!(camera, "the frames' matching listener: {e}");
        }
        if let Err(e) = self.publisher.undeclare().await {
            tracing::debug!(camera, "the frames' publisher: {e}");
        }
    }

    async fn send(&self, camera: &str, stamp_ns: u64, image: &GrayImage) {
        if !self.watched.load(std::sync::atomic::Ordering::Relaxed) {
            return;
        }
        let frame = schemas::messages::CameraFrame {
            camera: camera.to_string(),
            stamp_ns,
            width: image.width(),
            height: image.height(),
            pixels: image.as_raw().clone(),
        };
        if let Err(e) = net::publish(&self.publisher, &frame).await {
            tracing::debug!(camera, "{e}");
        }
    }
}

/// The counters' stream of beacon adverts, by subscription and by query alike.
/// Learn a robot's design from an advert by the rule every role follows
/// ([`net::learn_advert`]); a refused advert is counted.
fn learn(intake: &Intake, shared: &Mutex<Shared>, key: &str, advert: &BeaconAdvert) {
    match net::learn_advert(key, advert) {
        Ok(design) => {
            if let Ok(mut sh) = shared.lock() {
                sh.designs.push(design);
            }
        }
        Err(why) => intake.refuse(net::BEACONS_STREAM, key, &why.to_string()),
    }
}

/// Ask the robots already up for their adverts; each reply is counted and learned as a
/// subscription's sample is.
fn spawn_advert_queries(
    session: &zenoh::Session,
    intake: &Arc<Intake>,
    shared: &Arc<Mutex<Shared>>,
) {
    let (session, intake, shared) = (session.clone(), intake.clone(), shared.clone());
    tokio::spawn(async move {
        let got = net::get_each(
            &session,
            keys::all_beacons(),
            QUERY_TIMEOUT,
            |key, bytes| {
                if let Some(a) = intake.decode_json::<BeaconAdvert>(net::BEACONS_STREAM, key, bytes)
                {
                    learn(&intake, &shared, key, &a);
                }
            },
        )
        .await;
        if let Err(e) = got {
            tracing::debug!("{e}");
        }
    });
}

/// Hand the designs and predictions the callbacks gathered to the core.
fn take_gathered(shared: &Mutex<Shared>, core: &mut EdgeCore) {
    let (predictions, designs) = match shared.lock() {
        Ok(mut sh) => (
            std::mem::take(&mut sh.predictions),
            std::mem::take(&mut sh.designs),
        ),
        Err(_) => (vec![], vec![]),
    };
    for d in designs {
        if core.registry().get(&d.robot) != Some(&d)
            && let Err(e) = core.add_design(d)
        {
            tracing::warn!(camera = core.camera().name, "{e}");
        }
    }
    for p in predictions {
        core.on_prediction(p);
    }
}
