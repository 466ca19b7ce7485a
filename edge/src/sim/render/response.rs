//! The pixel response: the Gaussian point-spread function integrated over a pixel, applied
//! to a disc's subpixel samples.

use statrs::function::erf::erf;

/// The Gaussian point-spread function is cut at this many sigmas (weight beyond: 3e-5).
const PSF_SIGMAS: f64 = 4.0;

/// The pixel response to a point: the Gaussian PSF integrated over a pixel's area,
/// `w(t) = Φ((t + ½)/σ) − Φ((t − ½)/σ)` for a point `t` pixels from the pixel's centre (a box
/// for σ = 0). It is applied to each subpixel sample *before* pixel integration, as optics
/// act before the sensor: blurring already-integrated pixels would keep the pixel-locking of
/// a sharp disc's centroid, which the real blur removes.
#[derive(Debug, Clone)]
pub(super) struct PixelResponse {
    /// Pixels of reach on either side of a sample's own pixel.
    pub(super) radius: usize,
    supersample: usize,
    /// `weights[s · (2·radius + 1) + m]`: weight given to the pixel `m − radius` away by a
    /// sample at the `s`-th subpixel position of its pixel; each row sums to 1.
    weights: Vec<f64>,
}

impl PixelResponse {
    pub(super) fn new(sigma_px: f64, supersample: usize) -> Self {
        let ss = supersample.max(1);
        if sigma_px <= 0.0 {
            return PixelResponse {
                radius: 0,
                supersample: ss,
                weights: vec![1.0; ss],
            };
        }
        let radius = (PSF_SIGMAS * sigma_px + 0.5).ceil() as usize;
        let taps = 2 * radius + 1;
        let cdf = |x: f64| 0.5 * (1.0 + erf(x / (sigma_px * std::f64::consts::SQRT_2)));
        let mut weights = Vec::with_capacity(ss * taps);
        for s in 0..ss {
            // The sample's offset from its pixel's centre.
            let offset = (s as f64 + 0.5) / ss as f64 - 0.5;
            let row: Vec<f64> = (0..taps)
                .map(|m| {
                    let t = offset - (m as f64 - radius as f64);
                    cdf(t + 0.5) - cdf(t - 0.5)
                })
                .collect();
            let sum: f64 = row.iter().sum();
            weights.extend(row.iter().map(|w| w / sum));
        }
        PixelResponse {
            radius,
            supersample: ss,
            weights,
        }
    }

    /// Filter a fine sample grid of `bw × bh` pixels (ss × ss samples each) into pixels,
    /// growing it by `radius` on every side. Returns the pixels and their width and height.
    pub(super) fn apply(&self, fine: &[f64], bw: usize, bh: usize) -> (Vec<f64>, usize, usize) {
        let (ss, r) = (self.supersample, self.radius);
        let taps = 2 * r + 1;
        let (fw, fh) = (bw * ss, bh * ss);
        let (ow, oh) = (bw + 2 * r, bh + 2 * r);
        // Along x: each fine row into ow pixel columns.
        let mut rows = vec![0.0f64; fh * ow];
        for fy in 0..fh {
            for fx in 0..fw {
                let v = fine.get(fy * fw + fx).copied().unwrap_or(0.0);
                if v == 0.0 {
                    continue;
                }
                let (i, s) = (fx / ss, fx % ss);
                for m in 0..taps {
                    let w = self.weights.get(s * taps + m).copied().unwrap_or(0.0);
                    if let Some(o) = rows.get_mut(fy * ow + i + m) {
                        *o += v * w;
                    }
                }
            }
        }
        // Along y: fine rows into oh pixel rows.
        let mut out = vec![0.0f64; oh * ow];
        for fy in 0..fh {
            let (j, s) = (fy / ss, fy % ss);
            for x in 0..ow {
                let v = rows.get(fy * ow + x).copied().unwrap_or(0.0);
                if v == 0.0 {
                    continue;
                }
                for m in 0..taps {
                    let w = self.weights.get(s * taps + m).copied().unwrap_or(0.0);
                    if let Some(o) = out.get_mut((j + m) * ow + x) {
                        *o += v * w;
                    }
                }
            }
        }
        (out, ow, oh)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn pixel_response_rows_sum_to_one_and_mirror_each_other() {
        for sigma in [0.0, 0.3, 0.6, 1.5] {
            let r = PixelResponse::new(sigma, 8);
            let taps = 2 * r.radius + 1;
            for s in 0..8 {
                let row = &r.weights[s * taps..(s + 1) * taps];
                assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                let mirror = &r.weights[(7 - s) * taps..(8 - s) * taps];
                for m in 0..taps {
                    assert!((row[m] - mirror[taps - 1 - m]).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn erf_matches_known_values() {
        assert!((erf(0.5) - 0.520_499_877_8).abs() < 2e-7);
        assert!((erf(-1.0) + 0.842_700_792_9).abs() < 2e-7);
    }
}
