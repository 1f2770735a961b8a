//! The maps a page browses, held in memory: the one it opened and each
//! zoom into it, with what the page asks of them ([`Browsed`]): the list
//! of observables, one observable's cells as a picture in the figures'
//! colours with its legend, one cell's parameters and values, a cell's
//! trace, the exports (the figure, the table as Parquet, the command
//! line) and a zoom. [`Held`] is a map of the paper's system; a model
//! file's map is `super::model`'s.

use crate::core::grid::{state_axis, Axis, Grid};
use crate::core::model::{Params, PARAM_NAMES};
use crate::core::observe::{Kind, Observables};
use crate::core::progress::Progress;
use crate::error::{Error, Result};
use crate::io::export::cell_text;
use crate::io::plot::{encode, encode_png, legend_names, HeatAxis, HeatScale};
use crate::io::style::{label, significant, symbol, FigureFormat, FigureStyle};
use crate::io::table::{map_columns, write_map_table, MapTable, TableFormat, Values};
use crate::io::tiles::MapConfig;
use crate::study::map::{
    attractor_labels, column_title, column_view, figure_views, subtitle, Attractor, AttractorTally,
    MapView,
};
use crate::study::sweep::SweepConfig;
use crate::study::trace::{compute as trace, strobe_label, TraceConfig};
use serde_json::{json, Value};
use std::path::Path;

/// What the page asks of a map it holds, of the paper's system or of a
/// model file.
pub(crate) trait Browsed: Send + Sync {
    /// Its x and y axes.
    fn axes(&self) -> (&Axis, &Axis);
    /// The bytes it holds, as allocated.
    fn bytes(&self) -> u64;
    /// The bytes the answers about it may take at once with `workers`
    /// answering.
    fn reply_bytes(&self, workers: usize) -> u64;
    /// What the page says of it: its axes, its observables, its subtitle,
    /// the command that computes it, and the boundary points within it.
    fn describe(&self, id: usize, boundary: &[(f64, f64)]) -> Value;
    /// One observable's cells as a picture ([`picture`]).
    fn picture(&self, stem: &str) -> Result<Value>;
    /// Cell (`ix`, `iy`): its parameters (the swept ones first) and its values.
    fn cell(&self, ix: usize, iy: usize) -> Result<Value>;
    /// The reference trace of a cell: its summary, figures as SVG, events
    /// and command.
    fn trace(&self, ix: usize, iy: usize, style: &FigureStyle) -> Result<Value>;
    /// An observable's figure as `sweep` draws it, in `style`.
    fn figure(&self, stem: &str, style: &FigureStyle) -> Result<Vec<u8>>;
    /// Its table as Parquet, written in the folder `scratch` and read back.
    fn parquet(&self, scratch: &Path) -> Result<Vec<u8>>;
    /// The command line that computes it.
    fn command(&self) -> String;
    /// A zoom of it over `x` by `y` (its axes' names, new ranges), with
    /// the settings of `again` changed (the page's sliders, its horizon
    /// and start), checked as the command line checks a sweep; `id` is
    /// this map's.
    fn zoom(&self, x: Axis, y: Axis, again: &Again, id: usize, workers: usize) -> Result<Zoom>;
    /// The 1-D orbit diagram along `line` ([`line_json`]), computed as
    /// `slidemap bifurcation` computes one.
    fn line(&self, line: &Line) -> Result<Value>;
}

/// A segment across a map, in its axes' values, along which the page
/// draws a 1-D orbit diagram of `count` points: the section points of
/// state `var` at each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Line {
    pub from: [f64; 2],
    pub to: [f64; 2],
    pub count: usize,
    pub var: usize,
}

/// What a zoom changes beside its axes: fixed parameters (`set`), the
/// transient and window in time units, and the initial state.
#[derive(Debug, Clone)]
pub(crate) struct Again {
    pub set: Vec<(String, f64)>,
    pub times: Option<crate::study::setup::Times>,
    pub x0: Option<Vec<f64>>,
}

/// The most points of a line the page computes.
pub(crate) const MAX_LINE: usize = 2001;

/// The most section points of one point of a line the page draws (the
/// last of its window).
pub(crate) const LINE_SAMPLES: usize = 256;

