//! `lps camera check FILE`: validate a camera file and say what it describes.
//! `lps camera noise IMAGE...`: the sensor's read noise and shot-noise gain from pairs of flat
//! fields (photon transfer). Both in `offline::camera`.
//! `lps camera list`: the cameras GStreamer's device monitor finds, with their formats (a build
//! with the `gstreamer` feature).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;
use offline::camera;

#[derive(Debug, Subcommand)]
pub enum CameraCommand {
    /// Validate a camera file (JSON, or ROS camera_info YAML) and print its focal lengths, field
    /// of view and the world position of its optical centre.
    Check {
        /// The camera file.
        file: PathBuf,
    },
    /// The sensor's read noise and shot-noise gain (grey levels per electron, for
    /// `--shot-noise-gain`) from flat fields: two frames at each of three or more exposures,
    /// given pair by pair (A1 A2 B1 B2 ...), of an even, featureless surface or the lens behind
    /// a diffuser, 8-bit grey.
    Noise {
        /// The sensor's black level, grey levels (what a frame reads with no light).
        #[arg(long, default_value_t = 0.0)]
        black_level: f64,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
        /// Flat-field frames, two per exposure, pair by pair.
        #[arg(required = true)]
        images: Vec<PathBuf>,
    },
    /// The cameras GStreamer's device monitor finds (Video/Source: V4L2, libcamera, ...), with
    /// the formats each gives: what `lps edge --source gst:...` can open.
    List,
}

pub fn run(cmd: CameraCommand) -> Result<ExitCode> {
    match cmd {
        CameraCommand::Check { file } => {
            print!("{}", camera::check(&file)?);
            Ok(ExitCode::SUCCESS)
        }
        CameraCommand::Noise {
            black_level,
            json,
            images,
        } => noise(&images, black_level, json),
        CameraCommand::List => list(),
    }
}

#[cfg(feature = "gstreamer")]
fn list() -> Result<ExitCode> {
    let found = edge::source::gst::list_cameras()?;
    print!("{}", describe_cameras(&found));
    Ok(ExitCode::SUCCESS)
}

#[cfg(not(feature = "gstreamer"))]
fn list() -> Result<ExitCode> {
    anyhow::bail!("lps camera list: built without GStreamer: rebuild with --features gstreamer")
}

/// The cameras found, each with its properties and formats; or that there are none.
#[cfg(feature = "gstreamer")]
fn describe_cameras(found: &[edge::source::gst::FoundCamera]) -> String {
    if found.is_empty() {
        return "no camera found by GStreamer's device monitor (Video/Source)\n".into();
    }
    let mut s = String::new();
    for c in found {
        s += &format!("{} ({})\n", c.name, c.class);
        if let Some(src) = &c.source {
            s += &format!("  source element: {src}\n");
        }
        for p in &c.properties {
            s += &format!("  {p}\n");
        }
        if c.formats.is_empty() {
            s += "  formats: none given\n";
        } else {
            s += "  formats:\n";
            for f in &c.formats {
                s += &format!("    {f}\n");
            }
        }
    }
    s
}

fn noise(images: &[PathBuf], black_level: f64, as_json: bool) -> Result<ExitCode> {
    camera::check_flats(images, black_level)?;
    let mut stats = Vec::new();
    for (k, pair) in images.chunks_exact(2).enumerate() {
        let s = camera::flat_pair(k, &pair[0], &pair[1], black_level)?;
        eprintln!(
            "pair {} ({}, {}): mean {:.2}, variance {:.3} grey levels², {:.2} % clipped",
            k + 1,
            pair[0].display(),
            pair[1].display(),
            s.mean,
            s.variance,
            s.clipped_fraction * 100.0
        );
        stats.push(s);
    }
    let p = camera::noise(&stats)?;
    for &i in &p.clipped {
        if let Some(s) = stats.get(i) {
            eprintln!(
                "pair {}: left out: {:.2} % of its pixels clipped at 0 or 255",
                i + 1,
                s.clipped_fraction * 100.0
            );
        }
    }
    if as_json {
        println!("{}", camera::noise_json(&p, black_level));
    } else {
        println!("{}", camera::describe_noise(&p));
    }
    Ok(ExitCode::SUCCESS)
}
