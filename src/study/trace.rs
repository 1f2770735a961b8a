//! The trace study: one run of the reference integrator (with its
//! variational equations for the Lyapunov spectrum, if asked), written as
//! a sampled time history (trace.csv, streamed as the run goes), an event
//! list (events.csv), the Fig. 8-style figure, the phase portrait with the
//! stroboscopic section, and run.json.

use crate::core::model::Mode;
use crate::core::observe::Observables;
use crate::core::progress::Progress;
use crate::core::size;
use crate::ensemble::BackendError;
use crate::error::{Error, Result};
use crate::io::export::{num, Table, WriteError, VERSION};
use crate::io::output::{Command, OutDir, RunInfo};
use crate::io::plot::{
    axes, err, padded_range, save, titles, Chart, DrawError, Drawn, Figure, Panel, Raster,
    TimeHistory, FONT,
};
use crate::io::style::{label, palette, significant, tick, FigureStyle};
use crate::io::tiles::MapConfig;
use crate::reference::ReferenceError;
use crate::reference::{Record, Run, Sample, SolverConfig};
use crate::study::map::fixed_parameters;
use crate::study::setup::{state_words, Model, Times};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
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
    /// The figure's format and width.
    pub figures: FigureStyle,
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
            figures: FigureStyle::default(),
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

impl TraceConfig {
    /// The trace of instance `k` of map `map`: its parameters, its initial
    /// state, the map's backlash law and horizon, and its spectrum if the
    /// map has one.
    pub fn of_cell(map: &MapConfig, k: usize) -> Self {
        let (_, _, params) = map.grid.instance(k);
        Self {
            model: Model::of_params(&params, &[], map.backlash),
            times: Times::of_horizon(map.horizon, &params),
            x0: map.grid.x0_of(k, map.x0),
            lyapunov: map.lyapunov,
            ..Self::default()
        }
    }

    /// The command line of this trace's numbers (`slidemap trace --set …`),
    /// the defaults left out.
    pub fn command(&self) -> String {
        let mut w: Vec<String> = vec!["slidemap".into(), "trace".into()];
        w.extend(self.model.words());
        w.extend(self.times.words());
        let d = Self::default();
        if self.x0 != d.x0 {
            w.extend(["--x0".into(), state_words(self.x0)]);
        }
        if let Some(t) = self.t_end {
            w.extend(["--t-end".into(), t.to_string()]);
        }
        if self.lyapunov {
            w.push("--lyapunov".into());
        }
        w.join(" ")
    }

    /// The run this configuration asks for, every setting checked, and
    /// its end time.
    fn checked(&self) -> Result<(Run, f64)> {
        if self.plot_periods < 1 {
            return Err(Error::setting(
                "plot_periods",
                self.plot_periods,
                "must be at least 1 (the figures show the last periods of the run)",
            ));
        }
        let params = self.model.params()?;
        let horizon = self.times.horizon(&params)?;
        let period = params.period();
        let t_end = match self.t_end {
            Some(t) => {
                if !(t.is_finite() && t > self.times.transient) {
                    return Err(Error::setting(
                        "t_end",
                        t,
                        format!("must be greater than `transient` {}", self.times.transient),
                    ));
                }
                size::periods(t, period, "`t_end`")?;
                t
            }
            None => horizon.total_periods() as f64 * period,
        };
        if let Some(v) = self.x0.iter().find(|v| !v.is_finite()) {
            return Err(Error::setting("x0", v, "must be finite"));
        }
        if !(self.dt_out.is_finite() && self.dt_out > 0.0) {
            return Err(Error::setting(
                "dt_out",
                self.dt_out,
                "must be a finite number > 0",
            ));
        }
        size::samples(t_end, self.dt_out)?;
        let solver = SolverConfig::for_params(&params, self.rtol, self.atol)?;
        let run = Run {
            solver,
            t_end,
            dt_out: Some(self.dt_out),
            ..Run::new(params, self.model.backlash, self.x0, horizon)
        };
        Ok((run, t_end))
    }

