//! Latency samples summed up: their count, median, 99th percentile and
//! mean (µs), as the benchmarks print them.

use serde::Serialize;

/// A set of latency samples in figures.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Percentiles {
    pub(super) samples: usize,
    pub(super) p50_us: f64,
    pub(super) p99_us: f64,
    pub(super) mean_us: f64,
}

/// The figures of samples `v` (µs); all zero for none.
pub(super) fn percentiles(mut v: Vec<f64>) -> Percentiles {
    if v.is_empty() {
        return Percentiles {
            samples: 0,
            p50_us: 0.0,
            p99_us: 0.0,
            mean_us: 0.0,
        };
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() as f64 - 1.0) * q).round() as usize];
    Percentiles {
        samples: v.len(),
        p50_us: at(0.5),
        p99_us: at(0.99),
        mean_us: v.iter().sum::<f64>() / v.len() as f64,
    }
}
