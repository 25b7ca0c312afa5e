//! PPO: the fused loss gradients against libtorch autograd, a tiny training
//! run that learns, and determinism.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tandem_env::GridConfig;
use tandem_models::fused::Tape;
use tandem_models::{ActorCritic, ActorCriticSpec};
use tandem_trainer::eval::{EvalSet, distinct_layouts, evaluate};
use tandem_trainer::ppo::{DiscountBy, LossConfig, Minibatch, PpoConfig, log_softmax, ppo_loss};
use tandem_trainer::pretrain::{PretrainConfig, pretrain};
use tandem_trainer::tch_ref::TchActorCritic;
use tch::{Device, Kind, Tensor};

fn normal(rng: &mut ChaCha8Rng, n: usize, scale: f32) -> Vec<f32> {
    (0..n)
        .map(|_| scale * Distribution::<f32>::sample(&StandardNormal, rng))
        .collect()
}

#[test]
fn ppo_loss_gradients_match_autograd() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (inputs, batch) = (40usize, 32usize);
    let net = ActorCritic::new(ActorCriticSpec::paper(inputs), &mut rng);
    let x = normal(&mut rng, batch * inputs, 1.0);
    let actions: Vec<u8> = (0..batch).map(|i| (i * 7 % 4) as u8).collect();
    // Old log-probabilities spread so that some ratios fall outside [0.8, 1.2].
    let mut tape = Tape::default();
    let logits = net
        .actor()
        .forward(net.params(), &x, batch, &mut tape)
        .to_vec();
    let mut lp = [0.0f32; 4];
    let old: Vec<f32> = (0..batch)
        .map(|i| {
            log_softmax(&logits[i * 4..(i + 1) * 4], &mut lp);
            lp[actions[i] as usize] + 0.4 * (i as f32 / batch as f32 - 0.5)
        })
        .collect();
    let adv = normal(&mut rng, batch, 1.0);
    let ret = normal(&mut rng, batch, 2.0);
    let config = LossConfig {
        clip_range: 0.2,
        ent_coef: 0.01,
        vf_coef: 0.5,
    };

    // Fused.
    let mut tape_c = Tape::default();
    let logits = net
        .actor()
        .forward(net.params(), &x, batch, &mut tape)
        .to_vec();
    let values = net
        .critic()
        .forward(net.params(), &x, batch, &mut tape_c)
        .to_vec();
    let mut d_logits = vec![0.0; batch * 4];
    let mut d_values = vec![0.0; batch];
    let stats = ppo_loss(
        &Minibatch {
            logits: &logits,
            values: &values,
            actions: &actions,
            old_log_probs: &old,
            advantages: &adv,
            returns: &ret,
        },
        &config,
        &mut d_logits,
        &mut d_values,
    );
    assert!(
        stats.clip_fraction > 0.0 && stats.clip_fraction < 1.0,
        "{stats:?}"
    );
    let mut grads = vec![0.0; net.params().len()];
    net.actor()
        .backward(net.params(), &mut grads, &mut tape, &d_logits);
    net.critic()
        .backward(net.params(), &mut grads, &mut tape_c, &d_values);

    // libtorch, written the way Stable-Baselines3 writes it.
    let r = TchActorCritic::from_fused(&net, Device::Cpu);
    let xt = Tensor::from_slice(&x).reshape([batch as i64, inputs as i64]);
    let log_probs = r.actor.forward(&xt).log_softmax(-1, Kind::Float);
    let a = Tensor::from_slice(&actions.iter().map(|&a| i64::from(a)).collect::<Vec<_>>());
    let lp_a = log_probs.gather(1, &a.unsqueeze(1), false).squeeze_dim(1);
    let ratio = (&lp_a - Tensor::from_slice(&old)).exp();
    let advt = Tensor::from_slice(&adv);
    let surr1 = &ratio * &advt;
    let surr2 = ratio.clamp(0.8, 1.2) * &advt;
    let policy_loss = -surr1.minimum(&surr2).mean(Kind::Float);
    let entropy = -(log_probs.exp() * &log_probs).sum_dim_intlist(1, false, Kind::Float);
    let values_t = r.critic.forward(&xt).squeeze_dim(1);
    let value_loss = (Tensor::from_slice(&ret) - &values_t)
        .pow_tensor_scalar(2)
        .mean(Kind::Float);
    let loss = &policy_loss - entropy.mean(Kind::Float) * 0.01 + &value_loss * 0.5;
    loss.backward();

    assert!((stats.loss - loss.double_value(&[]) as f32).abs() < 1e-5);
    let reference = r.grads();
    for (i, (g, want)) in grads.iter().zip(&reference).enumerate() {
        assert!(
            (g - want).abs() <= 1e-5 * (1.0 + want.abs()),
            "grad {i}: {g} vs {want}"
        );
    }
}

