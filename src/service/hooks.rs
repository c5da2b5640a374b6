//! Test-only fault injection, off unless the hidden `--test-hooks` setting
//! (`VIAPOINT_TEST_HOOKS=true`) is on.
//!
//! With hooks on, a request carrying `x-viapoint-test-panic` panics inside
//! its worker, exactly where a bug in the planner would: on `/v1/plan` and
//! `/v1/mobility` any value panics the job; on `/v1/plan/batch` the value is
//! the index of the item that panics. The integration tests use it to show
//! that a panic fails only its own request (500) and the service goes on.
//!
//! A batch carrying `x-viapoint-test-delay: I:MS` holds item `I` on its
//! worker for `MS` milliseconds before it is planned, as a slow scene
//! would: the tests use it to show that the answer streams the items before
//! it while it computes.
//!
//! With hooks off (the default) both headers are ignored.

use axum::http::HeaderMap;
use std::time::Duration;

/// The fault-injection header.
pub const PANIC_HEADER: &str = "x-viapoint-test-panic";

/// The header that delays one batch item: `I:MS`.
pub const DELAY_HEADER: &str = "x-viapoint-test-delay";

/// Which batch item to hold on its worker, and for how long.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DelayAt(Option<(usize, Duration)>);

impl DelayAt {
    /// Reads the header when hooks are `enabled`; a value that is not
    /// `I:MS` delays nothing.
    pub fn from_headers(enabled: bool, headers: &HeaderMap) -> Self {
        if !enabled {
            return DelayAt(None);
        }
        let parsed = headers.get(DELAY_HEADER).and_then(|v| v.to_str().ok()).and_then(|v| {
            let (item, ms) = v.trim().split_once(':')?;
            Some((item.trim().parse().ok()?, Duration::from_millis(ms.trim().parse().ok()?)))
        });
        DelayAt(parsed)
    }

    /// Sleeps on the worker when item `i` is the delayed one; called first
    /// thing inside the item's job.
    pub fn trigger(self, i: usize) {
        if let Some((item, by)) = self.0 {
            if item == i {
                std::thread::sleep(by);
            }
        }
    }
}

/// Which job of a request should panic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanicAt {
    /// No fault.
    Nowhere,
    /// The request's single job (plan, mobility) or every batch item.
    Job,
    /// One batch item.
    Item(usize),
}

impl PanicAt {
    /// Reads the header when hooks are `enabled`.
    pub fn from_headers(enabled: bool, headers: &HeaderMap) -> Self {
        if !enabled {
            return PanicAt::Nowhere;
        }
        match headers.get(PANIC_HEADER).and_then(|v| v.to_str().ok()) {
            None => PanicAt::Nowhere,
            Some(v) => v.trim().parse().map_or(PanicAt::Job, PanicAt::Item),
        }
    }

    /// Whether the single job of a request panics.
    pub fn job(self) -> bool {
        self != PanicAt::Nowhere
    }

    /// Whether batch item `i` panics.
    pub fn item(self, i: usize) -> bool {
        match self {
            PanicAt::Nowhere => false,
            PanicAt::Job => true,
            PanicAt::Item(k) => k == i,
        }
    }

    /// Panics when asked to; called first thing inside a worker job.
    pub fn trigger(armed: bool) {
        if armed {
            panic!("fault injected by the {PANIC_HEADER} test hook");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    #[test]
    fn a_delay_is_read_only_with_hooks_on_and_in_its_form() {
        let mut h = HeaderMap::new();
        h.insert(DELAY_HEADER, HeaderValue::from_static("1:250"));
        assert_eq!(DelayAt::from_headers(true, &h), DelayAt(Some((1, Duration::from_millis(250)))));
        assert_eq!(DelayAt::from_headers(false, &h), DelayAt::default());
        h.insert(DELAY_HEADER, HeaderValue::from_static("250"));
        assert_eq!(DelayAt::from_headers(true, &h), DelayAt::default());
    }
}
