//! Scenario files (`deploy/scenarios/*.toml`): the simulated world every part reads. The fleet
//! reads its map and missions, edges their cameras, lighting and sensor settings, robot agents
//! their robots. `deploy/scenarios/README.md` documents every field.
//!
//! Frames and units: world frame of DESIGN.md (metres, Z up, yaw from +X counter-clockwise).
//! Angles in files are degrees (`*_deg`), converted to radians here; times in seconds.
//!
//! Errors name the file, the line and the field (`robots[1].wheel_base_m`): syntax and type
//! errors come from `toml` with their span; semantic checks (a negative wheel base, a mission
//! for an unknown robot) look the field's span up in the parsed document.

use std::ops::Range;
use std::path::{Path, PathBuf};

use nalgebra::{IsometryMatrix3, Point2, Point3, Rotation3, Translation3, UnitVector3, Vector3};
use serde::Deserialize;

use crate::beacon::{BeaconDesign, BeaconRegistry, t_design};
use crate::camera::{Camera, Distortion, Intrinsics, look_at};
use crate::messages::{Mission, Pose2};

/// The paper's limit on the camera-to-beacon distance for the four-element T (§2.1: "the
/// maximum permissible distance between the cameras and the robot is 8 meters").
pub const PAPER_MAX_RANGE_M: f64 = 8.0;
/// Points closer than this to a wall segment's line count as on it (metres).
const GEOMETRY_EPS_M: f64 = 1e-9;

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

// ---------------------------------------------------------------------------------------------
// The validated scenario
// ---------------------------------------------------------------------------------------------

/// A loaded, validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub sim: SimSettings,
    pub sensor: SensorSettings,
    pub lighting: Lighting,
    pub map: Map,
    /// Placed cameras (each has extrinsics).
    pub cameras: Vec<Camera>,
    pub robots: Vec<RobotSpec>,
    pub missions: Vec<MissionSpec>,
}

/// Simulation timing and seed.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    /// Camera frame rate (all cameras on one trigger), Hz.
    pub frame_rate_hz: f64,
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

/// A named polygon on the floor (x, y), metres, counter-clockwise or not.
#[derive(Debug, Clone, PartialEq)]
pub struct Region {
    pub name: String,
    pub polygon: Vec<Point2<f64>>,
}

/// An obstacle: a polygon on the floor with a height. It blocks paths, and blocks a line of
/// sight that passes over it lower than its height.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    pub region: Region,
    pub height_m: f64,
}

/// A wall: a floor-to-ceiling segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    pub a: Point2<f64>,
    pub b: Point2<f64>,
}

/// The building: free space (rooms and corridors), walls and obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    /// Rooms and corridors. Their union is where robots may drive. Where two touch or
    /// overlap, they are connected (a doorway): their boundaries are walls elsewhere.
    pub free_space: Vec<Region>,
    /// Extra walls (partitions) besides the boundaries of free space.
    pub extra_walls: Vec<Wall>,
    pub obstacles: Vec<Obstacle>,
    /// Every wall segment: free-space boundaries outside other free space, and extra walls.
    pub walls: Vec<Wall>,
}

/// A robot of the scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    pub id: String,
    pub beacon: BeaconDesign,
    pub start: Pose2,
    /// Distance between the wheels' contact points, metres (nominal: what the robot believes).
    pub wheel_base_m: f64,
    /// Nominal wheel radius, metres.
    pub wheel_radius_m: f64,
    pub max_speed_mps: f64,
    pub max_accel_mps2: f64,
    pub odometry: OdometryErrorModel,
}

/// How the true robot differs from its nominal model, and how its encoders read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryErrorModel {
    /// True left wheel radius = nominal × (1 + this).
    pub left_radius_error: f64,
    /// True right wheel radius = nominal × (1 + this).
    pub right_radius_error: f64,
    /// True wheel base = nominal × (1 + this).
    pub wheel_base_error: f64,
    /// Slip: each wheel's ground speed is its rim speed × (1 − s), s a Gauss–Markov process
    /// of this standard deviation (relative) ...
    pub slip_sigma: f64,
    /// ... and this correlation time, seconds.
    pub slip_correlation_s: f64,
    /// Encoder resolution, ticks per wheel revolution.
    pub encoder_ticks_per_rev: u32,
    /// Encoder read noise, ticks (1σ, white, not accumulated).
    pub encoder_noise_ticks: f64,
}

impl OdometryErrorModel {
    /// A perfect robot: no error, fine encoders.
    pub fn perfect() -> Self {
        OdometryErrorModel {
            left_radius_error: 0.0,
            right_radius_error: 0.0,
            wheel_base_error: 0.0,
            slip_sigma: 0.0,
            slip_correlation_s: 0.5,
            encoder_ticks_per_rev: 1 << 20,
            encoder_noise_ticks: 0.0,
        }
    }
}

/// A mission of the scenario: a robot goes through waypoints (the last is the goal).
#[derive(Debug, Clone, PartialEq)]
pub struct MissionSpec {
    pub robot: String,
    pub waypoints: Vec<[f64; 2]>,
    pub final_heading_rad: Option<f64>,
    pub speed_mps: Option<f64>,
    /// Sim time at which the mission is sent, seconds.
    pub start_s: f64,
}

