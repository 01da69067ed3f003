//! The accept loop of `mars serve`. Every connection has a header-read
//! timeout, which hyper also applies while a kept-alive connection waits for
//! its next request, so a socket that sends nothing, or a header a byte at a
//! time, is closed. Connections are capped per client address (an IPv6 /64
//! counts as one address) and in all, below the process's descriptor limit:
//! one host holding sockets open cannot keep anyone else, a robot or a
//! caregiver pressing stop, from being served.

use axum::Router;
use axum::extract::ConnectInfo;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::collections::HashMap;
use std::net::{IpAddr, Ipv6Addr};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::TcpListener;
use tower::ServiceExt;

/// Descriptors kept back from connections for the database, model files,
/// outgoing alerts and the listener itself.
pub const RESERVED_DESCRIPTORS: u64 = 128;

/// How many connections are served at once and how long a client may take
/// to send its headers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Longest wait for a request's headers, and for the next request on an
    /// idle kept-alive connection.
    pub header_read: Duration,
    /// Connections open at once from one address (IPv6: one /64).
    pub per_address: usize,
    /// Connections open at once in all.
    pub total: usize,
}

impl Limits {
    /// The limits for a process that may open `descriptors` files:
    /// `per_address` from one address and all the descriptors but
    /// [`RESERVED_DESCRIPTORS`] in all (at least 16).
    pub fn for_descriptors(header_read: Duration, per_address: usize, descriptors: u64) -> Self {
        let total = descriptors.saturating_sub(RESERVED_DESCRIPTORS).max(16);
        Limits {
            header_read,
            per_address: per_address.max(1),
            total: usize::try_from(total).unwrap_or(usize::MAX),
        }
    }
}

/// Raises this process's soft limit on open files to its hard limit (as the
/// Go runtime and most servers do) and returns the limit now in force.
#[cfg(unix)]
pub fn raise_descriptor_limit() -> u64 {
    use rustix::process::{Resource, Rlimit, getrlimit, setrlimit};
    let now = getrlimit(Resource::Nofile);
    let soft = now.current.unwrap_or(u64::MAX);
    if now.current.is_some() && now.current != now.maximum {
        let raised = Rlimit {
            current: now.maximum,
            maximum: now.maximum,
        };
        match setrlimit(Resource::Nofile, raised) {
            Ok(()) => return now.maximum.unwrap_or(u64::MAX),
            Err(e) => tracing::warn!("could not raise the open-file limit from {soft}: {e}"),
        }
    }
    soft
}

/// Elsewhere the limit is not read; a conservative count is assumed.
#[cfg(not(unix))]
pub fn raise_descriptor_limit() -> u64 {
    1024
}

/// The address connections are counted under: IPv4 as it is (an
/// IPv4-mapped IPv6 address as its IPv4 one), IPv6 by its /64, the block one
/// household or host is normally given.
pub fn address_key(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V4(v4) => IpAddr::V4(v4),
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => IpAddr::V4(v4),
            None => {
                let bits = u128::from(v6) & !((1u128 << 64) - 1);
                IpAddr::V6(Ipv6Addr::from(bits))
            }
        },
    }
}

/// Counts open connections and admits new ones within [`Limits`].
#[derive(Debug)]
pub struct Gate {
    limits: Limits,
    open: Mutex<Open>,
}

#[derive(Debug, Default)]
struct Open {
    total: usize,
    by_address: HashMap<IpAddr, usize>,
}

/// Why a connection was not admitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Its address already holds [`Limits::per_address`] connections.
    Address,
    /// [`Limits::total`] connections are open.
    Total,
}

/// One admitted connection; dropping it frees its place.
#[derive(Debug)]
pub struct Ticket {
    gate: Arc<Gate>,
    key: IpAddr,
}

impl Gate {
    /// A gate with nothing open.
    pub fn new(limits: Limits) -> Arc<Self> {
        Arc::new(Gate {
            limits,
            open: Mutex::new(Open::default()),
        })
    }

    /// Admits a connection from `ip`, or says which limit it meets.
    pub fn admit(self: &Arc<Self>, ip: IpAddr) -> Result<Ticket, Refusal> {
        let key = address_key(ip);
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        if open.total >= self.limits.total {
            return Err(Refusal::Total);
        }
        let from = open.by_address.entry(key).or_insert(0);
        if *from >= self.limits.per_address {
            return Err(Refusal::Address);
        }
        *from += 1;
        open.total += 1;
        Ok(Ticket {
            gate: self.clone(),
            key,
        })
    }

    /// Connections open now: in all, and from `ip`'s address.
    pub fn open(&self, ip: IpAddr) -> (usize, usize) {
        let open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        let from = open.by_address.get(&address_key(ip)).copied().unwrap_or(0);
        (open.total, from)
    }
}

impl Drop for Ticket {
    fn drop(&mut self) {
        let mut open = self.gate.open.lock().unwrap_or_else(|e| e.into_inner());
        open.total = open.total.saturating_sub(1);
        if let Some(n) = open.by_address.get_mut(&self.key) {
            *n -= 1;
            if *n == 0 {
                open.by_address.remove(&self.key);
            }
        }
    }
}

/// How long the accept loop waits after an error that is not one
/// connection's (the descriptor limit reached, say) before accepting again.
const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);
/// Refused connections are logged at most this often.
const REFUSAL_LOG_EVERY: Duration = Duration::from_secs(60);

