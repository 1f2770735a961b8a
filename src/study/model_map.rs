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

    /// Cell `k`'s row of the table into `out`, in its columns' order: the
    /// two axes, the cell's indices, its share of the window on each side,
    /// its switches, its period, whether it diverged, its regime (named in
    /// `palette`, [`regime_palette`]), the state at the end (named after
    /// the model's states) and its spectrum. The one definition of the
    /// table's rows: [`ModelMapped::columns`] and the explore page's
    /// cells read it.
    pub(crate) fn row_into<'a>(
        &self,
        k: usize,
        palette: &'a [(String, plotters::style::RGBColor)],
        out: &mut Vec<Cell<'a>>,
    ) {
        let c = &self.config;
        let o = &self.outcomes[k];
        let (ix, iy) = (k % c.x.count, k / c.x.count);
        let code = if o.diverged { 8 } else { o.visited() as usize };
        out.clear();
        out.extend([
            Cell::Real(c.x.value(ix)),
            Cell::Real(c.y.value(iy)),
            Cell::Count(ix as u32),
            Cell::Count(iy as u32),
            Cell::Real(o.shares[0]),
            Cell::Real(o.shares[1]),
            Cell::Real(o.shares[2]),
            Cell::Count(o.switches),
            Cell::Count(o.period),
            Cell::Flag(o.diverged),
            Cell::Text(&palette[code].0),
        ]);
        out.extend(o.end.iter().map(|&v| Cell::Real(v)));
        if c.lyapunov {
            let n = self.system().dimension();
            out.extend((0..n).map(|i| Cell::Real(o.exponents.as_ref().map_or(f64::NAN, |l| l[i]))));
        }
    }

    /// The table's column names, in order.
    pub(crate) fn column_names(&self) -> Vec<String> {
        let c = &self.config;
        table_columns(self.system(), (&c.x.name, &c.y.name), c.lyapunov)
            .into_iter()
            .map(|(name, _)| name)
            .collect()
    }

    /// The map's table in memory, column by column, from its rows
    /// ([`ModelMapped::row_into`]); the regime's categories are every
    /// regime of [`regime_palette`].
    pub fn columns(&self) -> Vec<(String, Values)> {
        let c = &self.config;
        let palette = regime_palette(self.system());
        let n = self.outcomes.len();
        let mut values: Vec<Values> =
            table_columns(self.system(), (&c.x.name, &c.y.name), c.lyapunov)
                .iter()
                .map(|(_, kind)| match kind {
                    Kind::Real => Values::Real(Vec::with_capacity(n)),
                    Kind::Count => Values::Count(Vec::with_capacity(n)),
                    Kind::Flag => Values::Flag(Vec::with_capacity(n)),
                    Kind::Text => Values::Text {
                        codes: Vec::with_capacity(n),
                        categories: palette.iter().map(|p| p.0.clone()).collect(),
                    },
                })
                .collect();
        let mut row = Vec::new();
        for k in 0..n {
            self.row_into(k, &palette, &mut row);
            for (column, cell) in values.iter_mut().zip(&row) {
                match (column, *cell) {
                    (Values::Real(v), Cell::Real(x)) => v.push(x),
                    (Values::Count(v), Cell::Count(x)) => v.push(x),
                    (Values::Flag(v), Cell::Flag(x)) => v.push(x),
                    (Values::Text { codes, categories }, Cell::Text(t)) => {
                        let code = categories.iter().position(|c| c == t);
                        codes.push(code.expect("a regime of the palette") as u16)
                    }
                    _ => unreachable!("a row's cells have their columns' kinds"),
                }
            }
        }
        self.column_names().into_iter().zip(values).collect()
    }

    /// The observables drawn as figures: the regime, the share of the
    /// window in sliding, and λ₁ with the spectrum.
    const FIGURES: [&'static str; 3] = ["regime", "sliding", "lyap1"];

    /// The observables the page can show, and their titles: the figures'
    /// first, then every numeric column no figure draws (the shares of the
    /// two sides, the switches, the period, the end state, the other
    /// exponents).
    pub(crate) fn view_names(&self) -> Vec<(String, String)> {
        let figures = Self::FIGURES
            .iter()
            .filter(|&&stem| stem != "lyap1" || self.config.lyapunov)
            .map(|stem| stem.to_string());
        let skip = ["ix", "iy", "share_sliding", "diverged", "regime", "lyap1"];
        let others = self
            .column_names()
            .into_iter()
            .skip(2)
            .filter(|name| !skip.contains(&name.as_str()));
        figures
            .chain(others)
            .map(|stem| {
                let title = self.column_title(&stem);
                (stem, title)
            })
            .collect()
    }

    /// The figures `sweep --model` draws.
    pub(crate) fn figures(&self) -> Vec<ModelView> {
        Self::FIGURES
            .iter()
            .filter_map(|stem| self.view(stem))
            .collect()
    }

    /// Observable `stem` on its colour scale, computed alone: a figure's
    /// ([`ModelMapped::FIGURES`]), or a numeric column's on a continuous
    /// scale over its finite values; none for anything else.
    pub(crate) fn view(&self, stem: &str) -> Option<ModelView> {
        let sys = self.system();
        let title = self.column_title(stem);
        let each = |f: &dyn Fn(&ModelOutcome) -> f64| -> Vec<f64> {
            self.outcomes.iter().map(f).collect()
        };
        let (values, scale) = match stem {
            "regime" => {
                let codes = each(&|o| if o.diverged { 8.0 } else { o.visited() as f64 });
                let scale = HeatScale::Categories(plot::present(&codes, &regime_palette(sys)));
                (codes, scale)
            }
            "sliding" => (
                each(&|o| {
                    if o.diverged {
                        f64::NAN
                    } else {
                        o.shares[Side::Sliding as usize]
                    }
                }),
                HeatScale::Continuous {
                    label: format!("share in {}", sys.regimes.sliding),
                    lo: 0.0,
                    hi: 1.0,
                },
            ),
            "lyap1" if self.config.lyapunov => {
                let lambda1 = each(&|o| {
                    let v = o.exponents.as_ref().map_or(f64::NAN, |l| l[0]);
                    if v.is_finite() {
                        v
                    } else {
                        f64::NAN
                    }
                });
                let limit = lambda1
                    .iter()
                    .filter(|v| v.is_finite())
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                let scale = HeatScale::Diverging {
                    label: "λ₁ (1/time)".into(),
                    limit: if limit > 0.0 { limit } else { 1.0 },
                };
                (lambda1, scale)
            }
            _ => {
                let (names, palette) = (self.column_names(), regime_palette(sys));
                let at = names.iter().position(|n| n == stem)?;
                let mut row = Vec::new();
                let mut values = Vec::with_capacity(self.outcomes.len());
                for k in 0..self.outcomes.len() {
                    self.row_into(k, &palette, &mut row);
                    values.push(match row[at] {
                        Cell::Real(v) => v,
                        Cell::Count(v) => f64::from(v),
                        _ => return None,
                    });
                }
                let finite = values.iter().filter(|v| v.is_finite());
                let lo = finite.clone().fold(f64::INFINITY, |a, &b| a.min(b));
                let hi = finite.fold(f64::NEG_INFINITY, |a, &b| a.max(b));
                let (lo, hi) = match (lo.is_finite(), lo < hi) {
                    (true, true) => (lo, hi),
                    (true, false) => (lo - 0.5, lo + 0.5),
                    _ => (0.0, 1.0),
                };
                let scale = HeatScale::Continuous {
                    label: stem.to_string(),
                    lo,
                    hi,
                };
                (values, scale)
            }
        };
        Some(ModelView {
            stem: stem.to_string(),
            title,
            values,
            scale,
        })
    }

    /// What a column of the table holds, in the model's words.
    fn column_title(&self, name: &str) -> String {
        let sys = self.system();
        let state = name
            .strip_suffix("_end")
            .and_then(|s| sys.state_index(s))
            .map(|i| &sys.states[i].symbol);
        match (name, state) {
            ("regime", _) => "Regime: the sides visited in the window".into(),
            ("sliding", _) => format!("Share of the window in {}", sys.regimes.sliding),
            ("lyap1", _) => "The largest Lyapunov exponent λ₁".into(),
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

    /// The `slidemap sweep` command line that computes this map again.
    pub fn command(&self) -> String {
        self.config.command(&self.x0)
    }

    /// How a command line names the model ([`ModelMapConfig::model_arg`]).
    pub fn model_arg(&self) -> String {
        self.config.model_arg()
    }

    fn record(&self) -> MapRecord {
        self.config.record(&self.base, &self.x0)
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

impl ModelMapConfig {
    /// The `slidemap sweep` command line that computes this map from the
    /// start `x0` (the model by its shipped name, or as a file named after
    /// its id).
    pub fn command(&self, x0: &[f64]) -> String {
        let sys = &self.model.system;
        let axis = |a: &Axis| format!("{}={}:{}:{}", a.name, a.start, a.end, a.count);
        let mut line = format!(
            "slidemap sweep --model {} --x {} --y {} --transient {} --window {}",
            self.model_arg(),
            axis(&self.x),
            axis(&self.y),
            self.times.transient,
            self.times.window
        );
        for (name, value) in &self.model.set {
            line.push_str(&format!(" --set {name}={value}"));
        }
        if self.x0.is_some() {
            let x0: Vec<String> = x0.iter().map(|v| v.to_string()).collect();
            line.push_str(&format!(" --x0 {}", x0.join(",")));
        }
        match sys.clock {
            Clock::Forced { .. } => {
                line.push_str(&format!(" --steps-per-period {}", self.steps_per_period))
            }
            Clock::Autonomous { .. } => line.push_str(&format!(" --dt {}", self.dt)),
        }
        line.push_str(&format!(
            " --period-max {} --precision {}",
            self.period_max,
            self.precision.name()
        ));
        if self.lyapunov {
            line.push_str(" --lyapunov");
        }
        if self.gpu.is_some() {
            line.push_str(" --backend gpu");
        }
        line
    }

    /// How a command line names the model: a shipped model by its name,
    /// any other as a file named after its id.
    pub fn model_arg(&self) -> String {
        let sys = &self.model.system;
        match System::shipped(&sys.id) {
            Some(s) if s.text == sys.text => sys.id.clone(),
            _ => format!("{}.toml", sys.id),
        }
    }

    /// What run.json keeps of these settings, from the parameters `base`
    /// and the start `x0`.
    fn record(&self, base: &[f64], x0: &[f64]) -> MapRecord {
        let forced = matches!(self.model.system.clock, Clock::Forced { .. });
        MapRecord {
            model: self.model.record(base),
            x: self.x.clone(),
            y: self.y.clone(),
            x0: x0.to_vec(),
            times: self.times,
            steps_per_period: forced.then_some(self.steps_per_period),
            dt: (!forced).then_some(self.dt),
            event_cap: self.event_cap,
            period_max: self.period_max,
            lyapunov: self.lyapunov,
            precision: self.precision,
        }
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
    let wanted = config.record(
        &config.model.params()?,
        &config.model.start(config.x0.as_deref())?,
    );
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
