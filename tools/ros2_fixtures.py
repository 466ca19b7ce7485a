#!/usr/bin/env python3
"""Golden fixtures for the ROS 2 CDR messages of `schemas::ros2::msg`, made with rosbags.

Writes schemas/tests/data/ros2/fixtures.json:
- `rosbags_version`, `store` (the rosbags type store, ROS 2 Jazzy);
- `types`: for each message type, by its ROS name (`geometry_msgs/msg/Twist`):
  - `dds_type_name`: the DDS mangled name rmw_zenoh puts in key expressions
    (`geometry_msgs::msg::dds_::Twist_`; derived here from the ROS name, not by rosbags);
  - `type_hash`: rosbags' `Typestore.hash_rihs01` (`RIHS01_<64 hex>`, as ROS 2 Jazzy computes);
  - `instances`: two to six values, each as `value` (the fields by their ROS names, nested
    messages as objects, `uint8[]` and `float64[36]` as lists of numbers) and `cdr_hex` (the
    bytes of `Typestore.serialize_cdr`, the 4-byte encapsulation header `00 01 00 00` included).
  Each instance is checked to come back equal from `Typestore.deserialize_cdr`.

The values are chosen to exercise CDR's alignment: frame ids of lengths 0 to 20 (so that the f64
after a header comes after every padding, 0 to 7 bytes), negative stamps and coordinates, empty and
non-empty sequences, an Image of 3×2 mono8 and one of 2×2 mono16.

Run from the repository root: python3 tools/ros2_fixtures.py
(made with rosbags 0.11.9, numpy 2.4; `pip install rosbags`: pure Python, no ROS install).
"""
import importlib.metadata
import json
import math
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

OUT = Path("schemas/tests/data/ros2/fixtures.json")
TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def dds_type_name(ros_name):
    pkg, kind, name = ros_name.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


# Plain values (dicts mirroring the ROS fields) and their rosbags objects.


def time(sec, nanosec):
    return {"sec": sec, "nanosec": nanosec}


def header(sec, nanosec, frame_id):
    return {"stamp": time(sec, nanosec), "frame_id": frame_id}


def point(x, y, z):
    return {"x": x, "y": y, "z": z}


vector3 = point


def quaternion(x, y, z, w):
    return {"x": x, "y": y, "z": z, "w": w}


def yaw_quaternion(yaw_rad):
    return quaternion(0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0))


def pose(x, y, z, q):
    return {"position": point(x, y, z), "orientation": q}


def covariance(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(6, 6))
    return [float(v) for v in (a @ a.T).flatten()]


def pose_with_covariance(p, seed):
    return {"pose": p, "covariance": covariance(seed)}


def twist(lin, ang):
    return {"linear": vector3(*lin), "angular": vector3(*ang)}


def twist_with_covariance(t, seed):
    return {"twist": t, "covariance": covariance(seed)}


def transform(tr, q):
    return {"translation": vector3(*tr), "rotation": q}


def transform_stamped(h, child, tf):
    return {"header": h, "child_frame_id": child, "transform": tf}


def pose_stamped(h, p):
    return {"header": h, "pose": p}


def to_rosbags(ros_name, value):
    """Builds the rosbags object of `value` (a dict mirroring the fields) for type `ros_name`."""
    _, fields = TS.fielddefs[ros_name]
    kwargs = {}
    for name, (node, desc) in fields:
        v = value[name]
        if node == 2:  # NAME: a nested message
            kwargs[name] = to_rosbags(desc, v)
        elif node == 1:  # BASE
            kwargs[name] = v
        elif node == 3:  # ARRAY (only float64[N] here)
            assert desc[0][1][0] == "float64", desc
            kwargs[name] = np.array(v, dtype=np.float64)
        elif node == 4:  # SEQUENCE
            sub_node, sub_desc = desc[0]
            if sub_node == 1:
                assert sub_desc[0] == "uint8", sub_desc
                kwargs[name] = np.array(v, dtype=np.uint8)
            else:
                kwargs[name] = [to_rosbags(sub_desc, item) for item in v]
        else:
            raise ValueError(f"unsupported field {name} of {ros_name}")
    return T[ros_name](**kwargs)


