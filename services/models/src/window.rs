//! The one window rule of `z1` (DESIGN §5): what a step of a human's history
//! is, how many steps a window holds, and how a trial's first steps are
//! padded. Training (the trainer's windows), serving (the encoder service)
//! and simulation (the [`Seat`](crate::seat::Seat) that Stage III, Stage IV
//! and the Python package play) all build their windows here, so they cannot
//! drift apart.

use std::collections::VecDeque;

use tandem_env::{Action, HumanAction, angle_error};

/// The paper's history length `n_h` (the shipped encoder's).
pub const PAPER_HISTORY: usize = 2;

/// The longest history an encoder may have (the encoder service refuses
/// longer requests, and the orchestrator never keeps more).
pub const MAX_HISTORY: usize = 64;

/// Error classes: 0°, 90°, 180°, none.
pub const ERROR_CLASSES: usize = 4;

/// Action classes: none, left, right, front, back.
pub const ACTION_CLASSES: usize = 5;

/// The one-hot classes at the head of every window step (error, then
/// action); the step's grid features follow them.
pub const STEP_CLASSES: usize = ERROR_CLASSES + ACTION_CLASSES;

/// The human's angular error against the surrogate optimal action (DESIGN §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorClass {
    /// 0°: the surrogate's own action.
    Aligned,
    /// 90°.
    Perpendicular,
    /// 180°: the opposite way.
    Opposite,
    /// The human took no action (and the padding of a trial's first steps).
    NoAction,
}

impl ErrorClass {
    /// Every class, in index order.
    pub const ALL: [ErrorClass; ERROR_CLASSES] = [
        ErrorClass::Aligned,
        ErrorClass::Perpendicular,
        ErrorClass::Opposite,
        ErrorClass::NoAction,
    ];

    /// The class of `human` against `surrogate`.
    pub fn of(human: HumanAction, surrogate: Action) -> Self {
        match angle_error(human, surrogate) {
            None => ErrorClass::NoAction,
            Some(deg) if deg < 45.0 => ErrorClass::Aligned,
            Some(deg) if deg < 135.0 => ErrorClass::Perpendicular,
            Some(_) => ErrorClass::Opposite,
        }
    }

    /// The one-hot index (0°, 90°, 180°, none).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The class at `index`, if there is one.
    pub fn from_index(index: usize) -> Option<Self> {
        Self::ALL.get(index).copied()
    }
}

/// The one-hot index of a human action: 0 for none, `a + 1` otherwise.
pub fn action_class(human: HumanAction) -> usize {
    human.map_or(0, |a| a.index() + 1)
}

/// One step of a window: the error class, the human action, the grid features.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowStep {
    /// The human's error against the surrogate optimum.
    pub error: ErrorClass,
    /// The human's action.
    pub human: HumanAction,
    /// Grid features of the state the human acted in.
    pub features: Vec<f32>,
}

impl WindowStep {
    /// The padding before a trial's first step: no action, error "none", in
    /// the state of `first`.
    pub fn padding(first: &WindowStep) -> Self {
        Self {
            error: ErrorClass::NoAction,
            human: None,
            features: first.features.clone(),
        }
    }
}

/// A window of `len` steps from the last (up to `len`) steps of a trial,
/// oldest first, padded at the front with [`WindowStep::padding`] of the
/// oldest; `None` when `steps` is empty or longer than `len`.
pub fn padded(steps: &[WindowStep], len: usize) -> Option<Vec<WindowStep>> {
    let first = steps.first()?;
    if steps.len() > len {
        return None;
    }
    let mut out = vec![WindowStep::padding(first); len - steps.len()];
    out.extend_from_slice(steps);
    Some(out)
}

/// The last `len` steps of one trial: the history `z1` is encoded from.
#[derive(Debug, Clone, PartialEq)]
pub struct History {
    len: usize,
    steps: VecDeque<WindowStep>,
}

impl History {
    /// An empty history of `len` steps (at least one).
    pub fn new(len: usize) -> Self {
        let len = len.max(1);
        Self {
            len,
            steps: VecDeque::with_capacity(len),
        }
    }

    /// Its length `n_h`.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no step has been pushed since the trial began.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Adds the newest step, forgetting the oldest beyond `n_h`.
    pub fn push(&mut self, step: WindowStep) {
        if self.steps.len() == self.len {
            self.steps.pop_front();
        }
        self.steps.push_back(step);
    }

    /// Forgets every step (a new trial).
    pub fn clear(&mut self) {
        self.steps.clear();
    }

    /// The steps kept (up to `n_h`, oldest first, unpadded): what
    /// [`Cvae::write_window`](crate::Cvae::write_window) reads.
    pub fn steps(&mut self) -> &[WindowStep] {
        self.steps.make_contiguous()
    }

    /// The window now: `n_h` steps, padded at the front; `None` before the
    /// first step.
    pub fn window(&self) -> Option<Vec<WindowStep>> {
        let steps: Vec<WindowStep> = self.steps.iter().cloned().collect();
        padded(&steps, self.len)
    }

    /// How many of the window's steps are padding.
    pub fn padding(&self) -> usize {
        self.len - self.steps.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(error: ErrorClass, human: HumanAction, f: f32) -> WindowStep {
        WindowStep {
            error,
            human,
            features: vec![f],
        }
    }

    #[test]
    fn error_classes_follow_the_angle_to_the_surrogate() {
        use Action::*;
        assert_eq!(ErrorClass::of(Some(Left), Left), ErrorClass::Aligned);
        assert_eq!(ErrorClass::of(Some(Front), Left), ErrorClass::Perpendicular);
        assert_eq!(ErrorClass::of(Some(Right), Left), ErrorClass::Opposite);
        assert_eq!(ErrorClass::of(None, Left), ErrorClass::NoAction);
        for class in ErrorClass::ALL {
            assert_eq!(ErrorClass::from_index(class.index()), Some(class));
        }
        assert_eq!(ErrorClass::from_index(4), None);
        assert_eq!(action_class(None), 0);
        assert_eq!(action_class(Some(Back)), 4);
    }

    #[test]
    fn a_history_pads_a_trials_first_steps_and_keeps_the_last_n_h() {
        let mut h = History::new(3);
        assert_eq!(h.window(), None);
        h.push(step(ErrorClass::Aligned, Some(Action::Left), 1.0));
        let w = h.window().unwrap();
        assert_eq!(w.len(), 3);
        assert_eq!(h.padding(), 2);
        // Padding: no action, error "none", in the first step's state.
        for pad in &w[..2] {
            assert_eq!(*pad, step(ErrorClass::NoAction, None, 1.0));
        }
        assert_eq!(w[2].human, Some(Action::Left));
        for f in 2..=5 {
            h.push(step(ErrorClass::Opposite, Some(Action::Right), f as f32));
        }
        let w = h.window().unwrap();
        assert_eq!(h.padding(), 0);
        let features: Vec<f32> = w.iter().map(|s| s.features[0]).collect();
        assert_eq!(features, [3.0, 4.0, 5.0]);
        assert_eq!(h.steps(), &w[..], "a full history is its own window");
        h.clear();
        assert!(h.is_empty());
        assert_eq!(padded(&[], 2), None);
        assert_eq!(padded(&w, 2), None, "longer than the window");
    }
}
