//! A frame's detected beacons as the self-calibration's views (`fleet::selfcal::View`): for
//! each robot the detector named, its best-scoring T; every T it could not name, as it is.

use edge::detect::DetectionResult;
use fleet::localize::Centroid;
use fleet::selfcal::View;
use schemas::beacon::BeaconRegistry;

/// The views of camera `camera` (its index among the cameras adjusted) in one frame.
pub fn beacon_views(
    found: &DetectionResult,
    camera: usize,
    registry: &BeaconRegistry,
) -> Vec<View> {
    let mut best: Vec<(f64, View)> = Vec::new();
    for b in &found.beacons {
        let robot = b
            .robot
            .as_ref()
            .and_then(|r| registry.designs.iter().position(|d| &d.robot == r));
        let view = View {
            camera,
            robot,
            elements: b.elements.map(|e| Centroid {
                pixel: e.centroid,
                cov_px2: e.cov,
            }),
        };
        match robot.and_then(|r| best.iter().position(|(_, v)| v.robot == Some(r))) {
            Some(i) if best[i].0 >= b.score => {}
            Some(i) => best[i] = (b.score, view),
            None => best.push((b.score, view)),
        }
    }
    best.into_iter().map(|(_, v)| v).collect()
}
