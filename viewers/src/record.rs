//! `--record FILE.mcap`: every LPS message on the wire and the fleet core's inputs and
//! estimates, in an MCAP file (zstd-compressed chunks of at most 1 MiB, closed every second, so
//! that a crash loses at most the last second and the file stays readable).
//!
//! Channels: each wire key is its own topic (`lps/cameras/C1/observations`, ...; message
//! encoding `postcard` or `json` as on the wire; publish time the message's capture or
//! prediction stamp where it has one, log time when the recorder got it, both on the fleet's
//! clock); `lps/fleet/inputs` (postcard [`fleet::tap::Step`]: each input the fleet's core took,
//! in its order, with its time) and `lps/fleet/estimates` (postcard `Prediction`: each estimate
//! it published). The metadata record `lps` holds what a replay needs: the recording's version,
//! the wire version, the scenario (TOML) and the fusion method, and which part of which run
//! the file is ([`parts`]: a recording split by size or span).
//!
//! What the fleet's core takes and gives is written once: the wire's observations, odometry and
//! predictions are its inputs and estimates, so their wire keys are not written beside them.
//! `/lps/robots` (the robots drawn for Foxglove) is written at most [`ROBOTS_PERIOD_NS`] apart
//! per robot; each estimate is also its `/lps/{id}/pose`.

pub mod exclude;
pub mod parts;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use fleet::tap::{Step, Tapped};
use schemas::clock::Clock;
use schemas::codec::POSTCARD_ENCODING;
use schemas::keys;
use schemas::messages::{CameraFrame, Observation, Odometry, Prediction, Setpoint, SimTruth};
use schemas::messages::{JSON_VERSION, WIRE_VERSION};
use schemas::net::NetOptions;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;

use crate::foxglove::schema::{SCHEMA_ENCODING, Schema};
use crate::foxglove::view;
pub use exclude::Exclude;
pub use parts::Split;
use parts::{Counted, PartPlan};

/// The recording format's version, in the `lps` metadata.
pub const RECORD_VERSION: &str = "1";
/// The fleet core's inputs.
pub const INPUTS_TOPIC: &str = "lps/fleet/inputs";
/// The fleet core's estimates.
pub const ESTIMATES_TOPIC: &str = "lps/fleet/estimates";
/// The metadata record a replay reads.
pub const METADATA_NAME: &str = "lps";
/// Chunks are closed at this size, or every [`FLUSH_PERIOD`].
const CHUNK_BYTES: u64 = 1 << 20;
const FLUSH_PERIOD: Duration = Duration::from_secs(1);
/// After the stop, how long the writer waits for the fleet to end (its tap to close).
const CLOSE_WAIT: Duration = Duration::from_secs(10);
/// Records waiting for the writer; beyond, they are dropped (the fleet's tap logs it).
const QUEUE: usize = 65_536;
/// `/lps/robots` is written at most this often per robot (10 Hz: what a viewer draws; every
/// estimate is in `lps/fleet/estimates` and `/lps/{id}/pose`).
pub const ROBOTS_PERIOD_NS: u64 = 100_000_000;

/// Where to record and what a replay will need.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordTo {
    /// The file, or with `split` the base of its parts' names (`RUN.mcap`: `RUN_0000.mcap`, ...).
    pub path: PathBuf,
    pub info: RecordInfo,
    pub split: Split,
    /// The channels left out.
    pub exclude: Exclude,
}

impl RecordTo {
    /// Record to `path` a run of the scenario `scenario_toml` (the file's text) fused with
    /// `method`, with the camera frames when `frames`.
    pub fn scenario_run(
        path: &Path,
        scenario_toml: String,
        method: &str,
        frames: bool,
    ) -> RecordTo {
        RecordTo {
            path: path.to_path_buf(),
            info: RecordInfo {
                scenario_toml,
                method: method.to_string(),
                frames,
            },
            split: Split::default(),
            exclude: Exclude::default(),
        }
    }

    /// The same, split into parts by `split`, with the channels `exclude` left out.
    pub fn split(self, split: Split, exclude: Exclude) -> RecordTo {
        RecordTo {
            split,
            exclude,
            ..self
        }
    }
}

