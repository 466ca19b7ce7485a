//! A recording in numbered parts (`--record-split-mb`, `--record-split-s`, `--record-keep`):
//! `RUN.mcap` becomes `RUN_0000.mcap`, `RUN_0001.mcap`, ..., each a complete MCAP file with the
//! `lps` metadata (its `run` and `part`), the scene and the schemas of its own channels, so that
//! a reader opens any one alone and `lps replay` reads the set as one run.
//!
//! A part is closed before the message that would take it past its size or its span: the size
//! as written to the disk, so a part may pass it by up to one chunk (1 MiB before compression,
//! about a second of the demo); the span on the recording's clock (the messages' log times).

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result, anyhow};

/// When to start a new part, and how many to keep.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Split {
    /// A part is closed once it holds this many bytes.
    pub max_bytes: Option<u64>,
    /// A part is closed once its messages span this long, ns of the recording's clock.
    pub max_span_ns: Option<u64>,
    /// Only the newest this many parts are kept: the oldest are deleted as new ones open.
    pub keep: Option<usize>,
}

impl Split {
    /// Whether the recording is split at all.
    pub fn splits(&self) -> bool {
        self.max_bytes.is_some() || self.max_span_ns.is_some()
    }
}

/// The stem and the extension (`mcap` when there is none) of `base`'s file name.
fn stem_and_ext(base: &Path) -> (String, String) {
    let stem = base
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = base
        .extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_else(|| "mcap".to_string());
    (stem, ext)
}

/// Part `index` of the split recording `base`: `run.mcap` → `run_0003.mcap`.
pub fn part_path(base: &Path, index: u32) -> PathBuf {
    let (stem, ext) = stem_and_ext(base);
    base.with_file_name(format!("{stem}_{index:04}.{ext}"))
}

/// The parts of the split recording `base` that are on the disk, in order.
pub fn parts_of(base: &Path) -> Vec<(u32, PathBuf)> {
    let dir = match base.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let (stem, ext) = stem_and_ext(base);
    if stem.is_empty() {
        return Vec::new();
    }
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut parts: Vec<(u32, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let index = name
                .strip_prefix(&stem)?
                .strip_prefix('_')?
                .strip_suffix(&ext)?
                .strip_suffix('.')?;
            if index.len() < 4 || !index.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            Some((index.parse().ok()?, base.with_file_name(name)))
        })
        .collect();
    parts.sort();
    parts
}

/// A file being written, whose size as written so far can be read while a writer owns it.
#[derive(Debug)]
pub struct Counted {
    out: BufWriter<File>,
    position: u64,
    written: Arc<AtomicU64>,
}

impl Counted {
    /// Create `path`; the returned counter follows the bytes written to it.
    pub fn create(path: &Path) -> Result<(Counted, Arc<AtomicU64>)> {
        let file = File::create(path).with_context(|| format!("--record {}", path.display()))?;
        let written = Arc::new(AtomicU64::new(0));
        let counted = Counted {
            out: BufWriter::new(file),
            position: 0,
            written: written.clone(),
        };
        Ok((counted, written))
    }
}

impl Write for Counted {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.out.write(buf)?;
        self.position += n as u64;
        self.written.fetch_max(self.position, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

impl Seek for Counted {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.position = self.out.seek(pos)?;
        Ok(self.position)
    }
}

/// Which parts are open, closed and removed, and when the open one is due to close.
#[derive(Debug)]
pub struct PartPlan {
    base: PathBuf,
    split: Split,
    /// The open part.
    pub index: u32,
    /// The log time of the open part's first message.
    started_ns: Option<u64>,
    written: Arc<AtomicU64>,
    /// Parts deleted past `keep`: the oldest.
    removed: u32,
}

impl PartPlan {
    /// The plan of a recording to `base` split by `split`; the parts an earlier run left
    /// there are deleted (a new recording replaces the old, as an unsplit one does).
    pub fn new(base: &Path, split: Split) -> Result<PartPlan> {
        if split.splits() {
            for (_, old) in parts_of(base) {
                std::fs::remove_file(&old).with_context(|| {
                    format!("--record: removing the old part {}", old.display())
                })?;
            }
        }
        Ok(PartPlan {
            base: base.to_path_buf(),
            split,
            index: 0,
            started_ns: None,
            written: Arc::new(AtomicU64::new(0)),
            removed: 0,
        })
    }

    /// The file of part `index` (the base itself when the recording is not split).
    pub fn path(&self, index: u32) -> PathBuf {
        if self.split.splits() {
            part_path(&self.base, index)
        } else {
            self.base.clone()
        }
    }

    /// Open part `index`'s file: the open part from now.
    pub fn open(&mut self, index: u32) -> Result<Counted> {
        let (file, written) = Counted::create(&self.path(index))?;
        self.index = index;
        self.written = written;
        self.started_ns = None;
        Ok(file)
    }

    /// Whether the open part is to be closed before a message logged at `log_ns`.
    pub fn due(&mut self, log_ns: u64) -> bool {
        let started = *self.started_ns.get_or_insert(log_ns);
        let by_size = self
            .split
            .max_bytes
            .is_some_and(|max| self.written.load(Ordering::Relaxed) >= max);
        let by_span = self
            .split
            .max_span_ns
            .is_some_and(|max| log_ns.saturating_sub(started) >= max);
        by_size || by_span
    }

    /// Delete the oldest parts beyond `keep` (the open one among the kept); how many went.
    pub fn prune(&mut self) -> Result<u32> {
        let Some(keep) = self.split.keep else {
            return Ok(0);
        };
        let mut gone = 0;
        while self.index + 1 - self.removed > keep.max(1) as u32 {
            let path = self.path(self.removed);
            std::fs::remove_file(&path)
                .map_err(|e| anyhow!("--record-keep: removing {}: {e}", path.display()))?;
            self.removed += 1;
            gone += 1;
        }
        Ok(gone)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn parts_are_named_after_the_base_and_found_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("run.mcap");
        assert_eq!(part_path(&base, 3), dir.path().join("run_0003.mcap"));
        for name in [
            "run_0010.mcap",
            "run_0002.mcap",
            "run_2.mcap",
            "runs_0001.mcap",
            "run_0001.txt",
        ] {
            std::fs::write(dir.path().join(name), b"").unwrap();
        }
        let found: Vec<u32> = parts_of(&base).into_iter().map(|(i, _)| i).collect();
        assert_eq!(found, [2, 10]);
    }

    #[test]
    fn keep_deletes_the_oldest_and_never_the_open_part() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("run.mcap");
        let split = Split {
            max_span_ns: Some(10),
            keep: Some(2),
            ..Split::default()
        };
        let mut plan = PartPlan::new(&base, split).unwrap();
        drop(plan.open(0).unwrap());
        assert!(!plan.due(100));
        assert!(!plan.due(109));
        assert!(plan.due(110));
        for index in 1..5 {
            drop(plan.open(index).unwrap());
            plan.prune().unwrap();
        }
        let left: Vec<u32> = parts_of(&base).into_iter().map(|(i, _)| i).collect();
        assert_eq!(left, [3, 4]);
        // A new recording to the same base replaces the old parts.
        PartPlan::new(&base, split).unwrap();
        assert!(parts_of(&base).is_empty());
    }
}
