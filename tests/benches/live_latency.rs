//! Capture-to-estimate latency of the live system on loopback: the demo's scene as `lps demo`
//! runs it (its four robots and missions, its four free-running cameras at 25 and 30 Hz), every
//! role with its own Zenoh session, in real time; the fleet's own latency window (publish time −
//! capture stamp) read from `lps/fleet/state`.
//! A capture is stamped at the trigger (mid-exposure), before it is rendered; the latency counts
//! from the stamp. The render is the simulated camera's readout: a frame is delivered at the end
//! of its transfer (the demo's 2 ms stamp latency), or when rendered if that is later.
//!
//! `cargo bench -p lps-tests --bench live_latency` (about 30 s; `LPS_LATENCY_SECONDS` changes
//! the measuring time). With `LPS_LATENCY_ROS2=1` the fleet speaks ROS 2 too, and the extra
//! hop is measured: each LPS prediction's arrival at a client → the same estimate's
//! `/lps/{id}/pose` sample arriving there.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lps_tests::{client, fleet_state, free_endpoint, scenario};
use schemas::keys;
use schemas::messages::{Observation, Prediction};

fn percentiles(mut v: Vec<f64>) -> (f64, f64, usize) {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return (f64::NAN, f64::NAN, 0);
    }
    let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    (rank(0.5), rank(0.99), v.len())
}

