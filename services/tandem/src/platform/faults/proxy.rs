//! A TCP proxy in front of PostgreSQL that the nemesis can cut: cutting
//! drops every connection through it and refuses new ones until it is
//! restored, as a network partition between one orchestrator and the
//! database would.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use anyhow::Result;
use tokio::net::{TcpListener, TcpStream};
use tokio_util::sync::CancellationToken;

/// A proxy's switch: the token its live connections end on, or none while
/// it is cut.
#[derive(Debug, Clone)]
pub struct Proxy {
    /// Where the proxy listens.
    pub addr: SocketAddr,
    open: Arc<Mutex<Option<CancellationToken>>>,
    stop: CancellationToken,
}

impl Proxy {
    /// Listens on a free loopback port and forwards to `upstream`.
    pub async fn start(upstream: SocketAddr) -> Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0").await?;
        let proxy = Self {
            addr: listener.local_addr()?,
            open: Arc::new(Mutex::new(Some(CancellationToken::new()))),
            stop: CancellationToken::new(),
        };
        tokio::spawn(proxy.clone().accept(listener, upstream));
        Ok(proxy)
    }

    /// Drops every connection and refuses new ones.
    pub fn cut(&self) {
        if let Some(open) = self.open.lock().expect("proxy lock").take() {
            open.cancel();
        }
    }

    /// Forwards again.
    pub fn restore(&self) {
        self.open
            .lock()
            .expect("proxy lock")
            .get_or_insert_with(CancellationToken::new);
    }

    /// Stops accepting and drops every connection.
    pub fn close(&self) {
        self.cut();
        self.stop.cancel();
    }

    async fn accept(self, listener: TcpListener, upstream: SocketAddr) {
        loop {
            let client = tokio::select! {
                () = self.stop.cancelled() => return,
                accepted = listener.accept() => match accepted {
                    Ok((client, _)) => client,
                    Err(_) => continue,
                },
            };
            // Cut: the connection is closed at once (dropped here).
            let Some(open) = self.open.lock().expect("proxy lock").clone() else {
                continue;
            };
            tokio::spawn(forward(client, upstream, open));
        }
    }
}

/// Copies both ways until either side closes or the proxy is cut.
async fn forward(mut client: TcpStream, upstream: SocketAddr, open: CancellationToken) {
    let Ok(mut server) = TcpStream::connect(upstream).await else {
        return;
    };
    tokio::select! {
        () = open.cancelled() => {}
        _ = tokio::io::copy_bidirectional(&mut client, &mut server) => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    /// An echo server, a proxy in front of it, and one round trip.
    async fn round_trip(proxy: &Proxy) -> std::io::Result<Vec<u8>> {
        let mut c = TcpStream::connect(proxy.addr).await?;
        c.write_all(b"ping").await?;
        let mut buf = vec![0; 4];
        c.read_exact(&mut buf).await?;
        Ok(buf)
    }

    #[tokio::test]
    async fn a_cut_proxy_drops_its_connections_and_refuses_until_restored() {
        let echo = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let upstream = echo.local_addr().unwrap();
        tokio::spawn(async move {
            while let Ok((mut s, _)) = echo.accept().await {
                tokio::spawn(async move {
                    let (mut r, mut w) = s.split();
                    let _ = tokio::io::copy(&mut r, &mut w).await;
                });
            }
        });
        let proxy = Proxy::start(upstream).await.unwrap();
        assert_eq!(round_trip(&proxy).await.unwrap(), b"ping");

        // A connection open across the cut is closed by it.
        let mut held = TcpStream::connect(proxy.addr).await.unwrap();
        held.write_all(b"ping").await.unwrap();
        let mut buf = vec![0; 4];
        held.read_exact(&mut buf).await.unwrap();
        proxy.cut();
        let mut rest = Vec::new();
        assert_eq!(held.read_to_end(&mut rest).await.unwrap_or(0), 0);
        assert!(round_trip(&proxy).await.is_err(), "refused while cut");

        proxy.restore();
        assert_eq!(round_trip(&proxy).await.unwrap(), b"ping");
        proxy.close();
    }
}
