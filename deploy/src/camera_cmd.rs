//! `lps camera check FILE`: validate a camera file and say what it describes.
//! `lps camera noise IMAGE...`: the sensor's read noise and shot-noise gain from pairs of flat
//! fields (photon transfer, `edge::photon`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use edge::photon::{PairStats, pair_stats, photon_transfer};
use schemas::camera::Camera;
use serde_json::json;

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
}

pub fn run(cmd: CameraCommand) -> Result<ExitCode> {
    match cmd {
        CameraCommand::Check { file } => {
            let camera = Camera::load(&file)?;
            print!("{}", describe(&camera)?);
            Ok(ExitCode::SUCCESS)
        }
        CameraCommand::Noise {
            black_level,
            json,
            images,
        } => noise(&images, black_level, json),
    }
}

fn noise(images: &[PathBuf], black_level: f64, as_json: bool) -> Result<ExitCode> {
    if !images.len().is_multiple_of(2) {
        bail!(
            "{} images: flats come in pairs, two frames per exposure (A1 A2 B1 B2 ...)",
            images.len()
        );
    }
    if !black_level.is_finite() {
        bail!("--black-level must be a finite number of grey levels, not {black_level}");
    }
    let read = |path: &PathBuf| -> Result<image::GrayImage> {
        Ok(image::open(path)
            .with_context(|| format!("{}: cannot read the image", path.display()))?
            .to_luma8())
    };
    let mut stats: Vec<PairStats> = Vec::new();
    for (k, pair) in images.chunks_exact(2).enumerate() {
        let (a, b) = (read(&pair[0])?, read(&pair[1])?);
        if a.dimensions() != b.dimensions() {
            bail!(
                "{} is {}×{} px but {} is {}×{} px: the two frames of a pair come from one camera",
                pair[0].display(),
                a.width(),
                a.height(),
                pair[1].display(),
                b.width(),
                b.height()
            );
        }
        let s = pair_stats(k, a.as_raw(), b.as_raw(), black_level)?;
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
    let p = photon_transfer(&stats)?;
    for &i in &p.clipped {
        eprintln!(
            "pair {}: left out: {:.2} % of its pixels clipped at 0 or 255",
            i + 1,
            stats[i].clipped_fraction * 100.0
        );
    }
    if as_json {
        println!(
            "{}",
            json!({
                "shot_noise_gain": p.gain, "shot_noise_gain_sd": p.gain_sd,
                "read_noise": p.read_noise, "read_noise_sd": p.read_noise_sd,
                "pairs_used": p.used.len(), "pairs_clipped": p.clipped.len(),
                "black_level": black_level,
            })
        );
    } else {
        println!(
            "shot-noise gain {:.4} ± {:.4} grey levels per electron (--shot-noise-gain {:.4})
             read noise {:.3} ± {:.3} grey levels (quantisation taken out)
             from {} pairs of flats",
            p.gain,
            p.gain_sd,
            p.gain,
            p.read_noise,
            p.read_noise_sd,
            p.used.len()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn describe(camera: &Camera) -> Result<String> {
    let i = &camera.intrinsics;
    let d = &i.distortion;
    let (h, v, diag) = camera.field_of_view_rad()?;
    let mut s = format!(
        "camera {}: {}×{} px\n\
         focal length   fx = {:.3} px, fy = {:.3} px\n\
         principal pt   u0 = {:.3} px, v0 = {:.3} px\n\
         distortion     k1 = {}, k2 = {}, p1 = {}, p2 = {}, k3 = {}\n\
         field of view  {:.2}° horizontal, {:.2}° vertical, {:.2}° diagonal\n",
        camera.name,
        camera.width,
        camera.height,
        i.fx,
        i.fy,
        i.cx,
        i.cy,
        d.k1,
        d.k2,
        d.p1,
        d.p2,
        d.k3,
        h.to_degrees(),
        v.to_degrees(),
        diag.to_degrees()
    );
    match camera.centre_in_world() {
        Ok(c) => {
            s += &format!(
                "optical centre ({:.4}, {:.4}, {:.4}) m in the world\n",
                c.x, c.y, c.z
            )
        }
        Err(_) => s += "extrinsics     none (intrinsics only)\n",
    }
    Ok(s)
}
