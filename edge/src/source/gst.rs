//! A camera through any GStreamer pipeline (feature `gstreamer`): `v4l2src`, `libcamerasrc`,
//! `rtspsrc`, `filesrc ! decodebin`, ... The user's pipeline is ended by LPS's own
//! `videoconvert ! appsink`: GRAY8 and GRAY16_LE frames pass as they are (GRAY16_LE scaled to
//! 8 bits as a 16-bit file is, [`gray8_of_16`]), any other format is turned into GRAY8 by the
//! `videoconvert`, which is said once in a log line when the first frame comes.
//!
//! **Stamps.** A frame's capture time is its buffer's PTS on the pipeline's clock: the
//! pipeline's base time plus the PTS as running time, carried onto the edge's clock by the
//! difference of the two clocks read back to back when the frame arrives
//! ([`carried_stamp_ns`]), less the camera's stamp latency ([`GstSettings::stamp_latency_ns`]);
//! the transport then takes it to fleet time as it does the other sources' stamps. A buffer
//! without a PTS is stamped when it arrives.
//!
//! **Faults.** A pipeline that fails to start, stalls (no frame for [`STALL_FRAMES`] frame
//! periods and at least [`STALL_MIN`]; the first frame is waited for [`FIRST_FRAME_TIMEOUT`]),
//! reports an error, reaches end of stream, gives frames of another size than the camera
//! file's, or changes its size or format mid-stream is torn down, reported
//! [`GstEvent::Offline`] with the reason, and built again after a back-off ([`Backoff`]:
//! [`RETRY_FIRST`] doubling to [`RETRY_MAX`], from the start again once a run gave frames). A
//! pipeline string GStreamer cannot parse is refused at [`GstCamera::open`] with GStreamer's
//! own message: that is a mistake to fix, not a fault to wait out.
//!
//! The pipeline runs on a thread of its own, which hands frames and state changes to the
//! transport through a small channel; when the channel is full the appsink drops the older
//! frame (it keeps one), so a slow edge never piles frames up.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use gstreamer as gst;
use gstreamer::prelude::*;
use gstreamer_app as gst_app;
use gstreamer_video as gst_video;
use image::GrayImage;
use schemas::clock::Clock;
use tokio::sync::mpsc;

use super::{Frame, SourceError, gray8_of_16};

/// Without a frame for this many frame periods (at the negotiated frame rate), a pipeline has
/// stalled...
pub const STALL_FRAMES: u32 = 10;
/// ...but never sooner than this (2 s: a 30 Hz camera misses 60 frames first).
pub const STALL_MIN: Duration = Duration::from_secs(2);
/// How long a pipeline may take to give its first frame (a USB camera takes about a second to
/// start streaming; an RTSP stream needs its handshake).
pub const FIRST_FRAME_TIMEOUT: Duration = Duration::from_secs(5);
/// The first wait before a pipeline is built again after a fault...
pub const RETRY_FIRST: Duration = Duration::from_millis(500);
/// ...doubled at each fault in a row, up to this.
pub const RETRY_MAX: Duration = Duration::from_secs(8);
/// How long one wait for a frame lasts before the bus and the stop flag are looked at again.
const PULL_STEP: Duration = Duration::from_millis(100);
/// The frames and state changes waiting for the transport, at most.
const EVENT_DEPTH: usize = 2;
/// The names of LPS's own elements at the end of the pipeline.
const SINK_NAME: &str = "lps_sink";
const CONVERT_NAME: &str = "lps_convert";

/// The formats taken as they are.
const GRAY8: &str = "GRAY8";
const GRAY16_LE: &str = "GRAY16_LE";

/// What a GStreamer camera needs besides its pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GstSettings {
    /// The camera file's size, px: frames of another size are a fault.
    pub width: u32,
    pub height: u32,
    /// How long before its buffer's PTS a frame was exposed, ns (the camera file's stamp
    /// latency when it has one; 0 otherwise).
    pub stamp_latency_ns: u64,
}

/// What the pipeline's thread tells the transport.
#[derive(Debug)]
pub enum GstEvent {
    /// The pipeline gives frames (again).
    Online,
    /// A frame, stamped on the edge's clock.
    Frame(Frame),
    /// The pipeline stopped giving frames: why, and when it will be built again.
    Offline { reason: String, retry_in: Duration },
}

/// The back-off between attempts: [`RETRY_FIRST`], doubled at each fault in a row up to
/// [`RETRY_MAX`]; [`Backoff::reset`] after a run that gave frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    next: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff { next: RETRY_FIRST }
    }
}

