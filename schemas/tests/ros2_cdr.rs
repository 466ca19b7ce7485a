//! The ROS 2 CDR messages against rosbags' bytes (`tests/data/ros2/fixtures.json`, made by
//! `tools/ros2_fixtures.py`): encoding byte for byte, decoding to the same values, the type
//! names and hashes; and the decoder's refusals of truncated, mislabelled, oversized and padded
//! payloads, none of which may panic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fmt::Debug;

use proptest::collection::vec;
use proptest::prelude::*;
use schemas::ros2::cdr::CdrError;
use schemas::ros2::msg::*;
use serde_json::Value;

const FIXTURES: &str = include_str!("data/ros2/fixtures.json");

fn fixtures() -> Value {
    serde_json::from_str(FIXTURES).unwrap()
}

fn unhex(s: &str) -> Vec<u8> {
    let pairs = s.as_bytes().chunks_exact(2);
    assert!(pairs.remainder().is_empty(), "odd hex length");
    pairs
        .map(|pair| u8::from_str_radix(std::str::from_utf8(pair).unwrap(), 16).unwrap())
        .collect()
}

/// Builds a message from the fixture's JSON form (the fields by their ROS names).
trait FromJson: Sized {
    fn from_json(v: &Value) -> Self;
}

fn field<'a>(v: &'a Value, name: &str) -> &'a Value {
    v.get(name)
        .unwrap_or_else(|| panic!("no field {name} in {v}"))
}

fn f64_of(v: &Value, name: &str) -> f64 {
    field(v, name).as_f64().unwrap()
}

fn u32_of(v: &Value, name: &str) -> u32 {
    u32::try_from(field(v, name).as_u64().unwrap()).unwrap()
}

fn string_of(v: &Value, name: &str) -> String {
    field(v, name).as_str().unwrap().to_owned()
}

fn list_of<'a>(v: &'a Value, name: &str) -> &'a [Value] {
    field(v, name).as_array().unwrap()
}

fn covariance_of(v: &Value) -> [f64; COVARIANCE_LEN] {
    let values: Vec<f64> = list_of(v, "covariance")
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    values.try_into().unwrap()
}

fn sub<T: FromJson>(v: &Value, name: &str) -> T {
    T::from_json(field(v, name))
}

impl FromJson for Time {
    fn from_json(v: &Value) -> Self {
        Time {
            sec: i32::try_from(field(v, "sec").as_i64().unwrap()).unwrap(),
            nanosec: u32_of(v, "nanosec"),
        }
    }
}

impl FromJson for Header {
    fn from_json(v: &Value) -> Self {
        Header {
            stamp: sub(v, "stamp"),
            frame_id: string_of(v, "frame_id"),
        }
    }
}

impl FromJson for Point {
    fn from_json(v: &Value) -> Self {
        Point {
            x: f64_of(v, "x"),
            y: f64_of(v, "y"),
            z: f64_of(v, "z"),
        }
    }
}

impl FromJson for Vector3 {
    fn from_json(v: &Value) -> Self {
        Vector3 {
            x: f64_of(v, "x"),
            y: f64_of(v, "y"),
            z: f64_of(v, "z"),
        }
    }
}

impl FromJson for Quaternion {
    fn from_json(v: &Value) -> Self {
        Quaternion {
            x: f64_of(v, "x"),
            y: f64_of(v, "y"),
            z: f64_of(v, "z"),
            w: f64_of(v, "w"),
        }
    }
}

impl FromJson for Pose {
    fn from_json(v: &Value) -> Self {
        Pose {
            position: sub(v, "position"),
            orientation: sub(v, "orientation"),
        }
    }
}

impl FromJson for PoseWithCovariance {
    fn from_json(v: &Value) -> Self {
        PoseWithCovariance {
            pose: sub(v, "pose"),
            covariance: covariance_of(v),
        }
    }
}

impl FromJson for PoseWithCovarianceStamped {
    fn from_json(v: &Value) -> Self {
        PoseWithCovarianceStamped {
            header: sub(v, "header"),
            pose: sub(v, "pose"),
        }
    }
}

