//! What a demo run recorded, and the report made from it: per robot the paper's Table 1
//! (intended waypoint, the point of the true path nearest to it, the error), the localization
//! error (the fleet's estimate against the truth at the estimate's own stamp), the share of
//! time in each localization mode, and `report.json`. `crate::picture` draws
//! `trajectories.png` from the same recording.
//!
//! Pure: no transport, no clock. World frame, metres, radians; times in ns of the sim clock.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use nalgebra::Point2;
use schemas::messages::{LocalizationMode, MissionStatus};
use schemas::scenario::Scenario;
use serde::Serialize;

/// One fleet estimate as the recorder saw it in a state reply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateSample {
    pub stamp_ns: u64,
    /// `[x, y, θ]`.
    pub pose: [f64; 3],
    pub mode: LocalizationMode,
    /// Cameras in the latest vision update (0 in odometry-only mode).
    pub cameras: usize,
}

/// Everything recorded for one robot.
#[derive(Debug, Clone, Default)]
pub struct RobotRecording {
    /// True poses `(stamp_ns, [x, y, θ])`, stamps increasing.
    pub truth: Vec<(u64, [f64; 3])>,
    /// Fleet estimates, stamps increasing (duplicates dropped).
    pub estimates: Vec<EstimateSample>,
    /// The intended waypoints of its mission (the goal last), empty without a mission.
    pub waypoints: Vec<[f64; 2]>,
    /// The mission's last known status.
    pub mission: Option<MissionStatus>,
    /// Sim time the mission was sent, and the time it ended, ns.
    pub mission_sent_ns: Option<u64>,
    pub mission_ended_ns: Option<u64>,
}

impl RobotRecording {
    /// Add a truth sample (ignores one not newer than the last).
    pub fn push_truth(&mut self, stamp_ns: u64, pose: [f64; 3]) {
        if self.truth.last().is_none_or(|(t, _)| stamp_ns > *t) {
            self.truth.push((stamp_ns, pose));
        }
    }

    /// Add an estimate (ignores one not newer than the last).
    pub fn push_estimate(&mut self, e: EstimateSample) {
        if self
            .estimates
            .last()
            .is_none_or(|l| e.stamp_ns > l.stamp_ns)
        {
            self.estimates.push(e);
        }
    }

    /// The true position at `stamp_ns`, linearly interpolated; None outside the recording.
    pub fn truth_at(&self, stamp_ns: u64) -> Option<[f64; 2]> {
        let i = self.truth.partition_point(|(t, _)| *t < stamp_ns);
        let (t1, p1) = self.truth.get(i)?;
        if *t1 == stamp_ns {
            return Some([p1[0], p1[1]]);
        }
        let (t0, p0) = self.truth.get(i.checked_sub(1)?)?;
        let a = (stamp_ns - t0) as f64 / (t1 - t0) as f64;
        Some([p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1])])
    }

    /// The true pose at `stamp_ns`: the position interpolated, the heading of the nearer sample.
    pub fn pose_at(&self, stamp_ns: u64) -> Option<[f64; 3]> {
        let [x, y] = self.truth_at(stamp_ns)?;
        let i = self.truth.partition_point(|(t, _)| *t < stamp_ns);
        let nearer = [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|k| self.truth.get(k))
            .min_by_key(|(t, _)| t.abs_diff(stamp_ns))?;
        Some([x, y, nearer.1[2]])
    }

    /// Each estimate with truth beside it, and its localization error: the distance from the
    /// estimate to the true position at the estimate's stamp, metres.
    pub fn estimate_errors(&self) -> impl Iterator<Item = (&EstimateSample, f64)> {
        self.estimates.iter().filter_map(|e| {
            let t = self.truth_at(e.stamp_ns)?;
            Some((
                e,
                ((e.pose[0] - t[0]).powi(2) + (e.pose[1] - t[1]).powi(2)).sqrt(),
            ))
        })
    }
}

/// A run's recording.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub robots: BTreeMap<String, RobotRecording>,
    /// Sim time the run started and ended, ns.
    pub start_ns: u64,
    pub end_ns: u64,
}

