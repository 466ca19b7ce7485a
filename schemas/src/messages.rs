//! The messages of the LPS wire, one type per key of DESIGN.md.
//!
//! Hot-path messages are postcard ([`crate::codec::WireMessage`]): [`Observation`],
//! [`Prediction`], [`Odometry`], [`Setpoint`], [`SimTruth`], [`SimClock`]. On the wire each is
//! the varint [`WIRE_VERSION`] followed by the struct's fields in declaration order, so **the
//! field order here is the wire layout** (pinned by `schemas/tests/wire_golden.rs`).
//! Monitoring replies, missions and beacon adverts are JSON ([`crate::codec::JsonMessage`]):
//! [`Mission`], [`RobotState`], [`FleetState`], [`BeaconAdvert`]; they carry `"wire_version":
//! JSON_VERSION` (optional on input) and unknown keys are ignored.
//!
//! Units are in the field names (`_m`, `_rad`, `_ns`, `_px`, `_mps`, `_hz`) or, for the small
//! value types ([`Pose2`], [`PixelCov`], [`PoseCov`]), on the type. Frames are DESIGN.md's:
//! world right-handed, metres, Z up, yaw from +X counter-clockwise; pixels (u, v) as in OpenCV,
//! origin at the centre of the top-left pixel. Times are `u64` nanoseconds of the physical
//! event (capture, encoder read), on the host clock or the sim clock.
//!
//! Every message has a `validate()` (run by [`crate::decode`] and [`crate::encode`]) that
//! refuses what would corrupt a receiver's state: non-finite numbers, negative variances,
//! covariances that are not covariances, ids that are not key chunks
//! ([`crate::keys::validate_id`]).

use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::fmt;

use serde::{Deserialize, Serialize};

use crate::keys::{KeyError, validate_id};

/// Version of the postcard layout. Bumped whenever any hot-path message changes its fields or
/// their order; [`crate::decode`] refuses any other version.
pub const WIRE_VERSION: u16 = 1;

/// Version of the JSON messages. Adding a field does not bump it (unknown keys are ignored and
/// new fields must have defaults); renaming, removing or changing the meaning of one does.
pub const JSON_VERSION: u16 = 1;

/// Most via points a [`Mission`] may carry. Ours: a hand-written route has a handful; the bound
/// keeps a hostile mission from making the planner work on a million points.
pub const MAX_VIA_POINTS: usize = 256;

/// Slack on `|yaw| ≤ π` (radians): normalization by `atan2` or `rem_euclid` may land an ulp or
/// two outside.
pub const YAW_TOLERANCE_RAD: f64 = 1e-9;

/// Relative slack on Cauchy–Schwarz, `c_ij² ≤ c_ii·c_jj`, for covariances computed in floating
/// point (a perfectly correlated pair may round slightly over).
pub const COVARIANCE_TOLERANCE: f64 = 1e-9;

// ---------------------------------------------------------------------------------------------
// Validation errors
// ---------------------------------------------------------------------------------------------

/// What is wrong with one field of a message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Problem {
    /// NaN or ±infinity.
    #[error("is {0}, not a finite number")]
    NotFinite(f64),
    /// Below the smallest allowed value.
    #[error("is {value}, below the minimum {min}")]
    BelowMin {
        /// The value found.
        value: f64,
        /// The smallest value allowed.
        min: f64,
    },
    /// Above the largest allowed value.
    #[error("is {value}, above the maximum {max}")]
    AboveMax {
        /// The value found.
        value: f64,
        /// The largest value allowed.
        max: f64,
    },
    /// An id that is not a valid key chunk.
    #[error("is not a valid id: {0}")]
    BadId(#[from] KeyError),
    /// Too many elements in a list.
    #[error("has {len} entries, the limit is {max}")]
    TooMany {
        /// Entries found.
        len: usize,
        /// Entries allowed.
        max: usize,
    },
    /// Fields that disagree with each other.
    #[error("{0}")]
    Inconsistent(&'static str),
}

/// A field of a message that fails validation: `field` is its path, such as
/// `beacons[1].elements[2].cov.uu`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} {problem}")]
pub struct Invalid {
    /// Path of the field inside the message.
    pub field: String,
    /// What is wrong with it.
    pub problem: Problem,
}

impl Invalid {
    /// An error on `field`.
    pub fn new(field: impl Into<String>, problem: Problem) -> Self {
        Self {
            field: field.into(),
            problem,
        }
    }

    /// The same error seen from the enclosing value: the path gains `parent.` in front.
    pub fn within(mut self, parent: impl fmt::Display) -> Self {
        self.field = format!("{parent}.{}", self.field);
        self
    }
}

type Check = Result<(), Invalid>;

fn finite(field: &str, value: f64) -> Check {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Invalid::new(field, Problem::NotFinite(value)))
    }
}

