//! Tree layouts: sampling (DESIGN §2) and explicit JSON layouts.
//!
//! A layout is the tree count of every cell at the start of an episode. The
//! JSON form is `{"trees": [[…n_r counts], …n_c sectors]}`; inside, counts are
//! kept flat in sector-major order (`s * n_r + r`) like every other per-cell
//! array in this crate.

use rand::{Rng, RngExt};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize, Serializer};

use crate::config::GridConfig;
use crate::error::LayoutError;

/// Tree counts of every cell, validated against a [`GridConfig`].
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Layout {
    n_c: u16,
    n_r: u16,
    trees: Vec<u8>,
}

/// The JSON shape, before validation. Counts are read as `i64` so that a
/// negative count is reported as such rather than as a type error.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLayout {
    trees: Vec<Vec<i64>>,
}

impl Layout {
    /// Builds a layout from nested counts (`trees[sector][ring]`).
    ///
    /// # Errors
    /// [`LayoutError`] for a wrong shape, negative or oversized counts, trees on
    /// the storage cell, or a layout without trees.
    pub fn from_nested(config: &GridConfig, nested: &[Vec<i64>]) -> Result<Self, LayoutError> {
        if nested.len() != usize::from(config.n_c) {
            return Err(LayoutError::Sectors {
                got: nested.len(),
                want: config.n_c,
            });
        }
        let mut trees = Vec::with_capacity(config.cells());
        for (sector, rings) in nested.iter().enumerate() {
            if rings.len() != usize::from(config.n_r) {
                return Err(LayoutError::Rings {
                    sector,
                    got: rings.len(),
                    want: config.n_r,
                });
            }
            for (ring, &count) in rings.iter().enumerate() {
                if count < 0 {
                    return Err(LayoutError::Negative {
                        sector,
                        ring,
                        count,
                    });
                }
                let count = u8::try_from(count).map_err(|_| LayoutError::TooMany {
                    sector,
                    ring,
                    count,
                })?;
                trees.push(count);
            }
        }
        Self::from_flat(config, trees)
    }

    /// Builds a layout from flat sector-major counts.
    ///
    /// # Errors
    /// As [`Layout::from_nested`].
    pub fn from_flat(config: &GridConfig, trees: Vec<u8>) -> Result<Self, LayoutError> {
        if trees.len() != config.cells() {
            return Err(LayoutError::Sectors {
                got: trees.len() / usize::from(config.n_r.max(1)),
                want: config.n_c,
            });
        }
        if trees[0] != 0 {
            return Err(LayoutError::TreesOnStorage(trees[0]));
        }
        if trees.iter().all(|&t| t == 0) {
            return Err(LayoutError::Empty);
        }
        Ok(Self {
            n_c: config.n_c,
            n_r: config.n_r,
            trees,
        })
    }

    /// Parses and validates `{"trees": [[…], …]}`.
    ///
    /// # Errors
    /// [`LayoutError::Json`] for malformed JSON, otherwise as [`Layout::from_nested`].
    pub fn from_json(config: &GridConfig, text: &str) -> Result<Self, LayoutError> {
        let raw: RawLayout =
            serde_json::from_str(text).map_err(|e| LayoutError::Json(e.to_string()))?;
        Self::from_nested(config, &raw.trees)
    }

    /// Samples a layout as DESIGN §2 describes.
    pub fn sample<R: Rng + ?Sized>(config: &GridConfig, rng: &mut R) -> Self {
        let mut trees = vec![0; config.cells()];
        sample_into(config, rng, &mut trees);
        Self {
            n_c: config.n_c,
            n_r: config.n_r,
            trees,
        }
    }

    /// Flat sector-major tree counts.
    pub fn trees(&self) -> &[u8] {
        &self.trees
    }

    /// Tree count of cell `(sector, ring)`.
    pub fn at(&self, sector: u16, ring: u16) -> u8 {
        self.trees[usize::from(sector) * usize::from(self.n_r) + usize::from(ring)]
    }

    /// Nested counts, `trees[sector][ring]`, as the JSON form has them.
    pub fn nested(&self) -> Vec<Vec<u8>> {
        nest(&self.trees, self.n_r)
    }

    /// Total number of trees.
    pub fn total(&self) -> u32 {
        self.trees.iter().map(|&t| u32::from(t)).sum()
    }
}

impl Serialize for Layout {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        struct Nested {
            trees: Vec<Vec<u8>>,
        }
        Nested {
            trees: self.nested(),
        }
        .serialize(serializer)
    }
}

/// Splits flat sector-major counts into `n_r`-long rows.
pub(crate) fn nest(flat: &[u8], n_r: u16) -> Vec<Vec<u8>> {
    flat.chunks(usize::from(n_r)).map(<[u8]>::to_vec).collect()
}

/// `TN(mean, sd, [lo, hi])`: a normal truncated to `[lo, hi]` by rejection.
fn truncated_normal<R: Rng + ?Sized>(rng: &mut R, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
    // The constants are the paper's; `Normal::new` only fails for a negative or
    // non-finite sd.
    let normal = Normal::new(mean, sd).unwrap_or_else(|_| unreachable!("sd {sd} is valid"));
    loop {
        let x = normal.sample(rng);
        if (lo..=hi).contains(&x) {
            return x;
        }
    }
}