/// What a file of a recording says of itself besides [`RecordInfo`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PartInfo {
    /// The run the file is part of (the same in every part of one recording).
    pub run: String,
    /// Its place among the run's parts, from 0.
    pub part: u32,
    /// The channels left out.
    pub exclude: Exclude,
}

/// What a replay needs besides the messages.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordInfo {
    pub scenario_toml: String,
    /// `default`, `paper` or `plane`.
    pub method: String,
    /// Record the camera frames too (`--record-frames`).
    pub frames: bool,
}

/// A recording under way.
#[derive(Debug)]
pub struct Recorder {
    path: PathBuf,
    stop: watch::Sender<bool>,
    task: JoinHandle<Result<Summary>>,
    /// The recorder's own sender of the tap: dropped at the end, so that the writer sees the
    /// tap close once the fleet has gone.
    tap: Option<mpsc::Sender<Tapped>>,
}

/// What was written.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Summary {
    /// Messages written, on every channel.
    pub messages: u64,
    /// The fleet core's inputs among them.
    pub steps: u64,
    /// Files written (1 unless split).
    pub files: u32,
    /// Of them, deleted past `--record-keep`.
    pub removed: u32,
}

impl std::ops::AddAssign for Summary {
    fn add_assign(&mut self, o: Summary) {
        self.messages += o.messages;
        self.steps += o.steps;
        self.files += o.files;
        self.removed += o.removed;
    }
}

/// A sample of the wire as the recorder got it.
#[derive(Debug, Clone)]
pub struct Wire {
    pub key: String,
    /// Its Zenoh encoding (`application/x-postcard`, `application/json`).
    pub encoding: String,
    pub bytes: Vec<u8>,
    /// When it arrived, on the recording's clock, ns.
    pub received_ns: u64,
}

/// A recording whose file is open and whose tap takes the fleet's records, waiting for the
/// network and its clock ([`Pending::start`]).
pub struct Pending {
    path: PathBuf,
    frames: bool,
    writer: Parted,
    tap_rx: mpsc::Receiver<Tapped>,
    tap_tx: mpsc::Sender<Tapped>,
}

impl std::fmt::Debug for Pending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pending").field("path", &self.path).finish()
    }
}

impl Pending {
    /// Create the recording's (first) file and write the `lps` metadata.
    pub fn create(to: &RecordTo) -> Result<Pending> {
        let writer = Parted::create(to)?;
        let (tap_tx, tap_rx) = mpsc::channel::<Tapped>(QUEUE);
        Ok(Pending {
            path: to.path.clone(),
            frames: to.info.frames,
            writer,
            tap_rx,
            tap_tx,
        })
    }

    /// The fleet's tap (`fleet::Config::tap`).
    pub fn tap(&self) -> mpsc::Sender<Tapped> {
        self.tap_tx.clone()
    }

    /// Start writing: the tap's records, and the wire of `net` (a session of its own,
    /// subscribed to `lps/**`), timed by `clock`.
    pub async fn start(self, net: &NetOptions, clock: Arc<dyn Clock>) -> Result<Recorder> {
        let Pending {
            path,
            frames,
            mut writer,
            tap_rx,
            tap_tx,
        } = self;
        writer.scene(clock.now_ns())?;
        let session = net.open().await.context("the recorder's Zenoh session")?;
        let (wire_tx, wire_rx) = mpsc::channel::<Wire>(QUEUE);
        let images = frames.then_some(keys::all_images());
        let mut subscribers = Vec::new();
        for family in keys::ALL_BUT_FRAMES.into_iter().chain(images) {
            let (tx, clock) = (wire_tx.clone(), clock.clone());
            let subscriber = session
                .declare_subscriber(family)
                .callback(move |s| {
                    let w = Wire {
                        key: s.key_expr().as_str().to_string(),
                        encoding: s.encoding().to_string(),
                        bytes: s.payload().to_bytes().into_owned(),
                        received_ns: clock.now_ns(),
                    };
                    let _ = tx.try_send(w);
                })
                .await
                .map_err(|e| anyhow!("the recorder: subscribing to {family}: {e}"))?;
            subscribers.push(subscriber);
        }
        drop(wire_tx);
        let (stop, stopped) = watch::channel(false);
        let task = tokio::spawn(async move {
            let written = write_loop(&mut writer, (tap_rx, wire_rx), stopped).await;
            drop(subscribers);
            let _ = session.close().await;
            let summary = writer.finish()?;
            written.map(|()| summary)
        });
        Ok(Recorder {
            path,
            stop,
            task,
            tap: Some(tap_tx),
        })
    }
}

