//! Request guards: the access token (required when bound beyond loopback), the `Host` check
//! against DNS rebinding, the `Origin` check on actuating requests (CSRF), and the session
//! that identifies who controls the rig (each of its requests renews its lease).
//!
//! Sessions are issued by the server ([`Sessions`]): 128 random bits, sent as an HttpOnly,
//! SameSite=Strict cookie and in the `X-Thrustlab-Session` header of the answer. A request
//! is of a session only if it carries an id this process issued (compared in constant
//! time); no answer shows another session's id, so nothing a viewer can read gives control.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};

use axum::extract::{Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Redirect, Response};

use crate::AppState;
use crate::error::ApiError;

/// Cookie holding the session id.
pub const SESSION_COOKIE: &str = "thrustlab_session";
/// Cookie holding the access token.
pub const TOKEN_COOKIE: &str = "thrustlab_token";
/// Header alternative to the session cookie for API clients.
pub const SESSION_HEADER: &str = "x-thrustlab-session";

/// What the guards check against.
#[derive(Debug, Clone)]
pub struct SecurityConfig {
    /// The bound address.
    pub bind: SocketAddr,
    /// The token, required on every request when set.
    pub token: Option<String>,
}

impl SecurityConfig {
    /// Loopback on `port`, no token.
    pub fn loopback(port: u16) -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], port)),
            token: None,
        }
    }

    /// Whether `host` (a `Host` header value) addresses this server. Bound to every
    /// interface (`0.0.0.0`, `::`) with a token, any name with the bound port is accepted:
    /// the LAN reaches the machine by names the server cannot know, and the token (which
    /// a rebinding page never has) protects every request.
    fn host_allowed(&self, host: &str) -> bool {
        if self.allowed_hosts().iter().any(|h| h == host) {
            return true;
        }
        self.token.is_some()
            && self.bind.ip().is_unspecified()
            && host
                .rsplit_once(':')
                .is_some_and(|(_, p)| p == self.bind.port().to_string())
    }

    /// Host names (with port) a request may address.
    fn allowed_hosts(&self) -> Vec<String> {
        let port = self.bind.port();
        let ip = match self.bind.ip() {
            std::net::IpAddr::V6(v6) => format!("[{v6}]"),
            v4 => v4.to_string(),
        };
        let mut v: Vec<String> = [ip.as_str(), "localhost", "127.0.0.1", "[::1]"]
            .iter()
            .map(|h| format!("{h}:{port}"))
            .collect();
        if port == 80 {
            v.extend([ip, "localhost".into(), "127.0.0.1".into(), "[::1]".into()]);
        }
        v
    }
}

/// The session id a request carries, set by [`guard`] into the request's extensions.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Session(pub String);

/// Most sessions remembered; beyond, the one seen least recently is forgotten (a client
/// that comes back gets a new id).
pub const MAX_SESSIONS: usize = 4096;

/// A session id as a map key: equality in constant time (the map's hash is keyed with
/// random keys, so its buckets tell an attacker nothing either).
#[derive(Debug, Clone, Eq)]
struct Key(String);

impl PartialEq for Key {
    fn eq(&self, other: &Self) -> bool {
        stand_driver::runtime::lease::constant_time_eq(self.0.as_bytes(), other.0.as_bytes())
    }
}

impl Hash for Key {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.0.hash(state);
    }
}

#[derive(Debug, Default)]
struct Known {
    /// Id → when it was last seen (a counter).
    ids: HashMap<Key, u64>,
    clock: u64,
}

/// The session ids this process has issued. Cheap to clone.
#[derive(Debug, Clone, Default)]
pub struct Sessions {
    inner: Arc<Mutex<Known>>,
}

