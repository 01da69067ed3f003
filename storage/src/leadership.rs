//! One instance at a time for work that must not be done twice at once,
//! such as holding MARS's connection to an MQTT broker (whose last will
//! speaks for all of MARS). On PostgreSQL the instance that holds a
//! session-level advisory lock, on a connection of its own, leads; when
//! that instance or its connection dies, the lock is free and the next
//! instance that checks takes it. SQLite has one instance, which always
//! leads.

use super::{Backend, Store};
use sqlx::Connection;

/// The lock of one kind of work, as this instance holds it or not.
#[derive(Debug)]
pub struct Leadership {
    store: Store,
    key: i64,
    conn: Option<sqlx::AnyConnection>,
    held: bool,
}

/// A stable 63-bit key of a name (FNV-1a), so every instance asks for the same lock.
fn key_of(name: &str) -> i64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    (h >> 1) as i64
}

impl Leadership {
    /// The leadership of the work called `name` (not yet asked for).
    pub fn new(store: &Store, name: &str) -> Leadership {
        Leadership {
            store: store.clone(),
            key: key_of(name),
            conn: None,
            held: false,
        }
    }

    /// Whether this instance leads now: takes the lock when it is free,
    /// and finds out when its connection, and so the lock, was lost.
    pub async fn check(&mut self) -> bool {
        if self.store.backend() != Backend::Postgres {
            return true;
        }
        if self.held {
            let alive = match self.conn.as_mut() {
                Some(c) => c.ping().await.is_ok(),
                None => false,
            };
            if alive {
                return true;
            }
            tracing::warn!(key = self.key, "the leadership's connection was lost");
            self.held = false;
            self.conn = None;
        }
        if self.conn.is_none() {
            match self.store.pool().acquire().await {
                // Its own connection: the lock lives as long as it does.
                Ok(c) => self.conn = Some(c.detach()),
                Err(e) => {
                    tracing::warn!(error = %e, "no connection to ask for the leadership");
                    return false;
                }
            }
        }
        let Some(conn) = self.conn.as_mut() else {
            return false;
        };
        match sqlx::query_scalar::<_, bool>("SELECT pg_try_advisory_lock($1)")
            .bind(self.key)
            .fetch_one(conn)
            .await
        {
            Ok(got) => {
                self.held = got;
                got
            }
            Err(e) => {
                tracing::warn!(error = %e, "asking for the leadership failed");
                self.conn = None;
                false
            }
        }
    }

    /// Gives the lock up (the connection closes, so another instance may take it).
    pub async fn release(&mut self) {
        self.held = false;
        if let Some(c) = self.conn.take() {
            let _ = c.close().await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::key_of;

    #[test]
    fn a_name_has_one_non_negative_key() {
        assert_eq!(key_of("mars:mqtt"), key_of("mars:mqtt"));
        assert_ne!(key_of("mars:mqtt"), key_of("mars:other"));
        assert!(key_of("mars:mqtt") >= 0);
    }
}
