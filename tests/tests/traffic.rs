//! Multi-robot traffic without transport (`lps_tests::traffic`): the traffic scenarios of
//! `deploy/scenarios/` with the fleet's mission control on the robots' true poses. Short runs:
//! the swap, the head-on meeting in the corridor and the four-way crossing must each end with
//! every mission reached, no two robots closer than two radii and no robot waiting without
//! saying why; eight robots on random missions for a minute keep reaching them. The harness
//! itself is checked on one robot alone (the paper's test 2), and the scenarios on each of their
//! robots alone. Each test prints its report (`cargo test --workspace --test traffic --
//! --nocapture`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;

use lps_tests::scenario;
use lps_tests::traffic::{
    FollowUps, ROBOT_RADIUS_M, TrafficOptions, TrafficReport, clearance_m, reason_pattern, run,
};
use nalgebra::Point2;
use schemas::messages::MissionStatus;

/// The scenario's missions only, at its physics rate, for at most `run_s` of sim time (the
/// harness steps eight robots at 400 Hz in well under a second of a debug build: the fleet's
/// ticks are the cost).
fn options(run_s: f64) -> TrafficOptions {
    TrafficOptions::missions_only(run_s)
}

fn run_scenario(name: &str, options: &TrafficOptions) -> TrafficReport {
    let report = run(&scenario(name), options).unwrap();
    println!("{report}");
    report
}

/// Every mission reached, nobody closer than two radii, no unexplained wait.
fn assert_clean_finish(r: &TrafficReport) {
    let stuck: Vec<String> = r
        .missions
        .iter()
        .filter(|m| m.status != MissionStatus::Reached)
        .map(|m| {
            format!(
                "{} {} ({})",
                m.robot,
                m.status.as_str(),
                m.reason.as_deref().unwrap_or("no reason")
            )
        })
        .collect();
    assert!(
        r.scenario_missions_reached(),
        "{}: missions not reached after {:.0} s: {}",
        r.scenario,
        r.sim_s,
        stuck.join(", ")
    );
    assert!(
        r.closest_m() >= 2.0 * ROBOT_RADIUS_M,
        "{}: robots {:?} came {:.3} m apart",
        r.scenario,
        r.closest.as_ref().map(|c| &c.pair),
        r.closest_m()
    );
    assert_eq!(
        r.waiting_without_reason, 0,
        "{}: waiting without a reason",
        r.scenario
    );
    assert_eq!(r.setpoints_refused, 0, "{}", r.scenario);
}

#[test]
fn one_robot_alone_drives_the_papers_square_in_the_harness() {
    let r = run_scenario("paper-test2.toml", &options(120.0));
    assert!(r.scenario_missions_reached(), "{r}");
    assert_eq!(r.counts().sent, 1);
    let m = &r.missions[0];
    // The square is 8.8 m at 0.3 m/s (29 s) plus four turns in place; with nothing in its way
    // it never waits, and alone in the harness it takes the same time as in the run.
    let took_s = m.time_to_reach_s().unwrap();
    assert!(took_s > 29.0 && took_s < 60.0, "{took_s}");
    assert_eq!(r.robots[0].waiting_s, 0.0);
    assert_eq!(r.robots[0].alone_time_s, r.robots[0].scenario_time_s);
    assert!(r.closest.is_none());
    assert_eq!(r.tick_cpu.ticks, (r.sim_s * 20.0).round() as usize + 1);
}

#[test]
fn waiting_reasons_group_by_their_words_and_robots_not_their_numbers() {
    assert_eq!(
        reason_pattern("waiting for r2 to pass (2.80, -1.40), due in 0.3 s"),
        "waiting for r2 to pass (#, #), due in # s"
    );
    assert_eq!(reason_pattern("waiting for r12"), "waiting for r12");
    assert_eq!(
        reason_pattern("waiting for robot_7 at 10 m"),
        "waiting for robot_7 at # m"
    );
}

/// Whatever the traffic, each scenario is possible one robot at a time: every robot alone in
/// the building reaches its goal (a failure of the tests below is then the traffic's).
#[test]
fn every_robot_of_the_traffic_scenarios_reaches_its_goal_alone() {
    for name in [
        "traffic-swap.toml",
        "traffic-corridor.toml",
        "traffic-crossing.toml",
        "traffic-fleet8.toml",
    ] {
        let r = run(&scenario(name), &options(120.0)).unwrap();
        for robot in &r.robots {
            let alone = robot.alone_time_s;
            assert!(
                alone.is_some(),
                "{name}: {} alone did not reach its goal",
                robot.id
            );
            println!("{name}: {} alone {:.1} s", robot.id, alone.unwrap_or(0.0));
        }
    }
}

#[test]
fn six_robots_swap_rooms_through_a_one_lane_corridor() {
    let r = run_scenario("traffic-swap.toml", &options(240.0));
    assert_clean_finish(&r);
}

#[test]
fn two_robots_meeting_head_on_in_the_corridor_pass_each_other() {
    let r = run_scenario("traffic-corridor.toml", &options(150.0));
    assert_clean_finish(&r);
}

#[test]
fn four_robots_cross_the_room_at_once() {
    let r = run_scenario("traffic-crossing.toml", &options(90.0));
    assert_clean_finish(&r);
}

/// Longest a busy fleet of eight may go without any robot reaching its goal, seconds: the
/// longest mission across the building takes under a minute, and with eight robots on the
/// move one of them arrives every few seconds, unless they have locked each other up.
const MAX_SECONDS_WITHOUT_A_REACH: f64 = 30.0;

#[test]
fn eight_robots_on_random_missions_keep_reaching_them_for_a_minute() {
    let r = run_scenario(
        "traffic-fleet8.toml",
        &TrafficOptions {
            follow_ups: Some(FollowUps::seeded(8)),
            ..options(60.0)
        },
    );
    let c = r.counts();
    assert!(
        c.reached >= 8,
        "only {} missions reached in 60 s",
        c.reached
    );
    let (from, to) = r.longest_without_reach_s;
    assert!(
        to - from <= MAX_SECONDS_WITHOUT_A_REACH,
        "no mission reached from {from:.1} s to {to:.1} s"
    );
    assert_eq!(c.aborted, 0, "aborted missions");
    // The follow-ups keep off the walls and off the goals the others had when they were sent.
    let sc = scenario("traffic-fleet8.toml");
    let mut goals: BTreeMap<&str, [f64; 2]> = BTreeMap::new();
    for m in &r.missions {
        if !m.from_scenario {
            let g = Point2::from(m.goal);
            assert!(clearance_m(&sc.map, &g) >= 0.6, "{} to {:?}", m.id, m.goal);
            for (other, og) in goals.iter().filter(|(o, _)| **o != m.robot) {
                let d = (g - Point2::from(*og)).norm();
                assert!(d >= 1.0, "{} {d:.2} m from {other}'s goal", m.id);
            }
        }
        goals.insert(&m.robot, m.goal);
    }
    assert!(
        r.closest_m() >= 2.0 * ROBOT_RADIUS_M,
        "robots {:?} came {:.3} m apart",
        r.closest.as_ref().map(|c| &c.pair),
        r.closest_m()
    );
}
