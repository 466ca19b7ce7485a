//! What the estimator answers: its part of the state replies of one robot and of the fleet
//! (docs/DESIGN.md), read from the tracks, cameras and counters it keeps. The missions' part
//! (progress, path, answer) and the clocks are the read model's (`fleet::read_model`): here a
//! robot's mission is idle.

use std::collections::BTreeMap;

use schemas::messages::{
    CameraStatus, FleetState, LocalizationMode, MessageCounters, MissionProgress, RobotState,
};

use super::{CAMERA_ONLINE_TIMEOUT_NS, Estimator, Now};

impl Estimator {
    /// The state reply of one robot.
    pub fn robot_state(&self, robot: &str, now_ns: u64) -> Option<RobotState> {
        let t = self.robots.get(robot)?;
        let mode = t.ekf.mode(now_ns);
        let estimate = t.ekf.estimate().map(|e| e.to_wire());
        let (cameras, views) = if mode == LocalizationMode::Vision {
            (t.fixed_by(), t.views_of_fix.clone())
        } else {
            (vec![], vec![])
        };
        Some(RobotState {
            robot: robot.to_string(),
            estimate,
            mode,
            cameras,
            views,
            last_vision_stamp_ns: t.ekf.last_vision_ns(),
            last_update_age_ns: t.last_update_ns.map(|u| now_ns.saturating_sub(u)),
            mission: MissionProgress::idle(),
            latency: t.latency.stats(),
            counters: t.counters.clone(),
            path: Vec::new(),
            answer: None,
        })
    }

    /// The state reply of the whole fleet; `extra_counters` (the transport's malformed payloads,
    /// the service's refusals, per stream) are added to the estimator's own.
    pub fn fleet_state(
        &self,
        now: Now,
        extra_counters: &BTreeMap<String, MessageCounters>,
    ) -> FleetState {
        let now_ns = now.clock_ns;
        let robots = self
            .robots
            .keys()
            .filter_map(|r| self.robot_state(r, now_ns))
            .collect();
        let cameras = self
            .cameras
            .iter()
            .map(|(name, c)| {
                let online = c
                    .last_arrival_ns
                    .is_some_and(|t| now.wall_ns.saturating_sub(t) <= CAMERA_ONLINE_TIMEOUT_NS);
                let rate_hz = match (c.first_arrival_ns, c.last_arrival_ns) {
                    (Some(a), Some(b)) if b > a && c.frames > 1 => {
                        (c.frames - 1) as f64 / ((b - a) as f64 * 1e-9)
                    }
                    _ => 0.0,
                };
                let (centre_m, centre_std_m, rotation_std_deg) = c.watch.figures(&c.camera);
                CameraStatus {
                    camera: name.clone(),
                    online,
                    last_stamp_ns: c.last_stamp_ns,
                    rate_hz,
                    robots: if online { c.robots.clone() } else { vec![] },
                    placement: c.watch.placement,
                    centre_m,
                    centre_std_m,
                    rotation_std_deg,
                    residual_px: c.watch.residual_px(),
                }
            })
            .collect();
        let mut counters = self.counters.clone();
        add_counters(&mut counters, extra_counters);
        FleetState {
            stamp_ns: now_ns,
            robots,
            cameras,
            rates_hz: BTreeMap::new(),
            counters,
            latency: self.latency.stats(),
            clocks: Vec::new(),
            latency_histogram: self.latency.histogram(),
        }
    }
}

/// Add the counts of `more` to `into`, stream by stream.
pub fn add_counters(
    into: &mut BTreeMap<String, MessageCounters>,
    more: &BTreeMap<String, MessageCounters>,
) {
    for (stream, c) in more {
        let sum = into.entry(stream.clone()).or_default();
        sum.received += c.received;
        sum.malformed += c.malformed;
        sum.dropped += c.dropped;
    }
}
