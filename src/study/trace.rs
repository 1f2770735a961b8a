//! The trace study: one run of the reference integrator (with its
//! variational equations for the Lyapunov spectrum, if asked), written as
//! a sampled time history (trace.csv, streamed as the run goes), an event
//! list (events.csv), the Fig. 8-style figure and run.json.

use crate::core::observe::Observables;
use crate::core::progress::Progress;
use crate::core::size;
use crate::error::{Error, Result};
use crate::io::export::{num, Table, WriteError, VERSION};
use crate::io::output::{Command, OutDir, RunInfo};
use crate::io::plot::{time_history, Panel};
use crate::reference::{Record, Run, Sample, SolverConfig};
use crate::study::setup::{Model, Times};
use plotters::style::{RGBColor, BLUE, RED};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a trace is asked to do. [`TraceConfig::default`] is the paper's
/// point into `out/trace`.
#[derive(Debug, Clone, Serialize)]
pub struct TraceConfig {
    #[serde(flatten)]
    pub model: Model,
    #[serde(flatten)]
    pub times: Times,
    /// End time (default: transient + window).
    pub t_end: Option<f64>,
    /// The reference integrator's tolerances.
    pub rtol: f64,
    pub atol: f64,
    /// The initial state at t = 0.
    pub x0: [f64; 3],
    /// Sampling interval of trace.csv.
    pub dt_out: f64,
    /// Periods shown at the end of trace.png.
    pub plot_periods: u32,
    /// Also integrate the variational equations: the Lyapunov spectrum.
    pub lyapunov: bool,
    pub out: PathBuf,
}

impl Default for TraceConfig {
    fn default() -> Self {
        Self {
            model: Model::default(),
            times: Times::default(),
            t_end: None,
            rtol: 1e-10,
            atol: 1e-12,
            x0: [0.0; 3],
            dt_out: 0.01,
            plot_periods: 5,
            lyapunov: false,
            out: PathBuf::from("out/trace"),
        }
    }
}

/// What a trace found, and what it cost.
#[derive(Debug, Serialize)]
pub struct TraceReport {
    #[serde(flatten)]
    pub observables: Observables,
    /// Whether the Lyapunov spectrum was computed (`lyapunov`).
    pub spectrum: &'static str,
    pub events: usize,
    pub accepted_steps: u64,
    pub rejected_steps: u64,
    pub seconds: f64,
    pub out: String,
}

/// The run's configuration as run.json keeps it.
#[derive(Debug, Serialize)]
struct TraceRecord {
    params: crate::core::model::Params,
    backlash: crate::core::model::Backlash,
    x0: [f64; 3],
    horizon: crate::core::observe::Horizon,
    t_end: f64,
    solver: SolverConfig,
    dt_out: f64,
    lyapunov: bool,
}

/// Runs a trace: checks every setting and the output folder, integrates
/// with the samples streamed into trace.csv, then writes the events, the
/// figure and run.json.
pub fn run(config: &TraceConfig, progress: &dyn Progress) -> Result<TraceReport> {
    let params = config.model.params()?;
    let horizon = config.times.horizon(&params)?;
    let period = params.period();
    let t_end = match config.t_end {
        Some(t) => {
            if !(t.is_finite() && t > config.times.transient) {
                return Err(Error::setting(
                    "t_end",
                    t,
                    format!(
                        "must be greater than `transient` {}",
                        config.times.transient
                    ),
                ));
            }
            size::periods(t, period, "`t_end`")?;
            t
        }
        None => horizon.total_periods() as f64 * period,
    };
    if let Some(v) = config.x0.iter().find(|v| !v.is_finite()) {
        return Err(Error::setting("x0", v, "must be finite"));
    }
    if !(config.dt_out.is_finite() && config.dt_out > 0.0) {
        return Err(Error::setting(
            "dt_out",
            config.dt_out,
            "must be a finite number > 0",
        ));
    }
    size::samples(t_end, config.dt_out)?;
    let solver = SolverConfig::for_params(&params, config.rtol, config.atol)?;
    let out = OutDir::create(&config.out, Command::Trace)?;
    let work = out.path().to_path_buf();

    let started = Instant::now();
    let run = Run {
        solver,
        t_end,
        dt_out: Some(config.dt_out),
        ..Run::new(params, config.model.backlash, config.x0, horizon)
    };
    let mut stream = SampleStream::create(
        &work.join("trace.csv"),
        shown_from(&run, t_end, config.plot_periods),
    )?;
    progress.begin("trace", 0);
    let integrated = run.integrate_streaming(config.lyapunov, &mut |s| stream.push(s));
    progress.end();
    let mut record = integrated?;
    record.samples = stream.save()?;
    let seconds = started.elapsed().as_secs_f64();
    write_events(&work.join("events.csv"), &record)?;
    draw_trace(
        &work.join("trace.png"),
        &run,
        &record,
        t_end,
        config.plot_periods,
    )?;
    let report = TraceReport {
        observables: record.observables,
        spectrum: if config.lyapunov {
            "computed"
        } else {
            "not computed"
        },
        events: record.events.len(),
        accepted_steps: record.accepted_steps,
        rejected_steps: record.rejected_steps,
        seconds,
        out: config.out.display().to_string(),
    };
    RunInfo {
        version: VERSION,
        config: TraceRecord {
            params,
            backlash: config.model.backlash,
            x0: config.x0,
            horizon,
            t_end,
            solver,
            dt_out: config.dt_out,
            lyapunov: config.lyapunov,
        },
        backend: "reference (f64 Dormand-Prince 5(4), event-located)".into(),
        adapter: None,
        seconds,
    }
    .save(out, &report)?;
    Ok(report)
}

/// The Fig. 8-style figure of a run: x3 against v/Rl and K1, K2 against 0
/// over the last `plot_periods` periods before `t_end`, stick shaded;
/// whether it was drawn within its budget.
pub(crate) fn draw_trace(
    path: &Path,
    run: &Run,
    record: &Record,
    t_end: f64,
    plot_periods: u32,
) -> Result<bool, WriteError> {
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
pub(crate) struct SampleStream {
    table: Table,
    shown_from: f64,
    pub shown: Vec<Sample>,
    error: Option<WriteError>,
}

impl SampleStream {
    pub(crate) fn create(path: &Path, shown_from: f64) -> Result<Self, WriteError> {
        Ok(Self {
            table: Table::create(path, &["t", "x1", "x2", "x3", "mode", "K1", "K2"])?,
            shown_from,
            shown: Vec::new(),
            error: None,
        })
    }

    /// Takes one sample (a write error is kept and reported by `save`).
    pub(crate) fn push(&mut self, s: &Sample) {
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
    pub(crate) fn save(self) -> Result<Vec<Sample>, WriteError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        self.table.save()?;
        Ok(self.shown)
    }
}

/// The first time the figure of a run ending at `t_end` shows.
pub(crate) fn shown_from(run: &Run, t_end: f64, plot_periods: u32) -> f64 {
    (t_end - plot_periods.max(1) as f64 * run.params.period()).max(0.0)
}

/// Writes the event list (events.csv).
pub(crate) fn write_events(path: &Path, record: &Record) -> Result<(), WriteError> {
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
