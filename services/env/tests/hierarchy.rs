//! The hierarchy around the grid: π_MA's crane (kinematics, reach,
//! trajectories) and π_E's options and clusters over the exact plan.

use std::f64::consts::PI;

use nalgebra::Vector3;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tandem_env::arm::{ArmError, CraneConfig, Joints, MachineConfig, Site, slew_delta};
use tandem_env::{Action, GridConfig, GridWorld, Layout, Operation, option_plan, plan};

fn default_site() -> Site {
    Site::new(&GridConfig::default(), MachineConfig::default()).unwrap()
}

proptest! {
    /// Inverse kinematics undoes forward kinematics to 1e-9 over the whole
    /// reachable workspace (every pose inside the joint limits).
    #[test]
    fn kinematics_round_trip_over_the_workspace(
        slew in -PI + 1e-6..PI,
        b in 0.0f64..1.0,
        s in 0.0f64..1.0,
    ) {
        let crane = CraneConfig::default();
        let lerp = |lo: f64, hi: f64, t: f64| lo + (hi - lo) * t;
        let q = Joints::new(
            slew,
            lerp(crane.boom_joint.min, crane.boom_joint.max, b),
            lerp(crane.stick_joint.min, crane.stick_joint.max, s),
        );
        let p = crane.forward(&q);
        let back = crane.inverse(&p).unwrap();
        prop_assert!((back - q).abs().max() < 1e-9, "{q:?} -> {p:?} -> {back:?}");
        prop_assert!((crane.forward(&back) - p).norm() < 1e-9);
    }
}

#[test]
fn every_key_point_of_the_default_grid_is_reachable_at_its_cell() {
    let grid = GridConfig::default();
    let site = default_site();
    let machine = MachineConfig::default();
    assert_eq!(machine.reachable_rings(grid.n_r), grid.n_r);
    let (near, far) = machine.crane.reach_band();
    for s in 0..grid.n_c {
        for r in 0..grid.n_r {
            let p = site.key_point(s, r);
            let angle = f64::from(s) * 2.0 * PI / f64::from(grid.n_c);
            let radius = site.ring_radius(r);
            assert!(radius > near && radius < far);
            let want = Vector3::new(
                radius * angle.cos(),
                radius * angle.sin(),
                machine.crane.head_height,
            );
            assert!((p - want).norm() < 1e-9, "({s}, {r}): {p:?} vs {want:?}");
        }
    }
    // The rings split the reach band: evenly, inside it, in order.
    let width = site.ring_radius(1) - site.ring_radius(0);
    assert!((site.ring_radius(2) - site.ring_radius(1) - width).abs() < 1e-12);
    assert!(site.ring_radius(0) - width / 2.0 >= near && site.ring_radius(2) + width / 2.0 <= far);
    // Where the region follows the reach, every ring count is reachable.
    for n_r in 1..=12 {
        let grid = GridConfig { n_r, ..grid };
        assert!(Site::new(&grid, machine).is_ok(), "{n_r} rings");
    }
}

