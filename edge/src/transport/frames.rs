//! An edge's frame sources, opened: the simulated camera (on its own thread, as a camera beside
//! its host), the projected camera, an image directory, a ROS 2 topic, a GStreamer pipeline;
//! each camera's trigger and a simulated driver's stamps and drops.

use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use image::GrayImage;
use schemas::camera::Camera;
use schemas::clock::Clock;
use schemas::messages::{Observation, SimTruth};
use schemas::net::Intake;
use schemas::net::ros2::{RosNode, RosSubscription};
use schemas::ros2::msg::Image;
use schemas::ros2::rmw;
use schemas::scenario::CameraTiming;
use schemas::timesync::RoleTime;
use tokio::sync::Notify;

use super::{EdgeError, PRECISE_WAKE, ROS2_IMAGE_STREAM, ROS2_QUEUE_DEPTH, Shared, TRUTH_WAIT};
use crate::config::SourceSpec;
use crate::sim::projected::ProjectedCamera;
use crate::source::{DirSource, SimFrameRenderer, gray_from_ros_image, ros_image_stamp_ns};

/// The source of an edge's frames, opened.
pub(super) enum Frames {
    Sim(SimCamera),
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
pub(super) enum Capture {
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
pub(super) struct Trigger {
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
            let now = clock.now_ns();
            if let Err(wait_ns) = self.due(now) {
                let left = clock.wall_duration(wait_ns);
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
            return Some(self.take(now));
        }
    }

    /// The same on a camera's own thread: `None` once `stop` is set.
    fn wait_blocking(&mut self, clock: &dyn Clock, stop: &AtomicBool) -> Option<u64> {
        wait_until_blocking(clock, self.capture_ns() + self.delivery_ns, stop)
            .then(|| self.take(clock.now_ns()))
    }

    /// The next frame's capture time (the middle of its exposure), ns.
    fn capture_ns(&self) -> u64 {
        self.phase_ns + self.k * self.period_ns
    }

    /// `Ok` when the next frame is delivered by `now_ns`, or how long until it is, ns.
    fn due(&self, now_ns: u64) -> Result<(), u64> {
        let delivered = self.capture_ns() + self.delivery_ns;
        if now_ns < delivered {
            Err(delivered - now_ns)
        } else {
            Ok(())
        }
    }

    /// The next frame's capture time; the trigger moves on, past the frames the host fell
    /// behind on (skipped rather than piled up).
    fn take(&mut self, now_ns: u64) -> u64 {
        let stamp = self.capture_ns();
        self.k += 1;
        let latest = now_ns.saturating_sub(self.phase_ns) / self.period_ns;
        if latest > self.k + 1 {
            tracing::debug!("{} frames skipped", latest - self.k);
            self.k = latest;
        }
        stamp
    }
}

/// A simulated camera on a thread of its own, as a camera works beside its host: at its
/// trigger it renders the robots at their truth, waits for the end of the frame's transfer and
/// leaves the frame, stamped by its driver, in the driver's one buffer. The edge takes the newest; a frame
/// it did not take before the next one came is dropped (and said, at debug level). So the
/// cameras of one process render in parallel with each other and with the detection.
pub(super) struct SimCamera {
    /// The driver's one buffer: a frame's stamp, and the frame or why it was not rendered.
    slot: Arc<FrameQueue<SimFrame>>,
    stop: Arc<AtomicBool>,
}

type SimFrame = (u64, Result<GrayImage, String>);

impl SimCamera {
    fn start(
        name: &str,
        mut renderer: Box<dyn SimFrameRenderer>,
        mut trigger: Trigger,
        driver: SimDriver,
        wheel_base_m: f64,
        clock: Arc<dyn Clock>,
        shared: Arc<Mutex<Shared>>,
    ) -> Result<SimCamera, EdgeError> {
        let slot = Arc::new(FrameQueue::new(1));
        let stop = Arc::new(AtomicBool::new(false));
        let (thread_slot, thread_stop, camera) = (slot.clone(), stop.clone(), name.to_string());
        std::thread::Builder::new()
            .name(format!("camera {name}"))
            .spawn(move || {
                // The camera works on a frame from its capture on, and delivers it at the end
                // of its transfer: the render is the camera's readout, inside the transfer when
                // it is the quicker.
                let delivery_ns = std::mem::take(&mut trigger.delivery_ns);
                while let Some(t) = trigger.wait_blocking(clock.as_ref(), &thread_stop) {
                    if driver.drops(t) {
                        continue;
                    }
                    let Some(truth) = truth_blocking(&shared, t, wheel_base_m, &thread_stop) else {
                        break;
                    };
                    let frame = renderer
                        .render(t, &truth)
                        .map_err(|e| format!("frame at {t} not rendered: {e}"));
                    if !wait_until_blocking(clock.as_ref(), t + delivery_ns, &thread_stop) {
                        break;
                    }
                    let stamp = driver.stamp(t);
                    if thread_slot.push((stamp, frame)) > 0 {
                        tracing::debug!(
                            camera,
                            "the edge fell behind: a frame dropped for the one stamped {stamp}"
                        );
                    }
                }
            })
            .map_err(|e| EdgeError::Setup {
                camera: name.to_string(),
                reason: format!("the simulated camera's thread: {e}"),
            })?;
        Ok(SimCamera { slot, stop })
    }

