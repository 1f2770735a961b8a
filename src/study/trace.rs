//! A reference run's presentation: its sampled time history (trace.csv,
//! streamed as the run goes), its event list (events.csv) and the Fig.
//! 8-style figure.

use crate::io::export::{num, Table};
use crate::io::plot::{time_history, Panel};
use crate::reference::{Record, Run, Sample};
use anyhow::Result;
use plotters::style::{RGBColor, BLUE, RED};
use std::path::Path;

/// The Fig. 8-style figure of a run: x3 against v/Rl and K1, K2 against 0
/// over the last `plot_periods` periods before `t_end`, stick shaded;
/// whether it was drawn within its budget.
pub fn draw_trace(
    path: &Path,
    run: &Run,
    record: &Record,
    t_end: f64,
    plot_periods: u32,
) -> Result<bool> {
    let params = run.params;
    let o = record.observables;
    let t0 = shown_from(run, t_end, plot_periods);
    let shown: Vec<_> = record.samples.iter().filter(|s| s.t >= t0).collect();
    let line =
        |f: fn(&Sample) -> f64| -> Vec<(f64, f64)> { shown.iter().map(|s| (s.t, f(s))).collect() };
    let title = format!(
        "fs = {}, f0 = {}, f1 = {}, omega = {} ({} backlash): {}, duty {:.4}",
        params.fs, params.f0, params.f1, params.omega, run.backlash, o.regime, o.duty
    );
    time_history(
        path,
        title,
        (t0, t_end),
        record.stick_intervals(t_end),
        vec![
            Panel {
                y_label: "x3 (load speed)".into(),
                series: vec![("x3".into(), BLUE, line(|s| s.x[2]))],
                level: Some(("v / Rl (Sigma)".into(), params.sigma_speed())),
            },
            Panel {
                y_label: "K1, K2".into(),
                series: vec![
                    ("K1 = n.F1".into(), RGBColor(0, 110, 190), line(|s| s.k1)),
                    ("K2 = n.F2".into(), RED, line(|s| s.k2)),
                ],
                level: Some(("0".into(), 0.0)),
            },
        ],
    )
}

/// The sampled time history as it streams from the reference: every
/// sample goes to trace.csv at once, and only those the figure shows (from
/// `shown_from` on) are kept.
pub struct SampleStream {
    table: Table,
    shown_from: f64,
    pub shown: Vec<Sample>,
    error: Option<anyhow::Error>,
}

impl SampleStream {
    pub fn create(path: &Path, shown_from: f64) -> Result<Self> {
        Ok(Self {
            table: Table::create(path, &["t", "x1", "x2", "x3", "mode", "K1", "K2"])?,
            shown_from,
            shown: Vec::new(),
            error: None,
        })
    }

    /// Takes one sample (a write error is kept and reported by `save`).
    pub fn push(&mut self, s: &Sample) {
        if self.error.is_some() {
            return;
        }
        if s.t >= self.shown_from {
            self.shown.push(*s);
        }
        let row = [
            num(s.t),
            num(s.x[0]),
            num(s.x[1]),
            num(s.x[2]),
            s.mode.name().to_string(),
            num(s.k1),
            num(s.k2),
        ];
        if let Err(e) = self.table.row(row) {
            self.error = Some(e);
        }
    }

    /// Moves trace.csv into place, and gives back the samples shown.
    pub fn save(self) -> Result<Vec<Sample>> {
        if let Some(e) = self.error {
            return Err(e);
        }
        self.table.save()?;
        Ok(self.shown)
    }
}

/// The first time the figure of a run ending at `t_end` shows.
pub fn shown_from(run: &Run, t_end: f64, plot_periods: u32) -> f64 {
    (t_end - plot_periods.max(1) as f64 * run.params.period()).max(0.0)
}

/// Writes the event list (events.csv).
pub fn write_events(path: &Path, record: &Record) -> Result<()> {
    let mut events = Table::create(
        path,
        &["t", "kind", "from", "to", "x1", "x2", "x3", "K1", "K2"],
    )?;
    for e in &record.events {
        events.row([
            num(e.t),
            e.kind.name().to_string(),
            e.from.name().to_string(),
            e.to.name().to_string(),
            num(e.x[0]),
            num(e.x[1]),
            num(e.x[2]),
            num(e.k1),
            num(e.k2),
        ])?;
    }
    events.save()
}
