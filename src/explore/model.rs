//! A model file's map as the page browses it ([`ModelHeld`]): its
//! observables in the model's words and symbols, a cell's parameters and
//! values, a cell's reference trace, its exports and its zooms, each
//! computed by the model's own studies.

use super::maps::{
    axis_json, cell_index, figure_json, fixed_json, line_json, picture, points_within, settle,
    shown, state_json, Again, Browsed, Line, Zoom, EVENTS_SHOWN,
};
use crate::core::grid::Axis;
use crate::core::system::{Clock, Scratch, Side};
use crate::ensemble::model::ModelOutcome;
use crate::error::{Error, Result};
use crate::io::plot::encode;
use crate::io::style::{significant, FigureFormat, FigureStyle};
use crate::io::table::TableFormat;
use crate::reference::system::SystemRun;
use crate::study::model::{phase_portrait, side_name, time_history, BIFURCATION_RTOL};
use crate::study::model_map::{compute, ModelMapped, ModelView};
use serde_json::{json, Value};
use std::path::Path;

/// The periods (or, autonomous, time units) a cell's trace figure shows.
const SHOWN: f64 = 5.0;

/// Samples per time unit of a cell's trace.
const SAMPLES: f64 = 100.0;

/// A model file's map in memory, as the page holds it.
pub(crate) struct ModelHeld {
    map: ModelMapped,
    parent: Option<usize>,
}

impl ModelHeld {
    pub(crate) fn new(map: ModelMapped, parent: Option<usize>) -> Self {
        Self { map, parent }
    }

    /// Observable `stem` alone (a request computes only what it shows).
    fn view(&self, stem: &str) -> Result<ModelView> {
        let shown = self.map.view_names().iter().any(|(name, _)| name == stem);
        shown
            .then(|| self.map.view(stem))
            .flatten()
            .ok_or_else(|| Error::Conflict(format!("this map has no observable '{stem}'")))
    }

    fn index(&self, ix: usize, iy: usize) -> Result<usize> {
        let c = &self.map.config;
        cell_index((c.x.count, c.y.count), ix, iy)
    }

    /// The symbol of an axis or parameter name (a state's start as x(0)).
    fn symbol(&self, name: &str) -> String {
        let sys = self.map.system();
        if let Some(k) = sys.param_index(name) {
            return sys.params[k].quantity.symbol.clone();
        }
        name.strip_suffix("_0")
            .and_then(|s| sys.state_index(s))
            .map_or_else(
                || name.to_string(),
                |i| format!("{}(0)", sys.states[i].symbol),
            )
    }

    /// Cell `k`'s parameters and start: the map's, with its axes' values.
    fn cell_setup(&self, k: usize) -> (Vec<f64>, Vec<f64>) {
        let c = &self.map.config;
        let (ix, iy) = (k % c.x.count, k / c.x.count);
        self.setup_at([c.x.values()[ix], c.y.values()[iy]])
    }

    /// The parameters and start at point (`xv`, `yv`) of the map's plane.
    fn setup_at(&self, [xv, yv]: [f64; 2]) -> (Vec<f64>, Vec<f64>) {
        let c = &self.map.config;
        let sys = self.map.system();
        let (mut p, mut x0) = (self.map.base.clone(), self.map.x0.clone());
        for (a, v) in [(&c.x, xv), (&c.y, yv)] {
            if let Some(j) = sys.param_index(&a.name) {
                p[j] = v;
            } else if let Some(i) = a.name.strip_suffix("_0").and_then(|s| sys.state_index(s)) {
                x0[i] = v;
            }
        }
        (p, x0)
    }

    /// The parameters the map holds fixed, as the page's sliders show them.
    fn fixed(&self) -> Vec<Value> {
        let c = &self.map.config;
        let sys = self.map.system();
        sys.params
            .iter()
            .zip(&self.map.base)
            .filter(|(q, _)| q.quantity.name != c.x.name && q.quantity.name != c.y.name)
            .map(|(q, v)| {
                let q = &q.quantity;
                fixed_json(&q.name, &q.symbol, &q.label(), *v)
            })
            .collect()
    }

