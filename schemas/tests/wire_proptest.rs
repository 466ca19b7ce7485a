//! Property tests of the codec: every valid message round-trips exactly (postcard and JSON), and
//! no byte string makes a decoder panic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::f64::consts::PI;

use proptest::collection::{btree_map, vec};
use proptest::option;
use proptest::prelude::*;
use schemas::codec::{JsonMessage, WireMessage, decode_json, encode_json};
use schemas::geometry::Pose2;
use schemas::messages::*;
use schemas::{decode, encode};

fn id() -> impl Strategy<Value = String> {
    "[A-Za-z0-9_.-][A-Za-z0-9_.:@-]{0,15}"
}

/// Any finite f64: mostly ordinary magnitudes, sometimes the extremes (subnormals, 1e308).
fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -1e4..1e4f64,
        1 => any::<f64>().prop_filter("finite", |v| v.is_finite()),
    ]
}

fn variance() -> BoxedStrategy<f64> {
    prop_oneof![3 => 0.0..1e2f64, 1 => finite().prop_map(f64::abs)].boxed()
}

/// A covariance `rho·σ_i·σ_j` with |rho| ≤ 1.
fn covariance_of(var_i: f64, var_j: f64) -> impl Strategy<Value = f64> {
    (-1.0..=1.0f64).prop_map(move |rho| rho * var_i.sqrt() * var_j.sqrt())
}

fn pixel_cov() -> impl Strategy<Value = PixelCov> {
    (variance(), variance())
        .prop_flat_map(|(uu, vv)| covariance_of(uu, vv).prop_map(move |uv| PixelCov { uu, uv, vv }))
}

fn pose_cov() -> impl Strategy<Value = PoseCov> {
    (variance(), variance(), variance()).prop_flat_map(|(xx, yy, yawyaw)| {
        (
            covariance_of(xx, yy),
            covariance_of(xx, yawyaw),
            covariance_of(yy, yawyaw),
        )
            .prop_map(move |(xy, xyaw, yyaw)| PoseCov {
                xx,
                xy,
                xyaw,
                yy,
                yyaw,
                yawyaw,
            })
    })
}

fn pose() -> impl Strategy<Value = Pose2> {
    (finite(), finite(), -PI..=PI).prop_map(|(x_m, y_m, yaw_rad)| Pose2 { x_m, y_m, yaw_rad })
}

fn centroid() -> impl Strategy<Value = ElementCentroid> {
    (finite(), finite(), pixel_cov()).prop_map(|(u_px, v_px, cov)| ElementCentroid {
        u_px,
        v_px,
        cov,
    })
}

fn beacon_observation() -> impl Strategy<Value = BeaconObservation> {
    (
        option::of(id()),
        [centroid(), centroid(), centroid(), centroid()],
        0.0..=1.0f64,
    )
        .prop_map(|(robot, elements, score)| BeaconObservation {
            robot,
            elements,
            score,
        })
}

fn blob() -> impl Strategy<Value = Blob> {
    (finite(), finite(), variance(), pixel_cov()).prop_map(|(u_px, v_px, area_px2, cov)| Blob {
        u_px,
        v_px,
        area_px2,
        cov,
    })
}

fn window(width: u32, height: u32) -> impl Strategy<Value = PixelWindow> {
    (0..width, 0..height).prop_flat_map(move |(u_min_px, v_min_px)| {
        (u_min_px + 1..=width, v_min_px + 1..=height).prop_map(move |(u_max_px, v_max_px)| {
            PixelWindow {
                u_min_px,
                v_min_px,
                u_max_px,
                v_max_px,
            }
        })
    })
}

fn observation() -> impl Strategy<Value = Observation> {
    (1..5000u32, 1..5000u32).prop_flat_map(|(w, h)| {
        let scan = prop_oneof![
            Just(Scan::FullFrame),
            vec(window(w, h), 0..4).prop_map(Scan::Windows)
        ];
        (
            id(),
            any::<u64>(),
            any::<u64>(),
            scan,
            vec(beacon_observation(), 0..4),
            vec(blob(), 0..6),
        )
            .prop_map(
                move |(camera, seq, stamp_ns, scan, beacons, blobs)| Observation {
                    camera,
                    seq,
                    stamp_ns,
                    image_width_px: w,
                    image_height_px: h,
                    scan,
                    beacons,
                    blobs,
                },
            )
    })
}

fn prediction() -> impl Strategy<Value = Prediction> {
    (id(), any::<u64>(), pose(), pose_cov()).prop_map(|(robot, stamp_ns, pose, cov)| Prediction {
        robot,
        estimate: PoseEstimate {
            stamp_ns,
            pose,
            cov,
        },
    })
}

fn odometry() -> impl Strategy<Value = Odometry> {
    (id(), any::<u64>(), any::<u64>(), finite(), finite()).prop_map(
        |(robot, seq, stamp_ns, left_m, right_m)| Odometry {
            robot,
            seq,
            stamp_ns,
            left_m,
            right_m,
        },
    )
}

