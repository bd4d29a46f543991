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
//! only wakes the connection's task again and returns `Pending`, which puts that task behind every
//! task already waiting to run (the sessions with commands to hand over). The next flush writes
//! the lot. Nothing waits on a timer: a lone session's command goes out one scheduler turn
//! later (no other task is waiting), and a buffer past [`HELD_BYTES`] is written at once. The
//! same idea as Netty's `FlushConsolidationHandler`.

use std::io::{self, IoSlice};
use std::pin::Pin;
use std::task::{Context, Poll, ready};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tonic::transport::server::Connected;

/// Bytes held before they are written without waiting (a few hundred commands).
pub const HELD_BYTES: usize = 64 * 1024;

/// An I/O stream whose writes wait for the second flush.
#[derive(Debug)]
pub struct Coalesced<Io> {
    io: Io,
    held: Vec<u8>,
    /// How much of `held` is written.
    written: usize,
    /// Whether the connection's task has already been sent to the back of the queue for what
    /// `held` has.
    deferred: bool,
}

impl<Io> Coalesced<Io> {
    /// `io` with its writes coalesced.
    pub fn new(io: Io) -> Self {
        Self {
            io,
            held: Vec::with_capacity(4096),
            written: 0,
            deferred: false,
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
        self.deferred = false;
        Poll::Ready(Ok(()))
    }

    /// Makes room for `len` more bytes: writes what is held if they would not fit.
    fn poll_room(&mut self, cx: &mut Context<'_>, len: usize) -> Poll<io::Result<()>> {
        if self.held.len() + len > HELD_BYTES {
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
        if !this.deferred {
            // Woken while it runs, the task goes to the back of its worker's queue.
            this.deferred = true;
            cx.waker().wake_by_ref();
            return Poll::Pending;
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
    use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};

    #[tokio::test]
    async fn held_bytes_leave_on_the_second_flush_in_order_and_whole() {
        let (near, mut far) = tokio::io::duplex(1 << 20);
        let mut near = Coalesced::new(near);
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
        let (near, mut far) = tokio::io::duplex(1 << 20);
        let mut near = Coalesced::new(near);
        near.write_all(b"command").await.expect("held");
        let mut cx = Context::from_waker(std::task::Waker::noop());
        assert!(Pin::new(&mut near).poll_flush(&mut cx).is_pending());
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

    #[tokio::test]
    async fn more_than_the_held_limit_is_written_without_a_flush() {
        let (near, mut far) = tokio::io::duplex(1 << 20);
        let mut near = Coalesced::new(near);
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
        let (near, mut far) = tokio::io::duplex(1 << 20);
        let mut near = Coalesced::new(near);
        near.write_all(b"last words").await.expect("held");
        near.shutdown().await.expect("shut");
        let mut got = Vec::new();
        far.read_to_end(&mut got).await.expect("to the end");
        assert_eq!(got, b"last words");
    }
}