impl Backoff {
    /// The wait before the next attempt; the one after it is twice as long, at most
    /// [`RETRY_MAX`].
    pub fn next_wait(&mut self) -> Duration {
        let wait = self.next;
        self.next = (self.next * 2).min(RETRY_MAX);
        wait
    }

    pub fn reset(&mut self) {
        self.next = RETRY_FIRST;
    }
}

/// A capture instant on the pipeline's clock, `capture_ns`, carried onto the edge's clock: the
/// edge's clock read at `edge_now_ns` when the pipeline's read `pipeline_now_ns`, so the capture
/// was `pipeline_now_ns − capture_ns` before `edge_now_ns`; less the stamp latency. Saturates
/// at 0 rather than wrapping.
pub fn carried_stamp_ns(
    capture_ns: u64,
    pipeline_now_ns: u64,
    edge_now_ns: u64,
    stamp_latency_ns: u64,
) -> u64 {
    let age_ns = i128::from(pipeline_now_ns) - i128::from(capture_ns);
    let stamp = i128::from(edge_now_ns) - age_ns - i128::from(stamp_latency_ns);
    u64::try_from(stamp.max(0)).unwrap_or(u64::MAX)
}

/// The pipeline LPS runs: the user's, ended by its own converter and sink.
pub fn full_pipeline(user: &str) -> String {
    format!("{user} ! videoconvert name={CONVERT_NAME} ! appsink name={SINK_NAME}")
}

/// Start GStreamer (once per process; later calls are free).
pub fn init() -> Result<(), SourceError> {
    gst::init().map_err(|e| SourceError::GstInit(e.to_string()))
}

/// The user's pipeline parsed as LPS runs it, or GStreamer's own parse error.
fn build(user: &str) -> Result<(gst::Pipeline, gst_app::AppSink), SourceError> {
    let parse_error = |message: String| SourceError::GstParse {
        pipeline: user.to_string(),
        message,
    };
    let element =
        gst::parse::launch_full(&full_pipeline(user), None, gst::ParseFlags::FATAL_ERRORS)
            .map_err(|e| parse_error(e.to_string()))?;
    let pipeline = element
        .downcast::<gst::Pipeline>()
        .map_err(|_| parse_error("not a pipeline".into()))?;
    let sink = pipeline
        .by_name(SINK_NAME)
        .and_then(|e| e.downcast::<gst_app::AppSink>().ok())
        .ok_or_else(|| parse_error(format!("no appsink named {SINK_NAME}")))?;
    let caps = gst::Caps::builder_full()
        .structure(
            gst::Structure::builder("video/x-raw")
                .field("format", GRAY8)
                .build(),
        )
        .structure(
            gst::Structure::builder("video/x-raw")
                .field("format", GRAY16_LE)
                .build(),
        )
        .build();
    sink.set_caps(Some(&caps));
    sink.set_max_buffers(1);
    sink.set_drop(true);
    Ok((pipeline, sink))
}

/// Check that `user` parses as a pipeline (GStreamer's message if not), without running it.
pub fn check_pipeline(user: &str) -> Result<(), SourceError> {
    init()?;
    build(user).map(|_| ())
}

/// A GStreamer camera, its pipeline running (or being retried) on its own thread.
#[derive(Debug)]
pub struct GstCamera {
    events: mpsc::Receiver<GstEvent>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl GstCamera {
    /// Parse `pipeline` (refused with GStreamer's message) and start running it; frames are
    /// stamped on `clock`.
    pub fn open(
        pipeline: &str,
        settings: GstSettings,
        clock: Arc<dyn Clock>,
    ) -> Result<GstCamera, SourceError> {
        check_pipeline(pipeline)?;
        let (tx, events) = mpsc::channel(EVENT_DEPTH);
        let stop = Arc::new(AtomicBool::new(false));
        let runner = Runner {
            pipeline: pipeline.to_string(),
            settings,
            clock,
            tx,
            stop: stop.clone(),
        };
        let thread = std::thread::Builder::new()
            .name("lps-gst".into())
            .spawn(move || runner.run())
            .map_err(|e| SourceError::GstInit(format!("cannot start its thread: {e}")))?;
        Ok(GstCamera {
            events,
            stop,
            thread: Some(thread),
        })
    }

    /// The next frame or state change; `None` once the pipeline's thread has ended.
    pub async fn next(&mut self) -> Option<GstEvent> {
        self.events.recv().await
    }
}

impl Drop for GstCamera {
    /// Stop the pipeline and wait for its thread (at most about one [`PULL_STEP`]).
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.events.close();
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::warn!("the GStreamer camera's thread ended abnormally");
        }
    }
}

