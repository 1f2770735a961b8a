//! A model file's map: computed into memory ([`compute`]), written as
//! `sweep --model` writes it ([`map`]: its table as Parquet or CSV, its
//! figures and run.json), and read back from such a folder trusting
//! nothing it reads ([`open`]), for the explore page.

use super::model::{
    plan, regime_palette, ModelMapConfig, ModelMapReport, ModelRecord, ModelSetup, Plan, DEFAULT_DT,
};
use crate::core::grid::Axis;
use crate::core::observe::{Cell, Kind};
use crate::core::progress::Progress;
use crate::core::system::{Clock, Side, System};
use crate::ensemble::model::ModelOutcome;
use crate::ensemble::Precision;
use crate::error::{Error, Result};
use crate::io::dataset;
use crate::io::export::VERSION;
use crate::io::output::{Command, OutDir, RunInfo, RECORD};
use crate::io::plot::{self, HeatAxis, HeatScale, Heatmap};
use crate::io::table::{write_columns, TableFormat, Values};
use crate::study::setup::Times;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// A model map in memory: its settings, each cell's outcome (row by row
/// from the lowest y), the parameters and start its cells vary from, and
/// how it ran.
#[derive(Clone)]
pub struct ModelMapped {
    pub config: ModelMapConfig,
    pub outcomes: Vec<ModelOutcome>,
    /// The parameters before an axis sets one, in the model's order.
    pub base: Vec<f64>,
    /// The start before an axis sets one of its states.
    pub x0: Vec<f64>,
    pub backend: String,
    pub seconds: f64,
    /// Instance-steps per second.
    pub rate: f64,
}

/// One observable of a model map on a colour scale, as its figure and the
/// explore page draw it.
pub(crate) struct ModelView {
    /// The column (and figure file) it draws.
    pub stem: String,
    pub title: String,
    pub values: Vec<f64>,
    pub scale: HeatScale,
}

/// The columns of a model map's table, name and kind, for a model with
/// `states`, swept over `x` and `y`, with `lyapunov` its spectrum's.
fn table_columns(sys: &System, (x, y): (&str, &str), lyapunov: bool) -> Vec<(String, Kind)> {
    let mut c: Vec<(String, Kind)> = vec![(x.into(), Kind::Real), (y.into(), Kind::Real)];
    c.extend(
        [
            ("ix", Kind::Count),
            ("iy", Kind::Count),
            ("share_minus", Kind::Real),
            ("share_plus", Kind::Real),
            ("share_sliding", Kind::Real),
            ("switches", Kind::Count),
            ("period", Kind::Count),
            ("diverged", Kind::Flag),
            ("regime", Kind::Text),
        ]
        .map(|(n, k)| (n.to_string(), k)),
    );
    c.extend(
        sys.states
            .iter()
            .map(|q| (format!("{}_end", q.name), Kind::Real)),
    );
    if lyapunov {
        c.extend((1..=sys.dimension()).map(|k| (format!("lyap{k}"), Kind::Real)));
    }
    c
}

/// Runs a model map into memory.
pub fn compute(config: &ModelMapConfig, progress: &dyn Progress) -> Result<ModelMapped> {
    let sys = config.model.system.clone();
    let Plan { job, base, x0 } = plan(config, &sys)?;
    let steps = (job.transient_steps + job.window_steps) as f64;
    let started = Instant::now();
    let (outcomes, backend) = match &config.gpu {
        Some(g) => (
            g.run_model(&job, progress)?,
            format!("wgpu-{}", config.precision.name()),
        ),
        None => (
            job.run(progress)?,
            format!("cpu-{}", config.precision.name()),
        ),
    };
    let seconds = started.elapsed().as_secs_f64();
    Ok(ModelMapped {
        rate: outcomes.len() as f64 * steps / seconds.max(1e-9),
        config: config.clone(),
        outcomes,
        base,
        x0,
        backend,
        seconds,
    })
}

/// What run.json keeps of a model map's settings (and [`open`] reads).
#[derive(Serialize, Deserialize)]
struct MapRecord {
    model: ModelRecord,
    x: Axis,
    y: Axis,
    x0: Vec<f64>,
    times: Times,
    steps_per_period: Option<u32>,
    dt: Option<f64>,
    event_cap: u32,
    period_max: u32,
    lyapunov: bool,
    precision: Precision,
}

impl ModelMapped {
    pub fn system(&self) -> &Arc<System> {
        &self.config.model.system
    }

