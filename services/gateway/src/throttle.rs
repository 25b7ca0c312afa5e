//! Participant codes are a participant link's only credential (49.5 bits),
//! so guessing them is slowed down: each client address may look up
//! [`BURST`] codes that do not exist — on the participant API ([`limit`])
//! or as a WebSocket's `?participant=` (the login check) — then one every
//! [`REFILL`]; past that its lookups are answered 429 with `Retry-After`
//! until it has earned another. Only failed lookups count, so a lab whose participants share
//! one address (a NAT, a classroom) is never slowed by their own pages.
//!
//! The client address is the connection's peer, or, when the peer is one of
//! the `--trusted-proxy` addresses (the ingress in front of the gateway),
//! the right-most `X-Forwarded-For` entry that is not itself trusted: the
//! left entries are whatever the client sent.
//!
//! The counting is a token bucket per address in a map, not `governor`'s
//! keyed limiter: that one takes a token on every check, where a lookup
//! must be let through without taking one and charged only once it failed.

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::error::ApiError;

/// Unknown codes an address may try at once.
pub const BURST: f64 = 20.0;
/// Then one more every this long.
pub const REFILL: Duration = Duration::from_secs(3);
/// Addresses remembered at most; past this, the ones back to a full bucket
/// are forgotten.
const REMEMBERED: usize = 10_000;

/// One address's allowance of unknown codes.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

impl Bucket {
    fn refilled(self, now: Instant) -> Self {
        let earned = now.duration_since(self.at).as_secs_f64() / REFILL.as_secs_f64();
        Self {
            tokens: (self.tokens + earned).min(BURST),
            at: now,
        }
    }
}

/// The failed code lookups of each client address.
#[derive(Debug, Default)]
pub struct CodeGuesses {
    trusted: Vec<IpAddr>,
    buckets: Mutex<HashMap<IpAddr, Bucket>>,
}

impl CodeGuesses {
    /// Guesses counted per address, the peers in `trusted` being proxies
    /// whose `X-Forwarded-For` names the client.
    pub fn new(trusted: Vec<IpAddr>) -> Self {
        Self {
            trusted,
            buckets: Mutex::default(),
        }
    }

    /// The client behind a request from `peer` with `headers`.
    fn client(&self, peer: Option<IpAddr>, headers: &HeaderMap) -> IpAddr {
        let peer = peer.unwrap_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED));
        if !self.trusted.contains(&peer) {
            return peer;
        }
        let forwarded = headers
            .get_all("x-forwarded-for")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .map(str::trim)
            .collect::<Vec<_>>();
        for entry in forwarded.iter().rev() {
            match entry.parse::<IpAddr>() {
                Ok(ip) if self.trusted.contains(&ip) => {}
                Ok(ip) => return ip,
                // Junk: nothing to its left can be believed either.
                Err(_) => return peer,
            }
        }
        peer
    }

    /// How long `client` must wait before its next lookup, if it must.
    fn wait(&self, client: IpAddr, now: Instant) -> Option<Duration> {
        let buckets = self.buckets.lock().expect("code guesses");
        let bucket = buckets.get(&client)?.refilled(now);
        (bucket.tokens < 1.0).then(|| {
            REFILL
                .mul_f64(1.0 - bucket.tokens)
                .max(Duration::from_secs(1))
        })
    }

    /// Charges `client` one failed lookup.
    fn failed(&self, client: IpAddr, now: Instant) {
        let mut buckets = self.buckets.lock().expect("code guesses");
        if buckets.len() >= REMEMBERED {
            buckets.retain(|_, b| b.refilled(now).tokens < BURST);
        }
        let bucket = buckets.entry(client).or_insert(Bucket {
            tokens: BURST,
            at: now,
        });
        *bucket = bucket.refilled(now);
        bucket.tokens = (bucket.tokens - 1.0).max(0.0);
    }
}

impl CodeGuesses {
    /// The client of `request`, or the 429 answer for one that used its
    /// allowance up.
    pub(crate) fn admit(&self, request: &Request) -> Result<IpAddr, Response> {
        let peer = request
            .extensions()
            .get::<ConnectInfo<SocketAddr>>()
            .map(|c| c.0.ip());
        let client = self.client(peer, request.headers());
        let Some(wait) = self.wait(client, Instant::now()) else {
            return Ok(client);
        };
        let seconds = wait.as_secs_f64().ceil() as u64;
        let mut refused = ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            format!(
                "too many participant codes that do not exist were tried from this address: \
                 try again in {seconds} s"
            ),
        )
        .into_response();
        refused
            .headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from(seconds));
        tracing::warn!(%client, "participant code lookups throttled");
        Err(refused)
    }

    /// Charges `client` one code that was not found.
    pub(crate) fn not_found(&self, client: IpAddr) {
        self.failed(client, Instant::now());
    }
}

/// The middleware of the participant routes: refuses an address that used
/// its allowance up, and charges it for each code not found.
pub async fn limit(
    State(guesses): State<Arc<CodeGuesses>>,
    request: Request,
    next: Next,
) -> Response {
    let client = match guesses.admit(&request) {
        Ok(client) => client,
        Err(refused) => return refused,
    };
    let response = next.run(request).await;
    if response.status() == StatusCode::NOT_FOUND {
        guesses.not_found(client);
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(s: &str) -> IpAddr {
        s.parse().unwrap()
    }

    fn forwarded(v: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert("x-forwarded-for", HeaderValue::from_str(v).unwrap());
        h
    }

    #[test]
    fn an_address_gets_its_burst_then_one_a_refill_and_others_are_not_charged() {
        let g = CodeGuesses::default();
        let (a, b) = (ip("10.0.0.1"), ip("10.0.0.2"));
        let t0 = Instant::now();
        for _ in 0..BURST as usize {
            assert_eq!(g.wait(a, t0), None);
            g.failed(a, t0);
        }
        let wait = g.wait(a, t0).expect("the burst is spent");
        assert!(wait >= Duration::from_secs(1) && wait <= REFILL, "{wait:?}");
        assert_eq!(g.wait(b, t0), None, "another address is not charged");
        // One refill later, one more lookup, and no second.
        let t1 = t0 + REFILL;
        assert_eq!(g.wait(a, t1), None);
        g.failed(a, t1);
        assert!(g.wait(a, t1).is_some());
        // Idle long enough, the whole burst again.
        let t2 = t1 + REFILL.mul_f64(BURST);
        for _ in 0..BURST as usize {
            assert_eq!(g.wait(a, t2), None);
            g.failed(a, t2);
        }
    }

    #[test]
    fn the_client_is_the_peer_unless_the_peer_is_a_trusted_proxy() {
        let proxy = ip("10.1.0.9");
        let g = CodeGuesses::new(vec![proxy, ip("10.1.0.8")]);
        // A client's own X-Forwarded-For is not believed.
        assert_eq!(
            g.client(Some(ip("203.0.113.5")), &forwarded("198.51.100.1")),
            ip("203.0.113.5")
        );
        // Behind the proxy: the right-most entry it did not add itself; a
        // spoofed entry on the left is ignored.
        assert_eq!(
            g.client(Some(proxy), &forwarded("1.2.3.4, 198.51.100.7, 10.1.0.8")),
            ip("198.51.100.7")
        );
        assert_eq!(g.client(Some(proxy), &HeaderMap::new()), proxy);
        assert_eq!(g.client(Some(proxy), &forwarded("junk, 10.1.0.8")), proxy);
    }
}
