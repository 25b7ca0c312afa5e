//! One test per rule of DESIGN §2: each event and its reward, the arm-shadow
//! rule, storage and goal, trapped, truncation, wrap and no-wrap.

use tandem_env::{Action, Blocked, Event, GridConfig, GridWorld, Layout, Status, StepError};

use Action::{Back, Front, Left, Right};

fn world(config: GridConfig, trees: &[&[i64]]) -> GridWorld {
    let nested: Vec<Vec<i64>> = trees.iter().map(|r| r.to_vec()).collect();
    GridWorld::new(config, &Layout::from_nested(&config, &nested).unwrap())
}

fn default_world(trees: &[&[i64]]) -> GridWorld {
    world(GridConfig::default(), trees)
}

const EMPTY: &[i64] = &[0, 0, 0];

#[test]
fn a_move_costs_two_and_moves_the_end_effector() {
    let mut w = default_world(&[EMPTY, EMPTY, &[0, 0, 1], EMPTY, EMPTY, EMPTY, EMPTY, EMPTY]);
    let o = w.step(Front).unwrap();
    assert_eq!((o.event, o.reward), (Event::Move, -2));
    assert_eq!(w.position(), (0, 1));
    let o = w.step(Left).unwrap();
    assert_eq!((o.event, o.reward), (Event::Move, -2));
    assert_eq!(
        w.position(),
        (1, 1),
        "left is counter-clockwise, sector + 1"
    );
    w.step(Right).unwrap();
    assert_eq!(w.position(), (0, 1), "right is sector - 1");
    w.step(Back).unwrap();
    assert_eq!(w.position(), (0, 0), "back is ring - 1");
    // Moving onto storage with an empty head is just a move.
    w.step(Front).unwrap();
    let o = w.step(Back).unwrap();
    assert_eq!((o.event, o.reward), (Event::Move, -2));
}

#[test]
fn a_cut_takes_what_fits_and_pays_twenty_a_tree_minus_the_carry() {
    let mut w = default_world(&[
        EMPTY,
        &[3, 0, 0],
        &[4, 0, 0],
        EMPTY,
        EMPTY,
        EMPTY,
        EMPTY,
        EMPTY,
    ]);
    let o = w.step(Left).unwrap();
    assert_eq!((o.event, o.reward, o.moved_trees), (Event::Cut, 60, 3));
    assert_eq!((w.payload(), w.trees_at(1, 0)), (3, 0));
    // Only one more fits (p_max = 4): 20 * 1 - 5 * 3.
    let o = w.step(Left).unwrap();
    assert_eq!((o.event, o.reward, o.moved_trees), (Event::Cut, 20 - 15, 1));
    assert_eq!((w.payload(), w.trees_at(2, 0)), (4, 3));
}

#[test]
fn carrying_costs_five_a_tree_on_every_kind_of_step() {
    let mut w = default_world(&[EMPTY, &[2, 0, 0], EMPTY, EMPTY, EMPTY, EMPTY, EMPTY, EMPTY]);
    w.step(Left).unwrap(); // payload 2
    let o = w.step(Front).unwrap();
    assert_eq!((o.event, o.reward), (Event::Move, -2 - 10));
    let o = w.step(Front).unwrap();
    let o2 = w.step(Front).unwrap();
    assert_eq!(o.reward, -12);
    assert_eq!((o2.event, o2.reward), (Event::OutOfBounds, -2 - 20 - 10));
}

#[test]
fn out_of_bounds_rings_are_blocked_and_keep_the_state() {
    let mut w = default_world(&[EMPTY, EMPTY, EMPTY, EMPTY, &[1, 0, 0], EMPTY, EMPTY, EMPTY]);
    assert_eq!(w.blocked(Back), Some(Blocked::OutOfBounds));
    let o = w.step(Back).unwrap();
    assert_eq!((o.event, o.reward), (Event::OutOfBounds, -22));
    assert_eq!(w.position(), (0, 0));
    w.step(Front).unwrap();
    w.step(Front).unwrap();
    let o = w.step(Front).unwrap();
    assert_eq!(o.event, Event::OutOfBounds, "ring n_r is outside the grid");
    assert_eq!(w.position(), (0, 2));
    assert_eq!(w.steps(), 4, "blocked steps still count");
}

