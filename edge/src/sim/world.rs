//! A scenario's simulated cameras: the frames every camera captures on one trigger, of the
//! robots at their ground-truth poses (`lps/sim/truth/{id}`), with occlusion by walls.
//!
//! All cameras capture on one trigger (the paper syncs them with a master camera): frame `seq`
//! is exposed around sim time `seq · period` (period = 1 / `sim.frame_rate_hz`). A frame's noise
//! is seeded from the scenario seed, the camera and the frame number, so the same scenario
//! gives the same frames.
//!
//! Frames and units: world metres; poses as docs/DESIGN.md; time `u64` ns of sim time.

use std::collections::BTreeMap;

use image::GrayImage;
use schemas::messages::{Pose2, SimTruth};
use schemas::scenario::Scenario;

use super::render::{Disc, RenderSettings, SimCamera, SimError, Spot, beacon_discs};

/// A robot as a camera sees it: where its beacon is and how it moves (motion blur).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotView {
    pub pose: Pose2,
    pub v_mps: f64,
    pub omega_rad_s: f64,
}

/// Errors of the simulated world.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    #[error("no camera {0:?} in the scenario")]
    UnknownCamera(String),
    #[error("no robot {0:?} in the scenario")]
    UnknownRobot(String),
    #[error(transparent)]
    Render(#[from] SimError),
}

/// The render settings a scenario gives its cameras (sensor, exposure, lighting).
pub fn render_settings(scenario: &Scenario) -> RenderSettings {
    let s = &scenario.sensor;
    RenderSettings {
        ambient: scenario.lighting.ambient,
        read_noise_sigma: s.read_noise_sigma,
        shot_noise_gain: s.shot_noise_gain,
        blur_sigma_px: s.blur_sigma_px,
        exposure_s: scenario.sim.exposure_s,
        supersample: s.supersample,
        saturation: s.saturation,
        spots: scenario
            .lighting
            .spots
            .iter()
            .map(|l| Spot {
                centre_world: l.centre,
                normal_world: l.normal,
                radius_m: l.radius_m,
                level: l.level,
            })
            .collect(),
    }
}

/// A spot lies on a wall or the floor: it is in sight when a point just off it, on either
/// side, is ([`SPOT_OFFSET_M`]).
fn spot_in_sight(scenario: &Scenario, camera: &nalgebra::Point3<f64>, spot: &Spot) -> bool {
    let off = spot.normal_world.into_inner() * SPOT_OFFSET_M;
    [spot.centre_world + off, spot.centre_world - off]
        .iter()
        .any(|p| scenario.map.line_of_sight(camera, p))
}

/// How far off its surface a spot's line of sight is tested (metres): clear of the wall it is
/// on, well within the room it shines into.
const SPOT_OFFSET_M: f64 = 0.05;

/// Every camera of a scenario, ready to render.
#[derive(Debug, Clone)]
pub struct SimWorld {
    scenario: Scenario,
    cameras: Vec<SimCamera>,
}