impl Line {
    /// Each point's place along it, from 0 to 1, and its axes' values:
    /// each axis's as an axis from its start to its end takes them, so
    /// that a line along one axis gives the values of `slidemap
    /// bifurcation` over the same range.
    pub(crate) fn points(&self) -> impl Iterator<Item = (f64, [f64; 2])> + '_ {
        let axis = |i: usize| Axis {
            name: String::new(),
            start: self.from[i],
            end: self.to[i],
            count: self.count,
        };
        let (x, y) = (axis(0), axis(1));
        let last = self.count.max(2) - 1;
        (0..self.count).map(move |k| (k as f64 / last as f64, [x.value(k), y.value(k)]))
    }

    /// Refused where a state it plots is not among `states`.
    pub(crate) fn check(&self, states: usize) -> Result<()> {
        if self.var >= states {
            return Err(Error::Conflict(format!(
                "'var' {} is not a state of the model (it has {states}, from 0)",
                self.var
            )));
        }
        Ok(())
    }
}

/// A line's diagram as the page draws it: its ends, its axes and the
/// state it plots, each point's place along it (`along`) and, for each
/// section point drawn, its point's place (`s`) and value (`v`).
/// `sections` holds each point's place and its section points' values of
/// the state plotted; at most [`LINE_SAMPLES`] of each, the last, are
/// kept.
pub(crate) fn line_json(
    line: &Line,
    (x, y): (Value, Value),
    state: Value,
    sections: &[(f64, Vec<f64>)],
    method: String,
) -> Value {
    let (mut s, mut v) = (Vec::new(), Vec::new());
    for (at, values) in sections {
        let kept = &values[values.len().saturating_sub(LINE_SAMPLES)..];
        s.extend(std::iter::repeat_n(*at, kept.len()));
        v.extend(kept.iter().copied());
    }
    json!({
        "from": line.from,
        "to": line.to,
        "count": line.count,
        "x": x,
        "y": y,
        "state": state,
        "along": sections.iter().map(|p| p.0).collect::<Vec<_>>(),
        "s": s,
        "v": v,
        "method": method,
    })
}

/// `settings` (a map's `--set`s) with those of `set` in place of any of
/// the same name.
pub(crate) fn settle(settings: &mut Vec<(String, f64)>, set: &[(String, f64)]) {
    for (name, value) in set {
        settings.retain(|(n, _)| n != name);
        settings.push((name.clone(), *value));
    }
}

/// A parameter the map holds fixed, as the page's slider shows it: its
/// name, symbol, label and value, and the slider's ends (0 to twice its
/// value, or −1 to 1 about a value of 0; the number beside it takes any).
pub(crate) fn fixed_json(name: &str, symbol: &str, label: &str, value: f64) -> Value {
    let (lo, hi) = match value {
        v if v > 0.0 => (0.0, 2.0 * v),
        v if v < 0.0 => (2.0 * v, 0.0),
        _ => (-1.0, 1.0),
    };
    json!({"name": name, "symbol": symbol, "label": label, "value": value, "lo": lo, "hi": hi})
}

/// A state as the page offers it for a line's diagram.
pub(crate) fn state_json(name: &str, label: &str) -> Value {
    json!({"name": name, "label": label})
}

/// A zoom, checked and sized, not yet run.
pub(crate) struct Zoom {
    pub command: String,
    /// The bytes it takes at its peak, and its answers.
    pub bytes: (u64, u64),
    pub work: Work,
}

/// What a zoom runs: the new map, computed under `progress`.
pub(crate) type Work = Box<dyn FnOnce(&dyn Progress) -> Result<Box<dyn Browsed>> + Send>;

/// An axis as the page describes it: its name, symbol and label, its
/// range, and the plotted range half a cell beyond its first and last
/// centres (as the figures have it).
pub(crate) fn axis_json(a: &Axis, symbol: &str, label: &str) -> Value {
    let (lo, hi) = plotted(a);
    json!({
        "name": a.name,
        "symbol": symbol,
        "label": label,
        "start": a.start,
        "end": a.end,
        "count": a.count,
        "lo": lo,
        "hi": hi,
    })
}

fn plotted(a: &Axis) -> (f64, f64) {
    HeatAxis::of(a, None).range().0
}