    /// Integrates `run` (with the spectrum if asked), each sample handed
    /// to `sample` as it comes.
    /// Integrates `run` (with the spectrum if asked), each sample handed
    /// to `sample` as it comes, until `sample` says stop (its own error is
    /// the caller's to report) or the watcher asks (cancelled).
    fn integrate(
        &self,
        run: &Run,
        progress: &dyn Progress,
        sample: &mut dyn FnMut(&Sample) -> bool,
    ) -> Result<Record> {
        progress.begin("trace", 0);
        let halt = || progress.cancelled();
        let integrated = run.integrate_streaming(self.lyapunov, sample, &halt);
        progress.end();
        match integrated {
            Err(ReferenceError::Stopped { .. }) if progress.cancelled() => {
                Err(Error::Backend(BackendError::Cancelled))
            }
            other => Ok(other?),
        }
    }

    /// The report of a traced run of this configuration.
    fn report(&self, record: &Record, seconds: f64) -> TraceReport {
        TraceReport {
            observables: record.observables,
            spectrum: if self.lyapunov {
                "computed"
            } else {
                "not computed"
            },
            events: record.events.len(),
            accepted_steps: record.accepted_steps,
            rejected_steps: record.rejected_steps,
            seconds,
            out: self.out.display().to_string(),
        }
    }
}

/// A trace run in memory, for a front end that shows it: the run, what it
/// recorded (the samples its figures show), its end time and its report.
pub(crate) struct Traced {
    pub run: Run,
    pub record: Record,
    pub t_end: f64,
    pub report: TraceReport,
}

impl Traced {
    /// The time history and K-functions figure (trace.png's).
    pub(crate) fn time_history(&self, plot_periods: u32) -> TimeHistory {
        trace_figure(&self.run, &self.record, self.t_end, plot_periods)
    }

    /// The phase portrait and stroboscopic section figure (phase.png's).
    pub(crate) fn phase(&self) -> impl Figure {
        phase_figure(&self.run, &self.record)
    }
}

/// Runs a trace with nothing written (`out` is not used): the numbers of
/// [`run`], the samples before the figure's window left out.
pub(crate) fn compute(config: &TraceConfig, progress: &dyn Progress) -> Result<Traced> {
    let (run, t_end) = config.checked()?;
    let from = shown_from(&run, t_end, config.plot_periods);
    let started = Instant::now();
    let mut shown = Vec::new();
    let mut record = config.integrate(&run, progress, &mut |s| {
        if s.t >= from {
            shown.push(*s)
        }
        true
    })?;
    record.samples = shown;
    let report = config.report(&record, started.elapsed().as_secs_f64());
    Ok(Traced {
        run,
        record,
        t_end,
        report,
    })
}

