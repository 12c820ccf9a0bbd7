//! Session tokens: 256 random bits from the operating system, shown to the client once,
//! compared in constant time, never logged (`Debug` is redacted), and where a request may carry
//! them: `Authorization: Bearer <token>` everywhere; on the WebSocket route also a
//! `bearer.<token>` entry of `Sec-WebSocket-Protocol` or a `token` query parameter, for clients
//! (browsers) that cannot set headers.

use axum::http::{HeaderMap, header};
use subtle::ConstantTimeEq;

/// Random bytes per token: 256 bits, twice the 128-bit floor, costs nothing.
const TOKEN_BYTES: usize = 32;

/// Random bytes per session id. Ids are not secrets (the token is); 64 bits keep them short
/// while making collisions (retried anyway) vanishingly rare.
const ID_BYTES: usize = 8;

/// The WebSocket subprotocol the server speaks; a browser offering `bearer.<token>` must also
/// offer this one, since the server never echoes the token entry back.
pub const WS_PROTOCOL: &str = "riccati-pnt.v1";

/// Prefix of the `Sec-WebSocket-Protocol` entry that carries a token.
pub const WS_TOKEN_PREFIX: &str = "bearer.";

/// A session's secret. Lower-case hex of [`TOKEN_BYTES`] random bytes.
#[derive(Clone)]
pub struct Token(String);

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(<redacted>)")
    }
}

impl Token {
    /// A fresh random token.
    pub fn generate() -> Result<Self, getrandom::Error> {
        Ok(Self(random_hex(TOKEN_BYTES)?))
    }

    /// A token with a chosen value (the admin token from the environment).
    pub fn from_secret(secret: String) -> Self {
        Self(secret)
    }

    /// The text the client must present.
    pub fn reveal(&self) -> &str {
        &self.0
    }

    /// Constant-time comparison (the length is public: every session token has the same).
    pub fn matches(&self, presented: &str) -> bool {
        bool::from(self.0.as_bytes().ct_eq(presented.as_bytes()))
    }
}

/// A fresh random session id.
pub fn generate_id() -> Result<String, getrandom::Error> {
    random_hex(ID_BYTES)
}

fn random_hex(bytes: usize) -> Result<String, getrandom::Error> {
    let mut buffer = vec![0u8; bytes];
    getrandom::fill(&mut buffer)?;
    Ok(buffer.iter().map(|b| format!("{b:02x}")).collect())
}

/// The token of `Authorization: Bearer <token>`, if any.
pub fn bearer(headers: &HeaderMap) -> Option<&str> {
    let value = headers.get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = value.trim().split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
}

/// The token of a WebSocket upgrade: the header first, then a `bearer.<token>` subprotocol,
/// then `?token=` (the last is documented as leaking into proxy logs; prefer the others).
pub fn websocket_token(headers: &HeaderMap, query: Option<&str>) -> Option<String> {
    if let Some(token) = bearer(headers) {
        return Some(token.to_string());
    }
    let from_protocol = headers
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .find_map(|entry| entry.trim().strip_prefix(WS_TOKEN_PREFIX).map(str::to_string));
    if from_protocol.is_some() {
        return from_protocol;
    }
    // Tokens are hex, so no percent-decoding is needed; anything else simply fails to match.
    query?.split('&').find_map(|pair| pair.strip_prefix("token=").map(str::to_string))
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    #[test]
    fn tokens_are_long_random_and_redacted() {
        let a = Token::generate().unwrap();
        let b = Token::generate().unwrap();
        assert_eq!(a.reveal().len(), 2 * TOKEN_BYTES);
        assert_ne!(a.reveal(), b.reveal());
        assert!(a.matches(a.reveal()));
        assert!(!a.matches(b.reveal()));
        assert!(!a.matches(""));
        assert!(!format!("{a:?}").contains(a.reveal()));
    }

    #[test]
    fn websocket_tokens_come_from_header_protocol_or_query() {
        let mut headers = HeaderMap::new();
        assert_eq!(websocket_token(&headers, Some("a=1&token=abc")), Some("abc".into()));
        headers.insert(header::SEC_WEBSOCKET_PROTOCOL, HeaderValue::from_static("riccati-pnt.v1, bearer.def"));
        assert_eq!(websocket_token(&headers, Some("token=abc")), Some("def".into()));
        headers.insert(header::AUTHORIZATION, HeaderValue::from_static("Bearer ghi"));
        assert_eq!(websocket_token(&headers, None), Some("ghi".into()));
        assert_eq!(bearer(&headers), Some("ghi"));
        headers.insert(header::AUTHORIZATION, HeaderValue::from_static("Basic ghi"));
        assert_eq!(bearer(&headers), None);
    }
}
