//! Splitting a blob that is not one disc: thresholding it again at half its height parts discs
//! merged by blur, or cuts a disc off the bright patch it stands on.

use schemas::messages::PixelWindow;

use super::{
    Background, BlobConfig, BlobStats, MeasureContext, area_of, components, measure_components,
    threshold_runs,
};
use crate::detect::frame::{FrameView, Sample};

/// The grey level [`SPLIT_LEVEL_FRACTION`] of the way from `background` to `peak`.
pub(super) fn half_height_level<T: Sample>(background: f64, peak: f64) -> u32 {
    let level = background + SPLIT_LEVEL_FRACTION * (peak - background);
    level.floor().clamp(0.0, T::MAX as f64) as u32
}

/// Fraction of the way from a blob's local background to its peak at which a blob that is not
/// a disc is thresholded again to split it: two blurred discs closer than their blur merge at
/// the low global threshold but are separate at half their height.
pub const SPLIT_LEVEL_FRACTION: f64 = 0.5;

/// Threshold `blob`'s box again at [`SPLIT_LEVEL_FRACTION`] of its height and measure the parts
/// (each knowing its neighbours, edges judged against `window`): several discs merged by blur,
/// or one disc cut off the bright patch it stands on. Empty if that gives the blob back or
/// fewer than `min_parts` pieces (before they are measured).
pub fn split_blob<T: Sample>(
    frame: &FrameView<'_, T>,
    blob: &BlobStats,
    window: &PixelWindow,
    background: Background,
    config: &BlobConfig,
    min_parts: usize,
) -> Vec<BlobStats> {
    let level = half_height_level::<T>(blob.background, blob.peak);
    let runs = threshold_runs(frame, &blob.bbox, level);
    let comps = components(&runs);
    // Fewer parts than asked for, or one part that is the whole blob again: nothing to split.
    // One smaller part: a disc standing on a bright patch, cut off the patch.
    if comps.len() < min_parts.max(1) || (comps.len() == 1 && area_of(&comps[0]) >= blob.area_px) {
        return Vec::new();
    }
    let ctx = MeasureContext {
        window,
        background,
        level,
        window_background: None,
    };
    // Cut at half height, a small disc split from its neighbour keeps fewer pixels than the
    // smallest blob of the full threshold.
    let parts = BlobConfig {
        min_area_px: (config.min_area_px / 2).max(1),
        ..*config
    };
    measure_components(frame, &comps, &ctx, &parts)
}
