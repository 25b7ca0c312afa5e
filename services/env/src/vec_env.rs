//! N grid worlds stepped together, for training.
//!
//! Results land in contiguous, preallocated buffers (row `i` of `features` is
//! environment `i`), so a trainer can hand them to a network as one batch and a
//! step allocates nothing. A finished episode is reset at once with a freshly
//! sampled layout (auto-reset): `features` then already shows the new episode,
//! and `terminal_features` keeps the last observation of the old one for value
//! bootstrapping on truncation, as Stable-Baselines3 does.

use std::collections::HashSet;
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::action::Action;
use crate::arm::Site;
use crate::config::GridConfig;
use crate::grid::GridWorld;
use crate::layout::{Layout, sample_into};
use crate::observation::write_features;
use crate::options::describe;

/// Where one step of every environment lands: row `i` of `features` (and of
/// `terminal_features`) and entry `i` of the rest are environment `i`'s. A
/// [`VecEnv`] steps into its own buffers ([`VecEnv::step`]) or into a
/// caller's ([`VecEnv::step_into`]), such as NumPy arrays a Python caller
/// owns.
#[derive(Debug)]
pub struct StepBuffers<'a> {
    /// The observation after the step (after the reset, for a finished
    /// episode).
    pub features: &'a mut [f32],
    /// The last observation of an episode that ended in this step (other
    /// rows are left as they were).
    pub terminal_features: &'a mut [f32],
    /// The step's reward `R1`.
    pub rewards: &'a mut [f32],
    /// Whether the step terminated the episode.
    pub terminated: &'a mut [bool],
    /// Whether the step truncated the episode.
    pub truncated: &'a mut [bool],
}

/// A VecEnv's own step buffers.
#[derive(Debug, Clone, Default)]
struct Outputs {
    features: Vec<f32>,
    terminal_features: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

impl Outputs {
    fn buffers(&mut self) -> StepBuffers<'_> {
        StepBuffers {
            features: &mut self.features,
            terminal_features: &mut self.terminal_features,
            rewards: &mut self.rewards,
            terminated: &mut self.terminated,
            truncated: &mut self.truncated,
        }
    }
}

/// Vectorised grid worlds with auto-reset.
#[derive(Debug, Clone)]
pub struct VecEnv {
    config: GridConfig,
    feature_len: usize,
    worlds: Vec<GridWorld>,
    /// One random stream per environment, so results do not depend on how
    /// environments are split across threads.
    rngs: Vec<ChaCha8Rng>,
    layout: Vec<u8>,
    out: Outputs,
    running_return: Vec<f32>,
    episode_return: Vec<f32>,
    episode_length: Vec<u32>,
    episode_success: Vec<bool>,
    /// Layouts never to train on (a held-out evaluation set); resets resample
    /// until they draw a layout outside it.
    excluded: Option<Arc<HashSet<Vec<u8>>>>,
    /// The machine timing each step as options, when asked for.
    site: Option<Arc<Site>>,
    /// Machine seconds of the latest step per environment (with a site).
    durations: Vec<f32>,
}