/// One row of the paper's Table 1.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WaypointReport {
    pub name: String,
    pub intended: [f64; 2],
    /// The point of the true path nearest the intended one.
    pub actual: [f64; 2],
    pub error_m: f64,
}

/// Summary of a set of errors, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
}

/// Share of the estimates in each mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModeFraction {
    pub cameras_2plus: f64,
    pub camera_1: f64,
    pub odometry_only: f64,
    /// Of the estimates made where two or more cameras see the robot's beacon (the floor
    /// picture's coverage test, [`schemas::scenario::camera_sees`], passed by each of the four
    /// discs at the robot's true pose, [`COVERAGE_MARGIN_PX`] inside the image), the share that
    /// fused two or more views; `None` when it was never there.
    pub fused_where_two_see: Option<f64>,
    /// How many estimates were made there.
    pub estimates_where_two_see: usize,
}

/// A point is seen by a camera of the floor picture when it projects this far inside its image.
pub const COVERAGE_MARGIN_PX: f64 = 8.0;

/// One robot's report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotReport {
    pub robot: String,
    /// "reached", "aborted", "refused", "active", "waiting", "idle", or "none" without a
    /// mission.
    pub mission: String,
    pub waypoints: Vec<WaypointReport>,
    /// None when there was no estimate with truth beside it.
    pub localization_error_m: Option<ErrorStats>,
    pub mode_fraction: ModeFraction,
}

/// The whole report (`report.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub scenario: String,
    pub duration_s: f64,
    pub robots: Vec<RobotReport>,
}

/// The nearest point of the polyline `path` to `p`.
pub fn nearest_on_path(path: &[[f64; 2]], p: [f64; 2]) -> Option<[f64; 2]> {
    nearest_from(path, 0, p).map(|(c, _)| c)
}