/// The pipeline's thread.
struct Runner {
    pipeline: String,
    settings: GstSettings,
    clock: Arc<dyn Clock>,
    tx: mpsc::Sender<GstEvent>,
    stop: Arc<AtomicBool>,
}

/// How one run of the pipeline ended.
enum RunEnd {
    /// Stopped by the camera's owner.
    Stopped,
    /// A fault, and whether it gave frames first.
    Fault { reason: String, gave_frames: bool },
}

/// Sets a pipeline to NULL when dropped, however its run ends.
struct Playing(gst::Pipeline);

impl Drop for Playing {
    fn drop(&mut self) {
        if let Err(e) = self.0.set_state(gst::State::Null) {
            tracing::debug!("pipeline not stopped cleanly: {e}");
        }
    }
}

/// The format and size frames come in.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Layout {
    format: String,
    width: u32,
    height: u32,
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}×{} px", self.format, self.width, self.height)
    }
}

impl Runner {
    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed) || self.tx.is_closed()
    }

    /// Send to the transport; `false` when nobody listens any more.
    fn send(&self, event: GstEvent) -> bool {
        self.tx.blocking_send(event).is_ok()
    }

    fn run(self) {
        let mut backoff = Backoff::default();
        let mut said_conversion = false;
        loop {
            match self.run_once(&mut said_conversion) {
                RunEnd::Stopped => return,
                RunEnd::Fault {
                    reason,
                    gave_frames,
                } => {
                    if gave_frames {
                        backoff.reset();
                    }
                    let retry_in = backoff.next_wait();
                    if !self.send(GstEvent::Offline { reason, retry_in }) {
                        return;
                    }
                    let until = Instant::now() + retry_in;
                    while Instant::now() < until {
                        if self.stopped() {
                            return;
                        }
                        std::thread::sleep(PULL_STEP.min(until - Instant::now()));
                    }
                }
            }
        }
    }

    /// Build and play the pipeline, and hand its frames on until it fails or is stopped.
    fn run_once(&self, said_conversion: &mut bool) -> RunEnd {
        let fault = |reason: String, gave_frames: bool| RunEnd::Fault {
            reason,
            gave_frames,
        };
        let (pipeline, sink) = match build(&self.pipeline) {
            Ok(built) => built,
            Err(e) => return fault(format!("pipeline not built: {e}"), false),
        };
        let bus = pipeline.bus();
        let playing = Playing(pipeline);
        if let Err(e) = playing.0.set_state(gst::State::Playing) {
            let why = bus
                .as_ref()
                .and_then(|b| bus_fault(b, Duration::from_millis(200)))
                .unwrap_or_else(|| e.to_string());
            return fault(format!("pipeline failed to start: {why}"), false);
        }
        let mut layout: Option<Layout> = None;
        let mut stall = FIRST_FRAME_TIMEOUT;
        let mut last = Instant::now();
        loop {
            if self.stopped() {
                return RunEnd::Stopped;
            }
            let gave_frames = layout.is_some();
            if let Some(why) = bus.as_ref().and_then(|b| bus_fault(b, Duration::ZERO)) {
                return fault(why, gave_frames);
            }
            let Some(sample) =
                sink.try_pull_sample(gst::ClockTime::from_nseconds(PULL_STEP.as_nanos() as u64))
            else {
                if sink.is_eos() {
                    return fault("pipeline reached end of stream".into(), gave_frames);
                }
                if last.elapsed() > stall {
                    let what = if gave_frames {
                        "no frame"
                    } else {
                        "no first frame"
                    };
                    return fault(
                        format!("pipeline stalled: {what} for {:.1} s", stall.as_secs_f64()),
                        gave_frames,
                    );
                }
                continue;
            };
            last = Instant::now();
            let (image, info) = match gray_of_sample(&sample) {
                Ok(got) => got,
                Err(why) => return fault(why, gave_frames),
            };
            let now = Layout {
                format: info.format().to_str().to_string(),
                width: info.width(),
                height: info.height(),
            };
            match &layout {
                Some(first) if *first != now => {
                    return fault(
                        format!("pipeline changed from {first} to {now} mid-stream"),
                        true,
                    );
                }
                Some(_) => {}
                None => {
                    if (now.width, now.height) != (self.settings.width, self.settings.height) {
                        return fault(
                            format!(
                                "pipeline gives {}×{} px frames but the camera file says {}×{} px",
                                now.width, now.height, self.settings.width, self.settings.height
                            ),
                            false,
                        );
                    }
                    if !*said_conversion {
                        *said_conversion = true;
                        say_conversion(&playing.0, &now);
                    }
                    stall = stall_after(&info);
                    layout = Some(now);
                    if !self.send(GstEvent::Online) {
                        return RunEnd::Stopped;
                    }
                }
            }
            let stamp_ns = self.stamp_ns(&playing.0, &sample);
            if !self.send(GstEvent::Frame(Frame { stamp_ns, image })) {
                return RunEnd::Stopped;
            }
        }
    }

    /// The frame's capture time on the edge's clock (see the module's doc).
    fn stamp_ns(&self, pipeline: &gst::Pipeline, sample: &gst::Sample) -> u64 {
        let latency = self.settings.stamp_latency_ns;
        let on_pipeline = sample.buffer().and_then(|b| b.pts()).and_then(|pts| {
            let running = sample
                .segment()
                .and_then(|s| s.downcast_ref::<gst::ClockTime>())
                .and_then(|s| s.to_running_time(pts))
                .unwrap_or(pts);
            let capture = pipeline.base_time()? + running;
            Some((capture, pipeline.clock()?.time()))
        });
        let edge_now = self.clock.now_ns();
        match on_pipeline {
            Some((capture, now)) => {
                carried_stamp_ns(capture.nseconds(), now.nseconds(), edge_now, latency)
            }
            None => edge_now.saturating_sub(latency),
        }
    }
}

