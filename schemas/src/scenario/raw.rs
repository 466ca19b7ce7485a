//! The scenario file as written (serde), before validation: what `toml` reads. Defaults are
//! the paper's where it gives one.

use serde::Deserialize;

use super::{PAPER_MAX_RANGE_M, SpotKind};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    pub(super) name: String,
    #[serde(default)]
    pub(super) description: String,
    #[serde(default)]
    pub(super) sim: RawSim,
    #[serde(default)]
    pub(super) sensor: RawSensor,
    #[serde(default)]
    pub(super) lighting: RawLighting,
    pub(super) map: RawMap,
    #[serde(default)]
    pub(super) cameras: Vec<RawCamera>,
    #[serde(default)]
    pub(super) robots: Vec<RawRobot>,
    #[serde(default)]
    pub(super) missions: Vec<RawMission>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawSim {
    pub(super) frame_rate_hz: f64,
    pub(super) exposure_s: f64,
    pub(super) seed: u64,
    pub(super) time_scale: f64,
    pub(super) control_rate_hz: f64,
    pub(super) physics_rate_hz: f64,
    pub(super) odometry_rate_hz: f64,
    pub(super) duration_s: Option<f64>,
    pub(super) max_range_m: f64,
    pub(super) trigger: super::Trigger,
}

impl Default for RawSim {
    fn default() -> Self {
        RawSim {
            // CCIR cameras (the XC-ST70CE) deliver 25 frames/s.
            frame_rate_hz: 25.0,
            exposure_s: 0.01,
            seed: 1,
            time_scale: 1.0,
            control_rate_hz: 20.0,
            physics_rate_hz: 200.0,
            odometry_rate_hz: 50.0,
            duration_s: None,
            max_range_m: PAPER_MAX_RANGE_M,
            trigger: super::Trigger::Shared,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawSensor {
    pub(super) read_noise_sigma: f64,
    pub(super) shot_noise_gain: f64,
    pub(super) blur_sigma_px: f64,
    pub(super) supersample: u32,
    pub(super) saturation: f64,
    pub(super) beacon_radiance: f64,
    pub(super) beacon_beam_exponent: f64,
}

impl Default for RawSensor {
    fn default() -> Self {
        RawSensor {
            read_noise_sigma: 1.5,
            shot_noise_gain: 0.25,
            blur_sigma_px: 0.6,
            supersample: 8,
            saturation: 255.0,
            beacon_radiance: 1200.0,
            beacon_beam_exponent: 1.0,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawLighting {
    pub(super) ambient: f64,
    pub(super) spots: Vec<RawSpot>,
}

impl Default for RawLighting {
    fn default() -> Self {
        RawLighting {
            ambient: 12.0,
            spots: Vec::new(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSpot {
    pub(super) kind: SpotKind,
    pub(super) centre: [f64; 3],
    #[serde(default = "up")]
    pub(super) normal: [f64; 3],
    pub(super) radius_m: f64,
    pub(super) level: f64,
}

fn up() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMap {
    pub(super) free_space: Vec<RawRegion>,
    #[serde(default)]
    pub(super) walls: Vec<RawWall>,
    #[serde(default)]
    pub(super) obstacles: Vec<RawObstacle>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRegion {
    pub(super) name: String,
    pub(super) polygon: Vec<[f64; 2]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawWall {
    pub(super) from: [f64; 2],
    pub(super) to: [f64; 2],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawObstacle {
    pub(super) name: String,
    pub(super) polygon: Vec<[f64; 2]>,
    pub(super) height_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawCamera {
    pub(super) name: String,
    /// A camera file (JSON or ROS YAML), relative to the scenario.
    pub(super) file: Option<String>,
    pub(super) width: Option<u32>,
    pub(super) height: Option<u32>,
    pub(super) fx: Option<f64>,
    pub(super) fy: Option<f64>,
    pub(super) cx: Option<f64>,
    pub(super) cy: Option<f64>,
    pub(super) distortion: Option<Vec<f64>>,
    pub(super) position: Option<[f64; 3]>,
    pub(super) look_at: Option<[f64; 3]>,
    pub(super) yaw_deg: Option<f64>,
    pub(super) pitch_deg: Option<f64>,
    #[serde(default)]
    pub(super) roll_deg: f64,
    /// false: the system is given the camera's intrinsics only (the fleet places it).
    pub(super) surveyed: Option<bool>,
    /// The camera turns about its optical centre during the run.
    pub(super) knock: Option<RawKnock>,
    /// On the shared trigger or free-running (`sim.trigger` when not given).
    pub(super) trigger: Option<super::Trigger>,
    /// A free camera's rate and phase.
    pub(super) frame_rate_hz: Option<f64>,
    pub(super) phase_s: Option<f64>,
    /// How the driver stamps, and the frames it drops.
    pub(super) stamp_latency_s: Option<f64>,
    pub(super) stamp_jitter_s: Option<f64>,
    pub(super) drop_rate: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawKnock {
    pub(super) at_s: f64,
    pub(super) deg: f64,
    pub(super) axis: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRobot {
    pub(super) id: String,
    pub(super) beacon: RawBeacon,
    pub(super) start: [f64; 3],
    pub(super) wheel_base_m: f64,
    pub(super) wheel_radius_m: f64,
    pub(super) max_speed_mps: f64,
    pub(super) max_accel_mps2: f64,
    #[serde(default)]
    pub(super) odometry: RawOdometry,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBeacon {
    pub(super) stem_m: f64,
    pub(super) half_bar_m: f64,
    #[serde(default = "beacon_height")]
    pub(super) height_m: f64,
    #[serde(default = "element_diameter")]
    pub(super) element_diameter_m: f64,
}

fn beacon_height() -> f64 {
    0.30
}

fn element_diameter() -> f64 {
    // Paper §2.1: 2 cm elements.
    0.02
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub(super) struct RawOdometry {
    pub(super) left_radius_error: f64,
    pub(super) right_radius_error: f64,
    pub(super) wheel_base_error: f64,
    pub(super) slip_sigma: f64,
    pub(super) slip_correlation_s: f64,
    pub(super) encoder_ticks_per_rev: u32,
    pub(super) encoder_noise_ticks: f64,
}

impl Default for RawOdometry {
    fn default() -> Self {
        RawOdometry {
            left_radius_error: 0.0,
            right_radius_error: 0.0,
            wheel_base_error: 0.0,
            slip_sigma: 0.0,
            slip_correlation_s: 0.5,
            encoder_ticks_per_rev: 2048,
            encoder_noise_ticks: 0.0,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawMission {
    pub(super) robot: String,
    pub(super) waypoints: Vec<[f64; 2]>,
    pub(super) final_heading_deg: Option<f64>,
    pub(super) speed_mps: Option<f64>,
    #[serde(default)]
    pub(super) start_s: f64,
}
