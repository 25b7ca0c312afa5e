//! Grid-world configuration (DESIGN §2) and its validation.
//!
//! A configuration arrives from researchers as JSON (`tandem env … --config FILE`,
//! later a trial request), so every field has the paper's default and unknown
//! fields are rejected rather than silently ignored.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// The largest grid (in cells) Tandem accepts. Features, the planner's state
/// keys and the web UI all scale with the cell count; beyond this the exact
/// planner — the ground truth every policy is scored against — stops being
/// practical, so such grids are refused up front.
pub const MAX_CELLS: usize = 1024;

/// The largest end-effector capacity accepted (payloads are stored as `u8`, and
/// the one-hot payload feature grows with it).
pub const MAX_PAYLOAD: u8 = 32;

/// The longest episode accepted, in steps: a thousand times the paper's 100
/// (DESIGN §2 sets no upper bound; this one is Tandem's).
/// A trial holds its steps while it runs and a manual trial allows twice as
/// many ticks, so an unbounded `max_steps` would let one request hold a
/// service's memory for hours.
pub const MAX_EPISODE_STEPS: u32 = 100_000;

/// Configuration of the `adaptive_grid` world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridConfig {
    /// Number of angular sectors around the machine's base.
    pub n_c: u16,
    /// Number of radial rings; ring 0 is nearest the base.
    pub n_r: u16,
    /// How many trees the end effector carries at most.
    pub p_max: u8,
    /// Whether sector arithmetic wraps around (modulo `n_c`).
    pub wrap: bool,
    /// Steps after which a running episode is truncated.
    pub max_steps: u32,
}

impl Default for GridConfig {
    fn default() -> Self {
        Self {
            n_c: 8,
            n_r: 3,
            p_max: 4,
            wrap: true,
            max_steps: 100,
        }
    }
}

impl GridConfig {
    /// Checks that the configuration describes a playable, plannable grid.
    ///
    /// # Errors
    /// [`ConfigError`] naming the first field that makes no sense.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.n_c < 2 {
            return Err(ConfigError::TooFewSectors(self.n_c));
        }
        if self.n_r < 1 {
            return Err(ConfigError::TooFewRings(self.n_r));
        }
        if self.p_max < 1 || self.p_max > MAX_PAYLOAD {
            return Err(ConfigError::Capacity(self.p_max));
        }
        if !(1..=MAX_EPISODE_STEPS).contains(&self.max_steps) {
            return Err(ConfigError::MaxSteps(self.max_steps));
        }
        let cells = usize::from(self.n_c) * usize::from(self.n_r);
        if cells > MAX_CELLS {
            return Err(ConfigError::TooLarge { cells });
        }
        Ok(())
    }

    /// Parses and validates a JSON configuration; missing fields take defaults.
    ///
    /// # Errors
    /// [`ConfigError::Json`] for malformed JSON or unknown fields, otherwise the
    /// error of [`GridConfig::validate`].
    pub fn from_json(text: &str) -> Result<Self, ConfigError> {
        let config: Self =
            serde_json::from_str(text).map_err(|e| ConfigError::Json(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Number of cells, `n_c * n_r`.
    pub fn cells(&self) -> usize {
        usize::from(self.n_c) * usize::from(self.n_r)
    }

    /// Flat index of cell `(sector, ring)` in sector-major order (`s * n_r + r`).
    pub fn cell_index(&self, sector: u16, ring: u16) -> usize {
        usize::from(sector) * usize::from(self.n_r) + usize::from(ring)
    }

    /// Length of the network feature vector:
    /// `n_c + n_r + (p_max + 1) + n_c * n_r`.
    pub fn feature_len(&self) -> usize {
        usize::from(self.n_c) + usize::from(self.n_r) + usize::from(self.p_max) + 1 + self.cells()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let c = GridConfig::default();
        assert_eq!(
            (c.n_c, c.n_r, c.p_max, c.wrap, c.max_steps),
            (8, 3, 4, true, 100)
        );
        assert!(c.validate().is_ok());
        assert_eq!(c.feature_len(), 40);
    }

    #[test]
    fn missing_fields_take_defaults_and_unknown_are_rejected() {
        let c = GridConfig::from_json(r#"{"n_c": 4}"#).unwrap();
        assert_eq!(c.n_c, 4);
        assert_eq!(c.n_r, 3);
        let err = GridConfig::from_json(r#"{"n_c": 4, "rings": 2}"#).unwrap_err();
        assert!(err.to_string().contains("rings"), "{err}");
    }

    #[test]
    fn nonsense_is_refused() {
        let bad = [
            r#"{"n_c": 1}"#,
            r#"{"n_r": 0}"#,
            r#"{"p_max": 0}"#,
            r#"{"max_steps": 0}"#,
            r#"{"n_c": 100, "n_r": 100}"#,
            r#"{"p_max": 200}"#,
            r#"{"n_c": -3}"#,
            r#"[1,2]"#,
        ];
        for text in bad {
            assert!(GridConfig::from_json(text).is_err(), "{text} accepted");
        }
    }
}
