//! The monitoring replies (JSON): `lps/robots/{id}/state` and `lps/fleet/state`, with their
//! parts (mission progress, latency, counters, camera status).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::validate::{Check, Invalid, InvalidReason, at_least, finite, id, ids, point2};
use super::values::PoseEstimate;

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
    /// Holding still until another robot has passed, or until the fleet finds a way (see the
    /// reason: for whom, until when).
    Waiting,
    /// Goal reached (and final heading, if one was asked).
    Reached,
    /// Given up on the way (see the reason).
    Aborted,
    /// Refused before starting: goal off the map, in an obstacle, unreachable (see the reason).
    Refused,
    /// Ended by a client's `{"cancel": true}`; the robot stopped where it was.
    Cancelled,
    /// Waiting in the robot's queue behind the mission under way.
    Queued,
}

impl MissionStatus {
    /// The status's JSON name (`"waiting"`), for people as well.
    pub fn as_str(self) -> &'static str {
        match self {
            MissionStatus::Idle => "idle",
            MissionStatus::Active => "active",
            MissionStatus::Waiting => "waiting",
            MissionStatus::Reached => "reached",
            MissionStatus::Aborted => "aborted",
            MissionStatus::Refused => "refused",
            MissionStatus::Cancelled => "cancelled",
            MissionStatus::Queued => "queued",
        }
    }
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
    /// Time left to the goal along the planned speed profile, seconds (from now, if the robot
    /// keeps to the plan; waiting adds to it).
    #[serde(default)]
    pub eta_s: Option<f64>,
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
            eta_s: None,
            reason: None,
        }
    }

    /// Finite goal, non-negative remaining distance and time.
    pub fn validate(&self) -> Check {
        if let Some(g) = &self.goal {
            point2("goal", g)?;
        }
        if let Some(r) = self.remaining_m {
            at_least("remaining_m", r, 0.0)?;
        }
        if let Some(t) = self.eta_s {
            at_least("eta_s", t, 0.0)?;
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

/// Every latency sample since the service started, counted in buckets as a Prometheus
/// histogram counts them: `counts[i]` samples were at most `le_ns[i]` (cumulative, the bounds
/// increasing); `count` samples in all, summing to `sum_ns`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LatencyHistogram {
    /// Each bucket's upper bound, ns.
    pub le_ns: Vec<u64>,
    /// Samples at most each bound.
    pub counts: Vec<u64>,
    /// All samples.
    pub count: u64,
    /// Their sum, ns.
    pub sum_ns: u64,
}

impl LatencyHistogram {
    /// As many counts as bounds, the bounds increasing, the counts not decreasing and none
    /// over `count`.
    pub fn validate(&self) -> Check {
        let bad = |reason: &'static str| {
            Err(Invalid::new(
                "latency_histogram",
                InvalidReason::Inconsistent(reason),
            ))
        };
        if self.le_ns.len() != self.counts.len() {
            return bad("has not as many counts as bounds");
        }
        if self.le_ns.windows(2).any(|w| w[0] >= w[1]) {
            return bad("has bounds that do not increase");
        }
        if self.counts.windows(2).any(|w| w[0] > w[1])
            || self.counts.last().is_some_and(|&c| c > self.count)
        {
            return bad("has counts that are not cumulative, or over the count of samples");
        }
        Ok(())
    }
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

/// `lps/cameras/{cam}/counters` and `lps/robots/{id}/counters` (JSON, queryable): an edge's or a
/// robot agent's own message counters by stream (its inputs: predictions, setpoints, ROS 2
/// images and odometry, ...), what the fleet's state cannot see.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AgentCounters {
    /// `edge` or `robot`.
    pub role: String,
    /// The camera's or the robot's id.
    pub id: String,
    /// Message counters by stream.
    #[serde(default)]
    pub counters: BTreeMap<String, MessageCounters>,
}

impl AgentCounters {
    /// A valid role and id.
    pub fn validate(&self) -> Check {
        id("role", &self.role)?;
        id("id", &self.id)
    }
}

