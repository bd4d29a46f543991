//! The server's Zenoh configuration: peer mode on `tcp/127.0.0.1:7447` by default, a JSON5 file
//! for real deployments, and always **multicast scouting off** — peers find each other through
//! explicit `listen` / `connect` endpoints, never by sending to a multicast group. Whatever a
//! file says, two transmit settings the sessions' commands rely on are the server's own: a queue
//! of 16 batches at their priority, and no batch held back to gather more.

use std::path::{Path, PathBuf};

/// Zenoh's runtimes in the server's process unless `ZENOH_RUNTIME` says otherwise (the server
/// sets the variable first thing in `main`, before Zenoh reads it; Zenoh's own syntax, RON):
/// `rx` and `acc` handed over to `app`, with two threads; `tx` (and `net`) keep their own.
///
/// By default Zenoh registers a link's socket with the runtime that opened it (`acc` for a link
/// it accepted) and reads it on another (`rx`): each message that arrives wakes `acc`'s thread,
/// which wakes an `rx` thread. On this project's 2-core test machine a thread that wakes another
/// costs some 30–40 µs (2026-12-25, `perf sched`). Handed over to `app`, a link is read on the
/// thread its socket wakes. The transmit runtime keeps its one thread: the commands' outbox
/// (`zenoh/outbox.rs`) needs its puts and the links' transmit tasks on one thread, and Zenoh
/// itself must never read on its transmit runtime (`zenoh-transport`'s `link.rs`: "If this is
/// on ZRuntime::TX, a deadlock would occur": a message pushed with `Block` on the read path to
/// a full link would wait for the very thread that drains it). So all of Zenoh on one thread,
/// which measured 10–40 % less server CPU per state, is not taken.
pub const RUNTIMES: &str = "(rx: (handover: app), acc: (handover: app), app: (worker_threads: 2))";

/// Where the server listens for Zenoh when nothing else is said.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// The Zenoh user the server and its clients authenticate as when the server has a token (the
/// password is the token).
pub const ZENOH_USER: &str = "motion";

/// The file, in the data directory, holding the Zenoh user dictionary (`motion:TOKEN`,
/// readable by its owner only) of a server with a token while Zenoh opens; removed once it has.
pub const CREDENTIALS_FILE: &str = "zenoh-credentials";

/// How the server joins Zenoh.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohOptions {
    /// Endpoints to listen on (default [`DEFAULT_LISTEN`] unless a file says otherwise).
    pub listen: Vec<String>,
    /// Endpoints to connect to (routers or peers).
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file; `listen` and `connect` override its endpoints.
    pub config_file: Option<PathBuf>,
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ZenohConfigError {
    /// The file could not be read or parsed.
    #[error("Zenoh configuration {path}: {error}")]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        error: String,
    },
    /// A key could not be set.
    #[error("Zenoh configuration `{key}` = {value}: {error}")]
    Key {
        /// The key, e.g. `listen/endpoints`.
        key: &'static str,
        /// The value tried.
        value: String,
        /// Why.
        error: String,
    },
    /// The credentials could not be set up (the token itself is never shown).
    #[error("Zenoh credentials {path}: {error}")]
    Credentials {
        /// The dictionary file.
        path: PathBuf,
        /// Why.
        error: String,
    },
}

/// Requires every Zenoh link to the server to authenticate with `token`: Zenoh's user/password
/// authentication, a challenge answered with an HMAC of the password, so the token never
/// crosses the link. Writes the dictionary `motion:TOKEN` to [`CREDENTIALS_FILE`] in `dir`
/// (owner-only) and presents the same credentials on the links the server opens itself (to a
/// router or another server).
pub fn require_token(
    config: &mut zenoh::Config,
    dir: &Path,
    token: &str,
) -> Result<(), ZenohConfigError> {
    let path = dir.join(CREDENTIALS_FILE);
    let failed = |error: String| ZenohConfigError::Credentials {
        path: path.clone(),
        error,
    };
    write_owner_only(&path, format!("{ZENOH_USER}:{token}\n").as_bytes())
        .map_err(|e| failed(e.to_string()))?;
    let dictionary = serde_json::to_string(&path.display().to_string()).unwrap_or_default();
    for (key, value) in [
        ("transport/auth/usrpwd/dictionary_file", dictionary),
        (
            "transport/auth/usrpwd/user",
            serde_json::to_string(ZENOH_USER).unwrap_or_default(),
        ),
        (
            "transport/auth/usrpwd/password",
            serde_json::to_string(token).unwrap_or_default(),
        ),
    ] {
        // The error names the key only: the value may be the token.
        config
            .insert_json5(key, &value)
            .map_err(|e| failed(format!("`{key}`: {e}")))?;
    }
    Ok(())
}

/// Writes `bytes` to `path`, readable and writable by its owner only.
fn write_owner_only(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write as _;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let mut file = options.open(path)?;
    #[cfg(unix)]
    std::fs::set_permissions(path, std::os::unix::fs::PermissionsExt::from_mode(0o600))?;
    file.write_all(bytes)
}

fn set(
    config: &mut zenoh::Config,
    key: &'static str,
    value: String,
) -> Result<(), ZenohConfigError> {
    config
        .insert_json5(key, &value)
        .map_err(|e| ZenohConfigError::Key {
            key,
            value,
            error: e.to_string(),
        })
}

fn json_list(endpoints: &[String]) -> String {
    serde_json::to_string(endpoints).unwrap_or_else(|_| "[]".into())
}