/// The boundary points within the plotted ranges of `x` and `y`.
pub(crate) fn points_within(boundary: &[(f64, f64)], (x, y): (&Axis, &Axis)) -> Vec<[f64; 2]> {
    let within = |v: f64, a: &Axis| {
        let (lo, hi) = plotted(a);
        v >= lo.min(hi) && v <= lo.max(hi)
    };
    boundary
        .iter()
        .filter(|p| within(p.0, x) && within(p.1, y))
        .map(|p| [p.0, p.1])
        .collect()
}

/// Cells `values` (row by row from the lowest y, `nx` a row) as a PNG of
/// one pixel a cell (the top row is the highest y), in the colours of
/// `scale`, with `title` and the legend, as the page takes a picture.
pub(crate) fn picture(
    stem: &str,
    title: &str,
    values: &[f64],
    scale: &HeatScale,
    nx: usize,
) -> Result<Value> {
    let ny = values.len() / nx.max(1);
    let mut rgb = Vec::with_capacity(nx * ny * 3);
    for row in (0..ny).rev() {
        for v in &values[row * nx..(row + 1) * nx] {
            let c = scale.colour(*v);
            rgb.extend([c.0, c.1, c.2]);
        }
    }
    let png = encode_png(&rgb, nx, ny)
        .map_err(|e| Error::Conflict(format!("the picture could not be encoded: {e}")))?;
    let hex = crate::io::style::hex;
    let legend = match scale {
        HeatScale::Categories(classes) => json!({
            "kind": "classes",
            "classes": classes.iter().map(|c| json!({"name": c.name, "colour": hex(c.colour)})).collect::<Vec<_>>(),
        }),
        scale => {
            let (name, lo, hi) = scale.range();
            let stops: Vec<String> = (0..=64)
                .map(|k| hex(scale.colour(lo + (hi - lo) * k as f64 / 64.0)))
                .collect();
            let zero = matches!(scale, HeatScale::Signed { .. });
            json!({"kind": "bar", "label": name, "lo": lo, "hi": hi, "stops": stops, "zero": zero})
        }
    };
    Ok(json!({
        "name": stem,
        "title": title,
        "legend": legend,
        "missing": hex(HeatScale::MISSING),
        "png": crate::io::plot::base64(&png),
    }))
}

/// A trace's figure as the page shows it: its SVG, or why it was not drawn.
pub(crate) fn figure_json(bytes: std::result::Result<Vec<u8>, String>) -> Value {
    match bytes {
        Ok(b) => json!({"svg": String::from_utf8_lossy(&b)}),
        Err(why) => json!({"skipped": why}),
    }
}

/// A value of a map's row as the page shows it: a number to the digits
/// its working precision holds (the shortest text of the f32 nearest it
/// from an f32 ensemble, every digit from an f64 one), a flag as yes or
/// no.
pub(crate) fn shown(
    cell: crate::core::observe::Cell<'_>,
    precision: crate::ensemble::Precision,
) -> String {
    use crate::core::observe::Cell;
    match (cell, precision) {
        (Cell::Real(v), crate::ensemble::Precision::F32) if v.is_finite() => {
            format!("{}", v as f32)
        }
        (Cell::Flag(f), _) => if f { "yes" } else { "no" }.into(),
        (cell, _) => crate::io::style::tick_or_text(cell),
    }
}

/// How many of a trace's events the page lists.
pub(crate) const EVENTS_SHOWN: usize = 200;

/// Cell `k` of a grid `nx` wide and `ny` high, or why it is outside.
pub(crate) fn cell_index((nx, ny): (usize, usize), ix: usize, iy: usize) -> Result<usize> {
    if ix >= nx || iy >= ny {
        return Err(Error::Conflict(format!(
            "cell ({ix}, {iy}) is outside the {nx} by {ny} map"
        )));
    }
    Ok(iy * nx + ix)
}

/// The bytes of one row of a map's table in memory.
fn row_bytes(lyapunov: bool, basin: bool) -> usize {
    map_columns(lyapunov, basin)
        .iter()
        .map(|(_, k)| Values::cell_bytes(*k))
        .sum()
}

/// The paper's states, as its tables name them.
const STATES: [&str; 3] = ["x1", "x2", "x3"];