/// The frames' age at which a pipeline is taken as stalled: [`STALL_FRAMES`] periods at its
/// frame rate, at least [`STALL_MIN`].
fn stall_after(info: &gst_video::VideoInfo) -> Duration {
    let fps = info.fps();
    let (num, den) = (fps.numer(), fps.denom());
    if num <= 0 || den <= 0 {
        return STALL_MIN;
    }
    let period = Duration::from_secs_f64(f64::from(den) / f64::from(num));
    (period * STALL_FRAMES).max(STALL_MIN)
}

/// Say once what format the pipeline gives, and whether `videoconvert` turns it into grey.
fn say_conversion(pipeline: &gst::Pipeline, out: &Layout) {
    let given = pipeline
        .by_name(CONVERT_NAME)
        .and_then(|c| c.static_pad("sink"))
        .and_then(|p| p.current_caps())
        .and_then(|caps| gst_video::VideoInfo::from_caps(&caps).ok())
        .map(|info| info.format().to_str().to_string());
    match given {
        Some(f) if f == out.format => {
            tracing::info!("GStreamer camera gives {out}: taken as it is")
        }
        Some(f) => tracing::info!("GStreamer camera gives {f}: turned into {out} by videoconvert"),
        None => tracing::info!("GStreamer camera gives {out}"),
    }
}

/// An error or the end of stream on the bus, waiting at most `wait`, as a reason.
fn bus_fault(bus: &gst::Bus, wait: Duration) -> Option<String> {
    let msg = bus.timed_pop_filtered(
        gst::ClockTime::from_nseconds(wait.as_nanos() as u64),
        &[gst::MessageType::Error, gst::MessageType::Eos],
    )?;
    match msg.view() {
        gst::MessageView::Error(err) => {
            let from = err
                .src()
                .map(|s| format!(" from {}", s.name()))
                .unwrap_or_default();
            let debug = err.debug().map(|d| format!(" ({d})")).unwrap_or_default();
            Some(format!("pipeline error{from}: {}{debug}", err.error()))
        }
        gst::MessageView::Eos(_) => Some("pipeline reached end of stream".into()),
        _ => None,
    }
}

/// A sample's frame as 8-bit grey: GRAY8 rows copied, GRAY16_LE scaled; rows `stride` apart.
fn gray_of_sample(sample: &gst::Sample) -> Result<(GrayImage, gst_video::VideoInfo), String> {
    let caps = sample.caps().ok_or("a frame without caps")?;
    let info = gst_video::VideoInfo::from_caps(caps)
        .map_err(|e| format!("a frame with caps {caps} that are not video: {e}"))?;
    let buffer = sample.buffer().ok_or("a sample without a buffer")?;
    let map = buffer
        .map_readable()
        .map_err(|e| format!("a frame that cannot be read: {e}"))?;
    let bytes_per_px = match info.format() {
        gst_video::VideoFormat::Gray8 => 1,
        gst_video::VideoFormat::Gray16Le => 2,
        other => return Err(format!("a frame in {}, not grey", other.to_str())),
    };
    let (w, h) = (info.width() as usize, info.height() as usize);
    let stride = info
        .stride()
        .first()
        .and_then(|s| usize::try_from(*s).ok())
        .unwrap_or(0);
    let data = map.as_slice();
    if stride < w * bytes_per_px || data.len() < stride * h.saturating_sub(1) + w * bytes_per_px {
        return Err(format!(
            "a {w}×{h} px frame of {} B, rows {stride} B apart: too short",
            data.len()
        ));
    }
    let mut out = Vec::with_capacity(w * h);
    for r in 0..h {
        let start = r * stride;
        let row = data
            .get(start..start + w * bytes_per_px)
            .ok_or_else(|| format!("a {w}×{h} px frame whose row {r} is cut short"))?;
        if bytes_per_px == 1 {
            out.extend_from_slice(row);
        } else {
            out.extend(
                row.chunks_exact(2)
                    .map(|b| gray8_of_16(u16::from_le_bytes([b[0], b[1]]))),
            );
        }
    }
    let image = GrayImage::from_raw(info.width(), info.height(), out)
        .ok_or_else(|| format!("a {w}×{h} px frame that does not fit its size"))?;
    Ok((image, info))
}

