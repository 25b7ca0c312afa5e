//! The registry's files and in-memory index.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::SystemTime;

use prost::Message;
use tandem_models::{MANIFEST_FILE, Manifest, ModelKind, WEIGHTS_FILE};
use tandem_proto::v1::{Evaluation, ModelVersion, VersionEventKind};
use tokio::sync::broadcast;

use crate::error::{MAX_MODEL_BYTES, RegistryError};
use crate::history;
use crate::live::Live;
use crate::upload::{Spooled, Upload};

/// A version's gate result, beside its checkpoint (protobuf).
const EVALUATION_FILE: &str = "evaluation.pb";

fn not_found(name: &str, version: u32) -> RegistryError {
    RegistryError::NotFound {
        name: name.to_owned(),
        version,
    }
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
    models: Mutex<BTreeMap<String, Model>>,
    events: broadcast::Sender<ModelVersion>,
}

/// One name's versions (oldest first) and its live alias.
#[derive(Debug, Default)]
struct Model {
    versions: Vec<ModelVersion>,
    live: Live,
}

impl Model {
    /// `v` as listed: marked live when it is, and then with the version a
    /// rollback returns to.
    fn show(&self, v: &ModelVersion) -> ModelVersion {
        let live = v.version == self.live.version;
        ModelVersion {
            live,
            rollback_to: if live {
                self.live.history.last().copied().unwrap_or(0)
            } else {
                0
            },
            ..v.clone()
        }
    }

    /// `version` (not 0) as a promotion's target: refused unless it is the
    /// kind of model the live version is.
    fn target(&self, name: &str, version: u32) -> Result<&ModelVersion, RegistryError> {
        let target = self
            .find(version)
            .filter(|_| version > 0)
            .ok_or_else(|| not_found(name, version))?;
        if let Some(live) = self.find(0) {
            same_kind(name, live, &target.manifest_json)?;
        }
        Ok(target)
    }

    fn find(&self, version: u32) -> Option<&ModelVersion> {
        let version = if version == 0 {
            self.live.version
        } else {
            version
        };
        self.versions.iter().find(|v| v.version == version)
    }
}

/// Whether a publication goes live.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Promotion {
    /// A candidate (live only as the first version of its name).
    #[default]
    Candidate,
    /// Live at once, past the gate (an admin's `--force`).
    Forced,
    /// Live if the live version is still this one (0: none) — a job's gate
    /// compared against it, and an admin may have moved the alias meanwhile.
    IfLiveIs(u32),
}

/// What is published besides the checkpoint.
#[derive(Debug, Clone, Default)]
pub struct Publication {
    /// Whether it goes live.
    pub promotion: Promotion,
    /// The job's gate result, kept with the version.
    pub evaluation: Option<Evaluation>,
    /// Who publishes it, for its history (see [`tandem_proto::v1::VersionEvent`]).
    pub by: String,
}

/// Why a promotion may move the alias.
#[derive(Debug, Clone)]
pub enum Approval {
    /// The gate's evaluation against the live version it names: the
    /// version goes live if it beat that version and that version is still
    /// live.
    Gate(Evaluation),
    /// Past the gate (an admin's `--force`).
    Forced,
}

/// A version a promotion would make live, and the live version a gate
/// compares it with.
#[derive(Debug, Clone)]
pub struct Candidacy {
    /// The version.
    pub version: ModelVersion,
    /// Its checkpoint directory.
    pub dir: PathBuf,
    /// The name's live version.
    pub live: ModelVersion,
    /// Its checkpoint directory.
    pub live_dir: PathBuf,
}

/// What decides whether a version beats its name's live one before a
/// promotion makes it live: in the platform, the trainer's gate, which
/// scores both as a job of the version's kind scores its candidate.
pub trait Gate: Send + Sync + std::fmt::Debug {
    /// Scores the candidacy's version beside its live one; the
    /// evaluation's `promoted` says whether it goes live, its verdict why.
    fn evaluate(&self, candidacy: &Candidacy) -> Evaluation;
}

