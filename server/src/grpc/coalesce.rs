//! A connection's writes held for one turn of the async scheduler, so the commands of every
//! session on an HTTP/2 connection that are ready together leave in one `writev`.
//!
//! Without it, each command costs a system call of its own: a client's states arrive together
//! (one read), each wakes its session's response stream (hyper's task per stream, which steps
//! the session), and each session's command wakes the connection's
//! task, which tokio runs next (its LIFO slot) and which writes and flushes that one frame. On
//! loopback the `writev` is most of a state's cost, since it also runs the receiver's TCP
//! processing (`perf`, 2026-12-23: 0.7 `writev` per command with 64 sessions on one connection).
//!
//! [`Coalesced`] keeps what is written in a buffer of its own; the first flush after a write
//! (while such waits gather something, below) only wakes the connection's task again and returns
//! `Pending`, which puts that task behind every task already waiting to run (the sessions with
//! commands to hand over). The next flush writes the lot. Nothing waits on a timer, and a buffer
//! past [`HELD_BYTES`] is written at once. The same idea as Netty's `FlushConsolidationHandler`.
//!
//! A wait that gathers nothing is not repeated for ever: a lone session in lock step has no
//! neighbour to wait for, and the extra turn of the connection's task cost its round trip about
//! 4.5 µs of 120 at p50 (latency benchmark, 2026-12-24: never waiting against always, three
//! runs each; 3–6 µs in interleaved runs of this code against the code before it, see
//! `docs/src/performance.md`). After [`FRUITLESS_LIMIT`] waits in a row that gathered no more
//! bytes, a flush writes at once; one flush in [`PROBE_EVERY`] still waits, and a wait that
//! gathers more bytes (other sessions' commands, or any frame hyper wrote in the meantime; bytes
//! past [`HELD_BYTES`] count too) makes every flush wait again. With 64 sessions on one
//! connection, at 1 kHz and at 250 Hz, 93–95 % of the waits gathered something
//! (counted with a temporary probe, same day), yet with a limit of four, runs of fruitless ones
//! stopped the waits for 5 % of the flushes; the limit is 200 so that such runs stop them far
//! less often.

use std::io::{self, IoSlice};
use std::pin::Pin;
use std::task::{Context, Poll, ready};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tonic::transport::server::Connected;

/// Bytes held before they are written without waiting (a few hundred commands).
pub const HELD_BYTES: usize = 64 * 1024;

/// Waits in a row that gathered nothing before flushes stop waiting: a fifth of a second of a
/// lone session at 1 kHz (a limit of four also stopped the waits of a connection with 64
/// sessions on it, for 5 % of its flushes).
pub const FRUITLESS_LIMIT: u8 = 200;

/// While flushes do not wait, one in this many still does, to find out whether other writers
/// have come.
pub const PROBE_EVERY: u8 = 64;

/// Where the flush of what is held stands.
#[derive(Debug, Clone, Copy)]
enum Wait {
    /// No turn waited yet.
    NotYet,
    /// Waiting a turn, since `held` had this many bytes.
    Since(usize),
    /// Waited (or not waiting): written at the next flush.
    Over,
}

/// An I/O stream whose writes wait for the second flush, while such waits gather something.
#[derive(Debug)]
pub struct Coalesced<Io> {
    io: Io,
    held: Vec<u8>,
    /// How much of `held` is written.
    written: usize,
    /// Where the flush of what `held` has stands: not decided, waiting a turn, or to be written.
    wait: Wait,
    /// Waits in a row that gathered nothing (at most [`FRUITLESS_LIMIT`]).
    fruitless: u8,
    /// Flushes written at once since the last wait.
    undeferred: u8,
}

impl<Io> Coalesced<Io> {
    /// `io` with its writes coalesced.
    pub fn new(io: Io) -> Self {
        Self {
            io,
            held: Vec::with_capacity(4096),
            written: 0,
            wait: Wait::NotYet,
            fruitless: 0,
            undeferred: 0,
        }
    }

    /// The stream under it.
    pub fn get_ref(&self) -> &Io {
        &self.io
    }
}

impl<Io: AsyncWrite + Unpin> Coalesced<Io> {
    /// Writes everything held.
    fn poll_write_held(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        while self.written < self.held.len() {
            let n = ready!(Pin::new(&mut self.io).poll_write(cx, &self.held[self.written..]))?;
            if n == 0 {
                return Poll::Ready(Err(io::ErrorKind::WriteZero.into()));
            }
            self.written += n;
        }
        self.held.clear();
        self.written = 0;
        self.wait = Wait::NotYet;
        Poll::Ready(Ok(()))
    }

