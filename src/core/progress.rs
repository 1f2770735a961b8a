//! How far a long study is, for whoever watches it: the studies and the
//! backends report through [`Progress`], and each front end shows it its
//! own way (the command line as a progress bar on a terminal, a notebook
//! through tqdm, a test not at all). A watcher can also ask a study to stop.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

/// A watcher of a study. Every method has a default that does nothing, and
/// calls come from worker threads.
pub trait Progress: Sync {
    /// A stage of `total` units of work (instance-steps, reference runs,
    /// tiles) named `stage` begins.
    fn begin(&self, stage: &str, total: u64) {
        let _ = (stage, total);
    }
    /// `done` more units of the current stage are done.
    fn advance(&self, done: u64) {
        let _ = done;
    }
    /// The current stage is over.
    fn end(&self) {}
    /// A line about what the study does: the plan of a sweep, the backend
    /// chosen, a figure skipped.
    fn note(&self, line: &str) {
        let _ = line;
    }
    /// Whether the study should stop as soon as it can (the backends ask
    /// between chunks of work; the study then fails with an error whose
    /// [`crate::Error::cancelled`] is true, and leaves no half-written
    /// output).
    fn cancelled(&self) -> bool {
        false
    }
}

/// Nobody watches.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {}

/// A closure that hears the units done is a watcher too (the backends'
/// tests pass `&|_| {}`).
impl<F: Fn(u64) + Sync> Progress for F {
    fn advance(&self, done: u64) {
        self(done)
    }
}

/// A watcher made of a closure, called with the stage's name, the units
/// done so far and the stage's total whenever the count moves.
pub struct Callback<F: Fn(&str, u64, u64) + Sync> {
    call: F,
    stage: Mutex<(String, u64)>,
    done: AtomicU64,
}

impl<F: Fn(&str, u64, u64) + Sync> Callback<F> {
    pub fn new(call: F) -> Self {
        Self {
            call,
            stage: Mutex::new((String::new(), 0)),
            done: AtomicU64::new(0),
        }
    }
}

impl<F: Fn(&str, u64, u64) + Sync> Progress for Callback<F> {
    fn begin(&self, stage: &str, total: u64) {
        *self.stage.lock().expect("not poisoned") = (stage.to_string(), total);
        self.done.store(0, Ordering::Relaxed);
        (self.call)(stage, 0, total);
    }

    fn advance(&self, done: u64) {
        let now = self.done.fetch_add(done, Ordering::Relaxed) + done;
        let stage = self.stage.lock().expect("not poisoned");
        (self.call)(&stage.0, now, stage.1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_callback_hears_each_stage_from_zero() {
        let heard = Mutex::new(Vec::new());
        let watch =
            Callback::new(|s: &str, d, t| heard.lock().unwrap().push((s.to_string(), d, t)));
        watch.begin("sweep", 10);
        watch.advance(4);
        watch.advance(6);
        watch.begin("figures", 2);
        watch.advance(1);
        let heard = heard.into_inner().unwrap();
        let expected = [
            ("sweep", 0, 10),
            ("sweep", 4, 10),
            ("sweep", 10, 10),
            ("figures", 0, 2),
            ("figures", 1, 2),
        ];
        assert_eq!(heard.len(), expected.len());
        for (h, e) in heard.iter().zip(expected) {
            assert_eq!((h.0.as_str(), h.1, h.2), e);
        }
        assert!(!Silent.cancelled());
    }
}
