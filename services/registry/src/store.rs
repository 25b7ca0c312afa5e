//! The registry's files and in-memory index.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::SystemTime;

use tandem_models::{MANIFEST_FILE, Manifest, ModelKind, WEIGHTS_FILE};
use tandem_proto::v1::ModelVersion;
use tokio::sync::broadcast;

/// The largest weights file accepted (the shipped models are under 100 kB).
pub const MAX_MODEL_BYTES: usize = 256 << 20;

/// Why a registry operation failed.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// Names are lowercase letters, digits, `-` and `_`, 1 to 64 long.
    #[error("invalid model name {0:?}: use 1-64 of a-z, 0-9, '-', '_'")]
    InvalidName(String),
    /// The manifest or the weights are not a Tandem checkpoint.
    #[error("invalid model: {0}")]
    InvalidModel(String),
    /// More bytes than [`MAX_MODEL_BYTES`].
    #[error("the model is larger than {} bytes", MAX_MODEL_BYTES)]
    TooLarge,
    /// No such name or version.
    #[error("no model {name:?} version {version}")]
    NotFound {
        /// The name asked for.
        name: String,
        /// The version asked for (0: latest).
        version: u32,
    },
    /// Reading or writing files failed.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RegistryError + '_ {
    move |source| RegistryError::Io {
        path: path.to_owned(),
        source,
    }
}

/// Versioned models under one directory.
#[derive(Debug)]
pub struct Registry {
    root: PathBuf,
    versions: Mutex<BTreeMap<String, Vec<ModelVersion>>>,
    events: broadcast::Sender<ModelVersion>,
}

fn valid_name(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
}

/// Checks what an upload's header says (its name and manifest) before its
/// weights arrive.
///
/// # Errors
/// [`RegistryError::InvalidName`], [`RegistryError::InvalidModel`].
pub fn check_header(name: &str, manifest_json: &str) -> Result<(), RegistryError> {
    if !valid_name(name) {
        return Err(RegistryError::InvalidName(name.to_owned()));
    }
    describe(name, 0, manifest_json.to_owned(), 0, SystemTime::now()).map(|_| ())
}

fn describe(
    name: &str,
    version: u32,
    manifest_json: String,
    size: u64,
    created: SystemTime,
) -> Result<ModelVersion, RegistryError> {
    let manifest: Manifest = serde_json::from_str(&manifest_json)
        .map_err(|e| RegistryError::InvalidModel(format!("manifest: {e}")))?;
    let kind = match manifest.kind {
        ModelKind::Policy => "policy",
        ModelKind::Cvae => "cvae",
    };
    Ok(ModelVersion {
        name: name.to_owned(),
        version,
        kind: kind.to_owned(),
        manifest_json,
        created: Some(created.into()),
        size_bytes: size,
    })
}

impl Registry {
    /// Opens (creating if needed) a registry directory and indexes what it holds.
    ///
    /// # Errors
    /// [`RegistryError::Io`] if the directory cannot be read or created.
    pub fn open(root: &Path) -> Result<Self, RegistryError> {
        std::fs::create_dir_all(root).map_err(io(root))?;
        let mut versions: BTreeMap<String, Vec<ModelVersion>> = BTreeMap::new();
        for entry in std::fs::read_dir(root).map_err(io(root))? {
            let entry = entry.map_err(io(root))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if !valid_name(&name) || !entry.path().is_dir() {
                continue;
            }
            let dir = entry.path();
            for v in std::fs::read_dir(&dir).map_err(io(&dir))? {
                let v = v.map_err(io(&dir))?;
                let Ok(version) = v.file_name().to_string_lossy().parse::<u32>() else {
                    continue; // temporary or foreign entries
                };
                let path = v.path();
                let manifest_path = path.join(MANIFEST_FILE);
                let Ok(manifest_json) = std::fs::read_to_string(&manifest_path) else {
                    continue;
                };
                let meta = std::fs::metadata(path.join(WEIGHTS_FILE)).map_err(io(&path))?;
                let created = meta.modified().unwrap_or(SystemTime::UNIX_EPOCH);
                let described = describe(&name, version, manifest_json, meta.len(), created)?;
                versions.entry(name.clone()).or_default().push(described);
            }
        }
        for list in versions.values_mut() {
            list.sort_by_key(|v| v.version);
        }
        let (events, _) = broadcast::channel(64);
        Ok(Self {
            root: root.to_owned(),
            versions: Mutex::new(versions),
            events,
        })
    }

