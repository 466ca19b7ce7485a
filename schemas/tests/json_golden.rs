//! Pinned JSON of the messages people write and read (missions, states, adverts), and the
//! refusals of bad ones.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use schemas::codec::DecodeError;
use schemas::codec::{decode_json, encode_json};
use schemas::geometry::Pose2;
use schemas::messages::*;

mod common;
use common::Xorshift;

#[test]
fn mission_json_is_pinned() {
    let m = Mission {
        goal: [2.0, 1.5],
        heading_rad: Some(1.5),
        via: vec![[1.0, 0.5]],
        speed_mps: Some(0.3),
        id: None,
        queue: false,
    };
    let json = String::from_utf8(encode_json(&m).unwrap()).unwrap();
    assert_eq!(
        json,
        r#"{"wire_version":1,"goal":[2.0,1.5],"heading_rad":1.5,"via":[[1.0,0.5]],"speed_mps":0.3,"id":null}"#
    );
    assert_eq!(decode_json::<Mission>(json.as_bytes()).unwrap(), m);
}

#[test]
fn accepts_a_hand_written_mission() {
    let m: Mission = decode_json(br#"{"goal": [3, -1]}"#).unwrap();
    assert_eq!(m, Mission::to([3.0, -1.0]));
    let m: Mission = decode_json(
        br#"{"goal": [1.0, 2.0], "heading_rad": 2.5, "via": [[0.5, 0.5], [1, 1]], "speed_mps": 0.3,
             "colour": "blue", "wire_version": 1}"#,
    )
    .unwrap();
    assert_eq!(m.via, vec![[0.5, 0.5], [1.0, 1.0]]);
    assert_eq!(m.heading_rad, Some(2.5));
}

