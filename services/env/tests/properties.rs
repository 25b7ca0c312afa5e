//! Property tests of the grid world and the exact planner.

use proptest::prelude::*;
use rand::SeedableRng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use tandem_env::{Action, Event, GridConfig, GridWorld, Layout, Solution, plan};

fn sampled_world(config: GridConfig, seed: u64) -> GridWorld {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    GridWorld::new(config, &Layout::sample(&config, &mut rng))
}

fn action() -> impl Strategy<Value = Action> {
    (0usize..4).prop_map(|i| Action::ALL[i])
}

/// Small configurations for exhaustive comparisons.
fn small_config() -> impl Strategy<Value = GridConfig> {
    (2u16..=3, 1u16..=2, 1u8..=3, any::<bool>()).prop_map(|(n_c, n_r, p_max, wrap)| GridConfig {
        n_c,
        n_r,
        p_max,
        wrap,
        max_steps: 1_000,
    })
}

/// A small layout for `config`: one to three trees in total.
fn small_world() -> impl Strategy<Value = GridWorld> {
    small_config().prop_flat_map(|config| {
        let cells = config.cells();
        proptest::collection::vec(0u8..=2, cells - 1).prop_filter_map("needs trees", move |rest| {
            let total: u32 = rest.iter().map(|&t| u32::from(t)).sum();
            if total == 0 || total > 3 {
                return None;
            }
            let mut trees = vec![0];
            trees.extend(rest);
            Some(GridWorld::new(
                config,
                &Layout::from_flat(&config, trees).ok()?,
            ))
        })
    })
}

/// The best return of any action sequence of at most `depth` steps that
/// reaches the goal, by exhaustive search (blocked actions included).
fn brute_force(world: &GridWorld, depth: u32) -> Option<i64> {
    let mut best = None;
    for a in Action::ALL {
        let mut next = world.clone();
        let o = next.step(a).unwrap();
        let r = i64::from(o.reward);
        let value = if o.success() {
            Some(r)
        } else if o.done() || depth == 1 {
            None
        } else {
            brute_force(&next, depth - 1).map(|v| v + r)
        };
        if let Some(v) = value {
            best = Some(best.map_or(v, |b: i64| b.max(v)));
        }
    }
    best
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn trees_payload_and_stored_are_conserved(seed in any::<u64>(), actions in proptest::collection::vec(action(), 1..200)) {
        let mut w = sampled_world(GridConfig::default(), seed);
        let total = w.trees_left();
        let mut stored = 0u32;
        for a in actions {
            if w.is_done() {
                break;
            }
            let o = w.step(a).unwrap();
            if matches!(o.event, Event::Store | Event::Goal) {
                stored += u32::from(o.moved_trees);
            }
            let on_grid: u32 = w.trees().iter().map(|&t| u32::from(t)).sum();
            prop_assert_eq!(on_grid, w.trees_left());
            prop_assert_eq!(on_grid + u32::from(w.payload()) + stored, total);
        }
    }

    #[test]
    fn a_blocked_action_never_changes_the_state(seed in any::<u64>(), wrap in any::<bool>(), actions in proptest::collection::vec(action(), 1..200)) {
        let config = GridConfig { wrap, ..GridConfig::default() };
        let mut w = sampled_world(config, seed);
        for a in actions {
            if w.is_done() {
                break;
            }
            let blocked = w.blocked(a).is_some();
            let before = (w.position(), w.payload(), w.trees().to_vec());
            let o = w.step(a).unwrap();
            prop_assert_eq!(blocked, o.event.is_blocked());
            if blocked {
                prop_assert_eq!(before, (w.position(), w.payload(), w.trees().to_vec()));
                prop_assert!(o.reward <= -22);
            }
        }
    }

    /// The planner restores its scratch world with `clone_from` before every
    /// edge: after any walk, it must be the saved world again in every field
    /// (compared by `PartialEq`, which covers them all) and step as it does.
    #[test]
    fn clone_from_restores_a_world_that_has_moved_on(
        seed in any::<u64>(),
        walk in proptest::collection::vec(action(), 1..40),
        probe in action(),
    ) {
        let saved = sampled_world(GridConfig::default(), seed);
        let mut other = sampled_world(GridConfig::default(), seed ^ 0x5eed);
        for &a in &walk {
            if other.step(a).unwrap().done() {
                break;
            }
        }
        other.clone_from(&saved);
        prop_assert_eq!(&other, &saved);
        let mut fresh = saved.clone();
        prop_assert_eq!(other.step(probe).unwrap(), fresh.step(probe).unwrap());
        prop_assert_eq!(&other, &fresh);
    }

    #[test]
    fn the_plan_replayed_through_step_gives_exactly_its_return(seed in any::<u64>(), wrap in any::<bool>()) {
        let config = GridConfig { wrap, ..GridConfig::default() };
        let w = sampled_world(config, seed);
        let p = plan(&w).unwrap();
        prop_assert!(p.actions.len() <= config.max_steps as usize);
        let mut replay = w.clone();
        let mut total = 0i64;
        for (i, &a) in p.actions.iter().enumerate() {
            let o = replay.step(a).unwrap();
            prop_assert!(!o.event.is_blocked(), "the planner never takes a blocked action");
            prop_assert_eq!(o.success(), i + 1 == p.actions.len());
            total += i64::from(o.reward);
        }
        prop_assert_eq!(total, p.return_);
    }

    #[test]
    fn the_plan_beats_every_random_successful_sequence(seed in any::<u64>()) {
        let config = GridConfig { max_steps: 400, ..GridConfig::default() };
        let w = sampled_world(config, seed);
        let best = plan(&w).unwrap().return_;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 1);
        let mut successes = 0;
        for _ in 0..100 {
            // Random among the unblocked actions, so that many walks succeed.
            let mut walk = w.clone();
            let mut total = 0i64;
            while !walk.is_done() {
                let open: Vec<Action> = Action::ALL.into_iter().filter(|&a| walk.blocked(a).is_none()).collect();
                let &a = open.choose(&mut rng).unwrap();
                let o = walk.step(a).unwrap();
                total += i64::from(o.reward);
                if o.success() {
                    successes += 1;
                    prop_assert!(total <= best, "random {} > optimal {}", total, best);
                }
            }
        }
        prop_assert!(successes > 0);
    }

    #[test]
    fn on_small_grids_the_plan_equals_brute_force(w in small_world()) {
        let depth = 9;
        let p = plan(&w).unwrap();
        let brute = brute_force(&w, depth);
        if p.actions.len() <= depth as usize {
            prop_assert_eq!(brute, Some(p.return_));
        } else if let Some(b) = brute {
            prop_assert!(b <= p.return_);
        }
    }
}

#[test]
fn cost_to_go_is_consistent_with_plans_from_every_visited_state() {
    // Solving once from the start and planning afresh from later states agree.
    for seed in 0..50 {
        let w = sampled_world(GridConfig::default(), seed);
        let solution = Solution::solve(&w, tandem_env::DEFAULT_STATE_LIMIT).unwrap();
        let mut walk = w.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..10 {
            let open: Vec<Action> = Action::ALL
                .into_iter()
                .filter(|&a| walk.blocked(a).is_none())
                .collect();
            let &a = open.choose(&mut rng).unwrap();
            if walk.step(a).unwrap().done() {
                break;
            }
            let fresh = plan(&walk).unwrap();
            assert_eq!(
                solution.best_action(&walk),
                Some(fresh.actions[0]),
                "seed {seed}"
            );
        }
    }
}
