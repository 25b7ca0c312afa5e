//! The command-line side of [`tandem_serving::auth`] and
//! [`tandem_serving::tls`]: a server's token file (`--tokens`) and
//! certificate (`--tls-cert`, `--tls-key`), the token a process sends
//! (`--token`) and the CA it trusts (`--tls-ca`), and `tandem token` to
//! make, list and remove tokens.

use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::{Result, anyhow, bail};
use clap::{Args, Subcommand};
use tandem_serving::auth::{self, Bearer, Caller, Guard, Role};
use tandem_serving::tls::{self, ServerTls};

use crate::stack;

/// Who a server lets in.
#[derive(Debug, Clone, Default, Args)]
pub struct GuardArgs {
    /// The token file callers are checked against (`tandem token add`);
    /// without one the server is open to anyone who reaches it.
    #[arg(long, env = "TANDEM_TOKENS")]
    pub tokens: Option<PathBuf>,
    /// Serve open on an address other machines can reach (refused
    /// otherwise).
    #[arg(long)]
    pub insecure_open: bool,
    /// The server's certificate.
    #[command(flatten)]
    pub tls: TlsArgs,
}

/// A server's certificate: with one it serves TLS only.
#[derive(Debug, Clone, Default, Args)]
pub struct TlsArgs {
    /// Serve TLS with this certificate chain (PEM; with `--tls-key`).
    #[arg(long, env = "TANDEM_TLS_CERT")]
    pub tls_cert: Option<PathBuf>,
    /// The certificate's private key (PEM).
    #[arg(long, env = "TANDEM_TLS_KEY")]
    pub tls_key: Option<PathBuf>,
}

impl TlsArgs {
    /// The certificate and key, when configured.
    ///
    /// # Errors
    /// One without the other, or a file that cannot be read.
    pub fn server(&self) -> Result<Option<ServerTls>> {
        match (&self.tls_cert, &self.tls_key) {
            (None, None) => Ok(None),
            (Some(cert), Some(key)) => Ok(Some(ServerTls::read(cert, key)?)),
            _ => bail!("--tls-cert and --tls-key go together"),
        }
    }
}

/// The CA a process trusts, besides the system's roots, when it reaches a
/// server over `https://`.
#[derive(Debug, Clone, Default, Args)]
pub struct ClientTlsArgs {
    /// A CA certificate (PEM) to trust for `https://` servers.
    #[arg(long, global = true, env = "TANDEM_TLS_CA")]
    tls_ca: Option<PathBuf>,
}

impl ClientTlsArgs {
    /// Makes the CA trusted by every channel this process opens.
    ///
    /// # Errors
    /// A file that cannot be read or holds no certificate.
    pub fn install(&self) -> Result<()> {
        if let Some(path) = &self.tls_ca {
            stack::trust(tls::read_ca(path)?);
        }
        Ok(())
    }
}

impl GuardArgs {
    /// The guard for a server on `addr`, which also accepts `own` (the
    /// process's token for its calls to itself).
    ///
    /// # Errors
    /// A token file that cannot be read, or an open server off loopback.
    pub fn guard(&self, addr: SocketAddr, own: Option<&str>) -> Result<Guard> {
        let guard = match &self.tokens {
            None => Guard::open(),
            Some(path) => {
                let extra: Vec<(String, Caller)> = own
                    .map(|t| {
                        (
                            t.to_owned(),
                            Caller {
                                name: "tandem (its own calls)".to_owned(),
                                role: Role::Admin,
                            },
                        )
                    })
                    .into_iter()
                    .collect();
                Guard::from_file(path, &extra)?
            }
        };
        auth::refuse_open(addr, &guard, self.insecure_open).map_err(|e| anyhow!(e))?;
        if !addr.ip().is_loopback() && self.tls.tls_cert.is_none() {
            tracing::warn!(
                %addr,
                "serving without TLS where other machines reach it: tokens and data travel in clear text (give --tls-cert and --tls-key)"
            );
        }
        Ok(guard)
    }

    /// Whether calls need a token.
    pub fn guarded(&self) -> bool {
        self.tokens.is_some()
    }
}

/// A service's access: who it lets in, and the token it sends its peers.
#[derive(Debug, Clone, Default, Args)]
pub struct ServiceAccess {
    /// Who it lets in.
    #[command(flatten)]
    pub guard: GuardArgs,
    /// What it sends.
    #[command(flatten)]
    pub token: TokenArg,
}

/// The token a process sends with its calls.
#[derive(Debug, Clone, Default, Args)]
pub struct TokenArg {
    /// The bearer token sent with every call (`tandem token add` makes one).
    #[arg(long, global = true, env = "TANDEM_TOKEN", hide_env_values = true)]
    token: Option<String>,
}

impl TokenArg {
    /// The interceptor that sends it.
    ///
    /// # Errors
    /// A token that cannot go in a header.
    pub fn bearer(&self) -> Result<Bearer> {
        Ok(Bearer::new(self.token.as_deref())?)
    }
}

/// `tandem token …`: the tokens of a token file.
#[derive(Debug, Subcommand)]
pub enum TokenCommand {
    /// Make a token; prints it once (the file keeps only its hash).
    Add {
        /// Its name: an operator's is the client human's name it may join as.
        name: String,
        /// operator, researcher or admin.
        #[arg(long)]
        role: Role,
        /// The token file (made if missing).
        #[arg(long, env = "TANDEM_TOKENS")]
        file: PathBuf,
        /// Print a participant link instead: the web UI at this address
        /// (`http://lab:8080`) that logs in with the token.
        #[arg(long)]
        link: Option<String>,
    },
    /// The names and roles in a token file.
    List {
        /// The token file.
        #[arg(long, env = "TANDEM_TOKENS")]
        file: PathBuf,
    },
    /// Remove a token (servers read the file when they start).
    Remove {
        /// Its name.
        name: String,
        /// The token file.
        #[arg(long, env = "TANDEM_TOKENS")]
        file: PathBuf,
    },
}

/// Runs a `token` command.
///
/// # Errors
/// The token file's error.
pub fn token(command: &TokenCommand) -> Result<()> {
    match command {
        TokenCommand::Add {
            name,
            role,
            file,
            link,
        } => {
            let token = auth::add_token(file, name, *role)?;
            match link {
                // In the fragment, which browsers never send to a server.
                Some(url) => println!("{}/#/login/{token}", url.trim_end_matches('/')),
                None => println!("{token}"),
            }
            eprintln!(
                "token {name:?} ({role}) added to {}; it is shown only now",
                file.display()
            );
        }
        TokenCommand::List { file } => {
            for t in auth::list_tokens(file)? {
                println!("{}\t{}", t.name, t.role);
            }
        }
        TokenCommand::Remove { name, file } => {
            if !auth::remove_token(file, name)? {
                return Err(anyhow!("no token named {name:?} in {}", file.display()));
            }
        }
    }
    Ok(())
}
