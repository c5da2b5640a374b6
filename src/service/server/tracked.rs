//! The connection's byte stream (see the parent module): records when
//! bytes move for the connection's timeouts, tells HTTP/2 from HTTP/1 by
//! the first bytes, follows HTTP/2's frames to tell the service's own
//! keep-alive pings (and their answers) from activity, and rewrites
//! hyper's automatic error answers.

use super::Activity;
use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;

/// A TCP stream that records when bytes move, and sends hyper's automatic
/// error answers with a problem body ([`protocol`](crate::service::protocol)).
pub(super) struct Tracked {
    inner: TcpStream,
    activity: Arc<Activity>,
    /// A rewritten answer still to be written, and how much of it was.
    pending: Option<(Vec<u8>, usize)>,
    /// The connection's first bytes, up to [`PREFACE_START`]'s length, to
    /// tell HTTP/2 from HTTP/1.
    first: Vec<u8>,
    /// Whether the connection speaks HTTP/2.
    http2: bool,
    /// The frames read (from the connection's first byte, until it is
    /// known to be HTTP/1) and written.
    inbound: Frames,
    outbound: Frames,
}

/// How HTTP/2's connection preface begins (`PRI * HTTP/2.0…`, RFC 9113
/// §3.4); no HTTP/1 request of ours does.
const PREFACE_START: &[u8] = b"PRI ";

/// The length of the client's connection preface, before its first frame.
const PREFACE_LEN: usize = 24;

/// An HTTP/2 frame header's length (RFC 9113 §4.1).
const FRAME_HEAD: usize = 9;

/// The PING frame's type, and its ACK flag (RFC 9113 §6.7).
const PING: u8 = 0x6;
const ACK: u8 = 0x1;

/// One direction of an HTTP/2 connection, followed frame by frame to tell
/// the service's own keep-alive pings from everything else: the PINGs it
/// writes, and the ACKs it reads back. The peer's own pings (a client's
/// keep-alive) are activity, like any other frame, and so are our answers
/// to them.
#[derive(Debug)]
struct Frames {
    /// Bytes still to pass before the first frame (the client's preface).
    skip: usize,
    /// The frame header being read, and how much of it has come.
    head: [u8; FRAME_HEAD],
    have: usize,
    /// Payload bytes of the current frame still to pass.
    left: usize,
    /// Whether the current frame is one of our pings or their answers.
    quiet: bool,
    /// Which PINGs are ours in this direction: with the ACK flag (read:
    /// answers to our pings) or without (written: our pings).
    quiet_ack: bool,
}

impl Frames {
    fn new(skip: usize, quiet_ack: bool) -> Self {
        Self { skip, head: [0; FRAME_HEAD], have: 0, left: 0, quiet: false, quiet_ack }
    }

    /// Passes `data`, the next bytes of this direction; whether any of them
    /// is activity. The bytes of a frame header not yet complete are not:
    /// the frame is judged when its header is.
    fn pass(&mut self, mut data: &[u8]) -> bool {
        let mut counts = false;
        while !data.is_empty() {
            let n = if self.skip > 0 {
                let n = self.skip.min(data.len());
                self.skip -= n;
                counts = true;
                n
            } else if self.left > 0 {
                let n = self.left.min(data.len());
                self.left -= n;
                counts |= !self.quiet;
                n
            } else {
                let n = (FRAME_HEAD - self.have).min(data.len());
                self.head[self.have..self.have + n].copy_from_slice(&data[..n]);
                self.have += n;
                if self.have == FRAME_HEAD {
                    self.have = 0;
                    let h = self.head;
                    self.left = u32::from_be_bytes([0, h[0], h[1], h[2]]) as usize;
                    self.quiet = h[3] == PING && (h[4] & ACK != 0) == self.quiet_ack;
                    counts |= !self.quiet;
                }
                n
            };
            data = &data[n..];
        }
        counts
    }
}

impl Tracked {
    pub(super) fn new(inner: TcpStream, activity: Arc<Activity>) -> Self {
        Self {
            inner,
            activity,
            pending: None,
            first: Vec::with_capacity(PREFACE_START.len()),
            http2: false,
            inbound: Frames::new(PREFACE_LEN, true),
            outbound: Frames::new(0, false),
        }
    }