    /// Cell `k`'s transient and end, in time units, as its map ran it: a
    /// forced model's in whole periods of the base parameters' period,
    /// at its own period; an autonomous one's in whole steps.
    fn cell_times(&self, p: &[f64]) -> (f64, f64) {
        let c = &self.map.config;
        let sys = self.map.system();
        let mut s = Scratch::new();
        match sys.clock {
            Clock::Forced { .. } => {
                let base = sys.period(&self.map.base, &mut s).unwrap_or(1.0);
                let period = sys.period(p, &mut s).unwrap_or(base);
                let periods = |t: f64| (t / base).round().max(0.0);
                let transient = periods(c.times.transient) * period;
                (
                    transient,
                    transient + periods(c.times.window).max(1.0) * period,
                )
            }
            Clock::Autonomous { .. } => {
                let steps = |t: f64| (t / c.dt).round().max(0.0);
                let transient = steps(c.times.transient) * c.dt;
                (transient, transient + steps(c.times.window).max(1.0) * c.dt)
            }
        }
    }

    fn outcome_summary(&self, o: &ModelOutcome) -> Vec<(String, String)> {
        let sys = self.map.system();
        let mut rows: Vec<(String, String)> = Side::ALL
            .iter()
            .map(|&s| {
                (
                    format!("map: share in {}", sys.regimes.of(s)),
                    significant(o.shares[s as usize], 6),
                )
            })
            .collect();
        rows.push(("map: period".into(), o.period.to_string()));
        rows
    }
}

impl Browsed for ModelHeld {
    fn axes(&self) -> (&Axis, &Axis) {
        (&self.map.config.x, &self.map.config.y)
    }

    fn bytes(&self) -> u64 {
        let n = self.map.system().dimension();
        let per =
            std::mem::size_of::<ModelOutcome>() + 8 * n * (1 + self.map.config.lyapunov as usize);
        (self.map.outcomes.capacity() * per) as u64
    }

    fn reply_bytes(&self, workers: usize) -> u64 {
        answer_bytes(&self.map, self.map.outcomes.len(), workers)
    }

    fn describe(&self, id: usize, boundary: &[(f64, f64)]) -> Value {
        let c = &self.map.config;
        let axis = |a: &Axis| axis_json(a, &self.symbol(&a.name), &c.model.label(&a.name));
        let observables: Vec<Value> = self
            .map
            .view_names()
            .iter()
            .map(|(name, title)| json!({"name": name, "title": title}))
            .collect();
        json!({
            "id": id,
            "parent": self.parent,
            "x": axis(&c.x),
            "y": axis(&c.y),
            "subtitle": self.map.subtitle(),
            "observables": observables,
            "instances": self.map.outcomes.len(),
            "backend": self.map.backend,
            "command": self.map.command(),
            "boundary": points_within(boundary, (&c.x, &c.y)),
            "model": {"id": self.map.system().id, "hash": self.map.system().hash},
            "fixed": self.fixed(),
            "times": c.times,
            "x0": self.map.x0,
            "states": self.map.system().states.iter().map(|q| state_json(&q.name, &q.label())).collect::<Vec<_>>(),
        })
    }

    fn picture(&self, stem: &str) -> Result<Value> {
        let view = self.view(stem)?;
        picture(
            &view.stem,
            &view.title,
            &view.values,
            &view.scale,
            self.map.config.x.count,
        )
    }

    fn cell(&self, ix: usize, iy: usize) -> Result<Value> {
        let k = self.index(ix, iy)?;
        let c = &self.map.config;
        let sys = self.map.system();
        let (p, _) = self.cell_setup(k);
        let param = |name: &str, value: String| json!({"name": name, "symbol": self.symbol(name), "value": value});
        // This cell's row alone.
        let palette = crate::study::model::regime_palette(sys);
        let mut row = Vec::new();
        self.map.row_into(k, &palette, &mut row);
        let names = self.map.column_names();
        let text = crate::io::export::cell_text;
        let mut params = vec![
            param(&c.x.name, text(row[0])),
            param(&c.y.name, text(row[1])),
        ];
        params.extend(
            sys.params
                .iter()
                .zip(&p)
                .filter(|(q, _)| q.quantity.name != c.x.name && q.quantity.name != c.y.name)
                .map(|(q, v)| param(&q.quantity.name, crate::io::export::num(*v))),
        );
        let values: Vec<Value> = names
            .iter()
            .zip(&row)
            .skip(4)
            .map(|(n, &cell)| json!({"name": n, "value": shown(cell, c.precision)}))
            .collect();
        Ok(json!({"ix": ix, "iy": iy, "params": params, "values": values}))
    }

