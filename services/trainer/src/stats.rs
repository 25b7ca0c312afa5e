//! The statistics every evaluation reports: means with their spread, paired
//! effects with a t confidence interval (over seeds, or over common
//! episodes), and the Wilson interval of a rate.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};

/// The confidence level of every interval.
pub const CONFIDENCE: f64 = 0.95;

/// The power a minimum detectable effect is stated at.
pub const POWER: f64 = 0.8;

/// Mean and sample standard deviation (0 for one value; NaN for none).
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// A paired effect: the differences `a − b` of paired measurements (seeds,
/// or episodes on common layouts and human draws), their mean and its
/// two-sided t interval.
#[derive(Debug, Clone, Serialize)]
pub struct Effect {
    /// The pairs' differences.
    pub differences: Vec<f64>,
    /// Their mean.
    pub mean: f64,
    /// Lower end of the interval (NaN with fewer than two seeds).
    pub low: f64,
    /// Upper end.
    pub high: f64,
    /// The minimum detectable effect: the smallest true mean difference
    /// that this many pairs with this spread would find (the interval
    /// clear of zero) with probability [`POWER`], `(t₁₋α/₂ + t_power)·sd/√n`
    /// with `n − 1` degrees of freedom (NaN with fewer than two pairs).
    pub detectable: f64,
}

impl Effect {
    /// The effect of `a` over `b`, pair by pair (pairs with a NaN dropped).
    pub fn paired(a: &[f64], b: &[f64]) -> Self {
        let differences: Vec<f64> = a
            .iter()
            .zip(b)
            .map(|(x, y)| x - y)
            .filter(|d| d.is_finite())
            .collect();
        let (mean, sd) = mean_sd(&differences);
        let n = differences.len();
        let (low, high, detectable) = if n < 2 {
            (f64::NAN, f64::NAN, f64::NAN)
        } else {
            let t = |p: f64| {
                StudentsT::new(0.0, 1.0, (n - 1) as f64)
                    .map(|d| d.inverse_cdf(p))
                    .unwrap_or(f64::NAN)
            };
            let se = sd / (n as f64).sqrt();
            let half = t(0.5 + CONFIDENCE / 2.0) * se;
            let detectable = (t(0.5 + CONFIDENCE / 2.0) + t(POWER)) * se;
            (mean - half, mean + half, detectable)
        };
        Self {
            differences,
            mean,
            low,
            high,
            detectable,
        }
    }

    /// The interval as text.
    pub fn interval(&self) -> String {
        if self.low.is_nan() {
            "— (needs ≥ 2 pairs)".to_owned()
        } else {
            format!("[{:.4}, {:.4}]", self.low, self.high)
        }
    }
}

/// The Wilson score interval of `k` successes in `n` trials at
/// [`CONFIDENCE`]: unlike the normal approximation it stays inside [0, 1]
/// and is informative at `k = 0` (`(NaN, NaN)` for `n = 0`).
pub fn wilson(k: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let z = Normal::standard().inverse_cdf(0.5 + CONFIDENCE / 2.0);
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_is_the_t_interval_of_the_differences() {
        // Differences 1, 2, 3: mean 2, sd 1, t(0.975, 2) = 4.3027.
        let e = Effect::paired(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]);
        assert!((e.mean - 2.0).abs() < 1e-12);
        let half = 4.302_652_7 / 3f64.sqrt();
        assert!((e.low - (2.0 - half)).abs() < 1e-5, "{e:?}");
        assert!((e.high - (2.0 + half)).abs() < 1e-5, "{e:?}");
        assert!(Effect::paired(&[5.0], &[1.0]).low.is_nan());
    }

    #[test]
    fn the_detectable_effect_adds_the_powers_t_quantile() {
        // With 2 degrees of freedom t_p = (2p − 1) / √(2p(1 − p)) exactly:
        // t(0.8) = 0.6 / √0.32; sd 1 over 3 pairs.
        let e = Effect::paired(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]);
        let t80 = 0.6 / 0.32f64.sqrt();
        let expected = (4.302_652_7 + t80) / 3f64.sqrt();
        assert!((e.detectable - expected).abs() < 1e-5, "{e:?}");
        // Four times the pairs at the same spread: about half the effect.
        let a: Vec<f64> = (0..12).map(|i| f64::from(i % 3 + 1)).collect();
        let smaller = Effect::paired(&a, &[0.0; 12]).detectable;
        assert!(smaller < 0.5 * e.detectable, "{smaller}");
        assert!(Effect::paired(&[5.0], &[1.0]).detectable.is_nan());
    }

    #[test]
    fn wilson_matches_the_published_intervals() {
        // Newcombe (1998), Table I: 0/10 → [0, 0.2775], 1/29 → [0.0061, 0.1718],
        // 81/263 → [0.2553, 0.3662].
        for (k, n, lo, hi) in [
            (0, 10, 0.0, 0.2775),
            (1, 29, 0.0061, 0.1718),
            (81, 263, 0.2553, 0.3662),
        ] {
            let (l, h) = wilson(k, n);
            assert!(
                (l - lo).abs() < 5e-4 && (h - hi).abs() < 5e-4,
                "{k}/{n}: [{l}, {h}]"
            );
        }
        assert!(wilson(0, 0).0.is_nan());
    }
}
