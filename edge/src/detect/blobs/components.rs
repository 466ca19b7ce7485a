//! From pixels to components: the threshold level, the runs of samples above it (64 samples
//! at a time into a bit mask, dark chunks passed over), and their 8-connected components
//! (union-find on row runs).

use schemas::messages::PixelWindow;

use super::{Background, Threshold};
use crate::detect::frame::{FrameView, Sample};

/// A horizontal run of pixels of one row: columns `u0..u1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Run {
    pub v: u32,
    pub u0: u32,
    pub u1: u32,
}

/// The threshold grey level: pixels strictly above it are blob pixels.
pub fn threshold_level<T: Sample>(threshold: &Threshold, background: &Background) -> u32 {
    match *threshold {
        Threshold::Fixed(t) => t,
        Threshold::Auto {
            k_sigma,
            min_contrast_fraction,
        } => {
            let above =
                (k_sigma * background.noise_sigma).max(min_contrast_fraction * T::MAX as f64);
            (background.level + above).floor().clamp(0.0, T::MAX as f64) as u32
        }
    }
}

/// The threshold over a window: one grey level per square tile from the window's corner (a
/// ramp, a vignetted sensor), or one for the whole window.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Levels {
    u0: u32,
    v0: u32,
    /// A multiple of [`PRESCAN_CHUNK`], so that a chunk lies in one tile.
    tile_px: u32,
    cols: usize,
    /// The threshold level of each tile, row by row.
    levels: Vec<u32>,
    /// The background level each tile's threshold stands on.
    backgrounds: Vec<f64>,
}

impl Levels {
    /// One level for all of `window`, standing on `background`.
    pub fn uniform(window: &PixelWindow, level: u32, background: f64) -> Levels {
        Levels {
            u0: window.u_min_px,
            v0: window.v_min_px,
            tile_px: u32::MAX - (u32::MAX % PRESCAN_CHUNK as u32),
            cols: 1,
            levels: vec![level],
            backgrounds: vec![background],
        }
    }

    /// Each tile's threshold on its own background level (`backgrounds` row by row, `cols` to
    /// a row, tiles `tile_px` square from `window`'s corner). The noise is `background`'s,
    /// with the shot noise of a tile's light above `background`'s level added (variance
    /// `shot_noise_gain` per grey level): a tile under a lit patch is noisier than the dark
    /// window it was measured on, and its noise would pass a threshold set for the dark.
    pub fn tiled<T: Sample>(
        window: &PixelWindow,
        tile_px: u32,
        backgrounds: Vec<f64>,
        cols: usize,
        threshold: &Threshold,
        background: &Background,
        shot_noise_gain: f64,
    ) -> Levels {
        debug_assert!(tile_px.is_multiple_of(PRESCAN_CHUNK as u32));
        let levels = backgrounds
            .iter()
            .map(|&level| {
                threshold_level::<T>(threshold, &background.lit_to(level, shot_noise_gain))
            })
            .collect();
        Levels {
            u0: window.u_min_px,
            v0: window.v_min_px,
            tile_px,
            cols: cols.max(1),
            levels,
            backgrounds,
        }
    }

    fn index(&self, u: u32, v: u32) -> usize {
        self.row_start(v) + self.column(u)
    }

    /// The index of the first tile of the tile row holding row `v`.
    fn row_start(&self, v: u32) -> usize {
        let rows = self.levels.len().div_ceil(self.cols);
        let r = ((v.saturating_sub(self.v0) / self.tile_px) as usize).min(rows.max(1) - 1);
        r * self.cols
    }

    /// The tile column holding column `u`.
    fn column(&self, u: u32) -> usize {
        ((u.saturating_sub(self.u0) / self.tile_px) as usize).min(self.cols - 1)
    }

    /// The thresholds of the tile row holding row `v`, a tile column each.
    fn row_levels(&self, v: u32) -> &[u32] {
        let start = self.row_start(v);
        &self.levels[start..start + self.cols]
    }

    /// The threshold at pixel (u, v).
    pub fn at(&self, u: u32, v: u32) -> u32 {
        self.levels[self.index(u, v)]
    }

