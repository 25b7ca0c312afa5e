//! The exact planner's solve time on sampled default layouts: once a trial
//! for every planner-driven simulated human, the largest single share of a
//! platform step's server CPU in `tandem bench platform` (docs/benchmarks.md,
//! "Where a step's time goes").

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::{DEFAULT_STATE_LIMIT, GridConfig, GridWorld, Layout, Solution};

fn solve(c: &mut Criterion) {
    let config = GridConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let worlds: Vec<GridWorld> = (0..32)
        .map(|_| GridWorld::new(config, &Layout::sample(&config, &mut rng)))
        .collect();
    let states: usize = worlds
        .iter()
        .map(|w| {
            Solution::solve(w, DEFAULT_STATE_LIMIT)
                .expect("sampled layouts are solvable")
                .states()
        })
        .sum();
    println!(
        "planner: {} states a layout on average",
        states / worlds.len()
    );
    let mut group = c.benchmark_group("planner");
    group.throughput(Throughput::Elements(worlds.len() as u64));
    group.bench_function("solve/default", |b| {
        b.iter(|| {
            for w in &worlds {
                black_box(
                    Solution::solve(black_box(w), DEFAULT_STATE_LIMIT)
                        .expect("sampled layouts are solvable"),
                );
            }
        });
    });
    group.finish();
}

criterion_group!(benches, solve);
criterion_main!(benches);
