//! Reading a recording (`--record`) and running the fleet's core on it again (`lps replay`):
//! the recorded inputs in their recorded order with their recorded times, through a core built
//! from the recorded scenario, and the estimates compared with the live ones.

pub mod costs;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use fleet::localize::Method;
use fleet::tap::{Step, replay_step};
use schemas::messages::{Prediction, WIRE_VERSION};
use schemas::scenario::Scenario;
use thiserror::Error;

use crate::record::{ESTIMATES_TOPIC, INPUTS_TOPIC, METADATA_NAME, RECORD_VERSION, RecordInfo};

/// MCAP's magic, at the start of every MCAP file.
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Why a recording cannot be replayed.
#[derive(Debug, Error)]
pub enum ReplayError {
    #[error("{path}: {message}")]
    Read { path: String, message: String },
    #[error("{path}: not an MCAP file (it does not start with MCAP's magic bytes)")]
    NotMcap { path: String },
    #[error("{path}: not an LPS recording (no `{METADATA_NAME}` metadata record)")]
    NotLps { path: String },
    #[error("{path}: recorded by another version of LPS ({what} {found}; this one reads {want})")]
    Version {
        path: String,
        what: &'static str,
        found: String,
        want: String,
    },
    #[error("{path}: the recorded scenario: {message}")]
    Scenario { path: String, message: String },
    #[error("{path}: {message}")]
    Parts { path: String, message: String },
    #[error("{path}: {message}")]
    NotReplayable { path: String, message: String },
    #[error("{path}: message {index} on {topic}: {message}")]
    Message {
        path: String,
        index: usize,
        topic: String,
        message: String,
    },
}

/// A recording, read.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub info: RecordInfo,
    pub steps: Vec<Step>,
    /// The estimates the live fleet published, in order.
    pub estimates: Vec<Prediction>,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
    /// The channels with a schema: topic → (schema name, schema encoding, the schema parses as
    /// JSON when its encoding is `jsonschema`), and each one's first message.
    pub schemas: BTreeMap<String, (String, String, bool)>,
    pub first_messages: BTreeMap<String, Vec<u8>>,
    /// Where the file ends early (a recording cut by a crash), if it does.
    pub truncated: Option<String>,
    /// The run the file is part of and its place in it (0 for a file that is not split).
    pub run: String,
    pub part: u32,
    /// The files read, in order (one unless a split run is read as one).
    pub files: Vec<PathBuf>,
    /// The channels left out when it was recorded (`--record-exclude`).
    pub excluded: Vec<String>,
    /// The first and the last message's log time, ns.
    pub span_ns: Option<(u64, u64)>,
}

/// Read the recording `paths` name as one run: one file, the parts of a split run (in any
/// order), or the base name of a split run (`RUN.mcap` for `RUN_0000.mcap`, `RUN_0001.mcap`,
/// ...). The parts must be of one run and follow each other; only the last may be cut short.
pub fn read_run(paths: &[PathBuf]) -> Result<Recorded, ReplayError> {
    let expanded: Vec<PathBuf> = match paths {
        [one] if !one.exists() => {
            let parts = crate::record::parts::parts_of(one);
            if parts.is_empty() {
                vec![one.clone()]
            } else {
                parts.into_iter().map(|(_, p)| p).collect()
            }
        }
        _ => paths.to_vec(),
    };
    let mut parts = Vec::new();
    for p in &expanded {
        parts.push(read(p)?);
    }
    parts.sort_by_key(|r| r.part);
    let mut it = parts.into_iter();
    let Some(mut run) = it.next() else {
        return Err(ReplayError::Read {
            path: "lps replay".to_string(),
            message: "no recording named".to_string(),
        });
    };
    for next in it {
        let path = next.files[0].display().to_string();
        let bad = |message: String| ReplayError::Parts {
            path: path.clone(),
            message,
        };
        let last = run.part + run.files.len() as u32 - 1;
        if next.run != run.run {
            return Err(bad(format!(
                "of another run ({}) than {} ({})",
                next.run,
                run.files[0].display(),
                run.run
            )));
        }
        if next.part != last + 1 {
            let missing = match next.part.checked_sub(last + 2) {
                None => format!("part {} is there twice", next.part),
                Some(0) => format!("part {} is missing", last + 1),
                Some(_) => format!("parts {} to {} are missing", last + 1, next.part - 1),
            };
            return Err(bad(format!(
                "part {} follows part {last}: {missing}",
                next.part
            )));
        }
        if let Some(cut) = &run.truncated {
            return Err(bad(format!(
                "follows {}, which ends early ({cut})",
                run.files
                    .last()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default()
            )));
        }
        run.steps.extend(next.steps);
        run.estimates.extend(next.estimates);
        for (t, n) in next.topics {
            *run.topics.entry(t).or_default() += n;
        }
        for (t, s) in next.schemas {
            run.schemas.entry(t.clone()).or_insert(s);
        }
        for (t, m) in next.first_messages {
            run.first_messages.entry(t).or_insert(m);
        }
        run.span_ns = match (run.span_ns, next.span_ns) {
            (Some((a, _)), Some((_, b))) => Some((a, b)),
            (a, b) => a.or(b),
        };
        run.truncated = next.truncated;
        run.files.extend(next.files);
    }
    Ok(run)
}

