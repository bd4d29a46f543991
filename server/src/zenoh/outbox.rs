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
//! That runtime has one thread unless `ZENOH_RUNTIME` gives it more: the puts and every link's
//! transmit task then take turns on that thread and never meet at the lock. (With more transmit
//! threads the puts are still correct, only no longer kept apart from the transmit tasks.)
//!
//! - The callback's side is a `try_send` on a bounded queue: it never waits. A command that finds
//!   the queue full (the transmit thread has fallen [`QUEUED_AT_MOST`] messages behind) is lost,
//!   as Zenoh's congestion control `Drop` would lose it, and logged.
//! - A put on the transmit thread must never wait for room on a link: the task it would wait for
//!   runs on the same thread. So the server sets Zenoh's `wait_before_drop` to 0
//!   ([`super::config`]): a command to a link whose queue of batches is full is dropped at once.
//! - A session's end goes through the same queue, so it follows the session's last command.
//! - The task ends once every handle is dropped.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use tokio::sync::{mpsc, oneshot};
use zenoh::Wait as _;
use zenoh::pubsub::Publisher;

/// Messages queued for the transmit thread at most: 32 ms of 128 sessions at 1 kHz.
pub const QUEUED_AT_MOST: usize = 4096;

/// A message for the transmit thread.
enum Outgoing {
    /// A sealed command and its proof.
    Put {
        publisher: Arc<Publisher<'static>>,
        payload: Vec<u8>,
        proof: Vec<u8>,
    },
    /// A session's end: a DELETE with `attachment`, and who waits for it to be sent.
    Delete {
        publisher: Arc<Publisher<'static>>,
        attachment: Vec<u8>,
        sent: oneshot::Sender<zenoh::Result<()>>,
    },
}

/// The queue to the transmit thread's task.
#[derive(Clone)]
pub struct Outbox {
    queue: mpsc::Sender<Outgoing>,
    /// Commands lost to a full queue, server-wide (for the log).
    dropped: Arc<AtomicU64>,
}

impl Outbox {
    /// Starts the task on Zenoh's transmit runtime.
    pub fn start() -> Self {
        let (queue, received) = mpsc::channel(QUEUED_AT_MOST);
        zenoh_runtime::ZRuntime::TX.spawn(send_all(received));
        Self {
            queue,
            dropped: Arc::new(AtomicU64::new(0)),
        }
    }

    /// Queues a sealed command; never waits. Lost (and logged) when the queue is full.
    pub fn put(&self, publisher: &Arc<Publisher<'static>>, payload: Vec<u8>, proof: Vec<u8>) {
        let put = Outgoing::Put {
            publisher: Arc::clone(publisher),
            payload,
            proof,
        };
        if self.queue.try_send(put).is_err() {
            let dropped = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
            if dropped.is_power_of_two() {
                tracing::warn!(
                    key = %publisher.key_expr(),
                    dropped,
                    "commands lost: the queue to Zenoh's transmit thread is full \
                     ({QUEUED_AT_MOST} messages)"
                );
            }
        }
    }