/// Runs a trace: checks every setting and the output folder, integrates
/// with the samples streamed into trace.csv, then writes the events, the
/// figure and run.json.
pub fn run(config: &TraceConfig, progress: &dyn Progress) -> Result<TraceReport> {
    let (run, t_end) = config.checked()?;
    let out = OutDir::create(&config.out, Command::Trace)?;
    let work = out.path().to_path_buf();

    let started = Instant::now();
    let mut stream = SampleStream::create(
        &work.join("trace.csv"),
        shown_from(&run, t_end, config.plot_periods),
    )?;
    let integrated = config.integrate(&run, progress, &mut |s| stream.push(s));
    let kept = format!(
        "the trace stopped there, and nothing of it was kept ({} is as it was)",
        config.out.display()
    );
    if let Some(e) = stream.error.take() {
        return Err(e.kept(&kept).into());
    }
    let mut record = integrated?;
    record.samples = stream.save().map_err(|e| e.kept(&kept))?;
    let seconds = started.elapsed().as_secs_f64();
    write_events(&work.join("events.csv"), &record)?;
    draw_trace(
        &work.join("trace"),
        &run,
        &record,
        t_end,
        config.plot_periods,
        &config.figures,
    )?;
    draw_phase(&work.join("phase"), &run, &record, &config.figures)?;
    let report = config.report(&record, seconds);
    RunInfo {
        version: VERSION,
        config: TraceRecord {
            params: run.params,
            backlash: config.model.backlash,
            x0: config.x0,
            horizon: run.horizon,
            t_end,
            solver: run.solver,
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

/// The Fig. 8-style figure of a run as `stem`: x₃ against v/Rₗ and K₁,
/// K₂ against 0 over the last `plot_periods` periods before `t_end`, stick
/// shaded; the file's name if it was drawn within its budget.
pub(crate) fn draw_trace(
    stem: &Path,
    run: &Run,
    record: &Record,
    t_end: f64,
    plot_periods: u32,
    style: &FigureStyle,
) -> Result<Option<String>, WriteError> {
    save(stem, style, trace_figure(run, record, t_end, plot_periods))
}

/// The Fig. 8-style figure of a run (see [`draw_trace`]).
fn trace_figure(run: &Run, record: &Record, t_end: f64, plot_periods: u32) -> TimeHistory {
    let params = run.params;
    let o = record.observables;
    let t0 = shown_from(run, t_end, plot_periods);
    let shown: Vec<_> = record.samples.iter().filter(|s| s.t >= t0).collect();
    let line =
        |f: fn(&Sample) -> f64| -> Vec<(f64, f64)> { shown.iter().map(|s| (s.t, f(s))).collect() };
    TimeHistory {
        title: format!(
            "{}, duty {}: the last {} periods",
            o.regime.name().replace('_', "-"),
            tick((o.duty * 1e4).round() / 1e4),
            shown_periods(run, t_end, plot_periods)
        ),
        subtitle: fixed_parameters(&params, &[], run.backlash),
        t_range: (t0, t_end),
        t_label: label("t"),
        shaded: record.stick_intervals(t_end),
        shaded_name: "stick".into(),
        panels: vec![
            Panel {
                y_label: label("x3"),
                series: vec![("x₃".into(), palette::BLUE, line(|s| s.x[2]))],
                level: Some(("v/Rₗ (Σ)".into(), params.sigma_speed())),
                dots: false,
            },
            Panel {
                y_label: "K₁, K₂".into(),
                series: vec![
                    ("K₁ = n·F₁".into(), palette::SKY_BLUE, line(|s| s.k1)),
                    ("K₂ = n·F₂".into(), palette::VERMILION, line(|s| s.k2)),
                ],
                level: Some(("0".into(), 0.0)),
                dots: false,
            },
        ],
    }
}

/// The phase figure of a run as `stem`: (a) the phase portrait in
/// (x₂, x₃) over the samples the time history shows, Σ (x₃ = v/Rₗ) marked
/// and the stick segments in their own colour; (b) the stroboscopic
/// Poincaré section (x₁(nT), x₂(nT)) of the window, under a title that
/// names the dynamics class and λ₁. The file's name if it was drawn.
pub(crate) fn draw_phase(
    stem: &Path,
    run: &Run,
    record: &Record,
    style: &FigureStyle,
) -> Result<Option<String>, WriteError> {
    save(stem, style, phase_figure(run, record))
}

/// The phase figure of a run (see [`draw_phase`]).
fn phase_figure(run: &Run, record: &Record) -> PhaseFigure {
    let o = record.observables;
    let class = match (o.dynamics(), o.period) {
        (Some(d), _) => format!(
            "{}, λ₁ = {} (1/s)",
            d.name().replace('_', "-"),
            significant(o.exponent(0), 3)
        ),
        (None, 0) => "no period found (λ₁ with --lyapunov)".into(),
        (None, k) => format!("period {k} (λ₁ with --lyapunov)"),
    };
    PhaseFigure {
        title: format!("phase portrait and stroboscopic section: {class}"),
        sigma: run.params.sigma_speed(),
        orbit: record
            .samples
            .iter()
            .map(|s| (s.x, s.mode == Mode::Stick))
            .collect(),
        section: record.strobe.iter().map(|x| (x[0], x[1])).collect(),
    }
}

/// The phase portrait and the stroboscopic section of a run.
struct PhaseFigure {
    title: String,
    /// x₃ on Σ.
    sigma: f64,
    /// The states shown, and whether each is in stick.
    orbit: Vec<([f64; 3], bool)>,
    section: Vec<(f64, f64)>,
}

impl Figure for PhaseFigure {
    fn size(&self, style: &FigureStyle) -> (u32, u32) {
        (style.width_px, (style.width_px as f64 * 0.55) as u32)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        style: &FigureStyle,
        _raster: &mut Raster,
    ) -> Drawn {
        let root = titles(root, style, &self.title, "")?;
        let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
        let x2 = padded_range(self.orbit.iter().map(|p| p.0[1]));
        let x3 = padded_range(self.orbit.iter().map(|p| p.0[2]).chain([self.sigma]));
        let mut phase = panel(&left, style, "(a) phase portrait", x2, x3)?;
        axes(
            &mut phase,
            style,
            (Some(&label("x2")), &label("x3")),
            (5, 5),
        )?;
        let thin = style.pt(0.5);
        phase
            .draw_series(LineSeries::new(
                [(x2.0, self.sigma), (x2.1, self.sigma)],
                BLACK.stroke_width(thin),
            ))
            .map_err(err)?;
        // Σ's name just above its line, anchored at its foot, so that the
        // line does not strike it through.
        let above = 0.015 * (x3.1 - x3.0);
        let name = TextStyle::from((FONT, style.pt(8.0)).into_font())
            .pos(Pos::new(HPos::Left, VPos::Bottom));
        phase
            .draw_series(std::iter::once(Text::new(
                "Σ",
                (x2.0 + 0.02 * (x2.1 - x2.0), self.sigma + above),
                name,
            )))
            .map_err(err)?;
        // The orbit in runs of one kind: free flight in blue, stick in
        // vermilion, each named once in the legend.
        let line = style.pt(0.8);
        let mut named = [false; 2];
        for run in self.orbit.chunk_by(|a, b| a.1 == b.1) {
            let (colour, name) = if run[0].1 {
                (palette::VERMILION, "stick")
            } else {
                (palette::BLUE, "free flight")
            };
            let series = phase
                .draw_series(LineSeries::new(
                    run.iter().map(|p| (p.0[1], p.0[2])),
                    colour.stroke_width(line),
                ))
                .map_err(err)?;
            if !std::mem::replace(&mut named[run[0].1 as usize], true) {
                let w = style.pt(5.0) as i32;
                series.label(name).legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + w, y)], colour.stroke_width(line))
                });
            }
        }
        phase
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, style.pt(7.0)))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK.mix(0.3))
            .draw()
            .map_err(err)?;
        let x1n = padded_range(self.section.iter().map(|p| p.0));
        let x2n = padded_range(self.section.iter().map(|p| p.1));
        let mut section = panel(&right, style, "(b) stroboscopic section", x1n, x2n)?;
        axes(
            &mut section,
            style,
            (Some(&strobe_label("x1")), &strobe_label("x2")),
            (4, 5),
        )?;
        let r = style.pt(1.2);
        section
            .draw_series(
                self.section
                    .iter()
                    .map(|&p| Circle::new(p, r, palette::BLUE.mix(0.6).filled())),
            )
            .map_err(err)?;
        Ok(())
    }
}

