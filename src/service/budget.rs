//! The memory budget (docs/service.md "Memory"): the bytes of requests in
//! flight — bodies while they are read and held, answers while they are
//! built, held and sent — are reserved from one process-wide budget
//! (`--max-inflight-bytes`) before they are allocated. A request that cannot
//! reserve is answered 503 `overloaded`, like a full queue; so however many
//! clients send worst-case bodies at once, the bytes they hold stay within
//! the budget.
//!
//! Reservations are in KiB units of one semaphore; a [`Hold`] gives its
//! bytes back when dropped — for an answer, when its body has been sent
//! (or the client went away).

use crate::api::problem::Problem;
use std::io;
use std::sync::Arc;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// Bytes per semaphore permit.
const UNIT: usize = 1024;

/// Answers are reserved in steps of this many bytes while they are written.
const STEP: usize = 64 * 1024;

/// The process-wide budget; cheap to clone.
#[derive(Debug, Clone)]
pub struct MemoryBudget {
    permits: Arc<Semaphore>,
    total: usize,
}

/// Bytes reserved from the budget, given back on drop.
#[derive(Debug, Default)]
pub struct Hold(Option<OwnedSemaphorePermit>);

impl Hold {
    /// Adds `other`'s bytes to this hold.
    pub fn merge(&mut self, other: Hold) {
        match (&mut self.0, other.0) {
            (Some(mine), Some(theirs)) => mine.merge(theirs),
            (mine @ None, theirs) => *mine = theirs,
            (_, None) => {}
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.0.as_ref().map_or(0, |p| p.num_permits() * UNIT)
    }
}

/// The budget is spent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exhausted {
    /// The budget, bytes.
    pub total: usize,
}

impl MemoryBudget {
    /// A budget of `total` bytes.
    pub fn new(total: usize) -> Self {
        let units = (total / UNIT).max(1);
        Self { permits: Arc::new(Semaphore::new(units)), total: units * UNIT }
    }

    /// The budget, bytes.
    pub fn total(&self) -> usize {
        self.total
    }

    /// Bytes free right now.
    pub fn available(&self) -> usize {
        self.permits.available_permits() * UNIT
    }

    /// Reserves `bytes` (rounded up to whole KiB) at once, or refuses.
    ///
    /// # Errors
    /// [`Exhausted`] when fewer are free.
    pub fn try_reserve(&self, bytes: usize) -> Result<Hold, Exhausted> {
        let units = bytes.div_ceil(UNIT);
        if units == 0 {
            return Ok(Hold::default());
        }
        let units = u32::try_from(units).map_err(|_| Exhausted { total: self.total })?;
        self.permits
            .clone()
            .try_acquire_many_owned(units)
            .map(|p| Hold(Some(p)))
            .map_err(|_| Exhausted { total: self.total })
    }
}

/// Why an answer could not be written within its bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnswerRefused {
    /// Over the answer's own cap (`--max-answer-bytes`), bytes.
    TooLarge(usize),
    /// The process-wide budget is spent.
    Budget(Exhausted),
}

impl AnswerRefused {
    /// The `answer-too-large` problem of an answer over a cap of `max`
    /// bytes (a 422, on both transports).
    pub fn too_large(max: usize) -> Problem {
        Problem::new(
            422,
            "answer-too-large",
            "Answer too large",
            format!(
                "the answer would be over the limit of {max} bytes; ask for less (fewer frames or scenes, \
                 include_frames or include_candidates left out) or split the batch"
            ),
        )
    }
}

/// Refuses an answer over the answer-frames limit (`--max-answer-frames`:
/// frames × scenes), before any planning; `path` is where the frames are
/// asked for (`options.frames` of a plan, `requests` of a batch).
///
/// # Errors
/// 422 at `path` when `frames` is over `max`.
pub fn check_answer_frames(frames: u64, max: u64, path: &str) -> Result<(), Problem> {
    if frames <= max {
        return Ok(());
    }
    Err(Problem::field(
        path,
        format!(
            "the answer would hold {frames} sampled frames (include_frames: frames summed over the scenes); the \
             limit is {max}: ask for fewer frames, leave include_frames out, or split the batch"
        ),
    ))
}

/// Reserves an answer of `bytes`, known before it is written (an encoded
/// protobuf message), within `max` bytes and the budget: the same bounds
/// as [`to_json_within`], checked before a byte is written.
///
/// # Errors
/// [`AnswerRefused::TooLarge`] over `max`, else [`AnswerRefused::Budget`]
/// when the budget has not that much free.
pub fn reserve_within(bytes: usize, max: usize, budget: &MemoryBudget) -> Result<Hold, AnswerRefused> {
    if bytes > max {
        return Err(AnswerRefused::TooLarge(max));
    }
    budget.try_reserve(bytes).map_err(AnswerRefused::Budget)
}

/// What is left of one answer's cap (`--max-answer-bytes`) as its parts
/// are charged in order: a batch's items, in request order, so which items
/// fit depends on the request alone, never on which item finished first.
#[derive(Debug)]
pub struct AnswerCap {
    left: usize,
    max: usize,
}

impl AnswerCap {
    /// A cap of `max` bytes, none of them charged yet.
    pub fn new(max: usize) -> Self {
        Self { left: max, max }
    }

    /// Charges `n` bytes if they fit in what is left; charges nothing if
    /// they do not.
    ///
    /// # Errors
    /// [`AnswerRefused::TooLarge`] when `n` is more than what is left.
    pub fn charge(&mut self, n: usize) -> Result<(), AnswerRefused> {
        self.left = self.left.checked_sub(n).ok_or(AnswerRefused::TooLarge(self.max))?;
        Ok(())
    }
}