    /// Publishes a new version of `name`.
    ///
    /// # Errors
    /// [`RegistryError::InvalidName`], [`RegistryError::InvalidModel`] for a
    /// manifest that is not a Tandem manifest or weights that are not
    /// safetensors, [`RegistryError::TooLarge`], [`RegistryError::Io`].
    pub fn publish(
        &self,
        name: &str,
        manifest_json: &str,
        weights: &[u8],
    ) -> Result<ModelVersion, RegistryError> {
        // Validate before taking the lock or touching the disk.
        check_header(name, manifest_json)?;
        if weights.len() > MAX_MODEL_BYTES {
            return Err(RegistryError::TooLarge);
        }
        safetensors::SafeTensors::deserialize(weights)
            .map_err(|e| RegistryError::InvalidModel(format!("weights: {e}")))?;
        let mut versions = self.versions.lock().unwrap_or_else(|e| e.into_inner());
        let list = versions.entry(name.to_owned()).or_default();
        let version = list.last().map_or(1, |v| v.version + 1);
        let dir = self.root.join(name);
        let tmp = dir.join(format!(".{version}.partial"));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        std::fs::write(tmp.join(WEIGHTS_FILE), weights).map_err(io(&tmp))?;
        std::fs::write(tmp.join(MANIFEST_FILE), manifest_json).map_err(io(&tmp))?;
        let final_dir = dir.join(version.to_string());
        std::fs::rename(&tmp, &final_dir).map_err(io(&final_dir))?;
        let described = describe(
            name,
            version,
            manifest_json.to_owned(),
            weights.len() as u64,
            SystemTime::now(),
        )?;
        list.push(described.clone());
        drop(versions);
        // No subscribers is fine.
        let _ = self.events.send(described.clone());
        Ok(described)
    }

    /// Publishes a checkpoint directory (e.g. a shipped model).
    ///
    /// # Errors
    /// As [`Registry::publish`], or [`RegistryError::Io`] reading `dir`.
    pub fn publish_dir(&self, name: &str, dir: &Path) -> Result<ModelVersion, RegistryError> {
        let manifest = std::fs::read_to_string(dir.join(MANIFEST_FILE)).map_err(io(dir))?;
        let weights = std::fs::read(dir.join(WEIGHTS_FILE)).map_err(io(dir))?;
        self.publish(name, &manifest, &weights)
    }

    /// Every version of `name` (of every name when empty), oldest first.
    pub fn list(&self, name: &str) -> Vec<ModelVersion> {
        let versions = self.versions.lock().unwrap_or_else(|e| e.into_inner());
        versions
            .iter()
            .filter(|(n, _)| name.is_empty() || n.as_str() == name)
            .flat_map(|(_, list)| list.iter().cloned())
            .collect()
    }

    /// A version (0: the latest) and its directory.
    ///
    /// # Errors
    /// [`RegistryError::NotFound`].
    pub fn get(&self, name: &str, version: u32) -> Result<(ModelVersion, PathBuf), RegistryError> {
        let versions = self.versions.lock().unwrap_or_else(|e| e.into_inner());
        let found = versions.get(name).and_then(|list| {
            if version == 0 {
                list.last()
            } else {
                list.iter().find(|v| v.version == version)
            }
        });
        let v = found.cloned().ok_or_else(|| RegistryError::NotFound {
            name: name.to_owned(),
            version,
        })?;
        let dir = self.root.join(name).join(v.version.to_string());
        Ok((v, dir))
    }

    /// New versions as they are published.
    pub fn subscribe(&self) -> broadcast::Receiver<ModelVersion> {
        self.events.subscribe()
    }
}