impl MissionSpec {
    /// The wire mission (`lps/robots/{id}/mission`).
    pub fn to_mission(&self, id: Option<String>) -> Mission {
        let (goal, via) = match self.waypoints.split_last() {
            Some((goal, via)) => (*goal, via.to_vec()),
            None => ([0.0, 0.0], Vec::new()),
        };
        Mission {
            goal,
            heading_rad: self.final_heading_rad,
            via,
            speed_mps: self.speed_mps,
            id,
        }
    }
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
        let doc = Doc { path, text };
        let raw: RawScenario = toml::from_str(text).map_err(|e| doc.toml_error(&e))?;
        build(&doc, raw)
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

    /// The camera trigger period, nanoseconds.
    pub fn frame_period_ns(&self) -> u64 {
        (1e9 / self.sim.frame_rate_hz).round() as u64
    }
}

/// Whether `camera` sees the world point `p`: within `max_range_m` of it, with a clear line of
/// sight through `map`, in front of it, inside its field of view (the undistorted ray within
/// the image corners' cone, so the distortion polynomial's fold beyond the image is never
/// mistaken for a view) and projecting at least `margin_px` inside the image.
pub fn camera_sees(
    camera: &Camera,
    map: &Map,
    p: &Point3<f64>,
    max_range_m: f64,
    margin_px: f64,
) -> bool {
    let (Ok(pose), Ok(centre)) = (camera.pose(), camera.centre_in_world()) else {
        return false;
    };
    if (p - centre).norm() > max_range_m {
        return false;
    }
    let q = pose * p;
    if q.z <= 0.0 {
        return false;
    }
    let (w, h) = (camera.width as f64 - 0.5, camera.height as f64 - 0.5);
    let corner_r2 = [(-0.5, -0.5), (w, -0.5), (-0.5, h), (w, h)]
        .iter()
        .filter_map(|&(u, v)| camera.pixel_to_normalized(Point2::new(u, v)).ok())
        .map(|n| n.norm_squared())
        .fold(0.0, f64::max);
    if (q.x * q.x + q.y * q.y) / (q.z * q.z) > corner_r2 {
        return false;
    }
    let Ok(px) = camera.project_camera_point(&q) else {
        return false;
    };
    let inside = px.x >= margin_px - 0.5
        && px.y >= margin_px - 0.5
        && px.x <= w - margin_px
        && px.y <= h - margin_px;
    inside && map.line_of_sight(&centre, p)
}

impl Scenario {
    /// Indices of the cameras that see the world point `p` (see [`camera_sees`]), with the
    /// scenario's range limit.
    pub fn cameras_seeing(&self, p: &Point3<f64>, margin_px: f64) -> Vec<usize> {
        self.cameras
            .iter()
            .enumerate()
            .filter(|(_, c)| camera_sees(c, &self.map, p, self.sim.max_range_m, margin_px))
            .map(|(i, _)| i)
            .collect()
    }
}

impl Map {
    /// Whether a floor point is in free space (inside a room or corridor, outside obstacles).
    pub fn is_free(&self, p: &Point2<f64>) -> bool {
        self.free_space
            .iter()
            .any(|r| point_in_polygon(p, &r.polygon))
            && !self
                .obstacles
                .iter()
                .any(|o| point_in_polygon(p, &o.region.polygon))
    }

    /// Whether the straight line between two 3D points is clear of walls (floor to ceiling)
    /// and of obstacles lower than it where it passes over them.
    pub fn line_of_sight(&self, from: &Point3<f64>, to: &Point3<f64>) -> bool {
        let (a, b) = (from.xy(), to.xy());
        if self
            .walls
            .iter()
            .any(|w| segment_parameter(&a, &b, &w.a, &w.b).is_some())
        {
            return false;
        }
        for o in &self.obstacles {
            let poly = &o.region.polygon;
            // Entering or leaving the footprint below its top: blocked. Endpoints inside it
            // (the camera or the point above the obstacle) count as a crossing at t = 0 or 1.
            let mut ts: Vec<f64> = Vec::new();
            for i in 0..poly.len() {
                let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
                if let Some(t) = segment_parameter(&a, &b, &p, &q) {
                    ts.push(t);
                }
            }
            if point_in_polygon(&a, poly) {
                ts.push(0.0);
            }
            if point_in_polygon(&b, poly) {
                ts.push(1.0);
            }
            if ts.iter().any(|t| from.z + (to.z - from.z) * t < o.height_m) {
                return false;
            }
        }
        true
    }