    /// The regime code of each cell: its visited sides as a bit set, or 8
    /// where it diverged (the indices of [`regime_palette`]).
    fn regime_codes(&self) -> Vec<f64> {
        self.outcomes
            .iter()
            .map(|o| if o.diverged { 8.0 } else { o.visited() as f64 })
            .collect()
    }

    /// How many cells each regime has, by its name.
    pub fn regimes(&self) -> BTreeMap<String, usize> {
        let palette = regime_palette(self.system());
        let mut regimes = BTreeMap::new();
        for c in self.regime_codes() {
            *regimes.entry(palette[c as usize].0.clone()).or_insert(0) += 1;
        }
        regimes
    }

    /// The map's table in memory, in its columns' order: the two axes,
    /// each cell's indices, its share of the window on each side, its
    /// switches, its period, whether it diverged, its regime, the state at
    /// the end (named after the model's states) and its spectrum.
    pub fn columns(&self) -> Vec<(String, Values)> {
        let sys = self.system();
        let c = &self.config;
        let nx = c.x.count;
        let (xs, ys) = (c.x.values(), c.y.values());
        let n = self.outcomes.len();
        let real = |f: &dyn Fn(usize, &ModelOutcome) -> f64| {
            Values::Real(
                self.outcomes
                    .iter()
                    .enumerate()
                    .map(|(k, o)| f(k, o))
                    .collect(),
            )
        };
        let count = |f: &dyn Fn(usize, &ModelOutcome) -> u32| {
            Values::Count(
                self.outcomes
                    .iter()
                    .enumerate()
                    .map(|(k, o)| f(k, o))
                    .collect(),
            )
        };
        let palette = regime_palette(sys);
        let mut values = vec![
            real(&|k, _| xs[k % nx]),
            real(&|k, _| ys[k / nx]),
            count(&|k, _| (k % nx) as u32),
            count(&|k, _| (k / nx) as u32),
            real(&|_, o| o.shares[0]),
            real(&|_, o| o.shares[1]),
            real(&|_, o| o.shares[2]),
            count(&|_, o| o.switches),
            count(&|_, o| o.period),
            Values::Flag(self.outcomes.iter().map(|o| o.diverged).collect()),
            Values::Text {
                codes: self.regime_codes().iter().map(|&c| c as u16).collect(),
                categories: palette.iter().map(|p| p.0.clone()).collect(),
            },
        ];
        for i in 0..sys.dimension() {
            values.push(real(&|_, o| o.end[i]));
        }
        if c.lyapunov {
            for i in 0..sys.dimension() {
                values.push(real(&|_, o| {
                    o.exponents.as_ref().map_or(f64::NAN, |l| l[i])
                }));
            }
        }
        debug_assert!(values.iter().all(|v| v.len() == n));
        table_columns(sys, (&c.x.name, &c.y.name), c.lyapunov)
            .into_iter()
            .map(|(name, _)| name)
            .zip(values)
            .collect()
    }

    /// The observables drawn as figures: the regime, the share of the
    /// window in sliding, and λ₁ with the spectrum.
    pub(crate) fn figures(&self) -> Vec<ModelView> {
        let sys = self.system();
        let palette = regime_palette(sys);
        let codes = self.regime_codes();
        let mut views = vec![
            ModelView {
                stem: "regime".into(),
                title: "Regime: the sides visited in the window".into(),
                scale: HeatScale::Categories(plot::present(&codes, &palette)),
                values: codes,
            },
            ModelView {
                stem: "sliding".into(),
                title: format!("Share of the window in {}", sys.regimes.sliding),
                values: self
                    .outcomes
                    .iter()
                    .map(|o| {
                        if o.diverged {
                            f64::NAN
                        } else {
                            o.shares[Side::Sliding as usize]
                        }
                    })
                    .collect(),
                scale: HeatScale::Continuous {
                    label: format!("share in {}", sys.regimes.sliding),
                    lo: 0.0,
                    hi: 1.0,
                },
            },
        ];
        if self.config.lyapunov {
            let lambda1: Vec<f64> = self
                .outcomes
                .iter()
                .map(|o| o.exponents.as_ref().map_or(f64::NAN, |l| l[0]))
                .map(|v| if v.is_finite() { v } else { f64::NAN })
                .collect();
            let limit = lambda1
                .iter()
                .filter(|v| v.is_finite())
                .fold(0.0f64, |m, v| m.max(v.abs()));
            views.push(ModelView {
                stem: "lyap1".into(),
                title: "The largest Lyapunov exponent λ₁".into(),
                values: lambda1,
                scale: HeatScale::Diverging {
                    label: "λ₁ (1/time)".into(),
                    limit: if limit > 0.0 { limit } else { 1.0 },
                },
            });
        }
        views
    }

