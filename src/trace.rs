//! A reference run's presentation: its sampled time history (trace.csv),
//! its event list (events.csv) and the Fig. 8-style figure.

use crate::export::{num, Table};
use crate::plot::{time_history, Panel};
use crate::reference::{Record, Run, Sample};
use anyhow::Result;
use plotters::style::{RGBColor, BLUE, RED};
use std::path::Path;

/// The Fig. 8-style figure of a run: x3 against v/Rl and K1, K2 against 0
/// over the last `plot_periods` periods before `t_end`, stick shaded.
pub fn draw_trace(
    path: &Path,
    run: &Run,
    record: &Record,
    t_end: f64,
    plot_periods: u32,
) -> Result<()> {
    let params = run.params;
    let o = record.observables;
    let t0 = (t_end - plot_periods.max(1) as f64 * params.period()).max(0.0);
    let shown: Vec<_> = record.samples.iter().filter(|s| s.t >= t0).collect();
    let line =
        |f: fn(&Sample) -> f64| -> Vec<(f64, f64)> { shown.iter().map(|s| (s.t, f(s))).collect() };
    let title = format!(
        "fs = {}, f0 = {}, f1 = {}, omega = {} ({} backlash): {}, duty {:.4}",
        params.fs, params.f0, params.f1, params.omega, run.backlash, o.regime, o.duty
    );
    time_history(
        path,
        &title,
        (t0, t_end),
        &record.stick_intervals(t_end),
        &[
            Panel {
                y_label: "x3 (load speed)",
                series: vec![("x3", BLUE, line(|s| s.x[2]))],
                level: Some(("v / Rl (Sigma)", params.sigma_speed())),
            },
            Panel {
                y_label: "K1, K2",
                series: vec![
                    ("K1 = n.F1", RGBColor(0, 110, 190), line(|s| s.k1)),
                    ("K2 = n.F2", RED, line(|s| s.k2)),
                ],
                level: Some(("0", 0.0)),
            },
        ],
    )
}

/// Writes the sampled time history (trace.csv).
pub fn write_samples(path: &Path, record: &Record) -> Result<()> {
    let mut trace = Table::create(path, &["t", "x1", "x2", "x3", "mode", "K1", "K2"])?;
    for s in &record.samples {
        trace.row([
            num(s.t),
            num(s.x[0]),
            num(s.x[1]),
            num(s.x[2]),
            s.mode.name().to_string(),
            num(s.k1),
            num(s.k2),
        ])?;
    }
    trace.save()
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