/// Whether `name` can name a model: 1 to 64 of `a-z`, `0-9`, `-`, `_`.
pub fn valid_name(name: &str) -> bool {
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

/// Refuses `version` of `name` unless it is the kind of model the name's
/// live version `live` is, reading the same features of the same grid:
/// what the agent and the encoder need of every version of a name they
/// follow. (Its network's widths and a cVAE's history length may change.)
fn same_kind(name: &str, live: &ModelVersion, version: &str) -> Result<(), RegistryError> {
    let parse = |json: &str| serde_json::from_str::<Manifest>(json);
    let (Ok(live), Ok(new)) = (parse(&live.manifest_json), parse(version)) else {
        return Err(RegistryError::InvalidModel("manifest".to_owned()));
    };
    let other = |why: String| RegistryError::OtherKind {
        name: name.to_owned(),
        why,
    };
    if new.kind != live.kind {
        return Err(other(format!(
            "{name}@live is a {} and this is a {}",
            kind_name(live.kind),
            kind_name(new.kind)
        )));
    }
    new.check(&live.features.grid, live.features.layout)
        .map_err(|e| other(format!("against {name}@live, {e}")))
}

fn kind_name(kind: ModelKind) -> &'static str {
    match kind {
        ModelKind::Policy => "policy",
        ModelKind::Cvae => "cvae",
    }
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
    Ok(ModelVersion {
        name: name.to_owned(),
        version,
        kind: kind_name(manifest.kind).to_owned(),
        manifest_json,
        created: Some(created.into()),
        size_bytes: size,
        ..ModelVersion::default()
    })
}