    /// Every numeric column no figure draws (the shares of the two sides,
    /// the switches, the period, the end state, the other exponents), on
    /// a continuous scale over its finite values.
    pub(crate) fn other_views(&self) -> Vec<ModelView> {
        let skip = [
            self.config.x.name.as_str(),
            self.config.y.name.as_str(),
            "ix",
            "iy",
            "share_sliding",
            "diverged",
            "regime",
            "lyap1",
        ];
        self.columns()
            .into_iter()
            .filter(|(name, _)| !skip.contains(&name.as_str()))
            .filter_map(|(name, v)| {
                let values: Vec<f64> = match v {
                    Values::Real(v) => v,
                    Values::Count(v) => v.into_iter().map(f64::from).collect(),
                    _ => return None,
                };
                let finite = values.iter().filter(|v| v.is_finite());
                let lo = finite.clone().fold(f64::INFINITY, |a, &b| a.min(b));
                let hi = finite.fold(f64::NEG_INFINITY, |a, &b| a.max(b));
                let (lo, hi) = match (lo.is_finite(), lo < hi) {
                    (true, true) => (lo, hi),
                    (true, false) => (lo - 0.5, lo + 0.5),
                    _ => (0.0, 1.0),
                };
                Some(ModelView {
                    title: self.column_title(&name),
                    scale: HeatScale::Continuous {
                        label: name.clone(),
                        lo,
                        hi,
                    },
                    stem: name,
                    values,
                })
            })
            .collect()
    }

    /// What a column of the table holds, in the model's words.
    fn column_title(&self, name: &str) -> String {
        let sys = self.system();
        let state = name
            .strip_suffix("_end")
            .and_then(|s| sys.state_index(s))
            .map(|i| &sys.states[i].symbol);
        match (name, state) {
            ("share_minus", _) => format!("Share of the window in {}", sys.regimes.minus),
            ("share_plus", _) => format!("Share of the window in {}", sys.regimes.plus),
            ("switches", _) => "Switches of side in the window".into(),
            ("period", _) => "Period of the section points (0: none found)".into(),
            (_, Some(symbol)) => format!("{symbol} at the end of the window"),
            _ => match name.strip_prefix("lyap") {
                Some(k) => format!("The Lyapunov exponent λ{k}"),
                None => name.replace('_', " "),
            },
        }
    }

    /// A view's figure: its heatmap over the map's axes, labelled with
    /// the model's symbols and units.
    pub(crate) fn heatmap(&self, view: ModelView) -> Heatmap {
        let c = &self.config;
        let axis = |a: &Axis| HeatAxis::of(a, Some(c.model.label(&a.name)));
        Heatmap {
            title: view.title,
            subtitle: self.subtitle(),
            x: axis(&c.x),
            y: axis(&c.y),
            values: view.values,
            scale: view.scale,
            overlay: Vec::new(),
        }
    }

    /// The figures' subtitle: the model and the precision.
    pub fn subtitle(&self) -> String {
        format!("{}; {}", self.system().name, self.config.precision.name())
    }

    /// The `slidemap sweep` command line that computes this map again
    /// (the model by its shipped name, or as a file named after its id).
    pub fn command(&self) -> String {
        let c = &self.config;
        let sys = self.system();
        let model = self.model_arg();
        let axis = |a: &Axis| format!("{}={}:{}:{}", a.name, a.start, a.end, a.count);
        let mut line = format!(
            "slidemap sweep --model {model} --x {} --y {} --transient {} --window {}",
            axis(&c.x),
            axis(&c.y),
            c.times.transient,
            c.times.window
        );
        for (name, value) in &c.model.set {
            line.push_str(&format!(" --set {name}={value}"));
        }
        if c.x0.is_some() {
            let x0: Vec<String> = self.x0.iter().map(|v| v.to_string()).collect();
            line.push_str(&format!(" --x0 {}", x0.join(",")));
        }
        match sys.clock {
            Clock::Forced { .. } => {
                line.push_str(&format!(" --steps-per-period {}", c.steps_per_period))
            }
            Clock::Autonomous { .. } => line.push_str(&format!(" --dt {}", c.dt)),
        }
        line.push_str(&format!(
            " --period-max {} --precision {}",
            c.period_max,
            c.precision.name()
        ));
        if c.lyapunov {
            line.push_str(" --lyapunov");
        }
        if c.gpu.is_some() {
            line.push_str(" --backend gpu");
        }
        line
    }

