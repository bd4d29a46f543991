//! Where a live session's commands and its end are put from: one task on Zenoh's own transmit
//! runtime, fed by a queue that never makes the sender wait.
//!
//! Zenoh (`zenoh-transport` 1.10, `common/pipeline.rs`) writes a put into its link's current
//! batch under a lock, and the link's transmit task takes that batch under the same lock, with
//! `try_lock`. A transmit task that finds a put holding it backs off on a Tokio timer, and
//! Tokio's timer counts whole milliseconds: even a back-off of zero waits for the next tick.
//! While it backs off, later puts do not wake it. Put from Zenoh's receiving threads (each
//! state's callback), the commands of sessions sharing a link met their transmit task that way
//! often enough to hold a command for a millisecond or two in every hundred.
//!
//! Here every live command is put from one task on Zenoh's transmit runtime (`ZRuntime::TX`).
//! That runtime has one thread unless `ZENOH_RUNTIME` gives it more (the server binary leaves it
//! its own, [`super::RUNTIMES`]): the puts and every link's
//! transmit task then take turns on that thread instead of meeting at the lock. (With more
//! transmit threads the puts are still correct, only no longer kept apart from the transmit
//! tasks.)
//!
//! - The callback's side is a `try_send` on a bounded queue: it never waits. A command that finds
//!   the queue full (the transmit thread has fallen [`QUEUED_AT_MOST`] messages behind) is lost,
//!   as Zenoh's congestion control `Drop` would lose it, and logged; so is one whose own key has
//!   [`WAITING_PER_KEY_AT_MOST`] waiting already, so that a session whose client sends far ahead
//!   of real time loses its own commands before it can crowd out the others'.
//! - A put on the transmit thread must never wait for room on a link: the task it would wait for
//!   runs on the same thread. So the server sets Zenoh's `wait_before_drop` to 0
//!   ([`super::config`]): a command to a link whose queue of batches is full is dropped at once.
//!   A put still takes its link's queue lock for its priority, which a message waiting for room
//!   (congestion control `Block`) holds while it waits: nothing else the server sends uses the
//!   commands' priority (`RealTime`; replays send at `DataHigh`). A link without QoS has one
//!   queue for every priority, where a reply waiting for room holds up this thread until the
//!   reply has room or Zenoh closes the link (`docs/src/protocol.md`, Congestion).
//! - A session's end goes through the same queue, so it follows the session's last command.
//! - Dropping a publisher undeclares it (locks and messages of Zenoh's own): the task never drops
//!   the last reference itself, it hands that to a task on the server's runtime.
//! - The task ends once every handle is dropped.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use tokio::sync::{mpsc, oneshot};
use zenoh::Wait as _;
use zenoh::pubsub::Publisher;

/// Messages queued for the transmit thread at most: 32 ms of 128 sessions at 1 kHz.
pub const QUEUED_AT_MOST: usize = 4096;

/// Messages of one key queued at most: a quarter of a second of a 1 kHz session.
pub const WAITING_PER_KEY_AT_MOST: usize = 256;

/// A publisher the outbox puts on, and how many of its messages wait in the queue.
#[derive(Debug)]
pub struct Queued {
    publisher: Publisher<'static>,
    waiting: AtomicUsize,
}

impl Queued {
    /// A publisher with none of its messages queued yet.
    pub fn new(publisher: Publisher<'static>) -> Arc<Self> {
        Arc::new(Self {
            publisher,
            waiting: AtomicUsize::new(0),
        })
    }

    /// The publisher, for a put of one's own (a replay's).
    pub fn publisher(&self) -> &Publisher<'static> {
        &self.publisher
    }
}

/// A message for the transmit thread.
enum Outgoing {
    /// A sealed command and its proof.
    Put {
        to: Arc<Queued>,
        payload: Vec<u8>,
        proof: Vec<u8>,
    },
    /// A session's end: a DELETE with `attachment`, and who waits for it to be sent.
    Delete {
        to: Arc<Queued>,
        attachment: Vec<u8>,
        sent: oneshot::Sender<zenoh::Result<()>>,
    },
}

/// The queue to the transmit thread's task.
#[derive(Clone)]
pub struct Outbox {
    queue: mpsc::Sender<Outgoing>,
    /// Commands lost to a full queue or a key with too many waiting, server-wide (for the log).
    dropped: Arc<AtomicU64>,
}

impl Outbox {
    /// Starts the task on Zenoh's transmit runtime, and the one that drops its publishers on
    /// the caller's runtime.
    pub fn start() -> Self {
        let (queue, received) = mpsc::channel(QUEUED_AT_MOST);
        let (graves, mut buried) = mpsc::unbounded_channel::<Arc<Queued>>();
        tokio::spawn(async move { while buried.recv().await.is_some() {} });
        zenoh_runtime::ZRuntime::TX.spawn(send_all(received, graves));
        Self {
            queue,
            dropped: Arc::new(AtomicU64::new(0)),
        }
    }

