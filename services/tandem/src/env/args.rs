//! What the `env` commands (and the training commands) share: the grid
//! configuration option and reading a layout file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use tandem_env::{GridConfig, Layout};

/// The `--config FILE` option shared by the commands.
#[derive(Debug, Clone, Args)]
pub struct ConfigArg {
    /// Grid configuration (JSON with `n_c`, `n_r`, `p_max`, `wrap`,
    /// `max_steps`; missing fields take the defaults).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
}

impl ConfigArg {
    /// Whether `--config` was given.
    pub fn is_set(&self) -> bool {
        self.config.is_some()
    }

    /// The configuration from the file, or the defaults.
    pub fn load(&self) -> Result<GridConfig> {
        match &self.config {
            None => Ok(GridConfig::default()),
            Some(path) => {
                let text = read(path)?;
                GridConfig::from_json(&text)
                    .with_context(|| format!("in configuration {}", path.display()))
            }
        }
    }
}

/// Reads and validates a layout file against a configuration.
pub fn load_layout(config: &GridConfig, path: &Path) -> Result<Layout> {
    let text = read(path)?;
    Layout::from_json(config, &text).with_context(|| format!("in layout {}", path.display()))
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}