fn at_least(field: &str, value: f64, min: f64) -> Check {
    finite(field, value)?;
    if value < min {
        return Err(Invalid::new(field, Problem::BelowMin { value, min }));
    }
    Ok(())
}

fn at_most(field: &str, value: f64, max: f64) -> Check {
    finite(field, value)?;
    if value > max {
        return Err(Invalid::new(field, Problem::AboveMax { value, max }));
    }
    Ok(())
}

fn positive(field: &str, value: f64) -> Check {
    at_least(field, value, 0.0)?;
    if value == 0.0 {
        return Err(Invalid::new(
            field,
            Problem::Inconsistent("must be positive"),
        ));
    }
    Ok(())
}

fn id(field: &str, value: &str) -> Check {
    validate_id(value).map_err(|e| Invalid::new(field, Problem::BadId(e)))
}

fn ids(field: &str, values: &[String]) -> Check {
    for (i, v) in values.iter().enumerate() {
        validate_id(v).map_err(|e| Invalid::new(format!("{field}[{i}]"), Problem::BadId(e)))?;
    }
    Ok(())
}

fn point2(field: &str, p: &[f64; 2]) -> Check {
    finite(field, p[0]).and(finite(field, p[1]))
}

/// Variances `diag` non-negative and every covariance within Cauchy–Schwarz.
fn covariance<const N: usize>(diag: [(&str, f64); N], off: &[(&str, f64, usize, usize)]) -> Check {
    for (name, v) in diag {
        at_least(name, v, 0.0)?;
    }
    for &(name, c, i, j) in off {
        finite(name, c)?;
        let bound = diag[i].1 * diag[j].1 * (1.0 + COVARIANCE_TOLERANCE);
        if c * c > bound {
            return Err(Invalid::new(
                name,
                Problem::Inconsistent("exceeds the product of its variances: not a covariance"),
            ));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Value types
// ---------------------------------------------------------------------------------------------

/// A planar pose in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose2 {
    /// Position of the robot's origin (beacon element C), metres.
    pub x_m: f64,
    /// Position of the robot's origin (beacon element C), metres.
    pub y_m: f64,
    /// Heading from +X, counter-clockwise, radians in [−π, π].
    pub yaw_rad: f64,
}

impl Pose2 {
    /// The pose a fraction `f` of the way from `self` to `other`, the heading turning the short
    /// way round; yaw wrapped to (−π, π].
    pub fn lerp(&self, other: &Pose2, f: f64) -> Pose2 {
        let dyaw = crate::scenario::wrap_angle(other.yaw_rad - self.yaw_rad);
        Pose2 {
            x_m: self.x_m + f * (other.x_m - self.x_m),
            y_m: self.y_m + f * (other.y_m - self.y_m),
            yaw_rad: crate::scenario::wrap_angle(self.yaw_rad + f * dyaw),
        }
    }

    /// Where a robot at `self` ends up after rolling `ds` metres forward while turning by
    /// `dtheta` radians at constant rates: the exact arc (its chord at the mid heading).
    pub fn along_arc(&self, ds: f64, dtheta: f64) -> Pose2 {
        let half = dtheta / 2.0;
        let chord = if half.abs() < 1e-9 {
            ds
        } else {
            ds * half.sin() / half
        };
        Pose2 {
            x_m: self.x_m + chord * (self.yaw_rad + half).cos(),
            y_m: self.y_m + chord * (self.yaw_rad + half).sin(),
            yaw_rad: crate::scenario::wrap_angle(self.yaw_rad + dtheta),
        }
    }

    /// Checks that the pose is finite and its yaw normalized to [−π, π].
    pub fn validate(&self) -> Check {
        finite("x_m", self.x_m)?;
        finite("y_m", self.y_m)?;
        at_least("yaw_rad", self.yaw_rad, -PI - YAW_TOLERANCE_RAD)?;
        at_most("yaw_rad", self.yaw_rad, PI + YAW_TOLERANCE_RAD)
    }
}

/// Covariance of a pixel position (u, v), px². Symmetric by construction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PixelCov {
    /// Var(u), px².
    pub uu: f64,
    /// Cov(u, v), px².
    pub uv: f64,
    /// Var(v), px².
    pub vv: f64,
}

impl PixelCov {
    /// An isotropic covariance of standard deviation `sigma_px`.
    pub fn isotropic(sigma_px: f64) -> Self {
        let var = sigma_px * sigma_px;
        Self {
            uu: var,
            uv: 0.0,
            vv: var,
        }
    }

    /// As a symmetric 2×2 matrix, rows (u, v).
    pub fn to_matrix(&self) -> nalgebra::Matrix2<f64> {
        nalgebra::Matrix2::new(self.uu, self.uv, self.uv, self.vv)
    }

    /// From a 2×2 matrix, symmetrized (the off-diagonal is the mean of the two).
    pub fn from_matrix(m: &nalgebra::Matrix2<f64>) -> Self {
        Self {
            uu: m[(0, 0)],
            uv: 0.5 * (m[(0, 1)] + m[(1, 0)]),
            vv: m[(1, 1)],
        }
    }

    /// Finite, variances non-negative, |uv| ≤ √(uu·vv).
    pub fn validate(&self) -> Check {
        covariance([("uu", self.uu), ("vv", self.vv)], &[("uv", self.uv, 0, 1)])
    }
}

/// Covariance of a planar pose (x, y, yaw): the upper triangle of the symmetric 3×3 matrix.
/// Units m² (xx, xy, yy), m·rad (xyaw, yyaw), rad² (yawyaw).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseCov {
    /// Var(x), m².
    pub xx: f64,
    /// Cov(x, y), m².
    pub xy: f64,
    /// Cov(x, yaw), m·rad.
    pub xyaw: f64,
    /// Var(y), m².
    pub yy: f64,
    /// Cov(y, yaw), m·rad.
    pub yyaw: f64,
    /// Var(yaw), rad².
    pub yawyaw: f64,
}

