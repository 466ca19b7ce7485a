//! `--record FILE.mcap [--record-frames] [--record-split-mb MB] [--record-split-s S]
//! [--record-keep N] [--record-exclude TOPICS]...`, as `lps demo`, `lps up` and `lps fleet` take
//! them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use viewers::record::{Exclude, RecordTo, Split};

/// `--record FILE.mcap` and how.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// Record every LPS message and the fleet's inputs to this MCAP file (`lps replay` reads
    /// it). `lps fleet` records only with --scenario, and no --camera or --beacons beside it.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// With --record: the camera frames too (large: about 0.4 MB a frame before compression).
    #[arg(long, requires = "record")]
    pub record_frames: bool,
    /// With --record: split the recording into numbered files (FILE_0000.mcap, FILE_0001.mcap,
    /// ...), each a complete MCAP file; a new one once this one holds this many MB (10^6 bytes;
    /// up to one chunk, about a second, more). `lps replay FILE.mcap` reads them as one.
    #[arg(long, requires = "record", value_name = "MB")]
    pub record_split_mb: Option<f64>,
    /// With --record: split the recording into numbered files, a new one every this many
    /// seconds of the fleet's clock.
    #[arg(long, requires = "record", value_name = "SECONDS")]
    pub record_split_s: Option<f64>,
    /// With a split: keep only the newest N files, deleting the oldest as new ones open.
    #[arg(long, requires = "record", value_name = "N")]
    pub record_keep: Option<usize>,
    /// With --record: leave these channels out, as key expressions (`lps/sim/**`,
    /// `lps/robots/*/setpoint`; `/lps/robots`, `/lps/*/pose` for the Foxglove channels).
    /// Repeat for more. Leaving out `lps/fleet/inputs` leaves nothing to replay.
    #[arg(long, requires = "record", value_name = "TOPICS")]
    pub record_exclude: Vec<String>,
}

impl RecordArgs {
    /// Where to record a run of the scenario file `scenario` fused with `method`, if asked.
    pub fn to(&self, scenario: &Path, method: &str) -> Result<Option<RecordTo>> {
        let split = self.split()?;
        let Some(path) = self.record.as_deref() else {
            return Ok(None);
        };
        let exclude = Exclude::parse(&self.record_exclude).map_err(anyhow::Error::msg)?;
        let text =
            world::scenario_text(scenario).with_context(|| format!("{}", scenario.display()))?;
        let to = RecordTo::scenario_run(path, text, method, self.record_frames);
        Ok(Some(to.split(split, exclude)))
    }

    /// The split asked for, checked.
    fn split(&self) -> Result<Split> {
        let positive = |name: &str, v: Option<f64>| -> Result<Option<f64>> {
            match v {
                Some(x) if !(x.is_finite() && x > 0.0) => {
                    bail!("--{name} {x}: give a number above 0")
                }
                other => Ok(other),
            }
        };
        let mb = positive("record-split-mb", self.record_split_mb)?;
        let s = positive("record-split-s", self.record_split_s)?;
        let split = Split {
            max_bytes: mb.map(|mb| (mb * 1e6).round().max(1.0) as u64),
            max_span_ns: s.map(|s| (s * 1e9).round().max(1.0) as u64),
            keep: self.record_keep,
        };
        match self.record_keep {
            Some(0) => bail!("--record-keep 0: keep at least 1 file"),
            Some(n) if !split.splits() => {
                bail!("--record-keep {n} needs --record-split-mb or --record-split-s")
            }
            _ => Ok(split),
        }
    }
}