impl ZenohOptions {
    /// The Zenoh configuration these options give.
    pub fn config(&self) -> Result<zenoh::Config, ZenohConfigError> {
        let mut config = match &self.config_file {
            Some(path) => read(path)?,
            None => {
                let mut c = zenoh::Config::default();
                set(&mut c, "mode", "\"peer\"".into())?;
                set(
                    &mut c,
                    "listen/endpoints",
                    json_list(&[DEFAULT_LISTEN.into()]),
                )?;
                c
            }
        };
        set(&mut config, "scouting/multicast/enabled", "false".into())?;
        // Nor does it tell peers of each other: a client reaches the service through the
        // server's endpoints (and its access control), never directly another client.
        set(&mut config, "scouting/gossip/enabled", "false".into())?;
        // The most batches Zenoh queues per link for commands' priority before congestion
        // control drops (see `session`).
        set(
            &mut config,
            "transport/link/tx/queue/size/real_time",
            "16".into(),
        )?;
        // A link's transmit task never holds a batch back to gather more (what comes in while it
        // writes is batched anyway). With Zenoh's default of 1 ms, a task that found another
        // callback writing into the batch it came to take backed off on a Tokio timer, whose
        // millisecond ticks held the commands for up to two of them.
        set(
            &mut config,
            "transport/link/tx/queue/batching/time_limit",
            "0".into(),
        )?;
        // A live session's commands are put from Zenoh's transmit thread (`outbox`), where a
        // wait for room on a full link could only wait for that thread itself: a command that
        // finds its link's queue full is dropped at once.
        set(
            &mut config,
            "transport/link/tx/queue/congestion_control/drop/wait_before_drop",
            "0".into(),
        )?;
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", json_list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", json_list(&self.connect))?;
        }
        Ok(config)
    }
}

fn read(path: &Path) -> Result<zenoh::Config, ZenohConfigError> {
    zenoh::Config::from_file(path).map_err(|e| ZenohConfigError::File {
        path: path.to_owned(),
        error: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get(config: &zenoh::Config, key: &str) -> String {
        config.get_json(key).expect("key exists")
    }

    /// Simulators are told to run Zenoh's runtimes as the server does.
    #[test]
    fn the_client_library_recommends_the_servers_runtimes() {
        assert_eq!(motion_client::zenoh::RUNTIMES, RUNTIMES);
    }

    #[test]
    fn defaults_listen_on_loopback_with_multicast_off() {
        let c = ZenohOptions::default().config().expect("valid");
        assert_eq!(get(&c, "mode"), "\"peer\"");
        assert_eq!(get(&c, "listen/endpoints"), "[\"tcp/127.0.0.1:7447\"]");
        assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
        assert_eq!(get(&c, "scouting/gossip/enabled"), "false");
        assert_eq!(get(&c, "transport/link/tx/queue/size/real_time"), "16");
        assert_eq!(get(&c, "transport/link/tx/queue/batching/time_limit"), "0");
        assert_eq!(
            get(
                &c,
                "transport/link/tx/queue/congestion_control/drop/wait_before_drop"
            ),
            "0"
        );
    }

    #[test]
    fn a_file_is_read_and_multicast_stays_off() {
        let dir = std::env::temp_dir().join(format!("zenoh-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let file = dir.join("zenoh.json5");
        std::fs::write(
            &file,
            "{ mode: \"peer\", scouting: { multicast: { enabled: true } },\n  listen: { endpoints: [\"tcp/127.0.0.1:7450\"] },\n  transport: { link: { tx: { queue: { batching: { time_limit: 5 }, congestion_control: { drop: { wait_before_drop: 2000 } } } } } } }\n",
        )
        .expect("writes");
        let options = ZenohOptions {
            connect: vec!["tcp/127.0.0.1:7451".into()],
            config_file: Some(file.clone()),
            ..Default::default()
        };
        let c = options.config().expect("valid");
        assert_eq!(get(&c, "listen/endpoints"), "[\"tcp/127.0.0.1:7450\"]");
        assert_eq!(get(&c, "connect/endpoints"), "[\"tcp/127.0.0.1:7451\"]");
        assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
        assert_eq!(get(&c, "transport/link/tx/queue/size/real_time"), "16");
        assert_eq!(get(&c, "transport/link/tx/queue/batching/time_limit"), "0");
        assert_eq!(
            get(
                &c,
                "transport/link/tx/queue/congestion_control/drop/wait_before_drop"
            ),
            "0"
        );
        std::fs::write(&file, "{ mode: \"peer\", bogus_key: 1 }").expect("writes");
        let err = options.config().expect_err("unknown key");
        assert!(err.to_string().starts_with("Zenoh configuration "), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_token_goes_into_an_owner_only_dictionary_and_the_credentials() {
        let dir = std::env::temp_dir().join(format!("zenoh-token-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let mut c = ZenohOptions::default().config().expect("valid");
        require_token(&mut c, &dir, "a-token-of-sixteen-plus").expect("set");
        let file = dir.join(CREDENTIALS_FILE);
        assert_eq!(
            std::fs::read_to_string(&file).expect("written"),
            "motion:a-token-of-sixteen-plus\n"
        );
        let mode = std::os::unix::fs::PermissionsExt::mode(
            &std::fs::metadata(&file).expect("meta").permissions(),
        );
        assert_eq!(mode & 0o777, 0o600);
        assert_eq!(get(&c, "transport/auth/usrpwd/user"), "\"motion\"");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_endpoints_are_named() {
        let options = ZenohOptions {
            listen: vec!["not an endpoint".into()],
            ..Default::default()
        };
        let err = options.config().expect_err("refused");
        assert!(
            err.to_string()
                .starts_with("Zenoh configuration `listen/endpoints` = [\"not an endpoint\"]"),
            "{err}"
        );
    }
}