/// `lps/cameras/{cam}/source` (JSON, queryable): whether an edge's frame source gives frames
/// and, when it does not, why (a GStreamer pipeline that stalled, ended or failed to start, and
/// when it is tried again). What the fleet's `online` cannot say: the fleet sees only that
/// observations stopped.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CameraSource {
    /// The camera's id.
    pub camera: String,
    /// The source as `lps edge --source` names it.
    pub source: String,
    /// Whether it gives frames: since its latest frame, until a fault.
    pub online: bool,
    /// Why not, when it does not (`no frame yet` before the first).
    #[serde(default)]
    pub reason: Option<String>,
    /// While offline, how long until the source is tried again, s.
    #[serde(default)]
    pub retry_in_s: Option<f64>,
}

impl CameraSource {
    /// A valid camera id, a finite non-negative retry delay.
    pub fn validate(&self) -> Check {
        id("camera", &self.camera)?;
        if let Some(t) = self.retry_in_s {
            at_least("retry_in_s", t, 0.0)?;
        }
        Ok(())
    }
}

/// The fleet's answer to the latest request put on a robot's mission key (a mission or a
/// cancel, or bytes that are neither): a client that put one finds out here whether it was
/// taken, even when the robot's [`MissionProgress`] still shows the mission under way (a refused
/// mission leaves it running). A query on the mission key gets it as its reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionAnswer {
    /// The request's id (the mission's, or the cancel's), if it had one that could be read.
    #[serde(default)]
    pub id: Option<String>,
    /// What the request became: `active`, `waiting` or `queued` (taken), `refused` (with the
    /// reason), `cancelled` (a cancel that ended a mission).
    pub status: MissionStatus,
    /// Why it was refused, or what the fleet changed in taking it (a speed clamped), for people.
    #[serde(default)]
    pub reason: Option<String>,
    /// When the fleet answered, fleet clock, ns: the time the request came.
    pub stamp_ns: u64,
    /// The request's first characters (escaped, cut), when it had no id to be told by.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub request: Option<String>,
    /// The cruise speed the mission was taken with when it is not the one asked for (clamped
    /// to the robot's limit), m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
}

impl MissionAnswer {
    /// A valid id and, when given, a finite speed.
    pub fn validate(&self) -> Check {
        if let Some(mission_id) = &self.id {
            id("id", mission_id)?;
        }
        if let Some(s) = self.speed_mps {
            finite("speed_mps", s)?;
        }
        Ok(())
    }
}

/// One view of a vision update ([`RobotState::views`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FixView {
    /// Camera id.
    pub camera: String,
    /// Its capture stamp, ns of the fleet's clock.
    pub stamp_ns: u64,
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
    /// The views that made the latest vision update: each camera with its capture stamp (a
    /// view of another instant carried to the update's along the robot's motion).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub views: Vec<FixView>,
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
    /// The planned path of the mission under way (its current leg, up to the next stop), points
    /// (x, y) about [`SHOWN_PATH_SPACING_M`] apart, ends included; empty when there is none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub path: Vec<[f64; 2]>,
    /// The answer to the latest request on the robot's mission key.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub answer: Option<MissionAnswer>,
}

