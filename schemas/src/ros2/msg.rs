//! The ROS 2 messages LPS speaks, as plain Rust structs with their CDR encoding: time and
//! header, the geometry_msgs poses, twists and transforms, nav_msgs odometry and path, tf2
//! transforms and sensor_msgs images.
//!
//! Fields keep their ROS names and ROS units: metres for positions and translations, metres per
//! second and radians per second for twists, unit quaternions (x, y, z, w) for orientations,
//! covariances as row-major 6×6 matrices over (x, y, z, rotation about X, Y, Z) in those units
//! squared, stamps in seconds and nanoseconds. Every struct has `encode` (the CDR payload, the
//! encapsulation header included) and `decode` (which never panics, see [`super::cdr`]); the
//! [`RosMessage`] trait adds the DDS type name and the RIHS01 type hash of ROS 2 Jazzy that
//! rmw_zenoh puts in key expressions. The bytes agree with rosbags' `serialize_cdr` (checked by
//! `schemas/tests/ros2_cdr.rs` against `tools/ros2_fixtures.py`'s fixtures).

use super::cdr::{CdrError, Reader, Writer};
use crate::geometry::{Pose2, wrap_angle};

/// Nanoseconds in one second.
const NS_PER_S: u64 = 1_000_000_000;
/// Elements of a 6×6 covariance matrix.
pub const COVARIANCE_LEN: usize = 36;

/// A message's fields in CDR without the encapsulation header: what nesting builds on.
pub trait CdrFields: Sized {
    /// The fewest bytes the fields can take, padding aside: bounds a sequence's count by the
    /// bytes left before anything is allocated.
    const MIN_CDR_BYTES: usize;
    /// Writes the fields, aligned as CDR wants.
    fn write_fields(&self, w: &mut Writer);
    /// Reads the fields.
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError>;
}

/// A ROS 2 message as rmw_zenoh carries it on a topic.
pub trait RosMessage: Sized {
    /// The DDS mangled type name of rmw_zenoh's key expressions
    /// (`geometry_msgs::msg::dds_::Twist_`).
    const TYPE_NAME: &'static str;
    /// The RIHS01 type hash of ROS 2 Jazzy (`RIHS01_` and 64 hex digits).
    const TYPE_HASH: &'static str;
    /// The CDR payload, encapsulation header included.
    fn encode(&self) -> Vec<u8>;
    /// Reads a CDR payload; refuses trailing bytes beyond 3 bytes of zero padding.
    fn decode(bytes: &[u8]) -> Result<Self, CdrError>;
}

/// The inherent `encode`/`decode` of a message from its [`CdrFields`].
macro_rules! cdr_codec {
    ($($ty:ident),* $(,)?) => {$(
        impl $ty {
            /// The CDR payload, encapsulation header included.
            pub fn encode(&self) -> Vec<u8> {
                let mut w = Writer::with_capacity(<Self as CdrFields>::MIN_CDR_BYTES + 8);
                self.write_fields(&mut w);
                w.finish()
            }

            /// Reads a CDR payload; refuses trailing bytes beyond 3 bytes of zero padding.
            pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
                let mut r = Reader::new(bytes)?;
                let v = <Self as CdrFields>::read_fields(&mut r)?;
                r.finish()?;
                Ok(v)
            }
        }
    )*};
}

/// [`RosMessage`] from the inherent `encode`/`decode`.
macro_rules! ros_message {
    ($($ty:ident => $name:literal, $hash:literal;)*) => {$(
        impl RosMessage for $ty {
            const TYPE_NAME: &'static str = $name;
            const TYPE_HASH: &'static str = $hash;
            fn encode(&self) -> Vec<u8> {
                $ty::encode(self)
            }
            fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
                $ty::decode(bytes)
            }
        }
    )*};
}

/// `builtin_interfaces/msg/Time`: a stamp as whole seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    /// Whole seconds (negative before the epoch).
    pub sec: i32,
    /// Nanoseconds within the second, 0 to 999 999 999 when normalized.
    pub nanosec: u32,
}

