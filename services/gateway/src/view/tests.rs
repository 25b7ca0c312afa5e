//! Unit tests of `view`.

use tandem_wire::trial::TICK_LABEL;

use super::*;

/// Trees at (1, 0) shadow (1, 1); (2, 0) is free.
fn trial() -> v1::Trial {
    // 8 sectors × 3 rings, sector-major.
    let mut trees = vec![0; 24];
    trees[3] = 2; // (1, 0)
    trees[4] = 1; // (1, 1)
    trees[6] = 3; // (2, 0)
    v1::Trial {
        id: "t".into(),
        spec: Some(v1::TrialSpec {
            human: Some(v1::HumanSpec {
                kind: Some(v1::human_spec::Kind::Client(v1::ClientHuman {
                    name: "ada".into(),
                })),
            }),
            ..v1::TrialSpec::default()
        }),
        layout: Some(v1::Layout { trees }),
        ..v1::Trial::default()
    }
}

#[test]
fn cells_say_what_the_arm_can_reach() {
    let m = Board::new(&trial()).unwrap();
    let f = m.frame();
    assert_eq!((f.sector, f.ring, f.payload), (0, 0, 0));
    assert_eq!(f.cells[0], CellKind::Storage);
    assert_eq!(f.cells[3], CellKind::Subgoal);
    assert_eq!(f.cells[4], CellKind::Shadowed);
    assert_eq!(f.cells[6], CellKind::Subgoal);
    assert_eq!(f.cells[1], CellKind::Empty);
}

#[test]
fn a_step_is_drawn_in_its_after_state_and_a_full_head_marks_obstacles() {
    let mut m = Board::new(&trial()).unwrap();
    // left (sector 0 → 1) cut the 2 trees at (1, 0): the step says where
    // the machine is after it, and the board draws that.
    let step = v1::Step {
        state: Some(v1::Observation::default()),
        after: Some(v1::Observation {
            sector: 1,
            ring: 0,
            payload: 2,
            ..v1::Observation::default()
        }),
        executed_action: v1::Action::Left as i32,
        event: v1::Event::Cut as i32,
        trees: {
            let mut t = trial().layout.unwrap().trees;
            t[3] = 0;
            t
        },
        ..v1::Step::default()
    };
    let f = m.after(&step);
    assert_eq!((f.sector, f.ring, f.payload), (1, 0, 2));
    assert_eq!(f.trees[3], 0);
    // (1, 1) is no longer shadowed; two more fill the head (p_max 4).
    assert_eq!(f.cells[4], CellKind::Subgoal);
    let mut full = Board::new(&trial()).unwrap();
    let mut trees = trial().layout.unwrap().trees;
    trees[3] = 0;
    let f = full.observe(&v1::ObservationFrame {
        state: Some(v1::Observation {
            sector: 1,
            ring: 0,
            payload: 4,
            ..v1::Observation::default()
        }),
        trees,
        ..v1::ObservationFrame::default()
    });
    assert_eq!(f.cells[4], CellKind::Full);
    assert_eq!(f.cells[6], CellKind::Full);
}

#[test]
fn idle_ticks_move_nothing_and_blocked_actions_stay() {
    let mut m = Board::new(&trial()).unwrap();
    let layout = trial().layout.unwrap().trees;
    let idle = v1::Step {
        state: Some(v1::Observation::default()),
        executed_action: v1::Action::Front as i32,
        event: v1::Event::Idle as i32,
        trees: layout.clone(),
        ..v1::Step::default()
    };
    // A step recorded without `after` is drawn at its own state.
    let view = StepView::new(&idle, &mut m);
    assert_eq!(view.executed_action, None);
    assert!(!view.bad, "an idle tick is not a bad event");
    assert_eq!((view.frame.sector, view.frame.ring), (0, 0));
    let back = v1::Step {
        executed_action: v1::Action::Back as i32,
        event: v1::Event::OutOfBounds as i32,
        human_action: v1::Action::Back as i32,
        agent_action: v1::Action::Back as i32,
        trees: layout,
        ..idle
    };
    let view = StepView::new(&back, &mut m);
    assert_eq!((view.frame.sector, view.frame.ring), (0, 0));
    assert_eq!(view.event, "out_of_bounds");
    assert!(view.bad);
    assert!(view.followed);
    assert_eq!(view.executed_action, Some(3));
}

#[test]
fn trial_views_name_the_mode_and_the_operator() {
    let v = TrialView::new(&trial());
    assert_eq!(v.mode, Mode::Manual);
    assert_eq!(v.operator, "ada");
    assert_eq!((v.n_c, v.n_r, v.p_max), (8, 3, 4));
    // A manual trial lasts twice its steps in ticks (idle ticks count).
    assert_eq!(v.tick_limit, 2 * v.max_steps);
    let mut shared = trial();
    shared.spec.as_mut().unwrap().agent = Some(v1::AgentSpec {
        kind: Some(v1::agent_spec::Kind::ModelVersion("latest".into())),
        ..Default::default()
    });
    shared.agent_version = "shared:1".into();
    let v = TrialView::new(&shared);
    assert_eq!((v.mode, v.agent.as_str()), (Mode::Shared, "shared:1"));
    assert_eq!(v.tick_limit, v.max_steps);
}

