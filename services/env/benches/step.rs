//! Environment step throughput: one world, and the vectorised environment
//! with features (the training path). Target: ≥ 10 million steps/s on one core.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tandem_env::{Action, GridConfig, GridWorld, Layout, VecEnv, sample_into, write_features};

/// Random actions, drawn two bits at a time so the generator does not dominate.
fn fill_actions(rng: &mut ChaCha8Rng, actions: &mut [Action]) {
    for chunk in actions.chunks_mut(32) {
        let mut bits = rng.next_u64();
        for a in chunk {
            *a = Action::ALL[(bits & 3) as usize];
            bits >>= 2;
        }
    }
}

fn single(c: &mut Criterion) {
    let config = GridConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut world = GridWorld::new(config, &Layout::sample(&config, &mut rng));
    let mut layout = vec![0; config.cells()];
    let mut features = vec![0.0; config.feature_len()];
    let mut actions = [Action::Left; 1024];
    let mut group = c.benchmark_group("single");
    group.throughput(Throughput::Elements(actions.len() as u64));
    group.bench_function("step+features", |b| {
        b.iter(|| {
            fill_actions(&mut rng, &mut actions);
            for &a in &actions {
                let outcome = world.step(a).unwrap_or_else(|_| unreachable!());
                write_features(&world, &mut features);
                if outcome.done() {
                    sample_into(&config, &mut rng, &mut layout);
                    world.reset_from(&layout);
                }
                black_box(&features);
            }
        });
    });
    group.finish();
}

fn vectorised(c: &mut Criterion) {
    let config = GridConfig::default();
    let mut group = c.benchmark_group("vec_env");
    for n in [16usize, 64, 256] {
        let mut env = VecEnv::new(config, n, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut actions = vec![Action::Left; n];
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::new("step+features", n), &n, |b, _| {
            b.iter(|| {
                fill_actions(&mut rng, &mut actions);
                env.step(&actions);
                black_box(env.features());
            });
        });
    }
    group.finish();
}

criterion_group!(benches, single, vectorised);
criterion_main!(benches);
