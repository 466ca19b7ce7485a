//! `lps detect`: find and tag the beacons in grey images (paper §3) and print what was found,
//! as a short summary or one JSON object per image.
//!
//! Images: 8- or 16-bit grey PNG or PGM (16-bit data is detected at full precision); colour is
//! converted to luma. Pixels (u, v) raw, OpenCV convention. An image that cannot be read, or
//! whose size disagrees with the camera file, is reported on stderr naming it; the others are
//! still processed and the exit code is 1.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use edge::detect::{BlobStats, DetectConfig, DetectionResult, FrameView, detect_beacons};
use image::DynamicImage;
use schemas::beacon::{BeaconRegistry, Element};
use schemas::camera::Camera;
use serde_json::{Value, json};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// Background-relative threshold and intensity-weighted centroids (most accurate).
    Default,
    /// The paper's pipeline: Prewitt + Otsu, bounding-box centroids.
    Paper,
}

/// The camera sensor's noise, for the centroids' covariances.
#[derive(Debug, Clone, Args)]
pub struct SensorArgs {
    /// The sensor's shot-noise gain, grey levels per photo-electron: a pixel w grey levels
    /// above the background has noise variance σ² + gain·w. Measure it from a flat field
    /// (variance against mean); 0 = uniform noise. Default: the simulated camera's 0.25.
    #[arg(long, value_name = "GAIN")]
    pub shot_noise_gain: Option<f64>,
}

impl SensorArgs {
    /// `config` with the sensor's gain, if one was given.
    pub fn apply(&self, mut config: DetectConfig) -> Result<DetectConfig> {
        if let Some(g) = self.shot_noise_gain {
            if !(g.is_finite() && g >= 0.0) {
                bail!("--shot-noise-gain must be a finite number ≥ 0, not {g}");
            }
            config.blobs.shot_noise_gain = g;
        }
        Ok(config)
    }
}

#[derive(Debug, Args)]
pub struct DetectArgs {
    /// The beacon registry (JSON).
    #[arg(long)]
    beacons: PathBuf,
    /// The camera file: with extrinsics, robots are named by their metric T.
    #[arg(long)]
    camera: Option<PathBuf>,
    /// Which pipeline.
    #[arg(long, value_enum, default_value_t = MethodArg::Default)]
    method: MethodArg,
    /// One JSON object per image, one per line.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    sensor: SensorArgs,
    /// Grey images (PNG or PGM, 8 or 16 bits).
    #[arg(required = true)]
    images: Vec<PathBuf>,
}

pub fn run(args: DetectArgs) -> Result<ExitCode> {
    let registry = BeaconRegistry::load(&args.beacons)?;
    let camera = match &args.camera {
        Some(p) => Some(Camera::load(p)?),
        None => None,
    };
    let config = args.sensor.apply(match args.method {
        MethodArg::Default => DetectConfig::default(),
        MethodArg::Paper => DetectConfig::paper(),
    })?;
    let mut failed = 0;
    for path in &args.images {
        match detect_file(path, &registry, camera.as_ref(), &config) {
            Ok(result) => {
                if args.json {
                    println!("{}", to_json(path, &result));
                } else {
                    print!("{}", summary(path, &result));
                }
            }
            Err(e) => {
                failed += 1;
                eprintln!("error: {}: {e:#}", path.display());
            }
        }
    }
    if failed > 0 {
        eprintln!("{failed} of {} images failed", args.images.len());
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

fn detect_file(
    path: &Path,
    registry: &BeaconRegistry,
    camera: Option<&Camera>,
    config: &DetectConfig,
) -> Result<DetectionResult> {
    let img = image::ImageReader::open(path)
        .context("cannot open")?
        .with_guessed_format()
        .context("cannot read")?
        .decode()
        .context("not a readable PNG or PGM image")?;
    if let Some(cam) = camera
        && (cam.width != img.width() || cam.height != img.height())
    {
        bail!(
            "the image is {}×{} px but camera {} is {}×{} px",
            img.width(),
            img.height(),
            cam.name,
            cam.width,
            cam.height
        );
    }
    let result = match img {
        DynamicImage::ImageLuma8(g) => {
            detect_beacons(&FrameView::from(&g), registry, camera, &[], config)?
        }
        DynamicImage::ImageLuma16(g) => {
            detect_beacons(&FrameView::from(&g), registry, camera, &[], config)?
        }
        other if is_16_bit(&other) => {
            let g = other.to_luma16();
            detect_beacons(&FrameView::from(&g), registry, camera, &[], config)?
        }
        other => {
            let g = other.to_luma8();
            detect_beacons(&FrameView::from(&g), registry, camera, &[], config)?
        }
    };
    Ok(result)
}

fn is_16_bit(img: &DynamicImage) -> bool {
    matches!(
        img,
        DynamicImage::ImageLumaA16(_) | DynamicImage::ImageRgb16(_) | DynamicImage::ImageRgba16(_)
    )
}

/// Rounded to 1e-4 px: the JSON stays readable and loses nothing measurable.
fn r4(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

fn blob_json(b: &BlobStats) -> Value {
    let ecc = b.shape.map_or(b.moment_eccentricity, |s| s.eccentricity);
    json!({
        "u": r4(b.centroid.x),
        "v": r4(b.centroid.y),
        "area_px": b.area_px,
        "eccentricity": r4(ecc),
        "algebraic_distance_px": b.shape.map(|s| r4(s.algebraic_distance_px)),
        "perimeter_ratio": b.shape.map(|s| r4(s.perimeter_ratio)),
    })
}

/// The `--json` line of one image.
pub fn to_json(path: &Path, result: &DetectionResult) -> Value {
    let beacons: Vec<Value> = result
        .beacons
        .iter()
        .map(|b| {
            let mut elements = serde_json::Map::new();
            for e in Element::ALL {
                let el = &b.elements[e.index()];
                elements.insert(
                    e.name().to_string(),
                    json!({"u": r4(el.centroid.x), "v": r4(el.centroid.y), "sigma_px": r4(el.sigma_px())}),
                );
            }
            json!({"robot": b.robot, "score": r4(b.score), "elements": elements})
        })
        .collect();
    json!({
        "image": path.display().to_string(),
        "beacons": beacons,
        "blobs": result.blobs.iter().map(blob_json).collect::<Vec<_>>(),
    })
}

fn summary(path: &Path, result: &DetectionResult) -> String {
    let mut s = format!(
        "{}: {} beacon{}, {} unassigned blob{}\n",
        path.display(),
        result.beacons.len(),
        if result.beacons.len() == 1 { "" } else { "s" },
        result.blobs.len(),
        if result.blobs.len() == 1 { "" } else { "s" },
    );
    for b in &result.beacons {
        let c = &b.elements[Element::C.index()];
        s += &format!(
            "  {:<8} score {:.2}  C at ({:.2}, {:.2}) px ± {:.3} px\n",
            b.robot.as_deref().unwrap_or("(unknown)"),
            b.score,
            c.centroid.x,
            c.centroid.y,
            c.sigma_px()
        );
    }
    s
}