/// A camera GStreamer's device monitor found.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundCamera {
    /// Its name as the system gives it.
    pub name: String,
    /// Its device class (`Video/Source`).
    pub class: String,
    /// Where it is and which plugin gives it (`device.path`, `device.api`, ...), as `key=value`.
    pub properties: Vec<String>,
    /// What it can give: one caps structure a line.
    pub formats: Vec<String>,
    /// A source element for it, as `gst-device-monitor-1.0` would write it, when GStreamer can
    /// make one.
    pub source: Option<String>,
}

/// The cameras (`Video/Source` devices: V4L2, libcamera, ...) GStreamer's device monitor finds.
pub fn list_cameras() -> Result<Vec<FoundCamera>, SourceError> {
    init()?;
    let monitor = gst::DeviceMonitor::new();
    monitor.add_filter(Some("Video/Source"), None);
    monitor
        .start()
        .map_err(|e| SourceError::GstInit(format!("the device monitor does not start: {e}")))?;
    let found = monitor
        .devices()
        .iter()
        .map(|d| {
            let properties = d
                .properties()
                .map(|s| {
                    s.iter()
                        .filter(|(k, _)| k.starts_with("device.") || k.starts_with("api."))
                        .filter_map(|(k, v)| {
                            v.serialize().ok().map(|v| format!("{k}={}", v.as_str()))
                        })
                        .collect()
                })
                .unwrap_or_default();
            let formats = d
                .caps()
                .map(|caps| caps.iter().map(|s| s.to_string()).collect())
                .unwrap_or_default();
            let source = d.create_element(None).ok().map(|e| {
                e.factory()
                    .map(|f| f.name().to_string())
                    .unwrap_or_else(|| e.name().to_string())
            });
            FoundCamera {
                name: d.display_name().to_string(),
                class: d.device_class().to_string(),
                properties,
                formats,
                source,
            }
        })
        .collect();
    monitor.stop();
    Ok(found)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_back_off_doubles_to_its_ceiling_and_starts_again_on_reset() {
        let mut b = Backoff::default();
        let waits: Vec<u64> = (0..7).map(|_| b.next_wait().as_millis() as u64).collect();
        assert_eq!(waits, [500, 1000, 2000, 4000, 8000, 8000, 8000]);
        b.reset();
        assert_eq!(b.next_wait(), RETRY_FIRST);
    }

    #[test]
    fn a_capture_is_carried_to_the_edge_clock_less_its_latency() {
        // Captured 30 ms before the pipeline's clock was read; the edge's clock read 1.7e18
        // then.
        let edge_now = 1_700_000_000_000_000_000;
        assert_eq!(
            carried_stamp_ns(5_000_000_000, 5_030_000_000, edge_now, 0),
            edge_now - 30_000_000
        );
        assert_eq!(
            carried_stamp_ns(5_000_000_000, 5_030_000_000, edge_now, 4_000_000),
            edge_now - 34_000_000
        );
        // A PTS ahead of the clock (a source's own timestamps): after the edge's reading.
        assert_eq!(carried_stamp_ns(10, 0, 100, 0), 110);
        // Never below zero.
        assert_eq!(carried_stamp_ns(0, u64::MAX, 5, 0), 0);
    }

    #[test]
    fn the_stall_window_is_ten_frames_but_at_least_two_seconds() {
        let info = |n, d| {
            gst_video::VideoInfo::builder(gst_video::VideoFormat::Gray8, 4, 4)
                .fps(gst::Fraction::new(n, d))
                .build()
                .unwrap()
        };
        init().unwrap();
        assert_eq!(stall_after(&info(30, 1)), STALL_MIN);
        assert_eq!(stall_after(&info(1, 1)), Duration::from_secs(10));
        assert_eq!(stall_after(&info(0, 1)), STALL_MIN);
    }
}
