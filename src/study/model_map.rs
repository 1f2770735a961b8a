//! A model file's map: computed into memory ([`compute`]), written as
//! `sweep --model` writes it ([`map`]: tile by tile under a manifest that
//! keeps the model, so that it resumes and shards; then its table as
//! Parquet or CSV, its figures and run.json), finished from a sharded
//! run's tiles ([`merge`]), and read back from such a folder trusting
//! nothing it reads ([`open`]), for the explore page.

use super::model::{
    cell_bytes, plan, plan_cells, regime_palette, ModelMapConfig, ModelMapReport, ModelRecord,
    ModelSetup, Plan, DEFAULT_DT,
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
use crate::io::output::{Command, Found, OutDir, RunInfo, RECORD};
use crate::io::plot::{self, HeatAxis, HeatScale, Heatmap};
use crate::io::table::{write_columns, TableFormat, TableWriter, Values};
use crate::io::tiles::{
    default_tile, AnyManifest, ModelTileConfig, TileConfig, TileError, TileStore, CONFIG_KEY,
};
use crate::study::setup::Times;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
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

/// The regime code of an outcome: its visited sides as a bit set, or 8
/// where it diverged (the indices of [`regime_palette`]).
fn regime_code(o: &ModelOutcome) -> usize {
    if o.diverged {
        8
    } else {
        o.visited() as usize
    }
}

/// Cell `k`'s row of a model map's table, outcome `o`, appended to `out`
/// ([`ModelMapped::row_into`] says what it holds).
fn row_of<'a>(
    c: &ModelMapConfig,
    k: usize,
    o: &ModelOutcome,
    palette: &'a [(String, plotters::style::RGBColor)],
    out: &mut Vec<Cell<'a>>,
) {
    let (ix, iy) = (k % c.x.count, k / c.x.count);
    let code = regime_code(o);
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
        let n = c.model.system.dimension();
        out.extend((0..n).map(|i| Cell::Real(o.exponents.as_ref().map_or(f64::NAN, |l| l[i]))));
    }
}

/// The cell a row of a model map's table names, checked: inside the grid,
/// and its axis values those of that cell.
fn cell_of(config: &ModelMapConfig, cells: &[Cell]) -> std::result::Result<usize, String> {
    let real = |i: usize| match cells[i] {
        Cell::Real(v) => v,
        _ => f64::NAN,
    };
    let count = |i: usize| match cells[i] {
        Cell::Count(v) => v as usize,
        _ => usize::MAX,
    };
    let (nx, ny) = (config.x.count, config.y.count);
    let (ix, iy) = (count(2), count(3));
    if ix >= nx || iy >= ny {
        return Err(format!(
            "names cell ({ix}, {iy}), outside the {nx} by {ny} grid"
        ));
    }
    let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0);
    let (xv, yv) = (config.x.value(ix), config.y.value(iy));
    if !near(real(0), xv) || !near(real(1), yv) {
        return Err(format!(
            "has {} = {} and {} = {}, where cell ({ix}, {iy}) of the grid has {xv} and {yv}",
            config.x.name,
            real(0),
            config.y.name,
            real(1),
        ));
    }
    Ok(iy * nx + ix)
}

