//! The platform's services as separate processes on port 0, as a lab runs
//! them in containers: an agent or encoder following a registry, and an
//! orchestrator over them recording into SQLite.

use std::net::TcpListener;
use std::path::Path;

use crate::support::Process;

/// Where an orchestrator finds its peers.
pub struct Peers<'a> {
    pub agent: &'a str,
    pub encoder: &'a str,
    pub registry: &'a str,
}

impl Process {
    /// `tandem agent` or `tandem encoder` (`which`) on `listen`, following
    /// the registry at `registry`, caching in `cache`, with `extra` options.
    pub fn model_service(
        which: &str,
        listen: &str,
        registry: &str,
        cache: &str,
        extra: &[&str],
    ) -> Self {
        let base = [
            which,
            "--listen",
            listen,
            "--registry",
            registry,
            "--cache",
            cache,
        ];
        Self::start(&[&base[..], extra].concat())
    }

    /// `tandem orchestrator` on port 0 over `peers`, recording into
    /// `dir/trials.db` and caching in `dir/o`, with `extra` options.
    pub fn orchestrator(peers: &Peers<'_>, dir: &Path, extra: &[&str]) -> Self {
        Self::orchestrator_on(None, peers, dir, extra)
    }

    /// [`Process::orchestrator`] on `socket` where one is given (handed to
    /// it, [`Process::handed`]).
    pub fn orchestrator_on(
        socket: Option<TcpListener>,
        peers: &Peers<'_>,
        dir: &Path,
        extra: &[&str],
    ) -> Self {
        let datastore = format!("sqlite://{}", dir.join("trials.db").display());
        let cache = dir.join("o");
        let base = [
            "orchestrator",
            "--listen",
            "127.0.0.1:0",
            "--agent",
            peers.agent,
            "--encoder",
            peers.encoder,
            "--registry",
            peers.registry,
            "--datastore",
            &datastore,
            "--cache",
            cache.to_str().unwrap(),
        ];
        let args = [&base[..], extra].concat();
        match socket {
            Some(socket) => Self::handed(socket, &args),
            None => Self::start(&args),
        }
    }
}
