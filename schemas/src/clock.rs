//! Clocks every role reads its time from (u64 nanoseconds), injected rather than read behind
//! the caller's back (docs/DESIGN.md, "Clocks").
//!
//! - [`HostClock`]: the host's clock, nanoseconds since the Unix epoch (real deployments).
//! - [`SimTime`]: the simulation's clock as announced on `lps/sim/clock` (ROS's `use_sim_time`
//!   pattern). Between two announcements it runs on from the last one at the announced time
//!   scale, and it never runs backwards.
//! - [`SimClockSource`]: what the simulator itself runs: sim time = start + wall elapsed × scale.
//!
//! Both sim clocks are a [`ScaledClock`] (the pure wall → sim map) read against the host's
//! monotonic clock.

use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use crate::simclock::ScaledClock;

/// A source of the current time in nanoseconds.
pub trait Clock: Send + Sync + std::fmt::Debug {
    fn now_ns(&self) -> u64;

    /// How long to sleep on the host to let `sim_ns` of this clock's time pass.
    fn wall_duration(&self, ns: u64) -> Duration {
        Duration::from_nanos(ns)
    }
}

/// The host's clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct HostClock;

impl Clock for HostClock {
    fn now_ns(&self) -> u64 {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0)
    }
}

/// A time scale as [`ScaledClock`] takes it: not finite → 1 (real time), negative → 0 (paused).
fn sanitized(time_scale: f64) -> f64 {
    if time_scale.is_finite() {
        time_scale.max(0.0)
    } else {
        1.0
    }
}

/// The affine map of host time since `at` to sim time, starting at `sim_ns`.
fn scaled_clock(sim_ns: u64, time_scale: f64) -> ScaledClock {
    let scale = sanitized(time_scale);
    ScaledClock::new(0, sim_ns, scale).unwrap_or_else(|_| ScaledClock::paused(sim_ns))
}

fn elapsed_ns(since: Instant) -> u64 {
    u64::try_from(since.elapsed().as_nanos()).unwrap_or(u64::MAX)
}

/// The simulator's own clock: starts at `start_ns` and runs `time_scale` times faster than the
/// host (0 = paused): a [`ScaledClock`] over the host time elapsed since its creation.
#[derive(Debug)]
pub struct SimClockSource {
    clock: ScaledClock,
    origin: Instant,
}

impl SimClockSource {
    pub fn new(start_ns: u64, time_scale: f64) -> Self {
        SimClockSource {
            clock: scaled_clock(start_ns, time_scale),
            origin: Instant::now(),
        }
    }

    pub fn time_scale(&self) -> f64 {
        self.clock.time_scale()
    }
}

impl Clock for SimClockSource {
    fn now_ns(&self) -> u64 {
        self.clock.sim_at(elapsed_ns(self.origin))
    }

    fn wall_duration(&self, ns: u64) -> Duration {
        scaled(ns, self.clock.time_scale())
    }
}

#[derive(Debug, Clone, Copy)]
struct Anchor {
    /// Sim time from the host time elapsed since `at`.
    clock: ScaledClock,
    at: Instant,
    last_read_ns: u64,
}

/// Sim time as followed by a role from the announcements on `lps/sim/clock`.
#[derive(Debug, Default)]
pub struct SimTime {
    anchor: Mutex<Option<Anchor>>,
}

impl SimTime {
    pub fn new() -> Self {
        Self::default()
    }

    /// Take an announcement (`SimClock { stamp_ns, time_scale }`) received now.
    pub fn announce(&self, stamp_ns: u64, time_scale: f64) {
        if let Ok(mut a) = self.anchor.lock() {
            let from = stamp_ns.max(a.map(|a| a.last_read_ns).unwrap_or(0));
            *a = Some(Anchor {
                clock: scaled_clock(from, time_scale),
                at: Instant::now(),
                last_read_ns: from,
            });
        }
    }

    /// Whether any announcement has arrived yet.
    pub fn started(&self) -> bool {
        self.anchor.lock().map(|a| a.is_some()).unwrap_or(false)
    }
}

impl Clock for SimTime {
    fn now_ns(&self) -> u64 {
        let Ok(mut guard) = self.anchor.lock() else {
            return 0;
        };
        match guard.as_mut() {
            None => 0,
            Some(a) => {
                let now = a.clock.sim_at(elapsed_ns(a.at)).max(a.last_read_ns);
                a.last_read_ns = now;
                now
            }
        }
    }

    fn wall_duration(&self, ns: u64) -> Duration {
        let scale = self
            .anchor
            .lock()
            .ok()
            .and_then(|a| a.map(|a| a.clock.time_scale()))
            .unwrap_or(1.0);
        scaled(ns, scale)
    }
}

fn scaled(ns: u64, time_scale: f64) -> Duration {
    if time_scale <= 0.0 {
        // Paused: poll again soon rather than sleeping forever.
        return Duration::from_millis(10);
    }
    Duration::from_nanos((ns as f64 / time_scale) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_time_follows_announcements_and_never_runs_backwards() {
        let t = SimTime::new();
        assert!(!t.started());
        assert_eq!(t.now_ns(), 0);
        t.announce(5_000_000_000, 0.0);
        assert_eq!(t.now_ns(), 5_000_000_000);
        t.announce(4_000_000_000, 0.0);
        assert_eq!(
            t.now_ns(),
            5_000_000_000,
            "an older announcement does not rewind"
        );
    }

    #[test]
    fn source_runs_at_its_time_scale() {
        let c = SimClockSource::new(1_000, 10.0);
        std::thread::sleep(Duration::from_millis(20));
        let ran = c.now_ns() - 1_000;
        assert!(ran >= 200_000_000, "ran {ran} ns in 20 ms at ×10");
        assert_eq!(c.wall_duration(1_000_000_000), Duration::from_millis(100));
    }
}