    fn trace(&self, ix: usize, iy: usize, style: &FigureStyle) -> Result<Value> {
        let k = self.index(ix, iy)?;
        let sys = self.map.system();
        let (p, x0) = self.cell_setup(k);
        let (t_window, t_end) = self.cell_times(&p);
        let mut run = SystemRun::new(sys, p.clone(), t_window, t_end)?;
        run.x0 = x0.clone();
        run.lyapunov = self.map.config.lyapunov;
        run.dt_out = Some(1.0 / SAMPLES);
        crate::core::size::steps((t_end * SAMPLES) as u64, 1)?;
        let started = std::time::Instant::now();
        let record = run.integrate()?;
        let seconds = started.elapsed().as_secs_f64();
        let mut s = Scratch::new();
        let shown = sys.period(&p, &mut s).unwrap_or(1.0) * SHOWN;
        let svg = FigureStyle {
            format: FigureFormat::Svg,
            ..*style
        };
        let figure = time_history(
            sys,
            &p,
            &record,
            ((t_end - shown).max(0.0), t_end),
            run.solver.rtol,
        );
        let kind = |from: Side, to: Side| match (from, to) {
            (_, Side::Sliding) => "sliding entry",
            (Side::Sliding, _) => "sliding exit",
            _ => "crossing",
        };
        let events: Vec<Value> = record
            .switches
            .iter()
            .take(EVENTS_SHOWN)
            .map(|e| {
                json!({"t": e.t, "kind": kind(e.from, e.to), "from": sys.regimes.of(e.from), "to": sys.regimes.of(e.to)})
            })
            .collect();
        let mut summary: Vec<(String, String)> = Side::ALL
            .iter()
            .map(|&side| {
                (
                    format!("share of the window in {}", sys.regimes.of(side)),
                    significant(record.shares[side as usize], 6),
                )
            })
            .collect();
        summary.extend(self.outcome_summary(&self.map.outcomes[k]));
        let end: Vec<String> = sys
            .states
            .iter()
            .zip(&record.end.x)
            .map(|(q, v)| format!("{} = {}", q.symbol, significant(*v, 6)))
            .collect();
        summary.push(("state at the end".into(), end.join(", ")));
        summary.push((
            "Lyapunov spectrum".into(),
            match &record.exponents {
                Some(l) => l
                    .iter()
                    .map(|v| significant(*v, 4))
                    .collect::<Vec<_>>()
                    .join(", "),
                None => "not computed (the map has none)".into(),
            },
        ));
        summary.push((
            "steps accepted, rejected".into(),
            format!("{}, {}", record.accepted_steps, record.rejected_steps),
        ));
        summary.push(("seconds".into(), significant(seconds, 3)));
        let mut command = format!("slidemap trace --model {}", self.map.model_arg());
        for ((q, v), default) in sys.params.iter().zip(&p).zip(sys.defaults()) {
            if *v != default {
                command.push_str(&format!(" --set {}={v}", q.quantity.name));
            }
        }
        let x0: Vec<String> = x0.iter().map(|v| v.to_string()).collect();
        command.push_str(&format!(
            " --x0 {} --transient {t_window} --window {}",
            x0.join(","),
            t_end - t_window
        ));
        if self.map.config.lyapunov {
            command.push_str(" --lyapunov");
        }
        Ok(json!({
            "ix": ix,
            "iy": iy,
            "params": self.cell(ix, iy)?["params"],
            "duty": record.shares[Side::Sliding as usize],
            "summary": summary.iter().map(|(n, v)| json!({"name": n, "value": v})).collect::<Vec<_>>(),
            "events": events,
            "events_total": record.switches.len(),
            "sides": Side::ALL.iter().map(|&s| side_name(s)).collect::<Vec<_>>(),
            "time_history": figure_json(encode(&svg, figure)),
            "phase": match phase_portrait(sys, &record, (t_end - shown).max(0.0)) {
                Some(figure) => figure_json(encode(&svg, figure)),
                None => json!({"skipped": "a model of one state has no phase portrait"}),
            },
            "command": command,
        }))
    }

    fn figure(&self, stem: &str, style: &FigureStyle) -> Result<Vec<u8>> {
        // Its key as wide as `sweep` made it, beside the map's other figures.
        let figures = self.map.figures();
        let siblings = crate::io::plot::legend_names(figures.iter().map(|v| &v.scale));
        let view = match figures.into_iter().find(|v| v.stem == stem) {
            Some(view) => view,
            None => self.view(stem)?,
        };
        encode(style, self.map.heatmap(view, &siblings))
            .map_err(|why| Error::Conflict(format!("the figure was not drawn: {why}")))
    }

