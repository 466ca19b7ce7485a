//! `lps replay FILE.mcap... [--json] [--method ...] [--check | --channels]`: the fleet's core
//! run again on a recording's inputs (see `viewers::replay`), or what its channels cost.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use viewers::replay::{compare, read_run, replay};

use crate::roles_cmd::method_parser;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// A recording made with `--record` (`lps up`, `lps demo`); a split one as its parts, or
    /// as the name given to --record (FILE.mcap for FILE_0000.mcap, FILE_0001.mcap, ...).
    #[arg(required = true, value_name = "FILE.mcap")]
    pub files: Vec<PathBuf>,
    /// One JSON line per estimate instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Fuse the views this way instead of the recorded way ("what would the fleet have done").
    #[arg(long, value_parser = method_parser())]
    pub method: Option<fleet::localize::Method>,
    /// Print only how the replayed estimates differ from the recorded live ones; exit 1 if
    /// they are not the same.
    #[arg(long, conflicts_with = "channels")]
    pub check: bool,
    /// Print what each channel costs (messages, bytes, bytes compressed, per robot-hour)
    /// instead of replaying.
    #[arg(long)]
    pub channels: bool,
}

pub fn run(args: ReplayArgs) -> Result<ExitCode> {
    let rec = read_run(&args.files)?;
    let first = rec.files[0].clone();
    let name = match rec.files.len() {
        1 => first.display().to_string(),
        n => format!("{} (and {} parts after it)", first.display(), n - 1),
    };
    if args.channels {
        viewers::replay::costs::costs(&rec)?.print(&name)?;
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(cut) = &rec.truncated {
        eprintln!(
            "{name}: the recording ends early ({cut}): replaying the {} inputs before the cut",
            rec.steps.len()
        );
    }
    let replayed = replay(&rec, &first, args.method)?;
    if args.check {
        let d = compare(&rec.estimates, &replayed);
        println!(
            "{name}: {} fleet inputs; {} estimates live, {} replayed; {} compared, {} identical to the bit, {} misaligned; largest difference {:.3e} m, {:.3e} rad",
            rec.steps.len(),
            rec.estimates.len(),
            replayed.len(),
            d.compared,
            d.identical,
            d.misaligned,
            d.largest_position_m,
            d.largest_heading_rad
        );
        let same = d.identical == rec.estimates.len() && replayed.len() == rec.estimates.len();
        return Ok(if same {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        });
    }
    match viewers::replay::print(&replayed, args.json) {
        // A reader that stops early (`| head`) is not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {}
        other => other?,
    }
    Ok(ExitCode::SUCCESS)
}
