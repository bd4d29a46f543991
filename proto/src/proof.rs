//! Session keys and the proofs that a message comes from a session's own client.
//!
//! Opening a session returns a **session key**: 32 random bytes, sent as 64 lowercase hex digits
//! in `OpenSessionResponse.session_key` (and `ReplaySessionResponse.session_key`). Only the
//! client that opened the session receives it: a gRPC response goes back on the caller's stream,
//! a Zenoh reply to the querier alone. Whatever steers or ends the session must show it:
//!
//! - over gRPC, `StreamSession` carries it as metadata `motion-session-key` and `CloseSession` in
//!   its request; the server compares it in constant time;
//! - over Zenoh every subscriber on a matching key sees what a client puts, so the key itself is
//!   never sent: each put and DELETE on the state key, and each close query, carries a
//!   [`PROOF_LEN`]-byte attachment, a counter (8 bytes, big-endian) then
//!   HMAC-SHA256(key, `motion/v1/{what}` ‖ 0 ‖ session id ‖ 0 ‖ counter ‖ payload), with `what`
//!   one of [`What`]. The counter starts at 1 and increases strictly over the session's stream
//!   (its states and its end) and, separately, over its close queries, so a message seen on the
//!   network cannot be sent again. A subscriber learns the
//!   proofs it sees and nothing it could sign a new message with.
//!
//! The server proves what it sends the same way — each command (`motion/v1/command`) and the
//! final `SessionEnded` (`motion/v1/ended`, the proof ahead of the message in the DELETE's
//! attachment), with counters of its own — so a client (or a platform driver given the key)
//! takes commands and the end from the server only, never from another publisher on the key.
//!
//! Every subscriber on a matching key also *sees* what is put there, and Zenoh's access control
//! cannot keep one client off another session's keys: its rules name key expressions and users
//! (one token, one user), not sessions. So the payloads are sealed as well as proven: a state, a
//! command and the final `SessionEnded` travel encrypted with ChaCha20 (RFC 8439) under the
//! session's cipher key, HMAC-SHA256(key, `motion/v1/cipher`), with the 12-byte nonce
//! [`What`]'s number (1 state, 2 end, 5 command, 6 ended), three zero bytes, then the message's
//! counter (8 bytes, big-endian), the keystream from block 0 — never the same nonce twice under
//! one key, since counters only rise. The proof is made over the sealed bytes (encrypt, then
//! authenticate), so a receiver checks it before decrypting anything. Whoever holds the session
//! key — its client, or a platform driver or monitor it is given to — reads the stream; another
//! subscriber learns only the sizes and times of its messages. One process sends with a key (its
//! counter is the nonce). The domains of sealed payloads say so (`motion/v1/sealed-…`), so a
//! proof made over an unsealed payload, by a client of the earlier format, checks for nothing.
//!
//! A message without a valid, fresh proof is no message of the session's client: the server drops
//! it and counts it server-wide (`refused_foreign` in `GET /api/v1/health`), and it never counts
//! toward the session's consecutive rejections, so nobody else can park, steer or end a session.

use chacha20::ChaCha20;
use chacha20::cipher::{KeyIvInit as _, StreamCipher as _};
use hmac::Mac as _;

/// Bytes of a session key.
pub const KEY_LEN: usize = 32;

/// Bytes of a proof: the counter, then the tag.
pub const PROOF_LEN: usize = 8 + 32;

/// gRPC metadata carrying the session key on `StreamSession`.
pub const SESSION_KEY_METADATA: &str = "motion-session-key";

type HmacSha256 = hmac::Hmac<sha2::Sha256>;

/// What a proof is for: the same counter and payload prove nothing for another use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum What {
    /// A `VehicleState` put on the state key.
    State,
    /// The DELETE on the state key that ends the stream (empty payload).
    End,
    /// A close query (empty payload).
    Close,
    /// The client's liveliness token (its key's last segment; no counter).
    Liveliness,
    /// A `PlatformCommand` the server puts on the command key.
    Command,
    /// The `SessionEnded` of the server's final DELETE on the command key.
    Ended,
}

impl What {
    /// Its number in a sealed message's nonce.
    fn number(self) -> u8 {
        match self {
            What::State => 1,
            What::End => 2,
            What::Close => 3,
            What::Liveliness => 4,
            What::Command => 5,
            What::Ended => 6,
        }
    }

    fn domain(self) -> &'static [u8] {
        match self {
            What::State => b"motion/v1/sealed-state",
            What::End => b"motion/v1/end",
            What::Close => b"motion/v1/close",
            What::Liveliness => b"motion/v1/live",
            What::Command => b"motion/v1/sealed-command",
            What::Ended => b"motion/v1/sealed-ended",
        }
    }
}