fn setpoint() -> impl Strategy<Value = Setpoint> {
    (
        id(),
        any::<u64>(),
        any::<u64>(),
        finite(),
        finite(),
        any::<u64>(),
    )
        .prop_map(|(robot, seq, a, v_left_mps, v_right_mps, b)| Setpoint {
            robot,
            seq,
            stamp_ns: a.min(b),
            v_left_mps,
            v_right_mps,
            valid_until_ns: a.max(b),
        })
}

fn sim_truth() -> impl Strategy<Value = SimTruth> {
    (id(), any::<u64>(), pose(), finite(), finite()).prop_map(
        |(robot, stamp_ns, pose, v_left_mps, v_right_mps)| SimTruth {
            robot,
            stamp_ns,
            pose,
            v_left_mps,
            v_right_mps,
        },
    )
}

fn sim_clock() -> impl Strategy<Value = SimClock> {
    (any::<u64>(), variance()).prop_map(|(stamp_ns, time_scale)| SimClock {
        stamp_ns,
        time_scale,
    })
}

fn point() -> impl Strategy<Value = [f64; 2]> {
    [finite(), finite()]
}

fn mission() -> impl Strategy<Value = Mission> {
    (
        point(),
        // Headings within the two turns a mission may ask for (beyond, it is refused).
        option::of(-MAX_HEADING_RAD..=MAX_HEADING_RAD),
        vec(point(), 0..8),
        option::of(1e-3..10.0f64),
        option::of(id()),
        any::<bool>(),
    )
        .prop_map(|(goal, heading_rad, via, speed_mps, id, queue)| Mission {
            goal,
            heading_rad,
            via,
            speed_mps,
            id,
            queue,
        })
}

fn mission_progress() -> impl Strategy<Value = MissionProgress> {
    let status = prop_oneof![
        Just(MissionStatus::Idle),
        Just(MissionStatus::Active),
        Just(MissionStatus::Waiting),
        Just(MissionStatus::Reached),
        Just(MissionStatus::Aborted),
        Just(MissionStatus::Refused),
        Just(MissionStatus::Cancelled),
        Just(MissionStatus::Queued),
    ];
    (
        status,
        option::of(id()),
        option::of(point()),
        option::of(variance()),
        option::of(variance()),
        option::of(".{0,40}"),
    )
        .prop_map(
            |(status, id, goal, remaining_m, eta_s, reason)| MissionProgress {
                status,
                id,
                goal,
                remaining_m,
                eta_s,
                reason,
            },
        )
}

fn latency() -> impl Strategy<Value = LatencyStats> {
    (any::<u64>(), any::<u64>(), any::<u64>(), any::<u64>()).prop_map(
        |(p50_ns, p99_ns, max_ns, samples)| LatencyStats {
            p50_ns,
            p99_ns,
            max_ns,
            samples,
        },
    )
}

fn counters() -> impl Strategy<Value = BTreeMap<String, MessageCounters>> {
    btree_map(
        "[a-z_]{1,12}",
        (any::<u64>(), any::<u64>(), any::<u64>()).prop_map(|(received, malformed, dropped)| {
            MessageCounters {
                received,
                malformed,
                dropped,
            }
        }),
        0..4,
    )
}

fn robot_state() -> impl Strategy<Value = RobotState> {
    let estimate =
        (any::<u64>(), pose(), pose_cov()).prop_map(|(stamp_ns, pose, cov)| PoseEstimate {
            stamp_ns,
            pose,
            cov,
        });
    let localized = (
        estimate,
        prop_oneof![
            Just(LocalizationMode::Vision),
            Just(LocalizationMode::OdometryOnly)
        ],
    )
        .prop_map(|(e, mode)| (Some(e), mode));
    let localization = prop_oneof![Just((None, LocalizationMode::Uninitialized)), localized];
    (
        id(),
        localization,
        vec(id(), 0..4),
        option::of(any::<u64>()),
        option::of(any::<u64>()),
        mission_progress(),
        option::of(latency()),
        counters(),
    )
        .prop_map(
            |(
                robot,
                (estimate, mode),
                cameras,
                last_vision_stamp_ns,
                last_update_age_ns,
                mission,
                latency,
                counters,
            )| RobotState {
                robot,
                estimate,
                mode,
                cameras,
                views: vec![],
                last_vision_stamp_ns,
                last_update_age_ns,
                mission,
                latency,
                counters,
                path: Vec::new(),
                answer: None,
            },
        )
}