    /// The background level under pixel (u, v).
    pub fn background_at(&self, u: u32, v: u32) -> f64 {
        self.backgrounds[self.index(u, v)]
    }
}

/// Samples compared at once: one bit each of a mask, a tile's width (a chunk lies in one
/// tile).
const PRESCAN_CHUNK: usize = 64;

/// Runs of samples above `level` in `window`, row by row, columns increasing.
pub(crate) fn threshold_runs<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
    level: u32,
) -> Vec<Run> {
    threshold_runs_by(frame, window, &Levels::uniform(window, level, 0.0))
}

/// Runs of samples above the local level of `levels` in `window`, row by row, columns
/// increasing. A run ends where its tile's level does not hold the next sample.
///
/// Most of a frame is dark: a row is read 64 samples at a time, a vector at a time; a chunk
/// whose largest sample is at or below its tile's level is passed over, the others are
/// compared into a bit mask whose runs of set bits are the runs.
pub(crate) fn threshold_runs_by<T: Sample>(
    frame: &FrameView<'_, T>,
    window: &PixelWindow,
    levels: &Levels,
) -> Vec<Run> {
    let mut runs = Vec::new();
    let (u_min, u_max) = (window.u_min_px as usize, window.u_max_px as usize);
    if u_max <= u_min {
        return runs;
    }
    // The row is taken a tile column at a time (the window starts at a tile's edge, or has one
    // level), each at its level.
    let tile_w = (levels.tile_px as usize).min(u_max - u_min);
    let first_column = levels.column(window.u_min_px);
    for v in window.v_min_px..window.v_max_px {
        let row = &frame.row(v)[u_min..u_max];
        let row_levels = levels.row_levels(v);
        let mut base = 0;
        let mut open: Option<usize> = None;
        for (t, segment) in row.chunks(tile_w).enumerate() {
            let level = row_levels[(first_column + t).min(row_levels.len() - 1)];
            for chunk in segment.chunks(PRESCAN_CHUNK) {
                if open.is_none() && T::max_of(chunk) <= level {
                    base += chunk.len();
                    continue;
                }
                let mask = T::mask_above(chunk, level);
                runs_of_mask(mask, chunk.len(), base, &mut open, |start, end| {
                    runs.push(Run {
                        v,
                        u0: (u_min + start) as u32,
                        u1: (u_min + end) as u32,
                    })
                });
                base += chunk.len();
            }
        }
        if let Some(start) = open {
            runs.push(Run {
                v,
                u0: (u_min + start) as u32,
                u1: u_max as u32,
            });
        }
    }
    runs
}

