//! Which views of one robot are fused together, without a shared trigger (docs/DESIGN.md,
//! "Pipeline" step 2).
//!
//! Every view enters at its own capture stamp, and a fix is made at once: nothing waits for the
//! other cameras. The views whose stamps agree within [`DEFAULT_TOLERANCE_NS`] are one
//! **instant** (a shared trigger gives every camera's view of a capture one instant); a fix of an
//! instant takes its own views and, of every other camera that saw the robot, the latest view
//! before it within [`DEFAULT_WINDOW_NS`] (**borrowed**), which the estimator carries to the
//! instant along the robot's motion. When a view comes that changes the views of an instant (its
//! own camera's, or a later instant that now borrows it), that instant's fix is made again and
//! replaces the one before in the filter. So the fixes are a function of the views alone: the
//! order in which they arrive, and which camera comes first, do not change them.
//!
//! Times: stamps are capture times on the fleet's clock, ns.

use std::collections::BTreeMap;

use schemas::messages::BeaconObservation;

/// Views of one capture from cameras on one trigger agree to well under a frame period.
pub const DEFAULT_TOLERANCE_NS: u64 = 1_000_000;
/// How far back a fix borrows another camera's view: two and a half frames at 25 Hz, so that a
/// free-running camera at 25 Hz or more has one even when its latest is still on its way (or
/// was dropped). The robot moves 5 cm in it at 0.5 m/s; the wheels carry the view that far
/// within a millimetre.
pub const DEFAULT_WINDOW_NS: u64 = 100_000_000;
/// How long views are kept: the filter's history (1 s) is as far back as a fix can be made.
const KEEP_NS: u64 = 1_000_000_000;

/// One camera's view of the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedView {
    pub camera: String,
    pub stamp_ns: u64,
    pub beacon: BeaconObservation,
}

/// A fix to make: an instant's own views and the views it borrows.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The fix's time: the mean of its own views' stamps.
    pub stamp_ns: u64,
    pub own: Vec<LoggedView>,
    /// The latest earlier view of each other camera, within the window.
    pub borrowed: Vec<LoggedView>,
    /// The time of the fix this one replaces in the filter, if one was made.
    pub replaces_ns: Option<u64>,
}

impl Plan {
    /// Every view of the fix, its own first.
    pub fn views(&self) -> impl Iterator<Item = &LoggedView> {
        self.own.iter().chain(&self.borrowed)
    }