#[test]
fn a_grid_beyond_the_cranes_reach_is_refused_with_the_ring_and_the_reach() {
    // An explicit region: rings 1.7 m wide from 3 m; the crane reaches three.
    let mut placed = MachineConfig::default();
    placed.region.inner_radius = Some(3.0);
    placed.region.ring_width = Some(1.7);
    assert!(Site::new(&GridConfig::default(), placed).is_ok());
    let grid = GridConfig {
        n_r: 4,
        ..GridConfig::default()
    };
    assert_eq!(placed.reachable_rings(4), 3);
    let err = Site::new(&grid, placed).unwrap_err();
    assert!(
        matches!(
            err,
            ArmError::Unreachable {
                ring: 3,
                reachable: 3,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("ring 3"), "{err}");
    // A shorter crane reaches fewer rings of the same region.
    let mut short = placed;
    short.crane.stick = 2.0;
    assert!(short.reachable_rings(3) < 3);
    assert!(Site::new(&GridConfig::default(), short).is_err());
    // A region that starts inside the folded crane is refused at ring 0.
    let mut near = placed;
    near.region.inner_radius = Some(0.0);
    near.region.ring_width = Some(0.5);
    let err = Site::new(&GridConfig::default(), near).unwrap_err();
    assert!(
        matches!(err, ArmError::Unreachable { ring: 0, .. }),
        "{err:?}"
    );
}

/// Along π_MA's trajectories between sampled pairs of key points, no joint
/// leaves its range or exceeds its speed or acceleration; positions and
/// velocities are continuous; all joints start and end at rest, together.
#[test]
fn planned_trajectories_respect_every_limit_and_are_continuous() {
    let grid = GridConfig::default();
    let site = default_site();
    let limits = site.machine().crane.limits();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..200 {
        let mut cell = || (rng.random_range(0..grid.n_c), rng.random_range(0..grid.n_r));
        let (from, to) = (cell(), cell());
        let t = site.trajectory(from, to);
        let n = 400;
        let samples = t.samples(n);
        let dt = t.duration() / n as f64;
        let (start, end) = (samples[0], samples[n]);
        assert!(start.dq.norm() < 1e-12 && end.dq.norm() < 1e-12);
        let goal = site.pose(to.0, to.1);
        assert!(slew_delta(end.q[0], goal[0]).abs() < 1e-9);
        assert!((end.q.remove_row(0) - goal.remove_row(0)).abs().max() < 1e-9);
        for w in samples.windows(2) {
            for (j, l) in limits.iter().enumerate() {
                let (a, b) = (w[0], w[1]);
                assert!(
                    b.dq[j].abs() <= l.speed + 1e-9,
                    "joint {j} speed {}",
                    b.dq[j]
                );
                if j > 0 {
                    assert!(b.q[j] >= l.min - 1e-9 && b.q[j] <= l.max + 1e-9);
                }
                // Continuity: the step in position is what the velocities
                // allow, and velocity changes no faster than the limit.
                let dq = b.q[j] - a.q[j];
                assert!(dq.abs() <= l.speed * dt + 1e-9, "joint {j} jumps {dq}");
                assert!(
                    (b.dq[j] - a.dq[j]).abs() <= l.accel * dt + 1e-9,
                    "joint {j} accelerates {} in {dt}",
                    b.dq[j] - a.dq[j]
                );
            }
        }
        if from != to {
            assert!(t.duration() > 0.0);
        }
    }
}

/// O1 between two key points of a ring is a pure slew: the head follows
/// the envelope's circular arc at the ring's radius and the felling height.
#[test]
fn a_sector_move_follows_the_envelope_arc() {
    let site = default_site();
    let machine = site.machine();
    for ring in 0..3 {
        let t = site.trajectory((0, ring), (1, ring));
        for sample in t.samples(50) {
            let p = machine.crane.forward(&sample.q);
            assert!((p.x.hypot(p.y) - site.ring_radius(ring)).abs() < 1e-9);
            assert!((p.z - machine.crane.head_height).abs() < 1e-9);
        }
        // Wrapping from the last sector to the first slews the short way.
        let wrap = site.trajectory((7, ring), (0, ring));
        assert!((wrap.duration() - t.duration()).abs() < 1e-12);
    }
}

/// The exact plan's clusters partition its cut trees: each tree of the
/// layout is cut in exactly one cluster, every cluster but a trapped last
/// one ends with a deposit, and the clusters' rewards add up to the plan's
/// return (their times to the plan's).
#[test]
fn a_plans_clusters_partition_its_trees_and_its_return() {
    let grid = GridConfig::default();
    let site = default_site();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut multi = 0;
    for _ in 0..100 {
        let layout = Layout::sample(&grid, &mut rng);
        let world = GridWorld::new(grid, &layout);
        let p = plan(&world).unwrap();
        let options = option_plan(&world, &site, &p).unwrap();
        assert_eq!(options.steps.len(), p.actions.len());
        let mut cut = vec![0u32; world.trees().len()];
        for c in &options.clusters {
            for cell in &c.cells {
                cut[usize::from(cell.sector) * usize::from(grid.n_r) + usize::from(cell.ring)] +=
                    u32::from(cell.trees);
            }
            assert_eq!(
                c.trees,
                c.cells.iter().map(|x| u32::from(x.trees)).sum::<u32>()
            );
            let last = options.steps[c.last_step];
            assert!(
                matches!(last.operation, Operation::Deposit { trees } if u32::from(trees) == c.trees)
            );
        }
        let layout_trees: Vec<u32> = world.trees().iter().map(|&t| u32::from(t)).collect();
        assert_eq!(cut, layout_trees);
        let rewards: i64 = options.clusters.iter().map(|c| c.reward).sum();
        assert_eq!(rewards, p.return_);
        assert_eq!(
            options.return_, p.return_,
            "the replayed steps earn the plan's return"
        );
        let time: f64 = options.clusters.iter().map(|c| c.time_s).sum();
        assert!((time - options.time_s).abs() < 1e-9);
        let steps: usize = options
            .clusters
            .iter()
            .map(|c| c.last_step + 1 - c.first_step)
            .sum();
        assert_eq!(steps, p.actions.len());
        multi += usize::from(options.clusters.len() > 1);
    }
    assert!(multi > 0, "some layouts need several trips to storage");
}

#[test]
fn option_durations_come_from_the_crane_and_the_operation_times() {
    let grid = GridConfig::default();
    let site = default_site();
    let layout = Layout::from_json(
        &grid,
        r#"{"trees": [[0,0,0],[3,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
    )
    .unwrap();
    let mut world = GridWorld::new(grid, &layout);
    let times = site.machine().operations;
    let (_, cut) = tandem_env::step_options(&mut world, &site, Action::Left).unwrap();
    assert_eq!(cut.operation, Operation::Cut { trees: 3 });
    assert_eq!(cut.operation_s, 3.0 * times.cut_per_tree);
    assert_eq!(cut.motion_s, site.trajectory((0, 0), (1, 0)).duration());
    let (_, blocked) = tandem_env::step_options(&mut world, &site, Action::Back).unwrap();
    assert_eq!(
        (blocked.motion_s, blocked.operation),
        (0.0, Operation::None)
    );
    let (_, store) = tandem_env::step_options(&mut world, &site, Action::Right).unwrap();
    assert_eq!(store.operation, Operation::Deposit { trees: 3 });
    assert_eq!(store.duration(), store.motion_s + times.deposit);
}