impl FromJson for PoseStamped {
    fn from_json(v: &Value) -> Self {
        PoseStamped {
            header: sub(v, "header"),
            pose: sub(v, "pose"),
        }
    }
}

impl FromJson for Twist {
    fn from_json(v: &Value) -> Self {
        Twist {
            linear: sub(v, "linear"),
            angular: sub(v, "angular"),
        }
    }
}

impl FromJson for TwistStamped {
    fn from_json(v: &Value) -> Self {
        TwistStamped {
            header: sub(v, "header"),
            twist: sub(v, "twist"),
        }
    }
}

impl FromJson for TwistWithCovariance {
    fn from_json(v: &Value) -> Self {
        TwistWithCovariance {
            twist: sub(v, "twist"),
            covariance: covariance_of(v),
        }
    }
}

impl FromJson for Transform {
    fn from_json(v: &Value) -> Self {
        Transform {
            translation: sub(v, "translation"),
            rotation: sub(v, "rotation"),
        }
    }
}

impl FromJson for TransformStamped {
    fn from_json(v: &Value) -> Self {
        TransformStamped {
            header: sub(v, "header"),
            child_frame_id: string_of(v, "child_frame_id"),
            transform: sub(v, "transform"),
        }
    }
}

impl FromJson for Odometry {
    fn from_json(v: &Value) -> Self {
        Odometry {
            header: sub(v, "header"),
            child_frame_id: string_of(v, "child_frame_id"),
            pose: sub(v, "pose"),
            twist: sub(v, "twist"),
        }
    }
}

impl FromJson for Path {
    fn from_json(v: &Value) -> Self {
        Path {
            header: sub(v, "header"),
            poses: list_of(v, "poses")
                .iter()
                .map(PoseStamped::from_json)
                .collect(),
        }
    }
}

impl FromJson for TFMessage {
    fn from_json(v: &Value) -> Self {
        TFMessage {
            transforms: list_of(v, "transforms")
                .iter()
                .map(TransformStamped::from_json)
                .collect(),
        }
    }
}

impl FromJson for Image {
    fn from_json(v: &Value) -> Self {
        Image {
            header: sub(v, "header"),
            height: u32_of(v, "height"),
            width: u32_of(v, "width"),
            encoding: string_of(v, "encoding"),
            is_bigendian: u8::try_from(field(v, "is_bigendian").as_u64().unwrap()).unwrap(),
            step: u32_of(v, "step"),
            data: list_of(v, "data")
                .iter()
                .map(|b| u8::try_from(b.as_u64().unwrap()).unwrap())
                .collect(),
        }
    }
}

/// Calls `$f::<Type>(ros_name)` for every message type, by its ROS name.
macro_rules! for_each_type {
    ($f:ident) => {{
        let mut names = Vec::new();
        $f::<Time>("builtin_interfaces/msg/Time", &mut names);
        $f::<Header>("std_msgs/msg/Header", &mut names);
        $f::<Point>("geometry_msgs/msg/Point", &mut names);
        $f::<Quaternion>("geometry_msgs/msg/Quaternion", &mut names);
        $f::<Pose>("geometry_msgs/msg/Pose", &mut names);
        $f::<PoseWithCovariance>("geometry_msgs/msg/PoseWithCovariance", &mut names);
        $f::<PoseWithCovarianceStamped>("geometry_msgs/msg/PoseWithCovarianceStamped", &mut names);
        $f::<PoseStamped>("geometry_msgs/msg/PoseStamped", &mut names);
        $f::<Vector3>("geometry_msgs/msg/Vector3", &mut names);
        $f::<Twist>("geometry_msgs/msg/Twist", &mut names);
        $f::<TwistStamped>("geometry_msgs/msg/TwistStamped", &mut names);
        $f::<TwistWithCovariance>("geometry_msgs/msg/TwistWithCovariance", &mut names);
        $f::<Transform>("geometry_msgs/msg/Transform", &mut names);
        $f::<TransformStamped>("geometry_msgs/msg/TransformStamped", &mut names);
        $f::<Odometry>("nav_msgs/msg/Odometry", &mut names);
        $f::<Path>("nav_msgs/msg/Path", &mut names);
        $f::<TFMessage>("tf2_msgs/msg/TFMessage", &mut names);
        $f::<Image>("sensor_msgs/msg/Image", &mut names);
        names
    }};
}