fn small() -> PretrainConfig {
    PretrainConfig {
        grid: GridConfig {
            n_c: 4,
            n_r: 2,
            p_max: 2,
            wrap: true,
            max_steps: 40,
        },
        ppo: PpoConfig {
            n_envs: 8,
            n_steps: 128,
            ..PretrainConfig::default().ppo
        },
        steps: 40_000,
        seed: 3,
        eval_layouts: 50,
        validate_every: 5,
        validation_layouts: 30,
        ..PretrainConfig::default()
    }
}

#[test]
fn a_tiny_training_run_learns_the_task() {
    let config = small();
    let untrained = ActorCritic::new(
        ActorCriticSpec::paper(config.grid.feature_len()),
        &mut ChaCha8Rng::seed_from_u64(3),
    );
    let set = EvalSet::new(&config.grid, distinct_layouts(&config.grid, 50, 99));
    let mut tape = Tape::default();
    let mut greedy = |net: &ActorCritic| {
        let mut policy = |f: &[f32]| tandem_env::Action::ALL[net.greedy(f, &mut tape)];
        evaluate(&mut policy, &set, tandem_env::GuardRule::Greedy)
    };
    let before = greedy(&untrained);
    let result = pretrain(&config, |_| true);
    let after = greedy(&result.net);
    assert!(
        after.success_rate >= 0.8 && after.success_rate > before.success_rate + 0.3,
        "success {before:?} -> {after:?}"
    );
    assert!(after.return_ratio > 0.5, "{after:?}");
    assert!(result.progress.mean_return > result.curve[0].mean_return);
}

#[test]
fn training_is_deterministic_for_a_seed() {
    let config = PretrainConfig {
        steps: 4_096,
        validate_every: 0,
        eval_layouts: 5,
        ..small()
    };
    let a = pretrain(&config, |_| true);
    let b = pretrain(&config, |_| true);
    assert_eq!(a.net.params(), b.net.params());
    let other = pretrain(&PretrainConfig { seed: 4, ..config }, |_| true);
    assert_ne!(a.net.params(), other.net.params());
}

/// The semi-MDP discount is a real setting: with `γ` per second of machine
/// time the same seed learns different weights than with `γ` per step (the
/// advantages differ), and a run in machine time still learns the task.
/// Refused where it cannot apply.
#[test]
fn discounting_by_machine_time_changes_learning_and_still_learns() {
    let per_step = PretrainConfig {
        steps: 4_096,
        validate_every: 0,
        eval_layouts: 5,
        ..small()
    };
    let timed = PretrainConfig {
        ppo: PpoConfig {
            discount_by: DiscountBy::MachineTime { seconds: 2.0 },
            ..per_step.ppo.clone()
        },
        ..per_step.clone()
    };
    assert!(timed.timing().unwrap().is_some() && per_step.timing().unwrap().is_none());
    let a = pretrain(&per_step, |_| true);
    let b = pretrain(&timed, |_| true);
    assert_ne!(
        a.net.params(),
        b.net.params(),
        "the discount changed nothing"
    );
    let learnt = pretrain(
        &PretrainConfig {
            steps: 40_000,
            ..timed.clone()
        },
        |_| true,
    );
    assert!(learnt.eval.success_rate >= 0.8, "{:?}", learnt.eval);
    let zero = PretrainConfig {
        ppo: PpoConfig {
            discount_by: DiscountBy::MachineTime { seconds: 0.0 },
            ..per_step.ppo.clone()
        },
        ..per_step
    };
    assert!(zero.timing().unwrap_err().contains("positive"));
}
