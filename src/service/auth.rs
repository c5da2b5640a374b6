//! Optional bearer-token authentication (`--api-token`), off by default.
//!
//! When a token is configured, every route marked `authenticated` in
//! [`crate::service::app::ROUTES`] (all of `/v1/*`) needs
//! `Authorization: Bearer <token>`; health, readiness, metrics and the
//! OpenAPI document stay open so probes and scrapers need no secret. The
//! comparison takes the same time wherever the first differing byte is,
//! so response timing does not reveal a prefix of the token.

use crate::service::errors::ApiError;
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap};
use axum::middleware::Next;
use axum::response::Response;
use subtle::ConstantTimeEq;

/// The configured token.
#[derive(Clone)]
pub struct ApiToken(Box<[u8]>);

impl std::fmt::Debug for ApiToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print the secret, not even in a debug dump of the state.
        f.write_str("ApiToken(..)")
    }
}

impl ApiToken {
    /// Wraps a token.
    pub fn new(token: &str) -> Self {
        Self(token.as_bytes().into())
    }

    /// Checks the request's `Authorization` header.
    ///
    /// # Errors
    /// [`ApiError::Unauthorized`] when the header is absent, not `Bearer`,
    /// or carries another token.
    pub fn verify(&self, headers: &HeaderMap) -> Result<(), ApiError> {
        let Some(value) = headers.get(header::AUTHORIZATION) else {
            return Err(ApiError::Unauthorized { sent: false });
        };
        let sent = value.as_bytes();
        // The scheme is case-insensitive (RFC 9110 section 11.1).
        let token = match sent.get(..7) {
            Some(scheme) if scheme.eq_ignore_ascii_case(b"bearer ") => sent[7..].trim_ascii(),
            _ => return Err(ApiError::Unauthorized { sent: true }),
        };
        // `ct_eq` on slices of different lengths is false at once: that
        // reveals only the length, not the content.
        if bool::from(token.ct_eq(&self.0)) {
            Ok(())
        } else {
            Err(ApiError::Unauthorized { sent: true })
        }
    }
}

/// Middleware of the authenticated routes (installed only when a token is
/// set, with that token as its state).
pub async fn require_token(State(token): State<ApiToken>, req: Request, next: Next) -> Result<Response, ApiError> {
    token.verify(req.headers())?;
    Ok(next.run(req).await)
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn auth(v: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::AUTHORIZATION, HeaderValue::from_str(v).unwrap());
        h
    }

    #[test]
    fn bearer_tokens() {
        let t = ApiToken::new("s3cret-s3cret-s3cret");
        assert!(t.verify(&auth("Bearer s3cret-s3cret-s3cret")).is_ok());
        assert!(t.verify(&auth("bearer s3cret-s3cret-s3cret")).is_ok());
        assert!(matches!(t.verify(&HeaderMap::new()), Err(ApiError::Unauthorized { sent: false })));
        for bad in [
            "Bearer s3cret-s3cret-s3creT",
            "Bearer s3cret",
            "Basic s3cret-s3cret-s3cret",
            "s3cret-s3cret-s3cret",
            "Bearer",
        ] {
            assert!(matches!(t.verify(&auth(bad)), Err(ApiError::Unauthorized { sent: true })), "{bad}");
        }
        assert_eq!(format!("{t:?}"), "ApiToken(..)");
    }
}
