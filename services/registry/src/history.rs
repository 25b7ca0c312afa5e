//! A version's history: its publication, each promotion (by the gate or
//! forced past it), each refusal and each rollback to it, with who did it,
//! kept in `ROOT/NAME/VERSION/history.pb` and replaced whole on every entry
//! (written beside it, then renamed), so a crash leaves the old history or
//! the new one.

use std::path::Path;
use std::time::SystemTime;

use prost::Message;
use tandem_proto::v1::{Evaluation, VersionEvent, VersionEventKind, VersionHistory};

/// The history file's name in a version's directory.
const HISTORY_FILE: &str = "history.pb";

/// An entry made now.
pub(crate) fn entry(
    kind: VersionEventKind,
    by: &str,
    evaluation: Option<Evaluation>,
) -> VersionEvent {
    VersionEvent {
        at: Some(SystemTime::now().into()),
        kind: kind.into(),
        by: by.to_owned(),
        evaluation,
    }
}

/// The history kept in a version's directory (empty for a version
/// published before histories were kept, or one whose file is unreadable).
pub(crate) fn load(dir: &Path) -> Vec<VersionEvent> {
    std::fs::read(dir.join(HISTORY_FILE))
        .ok()
        .and_then(|bytes| VersionHistory::decode(bytes.as_slice()).ok())
        .map_or_else(Vec::new, |h| h.events)
}

/// Writes `events` as the history of the version in `dir`, atomically.
pub(crate) fn save(dir: &Path, events: &[VersionEvent]) -> std::io::Result<()> {
    let tmp = dir.join(format!(".{HISTORY_FILE}.partial"));
    let history = VersionHistory {
        events: events.to_vec(),
    };
    std::fs::write(&tmp, history.encode_to_vec())?;
    std::fs::rename(&tmp, dir.join(HISTORY_FILE))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_history_survives_a_reload_and_a_missing_one_is_empty() {
        let dir = tempfile::tempdir().unwrap();
        assert!(load(dir.path()).is_empty());
        let events = [
            entry(VersionEventKind::Published, "job 7", None),
            entry(VersionEventKind::Forced, "root", None),
        ];
        save(dir.path(), &events).unwrap();
        let back = load(dir.path());
        assert_eq!(back, events);
        assert_eq!(back[1].kind(), VersionEventKind::Forced);
        std::fs::write(dir.path().join(HISTORY_FILE), b"\xff\xff").unwrap();
        assert!(load(dir.path()).is_empty());
    }
}
