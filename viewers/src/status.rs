//! The fleet's state in words, for a terminal: `lps status`'s table ([`table`]) and the lines
//! `lps goto` prints while it follows a mission ([`progress_line`]).

use schemas::messages::{
    CameraPlacement, CameraSource, CameraStatus, FleetState, LocalizationMode, MissionProgress,
    MissionStatus, RobotState, RoleClock,
};

/// A robot's mission in words (`r1: mission m1 waiting, 1.20 m left, ETA 4.5 s — waiting for
/// r2`); `None` when it never had one.
pub fn mission_line(robot: &str, m: &MissionProgress) -> Option<String> {
    if m.status == MissionStatus::Idle {
        return None;
    }
    let status = m.status.as_str();
    let mut line = format!("{robot}: mission");
    if let Some(id) = &m.id {
        line += &format!(" {id}");
    }
    line += &format!(" {status}");
    if let Some(g) = m.goal {
        line += &format!(" to ({:.2}, {:.2})", g[0], g[1]);
    }
    if let Some(r) = m.remaining_m {
        line += &format!(", {r:.2} m left");
    }
    if let Some(t) = m.eta_s {
        line += &format!(", ETA {t:.1} s");
    }
    if let Some(why) = &m.reason {
        line += &format!(" — {why}");
    }
    Some(line + "\n")
}

/// A role's clock in words (`clock of edge C1: +40.012 ms ± 0.085 ms, drift +0.3 ppm, last
/// exchange 0.4 s ago (round trip 0.21 ms, 23 exchanges)`).
pub fn clock_line(c: &RoleClock, now_ns: u64) -> String {
    let who = format!("clock of {} {}", c.role, c.id);
    let Some(r) = &c.report else {
        return format!("{who}: not set yet\n");
    };
    let ago = now_ns.saturating_sub(r.last_exchange_ns) as f64 * 1e-9;
    format!(
        "{who}: {:+.3} ms ± {:.3} ms, drift {:+.1} ppm, last exchange {ago:.1} s ago (round trip {:.2} ms, {} exchanges)\n",
        r.offset_ns as f64 * 1e-6,
        r.uncertainty_ns as f64 * 1e-6,
        r.drift_ppm,
        r.round_trip_ns as f64 * 1e-6,
        r.exchanges
    )
}

/// The fleet state as a human table.
pub fn table(state: &FleetState) -> String {
    let mut s = format!(
        "{:<10} {:<14} {:>9} {:>9} {:>8} {:>9} {:>10}  {}\n",
        "robot", "mode", "x [m]", "y [m]", "yaw [°]", "σxy [mm]", "age [ms]", "cameras"
    );
    for r in &state.robots {
        let mode = match r.mode {
            LocalizationMode::Uninitialized => "uninitialized",
            LocalizationMode::Vision => "vision",
            LocalizationMode::OdometryOnly => "odometry only",
        };
        let (x, y, yaw, sigma) = match &r.estimate {
            Some(e) => (
                format!("{:.4}", e.pose.x_m),
                format!("{:.4}", e.pose.y_m),
                format!("{:.2}", e.pose.yaw_rad.to_degrees()),
                format!(
                    "{:.2}",
                    (e.cov.xx.max(0.0) + e.cov.yy.max(0.0)).sqrt() * 1000.0
                ),
            ),
            None => ("-".into(), "-".into(), "-".into(), "-".into()),
        };
        let age = r
            .last_update_age_ns
            .map(|a| format!("{:.0}", a as f64 * 1e-6))
            .unwrap_or_else(|| "-".into());
        s += &format!(
            "{:<10} {:<14} {:>9} {:>9} {:>8} {:>9} {:>10}  {}\n",
            r.robot,
            mode,
            x,
            y,
            yaw,
            sigma,
            age,
            r.cameras.join(",")
        );
    }
    for r in &state.robots {
        if let Some(line) = mission_line(&r.robot, &r.mission) {
            s += &line;
        }
    }
    let online: Vec<&str> = state
        .cameras
        .iter()
        .filter(|c| c.online)
        .map(|c| c.camera.as_str())
        .collect();
    s += &format!(
        "cameras online: {}/{} ({})\n",
        online.len(),
        state.cameras.len(),
        online.join(", ")
    );
    for c in &state.cameras {
        if let Some(line) = placement_line(c) {
            s += &line;
        }
    }
    if let Some(l) = &state.latency {
        s += &format!(
            "latency capture→estimate: p50 {:.2} ms, p99 {:.2} ms ({} samples)\n",
            l.p50_ns as f64 * 1e-6,
            l.p99_ns as f64 * 1e-6,
            l.samples
        );
    }
    for c in &state.clocks {
        s += &clock_line(c, state.stamp_ns);
    }
    let bad: u64 = state.counters.values().map(|c| c.malformed).sum();
    let dropped: u64 = state.counters.values().map(|c| c.dropped).sum();
    s += &format!("messages: {bad} malformed, {dropped} dropped\n");
    s
}