/// The runs of set bits of `mask`, `len` (at most 64) samples from column `base`: each run
/// that ends in it is emitted as (start, end), a run still open at its end is left in `open`
/// (a run open before it starts at `open`'s column).
#[inline]
fn runs_of_mask(
    mask: u64,
    len: usize,
    base: usize,
    open: &mut Option<usize>,
    mut emit: impl FnMut(usize, usize),
) {
    debug_assert!(len <= 64 && (len == 64 || mask >> len == 0));
    let mut i = 0;
    while i < len {
        let rest = mask >> i;
        match *open {
            None => {
                if rest == 0 {
                    return;
                }
                i += rest.trailing_zeros() as usize;
                *open = Some(base + i);
            }
            Some(start) => {
                // The bits past `len` are clear, so the run of ones ends by `len` (64 when
                // every bit is set).
                i += (!rest).trailing_zeros() as usize;
                if i >= len {
                    return;
                }
                emit(start, base + i);
                *open = None;
            }
        }
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Group runs (sorted by row, then column) into 8-connected components.
pub(crate) fn components(runs: &[Run]) -> Vec<Vec<Run>> {
    let n = runs.len();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let (mut prev_start, mut prev_end) = (0usize, 0usize);
    let mut i = 0;
    while i < n {
        let v = runs[i].v;
        let cur_start = i;
        while i < n && runs[i].v == v {
            i += 1;
        }
        let cur_end = i;
        if prev_end > prev_start && runs[prev_start].v + 1 == v {
            let mut k0 = prev_start;
            for j in cur_start..cur_end {
                let cur = runs[j];
                while k0 < prev_end && runs[k0].u1 < cur.u0 {
                    k0 += 1;
                }
                let mut k = k0;
                while k < prev_end && runs[k].u0 <= cur.u1 {
                    let (a, b) = (find(&mut parent, k as u32), find(&mut parent, j as u32));
                    if a != b {
                        parent[a.max(b) as usize] = a.min(b);
                    }
                    k += 1;
                }
            }
        }
        prev_start = cur_start;
        prev_end = cur_end;
    }
    let mut index_of_root = vec![u32::MAX; n];
    let mut out: Vec<Vec<Run>> = Vec::new();
    for (j, run) in runs.iter().enumerate() {
        let r = find(&mut parent, j as u32) as usize;
        if index_of_root[r] == u32::MAX {
            index_of_root[r] = out.len() as u32;
            out.push(Vec::new());
        }
        out[index_of_root[r] as usize].push(*run);
    }
    out
}

pub(super) fn area_of(runs: &[Run]) -> u32 {
    runs.iter().map(|r| r.u1 - r.u0).sum()
}

/// The bounding box (half-open) of a component's runs and its area, px; `None` for no runs.
pub(super) fn extent(runs: &[Run]) -> Option<(PixelWindow, u32)> {
    let first = runs.first()?;
    let mut b = PixelWindow {
        u_min_px: first.u0,
        v_min_px: first.v,
        u_max_px: first.u1,
        v_max_px: first.v + 1,
    };
    for r in runs {
        b.u_min_px = b.u_min_px.min(r.u0);
        b.u_max_px = b.u_max_px.max(r.u1);
        b.v_min_px = b.v_min_px.min(r.v);
        b.v_max_px = b.v_max_px.max(r.v + 1);
    }
    Some((b, area_of(runs)))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::detect::blobs::tests::frame_with;

    #[test]
    fn runs_join_diagonally_into_one_component() {
        // An X of five pixels: 8-connected, one blob; and a separate pixel far away.
        let px = [
            (5, 5, 200),
            (6, 6, 200),
            (7, 7, 200),
            (7, 5, 200),
            (5, 7, 200),
            (20, 3, 200),
        ];
        let d = frame_with(40, 12, &px);
        let f = FrameView::new(40, 12, &d).unwrap();
        let runs = threshold_runs(&f, &f.full_window(), 100);
        let comps = components(&runs);
        assert_eq!(comps.len(), 2);
        let sizes: Vec<u32> = comps
            .iter()
            .map(|c| c.iter().map(|r| r.u1 - r.u0).sum())
            .collect();
        assert!(sizes.contains(&5) && sizes.contains(&1), "{sizes:?}");
    }

    #[test]
    fn u_shape_merges_two_branches() {
        let mut px = vec![];
        for v in 2..8 {
            px.push((3, v, 200));
            px.push((8, v, 200));
        }
        for u in 3..=8 {
            px.push((u, 8, 200));
        }
        let d = frame_with(12, 10, &px);
        let f = FrameView::new(12, 10, &d).unwrap();
        let comps = components(&threshold_runs(&f, &f.full_window(), 100));
        assert_eq!(comps.len(), 1);
    }

    /// The runs of `window` found pixel by pixel, each against its own tile's level.
    fn runs_one_by_one<T: Sample>(
        frame: &FrameView<'_, T>,
        window: &PixelWindow,
        levels: &Levels,
    ) -> Vec<Run> {
        let mut runs = Vec::new();
        for v in window.v_min_px..window.v_max_px {
            let mut open = None;
            for u in window.u_min_px..window.u_max_px {
                let on = frame.row(v)[u as usize].value() > levels.at(u, v);
                match (on, open) {
                    (true, None) => open = Some(u),
                    (false, Some(u0)) => {
                        runs.push(Run { v, u0, u1: u });
                        open = None;
                    }
                    _ => {}
                }
            }
            if let Some(u0) = open {
                runs.push(Run {
                    v,
                    u0,
                    u1: window.u_max_px,
                });
            }
        }
        runs
    }

    /// Random frames of sparse light and of noise about the levels (8- and 16-bit, widths
    /// that are and are not multiples of 64), tiled and uniform levels, windows from the tiles'
    /// corner or anywhere for one level: the masks give the runs a sample-by-sample scan gives.
    #[test]
    fn runs_by_mask_are_the_runs_sample_by_sample() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(19);
        fn check<T: Sample + Copy>(
            data: &[T],
            w: u32,
            h: u32,
            levels_of: &dyn Fn(&PixelWindow) -> Levels,
            window: PixelWindow,
        ) {
            let f = FrameView::new(w, h, data).unwrap();
            let levels = levels_of(&window);
            assert_eq!(
                threshold_runs_by(&f, &window, &levels),
                runs_one_by_one(&f, &window, &levels),
                "{w}×{h}, window {window:?}"
            );
        }
        for case in 0..60 {
            let w: u32 = [64, 100, 192, 257, 768][case % 5];
            let h: u32 = rng.random_range(1..40);
            let dense = case % 3 == 0;
            let light = |rng: &mut rand_chacha::ChaCha8Rng, max: u32| -> u32 {
                if dense {
                    rng.random_range(max / 2 - 20..max / 2 + 20)
                } else if rng.random_bool(0.03) {
                    rng.random_range(0..=max)
                } else {
                    rng.random_range(0..10)
                }
            };
            let n = (w * h) as usize;
            let bytes: Vec<u8> = (0..n).map(|_| light(&mut rng, 255) as u8).collect();
            let words: Vec<u16> = (0..n)
                .map(|_| (light(&mut rng, 255) as u16) << 8 | rng.random_range(0..256))
                .collect();
            let cols = w.div_ceil(64) as usize;
            let tiles = cols * h.div_ceil(64) as usize;
            let backgrounds: Vec<f64> = (0..tiles).map(|_| rng.random_range(90.0..160.0)).collect();
            let fixed = rng.random_range(100..160);
            let whole = PixelWindow {
                u_min_px: 0,
                v_min_px: 0,
                u_max_px: w,
                v_max_px: h,
            };
            let (u0, u1) = (rng.random_range(0..w), rng.random_range(0..w));
            let part = PixelWindow {
                u_min_px: u0.min(u1),
                v_min_px: 0,
                u_max_px: u0.max(u1) + 1,
                v_max_px: h,
            };
            // Each tile's level is its background's: no margin above it.
            let on_background = Threshold::Auto {
                k_sigma: 0.0,
                min_contrast_fraction: 0.0,
            };
            let noise = Background {
                level: 0.0,
                noise_sigma: 1.0,
            };
            let tiled = |win: &PixelWindow, scale: f64| {
                let scaled = backgrounds.iter().map(|b| b * scale).collect();
                Levels::tiled::<u16>(win, 64, scaled, cols, &on_background, &noise, 0.0)
            };
            let tiled_u8 = |win: &PixelWindow| tiled(win, 1.0);
            let tiled_u16 = |win: &PixelWindow| tiled(win, 256.0);
            let uniform_u8 = |win: &PixelWindow| Levels::uniform(win, fixed, 0.0);
            let uniform_u16 = |win: &PixelWindow| Levels::uniform(win, fixed << 8, 0.0);
            check(&bytes, w, h, &tiled_u8, whole);
            check(&words, w, h, &tiled_u16, whole);
            check(&bytes, w, h, &uniform_u8, part);
            check(&words, w, h, &uniform_u16, part);
        }
    }

    #[test]
    fn prescan_finds_runs_across_chunk_boundaries_and_row_ends() {
        let w = 100;
        let px: Vec<_> = (28..40)
            .map(|u| (u, 1, 255))
            .chain([(99, 2, 255)])
            .collect();
        let d = frame_with(w, 4, &px);
        let f = FrameView::new(w, 4, &d).unwrap();
        let runs = threshold_runs(&f, &f.full_window(), 100);
        assert_eq!(
            runs,
            vec![
                Run {
                    v: 1,
                    u0: 28,
                    u1: 40
                },
                Run {
                    v: 2,
                    u0: 99,
                    u1: 100
                }
            ]
        );
    }
}