impl Sessions {
    /// No sessions yet.
    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Known> {
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// A new session id: 128 random bits in hex.
    pub fn issue(&self) -> String {
        let id = format!(
            "{:016x}{:016x}",
            rand::random::<u64>(),
            rand::random::<u64>()
        );
        self.admit(&id);
        id
    }

    /// Admits `id`, chosen by the program that embeds the server (a test, a launcher that
    /// hands a script its id), as if issued.
    pub fn admit(&self, id: &str) {
        let mut g = self.lock();
        g.clock += 1;
        let now = g.clock;
        g.ids.insert(Key(id.to_owned()), now);
        if g.ids.len() > MAX_SESSIONS
            && let Some(oldest) = g
                .ids
                .iter()
                .min_by_key(|(_, t)| **t)
                .map(|(k, _)| k.clone())
        {
            g.ids.remove(&oldest);
        }
    }

    /// Whether `id` was issued here (and not forgotten); marks it seen.
    pub fn touch(&self, id: &str) -> bool {
        let mut g = self.lock();
        g.clock += 1;
        let now = g.clock;
        match g.ids.get_mut(&Key(id.to_owned())) {
            Some(t) => {
                *t = now;
                true
            }
            None => false,
        }
    }
}

/// One cookie's value from the `Cookie` headers.
pub fn cookie(headers: &HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.to_owned())
}

/// Equality that takes the same time wherever the first difference is.
fn same(a: &str, b: &str) -> bool {
    stand_driver::runtime::lease::constant_time_eq(a.as_bytes(), b.as_bytes())
}

fn valid_session(s: &str) -> bool {
    (8..=64).contains(&s.len()) && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
}

fn forbidden(code: &'static str, message: String) -> Response {
    ApiError::new(StatusCode::FORBIDDEN, code, message).into_response()
}

/// The middleware applying every check, in order: Host, token, Origin (actuating only),
/// then the session.
pub async fn guard(State(state): State<AppState>, mut req: Request, next: Next) -> Response {
    let cfg = &state.security;
    let headers = req.headers();
    // A missing Host is not a browser (browsers always send it), so it cannot be rebinding.
    if let Some(host) = headers.get(header::HOST) {
        let host = host.to_str().unwrap_or("").to_ascii_lowercase();
        if !cfg.host_allowed(&host) {
            return forbidden(
                "forbidden_host",
                format!(
                    "Host `{host}` is not this server's address ({}); use http://{}",
                    cfg.bind, cfg.bind
                ),
            );
        }
    }
    if let Some(token) = &cfg.token {
        let query_token = req.uri().query().and_then(|q| {
            q.split('&')
                .filter_map(|kv| kv.split_once('='))
                .find(|(k, _)| *k == "token")
                .map(|(_, v)| v.to_owned())
        });
        if req.method() == Method::GET
            && req.uri().path() == "/"
            && let Some(t) = query_token
        {
            if !same(&t, token) {
                return forbidden_token();
            }
            let mut resp = Redirect::to("/").into_response();
            let c = format!("{TOKEN_COOKIE}={t}; Path=/; HttpOnly; SameSite=Strict");
            if let Ok(v) = HeaderValue::from_str(&c) {
                resp.headers_mut().append(header::SET_COOKIE, v);
            }
            return resp;
        }
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::to_owned);
        let given = bearer.or_else(|| cookie(headers, TOKEN_COOKIE));
        if !given.is_some_and(|g| same(&g, token)) {
            return forbidden_token();
        }
    }
    let actuating = matches!(
        *req.method(),
        Method::POST | Method::DELETE | Method::PUT | Method::PATCH
    );
    if actuating {
        if let Some(origin) = headers.get(header::ORIGIN) {
            let origin = origin.to_str().unwrap_or("").to_ascii_lowercase();
            // Same origin: the page was served by the host this request addresses.
            let host = headers
                .get(header::HOST)
                .and_then(|h| h.to_str().ok())
                .map(str::to_ascii_lowercase);
            let ok = origin
                .strip_prefix("http://")
                .is_some_and(|o| cfg.host_allowed(o) && host.as_deref().is_none_or(|h| h == o));
            if !ok {
                return forbidden(
                    "forbidden_origin",
                    format!(
                        "Origin `{origin}` may not change the rig; use the dashboard at http://{}",
                        cfg.bind
                    ),
                );
            }
        } else if headers
            .get("sec-fetch-site")
            .is_some_and(|v| v.as_bytes() == b"cross-site")
        {
            return forbidden(
                "forbidden_origin",
                "cross-site requests may not change the rig".into(),
            );
        }
    }
    // A cookie the server does not know (it restarted) is replaced silently: the browser
    // takes the new one. A header is a script's: it is told what happened.
    let from_cookie = cookie(headers, SESSION_COOKIE);
    let from_header = headers
        .get(SESSION_HEADER)
        .and_then(|v| v.to_str().ok())
        .map(str::to_owned);
    let known = |s: &Option<String>| {
        s.as_deref()
            .filter(|s| valid_session(s) && state.sessions.touch(s))
            .map(str::to_owned)
    };
    let (session, fresh) = match known(&from_cookie).or_else(|| known(&from_header)) {
        Some(s) => (s, false),
        None if from_header.is_some() && from_cookie.is_none() => {
            let id = state.sessions.issue();
            let mut resp = ApiError::new(
                StatusCode::UNAUTHORIZED,
                "unknown_session",
                "X-Thrustlab-Session is not a session this server issued (it restarted, or the id was made up): use the id in this answer's X-Thrustlab-Session header",
            )
            .into_response();
            if let Ok(v) = HeaderValue::from_str(&id) {
                resp.headers_mut().insert(SESSION_HEADER, v);
            }
            return resp;
        }
        None => (state.sessions.issue(), true),
    };
    // Every request of the controlling session renews its lease on the rig, except the
    // event stream: an open stream is no sign that the client still lives.
    if req.uri().path() != "/api/stream" {
        state.rig.renew(&session);
    }
    req.extensions_mut().insert(Session(session.clone()));
    let mut resp = next.run(req).await;
    if fresh {
        let c = format!("{SESSION_COOKIE}={session}; Path=/; HttpOnly; SameSite=Strict");
        if let Ok(v) = HeaderValue::from_str(&c) {
            resp.headers_mut().append(header::SET_COOKIE, v);
        }
        if let Ok(v) = HeaderValue::from_str(&session) {
            resp.headers_mut().insert(SESSION_HEADER, v);
        }
    }
    resp
}

