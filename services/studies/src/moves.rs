//! One participant's moves at a time: two pages of one participant cannot
//! start two trials of one episode, while other participants' moves go on
//! beside them (a trial start that waits on a slow agent holds up only the
//! participant whose trial it is).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError, Weak};

use tokio::sync::{Mutex as MoveLock, OwnedMutexGuard};

/// A lock for each participant with a move under way.
#[derive(Debug, Default)]
pub struct Moves {
    held: Mutex<HashMap<String, Weak<MoveLock<()>>>>,
}

impl Moves {
    /// Waits until `code`'s earlier moves are done; the next one is held
    /// off until the guard drops.
    pub async fn one_at_a_time(&self, code: &str) -> OwnedMutexGuard<()> {
        let lock = {
            let mut held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
            // A lock no move holds or waits for goes.
            held.retain(|_, lock| lock.strong_count() > 0);
            match held.get(code).and_then(Weak::upgrade) {
                Some(lock) => lock,
                None => {
                    let lock = Arc::new(MoveLock::new(()));
                    held.insert(code.to_owned(), Arc::downgrade(&lock));
                    lock
                }
            }
        };
        lock.lock_owned().await
    }

    /// How many participants have a move under way or waiting.
    #[cfg(test)]
    fn under_way(&self) -> usize {
        let held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
        held.values().filter(|lock| lock.strong_count() > 0).count()
    }
}

#[cfg(test)]
mod tests {
    use std::future::Future;
    use std::pin::pin;

    use super::Moves;

    /// Whether `future` is done at its first poll (no waiting, no timing).
    async fn done_at_once<F: Future>(future: F) -> bool {
        let mut future = pin!(future);
        tokio::select! {
            biased;
            _ = &mut future => true,
            () = std::future::ready(()) => false,
        }
    }

    #[tokio::test]
    async fn a_participants_moves_wait_for_each_other_and_no_one_elses() {
        let moves = Moves::default();
        let first = moves.one_at_a_time("ada").await;
        assert!(
            done_at_once(moves.one_at_a_time("bob")).await,
            "another participant's move waited"
        );
        let mut second = pin!(moves.one_at_a_time("ada"));
        assert!(
            !done_at_once(&mut second).await,
            "the same participant's second move did not wait"
        );
        assert_eq!(moves.under_way(), 1);
        drop(first);
        let second = second.await;
        drop(second);
        assert_eq!(moves.under_way(), 0);
        assert!(done_at_once(moves.one_at_a_time("ada")).await);
    }
}
