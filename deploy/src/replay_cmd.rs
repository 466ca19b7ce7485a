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
        print_costs(&name, &viewers::replay::costs::costs(&rec)?)?;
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

/// The channels' costs as `lps replay --channels` prints them.
fn print_costs(name: &str, c: &viewers::replay::costs::Costs) -> std::io::Result<()> {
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