    /// Records whether a write went out (`written`, its bytes) or found
    /// the socket full.
    fn record_write<'a>(&mut self, res: &Poll<io::Result<usize>>, written: impl Iterator<Item = &'a [u8]>) {
        match res {
            Poll::Ready(Ok(n)) if *n > 0 => {
                let counts = if self.http2 { self.outbound_counts(written, *n) } else { true };
                self.activity.on_write(true, counts);
            }
            Poll::Pending => self.activity.on_write(false, true),
            Poll::Ready(_) => {}
        }
    }

    /// Passes the first `n` bytes of `written` to the outbound frames;
    /// whether any is activity.
    fn outbound_counts<'a>(&mut self, written: impl Iterator<Item = &'a [u8]>, mut n: usize) -> bool {
        let mut counts = false;
        for buf in written {
            if n == 0 {
                break;
            }
            let take = n.min(buf.len());
            counts |= self.outbound.pass(&buf[..take]);
            n -= take;
        }
        counts
    }

    /// Records bytes read.
    fn on_read(&mut self, data: &[u8]) {
        let missing = PREFACE_START.len() - self.first.len();
        let undecided = missing > 0;
        if undecided {
            self.first.extend_from_slice(&data[..missing.min(data.len())]);
            if self.first == PREFACE_START {
                self.http2 = true;
                self.activity.is_http2();
            }
        }
        // Followed from the first byte, until the connection is known to
        // be HTTP/1 (by its fourth byte at the latest).
        let counts = if undecided || self.http2 { self.inbound.pass(data) } else { true };
        self.activity.on_read(!self.http2 || counts);
    }

    /// Writes what is left of a rewritten answer; ready once none is.
    fn poll_pending(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        while let Some((bytes, done)) = self.pending.as_mut() {
            if *done == bytes.len() {
                self.pending = None;
                break;
            }
            match Pin::new(&mut self.inner).poll_write(cx, &bytes[*done..]) {
                Poll::Ready(Ok(0)) => return Poll::Ready(Err(io::ErrorKind::WriteZero.into())),
                Poll::Ready(Ok(n)) => {
                    *done += n;
                    self.activity.on_write(true, true);
                }
                Poll::Ready(Err(e)) => return Poll::Ready(Err(e)),
                Poll::Pending => {
                    self.activity.on_write(false, true);
                    return Poll::Pending;
                }
            }
        }
        Poll::Ready(Ok(()))
    }

    /// Takes `data` as an automatic error answer to rewrite, if it is one;
    /// returns how many of its bytes that consumed.
    fn take_automatic_error(&mut self, data: &[u8]) -> Option<usize> {
        let (used, answer) = crate::service::protocol::rewrite_automatic_error(data)?;
        self.pending = Some((answer, 0));
        Some(used)
    }
}

impl AsyncRead for Tracked {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        let res = Pin::new(&mut self.inner).poll_read(cx, buf);
        if matches!(res, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            let this = &mut *self;
            this.on_read(&buf.filled()[before..]);
        }
        res
    }
}

impl AsyncWrite for Tracked {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, data: &[u8]) -> Poll<io::Result<usize>> {
        std::task::ready!(self.poll_pending(cx))?;
        if let Some(used) = self.take_automatic_error(data) {
            std::task::ready!(self.poll_pending(cx))?;
            return Poll::Ready(Ok(used));
        }
        let res = Pin::new(&mut self.inner).poll_write(cx, data);
        self.record_write(&res, std::iter::once(data));
        res
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        std::task::ready!(self.poll_pending(cx))?;
        if let Some(first) = bufs.iter().find(|b| !b.is_empty()) {
            if let Some(used) = self.take_automatic_error(first) {
                std::task::ready!(self.poll_pending(cx))?;
                return Poll::Ready(Ok(used));
            }
        }
        let res = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        self.record_write(&res, bufs.iter().map(|b| &**b));
        res
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        std::task::ready!(self.poll_pending(cx))?;
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        std::task::ready!(self.poll_pending(cx))?;
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame: its header (length, type, flags, stream 0) and payload.
    fn frame(kind: u8, flags: u8, payload: &[u8]) -> Vec<u8> {
        let len = u32::try_from(payload.len()).unwrap().to_be_bytes();
        let mut f = vec![len[1], len[2], len[3], kind, flags, 0, 0, 0, 0];
        f.extend_from_slice(payload);
        f
    }

    #[test]
    fn our_pings_and_their_answers_are_told_from_everything_else() {
        let settings = frame(0x4, 0, &[0, 3, 0, 0, 0, 100]);
        let (ping, pong) = (frame(PING, 0, &[7; 8]), frame(PING, ACK, &[7; 8]));
        // Read: the preface and settings are activity; an answer to our
        // ping is not, even split anywhere; the peer's own ping is.
        let mut inbound = Frames::new(PREFACE_LEN, true);
        assert!(inbound.pass(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"));
        assert!(inbound.pass(&settings));
        for split in 1..pong.len() {
            assert!(!inbound.pass(&pong[..split]), "split at {split}");
            assert!(!inbound.pass(&pong[split..]), "split at {split}");
        }
        assert!(inbound.pass(&ping), "the peer's own ping");
        let mut both = pong.clone();
        both.extend_from_slice(&settings);
        assert!(inbound.pass(&both), "a frame after an answer");
        // Written: our ping is not activity; an answer to the peer's is,
        // and so is any other frame.
        let mut outbound = Frames::new(0, false);
        assert!(outbound.pass(&settings));
        assert!(!outbound.pass(&ping));
        assert!(outbound.pass(&pong));
        let data = frame(0x0, 0, &[1; 300]);
        assert!(!outbound.pass(&data[..5]), "half a header says nothing yet");
        assert!(outbound.pass(&data[5..]));
        assert!(!outbound.pass(&ping), "in step after a split frame");
    }
}