    /// Sends a session's end (a DELETE on its command key with `attachment`) after every command
    /// queued before it; resolves once it has been handed to Zenoh.
    pub async fn delete(
        &self,
        publisher: Arc<Publisher<'static>>,
        attachment: Vec<u8>,
    ) -> Result<(), String> {
        let (sent, done) = oneshot::channel();
        let delete = Outgoing::Delete {
            publisher,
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

/// The transmit thread's task: puts what comes, in order, until every sender is gone.
async fn send_all(mut received: mpsc::Receiver<Outgoing>) {
    let mut failures = 0u64;
    while let Some(outgoing) = received.recv().await {
        match outgoing {
            Outgoing::Put {
                publisher,
                payload,
                proof,
            } => {
                if let Err(e) = publisher.put(payload).attachment(proof).wait() {
                    failures += 1;
                    if failures.is_power_of_two() {
                        tracing::warn!(key = %publisher.key_expr(), failures, "publishing commands: {e}");
                    }
                }
            }
            Outgoing::Delete {
                publisher,
                attachment,
                sent,
            } => {
                let _ = sent.send(publisher.delete().attachment(attachment).wait());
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

    /// What a subscriber on `key` got: each put's first payload byte pair as a number, `None`
    /// for a DELETE.
    type Seen = Arc<Mutex<Vec<Option<u16>>>>;

    async fn watch(
        zenoh: &zenoh::Session,
        key: &'static str,
    ) -> (zenoh::pubsub::Subscriber<()>, Seen) {
        let seen: Seen = Arc::default();
        let into = Arc::clone(&seen);
        let subscriber = zenoh
            .declare_subscriber(key)
            .callback(move |sample| {
                let got = match sample.kind() {
                    SampleKind::Put => {
                        let bytes = sample.payload().to_bytes();
                        Some(u16::from_be_bytes([bytes[0], bytes[1]]))
                    }
                    SampleKind::Delete => None,
                };
                into.lock().expect("not poisoned").push(got);
            })
            .await
            .expect("a subscriber");
        (subscriber, seen)
    }

    async fn publisher(zenoh: &zenoh::Session, key: &'static str) -> Arc<Publisher<'static>> {
        Arc::new(zenoh.declare_publisher(key).await.expect("a publisher"))
    }

    fn numbered(i: u16) -> Vec<u8> {
        i.to_be_bytes().to_vec()
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn commands_go_out_in_order_and_the_end_after_every_one() {
        let zenoh = alone().await;
        let (_subscriber, seen) = watch(&zenoh, "outbox/test/order").await;
        let publisher = publisher(&zenoh, "outbox/test/order").await;
        let outbox = Outbox::start();
        for i in 0..1000 {
            outbox.put(&publisher, numbered(i), vec![0; 40]);
        }
        outbox
            .delete(Arc::clone(&publisher), vec![1])
            .await
            .expect("the end is sent");
        let seen = seen.lock().expect("not poisoned").clone();
        let expected: Vec<Option<u16>> = (0..1000).map(Some).chain([None]).collect();
        assert_eq!(seen, expected);
        assert_eq!(outbox.dropped.load(Ordering::Relaxed), 0);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_stalled_transmit_thread_loses_what_overflows_and_never_holds_up_the_sender() {
        let zenoh = alone().await;
        let (_subscriber, seen) = watch(&zenoh, "outbox/test/full").await;
        let publisher = publisher(&zenoh, "outbox/test/full").await;
        let outbox = Outbox::start();
        // Hold Zenoh's only transmit thread (the default) until the puts are done.
        let (held_tx, held) = std::sync::mpsc::channel::<()>();
        let (release, released) = std::sync::mpsc::channel::<()>();
        zenoh_runtime::ZRuntime::TX.spawn(async move {
            let _ = held_tx.send(());
            let _ = released.recv();
        });
        held.recv().expect("the transmit thread is held");
        let overflow = 25;
        let total = QUEUED_AT_MOST + overflow;
        let (done_tx, done) = std::sync::mpsc::channel();
        let (o, p) = (outbox.clone(), Arc::clone(&publisher));
        std::thread::spawn(move || {
            for i in 0..total {
                o.put(&p, numbered(i as u16), vec![0; 40]);
            }
            let _ = done_tx.send(());
        });
        let finished = done.recv_timeout(std::time::Duration::from_secs(30));
        let _ = release.send(());
        finished.expect("the puts returned while the transmit thread was held");
        assert_eq!(outbox.dropped.load(Ordering::Relaxed), overflow as u64);
        outbox
            .delete(Arc::clone(&publisher), vec![1])
            .await
            .expect("the end is sent");
        let seen = seen.lock().expect("not poisoned").clone();
        let expected: Vec<Option<u16>> =
            (0..QUEUED_AT_MOST as u16).map(Some).chain([None]).collect();
        assert_eq!(
            seen, expected,
            "the first {QUEUED_AT_MOST} in order, then the end"
        );
    }
}