/// The nearest point of the polyline `path[from..]` to `p`, and the index of the sample that
/// starts its segment.
fn nearest_from(path: &[[f64; 2]], from: usize, p: [f64; 2]) -> Option<([f64; 2], usize)> {
    let path = path.get(from..)?;
    let q = Point2::from(p);
    let mut best: Option<(f64, Point2<f64>, usize)> = None;
    let mut consider = |c: Point2<f64>, i: usize| {
        let d = (c - q).norm_squared();
        if best.is_none_or(|(b, _, _)| d < b) {
            best = Some((d, c, i));
        }
    };
    match path {
        [] => return None,
        [only] => consider(Point2::from(*only), 0),
        _ => {
            for (i, w) in path.windows(2).enumerate() {
                let (a, b) = (Point2::from(w[0]), Point2::from(w[1]));
                let ab = b - a;
                let len2 = ab.norm_squared();
                let t = if len2 > 0.0 {
                    ((q - a).dot(&ab) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                consider(a + ab * t, i);
            }
        }
    }
    best.map(|(_, c, i)| ([c.x, c.y], from + i))
}

/// The paper's reading of each waypoint: the point of the true path nearest it, each searched
/// after the previous one's (so a route that returns to its start is read on its way back).
pub fn waypoint_readings(path: &[[f64; 2]], waypoints: &[[f64; 2]]) -> Vec<WaypointReport> {
    let mut from = 0;
    let mut out = Vec::new();
    for (i, w) in waypoints.iter().enumerate() {
        let Some((actual, at)) = nearest_from(path, from, *w) else {
            break;
        };
        from = at;
        out.push(WaypointReport {
            name: format!("P{}", i + 1),
            intended: *w,
            actual,
            error_m: (Point2::from(actual) - Point2::from(*w)).norm(),
        });
    }
    out
}

fn stats(mut errors: Vec<f64>) -> Option<ErrorStats> {
    if errors.is_empty() {
        return None;
    }
    errors.sort_by(f64::total_cmp);
    let n = errors.len();
    let mean = errors.iter().sum::<f64>() / n as f64;
    let p95 = errors[((0.95 * n as f64).ceil() as usize).clamp(1, n) - 1];
    Some(ErrorStats {
        mean,
        p95,
        max: errors[n - 1],
    })
}

fn status_name(s: Option<MissionStatus>) -> String {
    s.map_or("none", MissionStatus::as_str).to_string()
}

impl RobotRecording {
    /// The robot's report; `scenario` says where two cameras see it.
    pub fn report(&self, robot: &str, scenario: &Scenario) -> RobotReport {
        let path: Vec<[f64; 2]> = self.truth.iter().map(|(_, p)| [p[0], p[1]]).collect();
        let waypoints = waypoint_readings(&path, &self.waypoints);
        let errors: Vec<f64> = self.estimate_errors().map(|(_, d)| d).collect();
        let localized: Vec<&EstimateSample> = self
            .estimates
            .iter()
            .filter(|e| e.mode != LocalizationMode::Uninitialized)
            .collect();
        let n = localized.len().max(1) as f64;
        let count = |f: &dyn Fn(&EstimateSample) -> bool| {
            localized.iter().filter(|e| f(e)).count() as f64 / n
        };
        let vision = |e: &EstimateSample| e.mode == LocalizationMode::Vision;
        let spec = scenario.robot(robot);
        let seen_by = |pose: [f64; 3]| {
            let Some(spec) = spec else {
                return 0;
            };
            let discs = spec.beacon.discs_in_world(pose[0], pose[1], pose[2]);
            scenario
                .cameras
                .iter()
                .filter(|c| {
                    discs.iter().all(|d| {
                        schemas::scenario::camera_sees(
                            c,
                            &scenario.map,
                            d,
                            scenario.sim.max_range_m,
                            COVERAGE_MARGIN_PX,
                        )
                    })
                })
                .count()
        };
        let where_two_see: Vec<&&EstimateSample> = localized
            .iter()
            .filter(|e| self.pose_at(e.stamp_ns).is_some_and(|p| seen_by(p) >= 2))
            .collect();
        let fused_where_two_see = (!where_two_see.is_empty()).then(|| {
            where_two_see
                .iter()
                .filter(|e| vision(e) && e.cameras >= 2)
                .count() as f64
                / where_two_see.len() as f64
        });
        RobotReport {
            robot: robot.to_string(),
            mission: status_name(self.mission),
            waypoints,
            localization_error_m: stats(errors),
            mode_fraction: ModeFraction {
                cameras_2plus: count(&|e| vision(e) && e.cameras >= 2),
                camera_1: count(&|e| vision(e) && e.cameras <= 1),
                odometry_only: count(&|e| e.mode == LocalizationMode::OdometryOnly),
                fused_where_two_see,
                estimates_where_two_see: where_two_see.len(),
            },
        }
    }
}

impl RobotRecording {
    /// The largest localization error while the fleet had the robot in odometry-only mode
    /// (the drift over a stretch no camera sees), metres; None without such estimates.
    pub fn odometry_only_max_error_m(&self) -> Option<f64> {
        self.estimate_errors()
            .filter(|(e, _)| e.mode == LocalizationMode::OdometryOnly)
            .map(|(_, d)| d)
            .max_by(f64::total_cmp)
    }
}

impl Recording {
    /// The report of the run of `scenario`.
    pub fn report(&self, scenario: &Scenario) -> Report {
        Report {
            scenario: scenario.name.clone(),
            duration_s: self.end_ns.saturating_sub(self.start_ns) as f64 * 1e-9,
            robots: self
                .robots
                .iter()
                .map(|(id, r)| r.report(id, scenario))
                .collect(),
        }
    }

    /// The smallest distance between two robots' true positions over the run (sampled at the
    /// first robot's truth stamps), with the pair; None with fewer than two robots.
    pub fn closest_approach(&self) -> Option<(String, String, f64)> {
        let ids: Vec<&String> = self.robots.keys().collect();
        let mut best: Option<(String, String, f64)> = None;
        for (i, a) in ids.iter().enumerate() {
            for b in &ids[i + 1..] {
                let (ra, rb) = (&self.robots[*a], &self.robots[*b]);
                for (t, p) in ra.truth.iter().step_by(10) {
                    if let Some(q) = rb.truth_at(*t) {
                        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                        if best.as_ref().is_none_or(|(_, _, bd)| d < *bd) {
                            best = Some(((*a).clone(), (*b).clone(), d));
                        }
                    }
                }
            }
        }
        best
    }
}

impl Report {
    /// The tables for people: per robot the waypoints (Table 1), localization error and modes.
    pub fn tables(&self) -> String {
        let mut s = format!(
            "scenario {}: {:.1} s of sim time\n",
            self.scenario, self.duration_s
        );
        for r in &self.robots {
            s += &format!("\n{} — mission {}\n", r.robot, r.mission);
            if !r.waypoints.is_empty() {
                s += "  point   intended x    y (m)    actual x     y (m)   error (mm)\n";
                for w in &r.waypoints {
                    s += &format!(
                        "  {:<6} {:>10.3} {:>8.3}   {:>10.4} {:>8.4}   {:>9.1}\n",
                        w.name,
                        w.intended[0],
                        w.intended[1],
                        w.actual[0],
                        w.actual[1],
                        w.error_m * 1000.0
                    );
                }
            }
            match &r.localization_error_m {
                Some(e) => {
                    s += &format!(
                        "  localization error: mean {:.2} mm, p95 {:.2} mm, max {:.2} mm\n",
                        e.mean * 1000.0,
                        e.p95 * 1000.0,
                        e.max * 1000.0
                    )
                }
                None => s += "  localization error: no estimate recorded\n",
            }
            let m = &r.mode_fraction;
            s += &format!(
                "  modes: 2+ cameras {:.1} %, 1 camera {:.1} %, odometry only {:.1} %\n",
                100.0 * m.cameras_2plus,
                100.0 * m.camera_1,
                100.0 * m.odometry_only
            );
            if let Some(f) = m.fused_where_two_see {
                s += &format!(
                    "  where two or more cameras see its beacon: {:.1} % of {} estimates fused two or more views\n",
                    100.0 * f,
                    m.estimates_where_two_see
                );
            }
        }
        s
    }

    /// Write `report.json` into `dir`.
    pub fn write_json(&self, dir: &Path) -> Result<std::path::PathBuf> {
        let path = dir.join("report.json");
        let text = serde_json::to_string_pretty(self)?;
        std::fs::write(&path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn nearest_point_lies_on_the_segment_between_samples() {
        let path = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]];
        assert_eq!(nearest_on_path(&path, [0.5, 0.2]), Some([0.5, 0.0]));
        assert_eq!(nearest_on_path(&path, [1.3, 0.7]), Some([1.0, 0.7]));
        assert_eq!(nearest_on_path(&[], [0.0, 0.0]), None);
    }

    #[test]
    fn a_loop_back_to_the_start_is_read_on_the_way_back() {
        // Out to (2, 0) and back, stopping 5 mm short of the start.
        let path = [
            [0.0, 0.0],
            [1.0, 0.0],
            [2.0, 0.0],
            [1.0, 0.01],
            [0.005, 0.01],
        ];
        let r = waypoint_readings(&path, &[[2.0, 0.0], [0.0, 0.0]]);
        assert_eq!(r.len(), 2);
        assert!(r[0].error_m < 1e-12);
        assert!((r[1].error_m - (0.005f64.powi(2) + 0.01f64.powi(2)).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn truth_is_interpolated_at_an_estimate_stamp() {
        let mut r = RobotRecording::default();
        r.push_truth(10, [0.0, 0.0, 0.0]);
        r.push_truth(20, [1.0, 2.0, 0.0]);
        assert_eq!(r.truth_at(15), Some([0.5, 1.0]));
        assert_eq!(r.truth_at(20), Some([1.0, 2.0]));
        assert_eq!(r.truth_at(5), None);
        assert_eq!(r.truth_at(25), None);
    }

    #[test]
    fn error_stats_take_mean_p95_and_max() {
        let s = stats((1..=100).map(|i| i as f64).collect()).unwrap();
        assert_eq!((s.mean, s.p95, s.max), (50.5, 95.0, 100.0));
    }
}
