//! The simulation settings of a scenario: timing and seed, the camera sensor model, lighting.

use nalgebra::{Point3, UnitVector3};
use serde::Deserialize;

/// Simulation timing and seed.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    /// Rate of the shared trigger, Hz (and a free camera's when it gives none).
    pub frame_rate_hz: f64,
    /// Whether the cameras are on the shared trigger or free-running, unless a camera says.
    pub trigger: super::Trigger,
    /// Camera exposure, seconds (centred on the trigger time).
    pub exposure_s: f64,
    /// Seed of every random process (noise, slip); a run is reproducible from it.
    pub seed: u64,
    /// Sim seconds per wall second (1 real time, 10 ten times faster).
    pub time_scale: f64,
    /// Rate of the fleet's guidance (setpoints), Hz.
    pub control_rate_hz: f64,
    /// Integration rate of the simulated robots, Hz (≥ 200).
    pub physics_rate_hz: f64,
    /// Rate of the robots' odometry messages, Hz.
    pub odometry_rate_hz: f64,
    /// How long a run lasts, seconds (`None`: until the missions end).
    pub duration_s: Option<f64>,
    /// Farthest a camera sees a beacon, metres (coverage and rendering).
    pub max_range_m: f64,
}

/// Sensor model shared by every simulated camera.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSettings {
    pub read_noise_sigma: f64,
    pub shot_noise_gain: f64,
    pub blur_sigma_px: f64,
    pub supersample: u32,
    pub saturation: f64,
    /// Grey levels of a beacon LED seen face-on (before the 255 clip).
    pub beacon_radiance: f64,
    /// LED beam: radiance ∝ cos(θ)^beam_exponent.
    pub beacon_beam_exponent: f64,
}

/// Ambient level and bright spots.
#[derive(Debug, Clone, PartialEq)]
pub struct Lighting {
    /// Background grey level through the cameras' IR filter.
    pub ambient: f64,
    pub spots: Vec<LightSpot>,
}

/// What a bright spot is (informative: all are soft luminous patches).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpotKind {
    Window,
    Lamp,
    FloorReflection,
}

/// A soft bright patch in the world: radiance `level · exp(−ρ²/2r²)` in its plane.
#[derive(Debug, Clone, PartialEq)]
pub struct LightSpot {
    pub kind: SpotKind,
    pub centre: Point3<f64>,
    pub normal: UnitVector3<f64>,
    pub radius_m: f64,
    pub level: f64,
}
