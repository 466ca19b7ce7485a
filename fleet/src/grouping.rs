//! Grouping the observations of one instant from every camera, for placing a camera from the
//! robots (docs/DESIGN.md, "Cameras placed and watched live"): its views are kept with the fused
//! cameras' views of the same capture. Off the estimates' path: fixes are made at once
//! ([`crate::fusion`]).
//!
//! Cameras on one trigger capture an instant with one stamp (within
//! [`Grouper::tolerance_ns`]); the group's stamp is the mean of theirs.
//! A group is released as soon as every camera expected has reported, or when it has waited
//! [`Grouper::max_wait_ns`] since its first observation arrived: a dead or slow camera never
//! blocks the others. An observation that arrives after its group was released forms a late
//! group of its own, which the estimator applies at its capture time.
//!
//! Times: `stamp_ns` is the capture time (the clock of the event); `arrival_ns` and `now_ns` are
//! the receiver's clock, passed in explicitly.

use std::collections::BTreeSet;

use schemas::messages::Observation;

/// Default: capture stamps of one trigger agree to well under a frame period (33 ms at 30 Hz).
pub const DEFAULT_TOLERANCE_NS: u64 = crate::fusion::DEFAULT_TOLERANCE_NS;
/// Default bounded wait for the other cameras of an instant, for the placement: a few
/// milliseconds on a LAN, the cost of a dead camera bounded.
pub const DEFAULT_MAX_WAIT_NS: u64 = 4_000_000;

/// The mean of the observations' stamps (no overflow): each camera's clock is set against the
/// fleet's on its own, so their mean is nearer the trigger than any one of them.
fn mean_stamp(observations: &[Observation]) -> u64 {
    let n = observations.len().max(1) as u128;
    let sum: u128 = observations.iter().map(|o| u128::from(o.stamp_ns)).sum();
    u64::try_from(sum / n).unwrap_or(u64::MAX)
}

/// The observations of one trigger instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    pub stamp_ns: u64,
    pub first_arrival_ns: u64,
    pub observations: Vec<Observation>,
    /// Released after a group of the same instant was already released.
    pub late: bool,
}

/// Collects observations into trigger groups.
#[derive(Debug, Clone)]
pub struct Grouper {
    pub tolerance_ns: u64,
    pub max_wait_ns: u64,
    expected: BTreeSet<String>,
    pending: Vec<Group>,
    /// Stamps of recently released groups, to mark late ones.
    released: Vec<u64>,
}

const RELEASED_MEMORY: usize = 256;

impl Default for Grouper {
    fn default() -> Self {
        Grouper::new(DEFAULT_TOLERANCE_NS, DEFAULT_MAX_WAIT_NS)
    }
}

impl Grouper {
    pub fn new(tolerance_ns: u64, max_wait_ns: u64) -> Self {
        Grouper {
            tolerance_ns,
            max_wait_ns,
            expected: BTreeSet::new(),
            pending: Vec::new(),
            released: Vec::new(),
        }
    }

    /// The cameras whose observations complete a group (the cameras online).
    pub fn set_expected<I: IntoIterator<Item = String>>(&mut self, cameras: I) {
        self.expected = cameras.into_iter().collect();
    }

    pub fn expected(&self) -> &BTreeSet<String> {
        &self.expected
    }

    /// Add an observation; returns the groups it completes.
    pub fn push(&mut self, obs: Observation, arrival_ns: u64) -> Vec<Group> {
        let tol = self.tolerance_ns;
        let i = match self
            .pending
            .iter()
            .position(|g| g.stamp_ns.abs_diff(obs.stamp_ns) <= tol)
        {
            Some(i) => {
                // A camera that reports twice for one instant replaces its earlier report.
                let g = &mut self.pending[i];
                g.observations.retain(|o| o.camera != obs.camera);
                g.observations.push(obs);
                g.stamp_ns = mean_stamp(&g.observations);
                i
            }
            None => {
                let late = self
                    .released
                    .iter()
                    .any(|s| s.abs_diff(obs.stamp_ns) <= tol);
                self.pending.push(Group {
                    stamp_ns: obs.stamp_ns,
                    first_arrival_ns: arrival_ns,
                    observations: vec![obs],
                    late,
                });
                self.pending.len() - 1
            }
        };
        let complete = {
            let g = &self.pending[i];
            !self.expected.is_empty()
                && self
                    .expected
                    .iter()
                    .all(|c| g.observations.iter().any(|o| &o.camera == c))
        };
        let mut out = Vec::new();
        if complete {
            let g = self.pending.remove(i);
            // Older pending groups can no longer be completed by cameras that moved on.
            let stamp = g.stamp_ns;
            out.extend(self.release_where(|p| p.stamp_ns < stamp));
            self.remember(stamp);
            out.push(g);
        }
        out
    }

