//! What another Zenoh node may do through a link to the server: Zenoh's access control, with
//! every message denied unless a rule below allows it.
//!
//! Everything that reaches the server over a link is a *client* (a simulator, a monitor, a
//! script), and a client may
//!
//! - put and delete on state keys (`motion/v1/session/*/state`), which the session checks
//!   against its key ([`motion_proto::proof`]);
//! - query open, replay, close, info and the list of sessions;
//! - subscribe to command keys (its own session's, or every session's as a monitor: the rules
//!   cannot tell one session's key from another's, so commands are sealed with the session key,
//!   [`motion_proto::proof`], and a monitor without it reads none);
//! - hold a liveliness token on `motion/v1/live/client/*/*` and watch or ask for the server's on
//!   `motion/v1/live/session/*`;
//!
//! and nothing else. So no client can answer an open, a close or an info as if it were the server
//! (it cannot declare a queryable nor send a reply), publish commands or ends (no put or delete on
//! command keys), hold a session's liveliness token, or receive another client's states (they are
//! not sent to clients whatever the subscription says, and a subscription whose key is not one of
//! those above, `**` or `motion/v1/session/**` say, is refused outright and gets nothing:
//! monitors subscribe to `motion/v1/session/*/command`). A liveliness token on a wildcard key
//! covering clients' (which the rules let a client declare) counts for no client: the server
//! takes only a token on a session's exact key. The server's own messages to clients are allowed
//! by name, for the same keys.
//!
//! Zenoh applies these rules to links only; what the server does in its own process is not
//! filtered. They hold for every link, the ones the server opens too, so a server does not serve
//! through another (it takes the other for a client): Zenoh's user/password authentication is
//! one-way (the connecting side proves who it is, the accepting side does not), so a rule cannot
//! tell a server it connected to from a client. Several servers on one network therefore take a
//! Zenoh configuration file with their own `access_control` section, which the server keeps
//! (e.g. subjects by TLS certificate common names, which mutual TLS authenticates both ways);
//! a deployment behind a Zenoh router sets the router's rules itself (the session keys still
//! stand between the router's other clients and a session).

use motion_proto::keys;

use super::config::ZenohConfigError;

/// What a rule allows, on which keys, in which direction.
struct Allow {
    id: &'static str,
    /// `ingress`: from the link into the server; `egress`: from the server out on the link.
    flow: &'static str,
    messages: &'static [&'static str],
    key_exprs: Vec<String>,
}

/// The session keys a client may touch, by what it may do with them.
fn client_rules() -> Vec<Allow> {
    let state = keys::state("*");
    let queries = vec![
        keys::OPEN.to_owned(),
        keys::REPLAY.to_owned(),
        keys::ANY_CLOSE.to_owned(),
        keys::ANY_INFO.to_owned(),
        keys::LIST.to_owned(),
    ];
    let live_client = keys::LIVE_CLIENTS.to_owned();
    let live_session = keys::LIVE_SESSIONS.to_owned();
    vec![
        Allow {
            id: "client-puts-states",
            flow: "ingress",
            messages: &["put", "delete"],
            key_exprs: vec![state.clone()],
        },
        Allow {
            id: "client-asks",
            flow: "ingress",
            messages: &["query"],
            key_exprs: queries.clone(),
        },
        Allow {
            id: "client-reads-commands",
            flow: "ingress",
            messages: &["declare_subscriber"],
            key_exprs: vec![keys::ALL_COMMANDS.to_owned()],
        },
        Allow {
            id: "client-holds-its-token",
            flow: "ingress",
            messages: &["liveliness_token"],
            key_exprs: vec![live_client.clone()],
        },
        Allow {
            id: "client-watches-sessions",
            flow: "ingress",
            messages: &["declare_liveliness_subscriber", "liveliness_query"],
            key_exprs: vec![live_session.clone()],
        },
        Allow {
            id: "server-sends-commands",
            flow: "egress",
            messages: &["put", "delete"],
            key_exprs: vec![keys::ALL_COMMANDS.to_owned()],
        },
        Allow {
            id: "server-serves",
            flow: "egress",
            messages: &["declare_queryable", "reply"],
            key_exprs: queries,
        },
        Allow {
            id: "server-reads-states",
            flow: "egress",
            messages: &["declare_subscriber"],
            key_exprs: vec![state],
        },
        Allow {
            id: "server-holds-session-tokens",
            flow: "egress",
            messages: &["liveliness_token"],
            key_exprs: vec![live_session],
        },
        Allow {
            id: "server-watches-clients",
            flow: "egress",
            messages: &["declare_liveliness_subscriber", "liveliness_query"],
            key_exprs: vec![live_client],
        },
    ]
}

/// The `access_control` section: every link a client, as the module says.
fn section() -> serde_json::Value {
    let clients = client_rules();
    let rules: Vec<serde_json::Value> = clients
        .iter()
        .map(|rule| {
            serde_json::json!({
                "id": rule.id,
                "permission": "allow",
                "flows": [rule.flow],
                "messages": rule.messages,
                "key_exprs": rule.key_exprs,
            })
        })
        .collect();
    serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{ "id": "every-link" }],
        "policies": [{
            "id": "clients",
            "rules": clients.iter().map(|r| r.id).collect::<Vec<_>>(),
            "subjects": ["every-link"],
        }],
    })
}

/// Whether `config` says nothing of access control (its section is Zenoh's default), so the
/// server's rules go in.
pub fn has_own_access_control(config: &zenoh::Config) -> bool {
    let default = zenoh::Config::default().get_json("access_control").ok();
    config.get_json("access_control").ok() != default
}

/// Puts the server's rules into `config` (see the module): every link a client.
pub fn restrict_links(config: &mut zenoh::Config) -> Result<(), ZenohConfigError> {
    let value = section().to_string();
    config
        .insert_json5("access_control", &value)
        .map_err(|e| ZenohConfigError::Key {
            key: "access_control",
            value: format!("{} bytes of rules", value.len()),
            error: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rules_go_in_and_zenoh_takes_them() {
        let mut config = zenoh::Config::default();
        assert!(!has_own_access_control(&config));
        restrict_links(&mut config).expect("valid rules");
        assert!(has_own_access_control(&config));
        let section: serde_json::Value =
            serde_json::from_str(&config.get_json("access_control").expect("the section"))
                .expect("json");
        assert_eq!(section["enabled"], true);
        assert_eq!(section["default_permission"], "deny");
    }

    #[test]
    fn clients_may_not_serve_nor_send_commands() {
        for rule in client_rules() {
            if rule.flow == "ingress" {
                assert!(
                    !rule.messages.contains(&"declare_queryable")
                        && !rule.messages.contains(&"reply"),
                    "{}",
                    rule.id
                );
                if rule.messages.contains(&"put") {
                    assert_eq!(rule.key_exprs, vec![keys::state("*")], "{}", rule.id);
                }
            }
        }
    }
}
