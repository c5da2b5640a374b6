//! A response body sent piece by piece as the pieces are made
//! (docs/service.md "Memory"): the batch answer's envelope and items.
//!
//! The pieces travel through a bounded channel, so a client that stops
//! reading stops the sender (backpressure) and nothing else. Each piece
//! carries its bytes' share of the memory budget ([`Hold`]); the body keeps
//! a piece's share until hyper asks for the next piece. hyper asks only
//! once its write buffer of the connection is below its limit (about 400
//! KiB for HTTP/1.1; HTTP/2 once the stream's send buffer has room), so a
//! piece is charged until all but at most that much of it has been written
//! to the socket, and its buffer is freed then too.

use crate::service::budget::Hold;
use axum::body::Bytes;
use std::convert::Infallible;
use std::pin::Pin;
use std::task::{Context, Poll};
use tokio::sync::mpsc;

/// A response extension: the body goes on being made after the head (a
/// streamed batch), so the request is logged and counted when the body ends.
#[derive(Debug, Clone, Copy)]
pub struct StreamedAnswer;

/// Bytes to send and the budget they hold.
#[derive(Debug)]
struct Piece {
    bytes: Bytes,
    hold: Hold,
}

/// The sending side; [`Sender::send`] waits while the channel is full.
#[derive(Debug, Clone)]
pub struct Sender(mpsc::Sender<Piece>);

/// The body went away (the client disconnected, or the answer was dropped).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gone;

impl Sender {
    /// Queues `bytes` with the budget `hold` they keep until sent; waits
    /// while `capacity` pieces are queued.
    ///
    /// # Errors
    /// [`Gone`] when the body was dropped; `hold` is given back.
    pub async fn send(&self, bytes: Bytes, hold: Hold) -> Result<(), Gone> {
        self.0.send(Piece { bytes, hold }).await.map_err(|_| Gone)
    }

    /// Resolves once the body was dropped.
    pub async fn closed(&self) {
        self.0.closed().await;
    }
}

/// The response body: the pieces in the order sent, until every sender is
/// dropped.
#[derive(Debug)]
pub struct Streamed {
    rx: mpsc::Receiver<Piece>,
    /// The share of the piece hyper took last.
    taken: Hold,
}

/// A channel of at most `capacity` pieces waiting, and the body it feeds.
pub fn channel(capacity: usize) -> (Sender, Streamed) {
    let (tx, rx) = mpsc::channel(capacity.max(1));
    (Sender(tx), Streamed { rx, taken: Hold::default() })
}

impl http_body::Body for Streamed {
    type Data = Bytes;
    type Error = Infallible;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, Infallible>>> {
        // hyper asks for more: what it took before is (all but its buffer's worth) written.
        self.taken = Hold::default();
        match self.rx.poll_recv(cx) {
            Poll::Ready(Some(piece)) => {
                self.taken = piece.hold;
                Poll::Ready(Some(Ok(http_body::Frame::data(piece.bytes))))
            }
            Poll::Ready(None) => Poll::Ready(None),
            Poll::Pending => Poll::Pending,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::budget::MemoryBudget;
    use http_body::Body as _;

    async fn next(body: &mut Streamed) -> Option<Bytes> {
        let frame = std::future::poll_fn(|cx| Pin::new(&mut *body).poll_frame(cx)).await?;
        Some(frame.unwrap().into_data().unwrap())
    }

    #[tokio::test]
    async fn a_piece_holds_its_budget_until_the_next_is_taken() {
        const KIB: usize = 1024;
        let budget = MemoryBudget::new(1024 * KIB);
        let (tx, mut body) = channel(4);
        tx.send(Bytes::from_static(b"a"), budget.try_reserve(100 * KIB).unwrap()).await.unwrap();
        tx.send(Bytes::from_static(b"b"), budget.try_reserve(200 * KIB).unwrap()).await.unwrap();
        assert_eq!(budget.available(), 724 * KIB, "queued pieces are charged");
        assert_eq!(next(&mut body).await.as_deref(), Some(&b"a"[..]));
        assert_eq!(budget.available(), 724 * KIB, "the piece hyper holds is charged");
        assert_eq!(next(&mut body).await.as_deref(), Some(&b"b"[..]));
        assert_eq!(budget.available(), 824 * KIB, "taking the next gives the one before back");
        drop(tx);
        assert_eq!(next(&mut body).await, None);
        assert_eq!(budget.available(), 1024 * KIB, "the end gives the last one back");
    }

    #[tokio::test]
    async fn a_full_channel_waits_and_a_dropped_body_gives_everything_back() {
        let budget = MemoryBudget::new(64 * 1024);
        let (tx, body) = channel(1);
        tx.send(Bytes::from_static(b"a"), budget.try_reserve(1024).unwrap()).await.unwrap();
        let waiting = tokio::time::timeout(
            std::time::Duration::from_millis(50),
            tx.send(Bytes::from_static(b"b"), Hold::default()),
        );
        assert!(waiting.await.is_err(), "a full channel holds the sender back");
        drop(body);
        assert_eq!(budget.available(), 64 * 1024, "the pieces of a dropped body are given back");
        assert_eq!(tx.send(Bytes::from_static(b"c"), budget.try_reserve(1024).unwrap()).await, Err(Gone));
        assert_eq!(budget.available(), 64 * 1024);
        tx.closed().await;
    }
}
