//! The fused MLP engine against libtorch autograd: forward passes and
//! gradients agree to 1e-5.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tandem_models::fused::{Adam, AdamConfig, Tape};
use tandem_models::{ActorCritic, ActorCriticSpec};
use tandem_trainer::tch_ref::{TchActorCritic, to_vec};
use tch::{Device, Tensor};

fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| StandardNormal.sample(rng)).collect()
}

fn assert_close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * (1.0 + y.abs()),
            "{what}[{i}]: {x} vs {y}"
        );
    }
}

#[test]
fn forward_and_gradients_match_autograd() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for (inputs, batch) in [(40, 32), (50, 64), (7, 1)] {
        let spec = ActorCriticSpec::paper(inputs);
        let mut net = ActorCritic::new(spec, &mut rng);
        // Non-zero biases, so their gradients and effect are exercised.
        for p in net.params_mut().iter_mut() {
            *p += 0.05 * Distribution::<f32>::sample(&StandardNormal, &mut rng);
        }
        let x = random(&mut rng, batch * inputs);
        let w_actor = random(&mut rng, batch * 4);
        let w_critic = random(&mut rng, batch);

        // Fused: loss = Σ actor(x) ⊙ w_actor + Σ critic(x) ⊙ w_critic.
        let mut grads = vec![0.0; net.params().len()];
        let mut tape_a = Tape::default();
        let mut tape_c = Tape::default();
        let logits = net
            .actor()
            .forward(net.params(), &x, batch, &mut tape_a)
            .to_vec();
        let values = net
            .critic()
            .forward(net.params(), &x, batch, &mut tape_c)
            .to_vec();
        net.actor()
            .backward(net.params(), &mut grads, &mut tape_a, &w_actor);
        net.critic()
            .backward(net.params(), &mut grads, &mut tape_c, &w_critic);

        let reference = TchActorCritic::from_fused(&net, Device::Cpu);
        let xt = Tensor::from_slice(&x).reshape([batch as i64, inputs as i64]);
        let lt = reference.actor.forward(&xt);
        let vt = reference.critic.forward(&xt);
        let loss = (&lt * Tensor::from_slice(&w_actor).reshape([batch as i64, 4]))
            .sum(tch::Kind::Float)
            + (&vt * Tensor::from_slice(&w_critic).reshape([batch as i64, 1]))
                .sum(tch::Kind::Float);
        loss.backward();

        assert_close(&logits, &to_vec(&lt), 1e-5, "logits");
        assert_close(&values, &to_vec(&vt), 1e-5, "values");
        assert_close(&grads, &reference.grads(), 1e-5, "gradients");
    }
}

#[test]
fn adam_matches_torch_optim_adam() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let n = 50;
    let mut p = random(&mut rng, n);
    let config = AdamConfig {
        lr: 1e-2,
        ..AdamConfig::default()
    };
    let mut adam = Adam::new(config, n);
    let pt = Tensor::from_slice(&p).set_requires_grad(true);
    let vs = tch::nn::VarStore::new(Device::Cpu);
    let var = vs.root().var_copy("p", &pt);
    let mut opt = tch::nn::OptimizerConfig::build(
        tch::nn::Adam {
            eps: 1e-5,
            ..tch::nn::Adam::default()
        },
        &vs,
        1e-2,
    )
    .unwrap();
    for _ in 0..20 {
        let g = random(&mut rng, n);
        adam.step(&mut p, &g);
        opt.zero_grad();
        let loss = (&var * Tensor::from_slice(&g)).sum(tch::Kind::Float);
        loss.backward();
        opt.step();
    }
    assert_close(&p, &to_vec(&var), 1e-5, "parameters after 20 Adam steps");
}