impl PoseCov {
    /// A diagonal covariance from standard deviations.
    pub fn diagonal(sigma_x_m: f64, sigma_y_m: f64, sigma_yaw_rad: f64) -> Self {
        Self {
            xx: sigma_x_m * sigma_x_m,
            xy: 0.0,
            xyaw: 0.0,
            yy: sigma_y_m * sigma_y_m,
            yyaw: 0.0,
            yawyaw: sigma_yaw_rad * sigma_yaw_rad,
        }
    }

    /// As a symmetric 3×3 matrix, rows and columns (x, y, yaw).
    pub fn to_matrix(&self) -> nalgebra::Matrix3<f64> {
        nalgebra::Matrix3::new(
            self.xx,
            self.xy,
            self.xyaw, //
            self.xy,
            self.yy,
            self.yyaw, //
            self.xyaw,
            self.yyaw,
            self.yawyaw,
        )
    }

    /// From a 3×3 matrix in (x, y, yaw), symmetrized (each off-diagonal is the mean of the two).
    pub fn from_matrix(m: &nalgebra::Matrix3<f64>) -> Self {
        Self {
            xx: m[(0, 0)],
            xy: 0.5 * (m[(0, 1)] + m[(1, 0)]),
            xyaw: 0.5 * (m[(0, 2)] + m[(2, 0)]),
            yy: m[(1, 1)],
            yyaw: 0.5 * (m[(1, 2)] + m[(2, 1)]),
            yawyaw: m[(2, 2)],
        }
    }

    /// Finite, variances non-negative, each covariance within Cauchy–Schwarz (necessary for a
    /// covariance, not sufficient: the full positive-semidefinite test is the receiver's).
    pub fn validate(&self) -> Check {
        covariance(
            [("xx", self.xx), ("yy", self.yy), ("yawyaw", self.yawyaw)],
            &[
                ("xy", self.xy, 0, 1),
                ("xyaw", self.xyaw, 0, 2),
                ("yyaw", self.yyaw, 1, 2),
            ],
        )
    }
}

// ---------------------------------------------------------------------------------------------
// lps/cameras/{cam}/observations (postcard)
// ---------------------------------------------------------------------------------------------

/// A raw (distorted) pixel centroid of one beacon element, with its covariance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ElementCentroid {
    /// Column, px (raw image, before undistortion).
    pub u_px: f64,
    /// Row, px (raw image, before undistortion).
    pub v_px: f64,
    /// Covariance of (u, v), px².
    pub cov: PixelCov,
}

impl ElementCentroid {
    /// Finite position, valid covariance.
    pub fn validate(&self) -> Check {
        finite("u_px", self.u_px)?;
        finite("v_px", self.v_px)?;
        self.cov.validate().map_err(|e| e.within("cov"))
    }
}

/// One beacon found in a frame: the four element centroids, tagged with a robot if the T's
/// geometry (or tracking) says whose it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeaconObservation {
    /// The robot this beacon was identified as, or `None` if the T matched no single design.
    pub robot: Option<String>,
    /// Centroids of elements A, B, C, D, in that order.
    pub elements: [ElementCentroid; 4],
    /// Detector's confidence that these four blobs are this beacon, in [0, 1] (1 = best).
    pub score: f64,
}

impl BeaconObservation {
    /// Valid robot id if any, valid centroids, score in [0, 1].
    pub fn validate(&self) -> Check {
        if let Some(robot) = &self.robot {
            id("robot", robot)?;
        }
        for (i, e) in self.elements.iter().enumerate() {
            e.validate()
                .map_err(|err| err.within(format_args!("elements[{i}]")))?;
        }
        at_least("score", self.score, 0.0)?;
        at_most("score", self.score, 1.0)
    }
}