/// The fixture's instances of `ros_name`: (values, rosbags' bytes).
fn instances<T: FromJson>(ros_name: &str) -> Vec<(T, Vec<u8>)> {
    let all = fixtures();
    let entry = &all["types"][ros_name];
    assert!(entry.is_object(), "no fixtures for {ros_name}");
    entry["instances"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            (
                T::from_json(&i["value"]),
                unhex(i["cdr_hex"].as_str().unwrap()),
            )
        })
        .collect()
}

fn check_against_rosbags<T>(ros_name: &str, names: &mut Vec<String>)
where
    T: RosMessage + FromJson + PartialEq + Debug,
{
    names.push(ros_name.to_owned());
    let all = fixtures();
    let entry = &all["types"][ros_name];
    assert_eq!(
        T::TYPE_NAME,
        entry["dds_type_name"].as_str().unwrap(),
        "{ros_name}"
    );
    assert_eq!(
        T::TYPE_HASH,
        entry["type_hash"].as_str().unwrap(),
        "{ros_name}"
    );
    let cases = instances::<T>(ros_name);
    assert!(cases.len() >= 2, "{ros_name}");
    for (i, (value, bytes)) in cases.iter().enumerate() {
        assert_eq!(
            value.encode(),
            *bytes,
            "{ros_name} #{i}: encode differs from rosbags"
        );
        assert_eq!(
            T::decode(bytes).as_ref(),
            Ok(value),
            "{ros_name} #{i}: decode"
        );
    }
}

#[test]
fn every_type_matches_rosbags() {
    let names = for_each_type!(check_against_rosbags);
    let all = fixtures();
    let fixture_names: Vec<&String> = all["types"].as_object().unwrap().keys().collect();
    assert_eq!(names.len(), fixture_names.len(), "{fixture_names:?}");
    assert_eq!(all["store"], "ROS2_JAZZY");
}

fn check_every_prefix_fails<T>(ros_name: &str, names: &mut Vec<String>)
where
    T: RosMessage + FromJson + Debug,
{
    names.push(ros_name.to_owned());
    for (i, (_, bytes)) in instances::<T>(ros_name).iter().enumerate() {
        for len in 0..bytes.len() {
            let err = T::decode(&bytes[..len]).unwrap_err();
            let expected = match len {
                0..4 => matches!(err, CdrError::MissingHeader { .. }),
                _ => matches!(
                    err,
                    CdrError::Truncated { .. } | CdrError::LengthTooLarge { .. }
                ),
            };
            assert!(expected, "{ros_name} #{i} cut to {len}: {err}");
        }
    }
}

#[test]
fn every_truncation_is_refused() {
    for_each_type!(check_every_prefix_fails);
}

fn odometry() -> (Odometry, Vec<u8>) {
    instances::<Odometry>("nav_msgs/msg/Odometry").remove(0)
}

#[test]
fn truncation_names_the_field() {
    let (_, bytes) = odometry();
    // The header (stamp at 4, frame id length at 12, "odom_1\0" at 16, a byte of padding), then
    // the child frame id's length at 24 and "base_link\0" at 28: cut inside the latter, its
    // length is refused before the string is read.
    let err = Odometry::decode(&bytes[..4 + 20 + 4 + 3]).unwrap_err();
    assert_eq!(
        err,
        CdrError::LengthTooLarge {
            what: "Odometry.child_frame_id",
            offset: 24,
            count: 10,
            min_element_bytes: 1,
            available: 3
        }
    );
    // Cut inside the last f64.
    let n = bytes.len();
    let err = Odometry::decode(&bytes[..n - 1]).unwrap_err();
    assert_eq!(
        err,
        CdrError::Truncated {
            what: "TwistWithCovariance.covariance",
            offset: n - 8,
            needed: 8,
            available: 7
        }
    );
    assert!(
        err.to_string().contains("TwistWithCovariance.covariance"),
        "{err}"
    );
}

