//! Access control: one shared token (`--auth-token` / `MOTION_AUTH_TOKEN`) that the REST API and
//! the gRPC service `motion.v1.MotionCueing` require as `Authorization: Bearer <token>`, and
//! Zenoh as the password of user `motion` ([`crate::zenoh::require_token`]).
//!
//! The comparison takes the same time whatever the bytes (`subtle`), so a client cannot guess the
//! token byte by byte from response times. gRPC health and reflection, and `GET /api/v1/health`,
//! stay open: they reveal nothing but that the server runs, and probes do not carry secrets.

use std::sync::Arc;

use subtle::ConstantTimeEq as _;

/// The header and scheme clients send.
pub const BEARER: &str = "Bearer ";

/// The token a server requires.
#[derive(Clone)]
pub struct AuthToken(Arc<[u8]>);

impl std::fmt::Debug for AuthToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("AuthToken(..)")
    }
}

/// Why a token was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    /// No `authorization` header.
    #[error("this server requires `authorization: Bearer <token>` (the server's --auth-token)")]
    Missing,
    /// A header that is not `Bearer <token>` with the server's token.
    #[error("the bearer token is not this server's --auth-token")]
    Wrong,
}

/// A token that cannot work: empty, or with characters a header cannot carry.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--auth-token must be 16 to 512 visible ASCII characters (it is {len} characters)")]
pub struct BadToken {
    /// Its length.
    pub len: usize,
}

impl AuthToken {
    /// A token; at least 16 visible ASCII characters, so it is not guessed.
    pub fn new(token: &str) -> Result<Self, BadToken> {
        let ok = (16..=512).contains(&token.len()) && token.bytes().all(|b| b.is_ascii_graphic());
        if !ok {
            return Err(BadToken { len: token.len() });
        }
        Ok(Self(Arc::from(token.as_bytes())))
    }

    /// The token itself, for the credentials of a transport that checks it on its own (Zenoh's
    /// user/password authentication).
    pub fn secret(&self) -> &str {
        // Built from a `&str` of visible ASCII.
        std::str::from_utf8(&self.0).unwrap_or_default()
    }

    /// Checks an `authorization` header value.
    pub fn check(&self, header: Option<&[u8]>) -> Result<(), Refused> {
        let header = header.ok_or(Refused::Missing)?;
        let token = header
            .strip_prefix(BEARER.as_bytes())
            .ok_or(Refused::Wrong)?;
        // Lengths differ: refused without comparing (the length is not the secret).
        if token.len() == self.0.len() && bool::from(token.ct_eq(&self.0)) {
            Ok(())
        } else {
            Err(Refused::Wrong)
        }
    }
}

/// Checks gRPC requests (a tonic interceptor over `MotionCueing`).
pub fn grpc_interceptor(
    token: Option<AuthToken>,
) -> impl Fn(tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> + Clone {
    move |request| match &token {
        None => Ok(request),
        Some(token) => {
            let header = request
                .metadata()
                .get("authorization")
                .map(|v| v.as_bytes());
            token
                .check(header)
                .map(|()| request)
                .map_err(|e| tonic::Status::unauthenticated(e.to_string()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_exact_bearer_token_passes() {
        let token = AuthToken::new("correct-horse-battery").expect("valid");
        assert_eq!(token.check(Some(b"Bearer correct-horse-battery")), Ok(()));
        assert_eq!(token.check(None), Err(Refused::Missing));
        for wrong in [
            &b"Bearer correct-horse-batterz"[..],
            b"Bearer correct-horse-battery ",
            b"Bearer correct-horse",
            b"bearer correct-horse-battery",
            b"Basic correct-horse-battery",
            b"correct-horse-battery",
        ] {
            assert_eq!(token.check(Some(wrong)), Err(Refused::Wrong), "{wrong:?}");
        }
    }

    #[test]
    fn weak_tokens_are_refused_with_their_length() {
        assert_eq!(
            AuthToken::new("short").expect_err("too short").to_string(),
            "--auth-token must be 16 to 512 visible ASCII characters (it is 5 characters)"
        );
        assert!(AuthToken::new("sixteen chars ok").is_err(), "a space");
        assert!(AuthToken::new("sixteen-chars-ok").is_ok());
    }
}
