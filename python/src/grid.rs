//! One grid world (DESIGN §2) for `tandem/Grid-v0`, and the exact planner.

use numpy::{PyArray2, PyReadwriteArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::{
    Action, DEFAULT_STATE_LIMIT, GridConfig, GridWorld, Layout, Observation, Solution,
};

use crate::error::value_error;

/// A configuration from its JSON (the same fields and checks as
/// `tandem env … --config`).
pub fn config_from_json(json: &str) -> PyResult<GridConfig> {
    let config = GridConfig::from_json(json).map_err(value_error)?;
    config.validate().map_err(value_error)?;
    Ok(config)
}

/// A layout from nested counts `trees[sector][ring]`.
pub fn layout_from_nested(config: &GridConfig, trees: &[Vec<i64>]) -> PyResult<Layout> {
    Layout::from_nested(config, trees).map_err(value_error)
}

/// The episode's layout: given, or drawn from `rng`.
pub fn layout_or_sample(
    config: &GridConfig,
    trees: Option<Vec<Vec<i64>>>,
    rng: &mut ChaCha8Rng,
) -> PyResult<Layout> {
    match trees {
        Some(trees) => layout_from_nested(config, &trees),
        None => Ok(Layout::sample(config, rng)),
    }
}

/// An action index as the rules take it.
pub fn action(index: i64) -> PyResult<Action> {
    Action::from_index(index).map_err(value_error)
}

/// An `n_c × n_r` array of per-cell values in sector-major order.
pub fn cell_array<'py, T: numpy::Element + Copy>(
    py: Python<'py>,
    config: &GridConfig,
    flat: &[T],
) -> Bound<'py, PyArray2<T>> {
    let rows: Vec<Vec<T>> = flat
        .chunks(usize::from(config.n_r))
        .map(<[T]>::to_vec)
        .collect();
    PyArray2::from_vec2(py, &rows).unwrap_or_else(|_| unreachable!("rows of equal length"))
}

/// A world's state as a dict (see [`Grid::state`]).
pub fn state_dict<'py>(py: Python<'py>, world: &GridWorld) -> PyResult<Bound<'py, PyDict>> {
    let config = world.config();
    let obs = Observation::of(world);
    let cells: Vec<u8> = (0..config.n_c)
        .flat_map(|s| (0..config.n_r).map(move |r| (s, r)))
        .map(|(s, r)| world.cell_kind(s, r).code())
        .collect();
    let state = PyDict::new(py);
    state.set_item("position", obs.pos)?;
    state.set_item("payload", obs.payload)?;
    state.set_item("steps", world.steps())?;
    state.set_item("trees", cell_array(py, config, world.trees()))?;
    state.set_item("s3", cell_array(py, config, &obs.s3))?;
    state.set_item("cells", cell_array(py, config, &cells))?;
    Ok(state)
}

/// The grid return and length of the optimal plan from a world's state.
fn optimum(world: &GridWorld) -> PyResult<(i64, usize)> {
    let solution = Solution::solve(world, DEFAULT_STATE_LIMIT).map_err(value_error)?;
    let plan = solution.plan();
    Ok((plan.return_, plan.actions.len()))
}

/// One grid world with its random stream.
#[pyclass(module = "tandem._native")]
pub struct Grid {
    world: GridWorld,
    rng: ChaCha8Rng,
}

#[pymethods]
impl Grid {
    /// A world on the configuration's JSON, at a layout drawn with `seed`.
    #[new]
    fn new(config: &str, seed: u64) -> PyResult<Self> {
        let config = config_from_json(config)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let layout = Layout::sample(&config, &mut rng);
        Ok(Self {
            world: GridWorld::new(config, &layout),
            rng,
        })
    }

    /// Starts an episode: on `trees` if given, else on a layout drawn from
    /// the stream (restarted from `seed` if given).
    #[pyo3(signature = (seed=None, trees=None))]
    fn reset(&mut self, seed: Option<u64>, trees: Option<Vec<Vec<i64>>>) -> PyResult<()> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let layout = layout_or_sample(self.world.config(), trees, &mut self.rng)?;
        self.world = GridWorld::new(*self.world.config(), &layout);
        Ok(())
    }

    /// Takes one step: `(reward, event, terminated, truncated)`.
    fn step(&mut self, action: i64) -> PyResult<(i32, &'static str, bool, bool)> {
        let outcome = self
            .world
            .step(self::action(action)?)
            .map_err(value_error)?;
        Ok((
            outcome.reward,
            outcome.event.name(),
            outcome.terminated,
            outcome.truncated,
        ))
    }

    /// Writes the network features of the current state into `out`.
    fn features(&self, mut out: PyReadwriteArray1<'_, f32>) -> PyResult<()> {
        let out = out.as_slice_mut().map_err(value_error)?;
        if out.len() != self.world.config().feature_len() {
            return Err(value_error(format!(
                "a feature buffer of {} floats, expected {}",
                out.len(),
                self.world.config().feature_len()
            )));
        }
        tandem_env::write_features(&self.world, out);
        Ok(())
    }

    /// The state: `position`, `payload`, `steps`, `trees` (`n_c × n_r`),
    /// `s3` and `cells` (kind codes, `n_c × n_r`).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        state_dict(py, &self.world)
    }

    /// The exact optimum from the start of the episode: `(return, steps)`.
    fn optimum(&self) -> PyResult<(i64, usize)> {
        let mut start = self.world.clone();
        start.reset_from(self.world.initial_trees());
        optimum(&start)
    }

    /// An `size × size × 3` picture of the grid, drawn as the web page
    /// draws it.
    fn render<'py>(
        &self,
        py: Python<'py>,
        size: usize,
    ) -> PyResult<Bound<'py, numpy::PyArray3<u8>>> {
        crate::render::rgb(py, &self.world, size)
    }
}

/// The optimal plan of a layout on a configuration (JSON): its grid return
/// and actions.
#[pyfunction]
pub fn plan(config: &str, trees: Vec<Vec<i64>>) -> PyResult<(i64, Vec<usize>)> {
    let config = config_from_json(config)?;
    let layout = layout_from_nested(&config, &trees)?;
    let world = GridWorld::new(config, &layout);
    let plan = Solution::solve(&world, DEFAULT_STATE_LIMIT)
        .map_err(value_error)?
        .plan();
    Ok((
        plan.return_,
        plan.actions.iter().map(|a| a.index()).collect(),
    ))
}

/// The length of the network features on a configuration (JSON).
#[pyfunction]
pub fn feature_len(config: &str) -> PyResult<usize> {
    Ok(config_from_json(config)?.feature_len())
}
