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

use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use image::GrayImage;
use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;
use schemas::clock::Clock;
use schemas::keys::{self, Role};
use schemas::messages::{BeaconAdvert, CameraSource, Observation, Prediction, SimTruth};
use schemas::net::ros2::{RosNode, RosSubscription};
use schemas::net::{self, Intake, NetError, Urgency};
use schemas::ros2::msg::Image;
use schemas::ros2::rmw;
use schemas::scenario::CameraTiming;
use schemas::timesync::RoleTime;
use tokio::sync::Notify;

use crate::agent::EdgeCore;
use crate::config::Config;
pub use crate::config::SourceSpec;
use crate::detect::FrameView;
use crate::sim::TruthBoard;
use crate::sim::projected::ProjectedCamera;
use crate::source::{DirSource, SimFrameRenderer, gray_from_ros_image, ros_image_stamp_ns};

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
    all: Vec<Config>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), EdgeError> {
    all.iter().try_for_each(check)?;
    let Some(net) = all.first().map(|o| o.net.clone()) else {
        return Ok(());
    };
    net::run_agents(&net, all, serve, shutdown).await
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
    let mut frames = Frames::open(source, core.camera(), session, &intake, &clock).await?;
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

/// The source of an edge's frames, opened.
enum Frames {
    Sim {
        renderer: Box<dyn SimFrameRenderer>,
        trigger: Trigger,
        driver: SimDriver,
        wheel_base_m: f64,
    },
    Projected {
        camera: Box<ProjectedCamera>,
        trigger: Trigger,
        driver: SimDriver,
        wheel_base_m: f64,
    },
    Dir {
        source: DirSource,
        trigger: Trigger,
    },
    Ros2(Ros2Frames),
    #[cfg(feature = "gstreamer")]
    Gst(crate::source::gst::GstCamera),
}

/// What one capture gave.
enum Capture {
    /// A frame and its capture time, ns.
    Frame(u64, GrayImage),
    /// What the detector would have made of a frame (the projected camera).
    Observed(Observation),
    /// No frame this time: why (a render or file error).
    Skip(String),
    /// The source stopped giving frames: why, and when it is tried again (only a GStreamer
    /// camera says so today).
    #[cfg_attr(not(feature = "gstreamer"), allow(dead_code))]
    Offline { reason: String, retry_in: Duration },
    /// The source ran out, or shut down while waiting.
    End,
}

/// A camera's trigger: frame k is captured at phase + k·period on the clock (a shared trigger
/// has phase 0 and the scenario's period).
struct Trigger {
    period_ns: u64,
    phase_ns: u64,
    /// How long after its capture a frame is delivered (the driver's transfer), ns.
    delivery_ns: u64,
    k: u64,
}

impl Trigger {
    /// The trigger of `period_ns` from `phase_ns`, its first frame the first one after `now_ns`.
    fn new(period_ns: u64, phase_ns: u64, now_ns: u64) -> Trigger {
        let period_ns = period_ns.max(1);
        Trigger {
            period_ns,
            phase_ns,
            delivery_ns: 0,
            k: now_ns.saturating_sub(phase_ns) / period_ns + 1,
        }
    }

    /// A simulated camera's trigger: its frames delivered at the end of the transfer.
    fn of(timing: &CameraTiming, now_ns: u64) -> Trigger {
        Trigger {
            delivery_ns: (timing.stamp_latency_s * 1e9).round() as u64,
            ..Trigger::new(timing.period_ns(), timing.phase_ns(), now_ns)
        }
    }

    /// Wait for the next trigger and give its time; frames the host fell behind on are skipped
    /// rather than piled up. `None` when shut down while waiting.
    async fn wait(
        &mut self,
        clock: &dyn Clock,
        shutdown: &mut Pin<&mut impl Future<Output = ()>>,
    ) -> Option<u64> {
        loop {
            let stamp = self.phase_ns + self.k * self.period_ns;
            let now = clock.now_ns();
            let delivered = stamp + self.delivery_ns;
            if now < delivered {
                let left = clock.wall_duration(delivered - now);
                if left > PRECISE_WAKE {
                    tokio::select! {
                        _ = shutdown.as_mut() => return None,
                        _ = tokio::time::sleep(left - PRECISE_WAKE) => {}
                    }
                } else {
                    tokio::task::block_in_place(|| std::thread::sleep(left));
                }
                continue;
            }
            self.k += 1;
            let latest = clock.now_ns().saturating_sub(self.phase_ns) / self.period_ns;
            if latest > self.k + 1 {
                tracing::debug!("{} frames skipped", latest - self.k);
                self.k = latest;
            }
            return Some(stamp);
        }
    }
}

/// A simulated camera's driver: the frames it drops and the stamps it gives, as the scenario's
/// timing says, drawn from the frame's capture time and the camera's seed (a run is
/// reproducible); and the edge's correction of its stamps by the camera file's stamp latency.
struct SimDriver {
    timing: CameraTiming,
    seed: u64,
    /// What the camera file says the driver adds, ns.
    file_latency_ns: i64,
}

impl SimDriver {
    fn new(timing: CameraTiming, seed: u64, camera: &Camera) -> SimDriver {
        SimDriver {
            timing,
            seed,
            file_latency_ns: (camera.stamp_latency_s * 1e9).round() as i64,
        }
    }

    /// A uniform draw in [0, 1) for the frame captured at `t_ns` (SplitMix64).
    fn uniform(&self, t_ns: u64, stream: u64) -> f64 {
        let mut z = self
            .seed
            .wrapping_add(t_ns.wrapping_mul(0x9E37_79B9_7F4A_7C15))
            .wrapping_add(stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Whether the camera drops the frame captured at `t_ns`.
    fn drops(&self, t_ns: u64) -> bool {
        self.timing.drop_rate > 0.0 && self.uniform(t_ns, 1) < self.timing.drop_rate
    }

    /// The stamp the edge gives the frame captured at `t_ns`: the driver's (the capture plus
    /// its latency and a Gaussian jitter), less the latency its camera file states.
    fn stamp(&self, t_ns: u64) -> u64 {
        let t = &self.timing;
        let jitter = if t.stamp_jitter_s > 0.0 {
            // Box–Muller.
            let (u1, u2) = (self.uniform(t_ns, 2).max(1e-300), self.uniform(t_ns, 3));
            t.stamp_jitter_s * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        } else {
            0.0
        };
        let driver = t_ns as i64 + ((t.stamp_latency_s + jitter) * 1e9).round() as i64;
        (driver - self.file_latency_ns).max(0) as u64
    }
}

/// A ROS 2 camera's images, newest kept, as the subscription's callback queued them.
struct Ros2Frames {
    queue: Arc<ImageQueue>,
    width: u32,
    height: u32,
    _subscription: RosSubscription,
    _node: RosNode,
}

/// At most `depth` images with their keys; a push beyond drops the oldest.
#[derive(Debug)]
struct ImageQueue {
    images: Mutex<VecDeque<(String, Image)>>,
    ready: Notify,
    depth: usize,
}

impl ImageQueue {
    fn new(depth: usize) -> ImageQueue {
        ImageQueue {
            images: Mutex::new(VecDeque::with_capacity(depth.max(1))),
            ready: Notify::new(),
            depth: depth.max(1),
        }
    }

    /// Queue an image; the images dropped to make room for it.
    fn push(&self, key: &str, image: Image) -> usize {
        let mut dropped = 0;
        if let Ok(mut q) = self.images.lock() {
            while q.len() >= self.depth {
                q.pop_front();
                dropped += 1;
            }
            q.push_back((key.to_string(), image));
        }
        self.ready.notify_one();
        dropped
    }

    /// The oldest image queued, waiting for one.
    async fn pop(&self) -> (String, Image) {
        loop {
            if let Some(next) = self.images.lock().ok().and_then(|mut q| q.pop_front()) {
                return next;
            }
            self.ready.notified().await;
        }
    }
}

impl Frames {
    async fn open(
        spec: SourceSpec,
        camera: &Camera,
        session: &zenoh::Session,
        intake: &Arc<Intake>,
        clock: &Arc<dyn Clock>,
    ) -> Result<Frames, EdgeError> {
        let now_ns = clock.now_ns();
        Ok(match spec {
            SourceSpec::Sim {
                renderer,
                timing,
                seed,
                wheel_base_m,
            } => Frames::Sim {
                renderer,
                trigger: Trigger::of(&timing, now_ns),
                driver: SimDriver::new(timing, seed, camera),
                wheel_base_m,
            },
            SourceSpec::Projected {
                camera: projected,
                timing,
                seed,
                wheel_base_m,
            } => Frames::Projected {
                camera: projected,
                trigger: Trigger::of(&timing, now_ns),
                driver: SimDriver::new(timing, seed, camera),
                wheel_base_m,
            },
            SourceSpec::Dir {
                dir,
                rate_hz,
                looping,
            } => {
                let mut source = DirSource::open(&dir, camera.width, camera.height)?;
                source.looping = looping;
                let period_ns = if rate_hz.is_finite() && rate_hz > 0.0 {
                    (1e9 / rate_hz) as u64
                } else {
                    33_333_333
                };
                Frames::Dir {
                    source,
                    trigger: Trigger::new(period_ns, 0, now_ns),
                }
            }
            SourceSpec::Ros2 {
                topic,
                domain,
                mode,
            } => {
                let mut node = RosNode::new(
                    session,
                    domain,
                    &rmw::node_name("lps_edge", &camera.name),
                    mode,
                )
                .await?;
                let queue = Arc::new(ImageQueue::new(ROS2_QUEUE_DEPTH));
                let subscription = {
                    let (queue, counters) = (queue.clone(), intake.clone());
                    node.subscribe::<Image, _>(
                        &topic,
                        ROS2_IMAGE_STREAM,
                        intake,
                        move |key, image, _attachment| {
                            for _ in 0..queue.push(key, image) {
                                counters.refuse(
                                    ROS2_IMAGE_STREAM,
                                    key,
                                    "the edge fell behind: an older frame was dropped for this one",
                                );
                            }
                        },
                    )
                    .await?
                };
                Frames::Ros2(Ros2Frames {
                    queue,
                    width: camera.width,
                    height: camera.height,
                    _subscription: subscription,
                    _node: node,
                })
            }
            SourceSpec::Gst {
                pipeline,
                stamp_latency_s,
            } => open_gst(&pipeline, stamp_latency_s, camera, clock)?,
        })
    }

    /// The next frame, stamped in fleet time: the simulated camera and a directory on the
    /// trigger, a ROS 2 camera as its frames come (their header stamps on the host's clock).
    async fn next(
        &mut self,
        clock: &dyn Clock,
        time: &RoleTime,
        shared: &Mutex<Shared>,
        intake: &Intake,
        shutdown: &mut Pin<&mut impl Future<Output = ()>>,
    ) -> Capture {
        match self {
            Frames::Sim {
                renderer,
                trigger,
                driver,
                wheel_base_m,
            } => {
                let stamp_ns = loop {
                    let Some(t) = trigger.wait(clock, shutdown).await else {
                        return Capture::End;
                    };
                    if !driver.drops(t) {
                        break t;
                    }
                };
                let Some(truth) = wait_for_truth(shared, stamp_ns, *wheel_base_m, shutdown).await
                else {
                    return Capture::End;
                };
                // Rendering is CPU work: hand this worker's other tasks to the runtime's other
                // threads while it runs.
                match tokio::task::block_in_place(|| renderer.render(stamp_ns, &truth)) {
                    Ok(img) => Capture::Frame(time.stamp(driver.stamp(stamp_ns)), img),
                    Err(e) => Capture::Skip(format!("frame at {stamp_ns} not rendered: {e}")),
                }
            }
            Frames::Projected {
                camera,
                trigger,
                driver,
                wheel_base_m,
            } => {
                let stamp_ns = loop {
                    let Some(t) = trigger.wait(clock, shutdown).await else {
                        return Capture::End;
                    };
                    if !driver.drops(t) {
                        break t;
                    }
                };
                // The truth as it is now, each robot carried along its arc from its latest
                // sample: the projected camera does not wait for the next one.
                let truth = shared
                    .lock()
                    .map(|sh| sh.truth.truth_at(stamp_ns, *wheel_base_m))
                    .unwrap_or_default();
                Capture::Observed(camera.observe(0, time.stamp(driver.stamp(stamp_ns)), &truth))
            }
            Frames::Dir { source, trigger } => {
                let Some(stamp_ns) = trigger.wait(clock, shutdown).await else {
                    return Capture::End;
                };
                match source.next_frame(stamp_ns) {
                    None => Capture::End,
                    Some(Ok(f)) => Capture::Frame(time.stamp(stamp_ns), f.image),
                    Some(Err(e)) => Capture::Skip(e.to_string()),
                }
            }
            Frames::Ros2(ros) => loop {
                let (key, image) = tokio::select! {
                    _ = shutdown.as_mut() => return Capture::End,
                    next = ros.queue.pop() => next,
                };
                // A refused frame is counted and logged at a limited rate; wait for the next.
                let frame = ros_image_stamp_ns(&image).and_then(|stamp_ns| {
                    let gray = gray_from_ros_image(&image, ros.width, ros.height)?;
                    Ok((stamp_ns, gray))
                });
                match frame {
                    Ok((stamp_ns, gray)) => {
                        return Capture::Frame(time.fleet_of_host(stamp_ns), gray);
                    }
                    Err(e) => intake.refuse(ROS2_IMAGE_STREAM, &key, &e.to_string()),
                }
            },
            #[cfg(feature = "gstreamer")]
            Frames::Gst(gst) => loop {
                use crate::source::gst::GstEvent;
                let event = tokio::select! {
                    _ = shutdown.as_mut() => return Capture::End,
                    event = gst.next() => event,
                };
                match event {
                    // Stamped on the host's clock: to fleet time as the trigger's stamps go.
                    Some(GstEvent::Frame(f)) => {
                        return Capture::Frame(time.stamp(f.stamp_ns), f.image);
                    }
                    Some(GstEvent::Online) => tracing::info!("GStreamer camera gives frames"),
                    Some(GstEvent::Offline { reason, retry_in }) => {
                        return Capture::Offline { reason, retry_in };
                    }
                    None => return Capture::End,
                }
            },
        }
    }
}

/// A GStreamer camera's pipeline started (its string refused with GStreamer's message).
#[cfg(feature = "gstreamer")]
fn open_gst(
    pipeline: &str,
    stamp_latency_s: f64,
    camera: &Camera,
    clock: &Arc<dyn Clock>,
) -> Result<Frames, EdgeError> {
    let latency_s = if stamp_latency_s.is_finite() {
        stamp_latency_s.max(0.0)
    } else {
        0.0
    };
    let settings = crate::source::gst::GstSettings {
        width: camera.width,
        height: camera.height,
        stamp_latency_ns: (latency_s * 1e9) as u64,
    };
    let gst = crate::source::gst::GstCamera::open(pipeline, settings, clock.clone())?;
    Ok(Frames::Gst(gst))
}

/// A GStreamer source in a build without GStreamer: refused, saying how to get it.
#[cfg(not(feature = "gstreamer"))]
fn open_gst(
    pipeline: &str,
    _stamp_latency_s: f64,
    _camera: &Camera,
    _clock: &Arc<dyn Clock>,
) -> Result<Frames, EdgeError> {
    Err(crate::source::SourceError::NoGstreamer(format!("gst:{pipeline}")).into())
}

/// Every known robot's truth at `stamp_ns`, waiting (bounded by [`TRUTH_WAIT`]) only while the
/// board is not [`TruthBoard::ready_for`] it. `None` when shut down while waiting.
async fn wait_for_truth(
    shared: &Mutex<Shared>,
    stamp_ns: u64,
    wheel_base_m: f64,
    shutdown: &mut Pin<&mut impl Future<Output = ()>>,
) -> Option<Vec<SimTruth>> {
    let deadline = tokio::time::Instant::now() + TRUTH_WAIT;
    loop {
        let ready = shared
            .lock()
            .ok()
            .is_some_and(|sh| sh.truth.ready_for(stamp_ns));
        if ready || tokio::time::Instant::now() >= deadline {
            break;
        }
        tokio::select! {
            _ = shutdown.as_mut() => return None,
            _ = tokio::time::sleep(Duration::from_millis(1)) => {}
        }
    }
    let sh = shared.lock().ok()?;
    Some(sh.truth.truth_at(stamp_ns, wheel_base_m))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn driver(latency_s: f64, jitter_s: f64, drop_rate: f64, file_latency_s: f64) -> SimDriver {
        let timing = CameraTiming {
            trigger: schemas::scenario::Trigger::Free,
            frame_rate_hz: 30.0,
            phase_s: 0.011,
            stamp_latency_s: latency_s,
            stamp_jitter_s: jitter_s,
            drop_rate,
        };
        let mut camera = Camera::new(
            "c1",
            640,
            480,
            schemas::camera::Intrinsics {
                fx: 600.0,
                fy: 600.0,
                cx: 320.0,
                cy: 240.0,
                distortion: Default::default(),
            },
        );
        camera.stamp_latency_s = file_latency_s;
        SimDriver::new(timing, 42, &camera)
    }

    #[test]
    fn a_free_trigger_captures_from_its_phase_and_delivers_after_the_transfer() {
        let timing = driver(0.004, 0.0, 0.0, 0.0).timing;
        let t = Trigger::of(&timing, 100_000_000);
        // Frames at 11 ms + k·33.3 ms: the first after 100 ms is k = 3.
        assert_eq!(t.phase_ns + t.k * t.period_ns, 11_000_000 + 3 * 33_333_333);
        assert_eq!(t.delivery_ns, 4_000_000);
    }

    #[test]
    fn the_edge_takes_the_camera_files_latency_off_the_drivers_stamps() {
        let t = 5_000_000_000;
        assert_eq!(driver(0.004, 0.0, 0.0, 0.004).stamp(t), t);
        assert_eq!(driver(0.004, 0.0, 0.0, 0.0).stamp(t), t + 4_000_000);
        // Jitter: zero-mean, of the stated deviation, the same for the same frame.
        let d = driver(0.004, 0.0005, 0.0, 0.004);
        let errs: Vec<f64> = (0..4000u64)
            .map(|k| d.stamp(t + k * 33_333_333) as f64 - (t + k * 33_333_333) as f64)
            .collect();
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        let sd = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / errs.len() as f64).sqrt();
        assert!(mean.abs() < 30_000.0, "mean {mean} ns");
        assert!((sd / 500_000.0 - 1.0).abs() < 0.05, "sd {sd} ns");
        assert_eq!(d.stamp(t), d.stamp(t));
    }

    #[test]
    fn the_driver_drops_its_share_of_frames() {
        let d = driver(0.0, 0.0, 0.05, 0.0);
        let dropped = (0..20_000u64).filter(|k| d.drops(k * 33_333_333)).count();
        assert!(
            (dropped as f64 / 20_000.0 - 0.05).abs() < 0.006,
            "{dropped}"
        );
        assert!(!(0..1000u64).any(|k| driver(0.0, 0.0, 0.0, 0.0).drops(k * 33_333_333)));
    }

    fn image(sec: i32) -> Image {
        let mut img = Image::default();
        img.header.stamp.sec = sec;
        img
    }

    #[tokio::test]
    async fn the_image_queue_keeps_the_newest_and_counts_the_rest() {
        let q = ImageQueue::new(1);
        assert_eq!(q.push("k", image(1)), 0);
        assert_eq!(q.push("k", image(2)), 1);
        assert_eq!(q.push("k", image(3)), 1);
        assert_eq!(q.pop().await.1.header.stamp.sec, 3);
        // Waits for the next one.
        let q = Arc::new(q);
        let waiter = tokio::spawn({
            let q = q.clone();
            async move { q.pop().await.1.header.stamp.sec }
        });
        tokio::task::yield_now().await;
        q.push("k", image(4));
        assert_eq!(waiter.await.unwrap(), 4);
        assert_eq!(rmw::node_name("lps_edge", "cam-1.a"), "lps_edge_cam_1_a");
    }
}
