//! The encoder's history length reaches a running trial: after a cVAE over
//! three steps goes live, a new shared trial's every recorded `z1` is that
//! cVAE's encoding of the trial's last three steps — the window rule of
//! `tandem_models::History`, computed here apart from the platform from the
//! recorded states and proposals.

use std::collections::BTreeMap;

use rand::SeedableRng;
use tandem_env::human::GreedyPolicy;
use tandem_env::{GridConfig, Observation, human_action_from_index};
use tandem_models::{Cvae, CvaeSpec, ErrorClass, History, Policy, WindowStep};
use tandem_proto::v1::encoder_client::EncoderClient;
use tandem_proto::v1::{self, InfoRequest};
use tempfile::TempDir;

use crate::support::{run_watched, shared_spec, with_platform};
use crate::{SHIPPED, publish, wait_for_version};

/// The tandem-env observation of a recorded step's state.
fn observation(state: &v1::Observation) -> Observation {
    Observation {
        pos: [state.sector as u16, state.ring as u16],
        payload: state.payload as u8,
        s3: state.s3.iter().map(|&v| v as i16).collect(),
    }
}

/// The window step of a recorded step: its state's features, its proposal,
/// and the proposal's error against the shipped surrogate.
fn window_step(s: &v1::Step, grid: &GridConfig, surrogate: &mut Policy) -> WindowStep {
    let mut features = vec![0.0; grid.feature_len()];
    observation(s.state.as_ref().unwrap()).write_features(grid, &mut features);
    let human = human_action_from_index(i64::from(s.human_action) - 1).unwrap();
    WindowStep {
        error: ErrorClass::of(human, surrogate.greedy(&features)),
        human,
        features,
    }
}

#[test]
fn a_shared_trial_encodes_as_many_steps_as_the_live_encoder_reads() {
    with_platform(|p| async move {
        let grid = GridConfig::default();
        let dir = TempDir::new().unwrap();
        let spec = CvaeSpec::with_history(&grid, 3);
        let mut cvae = Cvae::new(spec, &mut rand_chacha::ChaCha8Rng::seed_from_u64(31));
        cvae.save(dir.path(), &grid, serde_json::json!({}), BTreeMap::new())
            .unwrap();
        let version = publish(&p.channel, "cvae", dir.path().to_str().unwrap()).await;
        wait_for_version(&p.channel, false, &format!("cvae:{version}")).await;
        let info = EncoderClient::new(p.channel.clone())
            .info(InfoRequest {})
            .await
            .unwrap()
            .into_inner();
        assert_eq!(info.history_len, 3);

        let (_, steps, _) = run_watched(
            &p.channel,
            v1::TrialSpec {
                seed: Some(9),
                ..shared_spec(v1::HumanPreset::Medium)
            },
        )
        .await;
        assert!(steps.len() > 3, "{} steps", steps.len());
        let mut surrogate = Policy::load(&std::path::Path::new(SHIPPED).join("pretrain")).unwrap();
        let mut history = History::new(3);
        for (i, s) in steps.iter().enumerate() {
            history.push(window_step(s, &grid, &mut surrogate));
            let want = cvae.encode(history.steps());
            assert_eq!(s.z1, want.to_vec(), "step {i}");
        }
        // A two-step window of the same trial is another z1: the third
        // step back is read.
        let mut short = History::new(2);
        let mut differs = false;
        for s in &steps {
            short.push(window_step(s, &grid, &mut surrogate));
            differs |= cvae.encode(short.steps()).to_vec() != s.z1;
        }
        assert!(differs, "z1 reads more than the last two steps");
    });
}