impl Recorder {
    /// The file being written (the base of the parts' names when split).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// [`Recorder::finish`], and tell the user (`who`: `lps demo`, ...) what was written.
    pub async fn finish_and_say(self, who: &str) -> Result<Summary> {
        let path = self.path.clone();
        let s = self.finish().await?;
        let to = if s.files > 1 {
            let last = parts::part_path(&path, s.files - 1);
            let kept = match s.removed {
                0 => String::new(),
                n => format!("; the oldest {n} removed past --record-keep"),
            };
            format!(
                "{} files, {} … {}{kept}",
                s.files,
                parts::part_path(&path, s.removed).display(),
                last.display()
            )
        } else {
            path.display().to_string()
        };
        eprintln!(
            "{who}: recorded {} messages ({} fleet inputs) to {to}",
            s.messages, s.steps,
        );
        Ok(s)
    }

    /// Stop, write what is queued and close the file.
    pub async fn finish(self) -> Result<Summary> {
        let _ = self.stop.send(true);
        drop(self.tap);
        self.task
            .await
            .map_err(|e| anyhow!("the recorder of {} stopped: {e}", self.path.display()))?
    }
}

/// The recording's files: one, or its parts one after the other ([`parts`]), each with the
/// metadata, the scene and the channels it holds.
struct Parted {
    plan: PartPlan,
    info: RecordInfo,
    part: PartInfo,
    scene: Option<crate::web::scene::SceneJson>,
    writer: RecordWriter<Counted>,
    /// What the closed parts hold.
    closed: Summary,
}

impl Parted {
    fn create(to: &RecordTo) -> Result<Parted> {
        let mut plan = PartPlan::new(&to.path, to.split)?;
        let part = PartInfo {
            run: run_id(),
            part: 0,
            exclude: to.exclude.clone(),
        };
        let path = plan.path(0);
        let writer = RecordWriter::new(plan.open(0)?, &to.info, &part)
            .map_err(|e| anyhow!("--record {}: {e}", path.display()))?;
        let scene = schemas::scenario::Scenario::from_toml_str(&to.path, &to.info.scenario_toml)
            .ok()
            .map(|sc| crate::web::SceneSource::of_scenario(&sc).with_cameras(&sc.cameras));
        Ok(Parted {
            plan,
            info: to.info.clone(),
            part,
            scene,
            writer,
            closed: Summary::default(),
        })
    }

    fn scene(&mut self, now_ns: u64) -> Result<()> {
        match &self.scene {
            Some(scene) => self.writer.scene(scene, now_ns),
            None => Ok(()),
        }
    }

    /// Close the open part and open the next, if the open one is due before `log_ns`.
    fn before(&mut self, log_ns: u64) -> Result<()> {
        if !self.plan.due(log_ns) {
            return Ok(());
        }
        let index = self.plan.index + 1;
        let path = self.plan.path(index);
        self.part.part = index;
        let mut next = RecordWriter::new(self.plan.open(index)?, &self.info, &self.part)
            .map_err(|e| anyhow!("--record {}: {e}", path.display()))?;
        next.last_clock = self.writer.last_clock;
        let old = std::mem::replace(&mut self.writer, next);
        self.closed += old.finish()?;
        self.closed.removed += self.plan.prune()?;
        self.scene(log_ns)
    }

    fn wire(&mut self, w: &Wire) -> Result<()> {
        self.before(w.received_ns)?;
        self.writer.wire(w)
    }

    fn tapped(&mut self, t: Tapped) -> Result<()> {
        let log_ns = match &t {
            Tapped::Step(now, _) => now.clock_ns,
            _ => self.writer.last_clock,
        };
        self.before(log_ns)?;
        self.writer.tapped(t)
    }

    fn flush(&mut self) -> Result<()> {
        self.writer.flush()
    }