    fn parquet(&self, scratch: &Path) -> Result<Vec<u8>> {
        let name = self.map.write_table(scratch, TableFormat::Parquet)?;
        let path = scratch.join(name);
        std::fs::read(&path).map_err(|e| {
            Error::Conflict(format!(
                "the table written in {} could not be read: {e}",
                path.display()
            ))
        })
    }

    fn command(&self) -> String {
        self.map.command()
    }

    fn line(&self, line: &Line) -> Result<Value> {
        use rayon::prelude::*;
        let sys = self.map.system();
        line.check(sys.dimension())?;
        let c = &self.map.config;
        let points: Vec<(f64, [f64; 2])> = line.points().collect();
        for (_, v) in &points {
            for (a, v) in [(&c.x, v[0]), (&c.y, v[1])] {
                if let Some(k) = sys.param_index(&a.name) {
                    sys.check(k, v).map_err(Error::Conflict)?;
                }
            }
        }
        let sections = points
            .par_iter()
            .map(|&(s, v)| {
                let (p, x0) = self.setup_at(v);
                let at = || format!("{} = {}, {} = {}", c.x.name, v[0], c.y.name, v[1]);
                let r = c
                    .model
                    .reference_with(p, &x0, c.times, BIFURCATION_RTOL, at)?;
                Ok((s, r.sections.iter().map(|pt| pt.x[line.var]).collect()))
            })
            .collect::<Result<Vec<(f64, Vec<f64>)>>>()?;
        let axis = |a: &Axis| json!({"name": a.name, "symbol": self.symbol(&a.name), "label": c.model.label(&a.name)});
        let q = &sys.states[line.var];
        let section = match sys.clock {
            Clock::Forced { .. } => format!("{}(kT)", q.symbol),
            Clock::Autonomous { .. } => format!("{} on the section", q.symbol),
        };
        let label = match q.unit.as_str() {
            "" => section,
            u => format!("{section} ({u})"),
        };
        Ok(line_json(
            line,
            (axis(&c.x), axis(&c.y)),
            state_json(&q.name, &label),
            &sections,
            format!(
                "the reference integrator (rtol {BIFURCATION_RTOL:e}), as slidemap bifurcation --model runs it"
            ),
        ))
    }

    fn zoom(&self, x: Axis, y: Axis, again: &Again, id: usize, workers: usize) -> Result<Zoom> {
        let mut config = self.map.config.clone();
        config.x = x;
        config.y = y;
        settle(&mut config.model.set, &again.set);
        if let Some(times) = again.times {
            config.times = times;
        }
        if let Some(x0) = &again.x0 {
            config.x0 = Some(config.model.start(Some(x0))?);
        }
        // Unknown names and bad values refused as `--set` refuses them.
        config.model.params()?;
        config.check_axes()?;
        let cells = config.x.count * config.y.count;
        crate::core::size::instances("the zoomed map", &[config.x.count, config.y.count])?;
        let command = config.command(&self.map.x0);
        let bytes = (
            need_bytes(&self.map, cells),
            answer_bytes(&self.map, cells, workers),
        );
        Ok(Zoom {
            command,
            bytes,
            work: Box::new(move |progress| {
                let computed = compute(&config, progress)?;
                Ok(Box::new(ModelHeld::new(computed, Some(id))) as Box<dyn Browsed>)
            }),
        })
    }
}

/// The bytes of one row of a model map's table in memory.
fn row_bytes(map: &ModelMapped) -> usize {
    let n = map.system().dimension() * (1 + map.config.lyapunov as usize);
    // The axes and shares (reals), four counts, a flag, a regime code, the
    // end state and the spectrum.
    5 * 8 + 4 * 4 + 1 + 2 + 8 * n
}

/// The bytes a model map of `cells` cells takes at its peak: each cell's
/// parameters and start in the job, its outcome, and the table made of it.
fn need_bytes(map: &ModelMapped, cells: usize) -> u64 {
    let sys = map.system();
    let job = 8 * (sys.params.len() + sys.dimension()) + 2 * std::mem::size_of::<Vec<f64>>() + 8;
    let outcome = std::mem::size_of::<ModelOutcome>()
        + 8 * sys.dimension() * (1 + map.config.lyapunov as usize);
    (cells as u64).saturating_mul((job + outcome + row_bytes(map)) as u64)
}

/// The bytes the answers about a model map of `cells` cells may take at
/// once: a picture in each worker (at most 32 bytes a cell) and one
/// Parquet export (its columns, its file, and the file read back).
fn answer_bytes(map: &ModelMapped, cells: usize, workers: usize) -> u64 {
    (cells as u64).saturating_mul((32 * workers + 3 * row_bytes(map)) as u64)
}