/// Serialises `value` as compact JSON, reserving its bytes from `budget`
/// as they are written, within `max` bytes: an answer over either stops
/// being written at once (it never exists in full), and its reservations
/// are given back.
///
/// # Errors
/// [`AnswerRefused`] when the answer would pass `max` or the budget.
pub fn to_json_within<T: serde::Serialize>(
    value: &T,
    max: usize,
    budget: &MemoryBudget,
) -> Result<(Vec<u8>, Hold), AnswerRefused> {
    let mut w = Writer { buf: Vec::new(), reserved: 0, hold: Hold::default(), max, budget, refused: None };
    match serde_json::to_writer(&mut w, value) {
        Ok(()) => Ok((w.buf, w.hold)),
        // Answers hold only finite numbers and strings: the writer's own
        // refusal is the only error.
        Err(_) => Err(w.refused.unwrap_or(AnswerRefused::TooLarge(max))),
    }
}

struct Writer<'a> {
    buf: Vec<u8>,
    reserved: usize,
    hold: Hold,
    /// The answer's cap, bytes.
    max: usize,
    budget: &'a MemoryBudget,
    refused: Option<AnswerRefused>,
}

impl io::Write for Writer<'_> {
    fn write(&mut self, data: &[u8]) -> io::Result<usize> {
        let need = self.buf.len() + data.len();
        if need > self.reserved {
            let more = (need - self.reserved).div_ceil(STEP) * STEP;
            // `reserved` never passes `max`: no overflow.
            if more > self.max - self.reserved {
                self.refused = Some(AnswerRefused::TooLarge(self.max));
                return Err(io::Error::other("answer over its cap"));
            }
            match self.budget.try_reserve(more) {
                Ok(h) => self.hold.merge(h),
                Err(e) => {
                    self.refused = Some(AnswerRefused::Budget(e));
                    return Err(io::Error::other("memory budget spent"));
                }
            }
            self.reserved += more;
        }
        self.buf.extend_from_slice(data);
        Ok(data.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reservations_are_given_back_on_drop() {
        let b = MemoryBudget::new(10 * UNIT);
        let a = b.try_reserve(4 * UNIT).unwrap();
        let mut c = b.try_reserve(5 * UNIT + 1).unwrap();
        assert_eq!((a.bytes(), c.bytes(), b.available()), (4 * UNIT, 6 * UNIT, 0));
        assert_eq!(b.try_reserve(1).unwrap_err(), Exhausted { total: 10 * UNIT });
        c.merge(a);
        assert_eq!(c.bytes(), 10 * UNIT);
        drop(c);
        assert_eq!(b.available(), 10 * UNIT);
    }

    #[test]
    fn an_answer_is_written_within_its_cap_and_the_budget() {
        let budget = MemoryBudget::new(600 * 1024);
        let big = vec![1.5f64; 100_000]; // 400 000 bytes as JSON
        let (bytes, hold) = to_json_within(&big, 1 << 20, &budget).unwrap();
        assert_eq!(bytes, serde_json::to_vec(&big).unwrap());
        assert!(hold.bytes() >= bytes.len() && hold.bytes() < bytes.len() + STEP + UNIT);
        let roomy = MemoryBudget::new(1 << 20);
        assert!(matches!(to_json_within(&big, 200_000, &roomy), Err(AnswerRefused::TooLarge(200_000))));
        assert_eq!(roomy.available(), 1 << 20, "a refused answer gives back what it had reserved");
        // The budget holds the first answer: a second one does not fit,
        // and what it had reserved is given back.
        assert!(matches!(to_json_within(&big, 1 << 20, &budget), Err(AnswerRefused::Budget(_))));
        assert_eq!(budget.available(), 600 * 1024 - hold.bytes());
        drop(hold);
        assert!(to_json_within(&big, 1 << 20, &budget).is_ok(), "given back, it fits again");
        assert_eq!(budget.available(), 600 * 1024);
    }

    #[test]
    fn a_known_size_is_reserved_within_the_cap_and_the_budget() {
        let budget = MemoryBudget::new(100 * UNIT);
        let hold = reserve_within(60 * UNIT, 80 * UNIT, &budget).unwrap();
        assert_eq!((hold.bytes(), budget.available()), (60 * UNIT, 40 * UNIT));
        assert_eq!(reserve_within(80 * UNIT + 1, 80 * UNIT, &budget).unwrap_err(), AnswerRefused::TooLarge(80 * UNIT));
        assert!(matches!(reserve_within(50 * UNIT, 80 * UNIT, &budget), Err(AnswerRefused::Budget(_))));
        assert_eq!(budget.available(), 40 * UNIT, "a refusal reserves nothing");
        drop(hold);
        assert_eq!(budget.available(), 100 * UNIT);
    }

    #[test]
    fn a_cap_is_charged_in_order_and_a_part_that_does_not_fit_takes_nothing() {
        let mut cap = AnswerCap::new(1000);
        assert_eq!(cap.charge(600), Ok(()));
        assert_eq!(cap.charge(600), Err(AnswerRefused::TooLarge(1000)), "600 of the 400 left");
        assert_eq!(cap.charge(400), Ok(()), "the refused part took nothing: a smaller one still fits");
        assert_eq!(cap.charge(1), Err(AnswerRefused::TooLarge(1000)));
        assert_eq!(cap.charge(0), Ok(()));
    }
}