    /// Whether this flush waits a turn: while waits gather something, and once in
    /// [`PROBE_EVERY`] flushes otherwise.
    fn waits(&mut self) -> bool {
        if self.fruitless < FRUITLESS_LIMIT || self.undeferred + 1 >= PROBE_EVERY {
            self.undeferred = 0;
            true
        } else {
            self.undeferred += 1;
            false
        }
    }

    /// What the wait now ending gathered: more bytes than it started with, or nothing.
    fn judge_wait(&mut self, held_then: usize) {
        self.fruitless = if self.held.len() > held_then {
            0
        } else {
            self.fruitless.saturating_add(1).min(FRUITLESS_LIMIT)
        };
    }

    /// Makes room for `len` more bytes: writes what is held if they would not fit.
    fn poll_room(&mut self, cx: &mut Context<'_>, len: usize) -> Poll<io::Result<()>> {
        if self.held.len() + len > HELD_BYTES {
            // A wait that more than fills the buffer has gathered something.
            if let Wait::Since(_) = self.wait {
                self.fruitless = 0;
            }
            ready!(self.poll_write_held(cx))?;
        }
        Poll::Ready(Ok(()))
    }
}

impl<Io: AsyncWrite + Unpin> AsyncWrite for Coalesced<Io> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        ready!(this.poll_room(cx, buf.len()))?;
        if buf.len() > HELD_BYTES {
            return Pin::new(&mut this.io).poll_write(cx, buf);
        }
        this.held.extend_from_slice(buf);
        Poll::Ready(Ok(buf.len()))
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let len: usize = bufs.iter().map(|b| b.len()).sum();
        ready!(this.poll_room(cx, len))?;
        if len > HELD_BYTES {
            return Pin::new(&mut this.io).poll_write_vectored(cx, bufs);
        }
        for buf in bufs {
            this.held.extend_from_slice(buf);
        }
        Poll::Ready(Ok(len))
    }

    fn is_write_vectored(&self) -> bool {
        true
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if this.held.is_empty() {
            return Pin::new(&mut this.io).poll_flush(cx);
        }
        let wait = this.wait;
        match wait {
            Wait::NotYet if this.waits() => {
                // Woken while it runs, the task goes to the back of its worker's queue.
                this.wait = Wait::Since(this.held.len());
                cx.waker().wake_by_ref();
                return Poll::Pending;
            }
            Wait::Since(held_then) => {
                this.judge_wait(held_then);
                this.wait = Wait::Over;
            }
            Wait::NotYet | Wait::Over => this.wait = Wait::Over,
        }
        ready!(this.poll_write_held(cx))?;
        Pin::new(&mut this.io).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        ready!(this.poll_write_held(cx))?;
        Pin::new(&mut this.io).poll_shutdown(cx)
    }
}

impl<Io: AsyncRead + Unpin> AsyncRead for Coalesced<Io> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().io).poll_read(cx, buf)
    }
}

impl<Io: Connected> Connected for Coalesced<Io> {
    type ConnectInfo = Io::ConnectInfo;

    fn connect_info(&self) -> Self::ConnectInfo {
        self.io.connect_info()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};

    /// Counts its wake-ups.
    #[derive(Default)]
    struct Wakes(AtomicUsize);

    impl std::task::Wake for Wakes {
        fn wake(self: Arc<Self>) {
            self.wake_by_ref();
        }