    /// How a command line names the model: a shipped model by its name,
    /// any other as a file named after its id.
    pub fn model_arg(&self) -> String {
        let sys = self.system();
        match System::shipped(&sys.id) {
            Some(s) if s.text == sys.text => sys.id.clone(),
            _ => format!("{}.toml", sys.id),
        }
    }

    fn record(&self) -> MapRecord {
        let c = &self.config;
        let forced = matches!(self.system().clock, Clock::Forced { .. });
        MapRecord {
            model: c.model.record(&self.base),
            x: c.x.clone(),
            y: c.y.clone(),
            x0: self.x0.clone(),
            times: c.times,
            steps_per_period: forced.then_some(c.steps_per_period),
            dt: (!forced).then_some(c.dt),
            event_cap: c.event_cap,
            period_max: c.period_max,
            lyapunov: c.lyapunov,
            precision: c.precision,
        }
    }

    /// A Parquet table's metadata: the model's id, hash and text, and the
    /// map's settings as run.json keeps them.
    pub fn metadata(&self) -> Vec<(String, String)> {
        let sys = self.system();
        vec![
            ("slidemap_version".into(), VERSION.into()),
            ("model_id".into(), sys.id.clone()),
            ("model_hash".into(), sys.hash.clone()),
            ("model_text".into(), sys.text.clone()),
            (
                "config".into(),
                serde_json::to_string(&self.record()).expect("a record serialises"),
            ),
        ]
    }

    /// Writes the table into `dir` in `format`; its file's name.
    pub fn write_table(&self, dir: &Path, format: TableFormat) -> Result<&'static str> {
        let name = format.file_name();
        write_columns(&dir.join(name), format, &self.columns(), &self.metadata())?;
        Ok(name)
    }
}

/// Runs a model map and writes it: its table, the regime and sliding
/// figures (λ₁ with the spectrum) and run.json.
pub fn map(config: &ModelMapConfig, progress: &dyn Progress) -> Result<ModelMapReport> {
    OutDir::check(&config.out, Command::ModelSweep)?;
    if !config.overwrite {
        keeps_another(config)?;
    }
    let m = compute(config, progress)?;
    let out = OutDir::create(&config.out, Command::ModelSweep)?;
    let work = out.path().to_path_buf();
    m.write_table(&work, config.format)?;
    for view in m.figures() {
        let stem = work.join(&view.stem);
        plot::save(&stem, &config.figures, m.heatmap(view))?;
    }
    let report = ModelMapReport {
        out: config.out.display().to_string(),
        instances: m.outcomes.len(),
        regimes: m.regimes(),
        diverged: m.outcomes.iter().filter(|o| o.diverged).count(),
        backend: m.backend.clone(),
        seconds: m.seconds,
        instance_steps_per_second: m.rate,
    };
    RunInfo {
        version: VERSION,
        config: m.record(),
        backend: m.backend.clone(),
        adapter: config.gpu.as_ref().map(|g| g.describe()),
        seconds: m.seconds,
    }
    .save(out, &report)?;
    Ok(report)
}

/// Refuses to replace the map of another model, or of other settings, in
/// the output folder: its run.json's settings must be this map's (a
/// rerun replaces a map of its own settings; `overwrite` any).
fn keeps_another(config: &ModelMapConfig) -> Result<()> {
    let path = config.out.join(RECORD);
    let Ok(text) = crate::io::disk::read_capped(&path, 16 << 20) else {
        return Ok(());
    };
    let Ok(found) = serde_json::from_slice::<serde_json::Value>(&text) else {
        return Ok(());
    };
    if found["command"] != "model-sweep" {
        // Another command's folder: `OutDir::create` refuses it.
        return Ok(());
    }
    let wanted = ModelMapped {
        config: config.clone(),
        outcomes: Vec::new(),
        base: config.model.params()?,
        x0: config.model.start(config.x0.as_deref())?,
        backend: String::new(),
        seconds: 0.0,
        rate: 0.0,
    }
    .record();
    let wanted = serde_json::to_value(&wanted).expect("a record serialises");
    if found["config"] == wanted {
        return Ok(());
    }
    let model = &found["config"]["model"];
    let why = if model["hash"] != wanted["model"]["hash"] {
        format!(
            "the map of the model '{}' (hash {}), not of '{}' (hash {})",
            model["id"].as_str().unwrap_or("?"),
            model["hash"].as_str().unwrap_or("?"),
            config.model.system.id,
            config.model.system.hash
        )
    } else {
        let differ: Vec<&str> = [
            "model",
            "x",
            "y",
            "x0",
            "times",
            "steps_per_period",
            "dt",
            "event_cap",
            "period_max",
            "lyapunov",
            "precision",
        ]
        .into_iter()
        .filter(|k| found["config"][*k] != wanted[*k])
        .collect();
        format!(
            "a map of this model with other settings ({})",
            differ.join(", ")
        )
    };
    Err(Error::Conflict(format!(
        "{} holds {why}; nothing in it was changed: give another --out, or --overwrite to replace it",
        config.out.display()
    )))
}

