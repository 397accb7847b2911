//! Progress and cancellation as an interface: long stages report to an [`Observer`] and stop
//! when it says so. Library code never prints a progress bar nor exits the process; the CLI's
//! observer draws bars and turns Ctrl-C into a cancellation, a studio's streams events.

use std::sync::atomic::{AtomicBool, Ordering};

/// Receives a long stage's progress and notes, and tells it when to stop.
pub trait Observer: Sync {
    /// `what` has finished `done` of `total` units (tiles, frames, views).
    fn progress(&self, what: &str, done: usize, total: usize);
    /// A line for the user: a measurement, a warning (`note: …`).
    fn note(&self, line: &str);
    /// A stage's status line (`stage probe: ran in 1.20 s`): the CLI prints it on stdout.
    fn status(&self, line: &str) {
        self.note(line);
    }
    /// Set when the work is to stop: renders stop at the next tile, sequences before the next
    /// frame, `run` before the next stage.
    fn cancel_flag(&self) -> &AtomicBool;
    /// True once the work is to stop.
    fn cancelled(&self) -> bool {
        self.cancel_flag().load(Ordering::SeqCst)
    }
}

/// An observer that shows nothing and stops when its flag is set (tests, embedding programs).
#[derive(Debug, Default)]
pub struct Quiet {
    /// The cancellation flag.
    pub cancel: AtomicBool,
}

impl Observer for Quiet {
    fn progress(&self, _what: &str, _done: usize, _total: usize) {}
    fn note(&self, _line: &str) {}
    fn cancel_flag(&self) -> &AtomicBool {
        &self.cancel
    }
}

/// Returns [`crate::Error::Cancelled`] with `what` when the observer says stop.
pub fn check_cancel(observer: &dyn Observer, what: impl FnOnce() -> String) -> crate::Result<()> {
    if observer.cancelled() {
        return Err(crate::Error::Cancelled(what()));
    }
    Ok(())
}
