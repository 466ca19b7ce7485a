//! A second look, at a lower threshold, around the discs that made no T.
//!
//! Near the beacon's range, seen at a grazing angle, a disc is a streak under a pixel wide
//! whose light stands only a few noise deviations above its background: one or two discs of
//! such a T cross the frame's threshold (six deviations, chosen so that noise alone makes no
//! blob in a whole frame), the others do not. Around each disc left over, and each single
//! pixel over the threshold, where a design's disc is at most [`MAX_FAINT_DISC_PX`] across at
//! the range its ray meets the beacon plane, the frame is thresholded again within the reach
//! of a T at [`FAINT_K_SIGMA`] deviations above the local background: over so few pixels
//! noise rarely crosses that, and what does must still make a T that passes the metric check
//! with the discs already found.

use nalgebra::Point2;
use schemas::beacon::BeaconRegistry;
use schemas::camera::Camera;
use schemas::messages::PixelWindow;

use super::blobs::{Background, BlobStats, Speck, Threshold, equivalent_diameter_px};
use super::frame::{FrameView, Sample};
use super::tee::{DISC_SIZE_FACTOR, range_to_plane};
use super::{DetectConfig, segment_window};

/// The second threshold, in noise deviations above a left-over disc's background.
pub const FAINT_K_SIGMA: f64 = 4.0;
/// Discs larger than this (pixels above the threshold) are near enough for their T's other
/// discs to cross the frame's threshold: they are not looked around.
pub const MAX_SEED_AREA_PX: u32 = 30;
/// At most this many left-over discs are looked around in one frame (in scan order), so that
/// a frame full of spots costs a bounded time.
pub const MAX_SEEDS: usize = 48;
/// At most this many specks (single pixels above the frame's threshold: a far disc whose
/// light falls mostly on one pixel, or a spot's fringe) are looked around in one frame.
pub const MAX_SPECK_SEEDS: usize = 32;
/// Only where a design's disc is at most this wide (px, f·d over the range to its plane) is
/// the second look taken: nearer, all four discs of a T cross the frame's threshold together,
/// and a lower threshold would find only a spot's fringes.
pub const MAX_FAINT_DISC_PX: f64 = 3.0;
/// The window around a disc reaches this many times the T's widest span seen at the disc's
/// range, plus [`WINDOW_MARGIN_PX`].
pub const REACH_SLACK: f64 = 1.3;
/// Pixels added all round the window, for the blur around a disc at its edge.
pub const WINDOW_MARGIN_PX: f64 = 4.0;
/// A blob of the second look whose centroid is within this (px) of a disc already found is
/// that disc.
pub const SAME_DISC_PX: f64 = 1.5;

/// Per design: the widest distance between two of its discs (m), its disc diameter (m) and
/// its height (m).
fn spans(registry: &BeaconRegistry) -> Vec<(f64, f64, f64)> {
    registry
        .designs
        .iter()
        .map(|d| {
            let mut span: f64 = 0.0;
            for a in &d.elements {
                for b in &d.elements {
                    span = span.max((a - b).norm());
                }
            }
            (span, d.element_diameter_m, d.height_m())
        })
        .collect()
}

/// Where the second look looks: a disc in no T, or a speck.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Seed {
    pub centre: Point2<f64>,
    /// Its size across, px (the equivalent diameter of its pixels above the threshold).
    pub diameter_px: f64,
    pub background: f64,
    pub noise_sigma: f64,
}

/// The seeds of the second look: the small discs in no T (at most [`MAX_SEEDS`], in scan
/// order), then the specks (at most [`MAX_SPECK_SEEDS`]).
pub(crate) fn seeds<'b>(discs: impl Iterator<Item = &'b BlobStats>, specks: &[Speck]) -> Vec<Seed> {
    let from_discs = discs
        .filter(|s| s.area_px <= MAX_SEED_AREA_PX)
        .take(MAX_SEEDS)
        .map(|b| Seed {
            centre: b.centroid,
            diameter_px: b.equivalent_diameter_px(),
            background: b.background,
            noise_sigma: b.noise_sigma,
        });
    let from_specks = specks.iter().take(MAX_SPECK_SEEDS).map(|s| Seed {
        centre: Point2::new(s.u as f64, s.v as f64),
        diameter_px: equivalent_diameter_px(1),
        background: s.background.level,
        noise_sigma: s.background.noise_sigma,
    });
    from_discs.chain(from_specks).collect()
}