    /// The newest frame: its driver's stamp, or why it was not rendered. `None` when shut down
    /// while waiting.
    async fn next(&self, shutdown: &mut Pin<&mut impl Future<Output = ()>>) -> Option<SimFrame> {
        tokio::select! {
            _ = shutdown.as_mut() => None,
            frame = self.slot.pop() => Some(frame),
        }
    }
}

impl Drop for SimCamera {
    /// The camera's thread ends at its next wait.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// A simulated camera's driver: the frames it drops and the stamps it gives, as the scenario's
/// timing says, drawn from the frame's capture time and the camera's seed (a run is
/// reproducible); and the edge's correction of its stamps by the camera file's stamp latency.
pub(super) struct SimDriver {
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
        let z = self
            .seed
            .wrapping_add(t_ns.wrapping_mul(0x9E37_79B9_7F4A_7C15))
            .wrapping_add(stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
        schemas::mix::unit_interval(schemas::mix::split_mix64(z))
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
pub(super) struct Ros2Frames {
    queue: Arc<FrameQueue<(String, Image)>>,
    width: u32,
    height: u32,
    _subscription: RosSubscription,
    _node: RosNode,
}

/// At most `depth` frames, handed from a camera's side to the edge's; a push beyond drops
/// the oldest (a driver's buffers): a ROS 2 topic's images with their keys, a simulated
/// camera's frames with their stamps.
#[derive(Debug)]
struct FrameQueue<T> {
    frames: Mutex<VecDeque<T>>,
    ready: Notify,
    depth: usize,
}

impl<T> FrameQueue<T> {
    fn new(depth: usize) -> FrameQueue<T> {
        FrameQueue {
            frames: Mutex::new(VecDeque::with_capacity(depth.max(1))),
            ready: Notify::new(),
            depth: depth.max(1),
        }
    }

    /// Queue a frame; the frames dropped to make room for it.
    fn push(&self, frame: T) -> usize {
        let mut dropped = 0;
        if let Ok(mut q) = self.frames.lock() {
            while q.len() >= self.depth {
                q.pop_front();
                dropped += 1;
            }
            q.push_back(frame);
        }
        self.ready.notify_one();
        dropped
    }

    /// The oldest frame queued, waiting for one.
    async fn pop(&self) -> T {
        loop {
            if let Some(next) = self.frames.lock().ok().and_then(|mut q| q.pop_front()) {
                return next;
            }
            self.ready.notified().await;
        }
    }
}

impl Frames {
    pub(super) async fn open(
        spec: SourceSpec,
        camera: &Camera,
        session: &zenoh::Session,
        intake: &Arc<Intake>,
        clock: &Arc<dyn Clock>,
        shared: &Arc<Mutex<Shared>>,
    ) -> Result<Frames, EdgeError> {
        let now_ns = clock.now_ns();
        Ok(match spec {
            SourceSpec::Sim {
                renderer,
                timing,
                seed,
                wheel_base_m,
            } => Frames::Sim(SimCamera::start(
                &camera.name,
                renderer,
                Trigger::of(&timing, now_ns),
                SimDriver::new(timing, seed, camera),
                wheel_base_m,
                clock.clone(),
                shared.clone(),
            )?),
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
                let queue = Arc::new(FrameQueue::new(ROS2_QUEUE_DEPTH));
                let subscription = {
                    let (queue, counters) = (queue.clone(), intake.clone());
                    node.subscribe::<Image, _>(
                        &topic,
                        ROS2_IMAGE_STREAM,
                        intake,
                        move |key, image, _attachment| {
                            for _ in 0..queue.push((key.to_string(), image)) {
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
    pub(super) async fn next(
        &mut self,
        clock: &dyn Clock,
        time: &RoleTime,
        shared: &Mutex<Shared>,
        intake: &Intake,
        shutdown: &mut Pin<&mut impl Future<Output = ()>>,
    ) -> Capture {
        match self {
            Frames::Sim(camera) => match camera.next(shutdown).await {
                None => Capture::End,
                Some((stamp_ns, Ok(img))) => Capture::Frame(time.stamp(stamp_ns), img),
                Some((_, Err(why))) => Capture::Skip(why),
            },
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

/// Wait on the clock until `t_ns`; `false` once `stop` is set.
fn wait_until_blocking(clock: &dyn Clock, t_ns: u64, stop: &AtomicBool) -> bool {
    loop {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = clock.now_ns();
        if now >= t_ns {
            return true;
        }
        // Short sleeps, so that a stop is seen soon.
        std::thread::sleep(
            clock
                .wall_duration(t_ns - now)
                .min(Duration::from_millis(20)),
        );
    }
}

/// Every known robot's truth at `stamp_ns`, waiting (bounded by [`TRUTH_WAIT`]) only while the
/// board is not [`crate::sim::TruthBoard::ready_for`] it. `None` once `stop` is set.
fn truth_blocking(
    shared: &Mutex<Shared>,
    stamp_ns: u64,
    wheel_base_m: f64,
    stop: &AtomicBool,
) -> Option<Vec<SimTruth>> {
    let deadline = std::time::Instant::now() + TRUTH_WAIT;
    loop {
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        let ready = shared
            .lock()
            .ok()
            .is_some_and(|sh| sh.truth.ready_for(stamp_ns));
        if ready || std::time::Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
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
        assert_eq!(t.capture_ns(), 11_000_000 + 3 * 33_333_333);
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
        let q = FrameQueue::new(1);
        assert_eq!(q.push(("k".to_string(), image(1))), 0);
        assert_eq!(q.push(("k".to_string(), image(2))), 1);
        assert_eq!(q.push(("k".to_string(), image(3))), 1);
        assert_eq!(q.pop().await.1.header.stamp.sec, 3);
        // Waits for the next one.
        let q = Arc::new(q);
        let waiter = tokio::spawn({
            let q = q.clone();
            async move { q.pop().await.1.header.stamp.sec }
        });
        tokio::task::yield_now().await;
        q.push(("k".to_string(), image(4)));
        assert_eq!(waiter.await.unwrap(), 4);
        assert_eq!(rmw::node_name("lps_edge", "cam-1.a"), "lps_edge_cam_1_a");
    }
}
