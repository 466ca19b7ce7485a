//! The simulated camera: renders the 8-bit frames a camera would capture from ground-truth
//! poses (docs/DESIGN.md "Simulation").
//!
//! - [`render`]: the renderer core. Discs (beacon LEDs, calibration-target dots) are drawn as
//!   the exact image of 3D discs through the full camera model (perspective and plumb-bob
//!   distortion, supersampled by casting each subpixel sample's ray onto the disc's plane), with
//!   motion blur over the exposure, optical blur, ambient light and bright spots, shot and read
//!   noise, 8-bit quantisation and saturation.
//! - [`world`]: a scenario's cameras rendering the robots at given poses: occlusion by walls
//!   and the field of view, one trigger for all cameras.
//! - [`projected`]: what a camera's detector would report, projected from the truth with the
//!   detector's noise, without rendering (for scale).
//!
//! Frames and units: world metres (Z up), camera and pixels as OpenCV's (origin at the centre of
//! the top-left pixel); intensities are grey levels (0–255) of the 8-bit output.

pub mod projected;
pub mod render;
pub mod world;

pub use render::{
    Disc, RenderSettings, Signal, SimCamera, SimError, Spot, beacon_discs, render_frame,
    render_signal, target_discs,
};
pub use world::{
    RobotView, SimWorld, TRUTH_EXTRAPOLATE_NS, TRUTH_STALE_NS, TruthBoard, WorldError,
    render_settings, truth_at,
};