/// A map in memory: its configuration, its table, each instance's
/// observables and a basin map's attractor labels.
pub(crate) struct Held {
    pub config: MapConfig,
    pub table: MapTable,
    obs: Vec<Observables>,
    labels: Option<Vec<Attractor>>,
    /// The observables the page can show, and their titles.
    shown: Vec<(&'static str, String)>,
    /// The map it was zoomed from.
    pub parent: Option<usize>,
}

impl Held {
    /// A map read from a folder or computed, as the page holds it.
    pub(crate) fn new(config: MapConfig, table: MapTable, parent: Option<usize>) -> Self {
        let obs = table.observables();
        let labels = config.basin.map(|b| attractor_labels(&obs, b.tol, b.max));
        let mut held = Self {
            config,
            table,
            obs,
            labels,
            shown: Vec::new(),
            parent,
        };
        let figures = held.figures();
        held.shown = figures.iter().map(|v| (v.stem, v.title.clone())).collect();
        let others: Vec<&'static str> = held.other_columns(&figures).collect();
        held.shown
            .extend(others.into_iter().map(|n| (n, column_title(n))));
        held
    }

    fn grid(&self) -> &Grid {
        &self.config.grid
    }

    /// The bytes it holds: its table's columns, its observables and its
    /// attractor labels, as allocated.
    pub(crate) fn bytes(&self) -> u64 {
        let table: usize = self.table.columns.iter().map(|(_, v)| v.bytes()).sum();
        let obs = self.obs.capacity() * std::mem::size_of::<Observables>();
        let labels = self
            .labels
            .as_ref()
            .map_or(0, |l| l.capacity() * std::mem::size_of::<Attractor>());
        (table + obs + labels) as u64
    }

    /// The bytes a map of `cells` cells takes at its peak while it is
    /// computed and then held: the integrators' observables, the table
    /// made of them, the observables read back from it, and a basin
    /// map's labels and their names.
    pub(crate) fn need(cells: usize, lyapunov: bool, basin: bool) -> u64 {
        let row = row_bytes(lyapunov, basin);
        let obs = 2 * std::mem::size_of::<Observables>();
        let labels = match basin {
            // A label, and its name as a String of a few bytes.
            true => std::mem::size_of::<Attractor>() + std::mem::size_of::<String>() + 16,
            false => 0,
        };
        (cells as u64).saturating_mul((row + obs + labels) as u64)
    }

    /// The bytes the answers about a map of `cells` cells may take at
    /// once: a picture in each of `workers` (its colours, its PNG, the
    /// PNG in base64 and the JSON text around it: at most 32 bytes a
    /// cell) and one Parquet export (its file, and the file read back).
    pub(crate) fn answer_bytes(cells: usize, lyapunov: bool, basin: bool, workers: usize) -> u64 {
        let row = row_bytes(lyapunov, basin);
        (cells as u64).saturating_mul((32 * workers + 2 * row) as u64)
    }

    /// [`Held::answer_bytes`] of this map.
    pub(crate) fn reply_bytes(&self, workers: usize) -> u64 {
        Self::answer_bytes(
            self.obs.len(),
            self.config.lyapunov,
            self.labels.is_some(),
            workers,
        )
    }

    /// The sweep that computes the map again.
    pub(crate) fn sweep(&self) -> SweepConfig {
        let grid = self.grid();
        SweepConfig::of_map(&self.config, grid.x.clone(), grid.y.clone())
    }

    /// The figures' own views (their colour scales and legends as `sweep`
    /// draws them).
    fn figures(&self) -> Vec<MapView> {
        let tally = self.labels.as_ref().map(|l| {
            let mut tally = AttractorTally::default();
            for (a, o) in l.iter().zip(&self.obs) {
                tally.add(*a, o);
            }
            tally
        });
        let labels = self.labels.as_deref().zip(tally.as_ref());
        figure_views(&self.obs, labels)
    }

    /// The numeric observable columns of the table that no figure draws
    /// (λ₁ is the lyapunov figure's).
    fn other_columns<'a>(&self, figures: &'a [MapView]) -> impl Iterator<Item = &'static str> + 'a {
        Observables::columns(self.config.lyapunov)
            .filter(|c| c.kind() != Kind::Text)
            .map(|c| c.name)
            .filter(move |n| *n != "lyap1" && figures.iter().all(|v| v.stem != *n))
    }

    /// A column's values as numbers (flags as 0 and 1); none for text.
    fn numbers(&self, name: &str) -> Option<Vec<f64>> {
        let (_, values) = self.table.columns.iter().find(|c| c.0 == name)?;
        Some(match values {
            Values::Real(v) => v.clone(),
            Values::Count(v) => v.iter().map(|&c| c as f64).collect(),
            Values::Flag(v) => v.iter().map(|&f| f as u8 as f64).collect(),
            Values::Text { .. } => return None,
        })
    }