#[test]
fn rejects_bad_missions() {
    let cases: [(&[u8], &str); 8] = [
        (br#"{"heading_rad": 1.0}"#, "json"),
        (br#"{"goal": [1.0]}"#, "json"),
        (br#"{"goal": [1.0, 2.0], "speed_mps": 0}"#, "invalid"),
        (br#"{"goal": [1.0, 2.0], "speed_mps": -1}"#, "invalid"),
        (br#"{"goal": [1.0, 2.0], "wire_version": 2}"#, "version"),
        (br#"{"goal": [1.0, 2.0], "wire_version": "1"}"#, "json"),
        (br#"{"goal": [1.0, 2.0]} trailing"#, "json"),
        (br#"{"goal": [1e999, 2.0]}"#, "json"),
    ];
    for (bytes, kind) in cases {
        let err = decode_json::<Mission>(bytes).unwrap_err();
        let ok = match kind {
            "json" => matches!(
                err,
                DecodeError::Json {
                    message: "Mission",
                    ..
                }
            ),
            "invalid" => matches!(
                err,
                DecodeError::Invalid {
                    message: "Mission",
                    ..
                }
            ),
            "version" => matches!(err, DecodeError::WrongVersion { found: 2, .. }),
            _ => false,
        };
        assert!(
            ok,
            "{}: expected {kind}, got {err:?}",
            String::from_utf8_lossy(bytes)
        );
    }
    let many: Vec<[f64; 2]> = vec![[0.0, 0.0]; MAX_VIA_POINTS + 1];
    let mut m = Mission::to([0.0, 0.0]);
    m.via = many;
    assert!(encode_json(&m).is_err());
}

#[test]
fn robot_state_json_reads_as_documented() {
    let state = RobotState {
        robot: "r1".into(),
        estimate: Some(PoseEstimate {
            stamp_ns: 5,
            pose: Pose2 {
                x_m: 1.0,
                y_m: 2.0,
                yaw_rad: 0.5,
            },
            cov: PoseCov::diagonal(0.001, 0.001, 0.01),
        }),
        mode: LocalizationMode::OdometryOnly,
        cameras: vec!["c1".into()],
        views: vec![],
        last_vision_stamp_ns: Some(3),
        last_update_age_ns: Some(2),
        mission: MissionProgress {
            status: MissionStatus::Refused,
            id: Some("m1".into()),
            goal: Some([9.0, 9.0]),
            remaining_m: None,
            eta_s: None,
            reason: Some("goal is inside an obstacle".into()),
        },
        latency: Some(LatencyStats {
            p50_ns: 1,
            p99_ns: 2,
            max_ns: 3,
            samples: 4,
        }),
        counters: [(
            "odometry".to_owned(),
            MessageCounters {
                received: 10,
                malformed: 1,
                dropped: 2,
            },
        )]
        .into_iter()
        .collect(),
        path: vec![[1.0, 2.0], [1.1, 2.0]],
        answer: Some(MissionAnswer {
            id: Some("m1".into()),
            status: MissionStatus::Refused,
            reason: Some("goal is inside an obstacle".into()),
            stamp_ns: 4,
            request: None,
            speed_mps: None,
        }),
    };
    let bytes = encode_json(&state).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(v["wire_version"], 1);
    assert_eq!(v["mode"], "odometry_only");
    assert_eq!(v["path"][1][0], 1.1);
    assert_eq!(v["answer"]["status"], "refused");
    assert_eq!(v["answer"]["id"], "m1");
    assert_eq!(v["mission"]["status"], "refused");
    assert_eq!(v["estimate"]["pose"]["x_m"], 1.0);
    assert_eq!(v["counters"]["odometry"]["malformed"], 1);
    assert_eq!(decode_json::<RobotState>(&bytes).unwrap(), state);

    let minimal: RobotState = decode_json(br#"{"robot": "r2", "mode": "uninitialized"}"#).unwrap();
    assert_eq!(minimal.mission.status, MissionStatus::Idle);
    assert!(minimal.path.is_empty() && minimal.answer.is_none());
    // Without a path or an answer the reply has neither key.
    let v: serde_json::Value = serde_json::from_slice(&encode_json(&minimal).unwrap()).unwrap();
    assert!(v.get("path").is_none() && v.get("answer").is_none());
    let bad_path = br#"{"robot": "r2", "mode": "uninitialized", "path": [[0.0, 1e400]]}"#;
    assert!(decode_json::<RobotState>(bad_path).is_err());
    assert!(decode_json::<RobotState>(br#"{"robot": "r2", "mode": "vision"}"#).is_err());
    assert!(decode_json::<RobotState>(br#"{"robot": "r/2", "mode": "uninitialized"}"#).is_err());
}

#[test]
fn beacon_advert_json_is_a_registry_entry() {
    let json = br#"{ "robot": "r1", "element_diameter_m": 0.02,
        "elements": { "A": [0.10, 0.0, 0.30], "B": [0.0, 0.06, 0.30], "C": [0.0, 0.0, 0.30], "D": [0.0, -0.06, 0.30] } }"#;
    let advert: BeaconAdvert = decode_json(json).unwrap();
    assert_eq!(advert.elements.a, [0.10, 0.0, 0.30]);
    assert_eq!(advert.elements.to_array()[3], [0.0, -0.06, 0.30]);
    let back = encode_json(&advert).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&back).unwrap();
    assert_eq!(v["elements"]["B"][1], 0.06);
    assert_eq!(v["element_diameter_m"], 0.02);
    assert!(v.get("element_diameter").is_none());
    assert!(decode_json::<BeaconAdvert>(&back).is_ok());
    let bad = br#"{ "robot": "r1", "element_diameter_m": 0,
        "elements": { "A": [0.1, 0, 0.3], "B": [0, 0.06, 0.3], "C": [0, 0, 0.3], "D": [0, -0.06, 0.3] } }"#;
    assert!(matches!(
        decode_json::<BeaconAdvert>(bad),
        Err(DecodeError::Invalid { .. })
    ));
}

#[test]
fn beacon_advert_of_the_older_key_still_decodes() {
    let json = br#"{ "robot": "r1", "element_diameter": 0.02,
        "elements": { "A": [0.10, 0.0, 0.30], "B": [0.0, 0.06, 0.30], "C": [0.0, 0.0, 0.30], "D": [0.0, -0.06, 0.30] } }"#;
    let advert: BeaconAdvert = decode_json(json).unwrap();
    assert_eq!(advert.element_diameter_m, 0.02);
}

#[test]
fn json_garbage_never_panics() {
    let mut rng = Xorshift(7);
    let seeds: [&[u8]; 4] = [
        br#"{"goal": [1, 2], "via": [[1, 2]]}"#,
        br#"{"robot": "r1", "mode": "vision", "estimate": null}"#,
        br#"{"stamp_ns": 1, "robots": [], "cameras": [{"camera": "c1", "online": true}]}"#,
        b"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[",
    ];
    for seed in seeds {
        for _ in 0..3_000 {
            let mut bytes = seed.to_vec();
            for _ in 0..1 + rng.next() % 3 {
                let i = (rng.next() as usize) % bytes.len();
                bytes[i] = rng.next() as u8;
            }
            let _ = decode_json::<Mission>(&bytes);
            let _ = decode_json::<RobotState>(&bytes);
            let _ = decode_json::<FleetState>(&bytes);
            let _ = decode_json::<BeaconAdvert>(&bytes);
        }
    }
}

#[test]
fn camera_source_json_is_pinned() {
    let s = CameraSource {
        camera: "c1".into(),
        source: "gst:v4l2src".into(),
        online: false,
        reason: Some("pipeline reached end of stream".into()),
        retry_in_s: Some(0.5),
    };
    let json = String::from_utf8(encode_json(&s).unwrap()).unwrap();
    assert_eq!(
        json,
        r#"{"wire_version":1,"camera":"c1","source":"gst:v4l2src","online":false,"reason":"pipeline reached end of stream","retry_in_s":0.5}"#
    );
    assert_eq!(decode_json::<CameraSource>(json.as_bytes()).unwrap(), s);
    // A negative delay, or a camera id that is no key chunk, is refused.
    let bad = br#"{"camera": "c1", "source": "sim", "online": false, "retry_in_s": -1}"#;
    assert!(decode_json::<CameraSource>(bad).is_err());
    let bad = br#"{"camera": "c/1", "source": "sim", "online": true}"#;
    assert!(decode_json::<CameraSource>(bad).is_err());
}
