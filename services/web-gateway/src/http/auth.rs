//! Who may change things: the bearer token or the login cookie, and the
//! same-origin rule for browsers.
//!
//! A request is authorized by `Authorization: Bearer TOKEN` or by the
//! HttpOnly, SameSite=Strict cookie that the login link sets. The cookie's
//! name carries the port, because cookies are shared by all ports of a host
//! and two gateways (two missions) may run on one machine. A request with an
//! `Origin` header (every browser POST and WebSocket handshake has one) must
//! come from the gateway's own host and port, or it is refused with 403.
//!
//! Every request, reads too, must name the gateway in its `Host` header: an
//! IP address, `localhost`, or this machine's host name (bare or `.local`),
//! on the gateway's port. A page of another site whose name an attacker
//! points at the gateway's address (DNS rebinding) sends its own name and
//! is refused with 421, so it cannot read the open endpoints either.

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::error::ApiError;
use super::token::Token;

/// How long the login cookie lasts, seconds (one year; the token is what
/// expires it, by being replaced).
const COOKIE_MAX_AGE_S: u64 = 365 * 24 * 3600;

/// The gateway's credentials check.
#[derive(Debug)]
pub struct Auth {
    token: Token,
    port: u16,
    cookie: String,
    /// Host names (lower case) besides IP addresses and `localhost`.
    names: Vec<String>,
}

/// Shared between the middleware and the handlers.
pub type SharedAuth = Arc<Auth>;

impl Auth {
    /// The check for `token` on a gateway listening on `port`.
    pub fn new(token: Token, port: u16) -> Self {
        let names = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| h.trim().to_ascii_lowercase())
            .ok()
            .filter(|h| !h.is_empty())
            .map(|h| vec![format!("{h}.local"), h])
            .unwrap_or_default();
        Self::with_names(token, port, names)
    }

    /// The check for `token` on `port`, reachable by the host `names` (and
    /// by any IP address and `localhost`).
    pub fn with_names(token: Token, port: u16, names: Vec<String>) -> Self {
        Self {
            token,
            port,
            cookie: format!("tankerino_token_{port}"),
            names,
        }
    }

    /// Whether the request's `Host` names this gateway: an IP address,
    /// `localhost` or one of its host names, on its port.
    pub fn host_allowed(&self, headers: &HeaderMap) -> bool {
        let Some(Ok(host)) = headers.get(header::HOST).map(|h| h.to_str()) else {
            return false;
        };
        let host = host.trim();
        if authority_port(host, 80) != Some(self.port) {
            return false;
        }
        let name = match host.rsplit_once(':') {
            Some((name, port)) if !port.contains(']') => name,
            _ => host,
        };
        let name = name.to_ascii_lowercase();
        let bare = name.trim_start_matches('[').trim_end_matches(']');
        bare.parse::<std::net::IpAddr>().is_ok()
            || name == "localhost"
            || self.names.contains(&name)
    }

    /// Whether `candidate` is the token.
    pub fn token_matches(&self, candidate: &str) -> bool {
        self.token.matches(candidate)
    }

    /// Whether the request carries the token, in the `Authorization` header
    /// or in the login cookie.
    pub fn is_authorized(&self, headers: &HeaderMap) -> bool {
        let bearer = headers
            .get_all(header::AUTHORIZATION)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .filter_map(|v| v.trim().split_once(' '))
            .any(|(scheme, token)| {
                scheme.eq_ignore_ascii_case("bearer") && self.token.matches(token.trim())
            });
        bearer
            || headers
                .get_all(header::COOKIE)
                .iter()
                .filter_map(|v| v.to_str().ok())
                .flat_map(|v| v.split(';'))
                .filter_map(|pair| pair.trim().split_once('='))
                .any(|(name, value)| name == self.cookie && self.token.matches(value))
    }

    /// The `Set-Cookie` value that logs a browser in.
    pub fn login_cookie(&self) -> String {
        format!(
            "{}={}; Path=/; HttpOnly; SameSite=Strict; Max-Age={COOKIE_MAX_AGE_S}",
            self.cookie,
            self.token.as_str()
        )
    }

    /// Whether the request's `Origin`, if it has one, is this gateway: the
    /// same host and port as the request's `Host`, on the port the gateway
    /// listens on.
    pub fn origin_allowed(&self, headers: &HeaderMap) -> bool {
        let Some(origin) = headers.get(header::ORIGIN) else {
            return true;
        };
        let (Ok(origin), Some(Ok(host))) = (
            origin.to_str(),
            headers.get(header::HOST).map(|h| h.to_str()),
        ) else {
            return false;
        };
        let Some((scheme, authority)) = origin.split_once("://") else {
            return false;
        };
        let default_port = match scheme.to_ascii_lowercase().as_str() {
            "http" => 80,
            "https" => 443,
            _ => return false,
        };
        authority.eq_ignore_ascii_case(host.trim())
            && authority_port(authority, default_port) == Some(self.port)
    }
}

