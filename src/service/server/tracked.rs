//! The connection's byte stream (see the parent module): records when
//! bytes move for the connection's timeouts, tells HTTP/2 from HTTP/1 by
//! the first bytes, and rewrites hyper's automatic error answers.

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
}

/// How HTTP/2's connection preface begins (`PRI * HTTP/2.0…`, RFC 9113
/// §3.4); no HTTP/1 request of ours does.
const PREFACE_START: &[u8] = b"PRI ";

impl Tracked {
    pub(super) fn new(inner: TcpStream, activity: Arc<Activity>) -> Self {
        Self { inner, activity, pending: None, first: Vec::with_capacity(PREFACE_START.len()) }
    }

    /// Records whether a write went out or found the socket full.
    fn record_write(&self, res: &Poll<io::Result<usize>>) {
        match res {
            Poll::Ready(Ok(n)) if *n > 0 => self.activity.on_write(true),
            Poll::Pending => self.activity.on_write(false),
            Poll::Ready(_) => {}
        }
    }

    /// Records bytes read.
    fn on_read(&mut self, data: &[u8]) {
        let missing = PREFACE_START.len() - self.first.len();
        if missing > 0 {
            self.first.extend_from_slice(&data[..missing.min(data.len())]);
            if self.first == PREFACE_START {
                self.activity.is_http2();
            }
        }
        self.activity.on_read();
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
                    self.activity.on_write(true);
                }
                Poll::Ready(Err(e)) => return Poll::Ready(Err(e)),
                Poll::Pending => {
                    self.activity.on_write(false);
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
        self.record_write(&res);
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
        self.record_write(&res);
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
