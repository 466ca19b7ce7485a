//! Multi-robot traffic at full length, and the fleet's CPU per tick of mission control.
//!
//! First the four traffic scenarios of `deploy/scenarios/` run once each through the traffic
//! harness (`lps_tests::traffic`: true poses, no transport) at their own physics rate and
//! length (`sim.duration_s`): the swap, the head-on meeting, the crossing, and eight robots on
//! random follow-up missions for 600 s; each report is printed (closest approach, missions,
//! waiting, makespan against each robot alone, CPU per tick). The eight robots run again with
//! the follow-ups of six other seeds (one line each). Then criterion measures one
//! `MissionControl::tick` of the eight-robot scenario right after its eight missions were sent,
//! and the planner alone planning the eight robots (and the swap's six) together: what each
//! re-plan costs.
//!
//! `cargo bench --workspace --bench traffic` (about a minute on 2 cores once built).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, SamplingMode, criterion_group, criterion_main};
use fleet::missions::{
    DEFAULT_ROBOT_RADIUS_M, GRID_RESOLUTION_M, MissionControl, MissionOptions, TRAFFIC_MARGIN_M,
};
use fleet::plan::GridMap;
use fleet::plan::mapf::{Agent, MapfConfig, Planner};
use lps_tests::scenario;
use lps_tests::traffic::{FollowUps, TrafficOptions, run};
use nalgebra::Point2;
use nalgebra::Vector3;
use schemas::scenario::Scenario;

/// Seed of the eight robots' follow-up goals (the tests' short run uses the same).
const FOLLOW_UP_SEED: u64 = 8;

fn full_runs() {
    for (name, follow_ups) in [
        ("traffic-swap.toml", None),
        ("traffic-corridor.toml", None),
        ("traffic-crossing.toml", None),
        (
            "traffic-fleet8.toml",
            Some(FollowUps::seeded(FOLLOW_UP_SEED)),
        ),
    ] {
        let sc = scenario(name);
        let options = TrafficOptions {
            run_s: sc.sim.duration_s.unwrap_or(600.0),
            physics_rate_hz: None,
            follow_ups,
            single_robot_times: true,
            truth_every_s: None,
        };
        let started = Instant::now();
        let report = run(&sc, &options).unwrap();
        println!("{report}");
        println!(
            "  (with the single-robot runs: {:.1} s on the host)\n",
            started.elapsed().as_secs_f64()
        );
    }
}

/// A mission control of `sc` with every robot at its start and each scenario mission just
/// sent, and those poses.
fn missions_sent(sc: &Scenario) -> (MissionControl, BTreeMap<String, Vector3<f64>>) {
    let mut control = MissionControl::new(MissionOptions::from_scenario(sc).unwrap());
    let poses: BTreeMap<String, Vector3<f64>> = sc
        .robots
        .iter()
        .map(|r| {
            (
                r.id.clone(),
                Vector3::new(r.start.x_m, r.start.y_m, r.start.yaw_rad),
            )
        })
        .collect();
    for (i, m) in sc.missions.iter().enumerate() {
        let wheel_base_m = sc.robot(&m.robot).unwrap().wheel_base_m;
        let mission = m.to_mission(Some(format!("{}-{}", m.robot, i + 1)));
        control.on_mission(
            &m.robot,
            wheel_base_m,
            mission,
            poses.get(&m.robot).copied(),
        );
    }
    (control, poses)
}

/// The eight robots again with follow-up goals of other seeds: inputs nothing was tuned on.
fn other_seeds() {
    let sc = scenario("traffic-fleet8.toml");
    for seed in 1..=6 {
        let options = TrafficOptions {
            run_s: sc.sim.duration_s.unwrap_or(600.0),
            physics_rate_hz: None,
            follow_ups: Some(FollowUps::seeded(seed)),
            single_robot_times: false,
            truth_every_s: None,
        };
        let r = run(&sc, &options).unwrap();
        let c = r.counts();
        println!(
            "traffic-fleet8 seed {seed}: {} missions reached, closest {:.3} m, {:.2} s closer \
             than two radii, longest without a reach {:.1} s, tick CPU max {:.2} ms",
            c.reached,
            r.closest.as_ref().map_or(f64::NAN, |a| a.distance_m),
            r.contact_s,
            r.longest_without_reach_s.1 - r.longest_without_reach_s.0,
            r.tick_cpu.max_us * 1e-3,
        );
    }
}

fn bench(c: &mut Criterion) {
    full_runs();
    other_seeds();
    let sc = scenario("traffic-fleet8.toml");
    let setups_ms: Vec<f64> = (0..5)
        .map(|_| {
            let t0 = Instant::now();
            black_box(missions_sent(&sc));
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    println!(
        "fleet8: a fresh mission control and its 8 missions sent (map grid and paths): \
         mean {:.1} ms, max {:.1} ms of 5",
        setups_ms.iter().sum::<f64>() / setups_ms.len() as f64,
        setups_ms.iter().cloned().fold(0.0, f64::max)
    );
    let mut group = c.benchmark_group("traffic");
    // Flat: ten samples of equal size, as few as ten iterations when a tick is long.
    group
        .sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    group.bench_function("fleet8 first tick after 8 missions sent", |b| {
        // Each iteration a fresh mission control with the missions just sent (untimed: criterion
        // sizes the iterations by the wall time, setup included), then its first tick (timed).
        b.iter_custom(|iters| {
            let mut timed = Duration::ZERO;
            for _ in 0..iters {
                let (mut control, poses) = missions_sent(&sc);
                let now_ns = control.control_period_ns();
                let t = Instant::now();
                black_box(control.tick(now_ns, &poses));
                timed += t.elapsed();
            }
            timed
        })
    });
    // The planner alone: every robot of a scenario planned together from its start to its
    // first goal (what each re-plan does), the lattice built once beforehand.
    for name in ["traffic-fleet8.toml", "traffic-swap.toml"] {
        let sc = scenario(name);
        let options = MissionOptions::from_scenario(&sc).unwrap();
        let grid = GridMap::new(
            options.map.clone().unwrap(),
            GRID_RESOLUTION_M,
            DEFAULT_ROBOT_RADIUS_M,
        )
        .unwrap();
        let planner = Planner::new(
            &grid,
            MapfConfig::new(DEFAULT_ROBOT_RADIUS_M, TRAFFIC_MARGIN_M),
        );
        let agents: Vec<Agent> = sc
            .missions
            .iter()
            .map(|m| {
                let r = sc.robot(&m.robot).unwrap();
                Agent {
                    id: m.robot.clone(),
                    start: Point2::new(r.start.x_m, r.start.y_m),
                    heading_rad: r.start.yaw_rad,
                    stop_m: 0.02,
                    held_from: None,
                    targets: m
                        .waypoints
                        .iter()
                        .map(|w| Point2::new(w[0], w[1]))
                        .collect(),
                    cruise_mps: m.speed_mps.unwrap_or(r.max_speed_mps),
                }
            })
            .collect();
        let plan = planner.plan(&grid, &agents, &[]);
        println!(
            "{name}: {} robots planned together, {} routed, {:?} (lattice of {} vertices)",
            agents.len(),
            plan.outcomes.iter().filter(|o| o.is_ok()).count(),
            plan.stats,
            planner.lattice_size()
        );
        group.bench_function(format!("plan {} robots of {name}", agents.len()), |b| {
            b.iter(|| black_box(planner.plan(&grid, &agents, &[])))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