/// A bright blob that passed the ellipse filters but belongs to no beacon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Blob {
    /// Centroid column, px (raw image).
    pub u_px: f64,
    /// Centroid row, px (raw image).
    pub v_px: f64,
    /// Area, px² (pixels in the blob).
    pub area_px2: f64,
    /// Covariance of the centroid, px².
    pub cov: PixelCov,
}

impl Blob {
    /// Finite centroid, non-negative area, valid covariance.
    pub fn validate(&self) -> Check {
        finite("u_px", self.u_px)?;
        finite("v_px", self.v_px)?;
        at_least("area_px2", self.area_px2, 0.0)?;
        self.cov.validate().map_err(|e| e.within("cov"))
    }
}

/// A rectangle of the image, half-open: columns `u_min_px..u_max_px`, rows
/// `v_min_px..v_max_px`, px.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelWindow {
    /// First column, px.
    pub u_min_px: u32,
    /// First row, px.
    pub v_min_px: u32,
    /// One past the last column, px.
    pub u_max_px: u32,
    /// One past the last row, px.
    pub v_max_px: u32,
}

/// Which part of the frame the detector scanned (paper §3.1).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scan {
    /// The whole frame (at start, periodically for newcomers, or after misses).
    FullFrame,
    /// Only these windows of interest, from predictions; a robot outside them was not looked
    /// for, which is not the same as not seen.
    Windows(Vec<PixelWindow>),
}

/// `lps/cameras/{cam}/observations`: what one camera saw in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Camera id (the `{cam}` key chunk).
    pub camera: String,
    /// Frame sequence number, counting from 0 at the edge agent's start.
    pub seq: u64,
    /// Capture (trigger) time, ns. Frames of one trigger instant share it.
    pub stamp_ns: u64,
    /// Image width, px.
    pub image_width_px: u32,
    /// Image height, px.
    pub image_height_px: u32,
    /// The part of the frame that was scanned.
    pub scan: Scan,
    /// Beacons found.
    pub beacons: Vec<BeaconObservation>,
    /// Blobs that passed the filters but belong to no beacon.
    pub blobs: Vec<Blob>,
}

impl Observation {
    /// Valid camera id, non-empty image, windows inside it, valid beacons and blobs.
    pub fn validate(&self) -> Check {
        id("camera", &self.camera)?;
        if self.image_width_px == 0 || self.image_height_px == 0 {
            return Err(Invalid::new(
                "image_width_px",
                Problem::Inconsistent("image has no pixels"),
            ));
        }
        if let Scan::Windows(windows) = &self.scan {
            for (i, w) in windows.iter().enumerate() {
                if w.u_min_px >= w.u_max_px
                    || w.v_min_px >= w.v_max_px
                    || w.u_max_px > self.image_width_px
                    || w.v_max_px > self.image_height_px
                {
                    return Err(Invalid::new(
                        format!("scan.windows[{i}]"),
                        Problem::Inconsistent("is empty or not inside the image"),
                    ));
                }
            }
        }
        for (i, b) in self.beacons.iter().enumerate() {
            b.validate()
                .map_err(|e| e.within(format_args!("beacons[{i}]")))?;
        }
        for (i, b) in self.blobs.iter().enumerate() {
            b.validate()
                .map_err(|e| e.within(format_args!("blobs[{i}]")))?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// lps/robots/{id}/prediction, odometry, setpoint (postcard)
// ---------------------------------------------------------------------------------------------

/// `lps/robots/{id}/prediction`: the fleet's predicted pose at the next capture time, from which
/// edges draw windows of interest (paper §3.1). The beacon's geometry (heights included) comes
/// from the robot's [`BeaconAdvert`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// Robot id.
    pub robot: String,
    /// The time the pose is predicted for (the next capture), ns.
    pub stamp_ns: u64,
    /// Predicted pose.
    pub pose: Pose2,
    /// Its covariance.
    pub cov: PoseCov,
}

impl Prediction {
    /// Valid id, pose and covariance.
    pub fn validate(&self) -> Check {
        id("robot", &self.robot)?;
        self.pose.validate().map_err(|e| e.within("pose"))?;
        self.cov.validate().map_err(|e| e.within("cov"))
    }
}

/// `lps/robots/{id}/odometry`: **cumulative** wheel travel since the agent started, so a lost
/// message loses nothing (the next one carries the sum).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Robot id.
    pub robot: String,
    /// Sequence number, +1 per message from the agent's start.
    pub seq: u64,
    /// Time of the encoder read, ns.
    pub stamp_ns: u64,
    /// Cumulative distance rolled by the left wheel, metres (negative when reversing).
    pub left_m: f64,
    /// Cumulative distance rolled by the right wheel, metres.
    pub right_m: f64,
}

impl Odometry {
    /// Valid id, finite distances.
    pub fn validate(&self) -> Check {
        id("robot", &self.robot)?;
        finite("left_m", self.left_m)?;
        finite("right_m", self.right_m)
    }
}

/// `lps/robots/{id}/setpoint`: wheel speeds to hold until `valid_until_ns`; after that the
/// robot agent stops the wheels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Setpoint {
    /// Robot id.
    pub robot: String,
    /// Sequence number, increasing; an agent ignores one not newer than the last it applied.
    pub seq: u64,
    /// Time the setpoint was computed for, ns.
    pub stamp_ns: u64,
    /// Left wheel ground speed V_L, m/s (positive forward).
    pub v_left_mps: f64,
    /// Right wheel ground speed V_R, m/s (positive forward).
    pub v_right_mps: f64,
    /// Deadline, ns: no later than this the wheels stop unless a newer setpoint came.
    pub valid_until_ns: u64,
}

