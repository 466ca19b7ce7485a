//! A sensor's noise from flat fields (photon transfer, as EMVA 1288 measures it): the read
//! noise and the shot-noise gain that the detector's centroid covariances need
//! (`--shot-noise-gain`, docs/DESIGN.md "Pipeline" step 1).
//!
//! The model is the simulator's and the detector's: a pixel of mean grey level μ above the
//! black level has variance σ_r² + g·μ (grey levels²), σ_r the read noise, g the shot-noise gain
//! in grey levels per electron, plus 1/12 for the 8-bit quantisation. Two frames of one exposure
//! cancel the scene and the fixed pattern (vignetting, dust, pixel gains): half the variance of
//! their difference is the temporal noise at their mean. A line through those points over
//! several exposures gives g (its slope) and σ_r (its intercept).

/// One pair of flats: the mean grey level and the temporal variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairStats {
    pub mean: f64,
    pub variance: f64,
    /// Pixels at 0 or 255 in either frame: clipped, they would understate the variance.
    pub clipped_fraction: f64,
}

/// What photon transfer gives.
#[derive(Debug, Clone, PartialEq)]
pub struct PhotonTransfer {
    /// Grey levels per electron (the slope), and its standard error.
    pub gain: f64,
    pub gain_sd: f64,
    /// Read noise, grey levels (1σ), with the quantisation's 1/12 taken out, and its standard
    /// error.
    pub read_noise: f64,
    pub read_noise_sd: f64,
    /// The pairs used, by index, and the ones left out (clipped).
    pub used: Vec<usize>,
    pub clipped: Vec<usize>,
}

/// At most this fraction of clipped pixels in a pair it is used with.
pub const MAX_CLIPPED_FRACTION: f64 = 1e-3;
/// The pairs used must span at least this ratio of means (a line through one exposure is none).
pub const MIN_MEAN_RATIO: f64 = 2.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NoiseError {
    #[error("pair {pair}: the frames hold {a} and {b} pixels: flats of one camera have one size")]
    SizeMismatch { pair: usize, a: usize, b: usize },
    #[error("pair {pair}: the frames are empty")]
    Empty { pair: usize },
    #[error(
        "{usable} pair(s) of flats without clipping, at means {means}: photon transfer needs 3 or \
         more exposures whose means span a ratio of {MIN_MEAN_RATIO} or more"
    )]
    TooFewExposures { usable: usize, means: String },
    #[error("the fit is not a sensor's: gain {gain:.4}, intercept {intercept:.3} grey levels²")]
    NotASensor { gain: f64, intercept: f64 },
}

/// Mean and temporal variance of two flats of one exposure, `black_level` subtracted from the
/// mean.
pub fn pair_stats(
    pair: usize,
    a: &[u8],
    b: &[u8],
    black_level: f64,
) -> Result<PairStats, NoiseError> {
    if a.len() != b.len() {
        return Err(NoiseError::SizeMismatch {
            pair,
            a: a.len(),
            b: b.len(),
        });
    }
    if a.is_empty() {
        return Err(NoiseError::Empty { pair });
    }
    let (mut sum, mut diff_sum, mut diff_sq, mut clipped) = (0u64, 0i64, 0u64, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        sum += u64::from(x) + u64::from(y);
        let d = i64::from(x) - i64::from(y);
        diff_sum += d;
        diff_sq += d.unsigned_abs() * d.unsigned_abs();
        if x == 0 || x == 255 || y == 0 || y == 255 {
            clipped += 1;
        }
    }
    let n = a.len() as f64;
    let mean_diff = diff_sum as f64 / n;
    // Half the variance of the difference (its mean taken out: the two exposures may differ by
    // a flicker of the light).
    let var_diff = (diff_sq as f64 / n - mean_diff * mean_diff) * n / (n - 1.0).max(1.0);
    Ok(PairStats {
        mean: sum as f64 / (2.0 * n) - black_level,
        variance: var_diff / 2.0,
        clipped_fraction: clipped as f64 / n,
    })
}

