//! The shared vocabulary of LPS: every part speaks through these types.
//!
//! Layers, each importing only those below it:
//! 1. [`geometry`] (angles and their one wrap, the planar pose, polygons, walls), [`keys`]
//!    (key-expression builders and ids), [`files`] (reading files field by field).
//! 2. [`camera`]: the camera model of paper §2.2 (pinhole + plumb-bob distortion, Melen
//!    undistortion) and the camera file (JSON, ROS `camera_info` keys; ROS YAML read too);
//!    [`beacon`]: the T beacon (paper §2.1) and the beacon registry file.
//! 3. [`messages`], [`codec`]: the wire (postcard messages with a wire version, one
//!    `encode`/`decode` pair); [`ros2`]: ROS 2's wire (CDR messages, rmw_zenoh's keys).
//! 4. [`simclock`], [`clock`]: sim time with a time scale; [`timesync`]: a role's clock set
//!    against the fleet's; [`target`]: the calibration target
//!    pattern file and the pose file; [`scenario`]: scenario files (the simulated world: map,
//!    cameras, robots, lighting, missions, sim settings); `net` (feature `zenoh`): the role
//!    set-up shared by every transport.
//!
//! Frames and units are docs/DESIGN.md's: world right-handed, metres, Z up; camera and pixels as in
//! OpenCV; time in `u64` nanoseconds.

pub mod beacon;
pub mod camera;
pub mod clock;
pub mod codec;
pub mod files;
pub mod geometry;
pub mod keys;
pub mod messages;
pub mod mix;
#[cfg(feature = "zenoh")]
pub mod net;
pub mod ros2;
pub mod scenario;
pub mod simclock;
pub mod target;
pub mod timesync;

pub use codec::{decode, encode};
