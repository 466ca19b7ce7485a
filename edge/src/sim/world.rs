//! A scenario's simulated cameras: the frames every camera captures on one trigger, of the
//! robots at their ground-truth poses (`lps/sim/truth/{id}`), with occlusion by walls.
//!
//! All cameras capture on one trigger (the paper syncs them with a master camera): frame `seq`
//! is exposed around sim time `seq · period` (period = 1 / `sim.frame_rate_hz`). A frame's noise
//! is seeded from the scenario seed, the camera and the frame number, so the same scenario
//! gives the same frames.
//!
//! [`TruthBoard`] holds the robots' ground truth the cameras render from.
//!
//! Frames and units: world metres; poses as docs/DESIGN.md; time `u64` ns of sim time.

use std::collections::BTreeMap;

use image::GrayImage;
use schemas::camera::Camera;
use schemas::geometry::Pose2;
use schemas::messages::SimTruth;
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
    /// Per camera, its knock: from which capture time (ns) it renders through the turned
    /// model, and that model.
    knocked: Vec<Option<(u64, SimCamera)>>,
}

impl SimWorld {
    /// Every camera of the scenario with its lighting: each camera gets the spots it has a
    /// line of sight to (walls hide a window in another room).
    pub fn new(scenario: &Scenario) -> Result<SimWorld, WorldError> {
        let settings = render_settings(scenario);
        // The camera rendering from `camera`'s pose, with the spots in its sight.
        let sim_camera = |camera: &Camera| -> Result<SimCamera, WorldError> {
            let centre = camera
                .centre_in_world()
                .map_err(|source| SimError::Camera {
                    camera: camera.name.clone(),
                    source,
                })?;
            let mut own = settings.clone();
            own.spots
                .retain(|spot| spot_in_sight(scenario, &centre, spot));
            Ok(SimCamera::new(camera, &own)?)
        };
        let mut cameras = Vec::with_capacity(scenario.cameras.len());
        let mut knocked = Vec::with_capacity(scenario.cameras.len());
        for camera in &scenario.cameras {
            cameras.push(sim_camera(camera)?);
            let knock = scenario
                .knocks
                .iter()
                .find(|k| k.camera.eq_ignore_ascii_case(&camera.name));
            knocked.push(match knock {
                Some(k) => Some((
                    (k.at_s * 1e9).round() as u64,
                    sim_camera(&k.knocked(camera))?,
                )),
                None => None,
            });
        }
        Ok(SimWorld {
            scenario: scenario.clone(),
            cameras,
            knocked,
        })
    }

