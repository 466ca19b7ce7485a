#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use super::*;
use crate::camera::{Distortion, Intrinsics};
use crate::messages::LocalizationMode;
use crate::net::{NetOptions, queryable, serve_json};

/// A query nobody answers ends this soon in these tests.
const SHORT: Duration = Duration::from_millis(300);
/// How often a followed robot is asked for in these tests.
const PERIOD: Duration = Duration::from_millis(10);

/// A session that listens on a free loopback port only and reaches its own queryables.
async fn session() -> Session {
    NetOptions::hub(super::super::LOOPBACK_ANY_PORT)
        .open()
        .await
        .unwrap()
}

fn robot(id: &str) -> RobotState {
    RobotState {
        robot: id.to_string(),
        estimate: None,
        mode: LocalizationMode::Uninitialized,
        cameras: vec![],
        views: vec![],
        last_vision_stamp_ns: None,
        last_update_age_ns: None,
        mission: MissionProgress::idle(),
        latency: None,
        counters: BTreeMap::new(),
        path: vec![],
        answer: None,
    }
}

fn fleet(robots: Vec<RobotState>) -> FleetState {
    FleetState {
        stamp_ns: 42,
        robots,
        cameras: vec![],
        rates_hz: BTreeMap::new(),
        counters: BTreeMap::new(),
        latency: None,
        clocks: vec![],
        latency_histogram: None,
    }
}

fn mission(id: &str) -> Mission {
    Mission {
        goal: [1.5, -0.5],
        heading_rad: None,
        via: vec![],
        speed_mps: None,
        id: Some(id.to_string()),
        queue: false,
    }
}

fn progress(id: &str, status: MissionStatus) -> MissionProgress {
    MissionProgress {
        status,
        id: Some(id.to_string()),
        ..MissionProgress::idle()
    }
}

fn answer(id: &str, status: MissionStatus, stamp_ns: u64) -> MissionAnswer {
    MissionAnswer {
        id: Some(id.to_string()),
        status,
        reason: None,
        stamp_ns,
        request: None,
        speed_mps: None,
    }
}

