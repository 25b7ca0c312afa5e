//! A model's weights on their way in: spooled to a file beside the models
//! (never held whole in memory), their safetensors header checked as soon
//! as it has arrived, so junk or an oversized model is refused after its
//! first chunk instead of after all of it.

use std::path::{Path, PathBuf};

use tokio::io::AsyncWriteExt;

use crate::error::{MAX_MODEL_BYTES, RegistryError};

/// Where uploads are spooled, under the registry's root (not a model name,
/// so the registry never lists it).
pub(crate) const SPOOL_DIR: &str = ".uploads";

/// A safetensors header may be at most this long (the safetensors crate's
/// own bound).
const MAX_HEADER_BYTES: u64 = 100_000_000;

/// Weights being received.
#[derive(Debug)]
pub struct Upload {
    file: tokio::fs::File,
    path: tempfile::TempPath,
    received: usize,
    /// The bytes so far, until the header has arrived.
    head: Vec<u8>,
    /// The whole length the header declares, once read.
    declared: Option<usize>,
}

/// Weights received whole and checked: a file to move into place.
#[derive(Debug)]
pub struct Spooled {
    pub(crate) path: tempfile::TempPath,
    pub(crate) len: u64,
}

impl Upload {
    /// Starts spooling an upload under registry `root`.
    ///
    /// # Errors
    /// [`RegistryError::Io`].
    pub fn begin(root: &Path) -> Result<Self, RegistryError> {
        let dir = root.join(SPOOL_DIR);
        let io = |source| RegistryError::Io {
            path: dir.clone(),
            source,
        };
        std::fs::create_dir_all(&dir).map_err(io)?;
        let (file, path) = tempfile::NamedTempFile::new_in(&dir)
            .map_err(io)?
            .into_parts();
        Ok(Self {
            file: tokio::fs::File::from_std(file),
            path,
            received: 0,
            head: Vec::new(),
            declared: None,
        })
    }

    /// Appends `bytes`.
    ///
    /// # Errors
    /// [`RegistryError::InvalidModel`] for bytes that are no safetensors
    /// file or more than its header declares, [`RegistryError::TooLarge`]
    /// past [`MAX_MODEL_BYTES`] (or a header that declares more),
    /// [`RegistryError::Io`].
    pub async fn push(&mut self, bytes: &[u8]) -> Result<(), RegistryError> {
        let received = self.received + bytes.len();
        if received > MAX_MODEL_BYTES {
            return Err(RegistryError::TooLarge);
        }
        if self.declared.is_none() {
            self.head.extend_from_slice(bytes);
            self.declared = declared_len(&self.head)?;
            if self.declared.is_some() {
                self.head = Vec::new();
            }
        }
        if let Some(declared) = self.declared
            && received > declared
        {
            return Err(RegistryError::InvalidModel(format!(
                "weights: more than the {declared} bytes the safetensors header declares"
            )));
        }
        // Flushed: tokio's file would otherwise keep the last chunk in its
        // own buffer, in memory, until the next write.
        let written = match self.file.write_all(bytes).await {
            Ok(()) => self.file.flush().await,
            Err(e) => Err(e),
        };
        written.map_err(|source| self.io(source))?;
        self.received = received;
        Ok(())
    }

    /// The weights, received whole.
    ///
    /// # Errors
    /// [`RegistryError::InvalidModel`] when they end short of what their
    /// header declares, [`RegistryError::Io`].
    pub async fn finish(self) -> Result<Spooled, RegistryError> {
        match self.declared {
            Some(declared) if declared == self.received => {}
            Some(declared) => {
                return Err(RegistryError::InvalidModel(format!(
                    "weights: {} bytes where the safetensors header declares {declared}",
                    self.received
                )));
            }
            None => {
                return Err(RegistryError::InvalidModel(
                    "weights: no complete safetensors header".to_owned(),
                ));
            }
        }
        self.file
            .sync_all()
            .await
            .map_err(|source| self.io(source))?;
        Ok(Spooled {
            path: self.path,
            len: self.received as u64,
        })
    }