def from_rosbags(ros_name, obj):
    """The dict mirroring the fields of rosbags object `obj` of type `ros_name`."""
    _, fields = TS.fielddefs[ros_name]
    out = {}
    for name, (node, desc) in fields:
        v = getattr(obj, name)
        if node == 2:
            out[name] = from_rosbags(desc, v)
        elif node == 1:
            out[name] = v if isinstance(v, str) else v.item() if hasattr(v, "item") else v
        elif node == 3:
            out[name] = [float(x) for x in v]
        elif node == 4:
            sub_node, sub_desc = desc[0]
            if sub_node == 1:
                out[name] = [int(x) for x in v]
            else:
                out[name] = [from_rosbags(sub_desc, item) for item in v]
    return out


def same(a, b):
    """Equality that tells -0.0 from 0.0 (JSON floats are compared by their repr)."""
    return json.dumps(a) == json.dumps(b)


H0 = header(0, 0, "")
H1 = header(1_700_000_000, 123_456_789, "map")
H2 = header(-5, 999_999_999, "odom_1")
H3 = header(2_147_483_647, 4_294_967_295, "base_link")
H4 = header(-2_147_483_648, 1, "x")
H5 = header(42, 500_000_000, "camera_optical_frame")
H6 = header(7, 8, "robot")
H7 = header(-100, 250, "world_7")
H8 = header(3, 4, "ab")

P1 = pose(1.25, -3.5, 0.0, yaw_quaternion(0.75))
P2 = pose(-1e-9, 1e300, -0.0, quaternion(0.1, -0.2, 0.3, math.sqrt(1 - 0.14)))
P3 = pose(12.0, 7.5, 0.05, yaw_quaternion(-3.0))

TW1 = twist((0.4, 0.0, 0.0), (0.0, 0.0, -0.25))
TW2 = twist((-1.5, 2.5e-7, 3.0), (0.1, -0.2, 5e-324))

TF1 = transform_stamped(H1, "base_link", transform((1.0, 2.0, 0.0), yaw_quaternion(1.0)))
TF2 = transform_stamped(H7, "", transform((-0.5, 0.25, 1.75), quaternion(0.0, 0.0, 0.0, 1.0)))
TF3 = transform_stamped(H4, "camera_1", transform((3.0, -4.0, 2.5), yaw_quaternion(-2.0)))

MONO8 = {
    "header": H5,
    "height": 2,
    "width": 3,
    "encoding": "mono8",
    "is_bigendian": 0,
    "step": 3,
    "data": [0, 1, 127, 128, 254, 255],
}
# 2×2 mono16, little-endian pixels 0x0102, 0xfffe, 0x0000, 0x8001.
MONO16 = {
    "header": H1,
    "height": 2,
    "width": 2,
    "encoding": "mono16",
    "is_bigendian": 0,
    "step": 4,
    "data": [0x02, 0x01, 0xFE, 0xFF, 0x00, 0x00, 0x01, 0x80],
}
EMPTY_IMAGE = {
    "header": H0,
    "height": 0,
    "width": 0,
    "encoding": "",
    "is_bigendian": 1,
    "step": 0,
    "data": [],
}

