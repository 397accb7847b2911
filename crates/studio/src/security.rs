//! The checks every request passes before a handler sees it: a loopback `Host` (DNS
//! rebinding), no foreign `Origin` (cross-site requests), and the per-run token (in the query
//! once, then the cookie it sets, or the `x-inlay-token` header).

use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::AppState;

/// The cookie that carries the token after the first visit.
pub(crate) const COOKIE: &str = "inlay_token";

/// Equal strings in time that does not depend on where they differ.
fn same(a: &str, b: &str) -> bool {
    a.len() == b.len() && a.bytes().zip(b.bytes()).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn refuse(why: &str) -> Response {
    (StatusCode::FORBIDDEN, format!("forbidden: {why}\n")).into_response()
}

/// The names the page may be reached by.
fn loopback_hosts(port: u16) -> [String; 3] {
    [format!("127.0.0.1:{port}"), format!("localhost:{port}"), format!("[::1]:{port}")]
}

fn token_in_query(query: Option<&str>) -> Option<&str> {
    query?.split('&').find_map(|kv| kv.strip_prefix("token="))
}

fn token_in_cookie(headers: &HeaderMap) -> Option<String> {
    headers.get_all(header::COOKIE).iter().filter_map(|v| v.to_str().ok()).find_map(|v| {
        v.split(';').map(str::trim).find_map(|c| c.strip_prefix(&format!("{COOKIE}=")).map(str::to_string))
    })
}

/// The middleware: refuses with 403 unless the request is for this server, from its own page
/// or no page, with the token.
pub(crate) async fn guard(State(state): State<Arc<AppState>>, req: Request, next: Next) -> Response {
    let headers = req.headers();
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok()).unwrap_or("");
    let hosts = loopback_hosts(state.port);
    if !hosts.iter().any(|h| h.eq_ignore_ascii_case(host)) {
        return refuse(
            "the Host is not this machine's loopback (valid: 127.0.0.1, localhost, [::1] with the port)",
        );
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let ok = origin
            .to_str()
            .ok()
            .is_some_and(|o| hosts.iter().any(|h| o.eq_ignore_ascii_case(&format!("http://{h}"))));
        if !ok {
            return refuse("a request from another site's page");
        }
    }
    let from_query = token_in_query(req.uri().query()).is_some_and(|t| same(t, &state.token));
    let from_cookie = token_in_cookie(headers).is_some_and(|t| same(&t, &state.token));
    let from_header =
        headers.get("x-inlay-token").and_then(|h| h.to_str().ok()).is_some_and(|t| same(t, &state.token));
    if !(from_query || from_cookie || from_header) {
        return refuse("no valid token: open the address inlay studio printed");
    }
    let mut resp = next.run(req).await;
    if from_query && !from_cookie {
        let cookie = format!("{COOKIE}={}; Path=/; HttpOnly; SameSite=Strict", state.token);
        if let Ok(v) = HeaderValue::from_str(&cookie) {
            resp.headers_mut().append(header::SET_COOKIE, v);
        }
    }
    resp.headers_mut().insert("x-content-type-options", HeaderValue::from_static("nosniff"));
    resp.headers_mut().insert("cache-control", HeaderValue::from_static("no-store"));
    resp
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_found_in_the_query_and_the_cookie() {
        assert_eq!(token_in_query(Some("a=1&token=abc")), Some("abc"));
        assert_eq!(token_in_query(Some("tokens=abc")), None);
        let mut h = HeaderMap::new();
        h.insert(header::COOKIE, HeaderValue::from_static("x=1; inlay_token=abc; y=2"));
        assert_eq!(token_in_cookie(&h).as_deref(), Some("abc"));
        assert!(same("abc", "abc") && !same("abc", "abd") && !same("abc", "ab"));
    }
}
