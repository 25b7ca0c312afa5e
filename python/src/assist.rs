//! One episode of the shared-autonomy MDP (DESIGN §3) for
//! `tandem/Assist-v0`: the caller is the agent; a simulated human proposes
//! and may override; `z1` comes from a cVAE — the very [`Seat`] and
//! [`Observer`] Stage III trains on.

use numpy::PyReadwriteArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::human::Preset;
use tandem_env::{AssistConfig, GridConfig, Layout, write_assist_features};
use tandem_models::seat::{Observer, Seat, Setup, Z1Mode};
use tandem_models::{ActorCritic, ActorCriticSpec, Cvae, InputLayout, Policy};

use crate::error::{model_error, value_error};
use crate::grid::{action, config_from_json, layout_or_sample, state_dict};
use crate::models::checkpoint;

/// A shared-autonomy episode with its human, encoder and random stream.
/// Simulated humans are `Send` but not `Sync`: the object stays on the
/// thread that made it.
#[pyclass(module = "tandem._native", unsendable)]
pub struct Assist {
    setup: Setup,
    observer: Observer,
    seat: Seat,
    preset: Preset,
}

/// The Stage I policy the human's error is measured against.
fn surrogate(source: &str, grid: &GridConfig) -> PyResult<ActorCritic> {
    let policy = Policy::from_checkpoint(&checkpoint(source)?).map_err(model_error)?;
    policy
        .manifest()
        .check(grid, InputLayout::Grid)
        .map_err(model_error)?;
    Ok(policy.net().clone())
}

#[pymethods]
impl Assist {
    /// An episode on the grid configuration's and the assist settings' JSON
    /// with a human preset; `cvae` and `surrogate` are model directories or
    /// shipped names, and without a cVAE `z1` is zero.
    #[new]
    #[pyo3(signature = (config, assist, human, seed, cvae, surrogate, z1))]
    fn new(
        config: &str,
        assist: &str,
        human: &str,
        seed: u64,
        cvae: Option<&str>,
        surrogate: &str,
        z1: &str,
    ) -> PyResult<Self> {
        let grid = config_from_json(config)?;
        let assist: AssistConfig = serde_json::from_str(assist).map_err(value_error)?;
        assist.validate().map_err(value_error)?;
        let preset: Preset = human.parse().map_err(value_error)?;
        let z1: Z1Mode = z1.parse().map_err(value_error)?;
        let (cvae, surrogate) = match cvae {
            Some(source) => {
                let (cvae, _) =
                    Cvae::from_checkpoint(&checkpoint(source)?, &grid).map_err(model_error)?;
                (Some(cvae), self::surrogate(surrogate, &grid)?)
            }
            // Without an encoder the human's error is never measured.
            None => (
                None,
                ActorCritic::zeros(ActorCriticSpec::paper(grid.feature_len())),
            ),
        };
        let setup = Setup {
            grid,
            assist,
            surrogate,
            cvae,
            z1,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let layout = Layout::sample(&grid, &mut rng);
        let mut seat = Seat::new(grid, &layout, preset.build(), rng);
        seat.identify(preset.index());
        Ok(Self {
            observer: Observer::new(&setup),
            seat,
            setup,
            preset,
        })
    }

    /// Starts an episode (on `trees` if given, else a drawn layout; the
    /// stream restarted from `seed` if given) and writes the first
    /// observation into `out`.
    #[pyo3(signature = (out, seed=None, trees=None))]
    fn reset(
        &mut self,
        mut out: PyReadwriteArray1<'_, f32>,
        seed: Option<u64>,
        trees: Option<Vec<Vec<i64>>>,
    ) -> PyResult<()> {
        let out = self.buffer(&mut out)?;
        if let Some(seed) = seed {
            self.seat.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let layout = layout_or_sample(&self.setup.grid, trees, &mut self.seat.rng)?;
        self.seat.reset(&layout, self.preset.build());
        self.seat.identify(self.preset.index());
        self.observer.observe(&mut self.seat, out);
        Ok(())
    }

    /// The agent acts: the step's `(reward, info)`, the next observation
    /// written into `out` (at the end of an episode, without a proposal).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        agent: i64,
        mut out: PyReadwriteArray1<'_, f32>,
    ) -> PyResult<(f64, Bound<'py, PyDict>)> {
        let out = self.buffer(&mut out)?;
        let agent = action(agent)?;
        if self.seat.world.is_done() {
            return Err(value_error("the episode is over: reset first"));
        }
        let step = self.seat.step(&self.setup.assist, agent);
        if step.grid.done() {
            write_assist_features(&self.seat.world, self.seat.z1(), None, out);
        } else {
            self.observer.observe(&mut self.seat, out);
        }
        let info = PyDict::new(py);
        info.set_item("event", step.grid.event.name())?;
        info.set_item("r1", step.grid.reward)?;
        info.set_item("r2", step.r2)?;
        info.set_item("human", step.human.map(|a| a.index()))?;
        info.set_item("agent", step.agent.index())?;
        info.set_item("executed", step.executed.index())?;
        info.set_item("overridden", step.overridden)?;
        info.set_item("terminated", step.grid.terminated)?;
        info.set_item("truncated", step.grid.truncated)?;
        Ok((step.reward, info))
    }

    /// The human's proposal for the current state (0..=3), or None.
    fn proposal(&self) -> Option<usize> {
        self.seat.pending().map(|a| a.index())
    }

    /// The `z1` the policy sees now.
    fn z1(&self) -> Vec<f32> {
        self.seat.z1().to_vec()
    }

    /// The length of an observation.
    fn observation_len(&self) -> usize {
        self.setup.feature_len()
    }

    /// The grid's state, as [`crate::grid::Grid`]'s.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        state_dict(py, &self.seat.world)
    }

    /// A picture of the grid, as [`crate::grid::Grid`]'s.
    fn render<'py>(
        &self,
        py: Python<'py>,
        size: usize,
    ) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        crate::render::rgb(py, &self.seat.world, size)
    }
}

impl Assist {
    fn buffer<'a>(&self, out: &'a mut PyReadwriteArray1<'_, f32>) -> PyResult<&'a mut [f32]> {
        let out = out.as_slice_mut().map_err(value_error)?;
        let want = self.setup.feature_len();
        if out.len() == want {
            Ok(out)
        } else {
            Err(value_error(format!(
                "an observation buffer of {} floats, expected {want}",
                out.len()
            )))
        }
    }
}