/// Serves `app` on `listener` within `limits` until `shutdown` completes,
/// then lets open connections finish their requests. Handlers see the
/// client's address as `ConnectInfo<SocketAddr>`.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: Limits,
    shutdown: impl std::future::Future<Output = ()>,
) {
    let gate = Gate::new(limits);
    let (closing_tx, closing_rx) = tokio::sync::watch::channel(());
    let mut shutdown = std::pin::pin!(shutdown);
    let mut refused = 0u64;
    let mut last_log: Option<Instant> = None;
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) if is_connection_error(&e) => continue,
                Err(e) => {
                    tracing::error!("accepting a connection: {e}");
                    tokio::time::sleep(ACCEPT_BACKOFF).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let ticket = match gate.admit(peer.ip()) {
            Ok(t) => t,
            Err(why) => {
                // Closed at once: the descriptor is free again.
                drop(stream);
                refused += 1;
                if last_log.is_none_or(|t| t.elapsed() >= REFUSAL_LOG_EVERY) {
                    let (total, from) = gate.open(peer.ip());
                    tracing::warn!(
                        "refused {refused} connection(s), the last from {peer} ({}: {from} from its address, {total} in all)",
                        match why {
                            Refusal::Address => "its address is at its limit",
                            Refusal::Total => "the server is at its limit",
                        }
                    );
                    refused = 0;
                    last_log = Some(Instant::now());
                }
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        let service = app.clone().map_request(
            move |mut req: axum::extract::Request<hyper::body::Incoming>| {
                req.extensions_mut().insert(ConnectInfo(peer));
                req.map(axum::body::Body::new)
            },
        );
        let mut closing = closing_rx.clone();
        tokio::spawn(async move {
            let _ticket = ticket;
            let mut builder = hyper::server::conn::http1::Builder::new();
            builder
                .timer(TokioTimer::new())
                .header_read_timeout(limits.header_read);
            let conn = builder
                .serve_connection(TokioIo::new(stream), TowerToHyperService::new(service))
                .with_upgrades();
            let mut conn = std::pin::pin!(conn);
            tokio::select! {
                result = conn.as_mut() => {
                    if let Err(e) = result {
                        tracing::debug!("connection from {peer}: {e}");
                    }
                    return;
                }
                _ = closing.changed() => conn.as_mut().graceful_shutdown(),
            }
            if let Err(e) = conn.await {
                tracing::debug!("connection from {peer} while shutting down: {e}");
            }
        });
    }
    drop(listener);
    // Every connection task holds a receiver; `closed` resolves once all
    // have finished.
    drop(closing_rx);
    let _ = closing_tx.send(());
    closing_tx.closed().await;
}

/// Errors of one connection, which the next accept does not share.
fn is_connection_error(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::{ConnectionAborted, ConnectionRefused, ConnectionReset};
    matches!(
        e.kind(),
        ConnectionRefused | ConnectionAborted | ConnectionReset
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(per_address: usize, total: usize) -> Limits {
        Limits {
            header_read: Duration::from_secs(1),
            per_address,
            total,
        }
    }

    #[test]
    fn one_address_meets_its_limit_while_others_are_admitted() {
        let gate = Gate::new(limits(2, 10));
        let a: IpAddr = "10.0.0.1".parse().unwrap();
        let b: IpAddr = "10.0.0.2".parse().unwrap();
        let t1 = gate.admit(a).unwrap();
        let _t2 = gate.admit(a).unwrap();
        assert_eq!(gate.admit(a).unwrap_err(), Refusal::Address);
        let _t3 = gate.admit(b).unwrap();
        assert_eq!(gate.open(a), (3, 2));
        drop(t1);
        assert_eq!(gate.open(a), (2, 1));
        assert!(gate.admit(a).is_ok());
    }

    #[test]
    fn the_total_limit_holds_across_addresses() {
        let gate = Gate::new(limits(5, 2));
        let _t: Vec<_> = ["10.0.0.1", "10.0.0.2"]
            .iter()
            .map(|a| gate.admit(a.parse().unwrap()).unwrap())
            .collect();
        assert_eq!(
            gate.admit("10.0.0.3".parse().unwrap()).unwrap_err(),
            Refusal::Total
        );
    }

    #[test]
    fn an_ipv6_slash_64_counts_as_one_address_and_mapped_ipv4_as_its_ipv4() {
        let gate = Gate::new(limits(1, 10));
        let _t = gate.admit("2001:db8:1:2::1".parse().unwrap()).unwrap();
        assert_eq!(
            gate.admit("2001:db8:1:2:ffff::9".parse().unwrap())
                .unwrap_err(),
            Refusal::Address
        );
        assert!(gate.admit("2001:db8:1:3::1".parse().unwrap()).is_ok());
        let _v4 = gate.admit("192.0.2.7".parse().unwrap()).unwrap();
        assert_eq!(
            gate.admit("::ffff:192.0.2.7".parse().unwrap()).unwrap_err(),
            Refusal::Address
        );
    }

    #[test]
    fn the_total_keeps_descriptors_back_and_never_falls_below_sixteen() {
        let l = Limits::for_descriptors(Duration::from_secs(10), 256, 1024);
        assert_eq!(l.total, 1024 - RESERVED_DESCRIPTORS as usize);
        assert_eq!(
            Limits::for_descriptors(Duration::from_secs(10), 0, 20).total,
            16
        );
        assert_eq!(
            Limits::for_descriptors(Duration::from_secs(10), 0, 20).per_address,
            1
        );
    }
}