    /// The axis-aligned bounds (min, max) of the free space.
    pub fn bounds(&self) -> Option<(Point2<f64>, Point2<f64>)> {
        let mut pts = self.free_space.iter().flat_map(|r| r.polygon.iter());
        let first = pts.next()?;
        let (mut lo, mut hi) = (*first, *first);
        for p in pts {
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        Some((lo, hi))
    }
}

/// Whether `p` is inside the polygon or on its boundary.
pub fn point_in_polygon(p: &Point2<f64>, poly: &[Point2<f64>]) -> bool {
    let n = poly.len();
    if n < 3 {
        return false;
    }
    let mut inside = false;
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if point_on_segment(p, &a, &b) {
            return true;
        }
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

fn point_on_segment(p: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> bool {
    let ab = b - a;
    let ap = p - a;
    let cross = ab.x * ap.y - ab.y * ap.x;
    let len = ab.norm();
    if len < GEOMETRY_EPS_M {
        return ap.norm() < 1e-7;
    }
    if (cross / len).abs() > 1e-7 {
        return false;
    }
    let t = ap.dot(&ab) / (len * len);
    (-1e-9..=1.0 + 1e-9).contains(&t)
}

/// Where segment a→b crosses segment p→q: the parameter t along a→b, or `None` when they do
/// not cross. Touching counts as crossing; collinear overlap counts too.
fn segment_parameter(
    a: &Point2<f64>,
    b: &Point2<f64>,
    p: &Point2<f64>,
    q: &Point2<f64>,
) -> Option<f64> {
    let r = b - a;
    let s = q - p;
    let denom = r.x * s.y - r.y * s.x;
    let ap = p - a;
    if denom.abs() < 1e-15 {
        // Parallel: crossing only if collinear and overlapping.
        let cross = ap.x * r.y - ap.y * r.x;
        if cross.abs() > 1e-12 {
            return None;
        }
        let rr = r.norm_squared();
        if rr < 1e-24 {
            return None;
        }
        let t0 = ap.dot(&r) / rr;
        let t1 = (q - a).dot(&r) / rr;
        let (lo, hi) = (t0.min(t1), t0.max(t1));
        return if hi < 0.0 || lo > 1.0 {
            None
        } else {
            Some(lo.max(0.0))
        };
    }
    let t = (ap.x * s.y - ap.y * s.x) / denom;
    let u = (ap.x * r.y - ap.y * r.x) / denom;
    let eps = 1e-12;
    if (-eps..=1.0 + eps).contains(&t) && (-eps..=1.0 + eps).contains(&u) {
        Some(t.clamp(0.0, 1.0))
    } else {
        None
    }
}

/// The walls of a set of free-space polygons: each boundary edge, cut where other polygons'
/// edges cross it, keeping the pieces whose midpoint is not inside (or on) another polygon.
pub fn boundary_walls(regions: &[Region]) -> Vec<Wall> {
    let mut walls = Vec::new();
    for (ri, region) in regions.iter().enumerate() {
        let poly = &region.polygon;
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let mut cuts = vec![0.0, 1.0];
            for (rj, other) in regions.iter().enumerate() {
                if rj == ri {
                    continue;
                }
                let op = &other.polygon;
                for k in 0..op.len() {
                    let (p, q) = (op[k], op[(k + 1) % op.len()]);
                    if let Some(t) = segment_parameter(&a, &b, &p, &q) {
                        cuts.push(t);
                    }
                    // Endpoints of collinear edges split too.
                    for e in [p, q] {
                        if point_on_segment(&e, &a, &b) {
                            let ab = b - a;
                            cuts.push((e - a).dot(&ab) / ab.norm_squared());
                        }
                    }
                }
            }
            cuts.sort_by(f64::total_cmp);
            cuts.dedup_by(|x, y| (*x - *y).abs() < 1e-12);
            for w in cuts.windows(2) {
                let (t0, t1) = (w[0], w[1]);
                if t1 - t0 < 1e-12 {
                    continue;
                }
                let mid = a + (b - a) * (0.5 * (t0 + t1));
                let shared = regions
                    .iter()
                    .enumerate()
                    .any(|(rj, o)| rj != ri && point_in_polygon(&mid, &o.polygon));
                if !shared {
                    walls.push(Wall {
                        a: a + (b - a) * t0,
                        b: a + (b - a) * t1,
                    });
                }
            }
        }
    }
    walls
}

// ---------------------------------------------------------------------------------------------
// Raw file format (serde), then validation
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    sim: RawSim,
    #[serde(default)]
    sensor: RawSensor,
    #[serde(default)]
    lighting: RawLighting,
    map: RawMap,
    #[serde(default)]
    cameras: Vec<RawCamera>,
    #[serde(default)]
    robots: Vec<RawRobot>,
    #[serde(default)]
    missions: Vec<RawMission>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawSim {
    frame_rate_hz: f64,
    exposure_s: f64,
    seed: u64,
    time_scale: f64,
    control_rate_hz: f64,
    physics_rate_hz: f64,
    odometry_rate_hz: f64,
    duration_s: Option<f64>,
    max_range_m: f64,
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
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RawSensor {
    read_noise_sigma: f64,
    shot_noise_gain: f64,
    blur_sigma_px: f64,
    supersample: u32,
    saturation: f64,
    beacon_radiance: f64,
    beacon_beam_exponent: f64,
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
struct RawLighting {
    ambient: f64,
    spots: Vec<RawSpot>,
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
struct RawSpot {
    kind: SpotKind,
    centre: [f64; 3],
    #[serde(default = "up")]
    normal: [f64; 3],
    radius_m: f64,
    level: f64,
}

fn up() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMap {
    free_space: Vec<RawRegion>,
    #[serde(default)]
    walls: Vec<RawWall>,
    #[serde(default)]
    obstacles: Vec<RawObstacle>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRegion {
    name: String,
    polygon: Vec<[f64; 2]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWall {
    from: [f64; 2],
    to: [f64; 2],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    name: String,
    polygon: Vec<[f64; 2]>,
    height_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    name: String,
    /// A camera file (JSON or ROS YAML), relative to the scenario.
    file: Option<String>,
    width: Option<u32>,
    height: Option<u32>,
    fx: Option<f64>,
    fy: Option<f64>,
    cx: Option<f64>,
    cy: Option<f64>,
    distortion: Option<Vec<f64>>,
    position: Option<[f64; 3]>,
    look_at: Option<[f64; 3]>,
    yaw_deg: Option<f64>,
    pitch_deg: Option<f64>,
    #[serde(default)]
    roll_deg: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    id: String,
    beacon: RawBeacon,
    start: [f64; 3],
    wheel_base_m: f64,
    wheel_radius_m: f64,
    max_speed_mps: f64,
    max_accel_mps2: f64,
    #[serde(default)]
    odometry: RawOdometry,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBeacon {
    stem_m: f64,
    half_bar_m: f64,
    #[serde(default = "beacon_height")]
    height_m: f64,
    #[serde(default = "element_diameter")]
    element_diameter_m: f64,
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
struct RawOdometry {
    left_radius_error: f64,
    right_radius_error: f64,
    wheel_base_error: f64,
    slip_sigma: f64,
    slip_correlation_s: f64,
    encoder_ticks_per_rev: u32,
    encoder_noise_ticks: f64,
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
struct RawMission {
    robot: String,
    waypoints: Vec<[f64; 2]>,
    final_heading_deg: Option<f64>,
    speed_mps: Option<f64>,
    #[serde(default)]
    start_s: f64,
}

/// The scenario's text, to turn byte spans and field paths into lines.
struct Doc<'a> {
    path: &'a Path,
    text: &'a str,
}

impl Doc<'_> {
    fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    fn toml_error(&self, e: &toml::de::Error) -> ScenarioError {
        let span = e.span();
        let field = span
            .clone()
            .and_then(|s| field_at(self.text, &s))
            .unwrap_or_else(|| "(document)".into());
        ScenarioError::Field {
            path: self.path.to_path_buf(),
            line: span.map(|s| self.line_of(s.start)),
            field,
            reason: e.message().trim().to_string(),
        }
    }

    /// An error about a field given by its dotted path (`robots[1].wheel_base_m`).
    fn invalid(&self, field: &str, reason: impl Into<String>) -> ScenarioError {
        let line = span_of(self.text, field).map(|s| self.line_of(s.start));
        ScenarioError::Field {
            path: self.path.to_path_buf(),
            line,
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}

/// Split `a.b[2].c` into keys and indices.
fn parse_path(field: &str) -> Vec<Result<String, usize>> {
    let mut out = Vec::new();
    for part in field.split('.') {
        let mut rest = part;
        if let Some(i) = rest.find('[') {
            out.push(Ok(rest[..i].to_string()));
            rest = &rest[i..];
            while let Some(close) = rest.find(']') {
                if let Ok(n) = rest[1..close].parse::<usize>() {
                    out.push(Err(n));
                }
                rest = &rest[close + 1..];
                if !rest.starts_with('[') {
                    break;
                }
            }
        } else {
            out.push(Ok(rest.to_string()));
        }
    }
    out
}

/// The byte span of a field (its key when it has one) in a TOML document.
fn span_of(text: &str, field: &str) -> Option<Range<usize>> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut table: Option<&DeTable> = Some(root.get_ref());
    let mut value: Option<&toml::Spanned<DeValue>> = None;
    let mut span: Option<Range<usize>> = None;
    for seg in parse_path(field) {
        match seg {
            Ok(key) => {
                let t = table?;
                let (k, v) = t
                    .iter()
                    .find(|(k, _)| k.get_ref().as_ref() == key.as_str())?;
                span = Some(k.span());
                value = Some(v);
            }
            Err(index) => {
                let DeValue::Array(items) = value?.get_ref() else {
                    return span;
                };
                let v = items.get(index)?;
                span = Some(v.span());
                value = Some(v);
            }
        }
        table = match value.map(|v| v.get_ref()) {
            Some(DeValue::Table(t)) => Some(t),
            _ => None,
        };
    }
    span
}

/// The dotted path of the innermost field whose value contains `span`.
fn field_at(text: &str, span: &Range<usize>) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut path = String::new();
    let mut table: &DeTable = root.get_ref();
    loop {
        let mut next: Option<&toml::Spanned<DeValue>> = None;
        for (k, v) in table.iter() {
            let vs = v.span();
            let ks = k.span();
            let contains =
                |s: &Range<usize>| s.start <= span.start && span.start < s.end.max(s.start + 1);
            if contains(&vs)
                || contains(&ks)
                || (matches!(v.get_ref(), DeValue::Array(_)) && array_contains(v, span))
            {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k.get_ref());
                next = Some(v);
                break;
            }
        }
        let mut v = next?;
        // Descend through arrays (of tables).
        loop {
            match v.get_ref() {
                DeValue::Array(items) => {
                    let found = items.iter().enumerate().find(|(_, it)| {
                        let s = it.span();
                        (s.start <= span.start && span.start < s.end) || array_contains(it, span)
                    });
                    match found {
                        Some((i, it)) => {
                            path.push_str(&format!("[{i}]"));
                            v = it;
                        }
                        None => return Some(path),
                    }
                }
                DeValue::Table(t) => {
                    table = t;
                    break;
                }
                _ => return Some(path),
            }
        }
    }
}

/// Whether a (table or array) value's children contain `span` (array-of-table spans may not
/// cover their bodies).
fn array_contains(v: &toml::Spanned<toml::de::DeValue>, span: &Range<usize>) -> bool {
    use toml::de::DeValue;
    match v.get_ref() {
        DeValue::Array(items) => items.iter().any(|it| array_contains(it, span)),
        DeValue::Table(t) => t.iter().any(|(k, val)| {
            let (ks, vs) = (k.span(), val.span());
            (ks.start <= span.start && span.start < ks.end)
                || (vs.start <= span.start && span.start < vs.end)
                || array_contains(val, span)
        }),
        _ => {
            let s = v.span();
            s.start <= span.start && span.start < s.end
        }
    }
}

fn finite_pos(doc: &Doc, field: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(doc.invalid(field, format!("must be a finite number > 0, not {v}")))
    }
}

fn finite_nonneg(doc: &Doc, field: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(doc.invalid(field, format!("must be a finite number ≥ 0, not {v}")))
    }
}

fn finite(doc: &Doc, field: &str, v: &[f64]) -> Result<(), ScenarioError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(doc.invalid(field, "must hold finite numbers"))
    }
}

fn polygon(doc: &Doc, field: &str, pts: &[[f64; 2]]) -> Result<Vec<Point2<f64>>, ScenarioError> {
    if pts.len() < 3 {
        return Err(doc.invalid(field, format!("needs at least 3 points, has {}", pts.len())));
    }
    for p in pts {
        finite(doc, field, p)?;
    }
    let poly: Vec<Point2<f64>> = pts.iter().map(|p| Point2::new(p[0], p[1])).collect();
    let area: f64 = (0..poly.len())
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        / 2.0;
    if area.abs() < 1e-6 {
        return Err(doc.invalid(field, "encloses no area"));
    }
    Ok(poly)
}

fn build(doc: &Doc, raw: RawScenario) -> Result<Scenario, ScenarioError> {
    if raw.name.trim().is_empty() {
        return Err(doc.invalid("name", "must not be empty"));
    }
    let s = &raw.sim;
    let sim = SimSettings {
        frame_rate_hz: finite_pos(doc, "sim.frame_rate_hz", s.frame_rate_hz)?,
        exposure_s: finite_nonneg(doc, "sim.exposure_s", s.exposure_s)?,
        seed: s.seed,
        time_scale: finite_pos(doc, "sim.time_scale", s.time_scale)?,
        control_rate_hz: finite_pos(doc, "sim.control_rate_hz", s.control_rate_hz)?,
        physics_rate_hz: finite_pos(doc, "sim.physics_rate_hz", s.physics_rate_hz)?,
        odometry_rate_hz: finite_pos(doc, "sim.odometry_rate_hz", s.odometry_rate_hz)?,
        duration_s: match s.duration_s {
            Some(d) => Some(finite_pos(doc, "sim.duration_s", d)?),
            None => None,
        },
        max_range_m: finite_pos(doc, "sim.max_range_m", s.max_range_m)?,
    };
    if sim.physics_rate_hz < 200.0 {
        return Err(doc.invalid(
            "sim.physics_rate_hz",
            format!(
                "must be at least 200 Hz (the simulated robot integrates at ≥ 200 Hz), not {}",
                sim.physics_rate_hz
            ),
        ));
    }
    if sim.exposure_s * sim.frame_rate_hz > 1.0 {
        return Err(doc.invalid(
            "sim.exposure_s",
            format!(
                "{} s is longer than a frame period at {} Hz",
                sim.exposure_s, sim.frame_rate_hz
            ),
        ));
    }
    let r = &raw.sensor;
    let sensor = SensorSettings {
        read_noise_sigma: finite_nonneg(doc, "sensor.read_noise_sigma", r.read_noise_sigma)?,
        shot_noise_gain: finite_nonneg(doc, "sensor.shot_noise_gain", r.shot_noise_gain)?,
        blur_sigma_px: finite_nonneg(doc, "sensor.blur_sigma_px", r.blur_sigma_px)?,
        supersample: r.supersample,
        saturation: finite_pos(doc, "sensor.saturation", r.saturation)?,
        beacon_radiance: finite_nonneg(doc, "sensor.beacon_radiance", r.beacon_radiance)?,
        beacon_beam_exponent: finite_nonneg(
            doc,
            "sensor.beacon_beam_exponent",
            r.beacon_beam_exponent,
        )?,
    };
    if !(1..=64).contains(&sensor.supersample) {
        return Err(doc.invalid(
            "sensor.supersample",
            format!("must be from 1 to 64, not {}", sensor.supersample),
        ));
    }

    let mut spots = Vec::new();
    for (i, sp) in raw.lighting.spots.iter().enumerate() {
        let f = |name: &str| format!("lighting.spots[{i}].{name}");
        finite(doc, &f("centre"), &sp.centre)?;
        finite(doc, &f("normal"), &sp.normal)?;
        let normal = Vector3::from(sp.normal);
        let Some(normal) = normal.try_normalize(1e-9) else {
            return Err(doc.invalid(&f("normal"), "must not be zero"));
        };
        spots.push(LightSpot {
            kind: sp.kind,
            centre: Point3::from(sp.centre),
            normal: UnitVector3::new_unchecked(normal),
            radius_m: finite_pos(doc, &f("radius_m"), sp.radius_m)?,
            level: finite_nonneg(doc, &f("level"), sp.level)?,
        });
    }
    let lighting = Lighting {
        ambient: finite_nonneg(doc, "lighting.ambient", raw.lighting.ambient)?,
        spots,
    };

    if raw.map.free_space.is_empty() {
        return Err(doc.invalid("map.free_space", "needs at least one room or corridor"));
    }
    let mut free_space = Vec::new();
    for (i, r) in raw.map.free_space.iter().enumerate() {
        free_space.push(Region {
            name: r.name.clone(),
            polygon: polygon(doc, &format!("map.free_space[{i}].polygon"), &r.polygon)?,
        });
    }
    let mut extra_walls = Vec::new();
    for (i, w) in raw.map.walls.iter().enumerate() {
        finite(doc, &format!("map.walls[{i}].from"), &w.from)?;
        finite(doc, &format!("map.walls[{i}].to"), &w.to)?;
        extra_walls.push(Wall {
            a: Point2::from(w.from),
            b: Point2::from(w.to),
        });
    }
    let mut obstacles = Vec::new();
    for (i, o) in raw.map.obstacles.iter().enumerate() {
        obstacles.push(Obstacle {
            region: Region {
                name: o.name.clone(),
                polygon: polygon(doc, &format!("map.obstacles[{i}].polygon"), &o.polygon)?,
            },
            height_m: finite_pos(doc, &format!("map.obstacles[{i}].height_m"), o.height_m)?,
        });
    }
    let mut walls = boundary_walls(&free_space);
    walls.extend(extra_walls.iter().copied());
    let map = Map {
        free_space,
        extra_walls,
        obstacles,
        walls,
    };

    let mut cameras: Vec<Camera> = Vec::new();
    for (i, c) in raw.cameras.iter().enumerate() {
        let camera = build_camera(doc, i, c)?;
        if cameras
            .iter()
            .any(|o| o.name.eq_ignore_ascii_case(&camera.name))
        {
            return Err(doc.invalid(
                &format!("cameras[{i}].name"),
                format!("{:?} is used by another camera", camera.name),
            ));
        }
        cameras.push(camera);
    }

    let mut robots: Vec<RobotSpec> = Vec::new();
    for (i, rr) in raw.robots.iter().enumerate() {
        let robot = build_robot(doc, i, rr)?;
        if robots.iter().any(|o| o.id == robot.id) {
            return Err(doc.invalid(
                &format!("robots[{i}].id"),
                format!("{:?} is used by another robot", robot.id),
            ));
        }
        if !map.is_free(&Point2::new(robot.start.x_m, robot.start.y_m)) {
            return Err(doc.invalid(
                &format!("robots[{i}].start"),
                format!(
                    "({}, {}) is not in free space",
                    robot.start.x_m, robot.start.y_m
                ),
            ));
        }
        robots.push(robot);
    }
    let registry = BeaconRegistry {
        designs: robots.iter().map(|r| r.beacon.clone()).collect(),
    };
    registry
        .validate()
        .map_err(|reason| doc.invalid("robots", format!("beacons: {reason}")))?;

    let mut missions = Vec::new();
    for (i, m) in raw.missions.iter().enumerate() {
        let f = |name: &str| format!("missions[{i}].{name}");
        if !robots.iter().any(|r| r.id == m.robot) {
            return Err(doc.invalid(
                &f("robot"),
                format!("names robot {:?}, which is not in `robots`", m.robot),
            ));
        }
        if m.waypoints.is_empty() {
            return Err(doc.invalid(&f("waypoints"), "needs at least one point (the goal)"));
        }
        for (k, p) in m.waypoints.iter().enumerate() {
            let name = format!("missions[{i}].waypoints[{k}]");
            finite(doc, &name, p)?;
            if !map.is_free(&Point2::new(p[0], p[1])) {
                return Err(
                    doc.invalid(&name, format!("({}, {}) is not in free space", p[0], p[1]))
                );
            }
        }
        let final_heading_rad = match m.final_heading_deg {
            Some(h) => {
                finite(doc, &f("final_heading_deg"), &[h])?;
                Some(wrap_angle(h.to_radians()))
            }
            None => None,
        };
        let speed_mps = match m.speed_mps {
            Some(v) => Some(finite_pos(doc, &f("speed_mps"), v)?),
            None => None,
        };
        missions.push(MissionSpec {
            robot: m.robot.clone(),
            waypoints: m.waypoints.clone(),
            final_heading_rad,
            speed_mps,
            start_s: finite_nonneg(doc, &f("start_s"), m.start_s)?,
        });
    }

    Ok(Scenario {
        name: raw.name,
        description: raw.description,
        sim,
        sensor,
        lighting,
        map,
        cameras,
        robots,
        missions,
    })
}

/// An angle wrapped to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w -= std::f64::consts::TAU;
    }
    w
}

/// World-to-camera pose of a camera at `centre` whose optical axis has heading `yaw` (from +X,
/// counter-clockwise) and looks `pitch` below the horizon, rolled by `roll` about its axis
/// (all radians). Zero roll keeps the image's up direction towards +Z.
pub fn pose_from_angles(
    centre: &Point3<f64>,
    yaw_rad: f64,
    pitch_rad: f64,
    roll_rad: f64,
) -> Option<IsometryMatrix3<f64>> {
    let dir = Vector3::new(
        pitch_rad.cos() * yaw_rad.cos(),
        pitch_rad.cos() * yaw_rad.sin(),
        -pitch_rad.sin(),
    );
    let base = look_at(centre, &(centre + dir), &Vector3::z())?;
    // Roll about the camera's own z axis: x_cam' = Rz(roll) x_cam.
    let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), roll_rad);
    let rotation = roll * base.rotation;
    let t = -(rotation * centre.coords);
    Some(IsometryMatrix3::from_parts(Translation3::from(t), rotation))
}