fn forbidden_token() -> Response {
    ApiError::new(
        StatusCode::UNAUTHORIZED,
        "token_required",
        "this server needs its access token: send `Authorization: Bearer <token>` or open /?token=<token> once",
    )
    .into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_cookie_among_others() {
        let mut h = HeaderMap::new();
        h.insert(
            header::COOKIE,
            HeaderValue::from_static("a=1; thrustlab_session=abcdef0123456789; b=2"),
        );
        assert_eq!(
            cookie(&h, SESSION_COOKIE).as_deref(),
            Some("abcdef0123456789")
        );
        assert_eq!(cookie(&h, "c"), None);
    }

    #[test]
    fn allowed_hosts_include_localhost_names_with_the_port() {
        let c = SecurityConfig::loopback(8080);
        let hosts = c.allowed_hosts();
        assert!(hosts.contains(&"localhost:8080".to_owned()));
        assert!(hosts.contains(&"127.0.0.1:8080".to_owned()));
        assert!(!hosts.contains(&"evil.example:8080".to_owned()));
    }

    #[test]
    fn any_lan_name_is_a_host_only_when_bound_everywhere_with_a_token() {
        let lan = SecurityConfig {
            bind: SocketAddr::from(([0, 0, 0, 0], 8080)),
            token: Some("t".into()),
        };
        assert!(lan.host_allowed("bench-pc.local:8080"));
        assert!(lan.host_allowed("192.168.1.5:8080"));
        assert!(!lan.host_allowed("bench-pc.local:9090"));
        let open = SecurityConfig {
            token: None,
            ..lan.clone()
        };
        assert!(!open.host_allowed("bench-pc.local:8080"));
        assert!(!SecurityConfig::loopback(8080).host_allowed("evil.example:8080"));
    }

    #[test]
    fn only_issued_sessions_are_known_and_the_oldest_is_forgotten() {
        let s = Sessions::new();
        let a = s.issue();
        assert_eq!(a.len(), 32, "128 bits in hex");
        assert!(s.touch(&a));
        assert!(!s.touch("0123456789abcdef0123456789abcdef"));
        assert_ne!(s.issue(), a);
        for _ in 0..MAX_SESSIONS {
            s.issue();
        }
        assert!(!s.touch(&a), "forgotten once the least recently seen");
    }

    #[test]
    fn token_comparison() {
        assert!(same("secret", "secret"));
        assert!(!same("secret", "secreT"));
        assert!(!same("secret", "secret2"));
    }
}