#[test]
fn bad_encapsulation_refused() {
    let (_, mut bytes) = odometry();
    bytes[1] = 0x00;
    let err = Odometry::decode(&bytes).unwrap_err();
    assert_eq!(err, CdrError::UnsupportedEncapsulation { found: [0, 0] });
    assert!(err.to_string().contains("00 00"), "{err}");
    bytes[1] = 0x07;
    assert_eq!(
        Odometry::decode(&bytes),
        Err(CdrError::UnsupportedEncapsulation { found: [0, 7] })
    );
    assert!(matches!(
        Twist::decode(&[]),
        Err(CdrError::MissingHeader { len: 0 })
    ));
}

#[test]
fn huge_lengths_refused() {
    // TFMessage: the count is the first field.
    let (_, mut tf) = instances::<TFMessage>("tf2_msgs/msg/TFMessage").remove(2);
    tf[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
    let err = TFMessage::decode(&tf).unwrap_err();
    assert!(
        matches!(
            err,
            CdrError::LengthTooLarge {
                what: "TFMessage.transforms",
                offset: 4,
                count: u32::MAX,
                ..
            }
        ),
        "{err}"
    );
    // A count that the bytes would hold one byte per element, but not one transform per element.
    let plausible = u32::try_from(tf.len() - 8).unwrap();
    tf[4..8].copy_from_slice(&plausible.to_le_bytes());
    assert!(matches!(
        TFMessage::decode(&tf),
        Err(CdrError::LengthTooLarge { .. })
    ));

    // Image: the data count sits just before the data.
    let (image, mut bytes) = instances::<Image>("sensor_msgs/msg/Image").remove(0);
    let at = bytes.len() - image.data.len() - 4;
    bytes[at..at + 4].copy_from_slice(&0x7fff_ffffu32.to_le_bytes());
    let err = Image::decode(&bytes).unwrap_err();
    assert!(
        matches!(
            err,
            CdrError::LengthTooLarge {
                what: "Image.data",
                count: 0x7fff_ffff,
                ..
            }
        ),
        "{err}"
    );

    // Path: the poses count after the header.
    let (path, mut bytes) = instances::<Path>("nav_msgs/msg/Path").remove(2);
    let empty = Path {
        header: path.header.clone(),
        poses: vec![],
    };
    let at = empty.encode().len() - 4;
    bytes[at..at + 4].copy_from_slice(&1_000_000u32.to_le_bytes());
    assert!(matches!(
        Path::decode(&bytes),
        Err(CdrError::LengthTooLarge {
            what: "Path.poses",
            ..
        })
    ));

    // A string length past the end.
    let (_, mut bytes) = odometry();
    bytes[12..16].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
    assert!(matches!(
        Odometry::decode(&bytes),
        Err(CdrError::LengthTooLarge {
            what: "Header.frame_id",
            offset: 12,
            ..
        })
    ));
}

#[test]
fn bad_strings_refused() {
    let (_, bytes) = odometry();
    // The frame id's length at 12, "odom_1\0" at 16..23.
    let mut not_utf8 = bytes.clone();
    not_utf8[21] = 0xff;
    assert!(matches!(
        Odometry::decode(&not_utf8),
        Err(CdrError::StringNotUtf8 {
            what: "Header.frame_id",
            offset: 12,
            ..
        })
    ));
    let mut no_nul = bytes;
    no_nul[22] = b'x';
    assert_eq!(
        Odometry::decode(&no_nul),
        Err(CdrError::StringWithoutNul {
            what: "Header.frame_id",
            offset: 12
        })
    );
}

#[test]
fn trailing_bytes() {
    let (odom, bytes) = odometry();
    for pad in 1..=3 {
        let mut padded = bytes.clone();
        padded.resize(bytes.len() + pad, 0);
        assert_eq!(
            Odometry::decode(&padded).as_ref(),
            Ok(&odom),
            "{pad} bytes of padding"
        );
    }
    let mut four = bytes.clone();
    four.extend([0, 0, 0, 0]);
    assert_eq!(
        Odometry::decode(&four),
        Err(CdrError::TrailingBytes {
            offset: bytes.len(),
            count: 4
        })
    );
    let mut garbage = bytes.clone();
    garbage.push(0x5a);
    assert_eq!(
        Odometry::decode(&garbage),
        Err(CdrError::TrailingBytes {
            offset: bytes.len(),
            count: 1
        })
    );
}

#[test]
fn options_bytes_ignored() {
    let (odom, mut bytes) = odometry();
    bytes[3] = 0x02;
    assert_eq!(Odometry::decode(&bytes), Ok(odom));
}

// Property tests.

fn any_f64() -> impl Strategy<Value = f64> {
    // NaN is not equal to itself; everything else round-trips bit for bit.
    any::<f64>().prop_filter("not NaN", |v| !v.is_nan())
}

fn header() -> impl Strategy<Value = Header> {
    (any::<i32>(), any::<u32>(), "\\PC{0,12}").prop_map(|(sec, nanosec, frame_id)| Header {
        stamp: Time { sec, nanosec },
        frame_id,
    })
}

fn covariance() -> impl Strategy<Value = [f64; COVARIANCE_LEN]> {
    vec(any_f64(), COVARIANCE_LEN).prop_map(|v| v.try_into().unwrap())
}

fn odometry_strategy() -> impl Strategy<Value = Odometry> {
    (
        header(),
        "\\PC{0,12}",
        vec(any_f64(), 7),
        covariance(),
        vec(any_f64(), 6),
        covariance(),
    )
        .prop_map(|(header, child_frame_id, p, pc, t, tc)| Odometry {
            header,
            child_frame_id,
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Point {
                        x: p[0],
                        y: p[1],
                        z: p[2],
                    },
                    orientation: Quaternion {
                        x: p[3],
                        y: p[4],
                        z: p[5],
                        w: p[6],
                    },
                },
                covariance: pc,
            },
            twist: TwistWithCovariance {
                twist: Twist {
                    linear: Vector3 {
                        x: t[0],
                        y: t[1],
                        z: t[2],
                    },
                    angular: Vector3 {
                        x: t[3],
                        y: t[4],
                        z: t[5],
                    },
                },
                covariance: tc,
            },
        })
}

