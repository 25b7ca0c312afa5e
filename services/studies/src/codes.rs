//! Participant codes (the part of a link that labels the data) and the
//! salted hashes that stand for recruitment ids.

use rand::RngExt;
use sha2::{Digest, Sha256};

/// A participant code's letters: no 0/o, 1/l/i, so one read aloud or typed
/// from paper is not mistaken.
const CODE_ALPHABET: &[u8] = b"23456789abcdefghjkmnpqrstuvwxyz";
const CODE_LEN: usize = 10;

/// A fresh random participant code.
pub fn code() -> String {
    let mut rng = rand::rng();
    (0..CODE_LEN)
        .map(|_| char::from(CODE_ALPHABET[rng.random_range(0..CODE_ALPHABET.len())]))
        .collect()
}

/// The hex SHA-256 of a recruitment id under its study's salt.
pub fn hash(salt: &str, id: &str) -> String {
    let digest = Sha256::digest(format!("{salt}:{id}").as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}