/// Spacing of the points of [`RobotState::path`], metres: fine enough to draw the spline as a
/// polyline, coarse enough to keep a state reply small.
pub const SHOWN_PATH_SPACING_M: f64 = 0.1;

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
                    InvalidReason::Inconsistent("is missing although the robot is localized"),
                ));
            }
        }
        ids("cameras", &self.cameras)?;
        for (i, v) in self.views.iter().enumerate() {
            id(&format!("views[{i}].camera"), &v.camera)?;
        }
        for (i, p) in self.path.iter().enumerate() {
            point2(&format!("path[{i}]"), p)?;
        }
        if let Some(answer) = &self.answer {
            answer.validate().map_err(|e| e.within("answer"))?;
        }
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
    /// How its pose is known, and whether its views are fused.
    #[serde(default)]
    pub placement: CameraPlacement,
    /// Its optical centre in the world (metres) as the fleet uses it or, while it is being
    /// placed, as the latest adjustment puts it.
    #[serde(default)]
    pub centre_m: Option<[f64; 3]>,
    /// The standard deviations of that centre along world x, y, z (metres) and of its rotation
    /// about them (degrees), when the fleet placed it from the robots.
    #[serde(default)]
    pub centre_std_m: Option<[f64; 3]>,
    #[serde(default)]
    pub rotation_std_deg: Option<[f64; 3]>,
    /// The median of its recent reprojection residuals against robot poses the other cameras
    /// measured (raw pixels): what tells a camera that has moved.
    #[serde(default)]
    pub residual_px: Option<f64>,
}

/// How the fleet knows a camera's pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraPlacement {
    /// From its camera file (a survey, `lps calibrate`): fused.
    #[default]
    Given,
    /// Not yet known well enough: being placed from the robots it sees with other cameras;
    /// not fused.
    Placing,
    /// Placed by the fleet from the robots: fused.
    Placed,
    /// Its views no longer fit the other cameras' (knocked, turned): not fused, being placed
    /// again.
    Moved,
}

impl CameraPlacement {
    /// Whether the fleet fuses the camera's views.
    pub fn is_fused(self) -> bool {
        matches!(self, CameraPlacement::Given | CameraPlacement::Placed)
    }

    pub fn name(self) -> &'static str {
        match self {
            CameraPlacement::Given => "given",
            CameraPlacement::Placing => "placing",
            CameraPlacement::Placed => "placed",
            CameraPlacement::Moved => "moved",
        }
    }
}

impl CameraStatus {
    /// Valid ids, non-negative rate, finite placement figures.
    pub fn validate(&self) -> Check {
        id("camera", &self.camera)?;
        at_least("rate_hz", self.rate_hz, 0.0)?;
        for (field, v) in [
            ("centre_m", &self.centre_m),
            ("centre_std_m", &self.centre_std_m),
            ("rotation_std_deg", &self.rotation_std_deg),
        ] {
            if let Some(v) = v {
                for (i, x) in v.iter().enumerate() {
                    finite(&format!("{field}[{i}]"), *x)?;
                }
            }
        }
        if let Some(r) = self.residual_px {
            at_least("residual_px", r, 0.0)?;
        }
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
    /// Each edge's and robot agent's clock as it last told the fleet (distributed roles: their
    /// offset to the fleet's clock, its uncertainty and their last exchange).
    #[serde(default)]
    pub clocks: Vec<super::RoleClock>,
    /// The same latency, every sample since the fleet started, in buckets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_histogram: Option<LatencyHistogram>,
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
        for (i, c) in self.clocks.iter().enumerate() {
            c.validate()
                .map_err(|e| e.within(format_args!("clocks[{i}]")))?;
        }
        if let Some(h) = &self.latency_histogram {
            h.validate()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_status_word_is_its_json_name() {
        use MissionStatus::*;
        for st in [Idle, Active, Waiting, Reached, Aborted, Refused, Cancelled] {
            let json = serde_json::to_string(&st).ok();
            assert_eq!(json, Some(format!("\"{}\"", st.as_str())));
        }
    }

    #[test]
    fn localized_state_needs_an_estimate() {
        let mut s = RobotState {
            robot: "r1".into(),
            estimate: None,
            mode: LocalizationMode::Uninitialized,
            cameras: Vec::new(),
            views: vec![],
            last_vision_stamp_ns: None,
            last_update_age_ns: None,
            mission: MissionProgress::idle(),
            latency: None,
            counters: BTreeMap::new(),
            path: Vec::new(),
            answer: None,
        };
        assert_eq!(s.validate(), Ok(()));
        s.mode = LocalizationMode::OdometryOnly;
        assert!(s.validate().is_err());
    }
}