INSTANCES = {
    "builtin_interfaces/msg/Time": [time(0, 0), time(-1, 999_999_999), time(1_700_000_000, 5)],
    "std_msgs/msg/Header": [H0, H1, H3, H8],
    "geometry_msgs/msg/Point": [point(0.0, 0.0, 0.0), point(-1.5, 2.25, -0.0)],
    "geometry_msgs/msg/Quaternion": [quaternion(0.0, 0.0, 0.0, 1.0), yaw_quaternion(-2.5)],
    "geometry_msgs/msg/Pose": [P1, P2],
    "geometry_msgs/msg/PoseWithCovariance": [
        pose_with_covariance(P1, 1),
        pose_with_covariance(P3, 2),
    ],
    "geometry_msgs/msg/PoseWithCovarianceStamped": [
        {"header": H1, "pose": pose_with_covariance(P1, 3)},
        {"header": H2, "pose": pose_with_covariance(P2, 4)},
        {"header": H0, "pose": pose_with_covariance(P3, 5)},
    ],
    "geometry_msgs/msg/PoseStamped": [
        pose_stamped(H1, P1),
        pose_stamped(H2, P2),
        pose_stamped(H4, P3),
        pose_stamped(H6, P1),
        pose_stamped(H7, P2),
        pose_stamped(H8, P3),
    ],
    "geometry_msgs/msg/Vector3": [vector3(1.0, -2.0, 3.5), vector3(0.0, 1e-300, -7.0)],
    "geometry_msgs/msg/Twist": [TW1, TW2, twist((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))],
    "geometry_msgs/msg/TwistStamped": [
        {"header": H1, "twist": TW1},
        {"header": H3, "twist": TW2},
        {"header": H7, "twist": TW1},
    ],
    "geometry_msgs/msg/TwistWithCovariance": [
        twist_with_covariance(TW1, 6),
        twist_with_covariance(TW2, 7),
    ],
    "geometry_msgs/msg/Transform": [
        transform((1.0, 2.0, 3.0), yaw_quaternion(0.5)),
        transform((-0.0, -1e-5, 1e5), quaternion(0.5, 0.5, 0.5, 0.5)),
    ],
    "geometry_msgs/msg/TransformStamped": [TF1, TF2, TF3],
    "nav_msgs/msg/Odometry": [
        {
            "header": H2,
            "child_frame_id": "base_link",
            "pose": pose_with_covariance(P1, 8),
            "twist": twist_with_covariance(TW1, 9),
        },
        {
            "header": H0,
            "child_frame_id": "",
            "pose": pose_with_covariance(P2, 10),
            "twist": twist_with_covariance(TW2, 11),
        },
        {
            "header": H4,
            "child_frame_id": "robot_7/base",
            "pose": pose_with_covariance(P3, 12),
            "twist": twist_with_covariance(TW1, 13),
        },
    ],
    "nav_msgs/msg/Path": [
        {"header": H1, "poses": []},
        {"header": H2, "poses": [pose_stamped(H1, P1)]},
        {
            "header": H0,
            "poses": [pose_stamped(H4, P3), pose_stamped(H6, P2), pose_stamped(H8, P1)],
        },
    ],
    "tf2_msgs/msg/TFMessage": [
        {"transforms": []},
        {"transforms": [TF1]},
        {"transforms": [TF2, TF3, TF1]},
    ],
    "sensor_msgs/msg/Image": [MONO8, MONO16, EMPTY_IMAGE],
}


def main():
    types = {}
    for ros_name, values in INSTANCES.items():
        instances = []
        for value in values:
            raw = bytes(TS.serialize_cdr(to_rosbags(ros_name, value), ros_name))
            back = from_rosbags(ros_name, TS.deserialize_cdr(raw, ros_name))
            assert same(back, value), (ros_name, back, value)
            instances.append({"value": value, "cdr_hex": raw.hex()})
        types[ros_name] = {
            "dds_type_name": dds_type_name(ros_name),
            "type_hash": TS.hash_rihs01(ros_name),
            "instances": instances,
        }
    out = {
        "made_by": "tools/ros2_fixtures.py",
        "rosbags_version": importlib.metadata.version("rosbags"),
        "store": "ROS2_JAZZY",
        "types": types,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {OUT}: {sum(len(t['instances']) for t in types.values())} instances")


if __name__ == "__main__":
    main()