#[test]
fn wrap_joins_the_first_and_last_sectors() {
    let mut w = default_world(&[EMPTY, EMPTY, EMPTY, EMPTY, &[1, 0, 0], EMPTY, EMPTY, EMPTY]);
    let o = w.step(Right).unwrap();
    assert_eq!((o.event, w.position()), (Event::Move, (7, 0)));
    let o = w.step(Left).unwrap();
    assert_eq!((o.event, w.position()), (Event::Move, (0, 0)));
}

#[test]
fn without_wrap_the_sector_edges_are_out_of_bounds() {
    let config = GridConfig {
        n_c: 3,
        wrap: false,
        ..GridConfig::default()
    };
    let mut w = world(config, &[EMPTY, &[0, 0, 1], EMPTY]);
    let o = w.step(Right).unwrap();
    assert_eq!(
        (o.event, o.reward, w.position()),
        (Event::OutOfBounds, -22, (0, 0))
    );
    w.step(Left).unwrap();
    w.step(Left).unwrap();
    assert_eq!(w.position(), (2, 0));
    assert_eq!(w.blocked(Left), Some(Blocked::OutOfBounds));
    let o = w.step(Left).unwrap();
    assert_eq!((o.event, w.position()), (Event::OutOfBounds, (2, 0)));
}

#[test]
fn trees_under_the_arm_shadow_every_ring_outside_them() {
    // Sector 1: trees in ring 0 and ring 2; ring 1 is empty but shadowed.
    let mut w = default_world(&[EMPTY, &[1, 0, 2], EMPTY, EMPTY, EMPTY, EMPTY, EMPTY, EMPTY]);
    assert!(w.arm_blocked(1, 1) && w.arm_blocked(1, 2));
    assert!(w.accessible(1, 0) && !w.accessible(1, 2));
    w.step(Front).unwrap(); // (0, 1)
    // Left into (1, 1): the arm would pass through (1, 0).
    assert_eq!(w.blocked(Left), Some(Blocked::Collision));
    let o = w.step(Left).unwrap();
    assert_eq!(
        (o.event, o.reward, w.position()),
        (Event::Collision, -22, (0, 1))
    );
    // Cut the inner trees; the outer ones become reachable.
    w.step(Back).unwrap();
    let o = w.step(Left).unwrap(); // (1, 0)
    assert_eq!(o.event, Event::Cut);
    assert!(!w.arm_blocked(1, 2) && w.accessible(1, 2));
    w.step(Front).unwrap();
    let o = w.step(Front).unwrap();
    assert_eq!((o.event, o.moved_trees), (Event::Cut, 2));
}

#[test]
fn a_full_head_turns_trees_into_obstacles() {
    let mut w = default_world(&[
        EMPTY,
        &[4, 0, 0],
        &[2, 0, 0],
        EMPTY,
        EMPTY,
        EMPTY,
        EMPTY,
        EMPTY,
    ]);
    assert!(w.is_subgoal(2, 0));
    w.step(Left).unwrap(); // payload 4 = p_max
    assert!(w.is_obstacle(2, 0) && !w.is_subgoal(2, 0));
    let o = w.step(Left).unwrap();
    assert_eq!((o.event, o.reward), (Event::Collision, -2 - 20 - 20));
    assert_eq!((w.position(), w.trees_at(2, 0)), ((1, 0), 2));
}