impl SimWorld {
    /// Every camera of the scenario with its lighting: each camera gets the spots it has a
    /// line of sight to (walls hide a window in another room).
    pub fn new(scenario: &Scenario) -> Result<SimWorld, WorldError> {
        let settings = render_settings(scenario);
        let mut cameras = Vec::with_capacity(scenario.cameras.len());
        for camera in &scenario.cameras {
            let centre = camera
                .centre_in_world()
                .map_err(|source| SimError::Camera {
                    camera: camera.name.clone(),
                    source,
                })?;
            let mut own = settings.clone();
            own.spots
                .retain(|spot| spot_in_sight(scenario, &centre, spot));
            cameras.push(SimCamera::new(camera, &own)?);
        }
        Ok(SimWorld {
            scenario: scenario.clone(),
            cameras,
        })
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn cameras(&self) -> &[SimCamera] {
        &self.cameras
    }

    /// The index of a camera by name (case-insensitive).
    pub fn camera_index(&self, name: &str) -> Result<usize, WorldError> {
        self.scenario
            .cameras
            .iter()
            .position(|c| c.name.eq_ignore_ascii_case(name))
            .ok_or_else(|| WorldError::UnknownCamera(name.to_string()))
    }

    /// Trigger period, ns.
    pub fn frame_period_ns(&self) -> u64 {
        self.scenario.frame_period_ns().max(1)
    }

    /// Capture time of frame `seq`, ns.
    pub fn trigger_time_ns(&self, seq: u64) -> u64 {
        seq.saturating_mul(self.frame_period_ns())
    }

    /// The last frame triggered at or before sim time `t_ns`.
    pub fn frame_at(&self, t_ns: u64) -> u64 {
        t_ns / self.frame_period_ns()
    }

    /// Every robot standing at its start pose.
    pub fn start_views(&self) -> Vec<(String, RobotView)> {
        self.scenario
            .robots
            .iter()
            .map(|r| {
                (
                    r.id.clone(),
                    RobotView {
                        pose: r.start,
                        v_mps: 0.0,
                        omega_rad_s: 0.0,
                    },
                )
            })
            .collect()
    }

    /// A robot's view from its ground-truth message (turn rate from the wheel speeds and the
    /// robot's nominal wheel base; it only shapes the motion blur).
    pub fn view_from_truth(&self, truth: &SimTruth) -> Result<RobotView, WorldError> {
        let spec = self
            .scenario
            .robot(&truth.robot)
            .ok_or_else(|| WorldError::UnknownRobot(truth.robot.clone()))?;
        Ok(RobotView {
            pose: truth.pose,
            v_mps: (truth.v_left_mps + truth.v_right_mps) / 2.0,
            omega_rad_s: (truth.v_right_mps - truth.v_left_mps) / spec.wheel_base_m,
        })
    }

    /// The discs camera `index` can see of the robots: each beacon element whose line of
    /// sight from the camera is clear of walls and obstacles (the field of view is the
    /// renderer's).
    pub fn visible_discs(
        &self,
        index: usize,
        robots: &[(String, RobotView)],
    ) -> Result<Vec<Disc>, WorldError> {
        let camera = self
            .scenario
            .cameras
            .get(index)
            .ok_or_else(|| WorldError::UnknownCamera(format!("#{index}")))?;
        let centre = camera.centre_in_world().map_err(|source| {
            WorldError::Render(SimError::Camera {
                camera: camera.name.clone(),
                source,
            })
        })?;
        let radiance = self.scenario.sensor.beacon_radiance;
        let mut discs = Vec::new();
        for (id, view) in robots {
            let spec = self
                .scenario
                .robot(id)
                .ok_or_else(|| WorldError::UnknownRobot(id.clone()))?;
            for mut disc in beacon_discs(
                &spec.beacon,
                &view.pose,
                view.v_mps,
                view.omega_rad_s,
                radiance,
            ) {
                disc.beam_exponent = self.scenario.sensor.beacon_beam_exponent;
                if self.scenario.map.line_of_sight(&centre, &disc.centre_world) {
                    discs.push(disc);
                }
            }
        }
        Ok(discs)
    }

    /// The frame camera `index` captures on trigger `seq` of the robots.
    pub fn render(
        &self,
        index: usize,
        seq: u64,
        robots: &[(String, RobotView)],
    ) -> Result<GrayImage, WorldError> {
        let discs = self.visible_discs(index, robots)?;
        let camera = self
            .cameras
            .get(index)
            .ok_or_else(|| WorldError::UnknownCamera(format!("#{index}")))?;
        Ok(camera.render(&discs, self.frame_seed(index, seq))?)
    }

    /// Every camera's frame on trigger `seq` (one trigger for all).
    pub fn render_all(
        &self,
        seq: u64,
        robots: &[(String, RobotView)],
    ) -> Result<Vec<GrayImage>, WorldError> {
        (0..self.cameras.len())
            .map(|i| self.render(i, seq, robots))
            .collect()
    }

    /// The noise seed of a frame: scenario seed, camera and frame number mixed (SplitMix64).
    pub fn frame_seed(&self, index: usize, seq: u64) -> u64 {
        let mut z = self
            .scenario
            .sim
            .seed
            .wrapping_add((index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
            .wrapping_add(seq.wrapping_mul(0xBF58_476D_1CE4_E5B9));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// Longest a ground-truth pose is carried forward to a capture time (seconds): the simulated
/// robot publishes its truth far more often; an older pose means the robot is gone.
pub const MAX_TRUTH_AGE_S: f64 = 0.5;

/// The latest ground truth of every robot (`lps/sim/truth/{id}`), turned into the robots'
/// views at a capture time: each pose carried along its arc (its speed and turn rate) from its
/// stamp to the capture time, so a camera triggered between two truth messages sees the robot
/// where it is.
#[derive(Debug, Clone, Default)]
pub struct TruthBoard {
    latest: BTreeMap<String, SimTruth>,
}

impl TruthBoard {
    pub fn new() -> Self {
        TruthBoard::default()
    }

    /// Keep a truth message unless a newer one of the same robot is already held.
    pub fn update(&mut self, truth: SimTruth) {
        match self.latest.get(&truth.robot) {
            Some(held) if held.stamp_ns > truth.stamp_ns => {}
            _ => {
                self.latest.insert(truth.robot.clone(), truth);
            }
        }
    }

    /// The robots' views at capture time `t_ns`. Robots the scenario does not know are an
    /// error; robots whose latest truth is more than [`MAX_TRUTH_AGE_S`] from `t_ns` are left
    /// out.
    pub fn views_at(
        &self,
        world: &SimWorld,
        t_ns: u64,
    ) -> Result<Vec<(String, RobotView)>, WorldError> {
        let mut out = Vec::with_capacity(self.latest.len());
        for (id, truth) in &self.latest {
            let view = world.view_from_truth(truth)?;
            let dt = (t_ns as f64 - truth.stamp_ns as f64) / 1e9;
            if dt.abs() > MAX_TRUTH_AGE_S {
                continue;
            }
            let pose = view.pose.along_arc(view.v_mps * dt, view.omega_rad_s * dt);
            out.push((id.clone(), RobotView { pose, ..view }));
        }
        Ok(out)
    }
}
