//! N grid worlds stepped in one call for `tandem/Grid-v0`'s vector form:
//! the results land in NumPy arrays the caller owns (no copies), through
//! [`VecEnv::step_into`].

use numpy::{PyReadonlyArray1, PyReadwriteArray1, PyReadwriteArray2};
use pyo3::prelude::*;
use tandem_env::{Action, StepBuffers, VecEnv};

use crate::error::value_error;
use crate::grid::config_from_json;

/// Vectorised grid worlds with auto-reset on fresh layouts.
#[pyclass(module = "tandem._native")]
pub struct VecGrid {
    env: VecEnv,
    /// The actions of the latest step, reused between calls.
    actions: Vec<Action>,
}

#[pymethods]
impl VecGrid {
    /// `n` worlds on the configuration's JSON; world `i` draws its layouts
    /// from stream `i` of `seed`.
    #[new]
    fn new(config: &str, n: usize, seed: u64) -> PyResult<Self> {
        let config = config_from_json(config)?;
        if n == 0 {
            return Err(value_error("a vector environment needs at least one world"));
        }
        Ok(Self {
            env: VecEnv::new(config, n, seed),
            actions: vec![Action::Left; n],
        })
    }

    /// Writes every world's current observation into `features` (`n × F`).
    fn observe(&self, mut features: PyReadwriteArray2<'_, f32>) -> PyResult<()> {
        let features = features.as_slice_mut().map_err(value_error)?;
        self.check(features.len(), self.env.feature_len(), "features")?;
        self.env.observe_into(features);
        Ok(())
    }

    /// Steps every world with its action (0..=3), into the caller's arrays.
    fn step(
        &mut self,
        actions: PyReadonlyArray1<'_, i64>,
        mut features: PyReadwriteArray2<'_, f32>,
        mut terminal_features: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f32>,
        mut terminated: PyReadwriteArray1<'_, bool>,
        mut truncated: PyReadwriteArray1<'_, bool>,
    ) -> PyResult<()> {
        let actions = actions.as_slice().map_err(value_error)?;
        if actions.len() != self.env.len() {
            return Err(value_error(format!(
                "{} actions for {} worlds",
                actions.len(),
                self.env.len()
            )));
        }
        for (slot, (i, &a)) in self.actions.iter_mut().zip(actions.iter().enumerate()) {
            *slot = Action::from_index(a).map_err(|e| value_error(format!("world {i}: {e}")))?;
        }
        let out = StepBuffers {
            features: features.as_slice_mut().map_err(value_error)?,
            terminal_features: terminal_features.as_slice_mut().map_err(value_error)?,
            rewards: rewards.as_slice_mut().map_err(value_error)?,
            terminated: terminated.as_slice_mut().map_err(value_error)?,
            truncated: truncated.as_slice_mut().map_err(value_error)?,
        };
        let f = self.env.feature_len();
        self.check(out.features.len(), f, "features")?;
        self.check(out.terminal_features.len(), f, "terminal_features")?;
        for (len, name) in [
            (out.rewards.len(), "rewards"),
            (out.terminated.len(), "terminated"),
            (out.truncated.len(), "truncated"),
        ] {
            self.check(len, 1, name)?;
        }
        self.env.step_into(&self.actions, out);
        Ok(())
    }

    /// The number of worlds.
    fn __len__(&self) -> usize {
        self.env.len()
    }

    /// The return, length and success of the episode that ended most
    /// recently in each world.
    fn episodes(&self) -> (Vec<f32>, Vec<u32>, Vec<bool>) {
        (
            self.env.episode_returns().to_vec(),
            self.env.episode_lengths().to_vec(),
            self.env.episode_successes().to_vec(),
        )
    }
}

impl VecGrid {
    /// Checks a buffer holds `per_world` values for every world.
    fn check(&self, len: usize, per_world: usize, name: &str) -> PyResult<()> {
        let want = self.env.len() * per_world;
        if len == want {
            Ok(())
        } else {
            Err(value_error(format!(
                "{name} holds {len} values, expected {want}"
            )))
        }
    }
}