impl Time {
    /// The stamp of `stamp_ns` nanoseconds, saturating at `i32::MAX` s + 999 999 999 ns (past
    /// 2038-01-19 for Unix-epoch stamps).
    pub fn from_ns(stamp_ns: u64) -> Time {
        match i32::try_from(stamp_ns / NS_PER_S) {
            Ok(sec) => Time {
                sec,
                // The remainder is below 10^9.
                nanosec: u32::try_from(stamp_ns % NS_PER_S).unwrap_or(u32::MAX),
            },
            Err(_) => Time {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        }
    }

    /// The stamp in nanoseconds, `None` if it is negative (or overflows `u64`). A nanosecond
    /// field of a second or more (not normalized) is added as it is, as rclcpp does.
    pub fn to_ns(&self) -> Option<u64> {
        let sec = u64::try_from(self.sec).ok()?;
        sec.checked_mul(NS_PER_S)?
            .checked_add(u64::from(self.nanosec))
    }
}

impl CdrFields for Time {
    const MIN_CDR_BYTES: usize = 8;
    fn write_fields(&self, w: &mut Writer) {
        w.write_i32(self.sec);
        w.write_u32(self.nanosec);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Time {
            sec: r.read_i32("Time.sec")?,
            nanosec: r.read_u32("Time.nanosec")?,
        })
    }
}

/// `std_msgs/msg/Header`: when and in which frame the data holds.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Header {
    /// Time of the data.
    pub stamp: Time,
    /// The coordinate frame (`map`, `odom`, `base_link`, ...).
    pub frame_id: String,
}

impl CdrFields for Header {
    // A string takes at least its u32 length and the NUL.
    const MIN_CDR_BYTES: usize = Time::MIN_CDR_BYTES + 5;
    fn write_fields(&self, w: &mut Writer) {
        self.stamp.write_fields(w);
        w.write_string(&self.frame_id);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Header {
            stamp: Time::read_fields(r)?,
            frame_id: r.read_string("Header.frame_id")?,
        })
    }
}

/// `geometry_msgs/msg/Point`: a position, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    /// X, metres.
    pub x: f64,
    /// Y, metres.
    pub y: f64,
    /// Z, metres.
    pub z: f64,
}

impl CdrFields for Point {
    const MIN_CDR_BYTES: usize = 24;
    fn write_fields(&self, w: &mut Writer) {
        w.write_f64(self.x);
        w.write_f64(self.y);
        w.write_f64(self.z);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Point {
            x: r.read_f64("Point.x")?,
            y: r.read_f64("Point.y")?,
            z: r.read_f64("Point.z")?,
        })
    }
}

/// `geometry_msgs/msg/Quaternion`: an orientation (x, y, z, w), unit norm by convention. The
/// default is the identity, as ROS's (`w = 1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    /// X (vector part).
    pub x: f64,
    /// Y (vector part).
    pub y: f64,
    /// Z (vector part).
    pub z: f64,
    /// W (scalar part).
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::IDENTITY
    }
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// The rotation by `yaw_rad` about +Z (counter-clockwise seen from above, radians).
    pub fn from_yaw(yaw_rad: f64) -> Quaternion {
        let (s, c) = (yaw_rad / 2.0).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The heading of the rotated +X axis from +X about +Z (the Z-Y-X yaw), radians in (−π, π].
    /// Independent of the quaternion's norm; 0 for the zero quaternion.
    pub fn yaw_rad(&self) -> f64 {
        let Quaternion { x, y, z, w } = *self;
        wrap_angle((2.0 * (w * z + x * y)).atan2(w * w + x * x - y * y - z * z))
    }
}

impl CdrFields for Quaternion {
    const MIN_CDR_BYTES: usize = 32;
    fn write_fields(&self, w: &mut Writer) {
        w.write_f64(self.x);
        w.write_f64(self.y);
        w.write_f64(self.z);
        w.write_f64(self.w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Quaternion {
            x: r.read_f64("Quaternion.x")?,
            y: r.read_f64("Quaternion.y")?,
            z: r.read_f64("Quaternion.z")?,
            w: r.read_f64("Quaternion.w")?,
        })
    }
}