/// A line for a camera the fleet places or has found moved (nothing for a camera placed by
/// its file).
pub fn placement_line(c: &CameraStatus) -> Option<String> {
    let residual = c
        .residual_px
        .map(|r| format!(", residual {r:.2} px"))
        .unwrap_or_default();
    let place = match (c.centre_m, c.centre_std_m) {
        (Some(p), Some(sd)) => format!(
            " at ({:.4}, {:.4}, {:.4}) m ± ({:.2}, {:.2}, {:.2}) mm",
            p[0],
            p[1],
            p[2],
            sd[0] * 1e3,
            sd[1] * 1e3,
            sd[2] * 1e3
        ),
        _ => String::new(),
    };
    match c.placement {
        CameraPlacement::Given => None,
        CameraPlacement::Placing => Some(format!(
            "camera {}: placing from the robots, not fused yet{place}{residual}\n",
            c.camera
        )),
        CameraPlacement::Placed => Some(format!(
            "camera {}: placed from the robots{place}{residual}\n",
            c.camera
        )),
        CameraPlacement::Moved => Some(format!(
            "camera {}: MOVED (its views no longer fit the other cameras'), not fused, placing it again{residual}\n",
            c.camera
        )),
    }
}

/// The robot's mission under way in words: status, pose, distance left, ETA, mode and reason.
pub fn progress_line(robot: &str, state: &RobotState) -> String {
    let m = &state.mission;
    let pose = state
        .estimate
        .as_ref()
        .map(|e| {
            format!(
                "({:.3}, {:.3}, {:.1}°)",
                e.pose.x_m,
                e.pose.y_m,
                e.pose.yaw_rad.to_degrees()
            )
        })
        .unwrap_or_else(|| "(no pose)".to_string());
    format!(
        "{robot} {:?} at {pose} remaining {}{} {:?}{}",
        m.status,
        m.remaining_m
            .map(|r| format!("{r:.2} m"))
            .unwrap_or_else(|| "-".into()),
        m.eta_s
            .map(|t| format!(", ETA {t:.1} s"))
            .unwrap_or_default(),
        state.mode,
        m.reason
            .as_ref()
            .map(|r| format!(" ({r})"))
            .unwrap_or_default(),
    )
}

/// What an edge says of its frame source when it gives no frames (`lps/cameras/{cam}/source`):
/// `camera c1 offline: pipeline reached end of stream; trying again in 0.5 s`. Nothing for a
/// source that gives frames.
pub fn source_line(s: &CameraSource) -> Option<String> {
    if s.online {
        return None;
    }
    let reason = s.reason.as_deref().unwrap_or("no reason given");
    let retry = s
        .retry_in_s
        .map(|t| format!("; trying again in {t:.1} s"))
        .unwrap_or_default();
    Some(format!("camera {} offline: {reason}{retry}\n", s.camera))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_offline_source_is_said_with_its_reason_and_an_online_one_is_not() {
        let mut s = CameraSource {
            camera: "c1".into(),
            source: "gst:v4l2src".into(),
            online: false,
            reason: Some("pipeline reached end of stream".into()),
            retry_in_s: Some(0.5),
        };
        assert_eq!(
            source_line(&s).as_deref(),
            Some("camera c1 offline: pipeline reached end of stream; trying again in 0.5 s\n")
        );
        s.online = true;
        assert_eq!(source_line(&s), None);
    }

    #[test]
    fn a_moved_camera_is_said_and_a_given_one_is_not() {
        let mut c = schemas::messages::CameraStatus {
            camera: "C2".into(),
            online: true,
            last_stamp_ns: None,
            rate_hz: 25.0,
            robots: vec![],
            placement: schemas::messages::CameraPlacement::Given,
            centre_m: Some([1.1, -4.4, 2.6]),
            centre_std_m: None,
            rotation_std_deg: None,
            residual_px: Some(0.07),
        };
        assert_eq!(placement_line(&c), None);
        c.placement = schemas::messages::CameraPlacement::Moved;
        c.residual_px = Some(3.6);
        assert_eq!(
            placement_line(&c).as_deref(),
            Some(
                "camera C2: MOVED (its views no longer fit the other cameras'), not fused, placing it again, residual 3.60 px\n"
            )
        );
    }

    #[test]
    fn a_waiting_mission_says_for_whom_how_far_and_how_long() {
        let m = MissionProgress {
            status: MissionStatus::Waiting,
            id: Some("m1".into()),
            goal: Some([2.0, -1.5]),
            remaining_m: Some(1.234),
            eta_s: Some(4.56),
            reason: Some("waiting for r2".into()),
        };
        assert_eq!(
            mission_line("r1", &m).as_deref(),
            Some(
                "r1: mission m1 waiting to (2.00, -1.50), 1.23 m left, ETA 4.6 s — waiting for r2\n"
            )
        );
        assert_eq!(mission_line("r1", &MissionProgress::idle()), None);
    }

    #[test]
    fn a_role_clock_says_its_offset_uncertainty_and_last_exchange() {
        let mut c = RoleClock {
            role: "edge".into(),
            id: "C1".into(),
            report: None,
            heard_ns: 5,
        };
        assert_eq!(clock_line(&c, 10), "clock of edge C1: not set yet\n");
        c.report = Some(schemas::messages::ClockReport {
            offset_ns: -25_012_345,
            uncertainty_ns: 85_000,
            drift_ppm: 0.31,
            last_exchange_ns: 1_000_000_000,
            round_trip_ns: 210_000,
            exchanges: 23,
        });
        assert_eq!(
            clock_line(&c, 1_400_000_000),
            "clock of edge C1: -25.012 ms ± 0.085 ms, drift +0.3 ppm, last exchange 0.4 s ago (round trip 0.21 ms, 23 exchanges)\n"
        );
    }
}
