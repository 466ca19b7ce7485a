//! `lps calibrate beacons`: every camera's pose from the robots' beacons, adjusted together
//! (`offline::beacons`, whose docs give the frames file), one or more cameras holding the world
//! frame. Every camera is written to `--out DIR/NAME.json` with a `calibration.extrinsics`
//! report. `--recording RUN.mcap` takes, instead of frames, the beacons the edges of a recorded
//! live run found. `--refine-intrinsics` estimates the cameras' intrinsics too and reports them
//! in `calibration.intrinsics`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use edge::detect::DetectConfig;
use fleet::selfcal::{AdjustOptions, Capture, RefineIntrinsics};
use offline::beacons::{self, FramesFile};
use schemas::beacon::BeaconRegistry;
use schemas::camera::Camera;

#[derive(Debug, Args)]
pub struct BeaconsArgs {
    /// The beacon registry (every robot's T design).
    #[arg(long, value_name = "BEACONS.json")]
    beacons: PathBuf,
    /// A camera file: with extrinsics (a start, a few centimetres and a degree off is enough)
    /// or with intrinsics only (placed from the robots other cameras see). Repeat for each.
    #[arg(long = "camera", value_name = "CAM.json", required = true)]
    cameras: Vec<PathBuf>,
    /// The camera (by name) whose pose holds the world frame. Repeat to fix several.
    #[arg(long = "fix", value_name = "NAME", required = true)]
    fix: Vec<String>,
    /// The frames file: one capture per line, CAM=IMAGE for each camera of that instant.
    #[arg(long, value_name = "FRAMES.txt", required_unless_present = "recording")]
    frames: Option<PathBuf>,
    /// A recording of a live run (`--record`) instead of frames: the beacons the edges found,
    /// each trigger instant a capture.
    #[arg(long, value_name = "RUN.mcap", conflicts_with = "frames")]
    recording: Option<PathBuf>,
    /// The directory to write every camera's file to (NAME.json).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Estimate the cameras' intrinsics too: fx, fy, cx, cy, k1, k2, p1, p2 (k3 is kept).
    /// `free` (the flag alone) the adjusted cameras', `all` the fixed ones' as well (their
    /// poses still hold the world frame). The T's must cover the image, and robots of two
    /// beacon heights or more determine every intrinsic: one height leaves the focal lengths
    /// and the principal point to the lens distortion. A camera whose views do not determine
    /// its intrinsics keeps them, and the command says why.
    #[arg(
        long,
        value_enum,
        value_name = "WHICH",
        num_args = 0..=1,
        require_equals = true,
        default_missing_value = "free"
    )]
    refine_intrinsics: Option<RefineArg>,
    #[command(flatten)]
    sensor: crate::detect_cmd::SensorArgs,
}

/// Which cameras `--refine-intrinsics` refines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum RefineArg {
    /// The adjusted (not fixed) cameras'.
    Free,
    /// Every camera's, the fixed ones' too.
    All,
}

pub fn run(args: BeaconsArgs) -> Result<ExitCode> {
    let registry = BeaconRegistry::load(&args.beacons)?;
    let cameras = beacons::load_cameras(&args.cameras)?;
    let fixed = beacons::fixed_cameras(&cameras, &args.fix)?;
    let (captures, source) = match (&args.frames, &args.recording) {
        (_, Some(rec)) => (recorded_captures(rec, &cameras, &registry)?, rec),
        (Some(frames), None) => {
            let file = FramesFile::read(frames, &cameras)?;
            let config = args.sensor.apply(DetectConfig::default())?;
            eprintln!(
                "{} captures, {} frames: finding the beacons",
                file.captures.len(),
                file.frames()
            );
            (file.captures(&cameras, &registry, &config)?, frames)
        }
        (None, None) => bail!("give --frames FRAMES.txt or --recording RUN.mcap"),
    };
    let views: usize = captures.iter().map(|c| c.views.len()).sum();
    eprintln!("{views} beacon views: adjusting");
    let options = AdjustOptions {
        refine_intrinsics: match args.refine_intrinsics {
            None => RefineIntrinsics::Held,
            Some(RefineArg::Free) => RefineIntrinsics::Free,
            Some(RefineArg::All) => RefineIntrinsics::All,
        },
    };
    let adj = beacons::adjust(&cameras, &registry, &fixed, &captures, &options)?;
    beacons::create_out_dir(&args.out)?;
    let summary = beacons::summary(&adj);
    for line in &summary.lines {
        println!("{line}");
    }
    for note in &summary.notes {
        eprintln!("{note}");
    }
    for index in 0..adj.cameras.len() {
        if let Some(path) = beacons::write_camera(&adj, index, &cameras, &fixed, source, &args.out)?
        {
            println!("wrote {}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The captures of a recording of a live run, the cameras not given left out (and named).
fn recorded_captures(
    path: &Path,
    cameras: &[Camera],
    registry: &BeaconRegistry,
) -> Result<Vec<Capture>> {
    // A split run (RUN.mcap for RUN_0000.mcap, ...) is read as one.
    let rec = viewers::replay::read_run(&[path.to_path_buf()])?;
    let others = beacons::other_cameras(&rec.steps, cameras);
    if !others.is_empty() {
        eprintln!(
            "observations of cameras not given with --camera left out: {}",
            others.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    let captures = beacons::recorded_captures(path, &rec.steps, cameras, registry)?;
    eprintln!(
        "{}: {} captures of {} cameras",
        path.display(),
        captures.len(),
        cameras.len()
    );
    Ok(captures)
}