    /// Camera `index` as it is at capture time `t_ns` (turned once its knock has happened).
    pub fn camera_at(&self, index: usize, t_ns: u64) -> Option<&SimCamera> {
        match self.knocked.get(index) {
            Some(Some((at_ns, k))) if t_ns >= *at_ns => Some(k),
            _ => self.cameras.get(index),
        }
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

    /// When camera `index` captures (the shared trigger, or its own rate and phase).
    pub fn timing(&self, index: usize) -> schemas::scenario::CameraTiming {
        self.scenario
            .timings
            .get(index)
            .copied()
            .unwrap_or_else(|| schemas::scenario::CameraTiming::shared(&self.scenario.sim))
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

    /// The frame camera `index` captures on its trigger's `seq` of the robots.
    pub fn render(
        &self,
        index: usize,
        seq: u64,
        robots: &[(String, RobotView)],
    ) -> Result<GrayImage, WorldError> {
        let discs = self.visible_discs(index, robots)?;
        let camera = self
            .camera_at(index, self.timing(index).capture_ns(seq))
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
        schemas::mix::split_mix64(
            self.scenario
                .sim
                .seed
                .wrapping_add((index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15))
                .wrapping_add(seq.wrapping_mul(0xBF58_476D_1CE4_E5B9)),
        )
    }
}

/// Truth samples kept per robot (at least 1 s at 400 Hz physics).
pub const TRUTH_HISTORY: usize = 400;
/// A robot whose latest truth sample is at most this much older than a capture (sim ns) is
/// rendered at once, carried along its arc at the sample's wheel speeds, instead of waiting for
/// the next sample: the wait was most of the capture-to-observation latency, and the carried
/// pose is within microns (`tests/tests/truth_extrapolation.rs`).
pub const TRUTH_EXTRAPOLATE_NS: u64 = 8_000_000;
/// A robot whose latest truth is this far from a capture time is gone (its agent stopped): it
/// is neither waited for nor rendered.
pub const TRUTH_STALE_NS: u64 = 500_000_000;

/// The ground truth of every robot (`lps/sim/truth/{id}`), a short history each, turned into
/// the robots' truth or views at a capture time: interpolated between the two samples around
/// it, or the latest one carried along its arc (its speed and turn rate) when none is later
/// yet, so a camera triggered between two truth messages sees the robot where it is.
#[derive(Debug, Clone, Default)]
pub struct TruthBoard {
    history: BTreeMap<String, Vec<SimTruth>>,
}

impl TruthBoard {
    pub fn new() -> Self {
        TruthBoard::default()
    }

    /// Keep a truth message unless one as new of the same robot is already held.
    pub fn update(&mut self, truth: SimTruth) {
        let held = self.history.entry(truth.robot.clone()).or_default();
        if held.last().is_some_and(|l| l.stamp_ns >= truth.stamp_ns) {
            return;
        }
        held.push(truth);
        if held.len() > TRUTH_HISTORY {
            let excess = held.len() - TRUTH_HISTORY;
            held.drain(..excess);
        }
    }

    /// Whether a capture at `t_ns` can be rendered now: every robot's latest truth is at most
    /// [`TRUTH_EXTRAPOLATE_NS`] older than it, or stale.
    pub fn ready_for(&self, t_ns: u64) -> bool {
        self.history.values().all(|v| {
            v.last().is_some_and(|l| {
                l.stamp_ns.saturating_add(TRUTH_EXTRAPOLATE_NS) >= t_ns
                    || l.stamp_ns.saturating_add(TRUTH_STALE_NS) < t_ns
            })
        })
    }

    /// Every robot's truth at `t_ns` (see [`truth_at`]), turning at the wheel speeds over
    /// `wheel_base_m`; robots whose latest truth is more than [`TRUTH_STALE_NS`] older are left
    /// out.
    pub fn truth_at(&self, t_ns: u64, wheel_base_m: f64) -> Vec<SimTruth> {
        self.history
            .values()
            .filter(|v| {
                v.last()
                    .is_some_and(|l| l.stamp_ns.saturating_add(TRUTH_STALE_NS) >= t_ns)
            })
            .filter_map(|v| truth_at(v, t_ns, wheel_base_m))
            .collect()
    }

    /// The robots' views at capture time `t_ns`, each turning over its own wheel base. Robots
    /// the scenario does not know are an error; robots whose latest truth is more than
    /// [`TRUTH_STALE_NS`] from `t_ns` are left out.
    pub fn views_at(
        &self,
        world: &SimWorld,
        t_ns: u64,
    ) -> Result<Vec<(String, RobotView)>, WorldError> {
        let mut out = Vec::with_capacity(self.history.len());
        for (id, samples) in &self.history {
            let spec = world
                .scenario
                .robot(id)
                .ok_or_else(|| WorldError::UnknownRobot(id.clone()))?;
            let Some(latest) = samples.last() else {
                continue;
            };
            if latest.stamp_ns.abs_diff(t_ns) > TRUTH_STALE_NS {
                continue;
            }
            if let Some(truth) = truth_at(samples, t_ns, spec.wheel_base_m) {
                out.push((id.clone(), world.view_from_truth(&truth)?));
            }
        }
        Ok(out)
    }
}

/// The truth of a robot at `stamp_ns` from its samples in time order: interpolated between the
/// two around it, or extrapolated from the last one along its arc at its wheel speeds (turning
/// over `wheel_base_m`) when none is later yet.
pub fn truth_at(samples: &[SimTruth], stamp_ns: u64, wheel_base_m: f64) -> Option<SimTruth> {
    let after = samples.iter().position(|s| s.stamp_ns >= stamp_ns);
    match after {
        Some(0) => samples.first().cloned(),
        Some(i) => {
            let (a, b) = (&samples[i - 1], &samples[i]);
            let span = (b.stamp_ns - a.stamp_ns) as f64;
            let f = if span > 0.0 {
                (stamp_ns - a.stamp_ns) as f64 / span
            } else {
                0.0
            };
            Some(SimTruth {
                robot: a.robot.clone(),
                stamp_ns,
                pose: a.pose.lerp(&b.pose, f),
                v_left_mps: a.v_left_mps + f * (b.v_left_mps - a.v_left_mps),
                v_right_mps: a.v_right_mps + f * (b.v_right_mps - a.v_right_mps),
            })
        }
        None => {
            let last = samples.last()?;
            let dt = (stamp_ns - last.stamp_ns) as f64 * 1e-9;
            let v = 0.5 * (last.v_left_mps + last.v_right_mps);
            let w = (last.v_right_mps - last.v_left_mps) / wheel_base_m.max(1e-3);
            Some(SimTruth {
                robot: last.robot.clone(),
                stamp_ns,
                pose: last.pose.along_arc(v * dt, w * dt),
                v_left_mps: last.v_left_mps,
                v_right_mps: last.v_right_mps,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn s(t: u64, x: f64, yaw: f64) -> SimTruth {
        at(
            t,
            Pose2 {
                x_m: x,
                y_m: 0.0,
                yaw_rad: yaw,
            },
        )
    }

    /// A sample at `t` ns, at `pose`, both wheels at 0.3 m/s.
    fn at(t: u64, pose: Pose2) -> SimTruth {
        SimTruth {
            robot: "r1".into(),
            stamp_ns: t,
            pose,
            v_left_mps: 0.3,
            v_right_mps: 0.3,
        }
    }

    /// The difference of two headings, wrapped to (−π, π].
    fn heading_error(a: f64, b: f64) -> f64 {
        schemas::geometry::wrap_angle(a - b)
    }

    #[test]
    fn interpolates_between_samples_and_across_the_angle_wrap() {
        let a = Pose2 {
            x_m: 0.0,
            y_m: 2.0,
            yaw_rad: 3.1,
        };
        let b = Pose2 {
            x_m: 1.0,
            y_m: -1.0,
            yaw_rad: -3.1,
        };
        let v = [at(0, a), at(10, b)];
        // A fifth of the way; the turn is 2π − 6.2 ≈ 0.083 rad the short way round the ±π
        // seam, not 6.2 rad back through zero.
        let m = truth_at(&v, 2, 0.35).unwrap();
        assert_eq!(m.stamp_ns, 2);
        assert!((m.pose.x_m - 0.2).abs() < 1e-12, "{m:?}");
        assert!((m.pose.y_m - 1.4).abs() < 1e-12, "{m:?}");
        assert!(
            heading_error(m.pose.yaw_rad, 3.1 + 0.2 * (std::f64::consts::TAU - 6.2)).abs() < 1e-12,
            "went the long way round: {}",
            m.pose.yaw_rad
        );
    }

    #[test]
    fn extrapolates_along_the_arc_of_the_wheel_speeds() {
        // Left 0.2 m/s, right 0.4 m/s over 0.35 m: 0.3 m/s forward turning at 0.2 / 0.35 rad/s,
        // a circle of radius 0.3 / ω about (1, 2 + r) from (1, 2) heading +x.
        let mut last = s(0, 1.0, 0.0);
        last.pose.y_m = 2.0;
        last.v_left_mps = 0.2;
        last.v_right_mps = 0.4;
        let wheel_base_m = 0.35;
        let omega = 0.2 / wheel_base_m;
        let radius_m = 0.3 / omega;
        for t_s in [0.25, 1.0, 3.0] {
            let m = truth_at(
                std::slice::from_ref(&last),
                (t_s * 1e9) as u64,
                wheel_base_m,
            )
            .unwrap();
            let theta = omega * t_s;
            let (x, y) = (
                1.0 + radius_m * theta.sin(),
                2.0 + radius_m * (1.0 - theta.cos()),
            );
            assert!((m.pose.x_m - x).abs() < 1e-9, "x at {t_s} s: {m:?}");
            assert!((m.pose.y_m - y).abs() < 1e-9, "y at {t_s} s: {m:?}");
            assert!(
                heading_error(m.pose.yaw_rad, theta).abs() < 1e-9,
                "heading at {t_s} s: {m:?}"
            );
            assert_eq!((m.v_left_mps, m.v_right_mps), (0.2, 0.4));
        }
    }

    #[test]
    fn waits_only_for_a_robot_whose_truth_is_neither_fresh_nor_stale() {
        let mut board = TruthBoard::new();
        board.update(s(1_000_000_000, 0.0, 0.0));
        assert!(board.ready_for(1_000_000_000 + TRUTH_EXTRAPOLATE_NS));
        assert!(!board.ready_for(1_000_000_000 + TRUTH_EXTRAPOLATE_NS + 1));
        assert!(board.ready_for(1_000_000_000 + TRUTH_STALE_NS + 1));
        assert!(
            board
                .truth_at(1_000_000_000 + TRUTH_STALE_NS + 1, 0.35)
                .is_empty()
        );
    }
}