/// Samples a layout into `out` (length `n_c * n_r`) without allocating, for the
/// vectorised environment's auto-reset.
///
/// `K = 1 + round(TN(2, 1, [0, 4]))` distinct non-storage cells are drawn
/// uniformly (by rejection of repeats, which is uniform sampling without
/// replacement); each gets `round(TN(2, 1, [1, 4]))` trees. On a grid with fewer
/// than `K` non-storage cells every one of them gets trees — a decision DESIGN
/// leaves open.
pub fn sample_into<R: Rng + ?Sized>(config: &GridConfig, rng: &mut R, out: &mut [u8]) {
    debug_assert_eq!(out.len(), config.cells());
    out.fill(0);
    let free = out.len() - 1;
    let k = (1 + truncated_normal(rng, 2.0, 1.0, 0.0, 4.0).round() as usize).min(free);
    let mut placed = 0;
    while placed < k {
        let cell = rng.random_range(1..out.len());
        if out[cell] == 0 {
            out[cell] = truncated_normal(rng, 2.0, 1.0, 1.0, 4.0).round() as u8;
            placed += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn json_round_trip() {
        let config = GridConfig::default();
        let text =
            r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[0,1,0],[0,0,0],[0,0,0],[0,0,0],[0,0,4]]}"#;
        let layout = Layout::from_json(&config, text).unwrap();
        assert_eq!(layout.at(1, 0), 2);
        assert_eq!(layout.at(7, 2), 4);
        assert_eq!(layout.total(), 7);
        let again = Layout::from_json(&config, &serde_json::to_string(&layout).unwrap()).unwrap();
        assert_eq!(again, layout);
    }

    #[test]
    fn bad_layouts_are_refused_with_the_reason() {
        let config = GridConfig {
            n_c: 2,
            n_r: 2,
            ..GridConfig::default()
        };
        let cases = [
            (r#"{"trees": [[0,1]]}"#, "sectors"),
            (r#"{"trees": [[0,1],[1]]}"#, "rings"),
            (r#"{"trees": [[0,1],[-1,0]]}"#, "negative"),
            (r#"{"trees": [[0,1],[300,0]]}"#, "at most 255"),
            (r#"{"trees": [[1,0],[1,0]]}"#, "storage"),
            (r#"{"trees": [[0,0],[0,0]]}"#, "no trees"),
            (r#"{"trees": [[0,1],[0,"a"]]}"#, "JSON"),
            (r#"{"trees": [[0,1],[0,1]], "x": 1}"#, "JSON"),
            (r#"not json"#, "JSON"),
        ];
        for (text, needle) in cases {
            let err = Layout::from_json(&config, text).unwrap_err().to_string();
            assert!(err.contains(needle), "{text}: {err}");
        }
    }

    #[test]
    fn sampled_layouts_follow_the_distribution() {
        let config = GridConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 20_000;
        let mut cell_counts = [0usize; 6];
        let mut tree_counts = [0usize; 5];
        let mut per_cell = vec![0usize; config.cells()];
        for _ in 0..n {
            let layout = Layout::sample(&config, &mut rng);
            assert_eq!(layout.trees()[0], 0, "storage never holds trees");
            let occupied: Vec<_> = layout.trees().iter().filter(|&&t| t > 0).collect();
            cell_counts[occupied.len()] += 1;
            for &&t in &occupied {
                tree_counts[usize::from(t)] += 1;
            }
            for (i, &t) in layout.trees().iter().enumerate() {
                per_cell[i] += usize::from(t > 0);
            }
        }
        // K = 1 + round(TN(2,1,[0,4])): K - 1 = 2 is the mode, and K is in 1..=5.
        assert_eq!(cell_counts[0], 0);
        assert!(cell_counts[3] > cell_counts[2] && cell_counts[3] > cell_counts[4]);
        // P(round(TN) = 2) = P(1.5 <= X < 2.5 | 0 <= X <= 4) ≈ 0.3829 / 0.9545 ≈ 0.401.
        let p = cell_counts[3] as f64 / n as f64;
        assert!((p - 0.401).abs() < 0.02, "P(K = 3) = {p}");
        // Tree counts are in 1..=4 and the same TN on [1, 4] makes 2 most common.
        assert_eq!(tree_counts[0], 0);
        assert!(tree_counts[2] > tree_counts[1] && tree_counts[2] > tree_counts[3]);
        // Cells are chosen uniformly among the 23 non-storage cells.
        let mean = per_cell[1..].iter().sum::<usize>() as f64 / 23.0;
        for &c in &per_cell[1..] {
            assert!((c as f64 - mean).abs() < 0.1 * mean, "{c} vs {mean}");
        }
    }

    #[test]
    fn tiny_grids_fill_every_free_cell_at_most() {
        let config = GridConfig {
            n_c: 2,
            n_r: 1,
            ..GridConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..100 {
            let layout = Layout::sample(&config, &mut rng);
            assert_eq!(layout.trees()[0], 0);
            assert!(layout.trees()[1] >= 1);
        }
    }
}