/// The map of a folder written by `sweep --model`: its settings from
/// run.json (the model from the text kept there, checked against its
/// hash), its table (map.parquet or map.csv) with every row put at the
/// cell its indices name, and refused, naming the row, where a cell is
/// outside the grid or twice, or a row's axis values are not its cell's.
pub fn open(dir: &Path) -> Result<ModelMapped> {
    let bad = |why: String| Error::Conflict(format!("{}: {why}", dir.display()));
    let record_path = dir.join(RECORD);
    let text = crate::io::disk::read_capped(&record_path, 16 << 20)
        .map_err(|e| bad(format!("its run.json cannot be read: {e}")))?;
    let value: serde_json::Value =
        serde_json::from_slice(&text).map_err(|e| bad(format!("its run.json is not JSON: {e}")))?;
    if value["command"] != "model-sweep" {
        return Err(bad(format!(
            "it holds no model map (its run.json is of command {})",
            value["command"]
        )));
    }
    let r: MapRecord = serde_json::from_value(value["config"].clone())
        .map_err(|e| bad(format!("its run.json's config is not a model map's: {e}")))?;
    let origin = format!("{} (the model kept in run.json)", record_path.display());
    let system = System::parse(&r.model.id, &origin, r.model.text.as_bytes())?;
    if system.hash != r.model.hash {
        return Err(bad(format!(
            "the model text kept in run.json has hash {}, not the {} recorded beside it",
            system.hash, r.model.hash
        )));
    }
    let defaults = system.defaults();
    let mut set = Vec::new();
    for (p, default) in system.params.iter().zip(&defaults) {
        let name = &p.quantity.name;
        match r.model.params.get(name) {
            Some(v) if v != default => set.push((name.clone(), *v)),
            Some(_) => {}
            None => {
                return Err(bad(format!(
                    "its run.json gives no value of parameter {name}"
                )))
            }
        }
    }
    let format = if dir.join(TableFormat::Parquet.file_name()).is_file() {
        TableFormat::Parquet
    } else {
        TableFormat::Csv
    };
    let model = ModelSetup {
        system: Arc::new(system),
        set,
    };
    for a in [&r.x, &r.y] {
        model
            .axis(&format!("{}={}:{}:{}", a.name, a.start, a.end, a.count))
            .map_err(|e| bad(format!("its axis {}: {e}", a.name)))?;
    }
    let config = ModelMapConfig {
        x: r.x,
        y: r.y,
        x0: Some(r.x0.clone()),
        times: r.times,
        steps_per_period: r
            .steps_per_period
            .unwrap_or(crate::ensemble::DEFAULT_STEPS_PER_PERIOD),
        dt: r.dt.unwrap_or(DEFAULT_DT),
        event_cap: r.event_cap,
        period_max: r.period_max,
        lyapunov: r.lyapunov,
        precision: r.precision,
        gpu: None,
        figures: Default::default(),
        format,
        overwrite: false,
        out: dir.to_path_buf(),
        model,
    };
    let base = config.model.params()?;
    let outcomes = read_outcomes(dir, &config)?;
    Ok(ModelMapped {
        config,
        outcomes,
        base,
        x0: r.x0,
        backend: value["backend"].as_str().unwrap_or("unknown").to_string(),
        seconds: value["seconds"].as_f64().unwrap_or(f64::NAN),
        rate: value["summary"]["instance_steps_per_second"]
            .as_f64()
            .unwrap_or(f64::NAN),
    })
}

