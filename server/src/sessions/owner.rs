//! Who may steer and end a session: the client that opened it, and nobody else.
//!
//! Opening makes a random 32-byte session key ([`motion_proto::proof`]) that only the opener
//! receives. gRPC calls that steer or end the session show the key itself ([`Owner::check_key`]);
//! Zenoh messages, which every matching subscriber sees, carry a proof made with it instead
//! ([`Owner::accept`]), fresh by its counter, and their payloads are sealed with it
//! ([`Owner::open`], [`Owner::seal_sent`]), so what one session's stream carries is read by
//! nobody else. Anything else is not the session's client: the transports drop it and count it in [`Foreign`], and it never reaches the session's engine or
//! its count of consecutive rejections — a second process on the network can neither park,
//! steer nor close a session it did not open.

use std::sync::atomic::{AtomicU64, Ordering};

use motion_proto::proof::{KEY_LEN, SessionKey, What};

use super::{ErrorKind, ServiceError};

/// The opener's key of one session, and the counter of the last proof it accepted.
#[derive(Debug)]
pub struct Owner {
    session_id: String,
    key: SessionKey,
    /// The last accepted counter of the stream (states and its end).
    last_stream: AtomicU64,
    /// The last accepted counter of a close query.
    last_close: AtomicU64,
    /// The counter of the last proof the server made (commands and the end).
    last_sent: AtomicU64,
}

impl Owner {
    /// A fresh random key for session `session_id`.
    pub fn generate(session_id: &str) -> Result<Self, ServiceError> {
        let mut bytes = [0u8; KEY_LEN];
        getrandom::fill(&mut bytes)
            .map_err(|e| ServiceError::internal("drawing a session key", e))?;
        Ok(Self {
            session_id: session_id.to_owned(),
            key: SessionKey::from_bytes(bytes),
            last_stream: AtomicU64::new(0),
            last_close: AtomicU64::new(0),
            last_sent: AtomicU64::new(0),
        })
    }

    /// The key as the opener receives it (64 hex digits).
    pub fn key_hex(&self) -> String {
        self.key.to_hex()
    }

    /// The key, for the keys derived from it (the client's liveliness token).
    pub fn key(&self) -> &SessionKey {
        &self.key
    }

    /// Refuses a caller that does not show this session's key (gRPC).
    pub fn check_key(&self, shown: Option<&str>) -> Result<(), ServiceError> {
        match shown {
            Some(shown) if self.key.matches_hex(shown) => Ok(()),
            Some(_) => Err(ServiceError::new(
                ErrorKind::PermissionDenied,
                format!(
                    "that is not the key of session {}: only the client that opened a session \
                     can stream or close it",
                    self.session_id
                ),
            )),
            None => Err(ServiceError::new(
                ErrorKind::PermissionDenied,
                format!(
                    "session {} needs its key (OpenSessionResponse.session_key) to be streamed \
                     or closed",
                    self.session_id
                ),
            )),
        }
    }

    /// The counter of `proof` when it proves `payload` (as received, sealed) for `what` with a
    /// counter above every one accepted before for the stream (states and its end) or for
    /// closes (Zenoh); `None` otherwise. Safe from several threads: of two messages with the
    /// same counter, one passes.
    pub fn accept(&self, what: What, payload: &[u8], proof: Option<&[u8]>) -> Option<u64> {
        let counter = proof.and_then(|p| self.key.check(what, &self.session_id, payload, p))?;
        let last = match what {
            What::Close => &self.last_close,
            _ => &self.last_stream,
        };
        (last.fetch_max(counter, Ordering::AcqRel) < counter).then_some(counter)
    }

    /// Opens, in place, the sealed payload of the accepted message number `counter`.
    pub fn open(&self, what: What, counter: u64, payload: &mut [u8]) {
        self.key.apply_cipher(what, counter, payload);
    }

    /// Seals what the server sends — a command or the end — in place, and returns the proof of
    /// the sealed bytes.
    pub fn seal_sent(
        &self,
        what: What,
        payload: &mut [u8],
    ) -> [u8; motion_proto::proof::PROOF_LEN] {
        let counter = self.last_sent.fetch_add(1, Ordering::AcqRel) + 1;
        self.key.seal(what, &self.session_id, counter, payload)
    }
}

/// Messages on a session's keys that came from someone other than its client, server-wide.
#[derive(Debug, Default)]
pub struct Foreign(AtomicU64);

impl Foreign {
    /// Counts one.
    pub fn note(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }

    /// How many so far.
    pub fn count(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_fresh_proofs_of_the_key_pass() {
        let owner = Owner::generate("s").expect("key");
        let key = SessionKey::from_hex(&owner.key_hex()).expect("hex");
        let first = key.prove(What::State, "s", 1, b"a");
        assert_eq!(owner.accept(What::State, b"a", Some(&first)), Some(1));
        assert_eq!(
            owner.accept(What::State, b"a", Some(&first)),
            None,
            "replayed"
        );
        let older = key.prove(What::State, "s", 1, b"b");
        assert_eq!(
            owner.accept(What::State, b"b", Some(&older)),
            None,
            "counter not above"
        );
        let later = key.prove(What::End, "s", 5, &[]);
        assert_eq!(owner.accept(What::End, &[], Some(&later)), Some(5));
        // Closes count on their own: a close from another holder of the key with a lower
        // counter than the stream's passes once.
        let close = key.prove(What::Close, "s", 1, &[]);
        assert_eq!(owner.accept(What::Close, &[], Some(&close)), Some(1));
        assert_eq!(
            owner.accept(What::Close, &[], Some(&close)),
            None,
            "replayed close"
        );
        let other = Owner::generate("s").expect("key");
        let forged =
            SessionKey::from_hex(&other.key_hex())
                .expect("hex")
                .prove(What::State, "s", 9, b"a");
        assert_eq!(
            owner.accept(What::State, b"a", Some(&forged)),
            None,
            "another key"
        );
        assert_eq!(owner.accept(What::State, b"a", None), None, "no proof");
    }

    /// What the client seals the server opens, and what the server seals only the key opens.
    #[test]
    fn payloads_are_sealed_both_ways() {
        let owner = Owner::generate("s").expect("key");
        let key = SessionKey::from_hex(&owner.key_hex()).expect("hex");
        let mut state = b"state".to_vec();
        let proof = key.seal(What::State, "s", 1, &mut state);
        assert_ne!(state, b"state");
        let counter = owner
            .accept(What::State, &state, Some(&proof))
            .expect("fresh");
        owner.open(What::State, counter, &mut state);
        assert_eq!(state, b"state");

        let mut command = b"command".to_vec();
        let proof = owner.seal_sent(What::Command, &mut command);
        assert_ne!(command, b"command");
        let counter = key
            .check(What::Command, "s", &command, &proof)
            .expect("the server's");
        key.apply_cipher(What::Command, counter, &mut command);
        assert_eq!(command, b"command");
    }

    #[test]
    fn a_key_is_checked_and_refusals_say_why() {
        let owner = Owner::generate("s").expect("key");
        assert_ne!(
            owner.key_hex(),
            Owner::generate("s").expect("key").key_hex()
        );
        assert_eq!(owner.check_key(Some(&owner.key_hex())), Ok(()));
        let wrong = owner.check_key(Some("00")).expect_err("wrong");
        assert_eq!(wrong.kind, ErrorKind::PermissionDenied);
        assert!(
            wrong.message.contains("not the key of session s"),
            "{wrong}"
        );
        let missing = owner.check_key(None).expect_err("missing");
        assert!(missing.message.contains("session_key"), "{missing}");
    }
}
