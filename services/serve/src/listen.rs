//! Where a service that listens on one address gets its socket: from a
//! service manager that opened it (systemd socket activation), or by
//! binding its `--listen` address.
//!
//! A handed socket lets whoever starts the process know its address before
//! it starts — systemd's `.socket` units, or a test that starts a trainer
//! and an orchestrator that each need the other's address — without finding
//! a free port by binding and dropping it, which another process can take
//! in between.

use std::net::SocketAddr;

use anyhow::{Context, Result, bail};
use listenfd::ListenFd;
use socket2::SockRef;
use tokio::net::TcpListener;

use crate::bind;

/// The process's listener: the first socket it was handed (`LISTEN_FDS`,
/// from file descriptor 3; `LISTEN_PID`, where set, must be this process's
/// id), else a new one bound to `addr`.
///
/// A handed socket that is bound but not listening (a `.socket` unit or a
/// caller that forgot `listen(2)`) is refused here, at the start, rather
/// than failing every accept once the server runs.
///
/// # Errors
/// If the handed descriptor is not a listening TCP socket, or `addr` cannot
/// be bound.
pub async fn listen(addr: SocketAddr) -> Result<TcpListener> {
    let handed = ListenFd::from_env()
        .take_tcp_listener(0)
        .context("LISTEN_FDS names descriptor 3, which is not a listening TCP socket")?;
    match handed {
        Some(socket) => {
            let listening = SockRef::from(&socket)
                .is_listener()
                .context("asking the handed socket whether it listens")?;
            if !listening {
                bail!(
                    "LISTEN_FDS names descriptor 3, a TCP socket bound to {} that does not listen (no listen(2) was called on it)",
                    socket
                        .local_addr()
                        .map_or_else(|e| e.to_string(), |a| a.to_string())
                );
            }
            socket
                .set_nonblocking(true)
                .context("the handed socket cannot be made non-blocking")?;
            TcpListener::from_std(socket).context("the handed socket")
        }
        None => bind(addr).await,
    }
}