impl Setpoint {
    /// Valid id, finite speeds, deadline not before the stamp.
    pub fn validate(&self) -> Check {
        id("robot", &self.robot)?;
        finite("v_left_mps", self.v_left_mps)?;
        finite("v_right_mps", self.v_right_mps)?;
        if self.valid_until_ns < self.stamp_ns {
            return Err(Invalid::new(
                "valid_until_ns",
                Problem::Inconsistent("is before stamp_ns"),
            ));
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// lps/sim/truth/{id}, lps/sim/clock (postcard)
// ---------------------------------------------------------------------------------------------

/// `lps/sim/truth/{id}`: the simulated robot's true pose, for the simulated camera and for
/// scoring. Never used by estimation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimTruth {
    /// Robot id.
    pub robot: String,
    /// Sim time of this pose, ns.
    pub stamp_ns: u64,
    /// True pose.
    pub pose: Pose2,
    /// True left wheel ground speed, m/s.
    pub v_left_mps: f64,
    /// True right wheel ground speed, m/s.
    pub v_right_mps: f64,
}

impl SimTruth {
    /// Valid id, pose and speeds.
    pub fn validate(&self) -> Check {
        id("robot", &self.robot)?;
        self.pose.validate().map_err(|e| e.within("pose"))?;
        finite("v_left_mps", self.v_left_mps)?;
        finite("v_right_mps", self.v_right_mps)
    }
}

/// `lps/sim/clock`: simulation time (ROS `use_sim_time` pattern).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimClock {
    /// Current sim time, ns.
    pub stamp_ns: u64,
    /// Sim seconds per wall second (1 = real time, 10 = accelerated, 0 = paused).
    pub time_scale: f64,
}

impl SimClock {
    /// Time scale finite and non-negative.
    pub fn validate(&self) -> Check {
        at_least("time_scale", self.time_scale, 0.0)
    }
}

// ---------------------------------------------------------------------------------------------
// lps/robots/{id}/mission (JSON)
// ---------------------------------------------------------------------------------------------

/// `lps/robots/{id}/mission`: where to go. JSON, e.g.
/// `{"goal": [2.0, 1.5], "heading_rad": 1.57, "via": [[1.0, 0.5]], "speed_mps": 0.3}`;
/// only `goal` is required.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    /// Destination (x, y) in the world, metres.
    pub goal: [f64; 2],
    /// Heading to arrive with, radians from +X (any finite value; normalized by the planner).
    #[serde(default)]
    pub heading_rad: Option<f64>,
    /// Points (x, y) to pass through on the way, in order, metres.
    #[serde(default)]
    pub via: Vec<[f64; 2]>,
    /// Cruise speed, m/s (capped by the robot's limit); the robot's limit if absent.
    #[serde(default)]
    pub speed_mps: Option<f64>,
    /// The client's name for this mission, echoed in [`MissionProgress::id`].
    #[serde(default)]
    pub id: Option<String>,
}

impl Mission {
    /// A mission to `goal` with nothing else set.
    pub fn to(goal: [f64; 2]) -> Self {
        Self {
            goal,
            heading_rad: None,
            via: Vec::new(),
            speed_mps: None,
            id: None,
        }
    }

