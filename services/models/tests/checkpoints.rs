//! Saving and loading policies and cVAEs: round trips and refusals.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::{Action, GridConfig, human_action_from_index};
use tandem_models::{
    ActorCritic, ActorCriticSpec, Cvae, CvaeSpec, ErrorClass, Features, InputLayout, ModelError,
    Policy, WindowStep, save_policy,
};
use tempfile::TempDir;

fn saved_policy(dir: &std::path::Path) -> ActorCritic {
    let grid = GridConfig::default();
    let net = ActorCritic::new(
        ActorCriticSpec::paper(40),
        &mut ChaCha8Rng::seed_from_u64(1),
    );
    let metrics = BTreeMap::from([("success_rate".to_owned(), 0.5)]);
    save_policy(
        dir,
        &net,
        Features::grid(grid),
        serde_json::json!({"note": "test"}),
        metrics,
    )
    .unwrap();
    net
}

#[test]
fn a_policy_round_trips_exactly() {
    let dir = TempDir::new().unwrap();
    let net = saved_policy(dir.path());
    let mut loaded = Policy::load(dir.path()).unwrap();
    assert_eq!(loaded.net().params(), net.params());
    assert_eq!(loaded.manifest().metrics["success_rate"], 0.5);
    assert_eq!(loaded.manifest().training["note"], "test");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["architecture"][0]["name"], "actor.0");
    assert_eq!(manifest["architecture"][0]["activation"], "tanh");
    assert_eq!(manifest["features"]["len"], 40);
    // Same greedy actions as the network it came from.
    let mut tape = tandem_models::fused::Tape::default();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..20 {
        let f: Vec<f32> = (0..40)
            .map(|_| rand::RngExt::random::<f32>(&mut rng))
            .collect();
        assert_eq!(loaded.act(&f), Action::ALL[net.greedy(&f, &mut tape)]);
    }
}

#[test]
fn a_policy_for_another_grid_or_layout_is_refused() {
    let dir = TempDir::new().unwrap();
    saved_policy(dir.path());
    let loaded = Policy::load(dir.path()).unwrap();
    let other = GridConfig {
        n_c: 6,
        ..GridConfig::default()
    };
    let err = loaded
        .manifest()
        .check(&other, InputLayout::Grid)
        .unwrap_err();
    assert!(matches!(err, ModelError::Mismatch(_)), "{err}");
    assert!(err.to_string().contains("n_c=8"), "{err}");
    let err = loaded
        .manifest()
        .check(&GridConfig::default(), InputLayout::Assist)
        .unwrap_err();
    assert!(err.to_string().contains("Assist"), "{err}");
}

#[test]
fn damaged_checkpoints_are_refused_with_the_reason() {
    let dir = TempDir::new().unwrap();
    saved_policy(dir.path());
    std::fs::write(dir.path().join("model.safetensors"), b"not safetensors").unwrap();
    let err = Policy::load(dir.path()).unwrap_err();
    assert!(matches!(err, ModelError::Weights { .. }), "{err}");

    let dir = TempDir::new().unwrap();
    saved_policy(dir.path());
    let path = dir.path().join("manifest.json");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("\"outputs\": 64", "\"outputs\": 65");
    std::fs::write(&path, text).unwrap();
    assert!(Policy::load(dir.path()).is_err());

    let dir = TempDir::new().unwrap();
    saved_policy(dir.path());
    std::fs::write(dir.path().join("manifest.json"), "{").unwrap();
    assert!(matches!(
        Policy::load(dir.path()).unwrap_err(),
        ModelError::Manifest { .. }
    ));
    let missing = TempDir::new().unwrap();
    assert!(matches!(
        Policy::load(missing.path()).unwrap_err(),
        ModelError::Io { .. }
    ));
}

#[test]
fn a_cvae_round_trips_and_is_not_a_policy() {
    let grid = GridConfig::default();
    let dir = TempDir::new().unwrap();
    let mut cvae = Cvae::new(CvaeSpec::paper(&grid), &mut ChaCha8Rng::seed_from_u64(3));
    cvae.save(dir.path(), &grid, serde_json::json!({}), BTreeMap::new())
        .unwrap();
    let (mut loaded, manifest) = Cvae::load(dir.path(), &grid).unwrap();
    assert_eq!(manifest.features.layout, InputLayout::CvaeWindow);
    assert_eq!(loaded.params(), cvae.params());
    let step = |a: i64, e: usize| WindowStep {
        error: ErrorClass::from_index(e).unwrap(),
        human: human_action_from_index(a).unwrap(),
        features: vec![0.5; 40],
    };
    let window = [step(-1, 3), step(2, 0)];
    assert_eq!(loaded.encode(&window), cvae.encode(&window));
    assert_ne!(cvae.encode(&window), cvae.encode(&[step(1, 1), step(0, 2)]));
    // A trial's first step is padded with "no action" in its own state.
    assert_eq!(
        cvae.encode(&window[1..]),
        cvae.encode(&[step(-1, 3), step(2, 0)])
    );
    assert!(Policy::load(dir.path()).is_err(), "a cVAE is not a policy");
    let other = GridConfig { n_r: 4, ..grid };
    assert!(Cvae::load(dir.path(), &other).is_err());
}

#[test]
fn a_cvae_over_a_longer_history_keeps_its_history_length() {
    let grid = GridConfig::default();
    let dir = TempDir::new().unwrap();
    let spec = CvaeSpec::with_history(&grid, 16);
    let mut cvae = Cvae::new(spec.clone(), &mut ChaCha8Rng::seed_from_u64(4));
    cvae.save(dir.path(), &grid, serde_json::json!({}), BTreeMap::new())
        .unwrap();
    let (mut loaded, manifest) = Cvae::load(dir.path(), &grid).unwrap();
    assert_eq!(loaded.spec(), &spec);
    assert_eq!(manifest.features.len, 16 * (4 + 5 + 40));
    let step = |a: i64, e: usize, f: f32| WindowStep {
        error: ErrorClass::from_index(e).unwrap(),
        human: human_action_from_index(a).unwrap(),
        features: vec![f; 40],
    };
    let window: Vec<WindowStep> = (0..16)
        .map(|i| step(i % 4, (i % 3) as usize, 0.1))
        .collect();
    assert_eq!(loaded.encode(&window), cvae.encode(&window));
    // The oldest step is read: a window that differs only there differs.
    let mut changed = window.clone();
    changed[0] = step(-1, 3, 0.9);
    assert_ne!(cvae.encode(&changed), cvae.encode(&window));
}
