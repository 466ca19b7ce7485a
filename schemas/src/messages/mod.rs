//! The messages of the LPS wire, one type per key of docs/DESIGN.md.
//!
//! Hot-path messages are postcard ([`crate::codec::WireMessage`]): [`Observation`],
//! [`Prediction`], [`Odometry`], [`Setpoint`], [`SimTruth`], [`SimClock`], [`CameraFrame`], [`ClockQuery`], [`ClockReply`]. On the wire each is
//! the varint [`WIRE_VERSION`] followed by the struct's fields in declaration order, so **the
//! field order here is the wire layout** (pinned by `schemas/tests/wire_golden.rs`).
//! Monitoring replies, missions and beacon adverts are JSON ([`crate::codec::JsonMessage`]):
//! [`Mission`], [`RobotState`], [`FleetState`], [`BeaconAdvert`]; they carry `"wire_version":
//! JSON_VERSION` (optional on input) and unknown keys are ignored.
//!
//! Units are in the field names (`_m`, `_rad`, `_ns`, `_px`, `_mps`, `_hz`) or, for the small
//! value types ([`crate::geometry::Pose2`], [`PixelCov`], [`PoseCov`]), on the type. Frames are docs/DESIGN.md's:
//! world right-handed, metres, Z up, yaw from +X counter-clockwise; pixels (u, v) as in OpenCV,
//! origin at the centre of the top-left pixel. Times are `u64` nanoseconds of the physical
//! event (capture, encoder read), on the host clock or the sim clock.
//!
//! Every message has a `validate()` (run by [`crate::decode`] and [`crate::encode`]) that
//! refuses what would corrupt a receiver's state: non-finite numbers, negative variances,
//! covariances that are not covariances, ids that are not key chunks
//! ([`crate::keys::validate_id`]).
//!
//! One module per subject: the validation error and checks, the shared values, then the
//! messages by stream. Their items are re-exported here, so `messages::Observation` is the
//! path to use.

mod advert;
mod clock;
mod frame;
mod mission;
mod motion;
mod observation;
mod sim;
mod state;
mod validate;
mod values;

pub use advert::{
    AdvertError, BeaconAdvert, BeaconElements, DEFAULT_MAX_ACCEL_MPS2, DEFAULT_MAX_SPEED_MPS,
    DEFAULT_WHEEL_BASE_M,
};
pub use clock::{ClockQuery, ClockReply, ClockReport, RoleClock};
pub use frame::{CameraFrame, MAX_FRAME_PIXELS};
pub use mission::{MAX_HEADING_RAD, MAX_MISSION_BYTES, Mission, MissionCancel, MissionRequest};
pub use motion::{Odometry, Prediction, Setpoint};
pub use observation::{BeaconObservation, Blob, ElementCentroid, Observation, PixelWindow, Scan};
pub use sim::{SimClock, SimTruth};
pub use state::{
    AgentCounters, CameraPlacement, CameraSource, CameraStatus, FixView, FleetState,
    LatencyHistogram, LatencyStats, LocalizationMode, MessageCounters, MissionAnswer,
    MissionProgress, MissionStatus, RobotState, SHOWN_PATH_SPACING_M,
};
pub use validate::{Invalid, InvalidReason, Readable};
pub use values::{PixelCov, PoseCov, PoseEstimate};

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
