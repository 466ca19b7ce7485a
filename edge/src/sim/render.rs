//! The renderer core: the frame a camera captures of a set of luminous discs.
//!
//! A [`Disc`] is a flat luminous disc in the world (a beacon LED, a target dot). Its image is
//! computed exactly through the camera model: every pixel of the disc's footprint is split into
//! `supersample × supersample` samples; each sample point is undistorted to its ray (eq. 3, via
//! the camera's own `pixel_to_normalized`, interpolated bilinearly between pixel corners, where
//! the undistortion map is linear to better than 1e-3 px), the ray is intersected with the
//! disc's plane and the sample counts when the intersection lies within the disc's radius.
//! Perspective, foreshortening and distortion are therefore exact to the sampling.
//!
//! Then, in this order (the physical order of a CCD camera):
//! 1. **Motion blur**: the disc is sampled at several instants over the exposure (the exposure
//!    is centred on the capture time; `Disc::centre_world` is the position at that time, and it
//!    moves with `velocity_world`), enough that it moves ≤ [`MOTION_STEP_PX`] between instants.
//! 2. **Brightness**: a fully covered pixel reads `radiance · cos(θ)^beam_exponent` grey levels
//!    above the background, θ the angle between the disc's normal and the direction to the
//!    camera. Radiance does not fall with distance (radiance is invariant along a ray); the
//!    disc's *flux* falls as 1/d² because its footprint shrinks, so a small, blurred disc's peak
//!    falls with distance exactly as a real LED's does. A disc seen from behind is invisible.
//! 3. **Optical blur**: a Gaussian point-spread function of `blur_sigma_px`, integrated over
//!    each pixel (so a small σ is still exact and unbiased).
//! 4. **Background**: `ambient` grey levels everywhere plus [`Spot`]s (windows, lamps,
//!    reflections on the floor), soft luminous patches in the world.
//! 5. **Noise and quantisation**: shot noise of variance `shot_noise_gain · signal` (gain in
//!    grey levels per electron) plus read noise `read_noise_sigma`, then rounding to 8 bits,
//!    clipped at `saturation` (and at 255).
//!
//! Cost: only each disc's footprint (plus the blur margin) is sampled; the background and its
//! noise σ are computed once per camera ([`SimCamera`]). A frame is then one pass over the
//! pixels (background + σ·z, rounded) plus a second look at the few pixels the discs touch;
//! the full-frame float signal is built only when asked for ([`SimCamera::signal`]).
//!
//! Noise: the z values are read in order from one shared buffer of 2²² N(0, 1) samples, from
//! a random offset with a random sign per frame (`noise::NoiseStream`); BENCHMARKS.md ("Render
//! speed") says what that costs and what independence it keeps.
//!
//! Note on centroids: the image of a disc's centre is not exactly the centroid of the disc's
//! image (perspective foreshortens the far half). At the paper's distances the difference is a
//! few thousandths of a pixel; `edge/tests/sim_render.rs` measures it.
//!
//! The code, by subject: `settings` (what the camera and lighting are), `camera` (a
//! [`SimCamera`]: its background and the frame it renders), `projection` (from the camera's
//! frame to pixels), `disc` (one disc's supersampled, blurred image), `response` (the optical
//! blur over a pixel), `noise` (the noise buffer, shot and read noise, quantisation).

mod camera;
mod disc;
mod noise;
mod projection;
mod response;
mod settings;

use image::GrayImage;
use nalgebra::{IsometryMatrix3, Point3, UnitVector3, Vector3};
use schemas::beacon::BeaconDesign;
use schemas::camera::{Camera, CameraError};
use schemas::geometry::Pose2;
use schemas::target::Pattern;

pub use camera::SimCamera;
pub use disc::{MAX_TIME_SAMPLES, MOTION_STEP_PX};
pub use noise::quantise;
pub use settings::RenderSettings;

/// A flat luminous disc in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Centre at the capture time (the middle of the exposure), world frame, metres.
    pub centre_world: Point3<f64>,
    /// The side that emits: the disc is visible only from where this normal points.
    pub normal_world: UnitVector3<f64>,
    pub diameter_m: f64,
    /// Grey levels above the background of a pixel fully covered by the disc, seen face-on.
    pub radiance: f64,
    /// Radiance falls as cos(θ)^beam_exponent off the normal: 0 is a Lambertian emitter, larger
    /// values a narrower LED beam.
    pub beam_exponent: f64,
    /// Velocity in the world, m/s (motion blur over the exposure).
    pub velocity_world: Vector3<f64>,
}

