//! When each simulated camera captures, and how its driver stamps: on the scenario's shared
//! trigger (the paper's master camera) or free-running at its own rate and phase, as USB, CSI
//! and IP cameras are; a fixed stamp latency and jitter; dropped frames.
//!
//! Times: sim time, ns; the file gives seconds and Hz.

use serde::Deserialize;

use super::checks::{finite_nonneg, finite_pos};
use super::raw::RawCamera;
use super::source::ScenarioText;
use super::{ScenarioError, SimSettings};
use crate::mix::{split_mix64, unit_interval};

/// Whether a camera captures on the scenario's shared trigger or runs free.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// Frame `k` at `k / sim.frame_rate_hz`, with every other shared camera.
    #[default]
    Shared,
    /// Frame `k` at `phase_s + k / frame_rate_hz`, on its own.
    Free,
}

/// One camera's capture times and stamps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraTiming {
    pub trigger: Trigger,
    /// Frames per second.
    pub frame_rate_hz: f64,
    /// Time of frame 0 (the middle of its exposure), seconds, in [0, one period).
    pub phase_s: f64,
    /// How long after the middle of the exposure the driver stamps a frame, seconds.
    pub stamp_latency_s: f64,
    /// Standard deviation of the stamp about that, seconds.
    pub stamp_jitter_s: f64,
    /// Share of frames the camera drops (never delivered), in [0, 1).
    pub drop_rate: f64,
}

impl CameraTiming {
    /// The shared trigger of `sim`, stamped exactly, nothing dropped.
    pub fn shared(sim: &SimSettings) -> Self {
        CameraTiming {
            trigger: Trigger::Shared,
            frame_rate_hz: sim.frame_rate_hz,
            phase_s: 0.0,
            stamp_latency_s: 0.0,
            stamp_jitter_s: 0.0,
            drop_rate: 0.0,
        }
    }

    pub fn period_ns(&self) -> u64 {
        ((1e9 / self.frame_rate_hz).round() as u64).max(1)
    }

    pub fn phase_ns(&self) -> u64 {
        (self.phase_s * 1e9).round() as u64
    }

    /// Capture time (the middle of the exposure) of frame `k`, ns.
    pub fn capture_ns(&self, k: u64) -> u64 {
        self.phase_ns()
            .saturating_add(k.saturating_mul(self.period_ns()))
    }

    /// The last frame captured at or before `t_ns` (frame 0 before the phase).
    pub fn frame_at(&self, t_ns: u64) -> u64 {
        t_ns.saturating_sub(self.phase_ns()) / self.period_ns()
    }
}

/// The timing of the `i`-th camera of the file; `phase_seed` draws a free camera's phase when
/// the file gives none (a free camera's phase is whatever it powered up with).
pub(super) fn timing(
    src: &ScenarioText,
    i: usize,
    c: &RawCamera,
    sim: &SimSettings,
    phase_seed: u64,
) -> Result<CameraTiming, ScenarioError> {
    let f = |name: &str| format!("cameras[{i}].{name}");
    let trigger = c.trigger.unwrap_or(sim.trigger);
    let mut t = CameraTiming::shared(sim);
    t.trigger = trigger;
    match trigger {
        Trigger::Shared => {
            for (given, name) in [
                (c.frame_rate_hz.is_some(), "frame_rate_hz"),
                (c.phase_s.is_some(), "phase_s"),
            ] {
                if given {
                    return Err(src.invalid(
                        &f(name),
                        "is for a free-running camera (trigger = \"free\"): a camera on the shared trigger captures at sim.frame_rate_hz",
                    ));
                }
            }
        }
        Trigger::Free => {
            if let Some(rate) = c.frame_rate_hz {
                t.frame_rate_hz = finite_pos(src, &f("frame_rate_hz"), rate)?;
            }
            let period_s = 1.0 / t.frame_rate_hz;
            if sim.exposure_s > period_s {
                return Err(src.invalid(
                    &f("frame_rate_hz"),
                    format!(
                        "gives a frame period ({period_s} s) shorter than sim.exposure_s ({} s)",
                        sim.exposure_s
                    ),
                ));
            }
            t.phase_s = match c.phase_s {
                Some(p) => {
                    let p = finite_nonneg(src, &f("phase_s"), p)?;
                    if p >= period_s {
                        return Err(src.invalid(
                            &f("phase_s"),
                            format!("must be less than one frame period ({period_s} s)"),
                        ));
                    }
                    p
                }
                // A uniform draw in [0, period) from the camera's seed (SplitMix64's mixing, so
                // that neighbouring seeds draw far apart).
                None => {
                    let z = split_mix64(phase_seed.wrapping_add(0x9E37_79B9_7F4A_7C15));
                    unit_interval(z) * period_s
                }
            };
        }
    }
    if let Some(l) = c.stamp_latency_s {
        t.stamp_latency_s = finite_nonneg(src, &f("stamp_latency_s"), l)?;
        if t.stamp_latency_s >= 1.0 {
            return Err(src.invalid(&f("stamp_latency_s"), "must be under 1 s"));
        }
    }
    if let Some(j) = c.stamp_jitter_s {
        t.stamp_jitter_s = finite_nonneg(src, &f("stamp_jitter_s"), j)?;
        if t.stamp_jitter_s >= 0.01 {
            return Err(src.invalid(
                &f("stamp_jitter_s"),
                "must be under 10 ms (a standard deviation of the stamps)",
            ));
        }
    }
    if let Some(d) = c.drop_rate {
        t.drop_rate = finite_nonneg(src, &f("drop_rate"), d)?;
        if t.drop_rate >= 1.0 {
            return Err(src.invalid(&f("drop_rate"), "must be below 1 (a share of frames)"));
        }
    }
    Ok(t)
}