    fn finish(self) -> Result<Summary> {
        let mut s = self.closed;
        s += self.writer.finish()?;
        Ok(s)
    }
}

/// A run's id: when it started (ns of the host's clock) and the process, in hex.
fn run_id() -> String {
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    format!("{ns:016x}-{:x}", std::process::id())
}

/// Channels by topic, added on first use.
#[derive(Default)]
struct Channels {
    ids: BTreeMap<String, u16>,
    schemas: BTreeMap<Schema, u16>,
    sequence: u32,
    exclude: Exclude,
    /// Messages written.
    written: u64,
}

impl Channels {
    fn id<W: std::io::Write + std::io::Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        topic: &str,
        encoding: &str,
    ) -> Result<u16> {
        self.id_with_schema(writer, topic, encoding, None)
    }

    fn id_with_schema<W: std::io::Write + std::io::Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        topic: &str,
        encoding: &str,
        schema: Option<Schema>,
    ) -> Result<u16> {
        if let Some(id) = self.ids.get(topic) {
            return Ok(*id);
        }
        let schema_id = match schema {
            None => 0,
            Some(s) => match self.schemas.get(&s) {
                Some(id) => *id,
                None => {
                    let id = writer
                        .add_schema(s.name(), SCHEMA_ENCODING, s.json_schema().as_bytes())
                        .map_err(|e| anyhow!("schema {}: {e}", s.name()))?;
                    self.schemas.insert(s, id);
                    id
                }
            },
        };
        let id = writer
            .add_channel(schema_id, topic, encoding, &BTreeMap::new())
            .map_err(|e| anyhow!("channel {topic}: {e}"))?;
        self.ids.insert(topic.to_string(), id);
        Ok(id)
    }

    /// A wire sample on its key's channel, stamped with its capture stamp where it has one.
    fn write_wire<W: std::io::Write + std::io::Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        w: &Wire,
    ) -> Result<()> {
        // Frames are recorded once, as Foxglove's image (a viewer shows them as they are).
        if let Some(keys::Key::Image { camera }) = keys::parse_key(&w.key) {
            let Ok(f) = schemas::decode::<CameraFrame>(&w.bytes) else {
                return Ok(());
            };
            let topic = view::image_topic(camera);
            let times = (w.received_ns, f.stamp_ns);
            return self.write_foxglove(
                writer,
                (&topic, Schema::RawImage),
                times,
                &view::raw_image(&f),
            );
        }
        // What the fleet's core took and gave is in its inputs and estimates.
        if let Some(
            keys::Key::Observations { .. }
            | keys::Key::Odometry { .. }
            | keys::Key::Prediction { .. },
        ) = keys::parse_key(&w.key)
        {
            return Ok(());
        }
        let publish = stamp_of(&w.key, &w.bytes).unwrap_or(w.received_ns);
        let encoding = message_encoding(&w.encoding);
        self.write(
            writer,
            (&w.key, encoding),
            (w.received_ns, publish),
            &w.bytes,
        )
        .map(drop)
    }

    /// A Foxglove message (JSON) on `topic`.
    fn write_foxglove<W: std::io::Write + std::io::Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        (topic, schema): (&str, Schema),
        times: (u64, u64),
        message: &serde_json::Value,
    ) -> Result<()> {
        if self.exclude.leaves_out(topic) {
            return Ok(());
        }
        self.id_with_schema(writer, topic, "json", Some(schema))?;
        let data = serde_json::to_vec(message)?;
        self.write(writer, (topic, "json"), times, &data).map(drop)
    }

    /// Write a message on `topic`; whether it was written (not left out).
    fn write<W: std::io::Write + std::io::Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        (topic, encoding): (&str, &str),
        (log_time, publish_time): (u64, u64),
        data: &[u8],
    ) -> Result<bool> {
        if self.exclude.leaves_out(topic) {
            return Ok(false);
        }
        let channel_id = self.id(writer, topic, encoding)?;
        self.written += 1;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        writer
            .write_to_known_channel(&header, data)
            .map_err(|e| anyhow!("writing {topic}: {e}"))?;
        Ok(true)
    }
}

