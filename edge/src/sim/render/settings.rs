//! The render settings: how a camera turns light into grey levels, and the scene's lighting.

use super::{SimError, Spot};

/// How a camera turns light into grey levels, and the scene's lighting.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    /// Background grey level (infrared ambient light through the camera's filter).
    pub ambient: f64,
    /// Read noise, grey levels (1σ).
    pub read_noise_sigma: f64,
    /// Shot noise gain, grey levels per electron: the shot noise variance of a pixel is
    /// `shot_noise_gain · signal` (grey levels²). 0 turns shot noise off.
    pub shot_noise_gain: f64,
    /// Optical blur, Gaussian σ in pixels (0: none beyond the pixel's own area).
    pub blur_sigma_px: f64,
    /// Exposure time, seconds (motion blur).
    pub exposure_s: f64,
    /// Samples per pixel along each axis over a disc's footprint (≥ 1).
    pub supersample: u32,
    /// The grey level at which the sensor saturates (full well); the output also clips at 255.
    pub saturation: f64,
    pub spots: Vec<Spot>,
}

impl Default for RenderSettings {
    /// An XC-ST70CE-like camera behind an IR filter: dark background, bright LEDs. The same
    /// values are the scenario file's defaults (`[sensor]`, `[lighting]`, `sim.exposure_s`:
    /// `deploy/scenarios/README.md`).
    fn default() -> Self {
        RenderSettings {
            ambient: 12.0,
            read_noise_sigma: 1.5,
            shot_noise_gain: 0.25,
            blur_sigma_px: 0.6,
            exposure_s: 0.01,
            supersample: 8,
            saturation: 255.0,
            spots: Vec::new(),
        }
    }
}

impl RenderSettings {
    /// Settings with no noise, no blur and no ambient light: the pure geometric image.
    pub fn noiseless() -> Self {
        RenderSettings {
            ambient: 0.0,
            read_noise_sigma: 0.0,
            shot_noise_gain: 0.0,
            blur_sigma_px: 0.0,
            exposure_s: 0.0,
            supersample: 8,
            saturation: 255.0,
            spots: Vec::new(),
        }
    }

    /// Check every setting, naming the first that is wrong.
    pub fn validate(&self) -> Result<(), SimError> {
        let checks = [
            ("ambient", self.ambient),
            ("read_noise_sigma", self.read_noise_sigma),
            ("shot_noise_gain", self.shot_noise_gain),
            ("blur_sigma_px", self.blur_sigma_px),
            ("exposure_s", self.exposure_s),
            ("saturation", self.saturation),
        ];
        for (name, value) in checks {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SimError::Setting {
                    field: name,
                    reason: format!("must be a finite number ≥ 0, not {value}"),
                });
            }
        }
        if !(1..=64).contains(&self.supersample) {
            return Err(SimError::Setting {
                field: "supersample",
                reason: format!("must be from 1 to 64, not {}", self.supersample),
            });
        }
        for (i, s) in self.spots.iter().enumerate() {
            let finite = s.centre_world.iter().all(|c| c.is_finite())
                && s.radius_m.is_finite()
                && s.level.is_finite();
            if !finite || s.radius_m <= 0.0 || s.level < 0.0 {
                return Err(SimError::Setting {
                    field: "spots",
                    reason: format!("spot {i} needs a finite centre, radius > 0 and level ≥ 0"),
                });
            }
        }
        Ok(())
    }
}
