//! The four actions, their direction vectors, and the human's "no action".
//!
//! Directions are relative to the end effector's cell (DESIGN §2): `left` is one
//! sector counter-clockwise, `front` one ring outward. The vectors `v(a)` of
//! DESIGN §3 place left/right on the x axis and front/back on the y axis, which
//! is what the cosine reward `R2` and the human's angular error use.

use serde::{Deserialize, Serialize};

use crate::error::StepError;

/// One of the four actions of the grid world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Action {
    /// Sector `s + 1` (counter-clockwise).
    Left = 0,
    /// Sector `s - 1` (clockwise).
    Right = 1,
    /// Ring `r + 1` (outward).
    Front = 2,
    /// Ring `r - 1` (inward).
    Back = 3,
}

/// A human's proposal: an action, or `None` for "no action" (encoded as `-1`).
pub type HumanAction = Option<Action>;

impl Action {
    /// All actions in index order.
    pub const ALL: [Action; 4] = [Action::Left, Action::Right, Action::Front, Action::Back];

    /// The action with index `i` (0..=3).
    ///
    /// # Errors
    /// [`StepError::InvalidAction`] for any other index.
    pub fn from_index(i: i64) -> Result<Self, StepError> {
        match i {
            0 => Ok(Action::Left),
            1 => Ok(Action::Right),
            2 => Ok(Action::Front),
            3 => Ok(Action::Back),
            other => Err(StepError::InvalidAction(other)),
        }
    }

    /// The action's index, 0..=3.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The direction vector `v(a)` of DESIGN §3.
    pub fn vector(self) -> (i8, i8) {
        match self {
            Action::Left => (-1, 0),
            Action::Right => (1, 0),
            Action::Front => (0, 1),
            Action::Back => (0, -1),
        }
    }

    /// Human-readable name, as the CLI and web UI show it.
    pub fn name(self) -> &'static str {
        match self {
            Action::Left => "left",
            Action::Right => "right",
            Action::Front => "front",
            Action::Back => "back",
        }
    }
}

/// Decodes the wire form of a human action: `-1` is no action.
///
/// # Errors
/// [`StepError::InvalidAction`] outside `-1..=3`.
pub fn human_action_from_index(i: i64) -> Result<HumanAction, StepError> {
    if i == -1 {
        Ok(None)
    } else {
        Action::from_index(i).map(Some)
    }
}

/// Encodes a human action for the wire: `-1` for no action.
pub fn human_action_index(a: HumanAction) -> i8 {
    a.map_or(-1, |a| a as i8)
}

/// `cos ∠(v(a), v(b))`: 1 for the same direction, 0 orthogonal, -1 opposite.
pub fn cosine(a: Action, b: Action) -> f64 {
    let (ax, ay) = a.vector();
    let (bx, by) = b.vector();
    // Unit vectors: the dot product is the cosine.
    f64::from(ax * bx + ay * by)
}

/// The human's angular error in degrees against a surrogate optimal action `a*`
/// (DESIGN §3): 0, 90 or 180; `None` when the human took no action.
pub fn angle_error(a_h: HumanAction, a_star: Action) -> Option<f64> {
    a_h.map(|a| cosine(a, a_star).clamp(-1.0, 1.0).acos().to_degrees())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_round_trip_and_bad_ones_are_refused() {
        for a in Action::ALL {
            assert_eq!(Action::from_index(a.index() as i64).unwrap(), a);
        }
        assert_eq!(Action::from_index(4), Err(StepError::InvalidAction(4)));
        assert_eq!(Action::from_index(-1), Err(StepError::InvalidAction(-1)));
        assert_eq!(human_action_from_index(-1), Ok(None));
        assert_eq!(human_action_from_index(2), Ok(Some(Action::Front)));
        assert!(human_action_from_index(-2).is_err());
        assert_eq!(human_action_index(None), -1);
        assert_eq!(human_action_index(Some(Action::Back)), 3);
    }

    #[test]
    fn cosine_matches_the_geometry() {
        use Action::*;
        assert_eq!(cosine(Left, Left), 1.0);
        assert_eq!(cosine(Left, Right), -1.0);
        assert_eq!(cosine(Front, Back), -1.0);
        assert_eq!(cosine(Left, Front), 0.0);
        assert_eq!(cosine(Back, Right), 0.0);
    }

    #[test]
    fn angular_error_is_0_90_or_180() {
        use Action::*;
        assert_eq!(angle_error(Some(Front), Front), Some(0.0));
        assert!((angle_error(Some(Left), Front).unwrap() - 90.0).abs() < 1e-9);
        assert!((angle_error(Some(Right), Left).unwrap() - 180.0).abs() < 1e-9);
        assert_eq!(angle_error(None, Left), None);
    }
}
