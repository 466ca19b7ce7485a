//! Runs a scenario end to end and records it (`lps demo`, the paper's tests): starts the
//! embedded [`World`], waits until the fleet localizes every robot, sends each scenario mission
//! at its `start_s` (sim seconds after that), records every robot's true pose
//! (`lps/sim/truth/*`) and the fleet's estimates and modes (state queries on
//! `lps/robots/*/state`, through [`schemas::net::FleetClient`]), and stops when every mission
//! has ended or at the scenario's `duration_s`. The recording becomes the report in [`crate::report`].

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use schemas::codec::decode;
use schemas::keys;
use schemas::messages::{MissionStatus, SimTruth};
use schemas::net::{FleetClient, NetOptions};
use schemas::scenario::Scenario;

use crate::report::{EstimateSample, Recording, RobotRecording};
use crate::{SIM_START_NS, World};

/// The fleet's state is asked for this often, sim time.
const STATE_PERIOD_NS: u64 = 50_000_000;
/// Longest wait for the fleet to localize every robot before missions go out anyway, sim time.
const LOCALIZE_WAIT_NS: u64 = 10_000_000_000;
/// Run length when the scenario gives none, sim seconds.
const DEFAULT_DURATION_S: f64 = 120.0;
/// A state query waits at most this long (host time).
const QUERY_TIMEOUT: Duration = Duration::from_secs(2);
/// Progress lines on stderr this often (host time).
const PROGRESS_PERIOD: Duration = Duration::from_secs(1);

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Where the embedded system listens (outside clients may join there).
    pub listen: String,
    /// Print progress lines on stderr.
    pub progress: bool,
    /// The fleet speaks ROS 2 too.
    pub ros2: Option<fleet::transport::Ros2Options>,
    /// Serve the operator's console.
    pub web: Option<viewers::web::WebOptions>,
    /// Serve the run live to Foxglove here.
    pub foxglove: Option<std::net::SocketAddr>,
    /// Serve the fleet's Prometheus metrics here.
    pub metrics: Option<std::net::SocketAddr>,
    /// Record the run.
    pub record: Option<viewers::record::RecordTo>,
}

/// What `lps demo` says of a run of `scenario` and writes to `out`: per robot the paper's
/// Table 1 and its error in odometry-only mode, the closest approach of two robots, then
/// `report.json` and `trajectories.png` (with the host time since `wall`). True when every
/// robot reached its mission (or had none).
pub fn say_and_write(
    scenario: &Scenario,
    rec: &Recording,
    out: &std::path::Path,
    wall: Instant,
) -> Result<bool> {
    let report = rec.report(scenario);
    print!("{}", report.tables());
    for (id, r) in &rec.robots {
        if let Some(e) = r.odometry_only_max_error_m() {
            println!(
                "{id}: largest localization error in odometry-only mode {:.1} mm",
                e * 1000.0
            );
        }
    }
    if let Some((a, b, d)) = rec.closest_approach() {
        println!("\nclosest approach of two robots: {a} and {b}, {d:.3} m between centres");
    }
    let json = report.write_json(out)?;
    let png = crate::picture::write_trajectories(scenario, rec, out)?;
    println!(
        "\nwrote {} and {} ({:.1} s wall)",
        json.display(),
        png.display(),
        wall.elapsed().as_secs_f64()
    );
    Ok(report
        .robots
        .iter()
        .all(|r| r.mission == "reached" || r.mission == "none"))
}

fn ended(s: MissionStatus) -> bool {
    matches!(
        s,
        MissionStatus::Reached | MissionStatus::Aborted | MissionStatus::Refused
    )
}

/// Run `scenario` (at its own time scale) and return what was recorded.
pub async fn run(scenario: &Scenario, opts: &RunOptions) -> Result<Recording> {
    let (world, recorder) =
        crate::start_world(scenario, &opts.listen, opts.ros2, opts.record.as_ref()).await?;
    let viewers = crate::start_viewers(
        opts.web.as_ref(),
        (opts.foxglove, opts.metrics),
        &world,
        scenario,
        "lps demo",
    )
    .await;
    let viewers = match viewers {
        Ok(v) => v,
        Err(e) => {
            let _ = world.stop().await;
            return Err(e);
        }
    };
    let result = record(scenario, &world, opts).await;
    viewers.stop().await;
    let stopped = world.stop().await;
    if let Some(r) = recorder {
        r.finish_and_say("lps demo").await?;
    }
    let rec = result?;
    stopped?;
    Ok(rec)
}

