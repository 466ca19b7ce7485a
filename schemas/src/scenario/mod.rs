//! Scenario files (`deploy/scenarios/*.toml`): the simulated world every part reads. The fleet
//! reads its map and missions, edges their cameras, lighting and sensor settings, robot agents
//! their robots. `deploy/scenarios/README.md` documents every field.
//!
//! Frames and units: world frame of docs/DESIGN.md (metres, Z up, yaw from +X counter-clockwise).
//! Angles in files are degrees (`*_deg`), converted to radians here; times in seconds.
//!
//! Errors name the file, the line and the field (`robots[1].wheel_base_m`): syntax and type
//! errors come from `toml` with their span and path; checks after parsing (a negative wheel
//! base, a mission for an unknown robot) look their field's line up in the text.
//!
//! Modules by subject: `settings`, `map`, `robots` and `visibility` hold the validated world;
//! the file as written (`raw`), its text (`source`) and the validation steps (`build`,
//! `cameras`, `checks`) turn a file into it. Their items are re-exported here.

use std::path::{Path, PathBuf};

use crate::beacon::BeaconRegistry;
use crate::camera::Camera;

mod build;
mod cameras;
mod checks;
mod map;
mod raw;
mod robots;
mod settings;
mod source;
mod timing;
mod visibility;

pub use cameras::pose_from_angles;
pub use map::{Map, Obstacle, Region};
pub use robots::{MissionSpec, OdometryErrorModel, RobotSpec};
pub use settings::{LightSpot, Lighting, SensorSettings, SimSettings, SpotKind};
pub use timing::{CameraTiming, Trigger};
pub use visibility::camera_sees;

/// The paper's limit on the camera-to-beacon distance for the four-element T (§2.1: "the
/// maximum permissible distance between the cameras and the robot is 8 meters").
pub const PAPER_MAX_RANGE_M: f64 = 8.0;

/// An error in a scenario file: the file, the line (1-based) when known, the field, the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("{path}: cannot read the scenario: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("{}:{}: field `{field}` {reason}", path.display(), line.map(|l| l.to_string()).unwrap_or_else(|| "?".into()))]
    Field {
        path: PathBuf,
        line: Option<usize>,
        field: String,
        reason: String,
    },
}

impl ScenarioError {
    pub fn field(&self) -> Option<&str> {
        match self {
            ScenarioError::Field { field, .. } => Some(field),
            ScenarioError::Read { .. } => None,
        }
    }

    pub fn line(&self) -> Option<usize> {
        match self {
            ScenarioError::Field { line, .. } => *line,
            ScenarioError::Read { .. } => None,
        }
    }
}

/// A camera turned about its optical centre at a sim time: what a knock does to a wall camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraKnock {
    pub camera: String,
    /// Sim seconds from the run's start.
    pub at_s: f64,
    /// The turn, a rotation about a world axis through the optical centre.
    pub world_turn: nalgebra::Rotation3<f64>,
}

impl CameraKnock {
    /// The camera after the knock (`camera` before it).
    pub fn knocked(&self, camera: &Camera) -> Camera {
        camera.moved(&nalgebra::Vector3::zeros(), &self.world_turn)
    }
}

impl Scenario {
    /// The camera files the system is given: the scenario's cameras, without extrinsics for
    /// the unsurveyed ones.
    pub fn system_cameras(&self) -> Vec<Camera> {
        self.cameras
            .iter()
            .map(|c| {
                let mut c = c.clone();
                if self
                    .unsurveyed
                    .iter()
                    .any(|u| u.eq_ignore_ascii_case(&c.name))
                {
                    c.camera_from_world = None;
                }
                c
            })
            .collect()
    }
}

/// A loaded, validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub sim: SimSettings,
    pub sensor: SensorSettings,
    pub lighting: Lighting,
    pub map: Map,
    /// Placed cameras (each has extrinsics): where the simulation mounts them.
    pub cameras: Vec<Camera>,
    /// Cameras whose pose the system is not told (`surveyed = false`): their edges and the
    /// fleet get their intrinsics only, and the fleet places them from the robots.
    pub unsurveyed: Vec<String>,
    /// Cameras the simulation turns during the run (`knock`), which the system is not told.
    pub knocks: Vec<CameraKnock>,
    /// When each camera captures and how it stamps, in the order of `cameras`.
    pub timings: Vec<CameraTiming>,
    pub robots: Vec<RobotSpec>,
    pub missions: Vec<MissionSpec>,
}

impl Scenario {
    /// Load and validate a scenario file. Camera files it names are read relative to it.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Read {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Scenario::from_toml_str(path, &text)
    }

    /// Parse and validate a scenario's text; `path` names it in errors and anchors relative
    /// camera file paths.
    pub fn from_toml_str(path: &Path, text: &str) -> Result<Scenario, ScenarioError> {
        let source = source::ScenarioText { path, text };
        build::scenario(&source, source.parse()?)
    }

    pub fn robot(&self, id: &str) -> Option<&RobotSpec> {
        self.robots.iter().find(|r| r.id == id)
    }

    pub fn camera(&self, name: &str) -> Option<&Camera> {
        self.cameras
            .iter()
            .find(|c| c.name.eq_ignore_ascii_case(name))
    }

    /// The beacon registry of the scenario's robots.
    pub fn beacon_registry(&self) -> BeaconRegistry {
        BeaconRegistry {
            designs: self.robots.iter().map(|r| r.beacon.clone()).collect(),
        }
    }

    /// When camera `name` captures and how it stamps (the shared trigger for a camera the
    /// scenario does not have).
    pub fn timing(&self, name: &str) -> CameraTiming {
        self.cameras
            .iter()
            .position(|c| c.name.eq_ignore_ascii_case(name))
            .and_then(|i| self.timings.get(i).copied())
            .unwrap_or_else(|| CameraTiming::shared(&self.sim))
    }

    /// The shared trigger's period, nanoseconds.
    pub fn frame_period_ns(&self) -> u64 {
        (1e9 / self.sim.frame_rate_hz).round() as u64
    }

    /// The noise seed of a camera or robot `name` of the simulated world: the scenario's seed
    /// mixed with a hash of the name ([`name_hash`]), so that each draws its own numbers and
    /// draws the same alone as with others.
    pub fn seed_of(&self, name: &str) -> u64 {
        self.sim.seed ^ name_hash(name)
    }
}

/// FNV-1a's shape (its offset basis, xor then multiply), but with the multiplier
/// 0x1000_0000_01b3 where FNV's 64-bit prime is 0x100_0000_01b3: not FNV-1a's values. Every
/// simulated camera's and robot's seed has come from it, so the scenarios' runs (and the
/// figures measured on them) stay as they were.
fn name_hash(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x1000_0000_01b3)
    })
}

#[cfg(test)]
mod seed_tests {
    use super::name_hash;

    #[test]
    fn names_draw_their_own_seeds_and_the_seeds_stay_as_they_were() {
        assert_ne!(name_hash("C1"), name_hash("C2"));
        assert_eq!(name_hash(""), 0xcbf2_9ce4_8422_2325);
        // The value every earlier run drew for "a" (FNV-1a's would be 0xaf63_dc4c_8601_ec8c).
        assert_eq!(name_hash("a"), 0xaf74_d84c_8601_ec8c);
    }
}