    /// Finite points and heading, positive speed, at most [`MAX_VIA_POINTS`] via points.
    pub fn validate(&self) -> Check {
        point2("goal", &self.goal)?;
        if let Some(h) = self.heading_rad {
            finite("heading_rad", h)?;
        }
        if self.via.len() > MAX_VIA_POINTS {
            return Err(Invalid::new(
                "via",
                Problem::TooMany {
                    len: self.via.len(),
                    max: MAX_VIA_POINTS,
                },
            ));
        }
        for (i, p) in self.via.iter().enumerate() {
            point2(&format!("via[{i}]"), p)?;
        }
        if let Some(s) = self.speed_mps {
            positive("speed_mps", s)?;
        }
        if let Some(mission_id) = &self.id {
            id("id", mission_id)?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// lps/robots/{id}/state, lps/fleet/state (JSON)
// ---------------------------------------------------------------------------------------------

/// Where a robot's estimate comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LocalizationMode {
    /// Never localized yet: no pose.
    Uninitialized,
    /// Updated from cameras recently.
    Vision,
    /// No camera sees it: dead reckoning from odometry only (paper §6, test 3).
    OdometryOnly,
}

/// State of a robot's mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionStatus {
    /// No mission.
    Idle,
    /// Driving towards the goal.
    Active,
    /// Holding still until another robot clears the way.
    Waiting,
    /// Goal reached (and final heading, if one was asked).
    Reached,
    /// Given up on the way (see the reason).
    Aborted,
    /// Refused before starting: goal off the map, in an obstacle, unreachable (see the reason).
    Refused,
}

/// Progress of a robot's current (or last) mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionProgress {
    /// Status.
    pub status: MissionStatus,
    /// The mission's [`Mission::id`], if it had one.
    #[serde(default)]
    pub id: Option<String>,
    /// The mission's goal (x, y), metres.
    #[serde(default)]
    pub goal: Option<[f64; 2]>,
    /// Path length left to the goal, metres.
    #[serde(default)]
    pub remaining_m: Option<f64>,
    /// Why it was refused or aborted, for people.
    #[serde(default)]
    pub reason: Option<String>,
}

impl MissionProgress {
    /// No mission.
    pub fn idle() -> Self {
        Self {
            status: MissionStatus::Idle,
            id: None,
            goal: None,
            remaining_m: None,
            reason: None,
        }
    }

    /// Finite goal, non-negative remaining distance.
    pub fn validate(&self) -> Check {
        if let Some(g) = &self.goal {
            point2("goal", g)?;
        }
        if let Some(r) = self.remaining_m {
            at_least("remaining_m", r, 0.0)?;
        }
        Ok(())
    }
}

impl Default for MissionProgress {
    fn default() -> Self {
        Self::idle()
    }
}

/// Latency percentiles over a recent window of samples, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LatencyStats {
    /// Median, ns.
    pub p50_ns: u64,
    /// 99th percentile, ns.
    pub p99_ns: u64,
    /// Largest, ns.
    pub max_ns: u64,
    /// Number of samples the figures come from.
    pub samples: u64,
}

/// Counts of messages on one stream since the service started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MessageCounters {
    /// Payloads received.
    pub received: u64,
    /// Payloads that did not decode or validate.
    pub malformed: u64,
    /// Well-formed messages not used: stale, out of order, gated as outliers, too late.
    pub dropped: u64,
}

/// A pose estimate with its time and covariance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseEstimate {
    /// Time the estimate is for, ns.
    pub stamp_ns: u64,
    /// Estimated pose.
    pub pose: Pose2,
    /// Its covariance.
    pub cov: PoseCov,
}

impl PoseEstimate {
    /// Valid pose and covariance.
    pub fn validate(&self) -> Check {
        self.pose.validate().map_err(|e| e.within("pose"))?;
        self.cov.validate().map_err(|e| e.within("cov"))
    }
}

/// `lps/robots/{id}/state` (queryable reply): everything the fleet knows about one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotState {
    /// Robot id.
    pub robot: String,
    /// Latest estimate; `None` while [`LocalizationMode::Uninitialized`].
    #[serde(default)]
    pub estimate: Option<PoseEstimate>,
    /// Where the estimate comes from.
    pub mode: LocalizationMode,
    /// Cameras whose observations went into the latest vision update.
    #[serde(default)]
    pub cameras: Vec<String>,
    /// Capture time of the latest vision update, ns.
    #[serde(default)]
    pub last_vision_stamp_ns: Option<u64>,
    /// Age of the latest update (vision or odometry) when this reply was made, ns.
    #[serde(default)]
    pub last_update_age_ns: Option<u64>,
    /// Mission progress.
    #[serde(default)]
    pub mission: MissionProgress,
    /// Pipeline latency for this robot, capture to estimate published.
    #[serde(default)]
    pub latency: Option<LatencyStats>,
    /// Message counters by stream (`"odometry"`, `"observations"`, `"mission"`, ...).
    #[serde(default)]
    pub counters: BTreeMap<String, MessageCounters>,
}