    /// The view of observable `stem`: its figure's, or a column's on a
    /// continuous scale over its values.
    fn view(&self, stem: &str) -> Result<MapView> {
        self.view_among(stem, self.figures())
    }

    /// [`Held::view`], the map's `figures` given.
    fn view_among(&self, stem: &str, figures: Vec<MapView>) -> Result<MapView> {
        let missing = || Error::Conflict(format!("this map has no observable '{stem}'"));
        let (name, _) = self
            .shown
            .iter()
            .find(|s| s.0 == stem)
            .ok_or_else(missing)?;
        if let Some(view) = figures.into_iter().find(|v| v.stem == stem) {
            return Ok(view);
        }
        let values = self.numbers(name).ok_or_else(missing)?;
        Ok(column_view(name, values))
    }

    /// Cell (`ix`, `iy`): its parameters (the swept ones first) and every
    /// value of its row.
    fn cell_of(&self, ix: usize, iy: usize) -> Result<Value> {
        let k = self.index(ix, iy)?;
        let grid = self.grid();
        let swept = [grid.x.name.as_str(), grid.y.name.as_str()];
        let row: Vec<(&str, String)> = self
            .table
            .columns
            .iter()
            .map(|(name, values)| (*name, cell_text(values.cell(k))))
            .collect();
        let value = |n: &str| row.iter().find(|r| r.0 == n).map(|r| r.1.clone());
        let mut params: Vec<Value> = swept
            .iter()
            .map(|n| json!({"name": n, "symbol": symbol(n), "value": value(n)}))
            .collect();
        params.extend(
            PARAM_NAMES
                .iter()
                .filter(|n| !swept.contains(n))
                .map(|n| json!({"name": n, "symbol": symbol(n), "value": value(n)})),
        );
        let values: Vec<Value> = self
            .table
            .columns
            .iter()
            .skip(2 + PARAM_NAMES.len())
            .map(|(n, v)| json!({"name": n, "value": shown(v.cell(k), self.config.precision)}))
            .collect();
        Ok(json!({"ix": ix, "iy": iy, "params": params, "values": values}))
    }

    fn index(&self, ix: usize, iy: usize) -> Result<usize> {
        cell_index((self.grid().x.count, self.grid().y.count), ix, iy)
    }

    /// The reference trace of cell (`ix`, `iy`): its summary, its figures
    /// (time history and K-functions; phase portrait and section) as SVG,
    /// its events, and the `slidemap trace` command that gives it.
    fn trace_of(&self, ix: usize, iy: usize, style: &FigureStyle) -> Result<Value> {
        let k = self.index(ix, iy)?;
        let config = TraceConfig::of_cell(&self.config, k);
        let traced = trace(&config, &crate::core::progress::Silent)?;
        let svg = FigureStyle {
            format: FigureFormat::Svg,
            ..*style
        };
        let figure = figure_json;
        let o = &traced.report.observables;
        let events: Vec<Value> = traced
            .record
            .events
            .iter()
            .take(EVENTS_SHOWN)
            .map(|e| {
                json!({"t": e.t, "kind": e.kind.name(), "from": e.from.name(), "to": e.to.name()})
            })
            .collect();
        let summary = vec![
            ("regime", o.regime.name().to_string()),
            ("duty", o.duty.to_string()),
            ("period", o.period.to_string()),
            ("stick entries per period", o.stick_per_period.to_string()),
            ("crossings of Σ per period", o.cross_per_period.to_string()),
            (
                "x₁ range",
                format!(
                    "{} to {}",
                    significant(o.x1_min, 6),
                    significant(o.x1_max, 6)
                ),
            ),
            ("events", traced.report.events.to_string()),
            (
                "Lyapunov spectrum (1/s)",
                match (o.lyapunov, o.dynamics()) {
                    (Some(_), Some(d)) => format!(
                        "{}, {}, {}: {}",
                        significant(o.exponent(0), 4),
                        significant(o.exponent(1), 4),
                        significant(o.exponent(2), 4),
                        d.name().replace('_', " ")
                    ),
                    _ => "not computed (the map has none)".into(),
                },
            ),
            (
                "steps accepted, rejected",
                format!(
                    "{}, {}",
                    traced.report.accepted_steps, traced.report.rejected_steps
                ),
            ),
            ("seconds", significant(traced.report.seconds, 3)),
        ];
        Ok(json!({
            "ix": ix,
            "iy": iy,
            "params": self.cell_of(ix, iy)?["params"],
            "duty": o.duty,
            "summary": summary.iter().map(|(n, v)| json!({"name": n, "value": v})).collect::<Vec<_>>(),
            "events": events,
            "events_total": traced.record.events.len(),
            "time_history": figure(encode(&svg, traced.time_history(config.plot_periods))),
            "phase": figure(encode(&svg, traced.phase())),
            "command": config.command(),
        }))
    }

