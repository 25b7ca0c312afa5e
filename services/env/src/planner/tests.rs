//! Unit tests of `planner`.

use super::*;
use crate::Layout;

fn world(config: GridConfig, text: &str) -> GridWorld {
    GridWorld::new(config, &Layout::from_json(&config, text).unwrap())
}

#[test]
fn single_tree_next_door() {
    let w = world(
        GridConfig::default(),
        r#"{"trees": [[0,0,0],[3,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
    );
    let p = plan(&w).unwrap();
    assert_eq!(p.actions, vec![Action::Left, Action::Right]);
    // cut 3: +60; store 3 with payload 3: 60 - 15 + 400.
    assert_eq!(p.return_, 60 + 60 - 15 + 400);
}

#[test]
fn shadowed_trees_are_cut_inner_first_and_capacity_forces_two_trips() {
    let w = world(
        GridConfig::default(),
        r#"{"trees": [[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[3,3,0]]}"#,
    );
    let p = plan(&w).unwrap();
    let mut replay = w.clone();
    let mut total = 0i64;
    for &a in &p.actions {
        total += i64::from(replay.step(a).unwrap().reward);
    }
    assert_eq!(replay.status(), crate::Status::Terminated);
    assert_eq!(total, p.return_);
    // Right to (7,0) cuts 3; (7,1) still has room for 1; two stores needed.
    assert_eq!(p.actions[0], Action::Right);
    let stores = p
        .actions
        .iter()
        .scan(w.clone(), |world, &a| Some(world.step(a).unwrap().event))
        .filter(|e| matches!(e, Event::Store | Event::Goal))
        .count();
    assert_eq!(stores, 2);
}

#[test]
fn oversized_layouts_are_refused() {
    let config = GridConfig {
        n_c: 8,
        n_r: 3,
        ..GridConfig::default()
    };
    let text = r#"{"trees": [[0,200,200],[200,200,200],[200,200,200],[200,200,200],[200,200,200],[200,200,200],[200,200,200],[200,200,200]]}"#;
    let w = world(config, text);
    assert!(matches!(
        Solution::solve(&w, 10_000),
        Err(PlanError::TooLarge { .. })
    ));
    // Encodable, but more reachable states than the budget.
    let w = world(
        GridConfig::default(),
        r#"{"trees": [[0,4,4],[4,4,4],[0,0,0],[4,4,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
    );
    assert_eq!(
        Solution::solve(&w, 1_000).unwrap_err(),
        PlanError::TooLarge { limit: 1_000 }
    );
}

#[test]
fn best_action_follows_the_plan_and_recovers_after_a_detour() {
    let w = world(
        GridConfig::default(),
        r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[1,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
    );
    let solution = Solution::solve(&w, DEFAULT_STATE_LIMIT).unwrap();
    assert_eq!(solution.best_action(&w), Some(solution.plan().actions[0]));
    // Wander off, then ask again: the answer is the optimum from there.
    let mut detour = w.clone();
    detour.step(Action::Front).unwrap();
    detour.step(Action::Front).unwrap();
    let from_here = plan(&detour).unwrap();
    assert_eq!(solution.best_action(&detour), Some(from_here.actions[0]));
}

#[test]
fn optimal_actions_are_every_tie_and_include_the_plan() {
    let config = GridConfig::default();
    // One tree diagonal from storage: left-then-front and front-then-left tie.
    let layout = Layout::from_json(
        &config,
        r#"{"trees": [[0,0,0],[0,1,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
    )
    .unwrap();
    let world = GridWorld::new(config, &layout);
    let solution = Solution::solve(&world, DEFAULT_STATE_LIMIT).unwrap();
    let best = solution.optimal_actions(&world).unwrap();
    assert_eq!(
        best,
        [true, false, true, false],
        "left and front tie, right and back do not"
    );
    let planned = solution.best_action(&world).unwrap();
    assert!(best[planned.index()]);
    // Once the head holds the tree, only the way back to storage is optimal.
    let mut w = world.clone();
    w.step(Action::Left).unwrap();
    w.step(Action::Front).unwrap();
    assert_eq!(w.payload(), 1);
    let best = solution.optimal_actions(&w).unwrap();
    assert_eq!(best.iter().filter(|&&b| b).count(), 2, "{best:?}");
    assert!(best[Action::Back.index()] && best[Action::Right.index()]);
}