    /// Queues a sealed command; never waits. Lost (and logged) when the queue is full or the key
    /// has [`WAITING_PER_KEY_AT_MOST`] waiting.
    pub fn put(&self, to: &Arc<Queued>, payload: Vec<u8>, proof: Vec<u8>) {
        if self.enqueue(to, payload, proof) {
            return;
        }
        let dropped = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
        if dropped.is_power_of_two() {
            tracing::warn!(
                key = %to.publisher.key_expr(),
                dropped,
                "commands lost: the queue to Zenoh's transmit thread is full \
                 ({QUEUED_AT_MOST} messages, {WAITING_PER_KEY_AT_MOST} a key)"
            );
        }
    }

    /// True if the command found room, in the queue and within its key's share.
    fn enqueue(&self, to: &Arc<Queued>, payload: Vec<u8>, proof: Vec<u8>) -> bool {
        if to.waiting.load(Ordering::Relaxed) >= WAITING_PER_KEY_AT_MOST {
            return false;
        }
        to.waiting.fetch_add(1, Ordering::Relaxed);
        let put = Outgoing::Put {
            to: Arc::clone(to),
            payload,
            proof,
        };
        let queued = self.queue.try_send(put).is_ok();
        if !queued {
            to.waiting.fetch_sub(1, Ordering::Relaxed);
        }
        queued
    }

    /// Sends a session's end (a DELETE on its command key with `attachment`) after every command
    /// queued before it; resolves once it has been handed to Zenoh.
    pub async fn delete(&self, to: Arc<Queued>, attachment: Vec<u8>) -> Result<(), String> {
        let (sent, done) = oneshot::channel();
        let delete = Outgoing::Delete {
            to,
            attachment,
            sent,
        };
        // The end waits for room: it is one message per session, and it must not be lost to a
        // burst of commands.
        self.queue
            .send(delete)
            .await
            .map_err(|_| "the transmit thread's task has ended".to_owned())?;
        match done.await {
            Ok(result) => result.map_err(|e| e.to_string()),
            Err(_) => Err("the transmit thread's task dropped the end".to_owned()),
        }
    }
}

