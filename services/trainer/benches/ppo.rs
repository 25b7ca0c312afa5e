//! One PPO minibatch update (batch 32, actor and critic 2×64 tanh on the 40
//! grid features, Adam): the fused engine against libtorch op by op.
//!
//! Each iteration takes the next of 16 random minibatches and sets the old
//! log-probabilities near the current policy's, as in a rollout's first
//! epoch; updating one fixed batch forever would clip every ratio, starve
//! Adam of gradients and time denormal arithmetic instead.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tandem_models::fused::{Adam, AdamConfig, Tape};
use tandem_models::{ActorCritic, ActorCriticSpec};
use tandem_trainer::ppo::{LossConfig, Minibatch, clip_grad_norm, log_softmax, ppo_loss};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

const BATCH: usize = 32;
const INPUTS: usize = 40;

/// One minibatch's inputs.
struct Batch {
    x: Vec<f32>,
    actions: Vec<u8>,
    old: Vec<f32>,
    adv: Vec<f32>,
    ret: Vec<f32>,
}

fn data(rng: &mut ChaCha8Rng) -> Batch {
    let mut normal = |n: usize| -> Vec<f32> {
        (0..n)
            .map(|_| Distribution::<f32>::sample(&StandardNormal, rng))
            .collect()
    };
    Batch {
        x: normal(BATCH * INPUTS),
        actions: (0..BATCH).map(|i| (i % 4) as u8).collect(),
        old: vec![0.25f32.ln(); BATCH],
        adv: normal(BATCH),
        ret: normal(BATCH),
    }
}

fn fused(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut net = ActorCritic::new(ActorCriticSpec::paper(INPUTS), &mut rng);
    let pool: Vec<_> = (0..16).map(|_| data(&mut rng)).collect();
    let mut next = 0usize;
    let mut old = vec![0.0f32; BATCH];
    let mut lp = [0.0f32; 4];
    let mut adam = Adam::new(AdamConfig::default(), net.params().len());
    let mut grads = vec![0.0; net.params().len()];
    let (mut ta, mut tc) = (Tape::default(), Tape::default());
    let (mut d_logits, mut d_values) = (vec![0.0; BATCH * 4], vec![0.0; BATCH]);
    let config = LossConfig {
        clip_range: 0.2,
        ent_coef: 0.0,
        vf_coef: 0.5,
    };
    c.bench_function("ppo_minibatch_update/fused", |b| {
        b.iter(|| {
            let Batch {
                x,
                actions,
                adv,
                ret,
                ..
            } = &pool[next % pool.len()];
            next += 1;
            let logits = net.actor().forward(net.params(), x, BATCH, &mut ta);
            let values = net.critic().forward(net.params(), x, BATCH, &mut tc);
            for (i, o) in old.iter_mut().enumerate() {
                log_softmax(&logits[i * 4..(i + 1) * 4], &mut lp);
                *o = lp[usize::from(actions[i])] + 0.05 * ((i % 3) as f32 - 1.0);
            }
            let mb = Minibatch {
                logits,
                values,
                actions,
                old_log_probs: &old,
                advantages: adv,
                returns: ret,
            };
            black_box(ppo_loss(&mb, &config, &mut d_logits, &mut d_values));
            grads.fill(0.0);
            net.actor()
                .backward(net.params(), &mut grads, &mut ta, &d_logits);
            net.critic()
                .backward(net.params(), &mut grads, &mut tc, &d_values);
            clip_grad_norm(&mut grads, 0.5);
            adam.step(net.params_mut(), &grads);
        });
    });
}

fn libtorch(c: &mut Criterion) {
    tch::set_num_threads(1);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let Batch {
        x,
        actions,
        old,
        adv,
        ret,
    } = data(&mut rng);
    let vs = nn::VarStore::new(Device::Cpu);
    // The same ops every iteration: libtorch's cost is dispatch, not values.
    let mlp = |p: nn::Path, out: i64| {
        nn::seq()
            .add(nn::linear(&p / "0", INPUTS as i64, 64, Default::default()))
            .add_fn(|t| t.tanh())
            .add(nn::linear(&p / "1", 64, 64, Default::default()))
            .add_fn(|t| t.tanh())
            .add(nn::linear(&p / "2", 64, out, Default::default()))
    };
    let actor = mlp(vs.root() / "actor", 4);
    let critic = mlp(vs.root() / "critic", 1);
    let mut opt = nn::Adam::default()
        .build(&vs, 1e-3)
        .unwrap_or_else(|e| panic!("{e}"));
    let xt = Tensor::from_slice(&x).reshape([BATCH as i64, INPUTS as i64]);
    let at = Tensor::from_slice(&actions.iter().map(|&a| i64::from(a)).collect::<Vec<_>>());
    let (oldt, advt, rett) = (
        Tensor::from_slice(&old),
        Tensor::from_slice(&adv),
        Tensor::from_slice(&ret),
    );
    c.bench_function("ppo_minibatch_update/tch", |b| {
        b.iter(|| {
            let lp = xt.apply(&actor).log_softmax(-1, Kind::Float);
            let lp_a = lp.gather(1, &at.unsqueeze(1), false).squeeze_dim(1);
            let ratio = (&lp_a - &oldt).exp();
            let pg = -(&ratio * &advt)
                .minimum(&(ratio.clamp(0.8, 1.2) * &advt))
                .mean(Kind::Float);
            let v = xt.apply(&critic).squeeze_dim(1);
            let vl = (&rett - v).pow_tensor_scalar(2).mean(Kind::Float);
            let loss = pg + vl * 0.5;
            opt.zero_grad();
            loss.backward();
            opt.clip_grad_norm(0.5);
            opt.step();
        });
    });
}

criterion_group!(benches, fused, libtorch);
criterion_main!(benches);
