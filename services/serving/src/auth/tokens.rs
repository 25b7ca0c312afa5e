//! Token files: a token's name, role and SHA-256, never the token.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::error::AuthError;
use super::role::Role;

/// One entry of a token file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenEntry {
    /// The token's name.
    pub name: String,
    /// Its role.
    pub role: Role,
    /// The hex SHA-256 of the token.
    pub sha256: String,
}

#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TokenFile {
    pub(super) tokens: Vec<TokenEntry>,
}

pub(super) fn digest(token: &str) -> String {
    Sha256::digest(token.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

pub(super) fn read_file(path: &Path) -> Result<TokenFile, AuthError> {
    let shown = path.display().to_string();
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(TokenFile::default()),
        Err(source) => {
            return Err(AuthError::Io {
                path: shown,
                source,
            });
        }
    };
    let file: TokenFile = serde_json::from_str(&text).map_err(|e| AuthError::Invalid {
        path: shown.clone(),
        reason: e.to_string(),
    })?;
    for t in &file.tokens {
        if t.sha256.len() != 64 || !t.sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(AuthError::Invalid {
                path: shown,
                reason: format!("the hash of {:?} is not 64 hex digits", t.name),
            });
        }
    }
    Ok(file)
}

fn write_file(path: &Path, file: &TokenFile) -> Result<(), AuthError> {
    let io = |source| AuthError::Io {
        path: path.display().to_string(),
        source,
    };
    let text = serde_json::to_string_pretty(file).unwrap_or_else(|e| unreachable!("{e}"));
    // Written beside and renamed: a reader never sees half a file.
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text + "\n").map_err(io)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o600)).map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)
}

/// A fresh token: `tdm_` and 64 hex digits.
pub fn fresh_token() -> String {
    let bytes: [u8; 32] = rand::random();
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    format!("tdm_{hex}")
}

/// Adds a token named `name` with `role` to the file at `path` (made if
/// missing, readable by its owner only); returns the token, which is not
/// kept anywhere.
///
/// # Errors
/// [`AuthError::Taken`] for a name in the file, or the file's error.
pub fn add_token(path: &Path, name: &str, role: Role) -> Result<String, AuthError> {
    let mut file = read_file(path)?;
    if file.tokens.iter().any(|t| t.name == name) {
        return Err(AuthError::Taken(name.to_owned()));
    }
    let token = fresh_token();
    file.tokens.push(TokenEntry {
        name: name.to_owned(),
        role,
        sha256: digest(&token),
    });
    write_file(path, &file)?;
    Ok(token)
}

/// Removes the token named `name`; whether there was one.
///
/// # Errors
/// The file's error.
pub fn remove_token(path: &Path, name: &str) -> Result<bool, AuthError> {
    let mut file = read_file(path)?;
    let before = file.tokens.len();
    file.tokens.retain(|t| t.name != name);
    if file.tokens.len() == before {
        return Ok(false);
    }
    write_file(path, &file)?;
    Ok(true)
}

/// The tokens in the file (names, roles and hashes).
///
/// # Errors
/// The file's error.
pub fn list_tokens(path: &Path) -> Result<Vec<TokenEntry>, AuthError> {
    Ok(read_file(path)?.tokens)
}