    /// (camera, stamp) of every view, the fix's identity.
    fn key(&self) -> Vec<(String, u64)> {
        let mut k: Vec<(String, u64)> = self
            .views()
            .map(|v| (v.camera.clone(), v.stamp_ns))
            .collect();
        k.sort();
        k
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Made {
    stamp_ns: u64,
    key: Vec<(String, u64)>,
}

/// The recent views of one robot, and the fixes made of them.
#[derive(Debug, Clone)]
pub struct ViewLog {
    pub tolerance_ns: u64,
    pub window_ns: u64,
    /// Sorted by (stamp, camera).
    views: Vec<LoggedView>,
    /// The fix made of each instant, by the instant's first stamp.
    made: BTreeMap<u64, Made>,
}

impl Default for ViewLog {
    fn default() -> Self {
        ViewLog::new(DEFAULT_TOLERANCE_NS, DEFAULT_WINDOW_NS)
    }
}

impl ViewLog {
    pub fn new(tolerance_ns: u64, window_ns: u64) -> Self {
        ViewLog {
            tolerance_ns,
            window_ns,
            views: Vec::new(),
            made: BTreeMap::new(),
        }
    }

    /// Take a view; returns the fixes to make (again) because of it, in time order. A camera's
    /// second view of one stamp replaces its first.
    pub fn insert(&mut self, view: LoggedView) -> Vec<Plan> {
        let t = view.stamp_ns;
        match self
            .views
            .binary_search_by(|v| (v.stamp_ns, v.camera.as_str()).cmp(&(t, view.camera.as_str())))
        {
            Ok(i) => self.views[i] = view,
            Err(i) => self.views.insert(i, view),
        }
        self.forget_before(self.newest().saturating_sub(KEEP_NS));
        // The instants this view can change: its own, and the later ones that may borrow it.
        let from = t.saturating_sub(self.tolerance_ns);
        let to = t.saturating_add(self.window_ns + self.tolerance_ns);
        let mut plans = Vec::new();
        for (start, end) in self.instants() {
            let first = self.views[start].stamp_ns;
            if first < from || first > to {
                continue;
            }
            let plan = self.plan(start, end);
            let key = plan.key();
            let before = self.made_near(first);
            if before.as_ref().is_some_and(|(_, m)| m.key == key) {
                continue;
            }
            plans.push(Plan {
                replaces_ns: before.map(|(_, m)| m.stamp_ns),
                ..plan
            });
        }
        plans
    }

    /// Record that `plan`'s fix was given to the filter (or that it stands as it was, when the
    /// new one could not be made).
    pub fn made(&mut self, plan: &Plan) {
        let first = plan
            .own
            .iter()
            .map(|v| v.stamp_ns)
            .min()
            .unwrap_or(plan.stamp_ns);
        if let Some((k, _)) = self.made_near(first) {
            self.made.remove(&k);
        }
        self.made.insert(
            first,
            Made {
                stamp_ns: plan.stamp_ns,
                key: plan.key(),
            },
        );
    }

    fn newest(&self) -> u64 {
        self.views.last().map_or(0, |v| v.stamp_ns)
    }

    fn forget_before(&mut self, horizon_ns: u64) {
        let n = self.views.partition_point(|v| v.stamp_ns < horizon_ns);
        self.views.drain(..n);
        self.made = self.made.split_off(&horizon_ns);
    }

    /// The fix made of the instant that starts at `first` (within the tolerance: a view of the
    /// instant that came later may have been earlier than its first).
    fn made_near(&self, first: u64) -> Option<(u64, Made)> {
        let tol = self.tolerance_ns;
        self.made
            .range(first.saturating_sub(tol)..=first.saturating_add(tol))
            .min_by_key(|(k, _)| k.abs_diff(first))
            .map(|(k, m)| (*k, m.clone()))
    }

    /// The instants, as ranges of `views`: runs whose stamps are within the tolerance of the
    /// run's first, one view per camera.
    fn instants(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let mut start = 0;
        while start < self.views.len() {
            let first = self.views[start].stamp_ns;
            let mut end = start + 1;
            while end < self.views.len()
                && self.views[end].stamp_ns - first <= self.tolerance_ns
                && !self.views[start..end]
                    .iter()
                    .any(|v| v.camera == self.views[end].camera)
            {
                end += 1;
            }
            out.push((start, end));
            start = end;
        }
        out
    }

    fn plan(&self, start: usize, end: usize) -> Plan {
        let own: Vec<LoggedView> = self.views[start..end].to_vec();
        let first = self.views[start].stamp_ns;
        let oldest = first.saturating_sub(self.window_ns);
        let mut borrowed: Vec<LoggedView> = Vec::new();
        for v in self.views[..start].iter().rev() {
            if v.stamp_ns < oldest {
                break;
            }
            if !own.iter().chain(&borrowed).any(|o| o.camera == v.camera) {
                borrowed.push(v.clone());
            }
        }
        borrowed.sort_by(|a, b| a.camera.cmp(&b.camera));
        let n = own.len().max(1) as u128;
        let stamp_ns = (own.iter().map(|v| u128::from(v.stamp_ns)).sum::<u128>() / n) as u64;
        Plan {
            stamp_ns,
            own,
            borrowed,
            replaces_ns: None,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn view(camera: &str, stamp_ns: u64) -> LoggedView {
        let e = schemas::messages::ElementCentroid {
            u_px: 1.0,
            v_px: 2.0,
            cov: schemas::messages::PixelCov::isotropic(0.1),
        };
        LoggedView {
            camera: camera.into(),
            stamp_ns,
            beacon: BeaconObservation {
                robot: Some("r1".into()),
                elements: [e; 4],
                score: 1.0,
            },
        }
    }

    fn cams(v: &[LoggedView]) -> Vec<(String, u64)> {
        v.iter().map(|v| (v.camera.clone(), v.stamp_ns)).collect()
    }

    /// Feeds views in the given order, recording each plan as made; returns the fixes standing
    /// at the end, by stamp, with their views.
    fn fixes(order: &[(&str, u64)]) -> BTreeMap<u64, Vec<(String, u64)>> {
        let mut log = ViewLog::default();
        let mut standing: BTreeMap<u64, Vec<(String, u64)>> = BTreeMap::new();
        for (c, t) in order {
            for p in log.insert(view(c, *t)) {
                if let Some(old) = p.replaces_ns {
                    standing.remove(&old);
                }
                standing.insert(p.stamp_ns, p.key());
                log.made(&p);
            }
        }
        standing
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn a_shared_trigger_gives_one_fix_an_instant_of_every_camera() {
        let order = [
            ("c1", 100 * MS),
            ("c2", 100 * MS + 300_000),
            ("c1", 140 * MS),
            ("c2", 140 * MS),
        ];
        let f = fixes(&order);
        assert_eq!(f.len(), 2, "{f:?}");
        assert!(f.values().all(|v| v.len() == 2), "{f:?}");
    }

    #[test]
    fn a_free_camera_borrows_the_others_latest_view_within_the_window() {
        let mut log = ViewLog::default();
        assert!(log.insert(view("c1", 100 * MS))[0].borrowed.is_empty());
        let p = log.insert(view("c2", 117 * MS));
        assert_eq!(p.len(), 1);
        assert_eq!(cams(&p[0].borrowed), [("c1".to_string(), 100 * MS)]);
        assert_eq!(p[0].replaces_ns, None);
        // Beyond the window nothing is borrowed.
        let p = log.insert(view("c3", 250 * MS));
        assert!(p[0].borrowed.is_empty(), "{p:?}");
    }

    #[test]
    fn a_view_that_comes_late_makes_the_fixes_that_borrow_it_again() {
        let mut log = ViewLog::default();
        for p in log.insert(view("c1", 100 * MS)) {
            log.made(&p);
        }
        for p in log.insert(view("c1", 140 * MS)) {
            log.made(&p);
        }
        // c2's view at 120 ms comes after c1's at 140 ms: the fix at 140 ms borrows it now.
        let p = log.insert(view("c2", 120 * MS));
        let stamps: Vec<u64> = p.iter().map(|p| p.stamp_ns).collect();
        assert_eq!(stamps, [120 * MS, 140 * MS], "{p:?}");
        assert_eq!(p[1].replaces_ns, Some(140 * MS));
        assert_eq!(cams(&p[1].borrowed), [("c2".to_string(), 120 * MS)]);
    }

    #[test]
    fn the_fixes_do_not_depend_on_arrival_order() {
        // Two free cameras, 25 and 30 Hz, with phases; then every arrival order of a shuffle.
        let mut views: Vec<(&str, u64)> = (0..12).map(|k| ("c1", 3 * MS + k * 40 * MS)).collect();
        views.extend((0..14).map(|k| ("c2", 11 * MS + k * 33 * MS)));
        views.sort_by_key(|v| v.1);
        let in_order = fixes(&views);
        assert!(in_order.values().filter(|v| v.len() >= 2).count() >= in_order.len() - 1);
        let mut rng = 12345u64;
        for _ in 0..20 {
            let mut shuffled = views.clone();
            for i in (1..shuffled.len()).rev() {
                rng = rng
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                shuffled.swap(i, (rng >> 33) as usize % (i + 1));
            }
            assert_eq!(fixes(&shuffled), in_order);
        }
    }

    #[test]
    fn a_cameras_repeated_view_replaces_its_first() {
        let mut log = ViewLog::default();
        for p in log.insert(view("c1", 100 * MS)) {
            log.made(&p);
        }
        let mut again = view("c1", 100 * MS);
        again.beacon.elements[0].u_px = 9.0;
        let p = log.insert(again);
        // Same views by camera and stamp: the fix stands.
        assert!(p.is_empty(), "{p:?}");
        assert_eq!(log.views.len(), 1);
        assert_eq!(log.views[0].beacon.elements[0].u_px, 9.0);
    }
}
