//! The fleet's planner alone (`fleet::plan::mapf`): routes for robots that must swap places
//! through a one-lane passage, meet head-on, cross, or find their goal taken, executed through
//! the plan's dependencies by robots that drive their routes at uneven speeds and stop at
//! random (late and early against the plan), never closer than the clearance on the lattice.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use fleet::plan::mapf::{Agent, FleetPlan, Held, MapfConfig, Parked, Planner, Route};
use fleet::plan::{GridMap, Map, Region, RegionKind};
use nalgebra::Point2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const R: f64 = 0.25;

fn rooms_and_lane() -> GridMap {
    GridMap::new(common::maps::rooms_and_passage(), 0.025, R).unwrap()
}

fn agent(id: &str, start: [f64; 2], heading: f64, goal: [f64; 2]) -> Agent {
    Agent {
        id: id.to_string(),
        start: Point2::new(start[0], start[1]),
        heading_rad: heading,
        stop_m: 0.0,
        held_from: None,
        targets: vec![Point2::new(goal[0], goal[1])],
        cruise_mps: 0.5,
    }
}

/// Drives every route through the schedule: each robot moves along its polyline at its own
/// speed (0.3–1.7 × nominal, with random stops), leaves a vertex only when the schedule allows.
/// Returns the closest approach and the time every robot took to its goal.
fn execute(plan: &FleetPlan, seed: u64) -> (f64, Vec<f64>) {
    let routes: Vec<&Route> = plan.outcomes.iter().map(|o| o.as_ref().unwrap()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = routes.len();
    let speed: Vec<f64> = (0..n).map(|_| 0.35 * rng.random_range(0.3..1.7)).collect();
    // Position: on segment from vertex k to k+1 at fraction f.
    let mut at: Vec<(usize, f64)> = vec![(0, 0.0); n];
    let mut left: Vec<i32> = vec![-1; n];
    let mut done = vec![None; n];
    let dt = 0.05;
    let mut closest = f64::INFINITY;
    for step in 0..40_000 {
        let t = step as f64 * dt;
        for i in 0..n {
            let r = routes[i];
            let (k, f) = at[i];
            if k + 1 >= r.points.len() {
                done[i].get_or_insert(t);
                continue;
            }
            if rng.random_bool(0.02) {
                continue; // a stop
            }
            if f == 0.0 {
                // About to leave vertex k.
                if let Some((hold, _)) = plan.schedule.hold_at(i, k, &left)
                    && hold == k
                {
                    continue;
                }
                left[i] = k as i32;
            }
            let len = (r.points[k + 1] - r.points[k]).norm().max(1e-9);
            let f = f + speed[i] * dt / len;
            at[i] = if f >= 1.0 { (k + 1, 0.0) } else { (k, f) };
        }
        let pos: Vec<Point2<f64>> = (0..n)
            .map(|i| {
                let (k, f) = at[i];
                let p = &routes[i].points;
                if k + 1 >= p.len() {
                    p[k]
                } else {
                    p[k] + (p[k + 1] - p[k]) * f
                }
            })
            .collect();
        for i in 0..n {
            for j in i + 1..n {
                closest = closest.min((pos[i] - pos[j]).norm());
            }
        }
        if done.iter().all(|d| d.is_some()) {
            break;
        }
    }
    (
        closest,
        done.into_iter()
            .map(|d| d.expect("a robot never reached its goal"))
            .collect(),
    )
}

fn config() -> MapfConfig {
    let mut c = MapfConfig::new(R, 0.09);
    c.max_orders = 20;
    c.max_expansions = 400_000;
    c
}

#[test]
fn six_robots_swap_rooms_through_a_one_lane_passage() {
    let grid = rooms_and_lane();
    let planner = Planner::new(&grid, config());
    let west = [[0.8, 0.8], [0.8, 2.2], [1.6, 1.5]];
    let east = [[9.2, 0.8], [9.2, 2.2], [8.4, 1.5]];
    let mut agents = Vec::new();
    for (k, (w, e)) in west.iter().zip(&east).enumerate() {
        agents.push(agent(&format!("w{k}"), *w, 0.0, [e[0] - 0.3, e[1]]));
        agents.push(agent(
            &format!("e{k}"),
            *e,
            std::f64::consts::PI,
            [w[0] + 0.3, w[1]],
        ));
    }
    let plan = planner.plan(&grid, &agents, &[]);
    for (a, o) in agents.iter().zip(&plan.outcomes) {
        assert!(o.is_ok(), "{}: {:?}", a.id, o);
    }
    println!("{:?}", plan.stats);
    println!("{:?}", plan.outcomes);
    for seed in 0..5 {
        let (closest, took) = execute(&plan, seed);
        println!("seed {seed}: closest {closest:.3} m, took {took:.1?} s");
        assert!(closest >= config().clearance_m - 1e-6, "closest {closest}");
    }
}

#[test]
fn a_goal_where_a_robot_stands_is_held_with_its_name() {
    let grid = rooms_and_lane();
    let planner = Planner::new(&grid, config());
    let agents = vec![agent("r1", [1.0, 1.0], 0.0, [2.0, 2.0])];
    let parked = vec![Parked {
        id: "r3".into(),
        at: Point2::new(2.1, 2.1),
    }];
    let plan = planner.plan(&grid, &agents, &parked);
    assert_eq!(plan.outcomes[0], Err(Held::GoalTaken { by: "r3".into() }));
    assert_eq!(
        plan.outcomes[0].as_ref().unwrap_err().to_string(),
        "waiting for r3 to leave the goal"
    );
}

#[test]
fn a_robot_parked_in_the_passage_leaves_the_other_waiting_in_its_room_with_its_name() {
    let grid = rooms_and_lane();
    let planner = Planner::new(&grid, config());
    let agents = vec![agent("r1", [1.0, 1.5], 0.0, [9.0, 1.5])];
    let parked = vec![Parked {
        id: "r9".into(),
        at: Point2::new(5.0, 1.5),
    }];
    let plan = planner.plan(&grid, &agents, &parked);
    // No route to the goal; it may stay where it is (a room), with the reason.
    let route = plan.outcomes[0].as_ref().unwrap();
    assert_eq!(
        route.aside,
        Some(Held::NoWay {
            blockers: vec!["r9".to_string()]
        })
    );
    assert_eq!(route.points.len(), 1, "{route:?}");
    assert_eq!(
        route.aside.as_ref().unwrap().to_string(),
        "waiting for a way past r9"
    );
}

#[test]
fn four_robots_cross_a_room_and_two_meet_head_on_in_a_wide_corridor() {
    let map = Map::new(vec![
        Region::rectangle(
            RegionKind::Free,
            Point2::new(0.0, 0.0),
            Point2::new(6.0, 6.0),
        ),
        Region::rectangle(
            RegionKind::Free,
            Point2::new(6.0, 2.25),
            Point2::new(20.0, 3.75),
        ),
    ])
    .unwrap();
    let grid = GridMap::new(map, 0.025, R).unwrap();
    let planner = Planner::new(&grid, config());
    use std::f64::consts::{FRAC_PI_2, PI};
    let agents = vec![
        agent("n", [3.0, 5.0], -FRAC_PI_2, [3.0, 1.0]),
        agent("s", [3.0, 1.0], FRAC_PI_2, [3.0, 5.0]),
        agent("e", [5.0, 3.0], PI, [1.0, 3.0]),
        agent("w", [1.0, 3.0], 0.0, [5.0, 3.0]),
        agent("c1", [7.0, 3.0], 0.0, [19.0, 3.0]),
        agent("c2", [19.0, 3.2], PI, [4.5, 4.5]),
    ];
    let plan = planner.plan(&grid, &agents, &[]);
    for (a, o) in agents.iter().zip(&plan.outcomes) {
        assert!(o.is_ok(), "{}: {:?}", a.id, o);
    }
    for seed in 0..3 {
        let (closest, took) = execute(&plan, seed);
        println!("seed {seed}: closest {closest:.3} m, took {took:.1?} s");
        assert!(closest >= config().clearance_m - 1e-6, "closest {closest}");
    }
}
