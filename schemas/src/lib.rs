//! The shared vocabulary of LPS: every part speaks through these types.
//!
//! - [`camera`]: the camera model of paper §2.2 (pinhole + plumb-bob distortion, Melen
//!   undistortion) and the camera file (JSON, ROS `camera_info` keys; ROS YAML read too).
//! - [`beacon`]: the T beacon (paper §2.1) and the beacon registry file.
//! - [`target`]: the calibration target pattern file and the pose file.
//! - [`scenario`]: scenario files (the simulated world: map, cameras, robots, lighting,
//!   missions, sim settings); [`simclock`]: sim time with a time scale.
//! - [`messages`], [`codec`], [`keys`]: the wire (postcard messages with a wire version,
//!   one `encode`/`decode` pair, key-expression builders).
//!
//! Frames and units are DESIGN.md's: world right-handed, metres, Z up; camera and pixels as in
//! OpenCV; time in `u64` nanoseconds.

pub mod beacon;
pub mod camera;
pub mod clock;
pub mod codec;
pub mod files;
pub mod keys;
pub mod messages;
#[cfg(feature = "zenoh")]
pub mod net;
pub mod scenario;
pub mod simclock;
pub mod target;

pub use codec::{decode, encode};
