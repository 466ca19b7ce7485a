//! The estimator's part in placing a camera from the robots ([`crate::placement`]): the views
//! of one instant of a camera being placed, kept with the fused cameras' views of the robots
//! they located then.

use std::collections::BTreeMap;

use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;

use super::Estimator;
use crate::grouping::Group;
use crate::localize::Centroid;
use crate::placement::KeptView;

impl Estimator {
    /// Keep the group's views for each camera being placed that saw T's while the fused
    /// cameras located robots (their fix of the instant took those views), and adjust the
    /// cameras that are due.
    pub(super) fn keep_for_placement(&mut self, group: &Group) {
        let tol = self.config.group_tolerance_ns;
        let located: Vec<(String, Vec<String>)> = self
            .robots
            .iter()
            .filter(|(_, t)| {
                t.views_of_fix
                    .iter()
                    .any(|v| v.stamp_ns.abs_diff(group.stamp_ns) <= tol)
            })
            .map(|(id, t)| {
                let cameras = t
                    .views_of_fix
                    .iter()
                    .filter(|v| v.stamp_ns.abs_diff(group.stamp_ns) <= tol)
                    .map(|v| v.camera.clone())
                    .collect();
                (id.clone(), cameras)
            })
            .collect();
        if located.is_empty() || self.cameras.values().all(|c| c.watch.is_fused()) {
            return;
        }
        let robot_index: BTreeMap<&str, usize> = self
            .robots
            .keys()
            .enumerate()
            .map(|(i, r)| (r.as_str(), i))
            .collect();
        let view_of =
            |camera: &str, robot: Option<usize>, b: &schemas::messages::BeaconObservation| {
                KeptView {
                    camera: camera.to_string(),
                    robot,
                    elements: b.elements.map(|e| Centroid {
                        pixel: nalgebra::Point2::new(e.u_px, e.v_px),
                        cov_px2: e.cov.to_matrix(),
                    }),
                }
            };
        // The fused cameras' views of the robots located.
        let mut fused_views = Vec::new();
        for o in &group.observations {
            if !self
                .cameras
                .get(&o.camera)
                .is_some_and(|c| c.watch.is_fused())
            {
                continue;
            }
            for (robot, cameras) in &located {
                if !cameras.contains(&o.camera) {
                    continue;
                }
                if let Some(b) = o.beacons.iter().find(|b| b.robot.as_deref() == Some(robot)) {
                    fused_views.push(view_of(
                        &o.camera,
                        robot_index.get(robot.as_str()).copied(),
                        b,
                    ));
                }
            }
        }
        let mut due = Vec::new();
        for o in &group.observations {
            let Some(entry) = self.cameras.get_mut(&o.camera) else {
                continue;
            };
            if entry.watch.is_fused() || o.beacons.is_empty() {
                continue;
            }
            // A moved camera's T's were named through its former pose; one left unnamed there
            // is no robot's (a look-alike) and is not kept.
            let moved = entry.watch.placement == schemas::messages::CameraPlacement::Moved;
            let mut views = fused_views.clone();
            for b in &o.beacons {
                let robot = b.robot.as_deref().and_then(|r| robot_index.get(r).copied());
                if moved && robot.is_none() {
                    continue;
                }
                views.push(view_of(&o.camera, robot, b));
            }
            entry.watch.keep_capture(views);
            if entry.watch.due() {
                due.push(o.camera.clone());
            }
        }
        if due.is_empty() {
            return;
        }
        let fixed: BTreeMap<String, Camera> = self
            .cameras
            .iter()
            .filter(|(_, c)| c.watch.is_fused())
            .map(|(n, c)| (n.clone(), c.camera.clone()))
            .collect();
        let designs: Vec<BeaconDesign> = self.robots.values().map(|t| t.design.clone()).collect();
        for name in due {
            let Some(entry) = self.cameras.get_mut(&name) else {
                continue;
            };
            match entry.watch.try_place(&entry.camera, &fixed, &designs) {
                Ok(Some(pose)) => {
                    tracing::info!(
                        camera = name,
                        "camera placed from the robots: fused from now on"
                    );
                    entry.camera.camera_from_world = Some(pose);
                }
                Ok(None) => tracing::debug!(camera = name, "camera not yet placed well enough"),
                Err(e) => tracing::debug!(camera = name, "camera not placed yet: {e}"),
            }
        }
    }
}