/// Read the recording at `path`. A file cut short (the recorder killed) gives what it holds up
/// to the cut, and says where in [`Recorded::truncated`].
pub fn read(path: &Path) -> Result<Recorded, ReplayError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ReplayError::Read {
        path: name.clone(),
        message: e.to_string(),
    })?;
    if !bytes.starts_with(MCAP_MAGIC) {
        return Err(ReplayError::NotMcap { path: name });
    }
    let options = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
    let mut info: Option<BTreeMap<String, String>> = None;
    let mut truncated = None;
    if let Ok(records) = mcap::read::LinearReader::new_with_options(&bytes, options) {
        for r in records {
            match r {
                Ok(mcap::records::Record::Metadata(m)) if m.name == METADATA_NAME => {
                    info = Some(m.metadata);
                    break;
                }
                Ok(_) => {}
                Err(e) => {
                    truncated = Some(e.to_string());
                    break;
                }
            }
        }
    }
    let Some(meta) = info else {
        return Err(ReplayError::NotLps { path: name });
    };
    let field = |k: &str| meta.get(k).cloned().unwrap_or_default();
    if field("record_version") != RECORD_VERSION {
        return Err(ReplayError::Version {
            path: name,
            what: "recording version",
            found: field("record_version"),
            want: RECORD_VERSION.to_string(),
        });
    }
    if field("wire_version") != WIRE_VERSION.to_string() {
        return Err(ReplayError::Version {
            path: name,
            what: "wire version",
            found: field("wire_version"),
            want: WIRE_VERSION.to_string(),
        });
    }
    let info = RecordInfo {
        scenario_toml: field("scenario_toml"),
        method: field("method"),
        frames: field("frames") == "true",
    };
    let part = match meta.get("part") {
        None => 0,
        Some(p) => p.parse().map_err(|_| ReplayError::Read {
            path: name.clone(),
            message: format!("the `{METADATA_NAME}` metadata's part is {p:?}, not a number"),
        })?,
    };
    let excluded = field("excluded")
        .split_whitespace()
        .map(str::to_string)
        .collect();
    let mut span_ns: Option<(u64, u64)> = None;
    let mut steps = Vec::new();
    let mut estimates = Vec::new();
    let mut topics: BTreeMap<String, u64> = BTreeMap::new();
    let mut schemas = BTreeMap::new();
    let mut first_messages = BTreeMap::new();
    let stream =
        mcap::MessageStream::new_with_options(&bytes, options).map_err(|e| ReplayError::Read {
            path: name.clone(),
            message: e.to_string(),
        })?;
    for (index, m) in stream.enumerate() {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                truncated.get_or_insert(format!("after {index} messages: {e}"));
                break;
            }
        };
        let topic = m.channel.topic.as_str();
        *topics.entry(topic.to_string()).or_default() += 1;
        span_ns = Some(match span_ns {
            None => (m.log_time, m.log_time),
            Some((a, b)) => (a.min(m.log_time), b.max(m.log_time)),
        });
        if let Some(schema) = &m.channel.schema
            && !schemas.contains_key(topic)
        {
            let parses = schema.encoding != "jsonschema"
                || serde_json::from_slice::<serde_json::Value>(&schema.data).is_ok();
            schemas.insert(
                topic.to_string(),
                (schema.name.clone(), schema.encoding.clone(), parses),
            );
            first_messages.insert(topic.to_string(), m.data.to_vec());
        }
        let bad = |message: String| ReplayError::Message {
            path: name.clone(),
            index,
            topic: topic.to_string(),
            message,
        };
        match topic {
            INPUTS_TOPIC => steps.push(Step::decode(&m.data).map_err(|e| bad(e.to_string()))?),
            ESTIMATES_TOPIC => estimates
                .push(schemas::decode::<Prediction>(&m.data).map_err(|e| bad(e.to_string()))?),
            _ => {}
        }
    }
    Ok(Recorded {
        info,
        steps,
        estimates,
        topics,
        schemas,
        first_messages,
        truncated,
        run: field("run"),
        part,
        files: vec![path.to_path_buf()],
        excluded,
        span_ns,
    })
}

/// The fusion method a recording names (its name on the command line; none named: the
/// default).
pub fn method(name: &str) -> Result<Method, fleet::localize::UnknownMethod> {
    if name.is_empty() {
        return Ok(Method::default());
    }
    name.parse()
}