impl RobotState {
    /// Valid ids, estimate and mission; an estimate unless uninitialized.
    pub fn validate(&self) -> Check {
        id("robot", &self.robot)?;
        match (&self.estimate, self.mode) {
            (Some(e), _) => e.validate().map_err(|err| err.within("estimate"))?,
            (None, LocalizationMode::Uninitialized) => {}
            (None, _) => {
                return Err(Invalid::new(
                    "estimate",
                    Problem::Inconsistent("is missing although the robot is localized"),
                ));
            }
        }
        ids("cameras", &self.cameras)?;
        self.mission.validate().map_err(|e| e.within("mission"))
    }
}

/// One camera as the fleet sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraStatus {
    /// Camera id.
    pub camera: String,
    /// Whether its edge agent's liveliness token is up.
    pub online: bool,
    /// Capture time of its latest observation, ns.
    #[serde(default)]
    pub last_stamp_ns: Option<u64>,
    /// Observations received per second, recently, Hz.
    #[serde(default)]
    pub rate_hz: f64,
    /// Robots it saw in its latest observation.
    #[serde(default)]
    pub robots: Vec<String>,
}

impl CameraStatus {
    /// Valid ids, non-negative rate.
    pub fn validate(&self) -> Check {
        id("camera", &self.camera)?;
        at_least("rate_hz", self.rate_hz, 0.0)?;
        ids("robots", &self.robots)
    }
}

/// `lps/fleet/state` (queryable reply): the whole fleet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetState {
    /// Time the reply was made, ns.
    pub stamp_ns: u64,
    /// Every known robot.
    #[serde(default)]
    pub robots: Vec<RobotState>,
    /// Every known camera.
    #[serde(default)]
    pub cameras: Vec<CameraStatus>,
    /// Message rates by stream (`"observations"`, `"odometry"`, `"setpoints"`, ...), Hz.
    #[serde(default)]
    pub rates_hz: BTreeMap<String, f64>,
    /// Message counters by stream, summed over robots and cameras.
    #[serde(default)]
    pub counters: BTreeMap<String, MessageCounters>,
    /// Pipeline latency over all robots, capture to estimate published.
    #[serde(default)]
    pub latency: Option<LatencyStats>,
}

