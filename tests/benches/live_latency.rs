//! Capture-to-estimate latency of the live system on loopback (issue 6): the demo building with
//! 4 cameras at 30 Hz and 3 robots, every role with its own Zenoh session, in real time; the
//! fleet's own latency window (publish time − capture stamp) read from `lps/fleet/state`.
//! Rendering the frames is part of the load on the machine, not of the latency (a capture is
//! stamped when the trigger fires, before rendering; the latency counts from the stamp, so the
//! render time is included: it is what a camera's readout would take).
//!
//! `cargo bench -p lps-tests --bench live_latency` (about 30 s; `LPS_LATENCY_SECONDS` changes
//! the measuring time).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use lps_tests::{client, free_endpoint, scenario};
use schemas::codec::decode_json;
use schemas::keys;
use schemas::messages::FleetState;

async fn fleet_state(session: &zenoh::Session) -> Option<FleetState> {
    let replies = session
        .get(keys::FLEET_STATE)
        .timeout(Duration::from_secs(2))
        .await
        .ok()?;
    let reply = replies.recv_async().await.ok()?;
    decode_json::<FleetState>(&reply.result().ok()?.payload().to_bytes()).ok()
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
        sc.sim.frame_rate_hz = 30.0;
        sc.robots.truncate(3);
        let ep = free_endpoint();
        let world = deploy::world::World::start(&sc, &ep).await.unwrap();
        let session = client(&ep).await;
        // Warm up, then take the fleet's window of the last samples.
        tokio::time::sleep(Duration::from_secs(3)).await;
        let t0 = Instant::now();
        let mut last = None;
        while t0.elapsed() < Duration::from_secs(seconds) {
            tokio::time::sleep(Duration::from_secs(1)).await;
            if let Some(s) = fleet_state(&session).await {
                last = Some(s);
            }
        }
        let state = last.expect("the fleet answered");
        world.stop().await.unwrap();
        let l = state.latency.expect("latency samples");
        let online = state.cameras.iter().filter(|c| c.online).count();
        let tracked = state
            .robots
            .iter()
            .filter(|r| r.mode == schemas::messages::LocalizationMode::Vision)
            .count();
        println!(
            "live latency, {} cameras at {} Hz ({} online), {} robots ({} tracked by vision), {} s: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over the last {} samples ({} in all)",
            sc.cameras.len(),
            sc.sim.frame_rate_hz,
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
    });
}