fn main() {
    let seconds: u64 = std::env::var("LPS_LATENCY_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut sc = scenario("demo.toml");
        sc.sim.time_scale = 1.0;
        let ep = free_endpoint();
        let ros2 = std::env::var("LPS_LATENCY_ROS2").is_ok_and(|v| v == "1");
        let world = world::World::start_with(
            &sc,
            &ep,
            ros2.then_some(fleet::Ros2Options::default()),
        )
        .await
        .unwrap();
        let session = client(&ep).await;
        // The ROS 2 hop: (robot, stamp) → when its LPS prediction arrived; then the ROS pose.
        let lps_arrivals: Arc<Mutex<BTreeMap<(String, u64), Instant>>> = Arc::default();
        let ros_ms: Arc<Mutex<Vec<f64>>> = Arc::default();
        if ros2 {
            let (arrivals, ros_ms) = (lps_arrivals.clone(), ros_ms.clone());
            session
                .declare_subscriber("0/lps/*/pose/**")
                .callback(move |s| {
                    let t = Instant::now();
                    let robot = s.key_expr().as_str().split('/').nth(2).unwrap_or("").to_string();
                    let Ok(m) = schemas::ros2::msg::PoseWithCovarianceStamped::decode(
                        &s.payload().to_bytes(),
                    ) else {
                        return;
                    };
                    let Some(stamp) = m.header.stamp.to_ns() else {
                        return;
                    };
                    if let Some(t0) = arrivals.lock().unwrap().remove(&(robot, stamp)) {
                        ros_ms.lock().unwrap().push((t - t0).as_secs_f64() * 1e3);
                    }
                })
                .background()
                .await
                .unwrap();
        }
        // Where the time goes, seen from a client: capture → the last camera's observation
        // arriving (the edges: simulated readout, i.e. rendering, then detection), and that
        // arrival → the fleet's prediction for the next capture arriving (fusion, EKF,
        // publishing).
        let clock = world.clock();
        let period_ns = sc.frame_period_ns();
        let last_obs: Arc<Mutex<BTreeMap<u64, (Instant, u64)>>> = Arc::default();
        let edge_ms: Arc<Mutex<Vec<f64>>> = Arc::default();
        let fleet_ms: Arc<Mutex<Vec<f64>>> = Arc::default();
        {
            let (last_obs, edge_ms, clock) = (last_obs.clone(), edge_ms.clone(), clock.clone());
            session
                .declare_subscriber(keys::all_observations())
                .callback(move |s| {
                    if let Ok(o) = schemas::decode::<Observation>(&s.payload().to_bytes()) {
                        let now = clock.now_ns();
                        edge_ms.lock().unwrap().push(now.saturating_sub(o.stamp_ns) as f64 * 1e-6);
                        let mut m = last_obs.lock().unwrap();
                        let e = m.entry(o.stamp_ns).or_insert((Instant::now(), 0));
                        e.0 = Instant::now();
                        e.1 += 1;
                    }
                })
                .background()
                .await
                .unwrap();
        }
        {
            let (last_obs, fleet_ms) = (last_obs.clone(), fleet_ms.clone());
            let arrivals = lps_arrivals.clone();
            let seen: Arc<Mutex<std::collections::BTreeSet<u64>>> = Arc::default();
            session
                .declare_subscriber(keys::all_predictions())
                .callback(move |s| {
                    if let Ok(p) = schemas::decode::<Prediction>(&s.payload().to_bytes()) {
                        if ros2 {
                            let mut a = arrivals.lock().unwrap();
                            a.insert((p.robot.clone(), p.estimate.stamp_ns), Instant::now());
                            // Forget estimates whose ROS sample never came (keeps it small).
                            while a.len() > 4096 {
                                a.pop_first();
                            }
                        }
                        let group = p.estimate.stamp_ns.saturating_sub(period_ns);
                        if !seen.lock().unwrap().insert(group) {
                            return;
                        }
                        // The observation the fix was made at (free cameras: one an instant).
                        if let Some((t, n)) = last_obs.lock().unwrap().get(&group)
                            && *n >= 1
                        {
                            fleet_ms.lock().unwrap().push(t.elapsed().as_secs_f64() * 1e3);
                        }
                    }
                })
                .background()
                .await
                .unwrap();
        }
        // Warm up, then take the fleet's window of the last samples.
        tokio::time::sleep(Duration::from_secs(3)).await;
        edge_ms.lock().unwrap().clear();
        fleet_ms.lock().unwrap().clear();
        ros_ms.lock().unwrap().clear();
        let t0 = Instant::now();
        let mut last = None;
        while t0.elapsed() < Duration::from_secs(seconds) {
            tokio::time::sleep(Duration::from_secs(1)).await;
            if let Some(s) = fleet_state(&session).await {
                last = Some(s);
            }
        }
        let state = last.expect("the fleet answered");
        let (e50, e99, en) = percentiles(edge_ms.lock().unwrap().clone());
        let (f50, f99, fnn) = percentiles(fleet_ms.lock().unwrap().clone());
        let (r50, r99, rn) = percentiles(ros_ms.lock().unwrap().clone());
        world.stop().await.unwrap();
        let l = state.latency.expect("latency samples");
        let online = state.cameras.iter().filter(|c| c.online).count();
        let tracked = state
            .robots
            .iter()
            .filter(|r| r.mode == schemas::messages::LocalizationMode::Vision)
            .count();
        println!(
            "live latency, {} cameras at {:?} Hz ({} online), {} robots ({} tracked by vision), {} s: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over the last {} samples ({} in all)",
            sc.cameras.len(),
            sc.cameras
                .iter()
                .map(|c| sc.timing(&c.name).frame_rate_hz)
                .collect::<Vec<_>>(),
            online,
            sc.robots.len(),
            tracked,
            seconds,
            l.p50_ns as f64 * 1e-6,
            l.p99_ns as f64 * 1e-6,
            l.max_ns as f64 * 1e-6,
            fleet::stats::LATENCY_WINDOW.min(l.samples as usize),
            l.samples
        );
        println!(
            "  capture → observation at a client (edges: render + detect + publish): p50 {e50:.2} ms, p99 {e99:.2} ms ({en} observations)"
        );
        println!(
            "  last camera's observation → prediction at a client (fleet: fuse, EKF, publish): p50 {f50:.2} ms, p99 {f99:.2} ms ({fnn} captures)"
        );
        if ros2 {
            println!(
                "  LPS prediction → the same estimate's ROS 2 pose sample, at a client: p50 {r50:.3} ms, p99 {r99:.3} ms ({rn} estimates)"
            );
        }
    });
}