/// A study trial, as the orchestrator holds it: the participant's code is
/// its client's name and its `operator` and `participant` labels.
fn participant_trial(code: &str) -> v1::Trial {
    let mut t = trial();
    let spec = t.spec.as_mut().unwrap();
    spec.human = Some(v1::HumanSpec {
        kind: Some(v1::human_spec::Kind::Client(v1::ClientHuman {
            name: code.into(),
        })),
    });
    spec.labels = [
        ("participant", code),
        ("operator", code),
        ("study", "trust-1"),
        ("block", "alone"),
        (TICK_LABEL, "400"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v.to_owned()))
    .collect();
    t.client = code.into();
    t.seed = 11;
    t
}

#[test]
fn a_participants_trial_shows_their_alias_and_never_their_code() {
    let code = "k7m2q9x4ab";
    let v = TrialView::new(&participant_trial(code));
    let json = serde_json::to_string(&v).unwrap();
    assert!(!json.contains(code), "{json}");
    assert_eq!(v.operator, alias(code));
    assert!(v.operator.starts_with("p-") && v.operator.len() == 8);
    // One participant, one alias; another participant, another.
    assert_eq!(alias(code), alias(code));
    assert_ne!(alias(code), alias("k7m2q9x4ac"));
    assert_eq!((v.study.as_str(), v.block.as_str()), ("trust-1", "alone"));
    assert_eq!((v.seed, v.tick_ms), (11, 400));
    // A lobby trial is lockstep unless its label says otherwise.
    assert_eq!(TrialView::new(&trial()).tick_ms, 0);
}

#[test]
fn a_manual_trial_has_no_follow_rate() {
    let metrics = v1::EpisodeMetrics {
        ha_interactions: 4,
        aa_followed: 2,
        ..v1::EpisodeMetrics::default()
    };
    let mut manual = trial();
    manual.metrics = Some(metrics);
    assert_eq!(TrialView::new(&manual).metrics.follow_rate, None);
    let mut shared = manual.clone();
    shared.spec.as_mut().unwrap().agent = Some(v1::AgentSpec {
        kind: Some(v1::agent_spec::Kind::Planner(true)),
        ..Default::default()
    });
    assert_eq!(TrialView::new(&shared).metrics.follow_rate, Some(0.5));
    shared.metrics = Some(v1::EpisodeMetrics::default());
    assert_eq!(TrialView::new(&shared).metrics.follow_rate, None);
}

/// The page gets the crane from the trial's machine: a pose in every frame
/// (the head at the end effector's key point) and each step's motion from
/// the cell before to the cell after, as π_MA plans it.
#[test]
fn frames_carry_the_cranes_pose_and_steps_its_motion() {
    let mut m = Board::new(&trial()).unwrap();
    let crane = m
        .crane()
        .expect("the default machine fits the default grid");
    let site = Site::new(
        &GridConfig::default(),
        tandem_env::arm::MachineConfig::default(),
    )
    .unwrap();
    assert_eq!(crane.ring0_m, site.ring_radius(0));
    let start = m.frame().pose.unwrap();
    assert_eq!(start.to_vec(), site.pose(0, 0).as_slice().to_vec());
    let step = v1::Step {
        state: Some(v1::Observation::default()),
        after: Some(v1::Observation {
            sector: 2,
            ring: 0,
            ..v1::Observation::default()
        }),
        executed_action: v1::Action::Left as i32,
        event: v1::Event::Move as i32,
        trees: trial().layout.unwrap().trees,
        options: Some(v1::StepOptions {
            motion_s: 1.5,
            operation: v1::Operation::None as i32,
            ..v1::StepOptions::default()
        }),
        ..v1::Step::default()
    };
    let view = StepView::new(&step, &mut m);
    let options = view.options.unwrap();
    assert_eq!(
        (options.motion_s, options.operation.as_str()),
        (1.5, "none")
    );
    let motion = &view.motion;
    assert_eq!(motion.len(), crate::crane::MOTION_SAMPLES);
    let trajectory = site.trajectory((0, 0), (2, 0));
    assert_eq!(motion[0][0], 0.0);
    assert_eq!(motion.last().unwrap()[0], trajectory.duration());
    // In between the slew passes through every angle from sector 0's to 2's.
    let slews: Vec<f64> = motion.iter().map(|s| s[1]).collect();
    assert!(slews.windows(2).all(|w| w[1] >= w[0]));
    assert!(
        slews
            .iter()
            .any(|&a| a > 0.1 && a < site.pose(2, 0)[0] - 0.1)
    );
    assert_eq!(view.frame.pose.unwrap()[0], site.pose(2, 0)[0]);
    // A trial whose machine cannot work its grid draws no crane.
    let mut far = trial();
    far.spec.as_mut().unwrap().machine = tandem_wire::json_to_struct(
        serde_json::json!({"region": {"inner_radius": 20.0, "ring_width": 1.0}}),
    );
    let board = Board::new(&far).unwrap();
    assert!(board.crane().is_none() && board.frame().pose.is_none());
}
