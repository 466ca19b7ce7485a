//! Cameras the fleet places and watches while it runs.
//!
//! - **A new camera joins by itself.** A camera whose file has intrinsics only is `placing`: its
//!   views are not fused, but each capture where it saw T's and the fused cameras located
//!   robots is kept. Every [`PLACE_EVERY_CAPTURES`] such captures the camera is adjusted from
//!   them (`crate::selfcal`, the fused cameras fixed); once its placement is as good as a
//!   survey's ([`placed_well`]) it is `placed` and fused.
//! - **A camera that moves is noticed.** For a fused camera that sees a robot other fused
//!   cameras see too, the robot's pose is measured without it and its discs projected through
//!   it: the mean distance to its own centroids is its reprojection residual (raw pixels). The
//!   median of the last [`RESIDUAL_WINDOW`] residuals above [`MOVED_PX`] makes it `moved`: no
//!   longer fused, and placed again as above, from the pose it had.
//!
//! Units: metres, radians (degrees in the state), raw pixels; stamps in ns of the capture.

use std::collections::{BTreeMap, VecDeque};

use nalgebra::{IsometryMatrix3, Matrix6, Point3};
use schemas::beacon::BeaconDesign;
use schemas::camera::Camera;
use schemas::messages::CameraPlacement;

use crate::localize::Centroid;
use crate::selfcal::{self, Capture, SelfcalError, View};

/// A placement is as good as a survey's when its centre's largest standard deviation plus
/// [`WORKING_RANGE_M`] times its rotation's (the error it makes at that range) is below this
/// (metres): a surveyed target puts the paper's cameras within 0.5–1.1 mm (BENCHMARKS.md, "The
/// paper's building, calibrated from rendered images").
pub const PLACED_UNCERTAINTY_M: f64 = 1e-3;
/// The range at which a camera's rotation error is counted (metres): the far half of the
/// beacon's 8 m range.
pub const WORKING_RANGE_M: f64 = 5.0;
/// ... and only from at least this many of its views (a covariance from a handful of views
/// is itself too uncertain to trust).
pub const MIN_PLACEMENT_VIEWS: usize = 50;
/// A camera being placed is adjusted again after this many new captures (one second at 25
/// frames/s).
pub const PLACE_EVERY_CAPTURES: usize = 25;
/// The captures kept for a placement, the latest: 10 s of frames, four times what placed the
/// demo's unsurveyed camera. The adjustment runs in the fleet's loop once a second while a
/// camera is placed, and its cost grows with them (BENCHMARKS.md: 250 captures of two robots
/// by four cameras, one free, take a few milliseconds).
pub const MAX_PLACEMENT_CAPTURES: usize = 250;
/// A fused camera whose median residual exceeds this (px) has moved: a 0.3° knock moves the
/// image of the paper's 748 px cameras by 3.9 px; a camera in place shows 0.05–0.3 px (the
/// other cameras' pose error seen through it).
pub const MOVED_PX: f64 = 1.0;
/// The residuals whose median is watched.
pub const RESIDUAL_WINDOW: usize = 15;
/// A camera's residual is measured at most this often (capture time, ns): ten a second.
pub const RESIDUAL_EVERY_NS: u64 = 100_000_000;

/// A T the edge could not name in a fused camera's view (the fleet placed the camera; its
/// edge has no extrinsics) is the robot whose predicted discs project nearest, if nearer than
/// this mean distance (px) and at most half as near as the next: a prediction is good to a few
/// millimetres, a pixel at most.
pub const NAME_PX: f64 = 10.0;

/// One camera's view of one robot kept for a placement.
#[derive(Debug, Clone, PartialEq)]
pub struct KeptView {
    pub camera: String,
    /// Index into the designs given to [`CameraWatch::try_place`], when named.
    pub robot: Option<usize>,
    pub elements: [Centroid; 4],
}

/// What the fleet knows of one camera's placement.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraWatch {
    pub placement: CameraPlacement,
    /// The latest adjustment: camera to world pose and the covariance of (δω, δc) (rad²,
    /// rad·m, m²).
    pub estimate: Option<(IsometryMatrix3<f64>, Matrix6<f64>)>,
    residuals: VecDeque<f64>,
    last_residual_ns: Option<u64>,
    captures: VecDeque<Vec<KeptView>>,
    new_captures: usize,
}

impl CameraWatch {
    /// A camera placed by its file.
    pub fn given() -> Self {
        Self::with(CameraPlacement::Given)
    }

    /// A camera with intrinsics only.
    pub fn placing() -> Self {
        Self::with(CameraPlacement::Placing)
    }

    fn with(placement: CameraPlacement) -> Self {
        CameraWatch {
            placement,
            estimate: None,
            residuals: VecDeque::new(),
            last_residual_ns: None,
            captures: VecDeque::new(),
            new_captures: 0,
        }
    }

    pub fn is_fused(&self) -> bool {
        self.placement.is_fused()
    }

    /// The median of the recent residuals, px.
    pub fn residual_px(&self) -> Option<f64> {
        let mut r: Vec<f64> = self.residuals.iter().copied().collect();
        if r.is_empty() {
            return None;
        }
        r.sort_by(f64::total_cmp);
        Some(r[r.len() / 2])
    }

    /// Whether a residual should be measured at capture `stamp_ns`.
    pub fn wants_residual(&self, stamp_ns: u64) -> bool {
        self.is_fused()
            && self
                .last_residual_ns
                .is_none_or(|t| stamp_ns >= t.saturating_add(RESIDUAL_EVERY_NS))
    }