async fn record(scenario: &Scenario, world: &World, opts: &RunOptions) -> Result<Recording> {
    let clock = world.clock();
    let session = NetOptions::peer_of(world.listen()).open().await?;
    let fleet = FleetClient::new(session.clone()).with_timeout(QUERY_TIMEOUT);
    let robots: Arc<Mutex<BTreeMap<String, RobotRecording>>> = Arc::new(Mutex::new(
        scenario
            .robots
            .iter()
            .map(|r| (r.id.clone(), RobotRecording::default()))
            .collect(),
    ));
    let _truth = {
        let robots = robots.clone();
        session
            .declare_subscriber(keys::all_sim_truth())
            .callback(move |s| {
                let Ok(t) = decode::<SimTruth>(&s.payload().to_bytes()) else {
                    return;
                };
                if let Ok(mut m) = robots.lock()
                    && let Some(r) = m.get_mut(&t.robot)
                {
                    r.push_truth(t.stamp_ns, [t.pose.x_m, t.pose.y_m, t.pose.yaw_rad]);
                }
            })
            .await
            .map_err(|e| anyhow!("subscribe {}: {e}", keys::all_sim_truth()))?
    };

    let duration_s = scenario.sim.duration_s.unwrap_or(DEFAULT_DURATION_S);
    let end_ns = SIM_START_NS + (duration_s.max(0.0) * 1e9) as u64;
    let mut missions: Vec<(usize, bool)> =
        (0..scenario.missions.len()).map(|i| (i, false)).collect();
    let mut t0: Option<u64> = None;
    let mut status: BTreeMap<String, MissionStatus> = BTreeMap::new();
    let mut last_progress = Instant::now();
    let wall_start = Instant::now();
    let period = clock.wall_duration(STATE_PERIOD_NS);
    loop {
        tokio::time::sleep(period).await;
        let now_ns = clock.now_ns();
        // A state query nobody answered is a tick without news.
        let replies = fleet.robot_states().await.unwrap_or_default();
        let mut lines = Vec::new();
        if let Ok(mut m) = robots.lock() {
            for st in &replies {
                let Some(r) = m.get_mut(&st.robot) else {
                    continue;
                };
                if let Some(e) = &st.estimate {
                    r.push_estimate(EstimateSample {
                        stamp_ns: e.stamp_ns,
                        pose: [e.pose.x_m, e.pose.y_m, e.pose.yaw_rad],
                        mode: st.mode,
                        cameras: st.cameras.len(),
                    });
                }
                if r.mission_sent_ns.is_some() {
                    r.mission = Some(st.mission.status);
                    if ended(st.mission.status) && r.mission_ended_ns.is_none() {
                        r.mission_ended_ns = Some(now_ns);
                    }
                }
                status.insert(st.robot.clone(), st.mission.status);
                lines.push(format!(
                    "{} {}{}",
                    st.robot,
                    MissionStatus::as_str(st.mission.status),
                    st.mission
                        .remaining_m
                        .filter(|_| !ended(st.mission.status))
                        .map(|x| format!(" {x:.1} m"))
                        .unwrap_or_default()
                ));
            }
        }
        // Missions start once every robot is localized (or after a bounded wait).
        if t0.is_none() {
            let localized = scenario.robots.iter().all(|r| {
                replies
                    .iter()
                    .any(|s| s.robot == r.id && s.estimate.is_some())
            });
            if localized || now_ns >= SIM_START_NS + LOCALIZE_WAIT_NS {
                t0 = Some(now_ns);
            }
        }
        if let Some(t0) = t0 {
            for (i, sent) in missions.iter_mut().filter(|(_, s)| !*s) {
                let spec = &scenario.missions[*i];
                if now_ns < t0 + (spec.start_s.max(0.0) * 1e9) as u64 {
                    continue;
                }
                let mission = spec.to_mission(Some(format!("{}-{}", spec.robot, *i + 1)));
                fleet.put_mission(&spec.robot, &mission).await?;
                if let Ok(mut m) = robots.lock()
                    && let Some(r) = m.get_mut(&spec.robot)
                {
                    r.waypoints = spec.waypoints.clone();
                    r.mission_sent_ns = Some(now_ns);
                    r.mission = None;
                    r.mission_ended_ns = None;
                }
                *sent = true;
            }
        }
        if opts.progress && last_progress.elapsed() >= PROGRESS_PERIOD {
            last_progress = Instant::now();
            eprintln!(
                "[{:5.1} s sim, {:5.1} s wall] {}",
                (now_ns.saturating_sub(SIM_START_NS)) as f64 * 1e-9,
                wall_start.elapsed().as_secs_f64(),
                lines.join(" | ")
            );
        }
        let all_sent = missions.iter().all(|(_, s)| *s);
        let all_ended = robots.lock().is_ok_and(|m| {
            scenario.missions.iter().all(|spec| {
                m.get(&spec.robot)
                    .and_then(|r| r.mission)
                    .is_some_and(ended)
            })
        });
        if (all_sent && all_ended) || now_ns >= end_ns {
            break;
        }
    }
    drop(_truth);
    let _ = session.close().await;
    let robots = robots
        .lock()
        .map_err(|_| anyhow!("the recording's lock was poisoned"))?
        .clone();
    Ok(Recording {
        robots,
        start_ns: SIM_START_NS,
        end_ns: clock.now_ns(),
    })
}