#[test]
fn storage_is_a_subgoal_only_while_carrying_and_the_last_store_is_the_goal() {
    let mut w = default_world(&[
        EMPTY,
        &[4, 0, 0],
        &[1, 0, 0],
        EMPTY,
        EMPTY,
        EMPTY,
        EMPTY,
        EMPTY,
    ]);
    assert!(!w.is_subgoal(0, 0));
    w.step(Left).unwrap(); // cut 4
    assert!(w.is_subgoal(0, 0));
    let o = w.step(Right).unwrap();
    assert_eq!(
        (o.event, o.reward, o.moved_trees),
        (Event::Store, 80 - 20, 4)
    );
    assert!(!o.terminated);
    assert_eq!(w.payload(), 0);
    w.step(Left).unwrap();
    w.step(Left).unwrap(); // cut 1 at (2, 0)
    w.step(Right).unwrap();
    let o = w.step(Right).unwrap();
    assert_eq!((o.event, o.reward), (Event::Goal, 20 - 5 + 400));
    assert!(o.terminated && !o.truncated && o.success());
    assert_eq!(w.status(), Status::Terminated);
    assert_eq!(w.step(Left), Err(StepError::EpisodeOver { steps: 6 }));
}

#[test]
fn being_left_with_every_action_blocked_is_trapped() {
    // One ring, no wrap: cut 4 of the 5 at (1,0), step on to (2,0); now (1,0)
    // and (3,0) are obstacles for a full head and the rings are out of bounds.
    let config = GridConfig {
        n_c: 4,
        n_r: 1,
        wrap: false,
        ..GridConfig::default()
    };
    let mut w = world(config, &[&[0], &[5], &[0], &[1]]);
    let o = w.step(Left).unwrap();
    assert_eq!((o.event, o.terminated), (Event::Cut, false));
    let o = w.step(Left).unwrap();
    assert_eq!(o.event, Event::Trapped);
    assert_eq!(
        o.reward,
        -2 - 20 - 400,
        "the move's reward plus the trap penalty"
    );
    assert!(o.terminated && !o.success());
    assert!(w.trapped());
    assert!(matches!(w.step(Right), Err(StepError::EpisodeOver { .. })));
}

#[test]
fn episodes_are_truncated_at_max_steps_without_extra_reward() {
    let config = GridConfig {
        max_steps: 3,
        ..GridConfig::default()
    };
    let mut w = world(
        config,
        &[EMPTY, EMPTY, EMPTY, EMPTY, &[1, 0, 0], EMPTY, EMPTY, EMPTY],
    );
    assert!(!w.step(Front).unwrap().truncated);
    assert!(!w.step(Back).unwrap().truncated);
    let o = w.step(Front).unwrap();
    assert!(o.truncated && !o.terminated);
    assert_eq!((o.event, o.reward), (Event::Move, -2));
    assert_eq!(w.status(), Status::Truncated);
    assert_eq!(w.step(Front), Err(StepError::EpisodeOver { steps: 3 }));
}

#[test]
fn the_goal_on_the_last_allowed_step_terminates_rather_than_truncates() {
    let config = GridConfig {
        max_steps: 2,
        ..GridConfig::default()
    };
    let mut w = world(
        config,
        &[EMPTY, &[1, 0, 0], EMPTY, EMPTY, EMPTY, EMPTY, EMPTY, EMPTY],
    );
    w.step(Left).unwrap();
    let o = w.step(Right).unwrap();
    assert!(o.terminated && !o.truncated && o.success());
}

#[test]
fn reset_starts_over_at_the_storage_cell() {
    let mut w = default_world(&[EMPTY, &[2, 0, 0], EMPTY, EMPTY, EMPTY, EMPTY, EMPTY, EMPTY]);
    let initial = w.initial_trees().to_vec();
    w.step(Left).unwrap();
    w.reset_from(&initial);
    assert_eq!((w.position(), w.payload(), w.steps()), ((0, 0), 0, 0));
    assert_eq!(w.trees(), &initial[..]);
    assert_eq!(w.status(), Status::Running);
}
