//! The zooms a page starts: one at a time (a second is refused with a
//! message), each a sweep of the library on its own thread, watched
//! through [`Progress`] and streamed to the page as server-sent events; a
//! run stops when the page asks, or when the page that watches it goes
//! away.

use super::maps::{Browsed, Work};
use crate::core::progress::Progress;
use serde_json::json;
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How a run ended: the id of the map it made, or why not.
#[derive(Debug, Clone)]
pub(crate) enum Outcome {
    Done { map: usize, seconds: f64 },
    Failed(String),
    Cancelled,
}

/// A zoom's state, shared by its thread, its streams and the page's cancel.
pub(crate) struct Run {
    pub id: u64,
    cancel: AtomicBool,
    stage: Mutex<String>,
    done: AtomicU64,
    total: AtomicU64,
    outcome: Mutex<Option<Outcome>>,
    started: Instant,
    /// The bytes it takes at its peak, and its answers once held.
    bytes: (u64, u64),
}

impl Progress for Run {
    fn begin(&self, stage: &str, total: u64) {
        *self.stage.lock().expect("not poisoned") = stage.to_string();
        self.done.store(0, Ordering::Relaxed);
        self.total.store(total, Ordering::Relaxed);
    }

    fn advance(&self, done: u64) {
        self.done.fetch_add(done, Ordering::Relaxed);
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

impl Run {
    pub(crate) fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    pub(crate) fn outcome(&self) -> Option<Outcome> {
        self.outcome.lock().expect("not poisoned").clone()
    }

    /// Why no other run may start while this one goes; none once it ended.
    fn refusal(&self) -> Option<String> {
        self.outcome().is_none().then(|| {
            format!(
                "zoom {} is still running ({:.0} s so far); cancel it or wait for it",
                self.id,
                self.started.elapsed().as_secs_f64()
            )
        })
    }

    /// The run's progress as one event's data.
    fn progress(&self) -> String {
        json!({
            "run": self.id,
            "stage": *self.stage.lock().expect("not poisoned"),
            "done": self.done.load(Ordering::Relaxed),
            "total": self.total.load(Ordering::Relaxed),
            "seconds": self.started.elapsed().as_secs_f64(),
        })
        .to_string()
    }
}

/// The runs of a server: the latest (while it runs, no other starts).
#[derive(Default)]
pub(crate) struct Runs {
    latest: Mutex<Option<Arc<Run>>>,
    count: AtomicU64,
}

impl Runs {
    /// Starts `config` on its own thread unless a run is going; `finish`
    /// takes the computed map and gives its id. The run, or the message
    /// that refuses it.
    pub(crate) fn start(
        &self,
        work: Work,
        bytes: (u64, u64),
        finish: impl FnOnce(Box<dyn Browsed>) -> usize + Send + 'static,
    ) -> Result<Arc<Run>, String> {
        let mut latest = self.latest.lock().expect("not poisoned");
        if let Some(why) = latest.as_ref().and_then(|r| r.refusal()) {
            return Err(why);
        }
        let run = Arc::new(Run {
            id: self.count.fetch_add(1, Ordering::Relaxed) + 1,
            cancel: AtomicBool::new(false),
            stage: Mutex::new("starting".into()),
            done: AtomicU64::new(0),
            total: AtomicU64::new(0),
            outcome: Mutex::new(None),
            started: Instant::now(),
            bytes,
        });
        let worker = run.clone();
        std::thread::Builder::new()
            .name(format!("zoom {}", run.id))
            .spawn(move || {
                // A panic ends the run with a message, never holds the slot.
                let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    match work(worker.as_ref()) {
                        Ok(map) => Outcome::Done {
                            map: finish(map),
                            seconds: worker.started.elapsed().as_secs_f64(),
                        },
                        Err(e) if e.cancelled() => Outcome::Cancelled,
                        Err(e) => Outcome::Failed(crate::explore::plain(&e.to_string())),
                    }
                }));
                let outcome = ran.unwrap_or_else(|_| {
                    Outcome::Failed(
                        "the zoom failed inside slidemap (a bug: please report it)".into(),
                    )
                });
                *worker.outcome.lock().expect("not poisoned") = Some(outcome);
            })
            .map_err(|e| format!("no thread to run the zoom on: {e}"))?;
        *latest = Some(run.clone());
        Ok(run)
    }

    /// Run `id`, if it is the latest.
    pub(crate) fn get(&self, id: u64) -> Option<Arc<Run>> {
        self.latest
            .lock()
            .expect("not poisoned")
            .clone()
            .filter(|r| r.id == id)
    }

    /// The bytes the run under way takes at its peak (0 when none is).
    pub(crate) fn bytes(&self) -> u64 {
        self.going().map_or(0, |r| r.bytes.0)
    }

    /// The bytes the answers of the map under way will take.
    pub(crate) fn answer_bytes(&self) -> u64 {
        self.going().map_or(0, |r| r.bytes.1)
    }

    fn going(&self) -> Option<Arc<Run>> {
        let latest = self.latest.lock().expect("not poisoned");
        latest.as_ref().filter(|r| r.outcome().is_none()).cloned()
    }

    /// Why no zoom can start now: the one still going.
    pub(crate) fn refusal(&self) -> Option<String> {
        self.going().and_then(|r| r.refusal())
    }

    /// Whether a run is going.
    pub(crate) fn busy(&self) -> Option<u64> {
        self.going().map(|r| r.id)
    }
}

/// How often a stream tells the page how far its run is; a page that
/// has gone is noticed at the next write, and its run cancelled.
const BEAT: Duration = Duration::from_millis(200);

/// Streams `run` to `out` as server-sent events (`progress` every beat,
/// then `done`, `failed` or `cancelled`), in HTTP/1.1 chunks. When the
/// page stops listening before the end, the run is cancelled.
pub(crate) fn stream(run: &Run, out: &mut dyn Write) {
    let ended = (|| -> std::io::Result<()> {
        out.write_all(
            b"HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\nTransfer-Encoding: chunked\r\n\r\n",
        )?;
        loop {
            let outcome = run.outcome();
            send(out, "progress", &run.progress())?;
            let (event, data) = match outcome {
                None => {
                    std::thread::sleep(BEAT);
                    continue;
                }
                Some(Outcome::Done { map, seconds }) => {
                    ("done", json!({"map": map, "seconds": seconds}))
                }
                Some(Outcome::Failed(why)) => ("failed", json!({ "message": why })),
                Some(Outcome::Cancelled) => {
                    ("cancelled", json!({"message": "the zoom was cancelled"}))
                }
            };
            send(out, event, &data.to_string())?;
            return out.write_all(b"0\r\n\r\n").and_then(|_| out.flush());
        }
    })();
    if ended.is_err() {
        // The page went away: nobody wants the map any more.
        run.cancel();
    }
}

/// Writes one server-sent event as one chunk, at once.
fn send(out: &mut dyn Write, event: &str, data: &str) -> std::io::Result<()> {
    let text = format!("event: {event}\ndata: {data}\n\n");
    write!(out, "{:x}\r\n{text}\r\n", text.len())?;
    out.flush()
}