/// Run the fleet's core on `rec`'s inputs, with `method` (the recorded one if `None`): the
/// estimates it publishes, in order.
pub fn replay(
    rec: &Recorded,
    path: &Path,
    method_override: Option<Method>,
) -> Result<Vec<Prediction>, ReplayError> {
    let name = path.display().to_string();
    if rec.part != 0 {
        return Err(ReplayError::NotReplayable {
            path: name,
            message: format!(
                "starts at part {} of its run: the fleet's core is replayed from the run's start, and parts 0..{} are gone (--record-keep) or not named",
                rec.part, rec.part
            ),
        });
    }
    if let Some(p) = rec.excluded.iter().find(|p| {
        crate::record::Exclude::parse(&[p.as_str()]).is_ok_and(|e| e.leaves_out(INPUTS_TOPIC))
    }) {
        return Err(ReplayError::NotReplayable {
            path: name,
            message: format!(
                "the fleet's inputs ({INPUTS_TOPIC}) were left out of it (--record-exclude {p}): nothing to replay"
            ),
        });
    }
    let scenario =
        Scenario::from_toml_str(Path::new("the recorded scenario"), &rec.info.scenario_toml)
            .map_err(|e| ReplayError::Scenario {
                path: name.clone(),
                message: e.to_string(),
            })?;
    // The fleet's core as the live fleet built it; its network and clock are not used (the
    // recorded inputs carry their times).
    let mut config = fleet::Config::from_scenario(
        &scenario,
        schemas::net::NetOptions::hub(schemas::net::DEFAULT_LISTEN),
        std::sync::Arc::new(schemas::clock::HostClock),
    )
    .map_err(|e| ReplayError::Scenario {
        path: name.clone(),
        message: e.to_string(),
    })?;
    config.estimator.method = match method_override {
        Some(m) => m,
        None => method(&rec.info.method).map_err(|e| ReplayError::Scenario {
            path: name.clone(),
            message: e.to_string(),
        })?,
    };
    let mut service = config.service().map_err(|e| ReplayError::Scenario {
        path: name.clone(),
        message: format!("{e:#}"),
    })?;
    let mut out = Vec::new();
    for (index, step) in rec.steps.iter().enumerate() {
        let predictions = replay_step(&mut service, step).map_err(|e| ReplayError::Message {
            path: name.clone(),
            index,
            topic: INPUTS_TOPIC.to_string(),
            message: e.to_string(),
        })?;
        out.extend(predictions);
    }
    Ok(out)
}

/// How a replay's estimates differ from the live ones.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Difference {
    pub compared: usize,
    /// Estimates whose every field has the same bits.
    pub identical: usize,
    pub largest_position_m: f64,
    pub largest_heading_rad: f64,
    /// Estimates (in order) that name another robot or time.
    pub misaligned: usize,
}

/// Compare, estimate by estimate in order.
pub fn compare(live: &[Prediction], replayed: &[Prediction]) -> Difference {
    let mut d = Difference::default();
    for (a, b) in live.iter().zip(replayed) {
        d.compared += 1;
        if a.robot != b.robot || a.estimate.stamp_ns != b.estimate.stamp_ns {
            d.misaligned += 1;
            continue;
        }
        let (pa, pb) = (&a.estimate.pose, &b.estimate.pose);
        if a == b
            && pa.x_m.to_bits() == pb.x_m.to_bits()
            && pa.y_m.to_bits() == pb.y_m.to_bits()
            && pa.yaw_rad.to_bits() == pb.yaw_rad.to_bits()
        {
            d.identical += 1;
        }
        let pos = (pa.x_m - pb.x_m).hypot(pa.y_m - pb.y_m);
        let yaw = schemas::geometry::wrap_angle(pa.yaw_rad - pb.yaw_rad).abs();
        d.largest_position_m = d.largest_position_m.max(pos);
        d.largest_heading_rad = d.largest_heading_rad.max(yaw);
    }
    d
}

/// `estimates` on stdout as `lps replay` prints them: a table, or one JSON line each (the
/// estimate's fields beside the robot's id, as the line has always been).
pub fn print(estimates: &[Prediction], json: bool) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    if !json {
        writeln!(
            out,
            "robot  stamp_s       x_m        y_m        yaw_rad    σx_mm   σy_mm"
        )?;
    }
    for p in estimates {
        let e = &p.estimate;
        if json {
            let line = serde_json::json!({
                "robot": p.robot, "stamp_ns": e.stamp_ns, "pose": e.pose, "cov": e.cov,
            });
            writeln!(out, "{line}")?;
        } else {
            writeln!(
                out,
                "{:<6} {:<12.6} {:<10.5} {:<10.5} {:<10.5} {:<7.3} {:<7.3}",
                p.robot,
                e.stamp_ns as f64 * 1e-9,
                e.pose.x_m,
                e.pose.y_m,
                e.pose.yaw_rad,
                e.cov.xx.max(0.0).sqrt() * 1e3,
                e.cov.yy.max(0.0).sqrt() * 1e3
            )?;
        }
    }
    out.flush()
}