/// A soft bright patch in the world: a window, a lamp, a reflection on the floor. Its radiance
/// is `level · exp(−ρ²/2r²)` at distance ρ from its centre in its plane; it is seen from both
/// sides (a window is bright from the room; a floor reflection from above).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spot {
    pub centre_world: Point3<f64>,
    pub normal_world: UnitVector3<f64>,
    /// Gaussian radius r, metres.
    pub radius_m: f64,
    /// Grey levels above ambient at the spot's centre.
    pub level: f64,
}

/// Errors of the simulated camera.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("camera {camera}: {source}")]
    Camera {
        camera: String,
        #[source]
        source: CameraError,
    },
    #[error("render setting `{field}` {reason}")]
    Setting { field: &'static str, reason: String },
    #[error("disc {index}: {reason}")]
    Disc { index: usize, reason: String },
}

/// The noise-free expected signal of a frame, grey levels per pixel (row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    pub width: u32,
    pub height: u32,
    pub data: Vec<f32>,
}

impl Signal {
    /// The value at pixel (x, y), or `None` outside the image.
    pub fn get(&self, x: u32, y: u32) -> Option<f32> {
        if x < self.width && y < self.height {
            self.data
                .get(y as usize * self.width as usize + x as usize)
                .copied()
        } else {
            None
        }
    }
}

/// The noise-free signal of `discs` seen by `camera`.
pub fn render_signal(
    camera: &Camera,
    discs: &[Disc],
    settings: &RenderSettings,
) -> Result<Signal, SimError> {
    SimCamera::new(camera, settings)?.signal(discs)
}

/// The 8-bit frame `camera` captures of `discs` (seeded noise). For many frames of one camera,
/// build a [`SimCamera`] once instead: it caches the background.
pub fn render_frame(
    camera: &Camera,
    discs: &[Disc],
    settings: &RenderSettings,
    seed: u64,
) -> Result<GrayImage, SimError> {
    SimCamera::new(camera, settings)?.render(discs, seed)
}

/// Radiance of a beacon LED seen face-on, grey levels (our choice; the paper gives no
/// figure): bright enough that a 2 cm disc seen from a camera 2.3 m above it at 5 m (one
/// foreshortened pixel or two across, its light dimmed to cos θ ≈ 0.45 by the beam) still
/// saturates its brightest pixel, and at the paper's 8 m limit still peaks 50 grey levels
/// over the ambient, 13σ of the default noise (measured: `edge/tests/sim_render.rs`).
pub const BEACON_RADIANCE: f64 = 1200.0;
/// Beam exponent of a beacon LED (radiance ∝ cos^1 θ: intensity ∝ cos² θ, half power at 45°,
/// a typical wide-angle IR LED; our choice, the paper does not say).
pub const BEACON_BEAM_EXPONENT: f64 = 1.0;

/// The four discs of a robot's beacon (A, B, C, D) at a pose, facing up, moving with the
/// robot's forward speed `v_mps` and turn rate `omega_rad_s` (each element's own velocity,
/// v + ω × r, for motion blur).
pub fn beacon_discs(
    design: &BeaconDesign,
    pose: &Pose2,
    v_mps: f64,
    omega_rad_s: f64,
    radiance: f64,
) -> [Disc; 4] {
    let (s, c) = pose.yaw_rad.sin_cos();
    let forward = Vector3::new(c * v_mps, s * v_mps, 0.0);
    design.elements.map(|e| {
        let r = Vector3::new(c * e.x - s * e.y, s * e.x + c * e.y, e.z);
        Disc {
            centre_world: Point3::new(pose.x_m + r.x, pose.y_m + r.y, r.z),
            normal_world: Vector3::z_axis(),
            diameter_m: design.element_diameter_m,
            radiance,
            beam_exponent: BEACON_BEAM_EXPONENT,
            velocity_world: forward + Vector3::new(-omega_rad_s * r.y, omega_rad_s * r.x, 0.0),
        }
    })
}

/// The dots of a calibration target placed in the world (static). The dots emit towards −z of
/// the target frame: a camera that sees the pattern's x axis to the right and its y axis
/// down (OpenCV's view of a calibration target) looks along +z at them.
pub fn target_discs(
    pattern: &Pattern,
    world_from_target: &IsometryMatrix3<f64>,
    radiance: f64,
) -> Vec<Disc> {
    let normal = UnitVector3::new_normalize(world_from_target.rotation * -Vector3::z());
    pattern
        .points()
        .iter()
        .map(|p| Disc {
            centre_world: world_from_target * p,
            normal_world: normal,
            diameter_m: pattern.dot_diameter_m,
            radiance,
            beam_exponent: 0.0,
            velocity_world: Vector3::zeros(),
        })
        .collect()
}