/// `geometry_msgs/msg/Pose`: a position (metres) and an orientation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Position, metres.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// The planar pose at (`x_m`, `y_m`, 0) heading `yaw_rad` about +Z.
    pub fn planar(x_m: f64, y_m: f64, yaw_rad: f64) -> Pose {
        Pose {
            position: Point {
                x: x_m,
                y: y_m,
                z: 0.0,
            },
            orientation: Quaternion::from_yaw(yaw_rad),
        }
    }

    /// The heading about +Z, radians in (−π, π] (see [`Quaternion::yaw_rad`]).
    pub fn yaw_rad(&self) -> f64 {
        self.orientation.yaw_rad()
    }

    /// The planar pose: x, y and the heading; z and any roll and pitch are dropped.
    pub fn to_pose2(&self) -> Pose2 {
        Pose2 {
            x_m: self.position.x,
            y_m: self.position.y,
            yaw_rad: self.yaw_rad(),
        }
    }
}

impl From<Pose2> for Pose {
    fn from(p: Pose2) -> Pose {
        Pose::planar(p.x_m, p.y_m, p.yaw_rad)
    }
}

impl CdrFields for Pose {
    const MIN_CDR_BYTES: usize = Point::MIN_CDR_BYTES + Quaternion::MIN_CDR_BYTES;
    fn write_fields(&self, w: &mut Writer) {
        self.position.write_fields(w);
        self.orientation.write_fields(w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Pose {
            position: Point::read_fields(r)?,
            orientation: Quaternion::read_fields(r)?,
        })
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`: a pose and its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6×6 covariance over (x, y, z in m; rotation about X, Y, Z in rad), units
    /// squared.
    pub covariance: [f64; COVARIANCE_LEN],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; COVARIANCE_LEN],
        }
    }
}

impl CdrFields for PoseWithCovariance {
    const MIN_CDR_BYTES: usize = Pose::MIN_CDR_BYTES + 8 * COVARIANCE_LEN;
    fn write_fields(&self, w: &mut Writer) {
        self.pose.write_fields(w);
        w.write_f64_array(&self.covariance);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(PoseWithCovariance {
            pose: Pose::read_fields(r)?,
            covariance: r.read_f64_array("PoseWithCovariance.covariance")?,
        })
    }
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`: an uncertain pose at a time, in a frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseWithCovarianceStamped {
    /// Stamp and frame of the pose.
    pub header: Header,
    /// The pose and its covariance.
    pub pose: PoseWithCovariance,
}

impl CdrFields for PoseWithCovarianceStamped {
    const MIN_CDR_BYTES: usize = Header::MIN_CDR_BYTES + PoseWithCovariance::MIN_CDR_BYTES;
    fn write_fields(&self, w: &mut Writer) {
        self.header.write_fields(w);
        self.pose.write_fields(w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(PoseWithCovarianceStamped {
            header: Header::read_fields(r)?,
            pose: PoseWithCovariance::read_fields(r)?,
        })
    }
}

/// `geometry_msgs/msg/PoseStamped`: a pose at a time, in a frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Stamp and frame of the pose.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl CdrFields for PoseStamped {
    const MIN_CDR_BYTES: usize = Header::MIN_CDR_BYTES + Pose::MIN_CDR_BYTES;
    fn write_fields(&self, w: &mut Writer) {
        self.header.write_fields(w);
        self.pose.write_fields(w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(PoseStamped {
            header: Header::read_fields(r)?,
            pose: Pose::read_fields(r)?,
        })
    }
}

/// `geometry_msgs/msg/Vector3`: a free vector; its unit is the field's that holds it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    /// X component.
    pub x: f64,
    /// Y component.
    pub y: f64,
    /// Z component.
    pub z: f64,
}

impl CdrFields for Vector3 {
    const MIN_CDR_BYTES: usize = 24;
    fn write_fields(&self, w: &mut Writer) {
        w.write_f64(self.x);
        w.write_f64(self.y);
        w.write_f64(self.z);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Vector3 {
            x: r.read_f64("Vector3.x")?,
            y: r.read_f64("Vector3.y")?,
            z: r.read_f64("Vector3.z")?,
        })
    }
}

/// `geometry_msgs/msg/Twist`: a velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity, metres per second.
    pub linear: Vector3,
    /// Angular velocity about X, Y, Z, radians per second.
    pub angular: Vector3,
}