/// The outcome a row of a model map's table holds (its cell checked by
/// [`cell_of`]).
fn outcome_of(config: &ModelMapConfig, cells: &[Cell]) -> ModelOutcome {
    let n = config.model.system.dimension();
    let real = |i: usize| match cells[i] {
        Cell::Real(v) => v,
        _ => f64::NAN,
    };
    let count = |i: usize| match cells[i] {
        Cell::Count(v) => v,
        _ => 0,
    };
    let at = 11;
    ModelOutcome {
        shares: [real(4), real(5), real(6)],
        switches: count(7),
        period: count(8),
        diverged: matches!(cells[9], Cell::Flag(true)),
        end: (0..n).map(|i| real(at + i)).collect(),
        exponents: config
            .lyapunov
            .then(|| (0..n).map(|i| real(at + n + i)).collect()),
    }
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

    /// The regime code of each cell ([`regime_code`]).
    fn regime_codes(&self) -> Vec<f64> {
        self.outcomes
            .iter()
            .map(|o| regime_code(o) as f64)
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
        out.clear();
        row_of(&self.config, k, &self.outcomes[k], palette, out);
    }

    /// The table's column names, in order.
    pub(crate) fn column_names(&self) -> Vec<String> {
        let c = &self.config;
        crate::io::table::model_map_columns(self.system(), (&c.x.name, &c.y.name), c.lyapunov)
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
            crate::io::table::model_map_columns(self.system(), (&c.x.name, &c.y.name), c.lyapunov)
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
                let codes = each(&|o| regime_code(o) as f64);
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
                let scale = crate::study::map::lyapunov_scale(&lambda1, "1/time");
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
    /// the model's symbols and units, its key as wide as `siblings` (the
    /// legends of the map's figures, [`plot::legend_names`]) need.
    pub(crate) fn heatmap(&self, view: ModelView, siblings: &[String]) -> Heatmap {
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
            siblings: siblings.to_vec(),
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

/// Runs a model map and writes it, tile by tile into its output folder as
/// the paper's sweep does: a manifest that holds everything that
/// determines the numbers (the model's text and hash among them), then
/// each finished tile as a part, so that a rerun resumes and shards share
/// one folder; a whole-map run (no shard) then writes the table, the
/// regime and sliding figures (λ₁ with the spectrum) and run.json. A
/// folder of another model, or of other settings, is refused by name
/// unless `overwrite`.
pub fn map(config: &ModelMapConfig, progress: &dyn Progress) -> Result<ModelMapReport> {
    let shard = config.shard.filter(|s| s.count > 1);
    let found = OutDir::check(&config.out, Command::ModelSweep)?;
    let sys = config.model.system.clone();
    // A whole map is planned, and held, whole; a shard plans only its own
    // tiles' cells (below), so that a map larger than memory runs in shards.
    let whole = crate::core::size::instances("`x` by `y`", &[config.x.count, config.y.count])?;
    let Plan { job, base, x0 } = match shard {
        None => {
            crate::core::size::results_fit("`x` by `y`", whole, cell_bytes(&sys))?;
            plan(config, &sys)?
        }
        Some(_) => plan_cells(config, &sys, 0, |i| i)?,
    };
    let steps = job.transient_steps + job.window_steps;
    let tiles = ModelTileConfig {
        record: serde_json::to_value(config.record(&base, &x0)).expect("a record serialises"),
        backend: if config.gpu.is_some() { "wgpu" } else { "cpu" }.into(),
        version: VERSION.into(),
        tile: config.tile.unwrap_or_else(|| {
            default_tile(config.x.count, config.y.count, steps, config.gpu.is_some())
        }),
    };
    if let Some(s) = shard {
        s.fits(&tiles.tiling(), cell_bytes(&sys))?;
    }
    // A map written whole, before model maps had tiles: replaced as
    // before (its own settings, or `overwrite`).
    if let Found::Own {
        record: Some(r),
        manifest: None,
        ..
    } = &found
    {
        if !config.overwrite {
            keeps_another(config)?;
        }
        // Only regular files its run.json lists go; anything else (another
        // file, a link, a folder where a listed file was) is the user's.
        let listed: Vec<PathBuf> = r.files.iter().map(PathBuf::from).collect();
        let others: Vec<String> = std::fs::read_dir(&config.out)
            .map_err(|e| Error::Conflict(format!("{} cannot be read: {e}", config.out.display())))?
            .flatten()
            .map(|e| PathBuf::from(e.file_name()))
            .filter(|name| {
                let regular = matches!(
                    crate::io::disk::Entry::at(&config.out.join(name)),
                    crate::io::disk::Entry::File { .. }
                );
                !regular || (name != Path::new(RECORD) && !listed.contains(name))
            })
            .map(|name| name.display().to_string())
            .collect();
        if !others.is_empty() {
            return Err(Error::Conflict(format!(
                "{} holds a model map written whole by an earlier slidemap, and entries that are not the regular files its run.json lists ({}); nothing in it was changed: move them out, or choose another output folder",
                config.out.display(),
                others.join(", ")
            )));
        }
        for f in listed.into_iter().chain([PathBuf::from(RECORD)]) {
            let path = config.out.join(f);
            if matches!(
                crate::io::disk::Entry::at(&path),
                crate::io::disk::Entry::File { .. }
            ) {
                std::fs::remove_file(&path).map_err(|e| {
                    Error::Conflict(format!("{} cannot be removed: {e}", path.display()))
                })?;
            }
        }
    }
    let (mut out, found) = OutDir::in_place(&config.out, Command::ModelSweep, shard.is_none())?;
    let manifest = match found {
        Found::Own {
            manifest: Some(m), ..
        } => match *m {
            AnyManifest::Model(m) => Some(*m),
            AnyManifest::Paper(_) => None,
        },
        _ => None,
    };
    if let Some(m) = manifest.as_ref().filter(|_| !config.overwrite) {
        let theirs = &m.config.record["model"];
        if theirs["hash"] != tiles.record["model"]["hash"] {
            return Err(Error::Conflict(format!(
                "{} holds the map of the model '{}' (hash {}), not of '{}' (hash {}); nothing in it was changed: a resume or a shard must be of the folder's model; give another --out, or --overwrite to replace it",
                config.out.display(),
                theirs["id"].as_str().unwrap_or("?"),
                theirs["hash"].as_str().unwrap_or("?"),
                sys.id,
                sys.hash
            )));
        }
    }
    let mut store = TileStore::open(out.path(), &tiles, Vec::new(), manifest, config.overwrite)?;
    if shard.is_none() {
        store.clear_partials();
    }
    let tiling = store.tiling();
    let (owned, todo) = store.owned(shard)?;
    let cells: usize = todo.iter().map(|&t| tiling.cells(t).len()).sum();
    // A shard's job: the cells of the tiles it has to do, tile after tile.
    let job = match shard {
        None => job,
        Some(_) => {
            let mine: Vec<usize> = todo.iter().flat_map(|&t| tiling.cells(t)).collect();
            plan_cells(config, &sys, mine.len(), |i| mine[i])?.job
        }
    };
    let palette = regime_palette(&sys);
    let started = Instant::now();
    progress.begin("integrating", steps * cells as u64);
    let backend = match &config.gpu {
        Some(_) => format!("wgpu-{}", config.precision.name()),
        None => format!("cpu-{}", config.precision.name()),
    };
    let computed = (|| -> Result<()> {
        // Where the tile's cells are in the job: the next ones of a
        // shard's, the tile's own in a whole map's.
        let mut next = 0;
        for &t in &todo {
            let mut here = tiling.cells(t);
            if shard.is_some() {
                here = (next..next + here.len()).collect();
                next += here.len();
            }
            let part = job.subset(&here);
            let within = Within(progress);
            let outcomes = match &config.gpu {
                Some(g) => g.run_model(&part, &within)?,
                None => part.run(&within)?,
            };
            store
                .write_rows(t, |k, i, row| {
                    row_of(config, k, &outcomes[i], &palette, row)
                })
                .map_err(TileError::resumable)?;
        }
        Ok(())
    })();
    progress.end();
    computed?;
    let seconds = started.elapsed().as_secs_f64();
    let rate = (steps * cells as u64) as f64 / seconds.max(1e-9);
    let mut report = ModelMapReport {
        out: config.out.display().to_string(),
        instances: cells,
        regimes: BTreeMap::new(),
        diverged: 0,
        backend: backend.clone(),
        seconds,
        instance_steps_per_second: rate,
        tiles: tiling.count(),
        computed: todo.len(),
        skipped: owned.len() - todo.len(),
        shard,
        table_files: 1,
    };
    if shard.is_some() {
        // A shard's part of the map is its tiles; merge writes the rest.
        return Ok(report);
    }
    let m = ModelMapped {
        config: config.clone(),
        outcomes: Vec::new(),
        base,
        x0,
        backend,
        seconds,
        rate,
    };
    let done = m.finish(&mut store, crate::io::table::FILE_ROWS, progress)?;
    out.wrote(done.files);
    report.table_files = done.table_files;
    report.instances = done.instances;
    report.regimes = done.regimes;
    report.diverged = done.diverged;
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

/// A progress that hears a tile's instance-steps as part of the whole
/// map's stage (the ensemble begins and ends a stage per run).
struct Within<'a>(&'a dyn Progress);

impl Progress for Within<'_> {
    fn advance(&self, done: u64) {
        self.0.advance(done)
    }
    fn note(&self, line: &str) {
        self.0.note(line)
    }
    fn cancelled(&self) -> bool {
        self.0.cancelled()
    }
}

/// What finishing a model map's folder wrote and counted.
struct Finished {
    files: Vec<String>,
    table_files: usize,
    instances: usize,
    regimes: BTreeMap<String, usize>,
    diverged: usize,
}

impl ModelMapped {
    /// Writes the finished map into its tiled folder from its parts, one
    /// band of tiles in memory at a time ([`TileStore::in_grid_order`]):
    /// the table, then the figures, drawn from at most as many cells as
    /// they have pixels ([`plot::Picked`]); each file listed in the
    /// manifest before it is written (so that `overwrite` finds it).
    /// Refuses a folder with a missing tile before reading any, and leaves
    /// the folder as it was where a part turns out corrupt or of another
    /// model (the manifest lists the table, and the table is renamed into
    /// place, once every part is read). `self`
    /// holds the map's settings; the outcomes it holds are not read.
    fn finish(
        &self,
        store: &mut TileStore<ModelTileConfig>,
        file_rows: u64,
        progress: &dyn Progress,
    ) -> Result<Finished> {
        let c = &self.config;
        let format = c.format;
        store.all_there()?;
        let dir = store.dir().to_path_buf();
        let sys = self.system();
        let palette = regime_palette(sys);
        let columns = crate::io::table::model_map_columns(sys, (&c.x.name, &c.y.name), c.lyapunov);
        let kinds: Vec<(&str, Kind)> = columns.iter().map(|(n, k)| (n.as_str(), *k)).collect();
        let cells = (c.x.count * c.y.count) as u64;
        let mut table = TableWriter::create(
            &dir.join(format.file_name()),
            format,
            (&kinds, &self.metadata()),
            cells,
            file_rows,
        )?;
        let picked = plot::Picked::new(c.x.count, c.y.count, &c.figures);
        let mut drawn = ModelMapped {
            outcomes: Vec::new(),
            ..self.clone()
        };
        let mut done = Finished {
            files: vec![format.file_name().to_string()],
            table_files: 1,
            instances: 0,
            regimes: BTreeMap::new(),
            diverged: 0,
        };
        let mut row = Vec::new();
        let blank = ModelOutcome {
            shares: [0.0; 3],
            switches: 0,
            period: 0,
            diverged: false,
            end: Vec::new(),
            exponents: None,
        };
        let tiling = store.tiling();
        progress.begin("reading tiles", (tiling.nx * tiling.ny) as u64);
        let read = store.in_grid_order(
            blank,
            progress,
            |t| read_tile(store, c, t),
            |k, o| {
                row.clear();
                row_of(c, k, o, &palette, &mut row);
                table.row(&row)?;
                done.instances += 1;
                done.diverged += usize::from(o.diverged);
                *done
                    .regimes
                    .entry(palette[regime_code(o)].0.clone())
                    .or_insert(0) += 1;
                if picked.holds(k) {
                    drawn.outcomes.push(o.clone());
                }
                Ok(())
            },
        );
        progress.end();
        read?;
        // Every part was read: the folder is changed only now.
        store.note_files(&[format.file_name().into(), RECORD.into()])?;
        done.table_files = table.save()?;
        let views = drawn.figures();
        let siblings = plot::legend_names(views.iter().map(|v| &v.scale));
        for view in views {
            let stem = dir.join(&view.stem);
            let figure = picked.heatmap(drawn.heatmap(view, &siblings));
            done.files.extend(plot::save(&stem, &c.figures, figure)?);
        }
        store.note_files(&done.files)?;
        Ok(done)
    }
}

/// Tile `t`'s outcomes, in its cells' order, trusting nothing in its part:
/// a part of another model or settings is refused, saying which, and so
/// is a row that is not of the cell its place in the tile is.
fn read_tile(
    store: &TileStore<ModelTileConfig>,
    config: &ModelMapConfig,
    t: usize,
) -> Result<Vec<ModelOutcome>> {
    let tiling = store.tiling();
    let sys = &config.model.system;
    let other = |meta: &BTreeMap<String, String>| -> Option<String> {
        let theirs: ModelTileConfig = serde_json::from_str(meta.get(CONFIG_KEY)?).ok()?;
        let model = &theirs.record["model"];
        let (id, hash) = (model["id"].as_str()?, model["hash"].as_str()?);
        Some(if hash != sys.hash {
            format!(
                "a tile of the model '{id}' (hash {hash}), not of this map's model '{}' (hash {})",
                sys.id, sys.hash
            )
        } else {
            "a tile of this model with other settings".to_string()
        })
    };
    let mut outcomes = Vec::new();
    store.read_rows(t, None, other, |k, cells| {
        if cell_of(config, cells)? != k {
            return Err(format!(
                "it is not of the cell ({}, {}) its place in the tile is",
                k % tiling.nx,
                k / tiling.nx
            ));
        }
        outcomes.push(outcome_of(config, cells));
        Ok(())
    })?;
    Ok(outcomes)
}

/// Finishes a sharded model map's folder `dir`: checks that every tile is
/// there under one configuration, of one model, trusting nothing it reads,
/// then writes the table, the figures and run.json. `model`, where given,
/// must be the model the parts are of.
pub fn merge(
    dir: &Path,
    model: Option<&System>,
    (format, file_rows): (TableFormat, u64),
    figures: &crate::io::style::FigureStyle,
    progress: &dyn Progress,
) -> Result<ModelMapReport> {
    let started = Instant::now();
    let mut store = TileStore::<ModelTileConfig>::load_as(dir)?;
    let tiles = store.config().clone();
    let r: MapRecord = serde_json::from_value(tiles.record.clone())
        .map_err(|e| Error::Conflict(format!("{}: its manifest's record: {e}", dir.display())))?;
    if let Some(m) = model {
        if m.hash != r.model.hash {
            return Err(Error::Conflict(format!(
                "{}: its parts are of the model '{}' (hash {}), not of --model '{}' (hash {}); nothing was merged",
                dir.display(),
                r.model.id,
                r.model.hash,
                m.id,
                m.hash
            )));
        }
    }
    let origin = format!("{} (the model kept in manifest.json)", dir.display());
    let mut config = config_of(r, dir, &origin, format)?;
    config.figures = *figures;
    let (mut out, _) = OutDir::in_place(dir, Command::ModelMerge, true)?;
    let base = config.model.params()?;
    let x0 = config.x0.clone().unwrap_or_default();
    // As the run whole names it (`cpu-f32`, `wgpu-f64`).
    let backend = format!("{}-{}", tiles.backend, config.precision.name());
    let mut m = ModelMapped {
        config,
        outcomes: Vec::new(),
        base,
        x0,
        backend,
        seconds: 0.0,
        rate: f64::NAN,
    };
    let done = m.finish(&mut store, file_rows, progress)?;
    let seconds = started.elapsed().as_secs_f64();
    m.seconds = seconds;
    out.wrote(done.files);
    let report = ModelMapReport {
        out: dir.display().to_string(),
        instances: done.instances,
        table_files: done.table_files,
        regimes: done.regimes,
        diverged: done.diverged,
        backend: m.backend.clone(),
        seconds,
        instance_steps_per_second: f64::NAN,
        tiles: store.tiling().count(),
        computed: 0,
        skipped: store.tiling().count(),
        shard: None,
    };
    RunInfo {
        version: VERSION,
        config: m.record(),
        backend: m.backend.clone(),
        adapter: None,
        seconds,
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
    let mut map = settings(dir)?;
    map.outcomes = read_outcomes(dir, &map.config)?;
    Ok(map)
}

/// The settings of folder `dir`'s model map, read as [`open`] reads them,
/// without its outcomes: for a reader that reads the rows itself, a part
/// at a time, and checks that each is of its cell (Python's
/// `open_map(path, chunks=...)`). Its map.parquet's footer must count as
/// many rows as the grid has cells.
pub fn open_layout(dir: &Path) -> Result<ModelMapped> {
    let map = settings(dir)?;
    let path = dir.join(TableFormat::Parquet.file_name());
    let (_, rows) = dataset::footer(&path).map_err(|why| Error::Read {
        path: path.display().to_string(),
        why,
    })?;
    let (nx, ny) = (map.config.x.count, map.config.y.count);
    let cells = nx as u64 * ny as u64;
    if rows != cells {
        return Err(Error::Conflict(format!(
            "{}: {rows} rows, where its {nx} by {ny} grid has {cells} cells",
            path.display()
        )));
    }
    Ok(map)
}

/// The settings of folder `dir`'s model map, from its run.json, and the
/// table's format ([`open`]).
fn settings(dir: &Path) -> Result<ModelMapped> {
    let bad = |why: String| Error::Conflict(format!("{}: {why}", dir.display()));
    let record_path = dir.join(RECORD);
    let text = crate::io::disk::read_capped(&record_path, 16 << 20)
        .map_err(|e| bad(format!("its run.json cannot be read: {e}")))?;
    let value: serde_json::Value =
        serde_json::from_slice(&text).map_err(|e| bad(format!("its run.json is not JSON: {e}")))?;
    if value["command"] != "model-sweep" && value["command"] != "model-merge" {
        return Err(bad(format!(
            "it holds no model map (its run.json is of command {})",
            value["command"]
        )));
    }
    let r: MapRecord = serde_json::from_value(value["config"].clone())
        .map_err(|e| bad(format!("its run.json's config is not a model map's: {e}")))?;
    let origin = format!("{} (the model kept in run.json)", record_path.display());
    let format = if dir.join(TableFormat::Parquet.file_name()).exists() {
        TableFormat::Parquet
    } else {
        TableFormat::Csv
    };
    let x0 = r.x0.clone();
    let config = config_of(r, dir, &origin, format)?;
    let base = config.model.params()?;
    Ok(ModelMapped {
        config,
        outcomes: Vec::new(),
        base,
        x0,
        backend: value["backend"].as_str().unwrap_or("unknown").to_string(),
        seconds: value["seconds"].as_f64().unwrap_or(f64::NAN),
        rate: value["summary"]["instance_steps_per_second"]
            .as_f64()
            .unwrap_or(f64::NAN),
    })
}

/// A model map's settings from what its run.json (or manifest) keeps: the
/// model from the text kept there (`origin` says where), checked against
/// its hash, its parameters and axes checked as a command line's.
fn config_of(
    r: MapRecord,
    dir: &Path,
    origin: &str,
    format: TableFormat,
) -> Result<ModelMapConfig> {
    let bad = |why: String| Error::Conflict(format!("{}: {why}", dir.display()));
    let system = System::parse(&r.model.id, origin, r.model.text.as_bytes())?;
    if system.hash != r.model.hash {
        return Err(bad(format!(
            "the model text kept in {origin} has hash {}, not the {} recorded beside it",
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
            None => return Err(bad(format!("{origin} gives no value of parameter {name}"))),
        }
    }
    let model = ModelSetup {
        system: Arc::new(system),
        set,
    };
    for a in [&r.x, &r.y] {
        model
            .axis(&format!("{}={}:{}:{}", a.name, a.start, a.end, a.count))
            .map_err(|e| bad(format!("its axis {}: {e}", a.name)))?;
    }
    Ok(ModelMapConfig {
        x: r.x,
        y: r.y,
        x0: Some(r.x0),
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
        tile: None,
        shard: None,
        out: dir.to_path_buf(),
        model,
    })
}

/// The outcomes of a model map's table, each at the cell its indices name.
fn read_outcomes(dir: &Path, config: &ModelMapConfig) -> Result<Vec<ModelOutcome>> {
    let sys = &config.model.system;
    let columns =
        crate::io::table::model_map_columns(sys, (&config.x.name, &config.y.name), config.lyapunov);
    let path = dir.join(config.format.file_name());
    let bad = |why: String| Error::Conflict(format!("{}: {why}", path.display()));
    let (nx, ny) = (config.x.count, config.y.count);
    let mut placed: Vec<Option<ModelOutcome>> = vec![None; nx * ny];
    let mut row_number = 0usize;
    let mut place = |cells: &[Cell]| -> std::result::Result<(), String> {
        row_number += 1;
        let k = cell_of(config, cells).map_err(|why| format!("row {row_number} {why}"))?;
        if placed[k].is_some() {
            return Err(format!(
                "row {row_number} is a second row of cell ({}, {}), so another cell has none",
                k % nx,
                k / nx
            ));
        }
        placed[k] = Some(outcome_of(config, cells));
        Ok(())
    };
    if let Some(why) = crate::io::table::dataset_refusal(&path) {
        return Err(bad(why));
    }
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
