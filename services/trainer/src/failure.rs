//! Why an episode ended unfinished (DESIGN §3: failures by cause, apart from
//! regret on finished episodes), read off the steps it executed.

use serde::{Deserialize, Serialize};
use tandem_env::{Action, Event};

use crate::stats::wilson;

/// The cause of an unfinished episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureCause {
    /// Every action became blocked (the grid's `trapped` event).
    Trapped,
    /// Out of steps with the same blocked action repeated at the end: the
    /// end effector stayed, so the observation did too.
    BlockedRepeat,
    /// Out of steps circling: since the last cut or store the end effector
    /// came back to a cell it had left (the whole state repeated).
    Circling,
    /// Out of steps on a way that did not repeat itself.
    OutOfSteps,
}

impl FailureCause {
    /// Every cause, in report order.
    pub const ALL: [FailureCause; 4] = [
        FailureCause::Trapped,
        FailureCause::BlockedRepeat,
        FailureCause::Circling,
        FailureCause::OutOfSteps,
    ];

    /// The cause's name (`trapped`, `blocked_repeat`, `circling`,
    /// `out_of_steps`).
    pub fn name(self) -> &'static str {
        match self {
            FailureCause::Trapped => "trapped",
            FailureCause::BlockedRepeat => "blocked_repeat",
            FailureCause::Circling => "circling",
            FailureCause::OutOfSteps => "out_of_steps",
        }
    }
}

/// One executed step, as the classifier reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TraceStep {
    /// The end effector's cell before the step.
    pub from: (u16, u16),
    /// The executed action.
    pub action: Action,
    /// What it did.
    pub event: Event,
}

/// The cause of an episode's failure; `None` when it reached the goal.
pub fn classify(trace: &[TraceStep], success: bool) -> Option<FailureCause> {
    if success {
        return None;
    }
    if trace.last().is_some_and(|s| s.event == Event::Trapped) {
        return Some(FailureCause::Trapped);
    }
    let start = trace
        .iter()
        .rposition(|s| matches!(s.event, Event::Cut | Event::Store))
        .map_or(0, |i| i + 1);
    let segment = &trace[start..];
    if let [.., a, b] = segment
        && a.event.is_blocked()
        && a == b
    {
        return Some(FailureCause::BlockedRepeat);
    }
    // Blocked steps stay put, so a cell left twice was come back to.
    let mut left: Vec<(u16, u16)> = Vec::new();
    let mut revisits = false;
    for s in segment.iter().filter(|s| !s.event.is_blocked()) {
        revisits |= left.contains(&s.from);
        left.push(s.from);
    }
    Some(if revisits {
        FailureCause::Circling
    } else {
        FailureCause::OutOfSteps
    })
}

/// Failures of a set of episodes, by cause.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FailureCounts {
    /// Episodes counted.
    pub episodes: u64,
    /// Trapped.
    pub trapped: u64,
    /// A blocked action repeated to the step limit.
    pub blocked_repeat: u64,
    /// Circling to the step limit.
    pub circling: u64,
    /// Out of steps otherwise.
    pub out_of_steps: u64,
}

impl FailureCounts {
    /// Counts one episode.
    pub fn record(&mut self, failure: Option<FailureCause>) {
        self.episodes += 1;
        match failure {
            None => {}
            Some(FailureCause::Trapped) => self.trapped += 1,
            Some(FailureCause::BlockedRepeat) => self.blocked_repeat += 1,
            Some(FailureCause::Circling) => self.circling += 1,
            Some(FailureCause::OutOfSteps) => self.out_of_steps += 1,
        }
    }

    /// Episodes that failed for `cause`.
    pub fn of(&self, cause: FailureCause) -> u64 {
        match cause {
            FailureCause::Trapped => self.trapped,
            FailureCause::BlockedRepeat => self.blocked_repeat,
            FailureCause::Circling => self.circling,
            FailureCause::OutOfSteps => self.out_of_steps,
        }
    }

    /// Every failed episode.
    pub fn total(&self) -> u64 {
        FailureCause::ALL.iter().map(|&c| self.of(c)).sum()
    }

    /// The failure rate's 95 % Wilson interval.
    pub fn interval(&self) -> (f64, f64) {
        wilson(self.total(), self.episodes)
    }

    /// `n/N [lo, hi]` and the causes, for people.
    pub fn describe(&self) -> String {
        let (lo, hi) = self.interval();
        let causes: Vec<String> = FailureCause::ALL
            .iter()
            .filter(|&&c| self.of(c) > 0)
            .map(|&c| format!("{} {}", c.name(), self.of(c)))
            .collect();
        format!(
            "{}/{} [{:.4}, {:.4}]{}",
            self.total(),
            self.episodes,
            lo,
            hi,
            if causes.is_empty() {
                String::new()
            } else {
                format!(" ({})", causes.join(", "))
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(from: (u16, u16), action: Action, event: Event) -> TraceStep {
        TraceStep {
            from,
            action,
            event,
        }
    }

    #[test]
    fn causes_are_told_apart() {
        let cut = step((0, 0), Action::Front, Event::Cut);
        assert_eq!(classify(&[cut], true), None);
        let trapped = [cut, step((0, 1), Action::Left, Event::Trapped)];
        assert_eq!(classify(&trapped, false), Some(FailureCause::Trapped));
        let bump = step((0, 1), Action::Left, Event::Collision);
        assert_eq!(
            classify(&[cut, bump, bump, bump], false),
            Some(FailureCause::BlockedRepeat)
        );
        // Left from (0, 1) to (1, 1), right back to (0, 1): a circle after the cut.
        let circle = [
            cut,
            step((0, 1), Action::Left, Event::Move),
            step((1, 1), Action::Right, Event::Move),
            step((0, 1), Action::Front, Event::Move),
        ];
        assert_eq!(classify(&circle, false), Some(FailureCause::Circling));
        // The same cells before the cut do not count.
        let before = [
            step((0, 0), Action::Left, Event::Move),
            step((1, 0), Action::Right, Event::Move),
            step((0, 0), Action::Front, Event::Cut),
            step((0, 1), Action::Front, Event::Move),
        ];
        assert_eq!(classify(&before, false), Some(FailureCause::OutOfSteps));
        // Two different blocked actions are not a repeat.
        let two = [cut, bump, step((0, 1), Action::Front, Event::OutOfBounds)];
        assert_eq!(classify(&two, false), Some(FailureCause::OutOfSteps));
    }

    #[test]
    fn counts_add_up_with_an_interval() {
        let mut counts = FailureCounts::default();
        for f in [
            None,
            Some(FailureCause::Circling),
            None,
            Some(FailureCause::Trapped),
        ] {
            counts.record(f);
        }
        assert_eq!((counts.episodes, counts.total()), (4, 2));
        let (lo, hi) = counts.interval();
        assert!(lo < 0.5 && hi > 0.5);
        assert!(counts.describe().contains("trapped 1, circling 1"));
    }
}