/// The port of a URL authority (`host`, `host:port`, `[v6]`, `[v6]:port`).
fn authority_port(authority: &str, default_port: u16) -> Option<u16> {
    match authority.rsplit_once(':') {
        Some((host, port)) if !port.contains(']') && !host.is_empty() => port.parse().ok(),
        _ => Some(default_port),
    }
}

/// Middleware: 421 for a request that names another host (see the module
/// documentation).
pub async fn known_host(State(auth): State<SharedAuth>, request: Request, next: Next) -> Response {
    if auth.host_allowed(request.headers()) {
        next.run(request).await
    } else {
        ApiError::new(
            StatusCode::MISDIRECTED_REQUEST,
            "the Host header does not name this gateway",
        )
        .into_response()
    }
}

/// Middleware: 403 for a request from another origin.
pub async fn same_origin(State(auth): State<SharedAuth>, request: Request, next: Next) -> Response {
    if auth.origin_allowed(request.headers()) {
        next.run(request).await
    } else {
        ApiError::new(StatusCode::FORBIDDEN, "cross-origin request refused").into_response()
    }
}

/// Middleware: 401 for a request without the token.
pub async fn require_token(
    State(auth): State<SharedAuth>,
    request: Request,
    next: Next,
) -> Response {
    if auth.is_authorized(request.headers()) {
        next.run(request).await
    } else {
        ApiError::unauthorized().into_response()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn auth() -> Auth {
        Auth::new(Token::parse(&"ab".repeat(32)).unwrap(), 8080)
    }

    fn headers(pairs: &[(header::HeaderName, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (name, value) in pairs {
            h.append(name.clone(), HeaderValue::from_str(value).unwrap());
        }
        h
    }

    #[test]
    fn bearer_and_cookie_are_accepted() {
        let a = auth();
        let t = "ab".repeat(32);
        assert!(a.is_authorized(&headers(&[(header::AUTHORIZATION, &format!("Bearer {t}"))])));
        assert!(a.is_authorized(&headers(&[(
            header::AUTHORIZATION,
            &format!("bearer  {t}")
        )])));
        assert!(a.is_authorized(&headers(&[(
            header::COOKIE,
            &format!("other=1; tankerino_token_8080={t}")
        )])));
        assert!(!a.is_authorized(&HeaderMap::new()));
        assert!(!a.is_authorized(&headers(&[(header::AUTHORIZATION, &format!("Basic {t}"))])));
        assert!(!a.is_authorized(&headers(&[(header::AUTHORIZATION, "Bearer nope")])));
        assert!(!a.is_authorized(&headers(&[(
            header::COOKIE,
            &format!("tankerino_token_9090={t}")
        )])));
    }

    #[test]
    fn login_cookie_is_strict_and_http_only() {
        let c = auth().login_cookie();
        assert!(c.starts_with("tankerino_token_8080="));
        assert!(c.contains("HttpOnly") && c.contains("SameSite=Strict") && c.contains("Path=/"));
    }

    #[test]
    fn host_must_name_the_gateway_on_its_port() {
        let a = Auth::with_names(
            Token::parse(&"ab".repeat(32)).unwrap(),
            8080,
            vec!["mower".into(), "mower.local".into()],
        );
        let ok = |host: &str| a.host_allowed(&headers(&[(header::HOST, host)]));
        assert!(ok("127.0.0.1:8080"));
        assert!(ok("192.168.1.20:8080"));
        assert!(ok("[::1]:8080"));
        assert!(ok("localhost:8080"));
        assert!(ok("Mower.local:8080"));
        assert!(ok("mower:8080"));
        assert!(!ok("evil.example:8080"), "a rebound name");
        assert!(!ok("mower.evil.example:8080"));
        assert!(!ok("127.0.0.1:9090"), "another port");
        assert!(!ok("127.0.0.1"), "the default port 80");
        assert!(!a.host_allowed(&HeaderMap::new()), "no Host at all");
    }

    #[test]
    fn origin_must_be_the_gateway() {
        let a = auth();
        let h =
            |origin: &str, host: &str| headers(&[(header::ORIGIN, origin), (header::HOST, host)]);
        assert!(
            a.origin_allowed(&headers(&[(header::HOST, "x:1")])),
            "no Origin: not a browser"
        );
        assert!(a.origin_allowed(&h("http://127.0.0.1:8080", "127.0.0.1:8080")));
        assert!(a.origin_allowed(&h("http://LocalHost:8080", "localhost:8080")));
        assert!(a.origin_allowed(&h("http://[::1]:8080", "[::1]:8080")));
        assert!(!a.origin_allowed(&h("http://evil.example", "127.0.0.1:8080")));
        assert!(!a.origin_allowed(&h("http://127.0.0.1:9999", "127.0.0.1:8080")));
        assert!(
            !a.origin_allowed(&h("http://127.0.0.1:9999", "127.0.0.1:9999")),
            "not our port"
        );
        assert!(!a.origin_allowed(&h("null", "127.0.0.1:8080")));
        assert!(!a.origin_allowed(&h("ftp://127.0.0.1:8080", "127.0.0.1:8080")));
        assert!(
            !a.origin_allowed(&headers(&[(header::ORIGIN, "http://127.0.0.1:8080")])),
            "no Host"
        );
    }
}