/// A session key that is not 64 hex digits.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a session key is {expected} hex digits (this one has {len} characters)", expected = 2 * KEY_LEN)]
pub struct BadKey {
    /// Its length.
    pub len: usize,
}

/// A session key, ready to sign and check proofs and to seal and open payloads (the HMAC's key
/// schedule and the cipher key done once).
#[derive(Clone)]
pub struct SessionKey {
    bytes: [u8; KEY_LEN],
    mac: HmacSha256,
    cipher_key: [u8; 32],
}

impl std::fmt::Debug for SessionKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SessionKey(..)")
    }
}

impl SessionKey {
    /// The key of these bytes.
    pub fn from_bytes(bytes: [u8; KEY_LEN]) -> Self {
        // HMAC takes a key of any length: this cannot fail.
        let mac = <HmacSha256 as hmac::KeyInit>::new_from_slice(&bytes)
            .unwrap_or_else(|_| unreachable!("HMAC accepts any key length"));
        let mut cipher = mac.clone();
        cipher.update(b"motion/v1/cipher");
        let cipher_key = cipher.finalize().into_bytes().into();
        Self {
            bytes,
            mac,
            cipher_key,
        }
    }

    /// A key from its 64 hex digits (as `OpenSessionResponse.session_key` carries it).
    pub fn from_hex(text: &str) -> Result<Self, BadKey> {
        let bad = BadKey { len: text.len() };
        // Hex digits only (`from_str_radix` alone would take a `+`).
        if text.len() != 2 * KEY_LEN || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(bad);
        }
        let mut bytes = [0u8; KEY_LEN];
        for (byte, pair) in bytes.iter_mut().zip(text.as_bytes().chunks_exact(2)) {
            let digits = std::str::from_utf8(pair).map_err(|_| bad.clone())?;
            *byte = u8::from_str_radix(digits, 16).map_err(|_| bad.clone())?;
        }
        Ok(Self::from_bytes(bytes))
    }

    /// The 64 lowercase hex digits.
    pub fn to_hex(&self) -> String {
        hex(&self.bytes)
    }

    /// True when `text` is this key's hex form, compared in constant time (the key is the
    /// secret, not its length).
    pub fn matches_hex(&self, text: &str) -> bool {
        let Ok(other) = Self::from_hex(text) else {
            return false;
        };
        let mut difference = 0u8;
        for (a, b) in self.bytes.iter().zip(other.bytes.iter()) {
            difference |= a ^ b;
        }
        difference == 0
    }

    fn tag(&self, what: What, session_id: &str, counter: u64, payload: &[u8]) -> HmacSha256 {
        let mut mac = self.mac.clone();
        mac.update(what.domain());
        mac.update(&[0]);
        mac.update(session_id.as_bytes());
        mac.update(&[0]);
        mac.update(&counter.to_be_bytes());
        mac.update(payload);
        mac
    }

    /// The proof attachment of message number `counter` of session `session_id`.
    pub fn prove(
        &self,
        what: What,
        session_id: &str,
        counter: u64,
        payload: &[u8],
    ) -> [u8; PROOF_LEN] {
        let tag = self
            .tag(what, session_id, counter, payload)
            .finalize()
            .into_bytes();
        let mut proof = [0u8; PROOF_LEN];
        proof[..8].copy_from_slice(&counter.to_be_bytes());
        proof[8..].copy_from_slice(&tag);
        proof
    }

    /// The counter of `proof` if it proves `payload` for `what` of session `session_id` (the
    /// caller checks that the counter is fresh); `None` for anything else, a proof of the wrong
    /// length included.
    pub fn check(&self, what: What, session_id: &str, payload: &[u8], proof: &[u8]) -> Option<u64> {
        if proof.len() != PROOF_LEN {
            return None;
        }
        let (counter, tag) = proof.split_at(8);
        let counter = u64::from_be_bytes(counter.try_into().ok()?);
        self.tag(what, session_id, counter, payload)
            .verify_slice(tag)
            .ok()
            .map(|()| counter)
    }

    /// Seals or opens, in place, the payload of message number `counter` for `what` (the same
    /// keystream does both): see the module docs.
    pub fn apply_cipher(&self, what: What, counter: u64, payload: &mut [u8]) {
        let mut nonce = [0u8; 12];
        nonce[0] = what.number();
        nonce[4..].copy_from_slice(&counter.to_be_bytes());
        ChaCha20::new(&self.cipher_key.into(), &nonce.into()).apply_keystream(payload);
    }

    /// Seals `payload` in place as message number `counter` for `what` of session
    /// `session_id`, and returns the proof of the sealed bytes.
    pub fn seal(
        &self,
        what: What,
        session_id: &str,
        counter: u64,
        payload: &mut [u8],
    ) -> [u8; PROOF_LEN] {
        self.apply_cipher(what, counter, payload);
        self.prove(what, session_id, counter, payload)
    }

    /// The last segment of the client's liveliness key, `motion/v1/live/client/{id}/{tag}`: 32
    /// hex digits only the key's holder can make, so nobody else can declare (and withdraw) the
    /// client's token.
    pub fn liveliness_tag(&self, session_id: &str) -> String {
        let tag = self
            .tag(What::Liveliness, session_id, 0, &[])
            .finalize()
            .into_bytes();
        hex(&tag[..16])
    }
}