fn image_strategy() -> impl Strategy<Value = Image> {
    (
        header(),
        any::<u32>(),
        any::<u32>(),
        "[a-z0-9]{0,9}",
        any::<u8>(),
        any::<u32>(),
        vec(any::<u8>(), 0..64),
    )
        .prop_map(
            |(header, height, width, encoding, is_bigendian, step, data)| Image {
                header,
                height,
                width,
                encoding,
                is_bigendian,
                step,
                data,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn odometry_round_trips(odom in odometry_strategy()) {
        let bytes = odom.encode();
        prop_assert_eq!(Odometry::decode(&bytes), Ok(odom));
    }

    #[test]
    fn image_round_trips(image in image_strategy()) {
        let bytes = image.encode();
        prop_assert_eq!(Image::decode(&bytes), Ok(image));
    }

    #[test]
    fn garbage_never_panics(body in vec(any::<u8>(), 0..400)) {
        let mut bytes = vec![0x00, 0x01, 0x00, 0x00];
        bytes.extend(body);
        let _ = Odometry::decode(&bytes);
        let _ = Image::decode(&bytes);
        let _ = Path::decode(&bytes);
        let _ = TFMessage::decode(&bytes);
        let _ = PoseWithCovarianceStamped::decode(&bytes);
    }

    #[test]
    fn corrupted_fixture_never_panics(at in 0usize..1000, byte in any::<u8>(), cut in 0usize..1000) {
        let (_, mut bytes) = odometry();
        let (_, mut path) = instances::<Path>("nav_msgs/msg/Path").remove(2);
        for b in [&mut bytes, &mut path] {
            let n = b.len();
            b[at % n] = byte;
            b.truncate(n - cut % n);
        }
        let _ = Odometry::decode(&bytes);
        let _ = Path::decode(&path);
        let _ = TFMessage::decode(&path);
    }
}