        fn wake_by_ref(self: &Arc<Self>) {
            self.0.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// A coalescing writer on one end of an in-memory socket, and the socket's other end.
    fn a_pair() -> (Coalesced<tokio::io::DuplexStream>, tokio::io::DuplexStream) {
        let (near, far) = tokio::io::duplex(1 << 20);
        (Coalesced::new(near), far)
    }

    /// The next `len` bytes that arrive at `far`.
    async fn received(far: &mut tokio::io::DuplexStream, len: usize) -> Vec<u8> {
        let mut got = vec![0u8; len];
        far.read_exact(&mut got).await.expect("all of it arrived");
        got
    }

    #[tokio::test]
    async fn held_bytes_leave_on_the_second_flush_in_order_and_whole() {
        let (mut near, mut far) = a_pair();
        near.write_all(b"first ").await.expect("held");
        near.write_all(b"second").await.expect("held");
        // `flush` polls until done: the first poll defers, the second writes.
        near.flush().await.expect("flushed");
        let mut got = [0u8; 12];
        far.read_exact(&mut got).await.expect("arrived");
        assert_eq!(&got, b"first second");
    }

    #[tokio::test]
    async fn nothing_is_written_before_a_flush_and_the_first_flush_poll_only_defers() {
        let (mut near, mut far) = a_pair();
        near.write_all(b"command").await.expect("held");
        let wakes = Arc::new(Wakes::default());
        let waker = std::task::Waker::from(Arc::clone(&wakes));
        let mut cx = Context::from_waker(&waker);
        assert!(Pin::new(&mut near).poll_flush(&mut cx).is_pending());
        assert_eq!(
            wakes.0.load(Ordering::Relaxed),
            1,
            "the deferring poll has the task polled again"
        );
        let mut got = [0u8; 7];
        let early = tokio::time::timeout(
            std::time::Duration::from_millis(20),
            far.read_exact(&mut got),
        )
        .await;
        assert!(early.is_err(), "nothing arrives before the second flush");
        assert!(Pin::new(&mut near).poll_flush(&mut cx).is_ready());
        far.read_exact(&mut got).await.expect("arrived");
        assert_eq!(&got, b"command");
    }

    /// Writes `bytes` and flushes: whether the first poll of the flush wrote them (no wait), and
    /// then the flush polled to its end. (It yields first: the duplex stream counts its polls
    /// against the test task's cooperative budget, which a poll of the task renews.)
    async fn write_and_flush(near: &mut Coalesced<tokio::io::DuplexStream>, bytes: &[u8]) -> bool {
        tokio::task::yield_now().await;
        let mut cx = Context::from_waker(std::task::Waker::noop());
        let pinned = Pin::new(&mut *near);
        assert!(pinned.poll_write(&mut cx, bytes).is_ready(), "held");
        let at_once = Pin::new(&mut *near).poll_flush(&mut cx).is_ready();
        if !at_once {
            assert!(Pin::new(&mut *near).poll_flush(&mut cx).is_ready());
        }
        at_once
    }

    #[tokio::test]
    async fn a_lone_writer_stops_waiting_after_fruitless_waits_and_probes_now_and_then() {
        let (mut near, mut far) = a_pair();
        for _ in 0..FRUITLESS_LIMIT {
            assert!(
                !write_and_flush(&mut near, b"c").await,
                "waits while waits may gather"
            );
        }
        // Past where a count of fruitless waits that kept growing would wrap.
        let rounds = usize::from(u8::MAX - FRUITLESS_LIMIT) + 2;
        for _ in 0..rounds {
            for n in 1..PROBE_EVERY {
                assert!(
                    write_and_flush(&mut near, b"c").await,
                    "flush {n} after a fruitless wait"
                );
            }
            assert!(!write_and_flush(&mut near, b"c").await, "the probe waits");
        }
        let sent = usize::from(FRUITLESS_LIMIT) + rounds * usize::from(PROBE_EVERY);
        let got = received(&mut far, sent).await;
        assert!(got.iter().all(|&b| b == b'c'));
    }

    /// A socket that takes one byte a call and refuses every other call (a full send buffer).
    #[derive(Default)]
    struct Grudging {
        taken: Vec<u8>,
        refuse: bool,
    }

    impl AsyncWrite for Grudging {
        fn poll_write(
            self: Pin<&mut Self>,
            cx: &mut Context<'_>,
            buf: &[u8],
        ) -> Poll<io::Result<usize>> {
            let this = self.get_mut();
            this.refuse = !this.refuse;
            if !this.refuse {
                // Room frees at once: the writer may try again straight away.
                cx.waker().wake_by_ref();
                return Poll::Pending;
            }
            this.taken.extend_from_slice(&buf[..buf.len().min(1)]);
            Poll::Ready(Ok(buf.len().min(1)))
        }

        fn poll_flush(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<io::Result<()>> {
            Poll::Ready(Ok(()))
        }

        fn poll_shutdown(self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<io::Result<()>> {
            Poll::Ready(Ok(()))
        }
    }

    /// Writes `bytes` and flushes to the end: whether the flush waited a turn (its first poll
    /// wrote nothing).
    fn grudging_flush_waits(near: &mut Coalesced<Grudging>, bytes: &[u8]) -> bool {
        let mut cx = Context::from_waker(std::task::Waker::noop());
        assert!(Pin::new(&mut *near).poll_write(&mut cx, bytes).is_ready());
        // Its first write takes a byte: a first poll that writes nothing has waited.
        near.io.refuse = false;
        let before = near.io.taken.len();
        let mut polls = 0;
        let mut waited = None;
        while Pin::new(&mut *near).poll_flush(&mut cx).is_pending() {
            waited.get_or_insert(near.io.taken.len() == before);
            polls += 1;
            assert!(polls < 4 * bytes.len() + 4, "the flush ends");
        }
        waited.unwrap_or(false)
    }

    #[test]
    fn a_flush_the_socket_pushes_back_counts_once() {
        let mut near = Coalesced::new(Grudging::default());
        for n in 0..FRUITLESS_LIMIT {
            assert!(grudging_flush_waits(&mut near, b"cc"), "wait {n}");
        }
        for _ in 0..3 {
            for n in 1..PROBE_EVERY {
                assert!(!grudging_flush_waits(&mut near, b"cc"), "flush {n} at once");
            }
            assert!(grudging_flush_waits(&mut near, b"cc"), "the probe waits");
        }
        let sent = 2 * (usize::from(FRUITLESS_LIMIT) + 3 * usize::from(PROBE_EVERY));
        assert_eq!(near.io.taken, vec![b'c'; sent], "everything, in order");
    }

    /// Brings a lone writer to the point where it has stopped waiting and its probe is waiting
    /// a turn for an `a`: the bytes written so far, all `a`s.
    async fn a_pending_probe(near: &mut Coalesced<tokio::io::DuplexStream>) -> usize {
        for _ in 0..FRUITLESS_LIMIT {
            write_and_flush(near, b"a").await;
        }
        for _ in 1..PROBE_EVERY {
            assert!(write_and_flush(near, b"a").await, "not waiting");
        }
        tokio::task::yield_now().await;
        let mut cx = Context::from_waker(std::task::Waker::noop());
        assert!(Pin::new(&mut *near).poll_write(&mut cx, b"a").is_ready());
        assert!(
            Pin::new(&mut *near).poll_flush(&mut cx).is_pending(),
            "the probe"
        );
        usize::from(FRUITLESS_LIMIT) + usize::from(PROBE_EVERY)
    }

    /// Writes a `c` `count` times: each flush must wait a turn again.
    async fn every_flush_waits(near: &mut Coalesced<tokio::io::DuplexStream>, count: usize) {
        for n in 0..count {
            assert!(!write_and_flush(near, b"c").await, "flush {n} waits again");
        }
    }

    #[tokio::test]
    async fn a_wait_that_fills_the_buffer_makes_every_flush_wait_again() {
        let (mut near, mut far) = a_pair();
        let probed = a_pending_probe(&mut near).await;
        // More than the buffer holds comes in during the wait: it is written through.
        let big = vec![b'b'; HELD_BYTES + 1];
        near.write_all(&big).await.expect("written through");
        every_flush_waits(&mut near, 3).await;
        let sent = probed + big.len() + 3;
        let got = received(&mut far, sent).await;
        assert_eq!(&got[sent - 3..], b"ccc", "in order");
    }

    #[tokio::test]
    async fn a_wait_that_gathers_more_makes_every_flush_wait_again() {
        let (mut near, mut far) = a_pair();
        let probed = a_pending_probe(&mut near).await;
        // Another session's frame comes in during the wait.
        let mut cx = Context::from_waker(std::task::Waker::noop());
        assert!(Pin::new(&mut near).poll_write(&mut cx, b"b").is_ready());
        assert!(Pin::new(&mut near).poll_flush(&mut cx).is_ready());
        every_flush_waits(&mut near, 3).await;
        let sent = probed + 1 + 3;
        let got = received(&mut far, sent).await;
        assert_eq!(&got[probed - 1..], b"abccc", "in order");
    }

    #[tokio::test]
    async fn more_than_the_held_limit_is_written_without_a_flush() {
        let (mut near, mut far) = a_pair();
        let big: Vec<u8> = (0..2 * HELD_BYTES + 200).map(|i| i as u8).collect();
        near.write_all(&big[..100]).await.expect("held");
        near.write_all(&big[100..]).await.expect("written through");
        let mut got = vec![0u8; big.len()];
        tokio::time::timeout(std::time::Duration::from_secs(5), far.read_exact(&mut got))
            .await
            .expect("arrives without a flush")
            .expect("arrived");
        assert_eq!(got, big);
    }

    #[tokio::test]
    async fn shutdown_writes_what_is_held_first() {
        let (mut near, mut far) = a_pair();
        near.write_all(b"last words").await.expect("held");
        near.shutdown().await.expect("shut");
        let mut got = Vec::new();
        far.read_to_end(&mut got).await.expect("to the end");
        assert_eq!(got, b"last words");
    }
}