    /// Release the groups that have waited long enough.
    pub fn poll(&mut self, now_ns: u64) -> Vec<Group> {
        let wait = self.max_wait_ns;
        self.release_where(|g| now_ns.saturating_sub(g.first_arrival_ns) >= wait)
    }

    /// Release everything pending (shutdown, tests).
    pub fn flush(&mut self) -> Vec<Group> {
        self.release_where(|_| true)
    }

    /// The earliest time at which [`Grouper::poll`] would release something.
    pub fn next_deadline_ns(&self) -> Option<u64> {
        self.pending
            .iter()
            .map(|g| g.first_arrival_ns.saturating_add(self.max_wait_ns))
            .min()
    }

    fn release_where(&mut self, pred: impl Fn(&Group) -> bool) -> Vec<Group> {
        let (mut out, keep): (Vec<Group>, Vec<Group>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(|g| pred(g));
        self.pending = keep;
        out.sort_by_key(|g| g.stamp_ns);
        for g in &out {
            self.remember(g.stamp_ns);
        }
        out
    }

    fn remember(&mut self, stamp_ns: u64) {
        self.released.push(stamp_ns);
        if self.released.len() > RELEASED_MEMORY {
            let excess = self.released.len() - RELEASED_MEMORY;
            self.released.drain(..excess);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use schemas::messages::Scan;

    fn obs(camera: &str, stamp_ns: u64) -> Observation {
        Observation {
            camera: camera.into(),
            seq: 0,
            stamp_ns,
            image_width_px: 768,
            image_height_px: 576,
            scan: Scan::FullFrame,
            beacons: vec![],
            blobs: vec![],
        }
    }

    fn cams(g: &Group) -> Vec<&str> {
        g.observations.iter().map(|o| o.camera.as_str()).collect()
    }

    #[test]
    fn releases_a_group_when_every_expected_camera_reported() {
        let mut g = Grouper::default();
        g.set_expected(["c1".to_string(), "c2".to_string()]);
        assert!(g.push(obs("c1", 1_000_000_000), 10).is_empty());
        let out = g.push(obs("c2", 1_000_000_200), 20);
        assert_eq!(out.len(), 1);
        assert_eq!(cams(&out[0]), ["c1", "c2"]);
        assert!(!out[0].late);
        // Each camera's clock is set on its own: the group's instant is their mean.
        assert_eq!(out[0].stamp_ns, 1_000_000_100);
    }

    #[test]
    fn never_waits_longer_than_the_bound_for_a_dead_camera() {
        let mut g = Grouper::new(DEFAULT_TOLERANCE_NS, 4_000_000);
        g.set_expected(["c1".to_string(), "c2".to_string()]);
        assert!(g.push(obs("c1", 5_000), 100).is_empty());
        assert!(g.poll(100 + 3_999_999).is_empty());
        let out = g.poll(100 + 4_000_000);
        assert_eq!(out.len(), 1);
        assert_eq!(cams(&out[0]), ["c1"]);
        assert_eq!(g.next_deadline_ns(), None);
    }

    #[test]
    fn marks_an_observation_after_its_group_as_late() {
        let mut g = Grouper::default();
        g.set_expected(["c1".to_string(), "c2".to_string()]);
        g.push(obs("c1", 1_000), 0);
        g.poll(DEFAULT_MAX_WAIT_NS);
        g.push(obs("c2", 1_000), DEFAULT_MAX_WAIT_NS + 200_000_000);
        let out = g.poll(2 * DEFAULT_MAX_WAIT_NS + 200_000_000);
        assert_eq!(out.len(), 1);
        assert!(out[0].late);
    }

    #[test]
    fn keeps_separate_instants_apart() {
        let mut g = Grouper::default();
        g.set_expected(["c1".to_string(), "c2".to_string()]);
        g.push(obs("c1", 0), 0);
        g.push(obs("c1", 33_333_333), 1);
        let out = g.push(obs("c2", 33_333_333), 2);
        // the later instant completes, and the older one is released with it
        assert_eq!(
            out.iter().map(|g| g.stamp_ns).collect::<Vec<_>>(),
            [0, 33_333_333]
        );
    }
}