fn camera_status() -> impl Strategy<Value = CameraStatus> {
    (
        id(),
        any::<bool>(),
        option::of(any::<u64>()),
        variance(),
        vec(id(), 0..4),
        prop_oneof![
            Just(CameraPlacement::Given),
            Just(CameraPlacement::Placing),
            Just(CameraPlacement::Placed),
            Just(CameraPlacement::Moved),
        ],
        option::of([-50.0..50.0f64, -50.0..50.0f64, 0.0..10.0f64]),
        option::of(variance()),
    )
        .prop_map(
            |(camera, online, last_stamp_ns, rate_hz, robots, placement, centre_m, residual_px)| {
                CameraStatus {
                    camera,
                    online,
                    last_stamp_ns,
                    rate_hz,
                    robots,
                    placement,
                    centre_m,
                    centre_std_m: centre_m.map(|c| c.map(|x| x.abs() * 1e-4)),
                    rotation_std_deg: centre_m.map(|c| c.map(|x| x.abs() * 1e-3)),
                    residual_px,
                }
            },
        )
}

fn fleet_state() -> impl Strategy<Value = FleetState> {
    (
        any::<u64>(),
        vec(robot_state(), 0..3),
        vec(camera_status(), 0..4),
        btree_map("[a-z_]{1,12}", variance(), 0..4),
        counters(),
        option::of(latency()),
    )
        .prop_map(
            |(stamp_ns, robots, cameras, rates_hz, counters, latency)| FleetState {
                stamp_ns,
                robots,
                cameras,
                rates_hz,
                counters,
                latency,
                clocks: Vec::new(),
                latency_histogram: None,
            },
        )
}

fn beacon_advert() -> impl Strategy<Value = BeaconAdvert> {
    let p = || [finite(), finite(), finite()];
    (
        id(),
        1e-4..1.0f64,
        [p(), p(), p(), p()],
        proptest::option::of(0.05..2.0f64),
    )
        .prop_map(
            |(robot, element_diameter_m, e, wheel_base_m)| BeaconAdvert {
                robot,
                element_diameter_m,
                elements: BeaconElements::from_array(e),
                wheel_base_m,
            },
        )
}

fn round_trips<T: WireMessage + PartialEq + std::fmt::Debug>(msg: &T) -> Result<(), TestCaseError> {
    let bytes = encode(msg).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(bytes.first(), Some(&0x01), "wire version first");
    let back: T = decode(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(&back, msg);
    // Any strict prefix is refused, and so is one extra byte.
    let cut = bytes.len() / 2;
    prop_assert!(decode::<T>(&bytes[..cut]).is_err());
    let mut longer = bytes.clone();
    longer.push(0);
    prop_assert!(decode::<T>(&longer).is_err());
    Ok(())
}

fn json_round_trips<T: JsonMessage + PartialEq + std::fmt::Debug>(
    msg: &T,
) -> Result<(), TestCaseError> {
    let bytes = encode_json(msg).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let back: T = decode_json(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    prop_assert_eq!(&back, msg);
    Ok(())
}

proptest! {
    #[test]
    fn observation_round_trips(m in observation()) { round_trips(&m)?; }

    #[test]
    fn prediction_round_trips(m in prediction()) { round_trips(&m)?; }

    #[test]
    fn odometry_round_trips(m in odometry()) { round_trips(&m)?; }

    #[test]
    fn setpoint_round_trips(m in setpoint()) { round_trips(&m)?; }

    #[test]
    fn sim_truth_round_trips(m in sim_truth()) { round_trips(&m)?; }

    #[test]
    fn sim_clock_round_trips(m in sim_clock()) { round_trips(&m)?; }

    #[test]
    fn mission_round_trips(m in mission()) { json_round_trips(&m)?; }

    #[test]
    fn robot_state_round_trips(m in robot_state()) { json_round_trips(&m)?; }

    #[test]
    fn fleet_state_round_trips(m in fleet_state()) { json_round_trips(&m)?; }

    #[test]
    fn beacon_advert_round_trips(m in beacon_advert()) { json_round_trips(&m)?; }

    #[test]
    fn no_bytes_make_a_decoder_panic(bytes in vec(any::<u8>(), 0..400)) {
        let _ = decode::<Observation>(&bytes);
        let _ = decode::<Prediction>(&bytes);
        let _ = decode::<Odometry>(&bytes);
        let _ = decode::<Setpoint>(&bytes);
        let _ = decode::<SimTruth>(&bytes);
        let _ = decode::<SimClock>(&bytes);
        let _ = decode_json::<Mission>(&bytes);
        let _ = decode_json::<RobotState>(&bytes);
        let _ = decode_json::<FleetState>(&bytes);
        let _ = decode_json::<BeaconAdvert>(&bytes);
    }

    #[test]
    fn flipped_bits_never_panic_and_never_pass_invalid_values(
        m in observation(),
        flips in vec((any::<prop::sample::Index>(), 0..8u8), 1..6),
    ) {
        let mut bytes = encode(&m).unwrap();
        for (i, bit) in flips {
            let at = i.index(bytes.len());
            bytes[at] ^= 1 << bit;
        }
        if let Ok(back) = decode::<Observation>(&bytes) {
            prop_assert_eq!(back.validate(), Ok(()));
        }
    }
}