fn build_camera(doc: &Doc, i: usize, c: &RawCamera) -> Result<Camera, ScenarioError> {
    let f = |name: &str| format!("cameras[{i}].{name}");
    if c.name.trim().is_empty() {
        return Err(doc.invalid(&f("name"), "must not be empty"));
    }
    let mut camera = match &c.file {
        Some(file) => {
            let inline = [
                c.width.is_some(),
                c.height.is_some(),
                c.fx.is_some(),
                c.fy.is_some(),
            ];
            if inline.iter().any(|x| *x) {
                return Err(doc.invalid(
                    &f("file"),
                    "is given together with inline intrinsics: use one or the other",
                ));
            }
            let base = doc.path.parent().unwrap_or(Path::new("."));
            let path = base.join(file);
            Camera::load(&path)
                .map_err(|e| doc.invalid(&f("file"), format!("cannot be used: {e}")))?
        }
        None => {
            let need = |v: Option<f64>, name: &str| {
                v.ok_or_else(|| {
                    doc.invalid(
                        &f(name),
                        "is missing (give a camera `file` or inline intrinsics)",
                    )
                })
            };
            let width = c
                .width
                .ok_or_else(|| doc.invalid(&f("width"), "is missing"))?;
            let height = c
                .height
                .ok_or_else(|| doc.invalid(&f("height"), "is missing"))?;
            if width == 0 || height == 0 {
                return Err(doc.invalid(&f("width"), "and height must be positive"));
            }
            let fx = finite_pos(doc, &f("fx"), need(c.fx, "fx")?)?;
            let fy = finite_pos(doc, &f("fy"), need(c.fy, "fy")?)?;
            let cx = c.cx.unwrap_or((width as f64 - 1.0) / 2.0);
            let cy = c.cy.unwrap_or((height as f64 - 1.0) / 2.0);
            finite(doc, &f("cx"), &[cx, cy])?;
            let distortion = match &c.distortion {
                None => Distortion::default(),
                Some(d) => {
                    finite(doc, &f("distortion"), d)?;
                    match d.as_slice() {
                        [k1, k2, p1, p2] => Distortion::from_array([*k1, *k2, *p1, *p2, 0.0]),
                        [k1, k2, p1, p2, k3] => Distortion::from_array([*k1, *k2, *p1, *p2, *k3]),
                        _ => {
                            return Err(doc.invalid(
                                &f("distortion"),
                                format!("must be [k1, k2, p1, p2] or [k1, k2, p1, p2, k3], not {} numbers", d.len()),
                            ));
                        }
                    }
                }
            };
            Camera::new(
                c.name.clone(),
                width,
                height,
                Intrinsics {
                    fx,
                    fy,
                    cx,
                    cy,
                    distortion,
                },
            )
        }
    };
    camera.name = c.name.clone();
    let angles = c.yaw_deg.is_some() || c.pitch_deg.is_some();
    match (c.position, c.look_at, angles) {
        (None, None, false) => {
            if camera.camera_from_world.is_none() {
                return Err(doc.invalid(
                    &f("position"),
                    "is missing: the camera file has no extrinsics, so give a mounting \
                     position and a look_at point or yaw_deg/pitch_deg",
                ));
            }
        }
        (Some(_), Some(_), true) => {
            return Err(doc.invalid(&f("look_at"), "and yaw_deg/pitch_deg are exclusive"));
        }
        (None, _, _) => {
            return Err(doc.invalid(&f("position"), "is missing (needed with look_at or angles)"));
        }
        (Some(_), None, false) => {
            return Err(doc.invalid(
                &f("look_at"),
                "is missing: give a look_at point or yaw_deg and pitch_deg",
            ));
        }
        (Some(pos), Some(target), false) => {
            finite(doc, &f("position"), &pos)?;
            finite(doc, &f("look_at"), &target)?;
            let (p, t) = (Point3::from(pos), Point3::from(target));
            let pose = look_at(&p, &t, &Vector3::z()).ok_or_else(|| {
                doc.invalid(
                    &f("look_at"),
                    "must differ from the position and not be straight below or above it",
                )
            })?;
            let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), c.roll_deg.to_radians());
            let rotation = roll * pose.rotation;
            camera.camera_from_world = Some(IsometryMatrix3::from_parts(
                Translation3::from(-(rotation * p.coords)),
                rotation,
            ));
        }
        (Some(pos), None, true) => {
            finite(doc, &f("position"), &pos)?;
            let yaw = c
                .yaw_deg
                .ok_or_else(|| doc.invalid(&f("yaw_deg"), "is missing"))?;
            let pitch = c
                .pitch_deg
                .ok_or_else(|| doc.invalid(&f("pitch_deg"), "is missing"))?;
            finite(doc, &f("yaw_deg"), &[yaw, pitch, c.roll_deg])?;
            if pitch.abs() >= 89.9 {
                return Err(doc.invalid(
                    &f("pitch_deg"),
                    "must be within ±89.9° (straight down has no heading)",
                ));
            }
            camera.camera_from_world = pose_from_angles(
                &Point3::from(pos),
                yaw.to_radians(),
                pitch.to_radians(),
                c.roll_deg.to_radians(),
            );
        }
    }
    Ok(camera)
}

