//! π_MA's planning time per option: the joint trajectory between two
//! neighbouring key points, and a whole step seen as options (the world's
//! step, O1's trajectory and O2's time). Target: under 50 µs an option, so
//! the platform's per-step latency budget holds with options on.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::arm::{MachineConfig, Site};
use tandem_env::{Action, GridConfig, GridWorld, Layout, step_options};

fn arm(c: &mut Criterion) {
    let grid = GridConfig::default();
    let site = Site::new(&grid, MachineConfig::default())
        .expect("the default machine reaches the default grid");
    let mut group = c.benchmark_group("pi_ma");
    group.bench_function("trajectory/sector", |b| {
        b.iter(|| {
            site.trajectory(black_box((2, 1)), black_box((3, 1)))
                .duration()
        });
    });
    group.bench_function("trajectory/ring", |b| {
        b.iter(|| {
            site.trajectory(black_box((2, 0)), black_box((2, 1)))
                .duration()
        });
    });
    group.bench_function("site/new", |b| {
        b.iter(|| Site::new(black_box(&grid), MachineConfig::default()).map(|s| s.pose(0, 0)));
    });
    let layout = Layout::sample(&grid, &mut ChaCha8Rng::seed_from_u64(3));
    let mut world = GridWorld::new(grid, &layout);
    let start = world.initial_trees().to_vec();
    let actions = [Action::Left, Action::Front, Action::Right, Action::Back];
    let mut k = 0;
    group.bench_function("step_options", |b| {
        b.iter(|| {
            k = (k + 1) % actions.len();
            if world.is_done() {
                world.reset_from(&start);
            }
            step_options(&mut world, &site, actions[k]).map(|(_, o)| o.duration())
        });
    });
    group.finish();
}

criterion_group!(benches, arm);
criterion_main!(benches);
