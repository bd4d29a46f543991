//! The keys of the sessions a client opened ([`motion_proto::proof`]): kept from the open (or
//! replay) response and shown, or proven with, when the client streams or closes the session.
//! Clones of a client share them, so a session opened on one clone streams on another.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use motion_proto::proof::{PROOF_LEN, SessionKey, What};

use crate::ClientError;

/// One session's key, and the counter of its last Zenoh proof.
#[derive(Debug)]
pub struct Held {
    session_id: String,
    key: SessionKey,
    counter: AtomicU64,
    /// The counter of the last proof taken from the server.
    received: AtomicU64,
}

impl Held {
    /// The key.
    pub fn key(&self) -> &SessionKey {
        &self.key
    }

    /// True when `proof` proves the sealed `payload` as the server's `what`, fresher than any
    /// taken before; `payload` is then opened in place (else left as it came).
    pub fn from_server(&self, what: What, payload: &mut [u8], proof: Option<&[u8]>) -> bool {
        let Some(counter) = proof.and_then(|p| self.key.check(what, &self.session_id, payload, p))
        else {
            return false;
        };
        if self.received.fetch_max(counter, Ordering::AcqRel) >= counter {
            return false;
        }
        self.key.apply_cipher(what, counter, payload);
        true
    }

    /// Seals the next message, `what` with `payload`, in place and returns its proof (the
    /// counter moves on).
    pub fn seal(&self, what: What, payload: &mut [u8]) -> [u8; PROOF_LEN] {
        let counter = self.counter.fetch_add(1, Ordering::AcqRel) + 1;
        self.key.seal(what, &self.session_id, counter, payload)
    }
}

/// The keys of the sessions this client (and its clones) opened.
#[derive(Debug, Clone, Default)]
pub struct SessionKeys(Arc<Mutex<HashMap<String, Arc<Held>>>>);

impl SessionKeys {
    /// Keeps `key_hex` (a response's `session_key`) for session `session_id`. A key already kept
    /// for the session stays as it is, with its counters: sealing a state again under a counter
    /// already used would reuse the cipher's nonce (one process sends with a key).
    pub fn keep(&self, session_id: &str, key_hex: &str) -> Result<(), ClientError> {
        let key = SessionKey::from_hex(key_hex).map_err(|e| ClientError::Decode {
            what: "session_key",
            error: e.to_string(),
        })?;
        let held = Arc::new(Held {
            session_id: session_id.to_owned(),
            key,
            counter: AtomicU64::new(0),
            received: AtomicU64::new(0),
        });
        if let Ok(mut keys) = self.0.lock() {
            keys.entry(session_id.to_owned()).or_insert(held);
        }
        Ok(())
    }

    /// The key of session `session_id`, if this client holds it.
    pub fn get(&self, session_id: &str) -> Option<Arc<Held>> {
        self.0.lock().ok()?.get(session_id).cloned()
    }

    /// The key of session `session_id`, or the error that says it is not this client's.
    pub fn require(&self, session_id: &str) -> Result<Arc<Held>, ClientError> {
        self.get(session_id)
            .ok_or_else(|| ClientError::NoSessionKey(session_id.to_owned()))
    }

    /// Forgets an ended session's key.
    pub fn forget(&self, session_id: &str) {
        if let Ok(mut keys) = self.0.lock() {
            keys.remove(session_id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Keeping a session's key again leaves the one kept, counters and all: a second `keep`
    /// that started its counter over would seal the next state under a nonce already used.
    #[test]
    fn keeping_a_key_again_keeps_its_counters() {
        let keys = SessionKeys::default();
        let hex = "ab".repeat(32);
        keys.keep("s", &hex).expect("a key");
        let first = keys
            .require("s")
            .expect("kept")
            .seal(What::State, &mut [1, 2]);
        keys.keep("s", &hex).expect("a key");
        let second = keys
            .require("s")
            .expect("kept")
            .seal(What::State, &mut [1, 2]);
        assert_eq!(first[..8], 1u64.to_be_bytes());
        assert_eq!(second[..8], 2u64.to_be_bytes());
    }
}