/// The transmit thread's task: puts what comes, in order, until every sender is gone. A
/// publisher it holds the last reference to goes to `graves`, to be undeclared elsewhere.
async fn send_all(
    mut received: mpsc::Receiver<Outgoing>,
    graves: mpsc::UnboundedSender<Arc<Queued>>,
) {
    let mut failures = 0u64;
    let release = |to: Arc<Queued>| {
        if Arc::strong_count(&to) == 1 {
            // Gone only at shutdown, when the runtime that would drop it has stopped.
            let _ = graves.send(to);
        }
    };
    while let Some(outgoing) = received.recv().await {
        match outgoing {
            Outgoing::Put { to, payload, proof } => {
                if let Err(e) = to.publisher.put(payload).attachment(proof).wait() {
                    failures += 1;
                    if failures.is_power_of_two() {
                        tracing::warn!(key = %to.publisher.key_expr(), failures, "publishing commands: {e}");
                    }
                }
                to.waiting.fetch_sub(1, Ordering::Relaxed);
                release(to);
            }
            Outgoing::Delete {
                to,
                attachment,
                sent,
            } => {
                let _ = sent.send(to.publisher.delete().attachment(attachment).wait());
                release(to);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;
    use zenoh::sample::SampleKind;

    /// A peer on no network at all (no endpoint, no scouting): its own subscribers get its puts.
    async fn alone() -> zenoh::Session {
        let mut config = zenoh::Config::default();
        for (key, value) in [
            ("mode", "\"peer\""),
            ("listen/endpoints", "[]"),
            ("scouting/multicast/enabled", "false"),
            ("scouting/gossip/enabled", "false"),
        ] {
            config.insert_json5(key, value).expect("a valid setting");
        }
        zenoh::open(config).await.expect("a Zenoh session")
    }

    /// What a subscriber on `keys` got, in order: each message's key and, for a put, the number
    /// in its first two bytes (`None` for a DELETE).
    type Seen = Arc<Mutex<Vec<(String, Option<u16>)>>>;

    async fn watch(zenoh: &zenoh::Session, keys: &str) -> (zenoh::pubsub::Subscriber<()>, Seen) {
        let seen: Seen = Arc::default();
        let into = Arc::clone(&seen);
        let subscriber = zenoh
            .declare_subscriber(keys.to_owned())
            .callback(move |sample| {
                let number = match sample.kind() {
                    SampleKind::Put => {
                        let bytes = sample.payload().to_bytes();
                        Some(u16::from_be_bytes([bytes[0], bytes[1]]))
                    }
                    SampleKind::Delete => None,
                };
                let key = sample.key_expr().as_str().to_owned();
                into.lock().expect("not poisoned").push((key, number));
            })
            .await
            .expect("a subscriber");
        (subscriber, seen)
    }

    async fn queued(zenoh: &zenoh::Session, key: &str) -> Arc<Queued> {
        Queued::new(
            zenoh
                .declare_publisher(key.to_owned())
                .await
                .expect("a publisher"),
        )
    }

    fn numbered(i: usize) -> Vec<u8> {
        (i as u16).to_be_bytes().to_vec()
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn commands_go_out_in_order_and_the_end_after_every_one() {
        let zenoh = alone().await;
        let (_subscriber, seen) = watch(&zenoh, "outbox/order").await;
        let to = queued(&zenoh, "outbox/order").await;
        let outbox = Outbox::start();
        // Each waits for the one before it, so the key's own bound never drops one.
        for i in 0..1000 {
            outbox.put(&to, numbered(i), vec![0; 40]);
            while to.waiting.load(Ordering::Relaxed) > WAITING_PER_KEY_AT_MOST / 2 {
                tokio::task::yield_now().await;
            }
        }
        outbox
            .delete(Arc::clone(&to), vec![1])
            .await
            .expect("the end is sent");
        let seen: Vec<Option<u16>> = seen
            .lock()
            .expect("not poisoned")
            .iter()
            .map(|s| s.1)
            .collect();
        let expected: Vec<Option<u16>> = (0..1000).map(Some).chain([None]).collect();
        assert_eq!(seen, expected);
        assert_eq!(outbox.dropped.load(Ordering::Relaxed), 0);
    }

    /// Holds a stalled transmit thread: one more key than the queue has room for, each sent more
    /// than its own bound. Needs Zenoh's default of one transmit thread (`ZENOH_RUNTIME` unset).
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stalled_transmit_thread_never_holds_up_the_sender_and_no_key_takes_the_others_room()
    {
        if std::env::var_os("ZENOH_RUNTIME").is_some() {
            eprintln!("skipped: ZENOH_RUNTIME may give the transmit runtime more than one thread");
            return;
        }
        let zenoh = alone().await;
        let (_subscriber, seen) = watch(&zenoh, "outbox/full/*").await;
        let keys = QUEUED_AT_MOST / WAITING_PER_KEY_AT_MOST + 1;
        let sent_each = WAITING_PER_KEY_AT_MOST + 44;
        let mut publishers = Vec::new();
        for k in 0..keys {
            publishers.push(queued(&zenoh, &format!("outbox/full/{k}")).await);
        }
        let outbox = Outbox::start();
        // Hold Zenoh's only transmit thread until the puts are done.
        let (held_tx, held) = std::sync::mpsc::channel::<()>();
        let (release, released) = std::sync::mpsc::channel::<()>();
        zenoh_runtime::ZRuntime::TX.spawn(async move {
            let _ = held_tx.send(());
            let _ = released.recv();
        });
        held.recv().expect("the transmit thread is held");
        let (done_tx, done) = std::sync::mpsc::channel();
        let (o, p) = (outbox.clone(), publishers.clone());
        std::thread::spawn(move || {
            for to in &p {
                for i in 0..sent_each {
                    o.put(to, numbered(i), vec![0; 40]);
                }
            }
            let _ = done_tx.send(());
        });
        let finished = done.recv_timeout(std::time::Duration::from_secs(30));
        let _ = release.send(());
        finished.expect("the puts returned while the transmit thread was held");
        assert_eq!(
            outbox.dropped.load(Ordering::Relaxed),
            (keys * sent_each - QUEUED_AT_MOST) as u64,
            "each key past its bound, and the last key wholly: the queue was full"
        );
        let last = publishers.last().expect("keys");
        outbox
            .delete(Arc::clone(last), vec![1])
            .await
            .expect("the end is sent");
        let seen = seen.lock().expect("not poisoned").clone();
        let mut expected: Vec<(String, Option<u16>)> = (0..keys - 1)
            .flat_map(|k| {
                (0..WAITING_PER_KEY_AT_MOST as u16)
                    .map(move |i| (format!("outbox/full/{k}"), Some(i)))
            })
            .collect();
        expected.push((format!("outbox/full/{}", keys - 1), None));
        assert_eq!(
            seen, expected,
            "each key's first {WAITING_PER_KEY_AT_MOST} in order, then the end"
        );
    }
}
