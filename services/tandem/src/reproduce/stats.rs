//! The report's statistics: means with their spread over seeds, paired
//! effects with a t confidence interval, the verdict rule, and PCA.

use nalgebra::{DMatrix, SymmetricEigen};
use serde::Serialize;

pub use tandem_trainer::stats::{CONFIDENCE, Effect, mean_sd};

/// `mean ± sd` with `digits` decimals.
pub fn pm(values: &[f64], digits: usize) -> String {
    let (m, s) = mean_sd(values);
    if m.is_nan() {
        "—".to_owned()
    } else {
        format!("{m:.digits$} ± {s:.digits$}")
    }
}

/// A hypothesis' verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The interval lies above zero (and any side condition holds).
    Supported,
    /// The interval lies below zero, or a side condition fails.
    NotSupported,
    /// The interval contains zero, or there are too few seeds.
    Inconclusive,
}

impl Verdict {
    /// The rule every hypothesis is judged by: the effect's 95 % interval
    /// over seeds entirely above zero → supported; entirely below zero, or
    /// the hypothesis' side condition `holds` false → not supported;
    /// otherwise (zero inside, or fewer than two seeds) → inconclusive.
    pub fn of(effect: &Effect, holds: bool) -> Self {
        if !holds || effect.high < 0.0 {
            Verdict::NotSupported
        } else if effect.low > 0.0 {
            Verdict::Supported
        } else {
            Verdict::Inconclusive
        }
    }

    /// For people.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Supported => "supported",
            Verdict::NotSupported => "not supported",
            Verdict::Inconclusive => "inconclusive",
        }
    }
}

/// The first two principal components of the rows of `data` (`n × dim`,
/// row-major): each row's coordinates on them and the share of variance each
/// explains.
pub fn pca2(data: &[f32], dim: usize) -> (Vec<(f64, f64)>, [f64; 2]) {
    let n = data.len() / dim.max(1);
    if n < 2 || dim < 2 {
        return (vec![(0.0, 0.0); n], [f64::NAN; 2]);
    }
    let x = DMatrix::from_fn(n, dim, |i, j| f64::from(data[i * dim + j]));
    let mean = x.row_mean();
    let centred = DMatrix::from_fn(n, dim, |i, j| x[(i, j)] - mean[j]);
    let cov = centred.transpose() * &centred / (n as f64 - 1.0);
    let eigen = SymmetricEigen::new(cov);
    let mut order: Vec<usize> = (0..dim).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let total: f64 = eigen.eigenvalues.iter().sum();
    let axis = |k: usize| eigen.eigenvectors.column(order[k]).into_owned();
    let (a, b) = (axis(0), axis(1));
    let points = (0..n)
        .map(|i| {
            let row = centred.row(i);
            (row.dot(&a.transpose()), row.dot(&b.transpose()))
        })
        .collect();
    let share = |k: usize| eigen.eigenvalues[order[k]] / total;
    (points, [share(0), share(1)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_verdict_reads_the_interval() {
        let inside = Effect::paired(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]);
        assert_eq!(
            Verdict::of(&inside, true),
            Verdict::Inconclusive,
            "0 is inside"
        );
        let clear = Effect::paired(&[2.0, 2.1, 2.2], &[1.0, 1.0, 1.0]);
        assert_eq!(Verdict::of(&clear, true), Verdict::Supported);
        assert_eq!(Verdict::of(&clear, false), Verdict::NotSupported);
        let worse = Effect::paired(&[1.0, 1.0, 1.0], &[2.0, 2.1, 2.2]);
        assert_eq!(Verdict::of(&worse, true), Verdict::NotSupported);
        let one = Effect::paired(&[5.0], &[1.0]);
        assert_eq!(Verdict::of(&one, true), Verdict::Inconclusive);
    }

    #[test]
    fn pca_finds_the_axis_of_largest_spread() {
        // Points on the line y = 2x with a little noise along y = −x/2.
        let mut data = Vec::new();
        for i in 0..50 {
            let t = f64::from(i) - 25.0;
            let noise = if i % 2 == 0 { 0.1 } else { -0.1 };
            data.push((t + noise) as f32);
            data.push((2.0 * t - noise / 2.0) as f32);
        }
        let (points, share) = pca2(&data, 2);
        assert!(share[0] > 0.99, "{share:?}");
        let spread = |k: usize| {
            let v: Vec<f64> = points
                .iter()
                .map(|p| if k == 0 { p.0 } else { p.1 })
                .collect();
            mean_sd(&v).1
        };
        assert!(spread(0) > 50.0 * spread(1));
    }
}