impl FleetState {
    /// Every robot and camera valid, rates finite and non-negative.
    pub fn validate(&self) -> Check {
        for (i, r) in self.robots.iter().enumerate() {
            r.validate()
                .map_err(|e| e.within(format_args!("robots[{i}]")))?;
        }
        for (i, c) in self.cameras.iter().enumerate() {
            c.validate()
                .map_err(|e| e.within(format_args!("cameras[{i}]")))?;
        }
        for (name, rate) in &self.rates_hz {
            at_least(&format!("rates_hz[{name:?}]"), *rate, 0.0)?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// lps/robots/{id}/beacon (JSON)
// ---------------------------------------------------------------------------------------------

/// Positions of the four beacon elements in the robot frame (x forward, y left, z up), metres.
/// JSON keys `"A"`..`"D"`, as in the beacon registry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BeaconElements {
    /// Element A, the tip of the stem (forward), metres.
    #[serde(rename = "A")]
    pub a: [f64; 3],
    /// Element B, the left end of the bar, metres.
    #[serde(rename = "B")]
    pub b: [f64; 3],
    /// Element C, the robot's origin seen from above, metres.
    #[serde(rename = "C")]
    pub c: [f64; 3],
    /// Element D, the right end of the bar, metres.
    #[serde(rename = "D")]
    pub d: [f64; 3],
}

impl BeaconElements {
    /// A, B, C, D in that order.
    pub fn to_array(&self) -> [[f64; 3]; 4] {
        [self.a, self.b, self.c, self.d]
    }

    /// From A, B, C, D in that order.
    pub fn from_array(elements: [[f64; 3]; 4]) -> Self {
        let [a, b, c, d] = elements;
        Self { a, b, c, d }
    }
}

/// `lps/robots/{id}/beacon` (queryable reply): a robot's beacon design, so edges and the fleet
/// learn new robots without a central file. The JSON is one entry of the beacon registry
/// (DESIGN.md): `{"robot": "r1", "element_diameter": 0.02, "elements": {"A": [..], ..}}`.
/// Checked here for finite numbers only; whether it is a real T is `crate::beacon`'s check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeaconAdvert {
    /// Robot id.
    pub robot: String,
    /// Diameter of each disc, metres.
    pub element_diameter: f64,
    /// Element positions in the robot frame, metres.
    pub elements: BeaconElements,
    /// Distance between the wheels' contact points, metres: the fleet's odometry model needs it
    /// (eq. 38–39). Absent from a plain registry entry.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_base_m: Option<f64>,
}

impl BeaconAdvert {
    /// Valid id, positive diameter, finite positions.
    pub fn validate(&self) -> Check {
        id("robot", &self.robot)?;
        positive("element_diameter", self.element_diameter)?;
        for (name, p) in ["A", "B", "C", "D"].iter().zip(self.elements.to_array()) {
            for v in p {
                finite(&format!("elements.{name}"), v)?;
            }
        }
        if let Some(b) = self.wheel_base_m {
            positive("wheel_base_m", b)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_interpolate_the_short_way_round_and_move_along_exact_arcs() {
        use std::f64::consts::FRAC_PI_2;
        let p = |x_m, y_m, yaw_rad| Pose2 { x_m, y_m, yaw_rad };
        // From just below +π to just above −π is 0.2 rad, not 2π − 0.2.
        let m = p(0.0, 0.0, PI - 0.1).lerp(&p(2.0, 4.0, -PI + 0.1), 0.25);
        assert!((m.x_m - 0.5).abs() < 1e-12 && (m.y_m - 1.0).abs() < 1e-12);
        assert!((m.yaw_rad - (PI - 0.05)).abs() < 1e-12, "{m:?}");
        // A quarter circle of radius 1 from the origin heading +x ends at (1, 1) heading +y.
        let q = p(0.0, 0.0, 0.0).along_arc(FRAC_PI_2, FRAC_PI_2);
        assert!(
            (q.x_m - 1.0).abs() < 1e-12 && (q.y_m - 1.0).abs() < 1e-12,
            "{q:?}"
        );
        assert!((q.yaw_rad - FRAC_PI_2).abs() < 1e-12);
        // No turn: straight ahead.
        let s = p(1.0, 2.0, FRAC_PI_2).along_arc(0.5, 0.0);
        assert!(
            (s.x_m - 1.0).abs() < 1e-12 && (s.y_m - 2.5).abs() < 1e-12,
            "{s:?}"
        );
    }

    #[test]
    fn names_the_bad_field_with_its_path() {
        let mut obs = Observation {
            camera: "c1".into(),
            seq: 0,
            stamp_ns: 0,
            image_width_px: 10,
            image_height_px: 10,
            scan: Scan::FullFrame,
            beacons: vec![BeaconObservation {
                robot: None,
                elements: [ElementCentroid {
                    u_px: 1.0,
                    v_px: 1.0,
                    cov: PixelCov::isotropic(0.1),
                }; 4],
                score: 1.0,
            }],
            blobs: Vec::new(),
        };
        assert_eq!(obs.validate(), Ok(()));
        if let Some(b) = obs.beacons.first_mut() {
            b.elements[2].cov.uu = -1.0;
        }
        let err = obs.validate().err();
        assert_eq!(
            err.as_ref().map(|e| e.field.as_str()),
            Some("beacons[0].elements[2].cov.uu")
        );
        assert_eq!(
            err.map(|e| e.to_string()).as_deref(),
            Some("beacons[0].elements[2].cov.uu is -1, below the minimum 0")
        );
    }

    #[test]
    fn rejects_a_correlation_above_one() {
        let cov = PixelCov {
            uu: 1.0,
            uv: 1.5,
            vv: 1.0,
        };
        assert!(cov.validate().is_err());
        let perfectly_correlated = PixelCov {
            uu: 2.0,
            uv: 2.0,
            vv: 2.0,
        };
        assert_eq!(perfectly_correlated.validate(), Ok(()));
    }

    #[test]
    fn pose_cov_matrix_round_trips_and_symmetrizes() {
        let c = PoseCov {
            xx: 1.0,
            xy: 0.1,
            xyaw: 0.2,
            yy: 2.0,
            yyaw: 0.3,
            yawyaw: 3.0,
        };
        assert_eq!(PoseCov::from_matrix(&c.to_matrix()), c);
        let mut m = c.to_matrix();
        m[(1, 0)] = 0.3;
        assert!((PoseCov::from_matrix(&m).xy - 0.2).abs() < 1e-15);
    }

    #[test]
    fn accepts_yaw_of_minus_pi_from_atan2() {
        let pose = Pose2 {
            x_m: 0.0,
            y_m: 0.0,
            yaw_rad: (-0.0f64).atan2(-1.0),
        };
        assert_eq!(pose.validate(), Ok(()));
        let pose = Pose2 {
            yaw_rad: 3.5,
            ..pose
        };
        assert!(pose.validate().is_err());
    }

    #[test]
    fn localized_state_needs_an_estimate() {
        let mut s = RobotState {
            robot: "r1".into(),
            estimate: None,
            mode: LocalizationMode::Uninitialized,
            cameras: Vec::new(),
            last_vision_stamp_ns: None,
            last_update_age_ns: None,
            mission: MissionProgress::idle(),
            latency: None,
            counters: BTreeMap::new(),
        };
        assert_eq!(s.validate(), Ok(()));
        s.mode = LocalizationMode::OdometryOnly;
        assert!(s.validate().is_err());
    }
}
