//! The roles of a scenario started by hand, as a newcomer would, on two real `zenohd` routers in
//! a mesh (`deploy/zenoh/router.json5` and `router-2.json5`): the fleet on the first router,
//! the robot and the edges on the second, each a client with its own config and user; the
//! operator's `lps status` and `lps goto` on the first. The robot is localized and driven across
//! the mesh; the first router killed mid-mission and restarted, every role comes back by itself
//! within 10 s and the mission goes on to its goal.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::time::{Duration, Instant};

#[path = "common/routers.rs"]
mod routers;

use routers::{Role, SCENARIO, Zenohd, edge_role, operator, robot_role, watch_truth};

/// The robot r1 and the four cameras of test 2, each a role of its own, on `router`.
fn field_roles(router: &Zenohd) -> Vec<Role> {
    let mut roles = vec![robot_role(router)];
    roles.extend(["C1", "C2", "C3", "C4"].map(|c| edge_role(c, router)));
    roles
}

#[test]
fn roles_by_hand_on_two_routers_localize_and_drive_the_robot_across_the_mesh() {
    let first = Zenohd::start("router.json5", None);
    let second = Zenohd::start("router-2.json5", Some(&first.endpoint));
    let _fleet = Role::start(&["fleet", "--scenario", SCENARIO], "fleet", &first);
    let _field = field_roles(&second);

    // The operator, on the first router, sees the robot localized by the cameras, and two or
    // more of them online (the first to report can localize it alone, on the plane).
    let deadline = Instant::now() + Duration::from_secs(40);
    loop {
        let (ok, out, err) = operator(&["status", "--json"], &first);
        if ok
            && let Ok(v) = serde_json::from_str::<serde_json::Value>(&out)
            && let Some(r) = v["robots"].as_array().and_then(|rs| rs.first())
            && r["estimate"].is_object()
            && r["mode"] != "odometry_only"
            && v["cameras"]
                .as_array()
                .is_some_and(|cs| cs.iter().filter(|c| c["online"] == true).count() >= 2)
        {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "r1 not localized through the routers, two cameras online, within 40 s: \
             {out}{err}\n{}\n{}",
            first.log(),
            second.log()
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    // A mission from the operator: the fleet's setpoints cross the mesh to the robot.
    let (ok, out, err) = operator(&["goto", "r1", "0.5", "0.0", "--speed", "0.3"], &first);
    assert!(ok, "{out}{err}");
    assert!(out.contains("r1 Reached at"), "{out}{err}");

    // The first router killed mid-mission and restarted where it was: every role comes back
    // by itself, and the mission goes on to its goal.
    let (ok, out, err) = operator(
        &["goto", "r1", "1.5", "0.0", "--speed", "0.3", "--no-wait"],
        &first,
    );
    assert!(ok, "{out}{err}");
    std::thread::sleep(Duration::from_millis(1500));
    let mut first = first;
    let endpoint = first.endpoint.clone();
    first.kill();
    std::thread::sleep(Duration::from_secs(2));
    let first = Zenohd::start_on("router.json5", &endpoint, None);
    let back = Instant::now();
    loop {
        let (ok, out, _) = operator(&["status", "--json"], &first);
        let fresh = ok
            && serde_json::from_str::<serde_json::Value>(&out).is_ok_and(|v| {
                let online = v["cameras"]
                    .as_array()
                    .map_or(0, |cs| cs.iter().filter(|c| c["online"] == true).count());
                let r = &v["robots"][0];
                online == 4
                    && r["mode"] == "vision"
                    && r["last_update_age_ns"].as_u64() < Some(500_000_000)
            });
        if fresh {
            break;
        }
        assert!(
            back.elapsed() < Duration::from_secs(10),
            "the roles did not come back within 10 s of the router's restart: {out}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    println!(
        "every role back {:.1} s after the restart",
        back.elapsed().as_secs_f64()
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let (_, out, _) = operator(&["status", "--json"], &first);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_default();
        let r = &v["robots"][0];
        if r["mission"]["status"] == "reached" {
            let x = r["estimate"]["pose"]["x_m"].as_f64().unwrap();
            assert!((x - 1.5).abs() < 0.02, "reached at x = {x}");
            break;
        }
        assert!(Instant::now() < deadline, "the mission did not go on: {r}");
        std::thread::sleep(Duration::from_millis(250));
    }
}

fn robot_state(router: &Zenohd) -> serde_json::Value {
    let (_, out, _) = operator(&["status", "--json"], router);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_default();
    v["robots"][0].clone()
}

#[test]
fn a_fleet_killed_mid_mission_resumes_it_from_its_state_directory() {
    let router = Zenohd::start("router.json5", None);
    let dir = tempfile::tempdir().unwrap();
    let state_dir = dir.path().join("fleet-state");
    let fleet_args = [
        "fleet",
        "--scenario",
        SCENARIO,
        "--state-dir",
        state_dir.to_str().unwrap(),
    ];
    let mut fleet = Role::start(&fleet_args, "fleet", &router);
    let _field = field_roles(&router);
    let (_rt, truth) = watch_truth(&router);
    let deadline = Instant::now() + Duration::from_secs(40);
    while robot_state(&router)["mode"] != "vision" {
        assert!(Instant::now() < deadline, "r1 not localized within 40 s");
        std::thread::sleep(Duration::from_millis(300));
    }
    let goto = [
        "goto",
        "r1",
        "1.5",
        "0.0",
        "--speed",
        "0.3",
        "--id",
        "far",
        "--no-wait",
    ];
    let (ok, out, err) = operator(&goto, &router);
    assert!(ok, "{out}{err}");
    std::thread::sleep(Duration::from_millis(2000));

    // SIGKILL mid-mission: the robot's own watchdog brakes at the setpoint's deadline (three
    // control periods, 150 ms) and it stands still after its braking distance.
    let _ = fleet.0.kill();
    let _ = fleet.0.wait();
    let killed = Instant::now();
    std::thread::sleep(Duration::from_millis(1500));
    let x_from = |from_ms: u64| -> Vec<f64> {
        let t = truth.lock().unwrap();
        t.iter()
            .filter(|(at, _)| *at > killed + Duration::from_millis(from_ms))
            .map(|(_, t)| t.pose.x_m)
            .collect()
    };
    let (since_kill, at_rest) = (x_from(0), x_from(1000));
    assert!(at_rest.len() > 10, "no truth heard after the kill");
    let rolled = since_kill.last().unwrap() - since_kill.first().unwrap();
    let still = at_rest.last().unwrap() - at_rest.first().unwrap();
    // At 0.3 m/s: 45 mm to the deadline, then about 90 mm of braking.
    assert!(
        rolled < 0.15,
        "the robot went on {rolled} m without a fleet"
    );
    assert!(
        still.abs() < 0.001,
        "the robot still moves a second after: {still} m"
    );
    let stopped_at = *at_rest.last().unwrap();
    assert!(
        stopped_at > 0.1 && stopped_at < 1.4,
        "stopped at x = {stopped_at}"
    );
    println!(
        "without its fleet the robot rolled {:.0} mm and stood",
        rolled * 1e3
    );

    // Restarted with its state: localized again and the same mission resumed within 5 s.
    let _fleet = Role::start(&fleet_args, "fleet", &router);
    let restarted = Instant::now();
    loop {
        let r = robot_state(&router);
        if r["mode"] == "vision"
            && r["mission"]["id"] == "far"
            && r["mission"]["status"] == "active"
        {
            break;
        }
        assert!(
            restarted.elapsed() < Duration::from_secs(5),
            "the mission was not resumed within 5 s of the restart: {r}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    println!(
        "resumed {:.1} s after the restart",
        restarted.elapsed().as_secs_f64()
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let r = robot_state(&router);
        if r["mission"]["status"] == "reached" {
            assert_eq!(r["mission"]["id"], "far");
            let x = r["estimate"]["pose"]["x_m"].as_f64().unwrap();
            assert!((x - 1.5).abs() < 0.02, "reached at x = {x}");
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the resumed mission was not reached: {r}"
        );
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// Which of `names` the fleet's state shows online, and r1's mode.
fn online(router: &Zenohd, names: &[&str]) -> (Vec<String>, serde_json::Value) {
    let (_, out, _) = operator(&["status", "--json"], router);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_default();
    let up = v["cameras"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|c| c["online"] == true)
        .filter_map(|c| c["camera"].as_str())
        .filter(|c| names.contains(c))
        .map(str::to_string)
        .collect();
    (up, v["robots"][0]["mode"].clone())
}

/// Wait up to `within` for `done`, polling `f`; how long it took.
fn until<T>(within: Duration, mut f: impl FnMut() -> T, done: impl Fn(&T) -> bool) -> Duration
where
    T: std::fmt::Debug,
{
    let t0 = Instant::now();
    loop {
        let v = f();
        if done(&v) {
            return t0.elapsed();
        }
        assert!(t0.elapsed() < within, "not within {within:?}: {v:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn the_far_router_s_cameras_go_offline_with_it_and_come_back_by_themselves() {
    let first = Zenohd::start("router.json5", None);
    let mut second = Zenohd::start("router-2.json5", Some(&first.endpoint));
    let _fleet = Role::start(&["fleet", "--scenario", SCENARIO], "fleet", &first);
    // The robot and C1 (which sees its start) on the first floor, C2–C4 on the second.
    let _near = [robot_role(&first), edge_role("C1", &first)];
    let far = ["C2", "C3", "C4"];
    let _far = far.map(|c| edge_role(c, &second));
    let all_up = |(up, mode): &(Vec<String>, serde_json::Value)| up.len() == 3 && *mode == "vision";
    until(Duration::from_secs(40), || online(&first, &far), all_up);

    // The second router gone (its link and its clients' with it): its cameras offline within
    // 2 s, the robot still in vision through C1.
    let endpoint = second.endpoint.clone();
    second.kill();
    let down = until(
        Duration::from_secs(2),
        || online(&first, &far),
        |(up, _)| up.is_empty(),
    );
    let (_, mode) = online(&first, &far);
    assert_eq!(mode, "vision", "the robot left vision with the far cameras");
    // Back where it was: the edges reconnect by themselves, observations flow within 2 s.
    std::thread::sleep(Duration::from_secs(3));
    let _second = Zenohd::start_on("router-2.json5", &endpoint, Some(&first.endpoint));
    let up = until(Duration::from_secs(2), || online(&first, &far), all_up);
    println!(
        "far cameras offline {:.1} s after their router went, online {:.1} s after it came back",
        down.as_secs_f64(),
        up.as_secs_f64()
    );
}