/// The axis label of a stroboscopic point's component, `x₁(nT)`, with
/// the component's unit where it has one (`x₂(nT) (rad/s)`).
pub(crate) fn strobe_label(name: &str) -> String {
    let strobed = format!("{}(nT)", crate::io::style::symbol(name));
    match crate::io::style::unit(name) {
        Some(u) => format!("{strobed} ({u})"),
        None => strobed,
    }
}

/// A square-ish panel over `x` by `y` with a caption.
pub(crate) fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    style: &FigureStyle,
    caption: &str,
    x: (f64, f64),
    y: (f64, f64),
) -> Result<Chart<'a, DB>, DrawError> {
    ChartBuilder::on(area)
        .margin(style.pt(4.0))
        .caption(caption, (FONT, style.pt(8.0)))
        .x_label_area_size(style.pt(22.0))
        .y_label_area_size(style.pt(30.0))
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(err)
}

/// The sampled time history as it streams from the reference: every
/// sample goes to trace.csv at once, and only those the figure shows (from
/// `shown_from` on) are kept.
pub(crate) struct SampleStream {
    table: Table,
    shown_from: f64,
    pub shown: Vec<Sample>,
    pub error: Option<WriteError>,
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

    /// Takes one sample; false once a write has failed (the error is
    /// kept, and the caller stops).
    pub(crate) fn push(&mut self, s: &Sample) -> bool {
        if self.error.is_some() {
            return false;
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
        self.error.is_none()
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

/// The periods the figure of a run ending at `t_end` really shows: at
/// most `plot_periods`, and no more than the run has (its whole length
/// in periods, the last one perhaps partial, rounded up).
pub(crate) fn shown_periods(run: &Run, t_end: f64, plot_periods: u32) -> u32 {
    let run_periods =
        (t_end / run.params.period() * (1.0 - crate::study::setup::PERIOD_TOL)).ceil();
    (plot_periods.max(1) as f64).min(run_periods.max(1.0)) as u32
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