    /// The parameters the map holds fixed, as the page's sliders show them.
    fn fixed(&self) -> Vec<Value> {
        let grid = self.grid();
        let swept = [grid.x.name.as_str(), grid.y.name.as_str()];
        PARAM_NAMES
            .iter()
            .zip(grid.base.to_array())
            .filter(|(n, _)| !swept.contains(n))
            .map(|(n, v)| fixed_json(n, &symbol(n), &label(n), v))
            .collect()
    }

    /// The parameters and initial state at point (`xv`, `yv`) of its plane.
    fn at(&self, [xv, yv]: [f64; 2]) -> Result<(Params, [f64; 3])> {
        let grid = self.grid();
        let (mut p, mut x0) = (grid.base, self.config.x0);
        for (a, v) in [(&grid.x, xv), (&grid.y, yv)] {
            match state_axis(&a.name) {
                Some(c) => x0[c] = v,
                None => p.set(&a.name, v)?,
            }
        }
        Ok((p, x0))
    }

    /// The orbit diagram along `line`: one instance of the map's ensemble
    /// at each of its points, as `slidemap bifurcation` runs them, and
    /// their stroboscopic points.
    fn line_of(&self, line: &Line) -> Result<Value> {
        line.check(3)?;
        let sweep = self.sweep();
        let setup = sweep.ensemble.setup()?;
        let points = line
            .points()
            .map(|(s, v)| self.at(v).map(|(p, x0)| (s, 0, p, x0)))
            .collect::<Result<Vec<_>>>()?;
        let backend = sweep.device.open(&crate::core::progress::Silent)?;
        let job = sweep.ensemble.job(&setup, vec![setup.base])?;
        let run = crate::study::bifurcation::run_points(
            backend.as_ref(),
            &points,
            job,
            &crate::core::progress::Silent,
        )?;
        let sections: Vec<(f64, Vec<f64>)> = run
            .iter()
            .map(|p| {
                (
                    p.value,
                    p.record.strobe.iter().map(|x| x[line.var]).collect(),
                )
            })
            .collect();
        let axis =
            |a: &Axis| json!({"name": a.name, "symbol": symbol(&a.name), "label": label(&a.name)});
        let name = STATES[line.var];
        Ok(line_json(
            line,
            (axis(&self.grid().x), axis(&self.grid().y)),
            state_json(name, &strobe_label(name)),
            &sections,
            format!(
                "the map's fixed-step ensemble on {}, as slidemap bifurcation runs it",
                backend.label()
            ),
        ))
    }

    /// Observable `stem`'s figure as `sweep` draws it, in `style`.
    fn figure_of(&self, stem: &str, style: &FigureStyle) -> Result<Vec<u8>> {
        let sub = subtitle(self.grid(), self.config.backlash);
        // Its key as wide as `sweep` made it, beside the map's other figures.
        let figures = self.figures();
        let siblings = legend_names(figures.iter().map(|v| &v.scale));
        let view = self.view_among(stem, figures)?;
        let figure = crate::io::plot::Heatmap {
            siblings,
            ..view.heatmap(self.grid(), &sub)
        };
        encode(style, figure)
            .map_err(|why| Error::Conflict(format!("the figure was not drawn: {why}")))
    }

