//! Unit tests of the play session.

use super::*;

#[test]
fn one_action_per_step_and_only_for_the_waiting_one() {
    let mut turn = Turn::default();
    assert_eq!(turn.act(0).unwrap_err().code, ErrorCode::WrongStep);
    turn.waiting = Some(0);
    assert_eq!(turn.act(1).unwrap_err().code, ErrorCode::WrongStep);
    turn.act(0).unwrap();
    assert_eq!(turn.act(0).unwrap_err().code, ErrorCode::AlreadyActed);
    turn.waiting = Some(1);
    // A late repeat of the last step's key is still a repeat.
    assert_eq!(turn.act(0).unwrap_err().code, ErrorCode::AlreadyActed);
    assert_eq!(turn.act(2).unwrap_err().code, ErrorCode::WrongStep);
    turn.act(1).unwrap();
}

#[test]
fn page_actions_map_onto_the_wire() {
    assert_eq!(wire_action(-1).unwrap(), v1::Action::Unspecified);
    assert_eq!(wire_action(0).unwrap(), v1::Action::Left);
    assert_eq!(wire_action(3).unwrap(), v1::Action::Back);
    assert_eq!(wire_action(4).unwrap_err().code, ErrorCode::BadAction);
}
