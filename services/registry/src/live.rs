//! `NAME@live`: the version of a name that is served, and the versions that
//! were live before it (what a rollback returns to), kept in
//! `ROOT/NAME/live.json` and replaced whole on every move (written beside it,
//! then renamed), so a crash leaves the old alias or the new one.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The alias file's name in a model's directory.
pub(crate) const LIVE_FILE: &str = "live.json";

/// Where a name's alias points, and where it pointed before.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Live {
    /// The live version (0: none yet).
    pub version: u32,
    /// Earlier live versions, oldest first.
    pub history: Vec<u32>,
}

impl Live {
    /// The alias in `dir`, if it was ever written.
    pub fn load(dir: &Path) -> std::io::Result<Option<Self>> {
        match std::fs::read(dir.join(LIVE_FILE)) {
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Writes the alias into `dir`, atomically.
    pub fn save(&self, dir: &Path) -> std::io::Result<()> {
        let tmp: PathBuf = dir.join(format!(".{LIVE_FILE}.partial"));
        std::fs::write(&tmp, serde_json::to_vec(self)?)?;
        std::fs::rename(&tmp, dir.join(LIVE_FILE))
    }

    /// Points the alias at `version`; `false` when it already did.
    pub fn promote(&mut self, version: u32) -> bool {
        if self.version == version {
            return false;
        }
        if self.version != 0 {
            self.history.push(self.version);
        }
        self.version = version;
        true
    }

    /// Points the alias back at the version live before; `None` when there
    /// was none.
    pub fn rollback(&mut self) -> Option<u32> {
        let previous = self.history.pop()?;
        self.version = previous;
        Some(previous)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn promotions_stack_and_rollbacks_unwind_them() {
        let mut live = Live::default();
        assert!(live.promote(1));
        assert!(!live.promote(1));
        assert!(live.promote(3));
        assert!(live.promote(2));
        assert_eq!(live.history, [1, 3]);
        assert_eq!(live.rollback(), Some(3));
        assert_eq!(live.rollback(), Some(1));
        assert_eq!(live.version, 1);
        assert_eq!(live.rollback(), None);
        assert_eq!(live.version, 1);
    }

    #[test]
    fn the_alias_survives_a_reload() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(Live::load(dir.path()).unwrap(), None);
        let live = Live {
            version: 4,
            history: vec![1, 2],
        };
        live.save(dir.path()).unwrap();
        assert_eq!(Live::load(dir.path()).unwrap(), Some(live));
        std::fs::write(dir.path().join(LIVE_FILE), b"{").unwrap();
        assert!(Live::load(dir.path()).is_err());
    }
}