    /// The map's table as `sweep` writes it (map.parquet, with its
    /// configuration in the metadata), written in the folder `scratch`
    /// and read back (the caller removes the folder).
    fn parquet_of(&self, scratch: &Path) -> Result<Vec<u8>> {
        let names: Option<Vec<String>> = self
            .labels
            .as_ref()
            .map(|l| l.iter().map(Attractor::name).collect());
        let name = write_map_table(
            scratch,
            TableFormat::Parquet,
            self.grid(),
            self.config.x0,
            &self.obs,
            names.as_deref(),
            &self.table.metadata,
        )?;
        let path = scratch.join(name);
        std::fs::read(&path).map_err(|e| {
            Error::Conflict(format!(
                "the table written in {} could not be read: {e}",
                path.display()
            ))
        })
    }
}

impl Browsed for Held {
    fn axes(&self) -> (&Axis, &Axis) {
        (&self.grid().x, &self.grid().y)
    }

    fn bytes(&self) -> u64 {
        Held::bytes(self)
    }

    fn reply_bytes(&self, workers: usize) -> u64 {
        Held::reply_bytes(self, workers)
    }

    fn describe(&self, id: usize, boundary: &[(f64, f64)]) -> Value {
        let axis = |a: &Axis| axis_json(a, &symbol(&a.name), &label(&a.name));
        let (x, y) = (&self.grid().x, &self.grid().y);
        let observables: Vec<Value> = self
            .shown
            .iter()
            .map(|(name, title)| json!({"name": name, "title": title}))
            .collect();
        json!({
            "id": id,
            "parent": self.parent,
            "x": axis(x),
            "y": axis(y),
            "subtitle": subtitle(self.grid(), self.config.backlash),
            "observables": observables,
            "instances": self.obs.len(),
            "backend": format!("{}-{}", self.config.backend, self.config.precision.name()),
            "command": self.sweep().command(),
            "boundary": points_within(boundary, (x, y)),
            "fixed": self.fixed(),
            "states": STATES.map(|n| state_json(n, &strobe_label(n))),
            "times": self.sweep().ensemble.times,
            "x0": self.config.x0,
        })
    }

    fn picture(&self, stem: &str) -> Result<Value> {
        let view = self.view(stem)?;
        picture(
            view.stem,
            &view.title,
            &view.values,
            &view.scale,
            self.grid().x.count,
        )
    }

    fn cell(&self, ix: usize, iy: usize) -> Result<Value> {
        self.cell_of(ix, iy)
    }

    fn trace(&self, ix: usize, iy: usize, style: &FigureStyle) -> Result<Value> {
        self.trace_of(ix, iy, style)
    }

    fn figure(&self, stem: &str, style: &FigureStyle) -> Result<Vec<u8>> {
        self.figure_of(stem, style)
    }

    fn parquet(&self, scratch: &Path) -> Result<Vec<u8>> {
        self.parquet_of(scratch)
    }

    fn command(&self) -> String {
        self.sweep().command()
    }

    fn line(&self, line: &Line) -> Result<Value> {
        self.line_of(line)
    }

    fn zoom(&self, x: Axis, y: Axis, again: &Again, id: usize, workers: usize) -> Result<Zoom> {
        let mut config = SweepConfig::of_map(&self.config, x, y);
        let set = &again.set;
        for (name, _) in set {
            if !PARAM_NAMES.contains(&name.as_str()) {
                return Err(Error::Conflict(format!(
                    "'{name}' is not a parameter of the paper's model (its parameters: {})",
                    PARAM_NAMES.join(", ")
                )));
            }
        }
        settle(&mut config.ensemble.model.set, set);
        if let Some(times) = again.times {
            config.ensemble.times = times;
        }
        if let Some(x0) = &again.x0 {
            config.ensemble.scheme.x0 = <[f64; 3]>::try_from(x0.as_slice()).map_err(|_| {
                Error::setting(
                    "x0",
                    format!("{x0:?}"),
                    "has 3 values, one a state (x1, x2, x3)",
                )
            })?;
        }

        // The checks and size limits of `slidemap sweep`.
        config.check()?;
        let cells = config.x.count * config.y.count;
        let (lyapunov, basin) = (self.config.lyapunov, self.config.basin.is_some());
        Ok(Zoom {
            command: config.command(),
            bytes: (
                Held::need(cells, lyapunov, basin),
                Held::answer_bytes(cells, lyapunov, basin, workers),
            ),
            work: Box::new(move |progress| {
                let computed = crate::study::sweep::compute(&config, progress)?;
                Ok(
                    Box::new(Held::new(computed.config, computed.table, Some(id)))
                        as Box<dyn Browsed>,
                )
            }),
        })
    }
}
