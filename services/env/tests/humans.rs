//! The simulated humans of DESIGN §4, each checked against its distribution
//! within statistical bounds (5 standard deviations of a binomial proportion).

use std::sync::{Arc, Mutex};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::human::{Expert, Human, Idle, Noisy, PolicyHuman, Preset, RandomHuman, Replay};
use tandem_env::{Action, GridConfig, GridWorld, Layout, Observation, plan};

const N: usize = 40_000;

fn layout_world() -> GridWorld {
    let config = GridConfig::default();
    let layout = Layout::from_json(
        &config,
        r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[0,1,3],[0,0,0],[0,0,0],[0,0,0],[0,2,0]]}"#,
    )
    .unwrap();
    GridWorld::new(config, &layout)
}

fn assert_rate(name: &str, hits: usize, p: f64) {
    let rate = hits as f64 / N as f64;
    let bound = 5.0 * (p * (1.0 - p) / N as f64).sqrt();
    assert!((rate - p).abs() <= bound, "{name}: {rate} vs {p} ± {bound}");
}

/// Samples the human N times in the same state; returns counts of
/// [none, left, right, front, back] and the expert's action there.
fn sample(human: &mut dyn Human, world: &GridWorld) -> [usize; 5] {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut counts = [0; 5];
    for _ in 0..N {
        counts[human.act(world, &mut rng).map_or(0, |a| a.index() + 1)] += 1;
    }
    counts
}

fn expert_action(world: &GridWorld) -> Action {
    plan(world).unwrap().actions[0]
}

#[test]
fn expert_proposes_the_planners_action_always() {
    let w = layout_world();
    let best = expert_action(&w);
    let counts = sample(&mut Expert::new(), &w);
    assert_eq!(counts[best.index() + 1], N);
}

#[test]
fn expert_is_optimal_from_wherever_the_episode_goes() {
    // Take the expert off its plan, then follow it: it must still reach the
    // goal with the optimal return from the state it was left in.
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut w = layout_world();
    w.step(Action::Front).unwrap();
    w.step(Action::Left).unwrap();
    let optimum = plan(&w).unwrap().return_;
    let mut expert = Expert::new();
    let mut total = 0i64;
    while !w.is_done() {
        let a = expert.act(&w, &mut rng).unwrap();
        total += i64::from(w.step(a).unwrap().reward);
    }
    assert!(w.trees_left() == 0);
    assert_eq!(total, optimum);
}

#[test]
fn idle_withholds_the_action_with_its_probability() {
    let w = layout_world();
    let best = expert_action(&w);
    let counts = sample(&mut Idle::new(0.2, Expert::new()), &w);
    assert_rate("idle", counts[0], 0.2);
    assert_eq!(
        counts[0] + counts[best.index() + 1],
        N,
        "otherwise the expert's action"
    );
}

#[test]
fn noisy_perturbs_as_appendix_b() {
    // With probability p, a + U{0..3} mod 4: unchanged a quarter of the time.
    let w = layout_world();
    let best = expert_action(&w);
    let counts = sample(&mut Noisy::new(0.5, Expert::new()), &w);
    assert_eq!(counts[0], 0);
    for a in Action::ALL {
        let p = if a == best {
            0.5 + 0.5 / 4.0
        } else {
            0.5 / 4.0
        };
        assert_rate(a.name(), counts[a.index() + 1], p);
    }
}

#[test]
fn presets_have_the_papers_mixtures() {
    let w = layout_world();
    let best = expert_action(&w);
    let cases = [
        (Preset::Expert, 0.2, 1.0),
        (Preset::LeastNoisy, 0.2, 0.9 + 0.1 / 4.0),
        (Preset::Medium, 0.2, 0.5 + 0.5 / 4.0),
    ];
    for (preset, idle, agree) in cases {
        let counts = sample(preset.build().as_mut(), &w);
        assert_rate(preset.name(), counts[0], idle);
        assert_rate(
            preset.name(),
            counts[best.index() + 1],
            (1.0 - idle) * agree,
        );
    }
    let counts = sample(Preset::Random.build().as_mut(), &w);
    assert_rate("random idle", counts[0], 0.3);
    for a in Action::ALL {
        assert_rate("random", counts[a.index() + 1], 0.7 / 4.0);
    }
}

#[test]
fn random_is_uniform() {
    let w = layout_world();
    let counts = sample(&mut RandomHuman, &w);
    assert_eq!(counts[0], 0);
    for a in Action::ALL {
        assert_rate(a.name(), counts[a.index() + 1], 0.25);
    }
}

#[test]
fn presets_parse_by_name() {
    for p in Preset::ALL {
        assert_eq!(p.name().parse::<Preset>().unwrap(), p);
    }
    let err = "sloppy".parse::<Preset>().unwrap_err().to_string();
    assert!(
        err.contains("sloppy") && err.contains("least-noisy"),
        "{err}"
    );
}

#[test]
fn replay_proposes_the_most_frequent_recorded_action_and_nothing_when_unseen() {
    let mut w = layout_world();
    let here = Observation::of(&w);
    let table = Replay::from_records([
        (here.clone(), Some(Action::Front)),
        (here.clone(), Some(Action::Left)),
        (here.clone(), Some(Action::Front)),
        (here.clone(), None),
    ]);
    assert_eq!(table.len(), 1);
    let mut replay = table.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert_eq!(replay.act(&w, &mut rng), Some(Action::Front));
    w.step(Action::Right).unwrap();
    assert_eq!(replay.act(&w, &mut rng), None, "unseen state");
    // Ties go to the lower index.
    let tie = Replay::from_records([
        (here.clone(), Some(Action::Back)),
        (here.clone(), Some(Action::Right)),
    ]);
    assert_eq!(tie.lookup(&here), Some(Action::Right));
}

#[test]
fn policy_human_feeds_the_worlds_features_to_the_policy() {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let recorder = Arc::clone(&seen);
    let mut human = PolicyHuman::new(move |f: &[f32]| {
        recorder.lock().unwrap().push(f.to_vec());
        Action::Back
    });
    let mut w = layout_world();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert_eq!(human.act(&w, &mut rng), Some(Action::Back));
    w.step(Action::Left).unwrap();
    assert_eq!(human.act(&w, &mut rng), Some(Action::Back));
    let seen = seen.lock().unwrap();
    assert_eq!(seen.len(), 2);
    let mut want = vec![0.0; 40];
    tandem_env::write_features(&w, &mut want);
    assert_eq!(seen[1], want);
    assert_ne!(seen[0], seen[1]);
}
