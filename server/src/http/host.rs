//! The `Host` allowlist: the REST API answers only requests addressed to this server by a name
//! it knows — the loopback names, the address it listens on, and the names given with
//! `--allowed-host`. That is the defence against DNS rebinding: a web page of
//! `attacker.example` whose name is made to resolve to 127.0.0.1 reaches the loopback server, but
//! its browser sends `Host: attacker.example`, which is refused before any route runs (reads
//! included), token or not.

use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::problem::Problem;
use crate::text::shown;

/// The host names (without port) requests may be addressed to.
#[derive(Debug, Clone)]
pub struct AllowedHosts(Arc<[String]>);

impl AllowedHosts {
    /// The loopback names, the listening address's IP unless it is unspecified (0.0.0.0 names no
    /// host), and `extra` (the names a remote deployment is reached by).
    pub fn new(listening: Option<SocketAddr>, extra: &[String]) -> Self {
        let mut names: Vec<String> = ["localhost", "127.0.0.1", "::1"].map(str::to_owned).into();
        if let Some(addr) = listening
            && !addr.ip().is_unspecified()
        {
            names.push(addr.ip().to_string());
        }
        names.extend(extra.iter().map(|n| n.to_ascii_lowercase()));
        names.sort();
        names.dedup();
        Self(names.into())
    }

    /// True when a `Host` header value names one of the allowed hosts (any port).
    pub fn allows(&self, host: &str) -> bool {
        let name = host_name(host).to_ascii_lowercase();
        self.0.contains(&name)
    }
}

/// The name part of a `Host` value: `name[:port]`, `[v6]:port`, `v4:port`.
fn host_name(host: &str) -> &str {
    if let Some(rest) = host.strip_prefix('[') {
        return rest.split_once(']').map_or(rest, |(ip, _)| ip);
    }
    match host.rsplit_once(':') {
        Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) => name,
        _ => host,
    }
}

/// Refuses a request whose `Host` is not allowed (or missing).
pub async fn allowed_host(
    State(allowed): State<AllowedHosts>,
    request: Request,
    next: Next,
) -> Response {
    let host = request
        .headers()
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .or_else(|| request.uri().authority().map(|a| a.as_str()));
    match host {
        Some(host) if allows_ip_or_name(&allowed, host) => next.run(request).await,
        Some(host) => Problem::new(
            StatusCode::MISDIRECTED_REQUEST,
            format!(
                "Host `{}` is not a name of this server (allowed: {}; add names with \
                 --allowed-host): a page of another site reaching it through DNS rebinding is \
                 refused",
                shown(host),
                allowed.0.join(", ")
            ),
        )
        .into_response(),
        None => {
            Problem::new(StatusCode::BAD_REQUEST, "the request has no Host header").into_response()
        }
    }
}

fn allows_ip_or_name(allowed: &AllowedHosts, host: &str) -> bool {
    allowed.allows(host)
        || host_name(host)
            .parse::<IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_names_the_bound_address_and_extra_names_pass() {
        let allowed = AllowedHosts::new(
            Some("192.168.1.20:8080".parse().expect("addr")),
            &["Sim-Lab.example".into()],
        );
        for host in [
            "localhost:8080",
            "127.0.0.1:8080",
            "127.0.0.1",
            "[::1]:8080",
            "LOCALHOST",
            "192.168.1.20:8080",
            "sim-lab.example:8080",
        ] {
            assert!(allows_ip_or_name(&allowed, host), "{host}");
        }
        for host in [
            "attacker.example",
            "attacker.example:8080",
            "localhost.attacker.example",
            "127.0.0.1.nip.io:8080",
            "[::2]:8080",
            "",
        ] {
            assert!(!allows_ip_or_name(&allowed, host), "{host}");
        }
        // Every loopback address is this machine.
        assert!(allows_ip_or_name(&allowed, "127.0.0.2:8080"));
        // 0.0.0.0 names no host.
        let any = AllowedHosts::new(Some("0.0.0.0:8080".parse().expect("addr")), &[]);
        assert!(!any.allows("0.0.0.0:8080"));
    }
}