/// The outcomes of a model map's table, each at the cell its indices name.
fn read_outcomes(dir: &Path, config: &ModelMapConfig) -> Result<Vec<ModelOutcome>> {
    let sys = &config.model.system;
    let n = sys.dimension();
    let columns = table_columns(sys, (&config.x.name, &config.y.name), config.lyapunov);
    let path = dir.join(config.format.file_name());
    let bad = |why: String| Error::Conflict(format!("{}: {why}", path.display()));
    let (nx, ny) = (config.x.count, config.y.count);
    let (xs, ys) = (config.x.values(), config.y.values());
    let mut placed: Vec<Option<ModelOutcome>> = vec![None; nx * ny];
    let mut row_number = 0usize;
    let mut place = |cells: &[Cell]| -> std::result::Result<(), String> {
        row_number += 1;
        let real = |i: usize| match cells[i] {
            Cell::Real(v) => v,
            _ => f64::NAN,
        };
        let count = |i: usize| match cells[i] {
            Cell::Count(v) => v,
            _ => 0,
        };
        let (ix, iy) = (count(2) as usize, count(3) as usize);
        if ix >= nx || iy >= ny {
            return Err(format!(
                "row {row_number} names cell ({ix}, {iy}), outside the {nx} by {ny} grid"
            ));
        }
        let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0);
        if !near(real(0), xs[ix]) || !near(real(1), ys[iy]) {
            return Err(format!(
                "row {row_number} has {} = {} and {} = {}, where cell ({ix}, {iy}) of its run.json's grid has {} and {}",
                config.x.name,
                real(0),
                config.y.name,
                real(1),
                xs[ix],
                ys[iy]
            ));
        }
        let k = iy * nx + ix;
        if placed[k].is_some() {
            return Err(format!(
                "row {row_number} is a second row of cell ({ix}, {iy}), so another cell has none"
            ));
        }
        let at = 11;
        placed[k] = Some(ModelOutcome {
            shares: [real(4), real(5), real(6)],
            switches: count(7),
            period: count(8),
            diverged: matches!(cells[9], Cell::Flag(true)),
            end: (0..n).map(|i| real(at + i)).collect(),
            exponents: config
                .lyapunov
                .then(|| (0..n).map(|i| real(at + n + i)).collect()),
        });
        Ok(())
    };
    match config.format {
        TableFormat::Parquet => {
            let table = dataset::read(&path).map_err(|e| bad(e.0))?;
            let kinds: Vec<(&str, Kind)> = columns.iter().map(|(n, k)| (n.as_str(), *k)).collect();
            table.exactly(&kinds).map_err(|e| bad(e.0))?;
            table
                .for_each_row(&kinds, |cells| place(cells).map_err(dataset::ReadError))
                .map_err(|e| bad(e.0))?;
        }
        TableFormat::Csv => {
            let mut reader = csv::Reader::from_path(&path).map_err(|e| bad(e.to_string()))?;
            let header: Vec<String> = reader
                .headers()
                .map_err(|e| bad(e.to_string()))?
                .iter()
                .map(String::from)
                .collect();
            let wanted: Vec<&String> = columns.iter().map(|c| &c.0).collect();
            if header.iter().collect::<Vec<_>>() != wanted {
                return Err(bad(format!(
                    "its columns are {header:?}, not those of its run.json's map ({wanted:?})"
                )));
            }
            for (r, record) in reader.records().enumerate() {
                let record = record.map_err(|e| bad(e.to_string()))?;
                let mut cells = Vec::with_capacity(columns.len());
                for ((name, kind), field) in columns.iter().zip(record.iter()) {
                    let wrong = || {
                        bad(format!(
                            "row {}: its {name} '{field}' is not a {kind:?}",
                            r + 1
                        ))
                    };
                    cells.push(match kind {
                        Kind::Real => Cell::Real(field.parse().map_err(|_| wrong())?),
                        Kind::Count => Cell::Count(field.parse().map_err(|_| wrong())?),
                        Kind::Flag => match field {
                            "0" => Cell::Flag(false),
                            "1" => Cell::Flag(true),
                            _ => return Err(wrong()),
                        },
                        Kind::Text => Cell::Text(field),
                    });
                }
                if cells.len() != columns.len() {
                    return Err(bad(format!("row {} has {} fields", r + 1, cells.len())));
                }
                place(&cells).map_err(bad)?;
            }
        }
    }
    let missing = placed.iter().position(Option::is_none);
    if let Some(k) = missing {
        return Err(bad(format!("cell ({}, {}) has no row", k % nx, k / nx)));
    }
    Ok(placed.into_iter().flatten().collect())
}