/// The message encoding of a wire sample, as MCAP names it.
pub(crate) fn message_encoding(zenoh_encoding: &str) -> &'static str {
    if zenoh_encoding.starts_with("application/json") {
        "json"
    } else if zenoh_encoding.starts_with(POSTCARD_ENCODING) {
        "postcard"
    } else {
        "application/octet-stream"
    }
}

/// The stamp a wire message carries (capture, encoder read, prediction, setpoint), if any.
pub(crate) fn stamp_of(key: &str, bytes: &[u8]) -> Option<u64> {
    let k = keys::parse_key(key)?;
    use schemas::keys::Key;
    match k {
        Key::Observations { .. } => schemas::decode::<Observation>(bytes)
            .ok()
            .map(|o| o.stamp_ns),
        Key::Odometry { .. } => schemas::decode::<Odometry>(bytes).ok().map(|o| o.stamp_ns),
        Key::Prediction { .. } => schemas::decode::<Prediction>(bytes)
            .ok()
            .map(|p| p.estimate.stamp_ns),
        Key::Setpoint { .. } => schemas::decode::<Setpoint>(bytes).ok().map(|s| s.stamp_ns),
        Key::SimTruth { .. } => schemas::decode::<SimTruth>(bytes).ok().map(|t| t.stamp_ns),
        _ => None,
    }
}

/// The recording's writer: wire samples and the fleet's tapped records into their channels.
/// [`Pending::start`] feeds it from the network; a benchmark may feed it directly.
pub struct RecordWriter<W: std::io::Write + std::io::Seek> {
    writer: mcap::Writer<W>,
    channels: Channels,
    steps: u64,
    /// The clock of the fleet's latest input: the log time of what it outputs.
    last_clock: u64,
    /// Each robot's latest `/lps/robots` entity, by its estimate's stamp.
    robot_drawn_ns: BTreeMap<String, u64>,
}

impl<W: std::io::Write + std::io::Seek> std::fmt::Debug for RecordWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordWriter")
            .field("messages", &self.channels.written)
            .finish()
    }
}