    fn io(&self, source: std::io::Error) -> RegistryError {
        RegistryError::Io {
            path: PathBuf::from(&*self.path),
            source,
        }
    }
}

/// From the first bytes of a safetensors file (an 8-byte little-endian
/// header length, then the JSON header): the whole file's length, once the
/// header has arrived (`None` before).
///
/// # Errors
/// [`RegistryError::InvalidModel`] for a header that does not parse or
/// whose tensors' offsets do not fit together, [`RegistryError::TooLarge`]
/// for one that declares more than [`MAX_MODEL_BYTES`].
pub(crate) fn declared_len(head: &[u8]) -> Result<Option<usize>, RegistryError> {
    let Some(n) = head.get(..8) else {
        return Ok(None);
    };
    let n = u64::from_le_bytes(n.try_into().unwrap_or_else(|_| unreachable!("8 bytes")));
    if n > MAX_HEADER_BYTES {
        return Err(RegistryError::InvalidModel(
            "weights: no safetensors file (its header would be too large)".to_owned(),
        ));
    }
    let n = usize::try_from(n).map_err(|_| RegistryError::TooLarge)?;
    let Some(json) = head.get(8..8 + n) else {
        return Ok(None);
    };
    let metadata: safetensors::tensor::Metadata = serde_json::from_slice(json)
        .map_err(|e| RegistryError::InvalidModel(format!("weights: safetensors header: {e}")))?;
    let total = 8 + n + metadata.data_len();
    if total > MAX_MODEL_BYTES {
        return Err(RegistryError::TooLarge);
    }
    Ok(Some(total))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Vec<u8> {
        let data: Vec<u8> = (0..24).collect();
        let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![2, 3], &data)
            .unwrap();
        safetensors::serialize([("w", view)], None).unwrap()
    }

    #[test]
    fn the_header_says_how_long_the_file_is_once_it_has_arrived() {
        let bytes = model();
        let header =
            8 + usize::try_from(u64::from_le_bytes(bytes[..8].try_into().unwrap())).unwrap();
        assert_eq!(declared_len(&bytes[..5]).unwrap(), None);
        assert_eq!(declared_len(&bytes[..header - 1]).unwrap(), None);
        assert_eq!(declared_len(&bytes[..header]).unwrap(), Some(bytes.len()));
        assert_eq!(declared_len(&bytes).unwrap(), Some(bytes.len()));
        // Junk: a "length" far past any header.
        assert!(matches!(
            declared_len(&[0xff; 64]),
            Err(RegistryError::InvalidModel(_))
        ));
        let mut bad = bytes.clone();
        bad[9] = b'!';
        assert!(matches!(
            declared_len(&bad),
            Err(RegistryError::InvalidModel(_))
        ));
    }

    #[tokio::test]
    async fn an_upload_is_checked_as_it_arrives_and_ends_where_its_header_says() {
        let dir = tempfile::tempdir().unwrap();
        let bytes = model();
        let mut whole = Upload::begin(dir.path()).unwrap();
        for chunk in bytes.chunks(7) {
            whole.push(chunk).await.unwrap();
        }
        let spooled = whole.finish().await.unwrap();
        assert_eq!(std::fs::read(&spooled.path).unwrap(), bytes);

        let mut short = Upload::begin(dir.path()).unwrap();
        short.push(&bytes[..bytes.len() - 1]).await.unwrap();
        assert!(matches!(
            short.finish().await,
            Err(RegistryError::InvalidModel(_))
        ));
        let mut long = Upload::begin(dir.path()).unwrap();
        long.push(&bytes).await.unwrap();
        assert!(matches!(
            long.push(&[0]).await,
            Err(RegistryError::InvalidModel(_))
        ));
        let mut junk = Upload::begin(dir.path()).unwrap();
        assert!(matches!(
            junk.push(&[0xff; 4096]).await,
            Err(RegistryError::InvalidModel(_))
        ));
        drop((junk, long, spooled));
        let left = std::fs::read_dir(dir.path().join(SPOOL_DIR))
            .unwrap()
            .count();
        assert_eq!(left, 0, "a dropped upload leaves no file");
    }
}