    /// Record one residual (px) at `stamp_ns`. Returns the median of the window once it is full
    /// and above [`MOVED_PX`]: the camera has moved, or the one it was measured against has
    /// (the caller marks one of them, [`CameraWatch::mark_moved`]).
    pub fn record_residual(&mut self, px: f64, stamp_ns: u64) -> Option<f64> {
        if !px.is_finite() {
            return None;
        }
        self.last_residual_ns = Some(stamp_ns);
        self.residuals.push_back(px);
        while self.residuals.len() > RESIDUAL_WINDOW {
            self.residuals.pop_front();
        }
        if self.residuals.len() < RESIDUAL_WINDOW {
            return None;
        }
        self.residual_px().filter(|m| *m > MOVED_PX)
    }

    /// The camera is `moved`: not fused, to be placed again.
    pub fn mark_moved(&mut self) {
        self.placement = CameraPlacement::Moved;
        self.estimate = None;
        self.captures.clear();
        self.new_captures = 0;
    }

    /// Forget the recent residuals: they were measured against a camera found moved.
    pub fn clear_residuals(&mut self) {
        self.residuals.clear();
    }

    /// Keep one capture's views for the placement (this camera's and the fused cameras' of
    /// the robots located then).
    pub fn keep_capture(&mut self, views: Vec<KeptView>) {
        if self.is_fused() {
            return;
        }
        self.captures.push_back(views);
        while self.captures.len() > MAX_PLACEMENT_CAPTURES {
            self.captures.pop_front();
        }
        self.new_captures += 1;
    }

    /// Whether enough captures came since the last adjustment.
    pub fn due(&self) -> bool {
        !self.is_fused() && self.new_captures >= PLACE_EVERY_CAPTURES
    }

    /// Adjust `camera` (this watch's) from the kept captures, the cameras of `fixed` (by name)
    /// held. Returns the pose to fuse it with once it is [`placed_well`], `None` while not yet.
    pub fn try_place(
        &mut self,
        camera: &Camera,
        fixed: &BTreeMap<String, Camera>,
        designs: &[BeaconDesign],
    ) -> Result<Option<IsometryMatrix3<f64>>, SelfcalError> {
        self.new_captures = 0;
        let mut start = camera.clone();
        start.camera_from_world = match (self.placement, &self.estimate) {
            (_, Some((pose, _))) => Some(*pose),
            (CameraPlacement::Moved, None) => camera.camera_from_world,
            _ => None,
        };
        let mut cameras = vec![start];
        let mut index: BTreeMap<&str, usize> = BTreeMap::new();
        index.insert(camera.name.as_str(), 0);
        let mut captures = Vec::with_capacity(self.captures.len());
        for (k, kept) in self.captures.iter().enumerate() {
            let mut views = Vec::with_capacity(kept.len());
            for v in kept {
                let c = match index.get(v.camera.as_str()) {
                    Some(&c) => c,
                    None => {
                        let Some(other) = fixed.get(&v.camera) else {
                            continue;
                        };
                        cameras.push(other.clone());
                        index.insert(v.camera.as_str(), cameras.len() - 1);
                        cameras.len() - 1
                    }
                };
                views.push(View {
                    camera: c,
                    robot: v.robot,
                    elements: v.elements,
                });
            }
            captures.push(Capture {
                label: format!("kept capture {k}"),
                views,
            });
        }
        let fixed_indices: Vec<usize> = (1..cameras.len()).collect();
        let adj = selfcal::adjust(&cameras, designs, &fixed_indices, &captures)?;
        let result = &adj.cameras[0];
        let (Some(pose), Some(cov)) = (result.camera.camera_from_world, result.covariance) else {
            return Ok(None);
        };
        self.estimate = Some((pose, cov));
        if result.views >= MIN_PLACEMENT_VIEWS && placed_well(&cov) {
            self.placement = CameraPlacement::Placed;
            self.captures.clear();
            self.residuals.clear();
            Ok(Some(pose))
        } else {
            Ok(None)
        }
    }

    /// The state's figures: centre (m), its σ (m) and the rotation's σ (degrees).
    pub fn figures(&self, camera: &Camera) -> Figures {
        let pose = match (self.is_fused(), &self.estimate) {
            (false, Some((p, _))) => Some(*p),
            _ => camera.camera_from_world,
        };
        let centre = pose.map(|p| (p.inverse() * Point3::origin()).coords.into());
        let sd = self.estimate.as_ref().map(|(_, c)| selfcal::camera_std(c));
        (
            centre,
            sd.map(|(_, centre)| centre.into()),
            sd.map(|(rotation, _)| rotation.map(f64::to_degrees).into()),
        )
    }
}

/// A camera's centre (m), its σ (m) and its rotation's σ (degrees), as the state shows them.
pub type Figures = (Option<[f64; 3]>, Option<[f64; 3]>, Option<[f64; 3]>);

/// Whether a placement's covariance (δω, δc) is as good as a survey's: see
/// [`PLACED_UNCERTAINTY_M`].
pub fn placed_well(cov: &Matrix6<f64>) -> bool {
    let (rotation, centre) = selfcal::camera_std(cov);
    centre.max() + WORKING_RANGE_M * rotation.max() <= PLACED_UNCERTAINTY_M
}