impl<W: std::io::Write + std::io::Seek> RecordWriter<W> {
    /// An MCAP recording on `out`, with the `lps` metadata of `info` and `part`.
    pub fn new(out: W, info: &RecordInfo, part: &PartInfo) -> Result<RecordWriter<W>> {
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            .emit_message_indexes(false)
            .profile("")
            .library(concat!("lps ", env!("CARGO_PKG_VERSION")))
            .create(out)
            .map_err(|e| anyhow!("{e}"))?;
        let metadata = BTreeMap::from([
            ("record_version".to_string(), RECORD_VERSION.to_string()),
            ("wire_version".to_string(), WIRE_VERSION.to_string()),
            ("json_version".to_string(), JSON_VERSION.to_string()),
            ("scenario_toml".to_string(), info.scenario_toml.clone()),
            ("method".to_string(), info.method.clone()),
            ("frames".to_string(), info.frames.to_string()),
            ("run".to_string(), part.run.clone()),
            ("part".to_string(), part.part.to_string()),
            ("excluded".to_string(), part.exclude.patterns().join(" ")),
        ]);
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.to_string(),
                metadata,
            })
            .map_err(|e| anyhow!("{e}"))?;
        let channels = Channels {
            exclude: part.exclude.clone(),
            ..Channels::default()
        };
        Ok(RecordWriter {
            writer,
            channels,
            steps: 0,
            last_clock: 0,
            robot_drawn_ns: BTreeMap::new(),
        })
    }

    /// The map and cameras, on `/lps/scene`, at `now_ns`.
    pub fn scene(&mut self, scene: &crate::web::scene::SceneJson, now_ns: u64) -> Result<()> {
        let update = view::scene_update(scene, now_ns);
        self.channels.write_foxglove(
            &mut self.writer,
            (view::SCENE_TOPIC, Schema::SceneUpdate),
            (now_ns, now_ns),
            &update,
        )
    }

    /// A wire sample on its key's channel.
    pub fn wire(&mut self, w: &Wire) -> Result<()> {
        self.channels.write_wire(&mut self.writer, w)
    }

    /// A record of the fleet's tap: an input, an estimate (and its Foxglove pose and robot),
    /// a planned path.
    pub fn tapped(&mut self, t: Tapped) -> Result<()> {
        let (writer, channels) = (&mut self.writer, &mut self.channels);
        match t {
            Tapped::Step(now, input) => {
                self.last_clock = now.clock_ns;
                let step = Step::of(now, &input);
                let stamp = match &input {
                    fleet::service::Input::Observation(o) => o.stamp_ns,
                    fleet::service::Input::Odometry(o) => o.stamp_ns,
                    _ => now.clock_ns,
                };
                let times = (now.clock_ns, stamp);
                if channels.write(writer, (INPUTS_TOPIC, "postcard"), times, &step.encode())? {
                    self.steps += 1;
                }
            }
            Tapped::Estimate(p) => {
                let bytes = schemas::encode(&p).map_err(|e| anyhow!("an estimate: {e}"))?;
                let times = (self.last_clock, p.estimate.stamp_ns);
                channels.write(writer, (ESTIMATES_TOPIC, "postcard"), times, &bytes)?;
                let topic = view::pose_topic(&p.robot);
                let pose = view::pose_in_frame(&p);
                channels.write_foxglove(writer, (&topic, Schema::PoseInFrame), times, &pose)?;
                let drawn = self.robot_drawn_ns.get(&p.robot).copied();
                let stamp = p.estimate.stamp_ns;
                if drawn.is_none_or(|d| stamp < d || stamp - d >= ROBOTS_PERIOD_NS) {
                    let robot = view::robot_update(&p, fleet::missions::DEFAULT_ROBOT_RADIUS_M);
                    let on = (view::ROBOTS_TOPIC, Schema::SceneUpdate);
                    channels.write_foxglove(writer, on, times, &robot)?;
                    self.robot_drawn_ns.insert(p.robot.clone(), stamp);
                }
            }
            Tapped::Path {
                robot,
                stamp_ns,
                poses,
            } => {
                let poses = poses.iter().map(|q| (q.x_m, q.y_m, q.yaw_rad));
                let path = view::poses_in_frame(stamp_ns, poses);
                let topic = view::path_topic(&robot);
                let times = (self.last_clock, stamp_ns);
                channels.write_foxglove(writer, (&topic, Schema::PosesInFrame), times, &path)?;
            }
        }
        Ok(())
    }

    /// Close the chunk under way, so that what is written so far survives a crash.
    pub fn flush(&mut self) -> Result<()> {
        self.writer
            .flush()
            .map_err(|e| anyhow!("flushing the recording: {e}"))
    }

    /// Write the summary and the footer; what was written.
    pub fn finish(mut self) -> Result<Summary> {
        self.writer
            .finish()
            .map_err(|e| anyhow!("finishing the recording: {e}"))?;
        Ok(Summary {
            messages: self.channels.written,
            steps: self.steps,
            files: 1,
            removed: 0,
        })
    }
}

async fn write_loop(
    out: &mut Parted,
    (mut tap, mut wire): (mpsc::Receiver<Tapped>, mpsc::Receiver<Wire>),
    mut stopped: watch::Receiver<bool>,
) -> Result<()> {
    let mut flush = tokio::time::interval(FLUSH_PERIOD);
    let mut stopping = false;
    let mut closing_by: Option<tokio::time::Instant> = None;
    loop {
        tokio::select! {
            t = tap.recv() => match t {
                Some(t) => out.tapped(t)?,
                None => break,
            },
            w = wire.recv() => if let Some(w) = w {
                out.wire(&w)?;
            },
            _ = flush.tick() => out.flush()?,
            _ = stopped.wait_for(|s| *s), if !stopping => {
                stopping = true;
                wire.close();
                closing_by = Some(tokio::time::Instant::now() + CLOSE_WAIT);
            }
            // A fleet that does not let go of its tap does not keep the file open for ever.
            _ = tokio::time::sleep_until(closing_by.unwrap_or_else(tokio::time::Instant::now)), if closing_by.is_some() => {
                tracing::warn!("the fleet did not end within {CLOSE_WAIT:?} of the stop: closing the recording");
                break;
            }
        }
    }
    // The fleet has gone (its tap is closed): what the wire still holds.
    while let Ok(w) = wire.try_recv() {
        out.wire(&w)?;
    }
    Ok(())
}