fn build_robot(doc: &Doc, i: usize, r: &RawRobot) -> Result<RobotSpec, ScenarioError> {
    let f = |name: &str| format!("robots[{i}].{name}");
    if r.id.is_empty()
        || !r
            .id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(doc.invalid(
            &f("id"),
            format!(
                "{:?} must be non-empty ASCII letters, digits, '_' or '-' (it is a key segment)",
                r.id
            ),
        ));
    }
    let b = &r.beacon;
    let mut beacon = t_design(
        &r.id,
        finite_pos(doc, &f("beacon.stem_m"), b.stem_m)?,
        finite_pos(doc, &f("beacon.half_bar_m"), b.half_bar_m)?,
        finite_pos(doc, &f("beacon.height_m"), b.height_m)?,
    );
    beacon.element_diameter_m =
        finite_pos(doc, &f("beacon.element_diameter_m"), b.element_diameter_m)?;
    beacon
        .validate()
        .map_err(|reason| doc.invalid(&f("beacon"), reason))?;
    finite(doc, &f("start"), &r.start)?;
    let o = &r.odometry;
    let rel = |name: &str, v: f64| -> Result<f64, ScenarioError> {
        if v.is_finite() && v.abs() < 0.5 {
            Ok(v)
        } else {
            Err(doc.invalid(
                &f(name),
                format!("must be a relative error within ±0.5, not {v}"),
            ))
        }
    };
    let odometry = OdometryErrorModel {
        left_radius_error: rel("odometry.left_radius_error", o.left_radius_error)?,
        right_radius_error: rel("odometry.right_radius_error", o.right_radius_error)?,
        wheel_base_error: rel("odometry.wheel_base_error", o.wheel_base_error)?,
        slip_sigma: finite_nonneg(doc, &f("odometry.slip_sigma"), o.slip_sigma)?,
        slip_correlation_s: finite_pos(
            doc,
            &f("odometry.slip_correlation_s"),
            o.slip_correlation_s,
        )?,
        encoder_ticks_per_rev: o.encoder_ticks_per_rev,
        encoder_noise_ticks: finite_nonneg(
            doc,
            &f("odometry.encoder_noise_ticks"),
            o.encoder_noise_ticks,
        )?,
    };
    if odometry.encoder_ticks_per_rev == 0 {
        return Err(doc.invalid(&f("odometry.encoder_ticks_per_rev"), "must be positive"));
    }
    if odometry.slip_sigma >= 0.5 {
        return Err(doc.invalid(&f("odometry.slip_sigma"), "must be below 0.5 (relative)"));
    }
    Ok(RobotSpec {
        id: r.id.clone(),
        beacon,
        start: Pose2 {
            x_m: r.start[0],
            y_m: r.start[1],
            yaw_rad: wrap_angle(r.start[2].to_radians()),
        },
        wheel_base_m: finite_pos(doc, &f("wheel_base_m"), r.wheel_base_m)?,
        wheel_radius_m: finite_pos(doc, &f("wheel_radius_m"), r.wheel_radius_m)?,
        max_speed_mps: finite_pos(doc, &f("max_speed_mps"), r.max_speed_mps)?,
        max_accel_mps2: finite_pos(doc, &f("max_accel_mps2"), r.max_accel_mps2)?,
        odometry,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn square(x0: f64, y0: f64, x1: f64, y1: f64, name: &str) -> Region {
        Region {
            name: name.into(),
            polygon: vec![
                Point2::new(x0, y0),
                Point2::new(x1, y0),
                Point2::new(x1, y1),
                Point2::new(x0, y1),
            ],
        }
    }

    #[test]
    fn touching_room_and_corridor_open_where_they_share_an_edge() {
        let room = square(0.0, 0.0, 4.0, 4.0, "room");
        let corridor = square(4.0, 1.0, 10.0, 2.0, "corridor");
        let walls = boundary_walls(&[room, corridor]);
        let map = Map {
            free_space: vec![],
            extra_walls: vec![],
            obstacles: vec![],
            walls,
        };
        // Through the doorway: clear. Through the room's east wall beside it: blocked.
        assert!(map.line_of_sight(&Point3::new(2.0, 1.5, 1.0), &Point3::new(8.0, 1.5, 1.0)));
        assert!(!map.line_of_sight(&Point3::new(2.0, 3.0, 1.0), &Point3::new(8.0, 1.5, 1.0)));
    }

    #[test]
    fn low_obstacle_blocks_a_low_line_but_not_a_high_one() {
        let map = Map {
            free_space: vec![],
            extra_walls: vec![],
            obstacles: vec![Obstacle {
                region: square(1.0, -0.5, 2.0, 0.5, "table"),
                height_m: 0.8,
            }],
            walls: vec![],
        };
        assert!(!map.line_of_sight(&Point3::new(0.0, 0.0, 0.3), &Point3::new(3.0, 0.0, 0.3)));
        assert!(map.line_of_sight(&Point3::new(0.0, 0.0, 2.5), &Point3::new(3.0, 0.0, 2.0)));
    }

    #[test]
    fn parses_dotted_paths_with_indices() {
        assert_eq!(
            parse_path("robots[1].odometry.slip_sigma"),
            vec![
                Ok("robots".to_string()),
                Err(1),
                Ok("odometry".to_string()),
                Ok("slip_sigma".to_string())
            ]
        );
    }

    #[test]
    fn angles_pose_looks_along_its_heading_and_down() {
        let c = Point3::new(1.0, 2.0, 2.5);
        let pose = pose_from_angles(&c, 0.0, 30f64.to_radians(), 0.0).unwrap();
        let axis = pose.rotation.inverse() * Vector3::z();
        assert!((axis - Vector3::new(30f64.to_radians().cos(), 0.0, -0.5)).norm() < 1e-12);
        assert!((pose * c).coords.norm() < 1e-12);
    }
}