impl Registry {
    /// Opens (creating if needed) a registry directory and indexes what it holds.
    ///
    /// # Errors
    /// [`RegistryError::Io`] if the directory cannot be read or created.
    pub fn open(root: &Path) -> Result<Self, RegistryError> {
        std::fs::create_dir_all(root).map_err(io(root))?;
        let mut models: BTreeMap<String, Model> = BTreeMap::new();
        for entry in std::fs::read_dir(root).map_err(io(root))? {
            let entry = entry.map_err(io(root))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            if !valid_name(&name) || !entry.path().is_dir() {
                continue;
            }
            let dir = entry.path();
            let model = models.entry(name.clone()).or_default();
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
                let mut described = describe(&name, version, manifest_json, meta.len(), created)?;
                described.evaluation = std::fs::read(path.join(EVALUATION_FILE))
                    .ok()
                    .and_then(|b| Evaluation::decode(b.as_slice()).ok());
                described.history = history::load(&path);
                model.versions.push(described);
            }
            model.versions.sort_by_key(|v| v.version);
            // A registry from before aliases serves its latest version.
            model.live = match Live::load(&dir).map_err(io(&dir))? {
                Some(live) if model.versions.iter().any(|v| v.version == live.version) => live,
                _ => Live {
                    version: model.versions.last().map_or(0, |v| v.version),
                    history: Vec::new(),
                },
            };
        }
        models.retain(|_, m| !m.versions.is_empty());
        let (events, _) = broadcast::channel(64);
        Ok(Self {
            root: root.to_owned(),
            models: Mutex::new(models),
            events,
        })
    }

    /// Publishes a new version of `name`: a candidate, or live as the
    /// name's first version.
    ///
    /// # Errors
    /// As [`Registry::publish_with`].
    pub fn publish(
        &self,
        name: &str,
        manifest_json: &str,
        weights: &[u8],
    ) -> Result<ModelVersion, RegistryError> {
        self.publish_with(name, manifest_json, weights, Publication::default())
    }

    /// Publishes a new version of `name` as `how` says. A gate's promotion
    /// that no longer holds (the alias moved since the gate compared) leaves
    /// it a candidate, and its evaluation says so.
    ///
    /// # Errors
    /// [`RegistryError::InvalidName`], [`RegistryError::InvalidModel`] for a
    /// manifest that is not a Tandem manifest or weights that are not
    /// safetensors, [`RegistryError::OtherKind`] for a model unlike the
    /// name's live one, [`RegistryError::TooLarge`], [`RegistryError::Io`].
    pub fn publish_with(
        &self,
        name: &str,
        manifest_json: &str,
        weights: &[u8],
        how: Publication,
    ) -> Result<ModelVersion, RegistryError> {
        // Validate before taking the lock or touching the disk.
        check_header(name, manifest_json)?;
        if weights.len() > MAX_MODEL_BYTES {
            return Err(RegistryError::TooLarge);
        }
        safetensors::SafeTensors::deserialize(weights)
            .map_err(|e| RegistryError::InvalidModel(format!("weights: {e}")))?;
        self.place(name, manifest_json, weights.len() as u64, how, |file| {
            std::fs::write(file, weights)
        })
    }

    /// A new upload's spool, in this registry's directory (so it is moved
    /// into place, not copied).
    ///
    /// # Errors
    /// [`RegistryError::Io`].
    pub fn upload(&self) -> Result<Upload, RegistryError> {
        Upload::begin(&self.root)
    }

    /// [`Registry::publish_with`] for weights received as an [`Upload`]
    /// (checked as they arrived): the spooled file is moved into place.
    ///
    /// # Errors
    /// As [`Registry::publish_with`].
    pub fn publish_spooled(
        &self,
        name: &str,
        manifest_json: &str,
        weights: Spooled,
        how: Publication,
    ) -> Result<ModelVersion, RegistryError> {
        check_header(name, manifest_json)?;
        let Spooled { path, len } = weights;
        self.place(name, manifest_json, len, how, |file| {
            path.persist(file).map_err(|e| e.error)
        })
    }

    /// A new version of `name` whose weights (`len` bytes) `put` writes to
    /// the path it is given; the rest as [`Registry::publish_with`] says.
    fn place(
        &self,
        name: &str,
        manifest_json: &str,
        len: u64,
        how: Publication,
        put: impl FnOnce(&Path) -> std::io::Result<()>,
    ) -> Result<ModelVersion, RegistryError> {
        let mut models = self.models.lock().unwrap_or_else(|e| e.into_inner());
        let model = models.entry(name.to_owned()).or_default();
        if let Some(live) = model.find(0) {
            same_kind(name, live, manifest_json)?;
        }
        let version = model.versions.last().map_or(1, |v| v.version + 1);
        let first = model.live.version == 0;
        let goes_live = match how.promotion {
            _ if first => true,
            Promotion::Candidate => false,
            Promotion::Forced => true,
            Promotion::IfLiveIs(expected) => expected == model.live.version,
        };
        let evaluation = how.evaluation.map(|mut e| {
            if e.promoted && !goes_live {
                e.promoted = false;
                e.verdict = format!(
                    "{}; but {name}@live moved to {name}:{} meanwhile, so it stays a candidate",
                    e.verdict, model.live.version
                );
            }
            e
        });
        let dir = self.root.join(name);
        let tmp = dir.join(format!(".{version}.partial"));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        put(&tmp.join(WEIGHTS_FILE)).map_err(io(&tmp))?;
        std::fs::write(tmp.join(MANIFEST_FILE), manifest_json).map_err(io(&tmp))?;
        if let Some(e) = &evaluation {
            std::fs::write(tmp.join(EVALUATION_FILE), e.encode_to_vec()).map_err(io(&tmp))?;
        }
        let mut events = vec![history::entry(
            VersionEventKind::Published,
            &how.by,
            evaluation.clone(),
        )];
        if goes_live {
            let kind = if how.promotion == Promotion::Forced && !first {
                VersionEventKind::Forced
            } else {
                VersionEventKind::Promoted
            };
            events.push(history::entry(kind, &how.by, None));
        }
        history::save(&tmp, &events).map_err(io(&tmp))?;
        let final_dir = dir.join(version.to_string());
        std::fs::rename(&tmp, &final_dir).map_err(io(&final_dir))?;
        let mut described = describe(
            name,
            version,
            manifest_json.to_owned(),
            len,
            SystemTime::now(),
        )?;
        described.evaluation = evaluation;
        described.history = events;
        model.versions.push(described.clone());
        if goes_live {
            self.move_live(name, model, |live| {
                live.promote(version);
            })?;
        }
        Ok(model.show(&described))
    }

    /// Moves `name`'s alias with `change`, saves it, and tells the watchers.
    fn move_live(
        &self,
        name: &str,
        model: &mut Model,
        change: impl FnOnce(&mut Live),
    ) -> Result<ModelVersion, RegistryError> {
        let mut live = model.live.clone();
        change(&mut live);
        let dir = self.root.join(name);
        live.save(&dir).map_err(io(&dir))?;
        let moved = live.version != model.live.version;
        model.live = live;
        let now = model
            .find(0)
            .map(|v| model.show(v))
            .ok_or_else(|| not_found(name, model.live.version))?;
        if moved {
            tracing::info!(name, version = now.version, "now live");
            // No subscribers is fine.
            let _ = self.events.send(now.clone());
        }
        Ok(now)
    }

    /// `name:version` and the live version a gate compares it with.
    ///
    /// # Errors
    /// [`RegistryError::NotFound`], [`RegistryError::OtherKind`] for a
    /// version unlike the live one (in a registry written before that was
    /// refused at publication).
    pub fn candidacy(&self, name: &str, version: u32) -> Result<Candidacy, RegistryError> {
        let models = self.models.lock().unwrap_or_else(|e| e.into_inner());
        let model = models.get(name).ok_or_else(|| not_found(name, version))?;
        let target = model.target(name, version)?;
        let live = model.find(0).ok_or_else(|| not_found(name, 0))?;
        let dir = |v: &ModelVersion| self.root.join(name).join(v.version.to_string());
        Ok(Candidacy {
            dir: dir(target),
            version: model.show(target),
            live_dir: dir(live),
            live: model.show(live),
        })
    }

    /// Makes `name:version` live as `approval` allows, and records who
    /// (`by`) did it in the version's history; a refusal by the gate is
    /// recorded too. The live version itself is left as it is.
    ///
    /// # Errors
    /// [`RegistryError::NotFound`], [`RegistryError::OtherKind`] (as
    /// [`Registry::candidacy`]), [`RegistryError::Refused`] when the gate's
    /// evaluation did not promote it, [`RegistryError::Moved`] when the
    /// live version is no longer the one it compared with,
    /// [`RegistryError::Io`].
    pub fn promote(
        &self,
        name: &str,
        version: u32,
        by: &str,
        approval: Approval,
    ) -> Result<ModelVersion, RegistryError> {
        let mut models = self.models.lock().unwrap_or_else(|e| e.into_inner());
        let model = models
            .get_mut(name)
            .ok_or_else(|| not_found(name, version))?;
        let target = model.target(name, version)?;
        if version == model.live.version {
            return Ok(model.show(target));
        }
        let (kind, evaluation) = match approval {
            Approval::Forced => (VersionEventKind::Forced, None),
            Approval::Gate(e) if e.live_version != model.live.version => {
                return Err(RegistryError::Moved {
                    name: name.to_owned(),
                    live: model.live.version,
                    compared: e.live_version,
                });
            }
            Approval::Gate(e) if !e.promoted => {
                let verdict = e.verdict.clone();
                self.record(name, model, version, VersionEventKind::Refused, by, Some(e))?;
                return Err(RegistryError::Refused {
                    name: name.to_owned(),
                    version,
                    verdict,
                });
            }
            Approval::Gate(e) => (VersionEventKind::Promoted, Some(e)),
        };
        self.record(name, model, version, kind, by, evaluation)?;
        self.move_live(name, model, |live| {
            live.promote(version);
        })
    }

    /// Adds an entry to the history of `name:version` (on disk first).
    fn record(
        &self,
        name: &str,
        model: &mut Model,
        version: u32,
        kind: VersionEventKind,
        by: &str,
        evaluation: Option<Evaluation>,
    ) -> Result<(), RegistryError> {
        let dir = self.root.join(name).join(version.to_string());
        let Some(v) = model.versions.iter_mut().find(|v| v.version == version) else {
            return Err(not_found(name, version));
        };
        let mut events = v.history.clone();
        events.push(history::entry(kind, by, evaluation));
        history::save(&dir, &events).map_err(io(&dir))?;
        v.history = events;
        Ok(())
    }

    /// Makes the version live before `name`'s current one live again, and
    /// records who (`by`) did it in that version's history.
    ///
    /// # Errors
    /// [`RegistryError::NotFound`] for an unknown name,
    /// [`RegistryError::NoEarlierVersion`], [`RegistryError::Io`].
    pub fn rollback(&self, name: &str, by: &str) -> Result<ModelVersion, RegistryError> {
        let mut models = self.models.lock().unwrap_or_else(|e| e.into_inner());
        let model = models.get_mut(name).ok_or_else(|| not_found(name, 0))?;
        if model.live.history.is_empty() {
            return Err(RegistryError::NoEarlierVersion {
                name: name.to_owned(),
                version: model.live.version,
            });
        }
        let previous = model.live.history.last().copied().unwrap_or_default();
        self.record(
            name,
            model,
            previous,
            VersionEventKind::RolledBack,
            by,
            None,
        )?;
        self.move_live(name, model, |live| {
            live.rollback();
        })
    }

    /// Publishes a checkpoint directory (e.g. a shipped model).
    ///
    /// # Errors
    /// As [`Registry::publish`], or [`RegistryError::Io`] reading `dir`.
    pub fn publish_dir(
        &self,
        name: &str,
        dir: &Path,
        how: Publication,
    ) -> Result<ModelVersion, RegistryError> {
        let manifest = std::fs::read_to_string(dir.join(MANIFEST_FILE)).map_err(io(dir))?;
        let weights = std::fs::read(dir.join(WEIGHTS_FILE)).map_err(io(dir))?;
        self.publish_with(name, &manifest, &weights, how)
    }

    /// Every version of `name` (of every name when empty), oldest first.
    pub fn list(&self, name: &str) -> Vec<ModelVersion> {
        let models = self.models.lock().unwrap_or_else(|e| e.into_inner());
        models
            .iter()
            .filter(|(n, _)| name.is_empty() || n.as_str() == name)
            .flat_map(|(_, model)| model.versions.iter().map(|v| model.show(v)))
            .collect()
    }

    /// The live version of `name` (of every name when empty).
    pub fn live(&self, name: &str) -> Vec<ModelVersion> {
        let models = self.models.lock().unwrap_or_else(|e| e.into_inner());
        models
            .iter()
            .filter(|(n, _)| name.is_empty() || n.as_str() == name)
            .filter_map(|(_, model)| model.find(0).map(|v| model.show(v)))
            .collect()
    }

    /// A version (0: the live one) and its directory.
    ///
    /// # Errors
    /// [`RegistryError::NotFound`].
    pub fn get(&self, name: &str, version: u32) -> Result<(ModelVersion, PathBuf), RegistryError> {
        let models = self.models.lock().unwrap_or_else(|e| e.into_inner());
        let v = models
            .get(name)
            .and_then(|model| model.find(version).map(|v| model.show(v)))
            .ok_or_else(|| not_found(name, version))?;
        let dir = self.root.join(name).join(v.version.to_string());
        Ok((v, dir))
    }

    /// Each version as it goes live.
    pub fn subscribe(&self) -> broadcast::Receiver<ModelVersion> {
        self.events.subscribe()
    }
}