/// A fleet that answers `lps/fleet/state` with `r1` alone, and `r1`'s state with each
/// state of `script` in turn (the last one for ever after).
async fn scripted_fleet(
    session: &Session,
    script: Vec<RobotState>,
) -> (zenoh::query::Queryable<()>, zenoh::query::Queryable<()>) {
    let fleet_json = encode_json(&fleet(vec![robot("r1")])).unwrap();
    let state = serve_json(session, keys::FLEET_STATE.to_string(), fleet_json)
        .await
        .unwrap();
    let script = Arc::new(Mutex::new(script));
    let key = keys::robot_state("r1");
    let reply_key = key.clone();
    let robot = queryable(session, &key, move |q| {
        let next = {
            let mut s = script.lock().unwrap();
            if s.len() > 1 {
                s.remove(0)
            } else {
                s[0].clone()
            }
        };
        let bytes = encode_json(&next).unwrap();
        zenoh::Wait::wait(q.reply(&reply_key, bytes)).unwrap();
    })
    .await
    .unwrap();
    (state, robot)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleet_state_is_what_the_fleet_serves_and_its_json_as_sent() {
    let s = session().await;
    let served = fleet(vec![robot("r1"), robot("r2")]);
    let json = encode_json(&served).unwrap();
    let _q = serve_json(&s, keys::FLEET_STATE.to_string(), json.clone())
        .await
        .unwrap();
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    assert_eq!(client.fleet_state().await.unwrap(), served);
    let (state, text) = client.fleet_state_json().await.unwrap();
    assert_eq!(state, served);
    assert_eq!(text.as_bytes(), json.as_slice());
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_fleet_names_the_key_asked_once_the_timeout_passes() {
    let s = session().await;
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    let t0 = Instant::now();
    match client.fleet_state().await {
        Err(ClientError::NoFleet { key, timeout }) => {
            assert_eq!(key, keys::FLEET_STATE);
            assert_eq!(timeout, SHORT);
        }
        other => panic!("not NoFleet: {other:?}"),
    }
    assert!(t0.elapsed() < SHORT * 10, "took {:?}", t0.elapsed());
    match client.robot_state("r1").await {
        Err(ClientError::NoFleet { key, .. }) => assert_eq!(key, keys::robot_state("r1")),
        other => panic!("not NoFleet: {other:?}"),
    }
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_the_fleet_does_not_answer_for_is_unknown_and_a_known_one_answers() {
    let s = session().await;
    let _fleet = scripted_fleet(&s, vec![robot("r1")]).await;
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    assert_eq!(client.robot_state("r1").await.unwrap(), robot("r1"));
    match client.robot_state("r2").await {
        Err(ClientError::UnknownRobot { robot, key }) => {
            assert_eq!(robot, "r2");
            assert_eq!(key, keys::robot_state("r2"));
        }
        other => panic!("not UnknownRobot: {other:?}"),
    }
    let all = client.robot_states().await.unwrap();
    assert_eq!(all, vec![robot("r1")]);
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_reply_that_is_not_the_message_is_a_bad_reply_naming_its_key() {
    let s = session().await;
    let _q = serve_json(
        &s,
        keys::FLEET_STATE.to_string(),
        b"{\"robots\": 3}".to_vec(),
    )
    .await
    .unwrap();
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    match client.fleet_state().await {
        Err(ClientError::BadReply { key, .. }) => assert_eq!(key, keys::FLEET_STATE),
        other => panic!("not BadReply: {other:?}"),
    }
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_id_that_cannot_be_a_key_chunk_is_refused_before_anything_is_sent() {
    let s = session().await;
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    assert!(matches!(
        client.put_mission("r/1", &mission("m1")).await,
        Err(ClientError::BadId { id, .. }) if id == "r/1"
    ));
    assert!(matches!(
        client.robot_state("r*").await,
        Err(ClientError::BadId { .. })
    ));
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missions_and_cancels_are_put_as_json_on_the_robots_mission_key() {
    let s = session().await;
    let heard: Arc<Mutex<Vec<(String, MissionRequest)>>> = Arc::default();
    let h = heard.clone();
    let _sub = s
        .declare_subscriber(keys::all_missions())
        .callback(move |sample| {
            let r = decode_json::<MissionRequest>(&sample.payload().to_bytes()).unwrap();
            h.lock().unwrap().push((sample.key_expr().to_string(), r));
        })
        .await
        .unwrap();
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    client.put_mission("r1", &mission("m1")).await.unwrap();
    client.cancel_mission("r2", Some("m7")).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while heard.lock().unwrap().len() < 2 && Instant::now() < deadline {
        tokio::time::sleep(PERIOD).await;
    }
    let heard = heard.lock().unwrap().clone();
    assert_eq!(
        heard,
        vec![
            (keys::mission("r1"), MissionRequest::Go(mission("m1"))),
            (
                keys::mission("r2"),
                MissionRequest::Cancel(MissionCancel {
                    cancel: true,
                    id: Some("m7".into())
                })
            ),
        ]
    );
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn following_a_mission_skips_the_previous_one_and_ends_when_it_is_reached() {
    let s = session().await;
    let with = |m: MissionProgress| RobotState {
        mission: m,
        ..robot("r1")
    };
    let script = vec![
        with(progress("old", MissionStatus::Reached)),
        with(progress("m1", MissionStatus::Active)),
        with(progress("m1", MissionStatus::Active)),
        with(progress("m1", MissionStatus::Reached)),
    ];
    let _fleet = scripted_fleet(&s, script).await;
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    let mut seen = Vec::new();
    let end = client
        .follow_mission("r1", "m1", PERIOD, Duration::from_secs(5), |st| {
            seen.push(st.mission.status)
        })
        .await
        .unwrap();
    assert_eq!(
        end,
        MissionEnd::Ended(progress("m1", MissionStatus::Reached))
    );
    assert_eq!(
        seen,
        vec![
            MissionStatus::Active,
            MissionStatus::Active,
            MissionStatus::Reached
        ]
    );
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_mission_ends_its_following_with_the_answer() {
    let s = session().await;
    let refused = MissionAnswer {
        reason: Some("goal outside the room".into()),
        ..answer("m2", MissionStatus::Refused, 9)
    };
    let script = vec![RobotState {
        mission: progress("m1", MissionStatus::Active),
        answer: Some(refused.clone()),
        ..robot("r1")
    }];
    let _fleet = scripted_fleet(&s, script).await;
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    let end = client
        .follow_mission("r1", "m2", PERIOD, Duration::from_secs(5), |_| {})
        .await
        .unwrap();
    assert_eq!(end, MissionEnd::Refused(refused));
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn following_gives_up_with_a_timeout_naming_the_robots_key() {
    let s = session().await;
    let script = vec![RobotState {
        mission: progress("m1", MissionStatus::Active),
        ..robot("r1")
    }];
    let _fleet = scripted_fleet(&s, script).await;
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    let given = Duration::from_millis(200);
    let t0 = Instant::now();
    match client
        .follow_mission("r1", "m1", PERIOD, given, |_| {})
        .await
    {
        Err(ClientError::Timeout { key, after }) => {
            assert_eq!(key, keys::robot_state("r1"));
            assert_eq!(after, given);
        }
        other => panic!("not Timeout: {other:?}"),
    }
    assert!(t0.elapsed() >= given - PERIOD, "{:?}", t0.elapsed());
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_next_answer_is_neither_the_one_before_nor_another_ids() {
    let s = session().await;
    let before = answer("m0", MissionStatus::Active, 1);
    let with = |a: MissionAnswer| RobotState {
        answer: Some(a),
        ..robot("r1")
    };
    let script = vec![
        with(before.clone()),
        with(answer("other", MissionStatus::Queued, 2)),
        with(answer("m1", MissionStatus::Waiting, 3)),
    ];
    let _fleet = scripted_fleet(&s, script).await;
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    let got = client
        .next_answer(
            "r1",
            Some(&before),
            Some("m1"),
            PERIOD,
            Duration::from_secs(5),
        )
        .await
        .unwrap();
    assert_eq!(got, answer("m1", MissionStatus::Waiting, 3));
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn camera_infos_keep_the_files_whose_name_is_their_keys_camera() {
    let s = session().await;
    let cam = |name: &str| {
        Camera::new(
            name,
            640,
            480,
            Intrinsics {
                fx: 500.0,
                fy: 500.0,
                cx: 319.5,
                cy: 239.5,
                distortion: Distortion::default(),
            },
        )
    };
    let file = |name: &str| cam(name).to_json_string().into_bytes();
    let _c1 = serve_json(&s, keys::camera_info("C1"), file("C1"))
        .await
        .unwrap();
    // An edge that serves another camera's file under its own key is not believed.
    let _c2 = serve_json(&s, keys::camera_info("C2"), file("C1"))
        .await
        .unwrap();
    let _c3 = serve_json(&s, keys::camera_info("C3"), b"not a camera".to_vec())
        .await
        .unwrap();
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    let got = client.camera_infos().await.unwrap();
    assert_eq!(got, vec![cam("C1")]);
    s.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleet_clock_answers_with_its_reading_and_hears_who_asked() {
    #[derive(Debug)]
    struct Fixed;
    impl crate::clock::Clock for Fixed {
        fn now_ns(&self) -> u64 {
            123_456_789
        }
    }
    let s = session().await;
    let heard: Arc<Mutex<Vec<ClockQuery>>> = Arc::default();
    let h = heard.clone();
    let _q = super::super::clock::serve_fleet_clock(
        &s,
        Arc::new(Fixed),
        Arc::new(super::super::Intake::new()),
        move |q, _| h.lock().unwrap().push(q),
    )
    .await
    .unwrap();
    let client = FleetClient::new(s.clone()).with_timeout(SHORT);
    let query = ClockQuery {
        role: "edge".into(),
        id: "C1".into(),
        report: None,
    };
    let reply = client.fleet_clock(&query).await.unwrap();
    assert_eq!(reply.fleet_ns, 123_456_789);
    assert_eq!(heard.lock().unwrap().clone(), vec![query]);
    s.close().await.unwrap();
}