/// The line through the pairs' (mean, variance): gain and read noise with their standard errors.
pub fn photon_transfer(pairs: &[PairStats]) -> Result<PhotonTransfer, NoiseError> {
    let (used, clipped): (Vec<usize>, Vec<usize>) =
        (0..pairs.len()).partition(|&i| pairs[i].clipped_fraction <= MAX_CLIPPED_FRACTION);
    let pts: Vec<PairStats> = used.iter().map(|&i| pairs[i]).collect();
    let (lo, hi) = pts.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| {
        (lo.min(p.mean), hi.max(p.mean))
    });
    if pts.len() < 3 || !(lo > 0.0 && hi / lo >= MIN_MEAN_RATIO) {
        let means = pts
            .iter()
            .map(|p| format!("{:.1}", p.mean))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(NoiseError::TooFewExposures {
            usable: pts.len(),
            means: if means.is_empty() { "-".into() } else { means },
        });
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.mean).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.variance).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.mean - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.mean - mx) * (p.variance - my)).sum();
    let gain = sxy / sxx;
    let intercept = my - gain * mx;
    let residual: f64 = pts
        .iter()
        .map(|p| (p.variance - intercept - gain * p.mean).powi(2))
        .sum::<f64>()
        / (n - 2.0);
    let gain_sd = (residual / sxx).sqrt();
    let intercept_sd = (residual * (1.0 / n + mx * mx / sxx)).sqrt();
    let read_var = intercept - 1.0 / 12.0;
    if !(gain.is_finite() && gain > 0.0 && intercept.is_finite()) {
        return Err(NoiseError::NotASensor { gain, intercept });
    }
    let read_noise = read_var.max(0.0).sqrt();
    // d√v/dv = 1/(2√v); a read noise at the quantisation's floor has the intercept's spread.
    let read_noise_sd = if read_noise > 0.0 {
        intercept_sd / (2.0 * read_noise)
    } else {
        intercept_sd.sqrt()
    };
    Ok(PhotonTransfer {
        gain,
        gain_sd,
        read_noise,
        read_noise_sd,
        used,
        clipped,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn a_pair_s_variance_is_half_its_difference_s() {
        // b = a + 2 on every second pixel: the difference is 0, −2, 0, −2, ...: variance 1
        // (unbiased over 4 pixels: 4/3), half of it 2/3.
        let a = [10u8, 10, 20, 20];
        let b = [10u8, 12, 20, 22];
        let s = pair_stats(0, &a, &b, 0.0).unwrap();
        assert!((s.mean - 15.5).abs() < 1e-12);
        assert!((s.variance - 2.0 / 3.0).abs() < 1e-12, "{s:?}");
        assert_eq!(s.clipped_fraction, 0.0);
        assert!(matches!(
            pair_stats(1, &a, &b[..3], 0.0),
            Err(NoiseError::SizeMismatch { pair: 1, .. })
        ));
    }

    #[test]
    fn the_line_through_exact_points_is_the_sensor() {
        let (g, r) = (0.4, 2.0);
        let pairs: Vec<PairStats> = [20.0, 60.0, 120.0, 200.0]
            .iter()
            .map(|&m| PairStats {
                mean: m,
                variance: r * r + 1.0 / 12.0 + g * m,
                clipped_fraction: 0.0,
            })
            .collect();
        let p = photon_transfer(&pairs).unwrap();
        assert!(
            (p.gain - g).abs() < 1e-12 && (p.read_noise - r).abs() < 1e-12,
            "{p:?}"
        );
    }

    #[test]
    fn clipped_pairs_are_left_out_and_one_exposure_is_not_enough() {
        let at = |mean: f64, clipped_fraction: f64| PairStats {
            mean,
            variance: 2.0 + 0.3 * mean,
            clipped_fraction,
        };
        let p = photon_transfer(&[at(20.0, 0.0), at(60.0, 0.0), at(120.0, 0.0), at(250.0, 0.4)])
            .unwrap();
        assert_eq!((p.used, p.clipped), (vec![0, 1, 2], vec![3]));
        let e = photon_transfer(&[at(50.0, 0.0), at(55.0, 0.0), at(60.0, 0.0)]).unwrap_err();
        assert!(e.to_string().contains("span a ratio"), "{e}");
        let e = photon_transfer(&[]).unwrap_err();
        assert!(e.to_string().contains("0 pair(s)"), "{e}");
    }
}