impl VecEnv {
    /// `n` environments on `config`, seeded from `seed` (environment `i` uses
    /// stream `i` of ChaCha8 with that seed).
    ///
    /// # Panics
    /// If `n` is 0 or the configuration is invalid (validate it first).
    pub fn new(config: GridConfig, n: usize, seed: u64) -> Self {
        assert!(n > 0, "a VecEnv needs at least one environment");
        assert!(
            config.validate().is_ok(),
            "invalid configuration {config:?}"
        );
        let feature_len = config.feature_len();
        let mut rngs: Vec<ChaCha8Rng> = (0..n)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(i as u64);
                rng
            })
            .collect();
        let worlds = rngs
            .iter_mut()
            .map(|rng| GridWorld::new(config, &Layout::sample(&config, rng)))
            .collect();
        let mut env = Self {
            config,
            feature_len,
            worlds,
            rngs,
            layout: vec![0; config.cells()],
            out: Outputs {
                features: vec![0.0; n * feature_len],
                terminal_features: vec![0.0; n * feature_len],
                rewards: vec![0.0; n],
                terminated: vec![false; n],
                truncated: vec![false; n],
            },
            running_return: vec![0.0; n],
            episode_return: vec![0.0; n],
            episode_length: vec![0; n],
            episode_success: vec![false; n],
            excluded: None,
            site: None,
            durations: Vec::new(),
        };
        let mut features = std::mem::take(&mut env.out.features);
        env.observe_into(&mut features);
        env.out.features = features;
        env
    }

    /// Writes every environment's current observation into `features`
    /// (`len() × feature_len()`), e.g. a caller's buffer before its first
    /// [`VecEnv::step_into`].
    ///
    /// # Panics
    /// If `features` has the wrong length.
    pub fn observe_into(&self, features: &mut [f32]) {
        assert_eq!(features.len(), self.worlds.len() * self.feature_len);
        for (world, row) in self
            .worlds
            .iter()
            .zip(features.chunks_exact_mut(self.feature_len))
        {
            write_features(world, row);
        }
    }

    /// Steps every environment with its action, into the VecEnv's own
    /// buffers ([`VecEnv::features`], [`VecEnv::rewards`], …).
    ///
    /// # Panics
    /// If `actions.len()` is not the number of environments.
    pub fn step(&mut self, actions: &[Action]) {
        let mut out = std::mem::take(&mut self.out);
        self.step_into(actions, out.buffers());
        self.out = out;
    }

    /// Steps every environment with its action, into `out`.
    ///
    /// # Panics
    /// If `actions.len()` is not the number of environments, or a buffer of
    /// `out` has the wrong length.
    pub fn step_into(&mut self, actions: &[Action], out: StepBuffers<'_>) {
        let n = self.worlds.len();
        let f = self.feature_len;
        assert_eq!(actions.len(), n, "one action per environment");
        assert!(
            out.features.len() == n * f
                && out.terminal_features.len() == n * f
                && out.rewards.len() == n
                && out.terminated.len() == n
                && out.truncated.len() == n,
            "step buffers for {n} environments of {f} features"
        );
        for (i, &action) in actions.iter().enumerate() {
            let world = &mut self.worlds[i];
            let (from, payload) = (world.position(), world.payload());
            let outcome = world
                .step(action)
                .unwrap_or_else(|_| unreachable!("finished episodes are reset at once"));
            if let Some(site) = &self.site {
                self.durations[i] =
                    describe(site, action, from, payload, world, &outcome).duration() as f32;
            }
            let reward = outcome.reward as f32;
            out.rewards[i] = reward;
            out.terminated[i] = outcome.terminated;
            out.truncated[i] = outcome.truncated;
            self.running_return[i] += reward;
            if outcome.done() {
                write_features(world, &mut out.terminal_features[i * f..(i + 1) * f]);
                self.episode_return[i] = self.running_return[i];
                self.episode_length[i] = world.steps();
                self.episode_success[i] = outcome.success();
                self.running_return[i] = 0.0;
                sample_into(&self.config, &mut self.rngs[i], &mut self.layout);
                if let Some(excluded) = &self.excluded {
                    while excluded.contains(&self.layout) {
                        sample_into(&self.config, &mut self.rngs[i], &mut self.layout);
                    }
                }
                world.reset_from(&self.layout);
            }
            write_features(world, &mut out.features[i * f..(i + 1) * f]);
        }
    }

    /// Times every step as options on `site` (built for this grid): then
    /// [`VecEnv::durations`] holds each environment's latest machine time.
    pub fn time_options(&mut self, site: Site) {
        self.durations = vec![0.0; self.worlds.len()];
        self.site = Some(Arc::new(site));
    }

    /// Machine seconds of the latest step per environment, when timed
    /// ([`VecEnv::time_options`]).
    pub fn durations(&self) -> Option<&[f32]> {
        self.site.as_ref().map(|_| self.durations.as_slice())
    }

    /// Never trains on these layouts (flat tree counts): environments whose
    /// current layout is among them restart on a fresh one, and every later
    /// reset resamples until it draws one outside the set. The set must leave
    /// some layouts to draw.
    pub fn exclude_layouts(&mut self, excluded: Arc<HashSet<Vec<u8>>>) {
        let f = self.feature_len;
        for (i, world) in self.worlds.iter_mut().enumerate() {
            if excluded.contains(world.initial_trees()) {
                loop {
                    sample_into(&self.config, &mut self.rngs[i], &mut self.layout);
                    if !excluded.contains(&self.layout) {
                        break;
                    }
                }
                world.reset_from(&self.layout);
                write_features(world, &mut self.out.features[i * f..(i + 1) * f]);
                self.running_return[i] = 0.0;
            }
        }
        self.excluded = Some(excluded);
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.worlds.len()
    }

    /// Always false: a VecEnv has at least one environment.
    pub fn is_empty(&self) -> bool {
        self.worlds.is_empty()
    }

    /// Length of one feature row.
    pub fn feature_len(&self) -> usize {
        self.feature_len
    }

    /// The configuration.
    pub fn config(&self) -> &GridConfig {
        &self.config
    }

    /// Current observations, `len() × feature_len()` row-major.
    pub fn features(&self) -> &[f32] {
        &self.out.features
    }

    /// Last observations of episodes that ended in the latest step (rows of
    /// other environments hold stale data).
    pub fn terminal_features(&self) -> &[f32] {
        &self.out.terminal_features
    }

    /// Rewards of the latest step.
    pub fn rewards(&self) -> &[f32] {
        &self.out.rewards
    }

    /// Which environments terminated (goal or trapped) in the latest step.
    pub fn terminated(&self) -> &[bool] {
        &self.out.terminated
    }

    /// Which environments were truncated in the latest step.
    pub fn truncated(&self) -> &[bool] {
        &self.out.truncated
    }

    /// Return of the episode that ended most recently in each environment.
    pub fn episode_returns(&self) -> &[f32] {
        &self.episode_return
    }

    /// Length of the episode that ended most recently in each environment.
    pub fn episode_lengths(&self) -> &[u32] {
        &self.episode_length
    }

    /// Whether the episode that ended most recently in each environment succeeded.
    pub fn episode_successes(&self) -> &[bool] {
        &self.episode_success
    }

    /// The worlds, for inspection.
    pub fn worlds(&self) -> &[GridWorld] {
        &self.worlds
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn vec_env_matches_single_worlds_and_auto_resets() {
        let config = GridConfig::default();
        let n = 4;
        let mut env = VecEnv::new(config, n, 11);
        let mut shadows: Vec<GridWorld> = env.worlds().to_vec();
        let mut ended = 0;
        for t in 0..500 {
            let actions: Vec<Action> = (0..n)
                .map(|i| Action::ALL[(i + t * 7 + t / 3) % 4])
                .collect();
            env.step(&actions);
            for i in 0..n {
                let outcome = shadows[i].step(actions[i]).unwrap();
                assert_eq!(env.rewards()[i], outcome.reward as f32);
                assert_eq!(env.terminated()[i], outcome.terminated);
                assert_eq!(env.truncated()[i], outcome.truncated);
                let f = env.feature_len();
                let mut want = vec![0.0; f];
                write_features(&shadows[i], &mut want);
                if outcome.done() {
                    ended += 1;
                    assert_eq!(&env.terminal_features()[i * f..(i + 1) * f], &want[..]);
                    assert_eq!(env.episode_lengths()[i], shadows[i].steps());
                    // The environment restarted on a new layout at the storage cell.
                    shadows[i] = env.worlds()[i].clone();
                    assert_eq!(shadows[i].steps(), 0);
                    assert_eq!(shadows[i].position(), (0, 0));
                    write_features(&shadows[i], &mut want);
                }
                assert_eq!(&env.features()[i * f..(i + 1) * f], &want[..]);
            }
        }
        assert!(ended > 0, "episodes of at most 100 steps must end in 500");
    }

    #[test]
    fn stepping_into_a_callers_buffers_equals_stepping_into_its_own() {
        let config = GridConfig::default();
        let (n, f) = (5, config.feature_len());
        let mut own = VecEnv::new(config, n, 3);
        let mut theirs = VecEnv::new(config, n, 3);
        let mut features = vec![0.0; n * f];
        let mut terminal = vec![0.0; n * f];
        let (mut rewards, mut terminated, mut truncated) =
            (vec![0.0; n], vec![false; n], vec![false; n]);
        theirs.observe_into(&mut features);
        assert_eq!(features, own.features());
        let mut ended = 0;
        for t in 0..400 {
            let actions: Vec<Action> = (0..n).map(|i| Action::ALL[(i * 3 + t) % 4]).collect();
            own.step(&actions);
            theirs.step_into(
                &actions,
                StepBuffers {
                    features: &mut features,
                    terminal_features: &mut terminal,
                    rewards: &mut rewards,
                    terminated: &mut terminated,
                    truncated: &mut truncated,
                },
            );
            assert_eq!(features, own.features());
            assert_eq!(rewards, own.rewards());
            assert_eq!(terminated, own.terminated());
            assert_eq!(truncated, own.truncated());
            for i in 0..n {
                if terminated[i] || truncated[i] {
                    ended += 1;
                    assert_eq!(
                        &terminal[i * f..(i + 1) * f],
                        &own.terminal_features()[i * f..(i + 1) * f]
                    );
                }
            }
        }
        assert!(ended > 0);
    }

    #[test]
    fn excluded_layouts_are_never_played() {
        let config = GridConfig::default();
        // Exclude the 200 most likely first draws of many seeds: common layouts.
        let mut excluded = HashSet::new();
        for seed in 0..2_000u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            excluded.insert(Layout::sample(&config, &mut rng).trees().to_vec());
        }
        let excluded = Arc::new(excluded);
        let mut env = VecEnv::new(config, 8, 1);
        env.exclude_layouts(Arc::clone(&excluded));
        let actions = [Action::Left; 8];
        let mut resets = 0;
        for _ in 0..2_000 {
            for w in env.worlds() {
                assert!(!excluded.contains(w.initial_trees()));
            }
            env.step(&actions);
            resets += env
                .terminated()
                .iter()
                .chain(env.truncated())
                .filter(|&&d| d)
                .count();
        }
        assert!(resets > 100);
    }

    #[test]
    fn same_seed_same_rollout() {
        let config = GridConfig::default();
        let mut a = VecEnv::new(config, 3, 5);
        let mut b = VecEnv::new(config, 3, 5);
        let mut c = VecEnv::new(config, 3, 6);
        let actions = [Action::Left, Action::Front, Action::Right];
        let mut differs = false;
        for _ in 0..300 {
            a.step(&actions);
            b.step(&actions);
            c.step(&actions);
            assert_eq!(a.features(), b.features());
            differs |= a.features() != c.features();
        }
        assert!(differs, "another seed gives other layouts");
    }

    #[test]
    fn timed_steps_report_the_options_machine_time() {
        use crate::arm::{MachineConfig, Site};
        let config = GridConfig::default();
        let site = Site::new(&config, MachineConfig::default()).unwrap();
        let mut env = VecEnv::new(config, 4, 9);
        assert!(env.durations().is_none(), "untimed by default");
        env.time_options(site.clone());
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..300 {
            let actions: Vec<Action> = (0..4)
                .map(|_| Action::ALL[rng.random_range(0..4)])
                .collect();
            let before: Vec<GridWorld> = env.worlds.clone();
            env.step(&actions);
            for (i, mut world) in before.into_iter().enumerate() {
                let (_, o) = crate::options::step_options(&mut world, &site, actions[i]).unwrap();
                assert_eq!(env.durations().unwrap()[i], o.duration() as f32);
            }
        }
        assert!(env.durations().unwrap().iter().any(|&d| d > 0.0));
    }
}