impl CdrFields for Twist {
    const MIN_CDR_BYTES: usize = 2 * Vector3::MIN_CDR_BYTES;
    fn write_fields(&self, w: &mut Writer) {
        self.linear.write_fields(w);
        self.angular.write_fields(w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Twist {
            linear: Vector3::read_fields(r)?,
            angular: Vector3::read_fields(r)?,
        })
    }
}

/// `geometry_msgs/msg/TwistStamped`: a velocity at a time, in a frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TwistStamped {
    /// Stamp and frame of the velocity.
    pub header: Header,
    /// The velocity.
    pub twist: Twist,
}

impl CdrFields for TwistStamped {
    const MIN_CDR_BYTES: usize = Header::MIN_CDR_BYTES + Twist::MIN_CDR_BYTES;
    fn write_fields(&self, w: &mut Writer) {
        self.header.write_fields(w);
        self.twist.write_fields(w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(TwistStamped {
            header: Header::read_fields(r)?,
            twist: Twist::read_fields(r)?,
        })
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`: a velocity and its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistWithCovariance {
    /// The velocity.
    pub twist: Twist,
    /// Row-major 6×6 covariance over (vx, vy, vz in m/s; ωx, ωy, ωz in rad/s), units squared.
    pub covariance: [f64; COVARIANCE_LEN],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; COVARIANCE_LEN],
        }
    }
}

impl CdrFields for TwistWithCovariance {
    const MIN_CDR_BYTES: usize = Twist::MIN_CDR_BYTES + 8 * COVARIANCE_LEN;
    fn write_fields(&self, w: &mut Writer) {
        self.twist.write_fields(w);
        w.write_f64_array(&self.covariance);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(TwistWithCovariance {
            twist: Twist::read_fields(r)?,
            covariance: r.read_f64_array("TwistWithCovariance.covariance")?,
        })
    }
}

/// `geometry_msgs/msg/Transform`: a rigid transform, translation (metres) then rotation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Transform {
    /// Translation, metres.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

impl CdrFields for Transform {
    const MIN_CDR_BYTES: usize = Vector3::MIN_CDR_BYTES + Quaternion::MIN_CDR_BYTES;
    fn write_fields(&self, w: &mut Writer) {
        self.translation.write_fields(w);
        self.rotation.write_fields(w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Transform {
            translation: Vector3::read_fields(r)?,
            rotation: Quaternion::read_fields(r)?,
        })
    }
}

/// `geometry_msgs/msg/TransformStamped`: the pose of frame `child_frame_id` in frame
/// `header.frame_id` at `header.stamp`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// Child frame in the parent frame.
    pub transform: Transform,
}

impl CdrFields for TransformStamped {
    const MIN_CDR_BYTES: usize = Header::MIN_CDR_BYTES + 5 + Transform::MIN_CDR_BYTES;
    fn write_fields(&self, w: &mut Writer) {
        self.header.write_fields(w);
        w.write_string(&self.child_frame_id);
        self.transform.write_fields(w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(TransformStamped {
            header: Header::read_fields(r)?,
            child_frame_id: r.read_string("TransformStamped.child_frame_id")?,
            transform: Transform::read_fields(r)?,
        })
    }
}

/// `nav_msgs/msg/Odometry`: the pose of `child_frame_id` in `header.frame_id` and its
/// velocity in `child_frame_id`, with their uncertainties.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Odometry {
    /// Stamp and the frame of the pose.
    pub header: Header,
    /// The frame of the twist (the robot's body).
    pub child_frame_id: String,
    /// The pose in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// The velocity in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

impl CdrFields for Odometry {
    const MIN_CDR_BYTES: usize = Header::MIN_CDR_BYTES
        + 5
        + PoseWithCovariance::MIN_CDR_BYTES
        + TwistWithCovariance::MIN_CDR_BYTES;
    fn write_fields(&self, w: &mut Writer) {
        self.header.write_fields(w);
        w.write_string(&self.child_frame_id);
        self.pose.write_fields(w);
        self.twist.write_fields(w);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Odometry {
            header: Header::read_fields(r)?,
            child_frame_id: r.read_string("Odometry.child_frame_id")?,
            pose: PoseWithCovariance::read_fields(r)?,
            twist: TwistWithCovariance::read_fields(r)?,
        })
    }
}

/// `nav_msgs/msg/Path`: a sequence of stamped poses to follow.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Path {
    /// Stamp and frame of the path.
    pub header: Header,
    /// The poses in order.
    pub poses: Vec<PoseStamped>,
}

impl CdrFields for Path {
    const MIN_CDR_BYTES: usize = Header::MIN_CDR_BYTES + 4;
    fn write_fields(&self, w: &mut Writer) {
        self.header.write_fields(w);
        w.write_len(self.poses.len());
        for p in &self.poses {
            p.write_fields(w);
        }
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Path {
            header: Header::read_fields(r)?,
            poses: r.read_sequence("Path.poses", PoseStamped::MIN_CDR_BYTES, |r| {
                PoseStamped::read_fields(r)
            })?,
        })
    }
}

/// `tf2_msgs/msg/TFMessage`: the transforms of `/tf` and `/tf_static`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TFMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl CdrFields for TFMessage {
    const MIN_CDR_BYTES: usize = 4;
    fn write_fields(&self, w: &mut Writer) {
        w.write_len(self.transforms.len());
        for t in &self.transforms {
            t.write_fields(w);
        }
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(TFMessage {
            transforms: r.read_sequence(
                "TFMessage.transforms",
                TransformStamped::MIN_CDR_BYTES,
                |r| TransformStamped::read_fields(r),
            )?,
        })
    }
}

/// `sensor_msgs/msg/Image`: an uncompressed image, row after row.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Image {
    /// Stamp of the exposure and the camera's optical frame.
    pub header: Header,
    /// Rows (pixels).
    pub height: u32,
    /// Columns (pixels).
    pub width: u32,
    /// The pixel encoding (`mono8`, `mono16`, `rgb8`, `bgr8`, ...).
    pub encoding: String,
    /// 1 if multi-byte pixels are big endian, 0 if little endian.
    pub is_bigendian: u8,
    /// Length of one row (bytes).
    pub step: u32,
    /// The pixels, `step × height` bytes (not checked here).
    pub data: Vec<u8>,
}

impl CdrFields for Image {
    const MIN_CDR_BYTES: usize = Header::MIN_CDR_BYTES + 4 + 4 + 5 + 1 + 4 + 4;
    fn write_fields(&self, w: &mut Writer) {
        self.header.write_fields(w);
        w.write_u32(self.height);
        w.write_u32(self.width);
        w.write_string(&self.encoding);
        w.write_u8(self.is_bigendian);
        w.write_u32(self.step);
        w.write_u8_sequence(&self.data);
    }
    fn read_fields(r: &mut Reader<'_>) -> Result<Self, CdrError> {
        Ok(Image {
            header: Header::read_fields(r)?,
            height: r.read_u32("Image.height")?,
            width: r.read_u32("Image.width")?,
            encoding: r.read_string("Image.encoding")?,
            is_bigendian: r.read_u8("Image.is_bigendian")?,
            step: r.read_u32("Image.step")?,
            data: r.read_u8_sequence("Image.data")?,
        })
    }
}

cdr_codec!(
    Time,
    Header,
    Point,
    Quaternion,
    Pose,
    PoseWithCovariance,
    PoseWithCovarianceStamped,
    PoseStamped,
    Vector3,
    Twist,
    TwistStamped,
    TwistWithCovariance,
    Transform,
    TransformStamped,
    Odometry,
    Path,
    TFMessage,
    Image,
);

// The names are rmw_zenoh's; the hashes are rosbags' `hash_rihs01` for ROS 2 Jazzy.
ros_message! {
    Time => "builtin_interfaces::msg::dds_::Time_",
        "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197";
    Header => "std_msgs::msg::dds_::Header_",
        "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01";
    Point => "geometry_msgs::msg::dds_::Point_",
        "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881";
    Quaternion => "geometry_msgs::msg::dds_::Quaternion_",
        "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684";
    Pose => "geometry_msgs::msg::dds_::Pose_",
        "RIHS01_d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa";
    PoseWithCovariance => "geometry_msgs::msg::dds_::PoseWithCovariance_",
        "RIHS01_9a7c0fd234b7f45c6098745ecccd773ca1085670e64107135397aee31c02e1bb";
    PoseWithCovarianceStamped => "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_",
        "RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e";
    PoseStamped => "geometry_msgs::msg::dds_::PoseStamped_",
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8";
    Vector3 => "geometry_msgs::msg::dds_::Vector3_",
        "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d";
    Twist => "geometry_msgs::msg::dds_::Twist_",
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a";
    TwistStamped => "geometry_msgs::msg::dds_::TwistStamped_",
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64";
    TwistWithCovariance => "geometry_msgs::msg::dds_::TwistWithCovariance_",
        "RIHS01_49f574f033f095d8b6cd1beaca5ca7925e296e84af1716d16c89d38b059c8c18";
    Transform => "geometry_msgs::msg::dds_::Transform_",
        "RIHS01_beb83fbe698636351461f6f35d1abb20010c43d55374d81bd041f1ba2581fddc";
    TransformStamped => "geometry_msgs::msg::dds_::TransformStamped_",
        "RIHS01_0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206";
    Odometry => "nav_msgs::msg::dds_::Odometry_",
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0";
    Path => "nav_msgs::msg::dds_::Path_",
        "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b";
    TFMessage => "tf2_msgs::msg::dds_::TFMessage_",
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087";
    Image => "sensor_msgs::msg::dds_::Image_",
        "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47";
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use std::f64::consts::PI;

    use super::*;

    #[test]
    fn time_from_and_to_ns() {
        let t = Time::from_ns(1_700_000_000_123_456_789);
        assert_eq!(
            t,
            Time {
                sec: 1_700_000_000,
                nanosec: 123_456_789
            }
        );
        assert_eq!(t.to_ns(), Some(1_700_000_000_123_456_789));
        assert_eq!(Time::from_ns(0).to_ns(), Some(0));
        let max = Time::from_ns(u64::MAX);
        assert_eq!(
            max,
            Time {
                sec: i32::MAX,
                nanosec: 999_999_999
            }
        );
        assert_eq!(
            Time {
                sec: -1,
                nanosec: 5
            }
            .to_ns(),
            None
        );
        // Not normalized: added as it is.
        assert_eq!(
            Time {
                sec: 1,
                nanosec: u32::MAX
            }
            .to_ns(),
            Some(1_000_000_000 + u64::from(u32::MAX))
        );
    }

    #[test]
    fn yaw_round_trips() {
        for yaw in [0.0, 0.3, -1.2, 3.0, -3.1, PI, PI / 2.0] {
            let q = Quaternion::from_yaw(yaw);
            assert!((q.yaw_rad() - wrap_angle(yaw)).abs() < 1e-12, "{yaw}");
            // Norm does not matter.
            let scaled = Quaternion {
                x: 0.0,
                y: 0.0,
                z: 3.0 * q.z,
                w: 3.0 * q.w,
            };
            assert!((scaled.yaw_rad() - wrap_angle(yaw)).abs() < 1e-12, "{yaw}");
        }
        assert_eq!(Quaternion::IDENTITY.yaw_rad(), 0.0);
        let p = Pose2 {
            x_m: 1.5,
            y_m: -2.0,
            yaw_rad: 2.5,
        };
        let back = Pose::from(p).to_pose2();
        assert_eq!((back.x_m, back.y_m), (1.5, -2.0));
        assert!((back.yaw_rad - 2.5).abs() < 1e-12);
    }

    #[test]
    fn twist_layout() {
        let t = Twist {
            linear: Vector3 {
                x: 1.0,
                y: 0.0,
                z: 0.0,
            },
            angular: Vector3::default(),
        };
        let bytes = t.encode();
        assert_eq!(bytes.len(), 4 + 48);
        assert_eq!(Twist::decode(&bytes).unwrap(), t);
        assert_eq!(<Twist as RosMessage>::decode(&bytes).unwrap(), t);
    }
}