/// Lowercase hex digits of `bytes`.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(seed: u8) -> SessionKey {
        SessionKey::from_bytes([seed; KEY_LEN])
    }

    #[test]
    fn a_proof_checks_only_for_its_key_use_session_and_payload() {
        let k = key(7);
        let proof = k.prove(What::State, "s1", 5, b"payload");
        assert_eq!(k.check(What::State, "s1", b"payload", &proof), Some(5));
        assert_eq!(key(8).check(What::State, "s1", b"payload", &proof), None);
        assert_eq!(k.check(What::End, "s1", b"payload", &proof), None);
        assert_eq!(k.check(What::State, "s2", b"payload", &proof), None);
        assert_eq!(k.check(What::State, "s1", b"payloae", &proof), None);
        let mut counter_changed = proof;
        counter_changed[7] ^= 1;
        assert_eq!(
            k.check(What::State, "s1", b"payload", &counter_changed),
            None
        );
        assert_eq!(k.check(What::State, "s1", b"payload", &proof[..39]), None);
        assert_eq!(k.check(What::State, "s1", b"payload", &[]), None);
    }

    #[test]
    fn keys_round_trip_as_hex_and_compare() {
        let k = key(0xab);
        let hex = k.to_hex();
        assert_eq!(hex.len(), 64);
        assert!(SessionKey::from_hex(&hex).expect("hex").matches_hex(&hex));
        assert!(!k.matches_hex(&key(0xac).to_hex()));
        assert!(!k.matches_hex("ab"));
        assert_eq!(
            SessionKey::from_hex("zz").expect_err("short").to_string(),
            "a session key is 64 hex digits (this one has 2 characters)"
        );
        assert!(SessionKey::from_hex(&"g".repeat(64)).is_err());
        assert!(SessionKey::from_hex(&format!("+f{}", "0".repeat(62))).is_err());
        // Multi-byte characters of the right byte length are refused, not split.
        assert!(SessionKey::from_hex(&"é".repeat(32)).is_err());
    }

    /// The format stated in the module docs, computed independently of [`SessionKey::prove`].
    #[test]
    fn the_proof_is_the_documented_hmac() {
        let k = key(1);
        let mut mac = <HmacSha256 as hmac::KeyInit>::new_from_slice(&[1u8; KEY_LEN]).expect("key");
        mac.update(b"motion/v1/close\0abc\0");
        mac.update(&9u64.to_be_bytes());
        let tag = mac.finalize().into_bytes();
        let proof = k.prove(What::Close, "abc", 9, &[]);
        assert_eq!(&proof[..8], &9u64.to_be_bytes());
        assert_eq!(&proof[8..], tag.as_slice());
    }

    /// Sealing is the documented ChaCha20, computed independently of [`SessionKey::seal`]: the
    /// cipher key an HMAC of the session key, the nonce the use's number and the counter; the
    /// proof is over the sealed bytes, and applying the keystream again opens them.
    #[test]
    fn sealing_is_the_documented_chacha20_under_the_proof() {
        let k = key(3);
        let plain = b"a VehicleState's bytes".to_vec();
        let mut sealed = plain.clone();
        let proof = k.seal(What::State, "abc", 0x0102, &mut sealed);

        let mut mac = <HmacSha256 as hmac::KeyInit>::new_from_slice(&[3u8; KEY_LEN]).expect("key");
        mac.update(b"motion/v1/cipher");
        let cipher_key: [u8; 32] = mac.finalize().into_bytes().into();
        let nonce = [1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x01, 0x02];
        let mut expected = plain.clone();
        ChaCha20::new(&cipher_key.into(), &nonce.into()).apply_keystream(&mut expected);
        assert_eq!(sealed, expected);
        assert_ne!(sealed, plain);

        assert_eq!(k.check(What::State, "abc", &sealed, &proof), Some(0x0102));
        assert_eq!(k.check(What::State, "abc", &plain, &proof), None);
        let mut opened = sealed.clone();
        k.apply_cipher(What::State, 0x0102, &mut opened);
        assert_eq!(opened, plain);
        // Another counter, use or key: another keystream.
        for (other, what, counter) in [
            (key(3), What::State, 0x0103),
            (key(3), What::Command, 0x0102),
            (key(4), What::State, 0x0102),
        ] {
            let mut again = plain.clone();
            other.apply_cipher(what, counter, &mut again);
            assert_ne!(again, sealed);
        }
    }
}
