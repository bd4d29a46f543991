//! Several servers as one lab: every server answers `motion/v1/sessions/list` with a page of its
//! own sessions ([`crate::listing`]), its Zenoh id and where its REST API answers, and a
//! [`Lab`] asks every server on the Zenoh network at once (query target `ALL`), so the REST
//! listing of any of them can show the lab's sessions with their owners (`scope=network`).
//! Recordings and samples stay with the server that ran the session, fetched from its REST API.

use std::time::Duration;

use motion_proto::keys;
use motion_proto::v1 as pb;
use prost::Message as _;
use zenoh::query::{ConsolidationMode, QueryTarget, Reply};
use zenoh::sample::Locality;

use crate::listing::{self, Filters};
use crate::sessions::{Registry, ServiceError};

/// How long a lab listing waits for the other servers' replies.
pub const LIST_WAIT: Duration = Duration::from_secs(2);

/// This server as a lab's member: its Zenoh session, and what it says of itself.
#[derive(Clone)]
pub struct Lab {
    zenoh: zenoh::Session,
    rest_url: String,
}

impl std::fmt::Debug for Lab {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lab")
            .field("server", &self.server())
            .field("rest_url", &self.rest_url)
            .finish()
    }
}

/// What the other servers of a lab answered.
#[derive(Debug, Default)]
pub struct Answers {
    /// Each server's reply.
    pub lists: Vec<pb::SessionList>,
    /// Replies that were errors or could not be read, as their servers said.
    pub failures: Vec<String>,
}

impl Lab {
    /// The lab as seen from `zenoh`, this server answering REST at `rest_url` (empty: none).
    pub fn new(zenoh: zenoh::Session, rest_url: String) -> Self {
        Self { zenoh, rest_url }
    }

    /// This server's name in a lab: its Zenoh id.
    pub fn server(&self) -> String {
        self.zenoh.zid().to_string()
    }

    /// Where this server answers REST.
    pub fn rest_url(&self) -> &str {
        &self.rest_url
    }

    /// Every other server's page of sessions for `filters`, as they reply within [`LIST_WAIT`],
    /// each cut to `limit` sessions, one page per server.
    pub async fn others(&self, filters: Filters, limit: u32) -> Result<Answers, ServiceError> {
        let request = pb::ListSessionsRequest::from(filters).encode_to_vec();
        // Every server replies on the one key: without consolidation NONE, Zenoh would keep one
        // reply of them all. This server's own queryable is not asked (its page is at hand).
        let replies = self
            .zenoh
            .get(keys::LIST)
            .payload(request)
            .target(QueryTarget::All)
            .consolidation(ConsolidationMode::None)
            .allowed_destination(Locality::Remote)
            .timeout(LIST_WAIT)
            .await
            .map_err(|e| ServiceError::internal("asking the lab's servers", e))?;
        let own = self.server();
        let mut answers = Answers::default();
        while let Ok(reply) = replies.recv_async().await {
            match read(&reply) {
                Ok(list) if list.server == own => {}
                Ok(list) if answers.lists.iter().any(|l| l.server == list.server) => {}
                Ok(mut list) => {
                    list.sessions.truncate(limit as usize);
                    answers.lists.push(list);
                }
                Err(e) => answers.failures.push(e),
            }
        }
        Ok(answers)
    }
}

/// A reply to a list query.
fn read(reply: &Reply) -> Result<pb::SessionList, String> {
    match reply.result() {
        Ok(sample) => pb::SessionList::decode(sample.payload().to_bytes().as_ref())
            .map_err(|e| format!("a SessionList that does not decode: {e}")),
        // A server's ServiceError, or Zenoh's own words (its timeout is the text `Timeout`).
        Err(e) => {
            let bytes = e.payload().to_bytes();
            Err(pb::ServiceError::decode(bytes.as_ref()).map_or_else(
                |_| crate::text::shown(&String::from_utf8_lossy(&bytes)),
                |e| crate::text::shown(&e.message),
            ))
        }
    }
}

/// This server's answer to a list query on `key` with `payload` (none: every session, the
/// default page); a query on any other key (a wildcard that covers this one) is refused.
pub async fn answer(
    registry: &Registry,
    lab: &Lab,
    key: &str,
    payload: Option<&[u8]>,
) -> Result<pb::SessionList, ServiceError> {
    if key != keys::LIST {
        return Err(ServiceError::invalid_argument(format!(
            "`{}` is not {}: ask for the list on its own key",
            crate::text::shown(key),
            keys::LIST
        )));
    }
    let request = match payload {
        Some(bytes) if !bytes.is_empty() => pb::ListSessionsRequest::decode(bytes)
            .map_err(|e| ServiceError::invalid_argument(format!("a ListSessionsRequest: {e}")))?,
        _ => pb::ListSessionsRequest::default(),
    };
    let (filter, limit) = Filters::from(request)
        .parse()
        .map_err(ServiceError::invalid_argument)?;
    let page = listing::page(registry, &filter, limit, None)
        .await
        .map_err(|e| ServiceError::internal("listing sessions", e))?;
    Ok(pb::SessionList {
        server: lab.server(),
        rest_url: lab.rest_url.clone(),
        sessions: page.sessions.into_iter().map(listing::to_wire).collect(),
    })
}
