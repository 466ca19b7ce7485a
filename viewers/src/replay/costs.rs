//! What each channel of a recording costs (`lps replay --channels`): its messages, their bytes
//! before compression, and after it as the recorder compresses (zstd at its default level, in
//! blocks of one chunk, 1 MiB), each channel compressed alone. Channels that differ only in a
//! robot's or a camera's name are counted together (`lps/robots/{robot}/setpoint`), and the
//! cost is given per robot-hour: the bytes over the scenario's robots and the recording's span.

use std::collections::BTreeMap;

use schemas::scenario::Scenario;

use super::{Recorded, ReplayError};

/// zstd's default level, as mcap's writer uses it (level 0).
const ZSTD_LEVEL: i32 = 0;
/// The recorder's chunk size before compression.
const BLOCK_BYTES: usize = 1 << 20;

/// One channel, or the channels of every robot or camera of one kind.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelCost {
    /// The topic, with `{robot}` and `{camera}` where a name stood.
    pub channel: String,
    pub messages: u64,
    /// Bytes of the messages before compression.
    pub bytes: u64,
    /// The same, zstd-compressed in blocks of a chunk.
    pub compressed_bytes: u64,
}

/// The costs, most costly first, and the robots and span (s) they are over.
#[derive(Debug, Clone, PartialEq)]
pub struct Costs {
    pub channels: Vec<ChannelCost>,
    pub robots: usize,
    pub span_s: f64,
    /// The recording's files' size on the disk.
    pub file_bytes: u64,
}

impl Costs {
    /// Compressed bytes per robot-hour of `c`.
    pub fn per_robot_hour(&self, c: &ChannelCost) -> f64 {
        let hours = self.span_s / 3600.0;
        if self.robots == 0 || hours <= 0.0 {
            return 0.0;
        }
        c.compressed_bytes as f64 / (self.robots as f64 * hours)
    }

    /// On stdout, as `lps replay --channels` prints them, the recording named `name`.
    pub fn print(&self, name: &str) -> std::io::Result<()> {
        let c = self;
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        writeln!(
            out,
            "{name}: {:.1} MB on the disk ({:.1} MB per robot-hour), {:.1} s, {} robots",
            c.file_bytes as f64 * 1e-6,
            c.file_bytes as f64 * 1e-6 / (c.robots.max(1) as f64 * c.span_s.max(1e-9) / 3600.0),
            c.span_s,
            c.robots
        )?;
        writeln!(
            out,
            "{:<36} {:>9} {:>10} {:>12} {:>15}",
            "channel", "messages", "MB", "MB zstd", "MB/robot-hour"
        )?;
        let (mut raw, mut zst, mut hourly) = (0, 0, 0.0);
        for ch in &c.channels {
            let per_hour = c.per_robot_hour(ch) * 1e-6;
            writeln!(
                out,
                "{:<36} {:>9} {:>10.3} {:>12.3} {:>15.2}",
                ch.channel,
                ch.messages,
                ch.bytes as f64 * 1e-6,
                ch.compressed_bytes as f64 * 1e-6,
                per_hour
            )?;
            raw += ch.bytes;
            zst += ch.compressed_bytes;
            hourly += per_hour;
        }
        writeln!(
            out,
            "{:<36} {:>9} {:>10.3} {:>12.3} {:>15.2}",
            "all",
            "",
            raw as f64 * 1e-6,
            zst as f64 * 1e-6,
            hourly
        )
    }
}

/// The name of `topic`'s group: each chunk that is one of `robots` or `cameras` replaced.
fn group(topic: &str, robots: &[String], cameras: &[String]) -> String {
    topic
        .split('/')
        .map(|c| {
            if robots.iter().any(|r| r == c) {
                "{robot}"
            } else if cameras.iter().any(|k| k == c) {
                "{camera}"
            } else {
                c
            }
        })
        .collect::<Vec<_>>()
        .join("/")
}

struct Group {
    messages: u64,
    bytes: u64,
    compressed: u64,
    block: Vec<u8>,
}

impl Group {
    fn compress(&mut self) -> std::io::Result<()> {
        if !self.block.is_empty() {
            self.compressed += zstd::bulk::compress(&self.block, ZSTD_LEVEL)?.len() as u64;
            self.block.clear();
        }
        Ok(())
    }
}

/// What each channel of `rec` costs (its files read again).
pub fn costs(rec: &Recorded) -> Result<Costs, ReplayError> {
    let scenario = Scenario::from_toml_str(
        std::path::Path::new("the recorded scenario"),
        &rec.info.scenario_toml,
    )
    .ok();
    let robots: Vec<String> = scenario
        .iter()
        .flat_map(|s| s.robots.iter().map(|r| r.id.clone()))
        .collect();
    let cameras: Vec<String> = scenario
        .iter()
        .flat_map(|s| s.cameras.iter().map(|c| c.name.clone()))
        .collect();
    let mut groups: BTreeMap<String, Group> = BTreeMap::new();
    let mut file_bytes = 0;
    for path in &rec.files {
        let name = path.display().to_string();
        let read_error = |message: String| ReplayError::Read {
            path: name.clone(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|e| read_error(e.to_string()))?;
        file_bytes += bytes.len() as u64;
        let options = enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic);
        let stream = mcap::MessageStream::new_with_options(&bytes, options)
            .map_err(|e| read_error(e.to_string()))?;
        // A file cut short: what is before the cut.
        for m in stream.map_while(Result::ok) {
            let g = groups
                .entry(group(&m.channel.topic, &robots, &cameras))
                .or_insert_with(|| Group {
                    messages: 0,
                    bytes: 0,
                    compressed: 0,
                    block: Vec::new(),
                });
            g.messages += 1;
            g.bytes += m.data.len() as u64;
            g.block.extend_from_slice(&m.data);
            if g.block.len() >= BLOCK_BYTES {
                g.compress()
                    .map_err(|e| read_error(format!("compressing: {e}")))?;
            }
        }
    }
    let mut channels = Vec::new();
    for (channel, mut g) in groups {
        g.compress().map_err(|e| ReplayError::Read {
            path: "lps replay --channels".to_string(),
            message: format!("compressing: {e}"),
        })?;
        channels.push(ChannelCost {
            channel,
            messages: g.messages,
            bytes: g.bytes,
            compressed_bytes: g.compressed,
        });
    }
    channels.sort_by_key(|c| std::cmp::Reverse(c.compressed_bytes));
    let span_s = rec
        .span_ns
        .map(|(a, b)| b.saturating_sub(a) as f64 * 1e-9)
        .unwrap_or(0.0);
    Ok(Costs {
        channels,
        robots: robots.len(),
        span_s,
        file_bytes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robots_and_cameras_are_counted_together() {
        let robots = ["r1".to_string(), "r2".to_string()];
        let cameras = ["C1".to_string()];
        assert_eq!(
            group("lps/robots/r2/setpoint", &robots, &cameras),
            "lps/robots/{robot}/setpoint"
        );
        assert_eq!(
            group("/lps/cameras/C1/image", &robots, &cameras),
            "/lps/cameras/{camera}/image"
        );
        assert_eq!(
            group("lps/fleet/inputs", &robots, &cameras),
            "lps/fleet/inputs"
        );
    }
}