/// The disc-like blobs that a threshold of [`FAINT_K_SIGMA`] finds around each of `seeds`
/// within `regions` (what was scanned), other than those at `known` (every disc already
/// found). `camera` must have a pose.
pub(crate) fn faint_blobs<T: Sample>(
    frame: &FrameView<'_, T>,
    seeds: &[Seed],
    known: &[Point2<f64>],
    regions: &[PixelWindow],
    registry: &BeaconRegistry,
    camera: &Camera,
    config: &DetectConfig,
) -> Vec<BlobStats> {
    let designs = spans(registry);
    let f = camera.intrinsics.fx.max(camera.intrinsics.fy);
    let mut found: Vec<BlobStats> = Vec::new();
    for seed in seeds {
        let Ok(ray) = camera.pixel_to_ray(seed.centre) else {
            continue;
        };
        // The T's reach at this range, for the designs whose disc this blob could be.
        let seen = seed.diameter_px;
        let reach = designs
            .iter()
            .filter_map(|&(span, diameter, height)| {
                let s = range_to_plane(&ray, height)?;
                let expected = f * diameter / s;
                (expected <= MAX_FAINT_DISC_PX
                    && seen <= expected * DISC_SIZE_FACTOR
                    && seen * DISC_SIZE_FACTOR >= expected)
                    .then_some(f * span / s)
            })
            .fold(None, |m: Option<f64>, r| Some(m.map_or(r, |m| m.max(r))));
        let Some(reach) = reach else {
            continue;
        };
        let reach = reach * REACH_SLACK + WINDOW_MARGIN_PX;
        let Some(region) = regions.iter().find(|r| inside(r, seed.centre)) else {
            continue;
        };
        let Some(window) = around(seed.centre, reach, region) else {
            continue;
        };
        let level = seed.background + FAINT_K_SIGMA * seed.noise_sigma;
        if !level.is_finite() || level < 0.0 {
            continue;
        }
        let mut second = config.clone();
        second.blobs.threshold = Threshold::Fixed(level.floor() as u32);
        let background = Background {
            level: seed.background,
            noise_sigma: seed.noise_sigma,
        };
        for b in segment_window(frame, &window, background, &second, None) {
            let new = |p: &Point2<f64>| (p - b.centroid).norm() > SAME_DISC_PX;
            if config.is_disc(&b) && known.iter().all(new) && found.iter().all(|o| new(&o.centroid))
            {
                found.push(b);
            }
        }
    }
    found
}

fn inside(w: &PixelWindow, p: Point2<f64>) -> bool {
    p.x >= w.u_min_px as f64
        && p.y >= w.v_min_px as f64
        && p.x < w.u_max_px as f64
        && p.y < w.v_max_px as f64
}

/// The square of half-side `reach` (px) about `p`, clipped to `region`.
fn around(p: Point2<f64>, reach: f64, region: &PixelWindow) -> Option<PixelWindow> {
    let clamp = |x: f64, lo: u32, hi: u32| x.clamp(lo as f64, hi as f64) as u32;
    let w = PixelWindow {
        u_min_px: clamp((p.x - reach).floor(), region.u_min_px, region.u_max_px),
        v_min_px: clamp((p.y - reach).floor(), region.v_min_px, region.v_max_px),
        u_max_px: clamp((p.x + reach).ceil() + 1.0, region.u_min_px, region.u_max_px),
        v_max_px: clamp((p.y + reach).ceil() + 1.0, region.v_min_px, region.v_max_px),
    };
    (w.u_min_px < w.u_max_px && w.v_min_px < w.v_max_px).then_some(w)
}
