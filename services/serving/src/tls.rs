//! TLS (rustls) for Tandem's servers and their clients: a server serves TLS
//! when it is given a certificate and key; a client speaks TLS to an
//! `https://` address, trusting the system's roots and a configured CA.

use std::fmt;
use std::path::{Path, PathBuf};

use tonic::transport::{Certificate, ClientTlsConfig, Identity, ServerTlsConfig};

/// Why TLS could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    /// A certificate, key or CA file could not be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A file holds no PEM block of what it should.
    #[error("{path} holds no PEM {what}")]
    NotPem {
        /// The file.
        path: PathBuf,
        /// `CERTIFICATE` or `PRIVATE KEY`.
        what: &'static str,
    },
}

fn read_pem(path: &Path, what: &'static str) -> Result<Vec<u8>, TlsError> {
    let pem = std::fs::read(path).map_err(|source| TlsError::Read {
        path: path.to_owned(),
        source,
    })?;
    // `-----BEGIN CERTIFICATE-----`, `-----BEGIN PRIVATE KEY-----` (and the
    // RSA and EC variants of the key).
    let text = String::from_utf8_lossy(&pem);
    let found = text
        .lines()
        .any(|l| l.starts_with("-----BEGIN ") && l.contains(what));
    if !found {
        return Err(TlsError::NotPem {
            path: path.to_owned(),
            what,
        });
    }
    Ok(pem)
}

/// A server's certificate chain and private key (PEM).
#[derive(Clone)]
pub struct ServerTls {
    cert: Vec<u8>,
    key: Vec<u8>,
}

impl fmt::Debug for ServerTls {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Never the key.
        f.debug_struct("ServerTls")
            .field("cert_bytes", &self.cert.len())
            .finish_non_exhaustive()
    }
}

impl ServerTls {
    /// Reads a certificate chain and its key.
    ///
    /// # Errors
    /// A file that cannot be read or holds no PEM of its kind.
    pub fn read(cert: &Path, key: &Path) -> Result<Self, TlsError> {
        Ok(Self {
            cert: read_pem(cert, "CERTIFICATE")?,
            key: read_pem(key, "PRIVATE KEY")?,
        })
    }

    /// The certificate chain (PEM).
    pub fn cert_pem(&self) -> &[u8] {
        &self.cert
    }

    /// The private key (PEM).
    pub fn key_pem(&self) -> &[u8] {
        &self.key
    }

    /// The gRPC server's configuration.
    pub fn grpc(&self) -> ServerTlsConfig {
        ServerTlsConfig::new().identity(Identity::from_pem(&self.cert, &self.key))
    }
}

/// Reads a CA certificate (PEM) a client trusts besides the system's roots.
///
/// # Errors
/// A file that cannot be read or holds no certificate.
pub fn read_ca(path: &Path) -> Result<Vec<u8>, TlsError> {
    read_pem(path, "CERTIFICATE")
}

/// A client's TLS: the system's roots, and `ca` (PEM) when given.
pub fn client_tls(ca: Option<&[u8]>) -> ClientTlsConfig {
    let config = ClientTlsConfig::new().with_native_roots();
    match ca {
        Some(ca) => config.ca_certificate(Certificate::from_pem(ca)),
        None => config,
    }
}
