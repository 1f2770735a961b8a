//! The studies of a model file: a 2-D map over any two of its parameters
//! or initial states on the CPU ensemble (a table named after the model's
//! quantities, a regime map in its own words, a map of the sliding share,
//! and run.json with the model's text and hash), and a reference trace of
//! one instance (its samples, its switches and a time history).

use crate::core::grid::Axis;
use crate::core::progress::Progress;
use crate::core::system::{Clock, Quantity, Scratch, Side, System};
use crate::ensemble::gpu::GpuContext;
use crate::ensemble::model::{ModelJob, ModelOutcome, PERIOD_SEARCH_MAX};
use crate::ensemble::Precision;
use crate::error::{Error, Result};
use crate::io::export::{num, Table, VERSION};
use crate::io::output::{Command, OutDir, RunInfo};
use crate::io::plot::{self, Panel, TimeHistory};
use crate::io::style::{self, FigureStyle};
use crate::reference::system::{SystemRecord, SystemRun};
use crate::study::bench::PeakShare;
use crate::study::setup::Times;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// Default time step of an autonomous model's ensemble, in its time units.
pub const DEFAULT_DT: f64 = crate::study::defaults::DT;

/// The reference's relative tolerance in a model's bifurcation diagram.
pub const BIFURCATION_RTOL: f64 = crate::study::defaults::RTOL;

/// What a model file and its settings say, as records keep it.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct ModelRecord {
    pub id: String,
    pub name: String,
    pub hash: String,
    pub text: String,
    /// Every parameter's value, in the model's order.
    pub params: BTreeMap<String, f64>,
}

/// A model with its settings applied and checked.
#[derive(Debug, Clone)]
pub struct ModelSetup {
    pub system: Arc<System>,
    /// (name, value) settings over the model's defaults.
    pub set: Vec<(String, f64)>,
}

impl ModelSetup {
    /// The model's defaults with every setting applied and checked.
    pub fn params(&self) -> Result<Vec<f64>> {
        let sys = &self.system;
        let mut p = sys.defaults();
        for (name, value) in &self.set {
            let Some(k) = sys.param_index(name) else {
                return Err(Error::Conflict(format!(
                    "`set {name}`: the model '{}' has no parameter '{name}' (its parameters: {})",
                    sys.id,
                    self.names()
                )));
            };
            sys.check(k, *value).map_err(Error::Conflict)?;
            p[k] = *value;
        }
        Ok(p)
    }

    /// The model's parameters' names, as messages list them.
    pub fn names(&self) -> String {
        let names: Vec<&str> = self
            .system
            .params
            .iter()
            .map(|p| p.quantity.name.as_str())
            .collect();
        names.join(", ")
    }

    /// What an axis may sweep: a parameter, or a state's start (`x1_0`).
    pub fn axis(&self, text: &str) -> Result<Axis> {
        let sys = &self.system;
        Axis::parse_with(text, |n| self.target(n).is_some()).map_err(|e| match e {
            crate::core::parse::ParseError::UnknownAxis(name) => {
                let states: Vec<String> = sys.states.iter().map(|q| format!("{}_0", q.name)).collect();
                Error::Conflict(format!(
                    "unknown axis '{name}' of the model '{}' (expected a parameter, {}, or an initial state, {})",
                    sys.id,
                    self.names(),
                    states.join(", ")
                ))
            }
            e => e.into(),
        })
    }

    /// The start state: `x0` checked to have one value a state, or the
    /// model's own.
    pub fn start(&self, x0: Option<&[f64]>) -> Result<Vec<f64>> {
        let sys = &self.system;
        let Some(x0) = x0 else {
            return Ok(sys.start.clone());
        };
        if x0.len() != sys.dimension() {
            return Err(Error::setting(
                "x0",
                format!("{x0:?}"),
                format!(
                    "has {} values; the model has {} states",
                    x0.len(),
                    sys.dimension()
                ),
            ));
        }
        Ok(x0.to_vec())
    }

    /// The index of the parameter a 1-D study's axis sweeps, its ends
    /// checked.
    pub fn param_axis(&self, axis: &Axis) -> Result<usize> {
        let sys = &self.system;
        let Some(Target::Param(k)) = self.target(&axis.name) else {
            return Err(Error::Conflict(format!(
                "`param` '{}' must be a parameter of the model '{}'",
                axis.name, sys.id
            )));
        };
        for v in [axis.start, axis.end] {
            sys.check(k, v).map_err(Error::Conflict)?;
        }
        Ok(k)
    }

    /// The reference run of a 1-D study at parameter `k` = `v`
    /// ([`ModelSetup::reference_with`]).
    fn reference_at(
        &self,
        base: &[f64],
        (k, v): (usize, f64),
        x0: &[f64],
        times: Times,
        rtol: f64,
        name: &str,
    ) -> Result<SystemRecord> {
        let mut p = base.to_vec();
        p[k] = v;
        self.reference_with(p, x0, times, rtol, || format!("{name} = {v}"))
    }

    /// The reference run of a 1-D study's point at parameters `p` from
    /// `x0`: a forced model's transient and window rounded to whole
    /// periods (the window at least one), an autonomous one's as given;
    /// `at` names the point in a failure.
    pub(crate) fn reference_with(
        &self,
        p: Vec<f64>,
        x0: &[f64],
        times: Times,
        rtol: f64,
        at: impl Fn() -> String,
    ) -> Result<SystemRecord> {
        let sys = &self.system;
        let mut scratch = Scratch::new();
        let (t_window, t_end) = match sys.period(&p, &mut scratch) {
            Some(period) => {
                let whole = |t: f64| (t / period).round().max(0.0) * period;
                let w = whole(times.transient);
                (w, w + whole(times.window).max(period))
            }
            None => (times.transient, times.transient + times.window),
        };
        let mut run = SystemRun::new(sys, p, t_window, t_end)?;
        run.x0 = x0.to_vec();
        run.solver.rtol = rtol;
        run.integrate()
            .map_err(|source| Error::ReferenceAt { at: at(), source })
    }

    /// Where an axis name points: a parameter, or a state's start.
    fn target(&self, name: &str) -> Option<Target> {
        if let Some(k) = self.system.param_index(name) {
            return Some(Target::Param(k));
        }
        let state = name.strip_suffix("_0")?;
        self.system.state_index(state).map(Target::Start)
    }

    pub(super) fn record(&self, params: &[f64]) -> ModelRecord {
        let sys = &self.system;
        ModelRecord {
            id: sys.id.clone(),
            name: sys.name.clone(),
            hash: sys.hash.clone(),
            text: sys.text.clone(),
            params: sys
                .params
                .iter()
                .map(|p| p.quantity.name.clone())
                .zip(params.iter().copied())
                .collect(),
        }
    }

    /// The axis label of a quantity: its symbol, and its unit in
    /// parentheses where it has one.
    pub(crate) fn label(&self, name: &str) -> String {
        let sys = &self.system;
        let (q, start) = match self.target(name) {
            Some(Target::Param(k)) => (&sys.params[k].quantity, false),
            Some(Target::Start(i)) => (&sys.states[i], true),
            None => return name.to_string(),
        };
        if start {
            Quantity {
                symbol: format!("{}(0)", q.symbol),
                ..q.clone()
            }
            .label()
        } else {
            q.label()
        }
    }
}

/// Where an axis points: a parameter, or a state's start, by index.
#[derive(Debug, Clone, Copy)]
pub enum Target {
    Param(usize),
    Start(usize),
}

/// What a map of a model file is asked to do.
#[derive(Clone)]
pub struct ModelMapConfig {
    pub model: ModelSetup,
    pub x: Axis,
    pub y: Axis,
    /// The initial state, unless an axis sweeps it (the model's start if
    /// `None`).
    pub x0: Option<Vec<f64>>,
    /// The transient and the window, in time units.
    pub times: Times,
    /// A forced model's fixed steps per period.
    pub steps_per_period: u32,
    /// An autonomous model's fixed step, in its time units.
    pub dt: f64,
    pub event_cap: u32,
    /// The longest period looked for among the section points.
    pub period_max: u32,
    /// Whether to measure each cell's Lyapunov spectrum (the CPU ensemble).
    pub lyapunov: bool,
    pub precision: Precision,
    /// The GPU to run on, or the CPU ensemble if `None`.
    pub gpu: Option<Arc<GpuContext>>,
    pub figures: FigureStyle,
    /// The table's format (map.parquet or map.csv).
    pub format: crate::io::table::TableFormat,
    /// Whether to replace a map of another model or other settings in `out`.
    pub overwrite: bool,
    /// Tile width and height (default: about 2^30 instance-steps a tile).
    pub tile: Option<[usize; 2]>,
    /// Run only this shard's tiles (the map is then made by `merge`).
    pub shard: Option<crate::io::tiles::Shard>,
    pub out: PathBuf,
}

impl std::fmt::Debug for ModelMapConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelMapConfig")
            .field("model", &self.model.system.id)
            .field("set", &self.model.set)
            .field("x", &self.x)
            .field("y", &self.y)
            .field("times", &self.times)
            .field("lyapunov", &self.lyapunov)
            .field("precision", &self.precision)
            .field("gpu", &self.gpu.as_ref().map(|g| g.describe()))
            .finish_non_exhaustive()
    }
}

/// What a model map did.
#[derive(Debug, Clone, Serialize)]
pub struct ModelMapReport {
    pub out: String,
    pub instances: usize,
    /// How many cells each regime (the sides visited in the window) has.
    pub regimes: BTreeMap<String, usize>,
    pub diverged: usize,
    pub backend: String,
    pub seconds: f64,
    pub instance_steps_per_second: f64,
    /// The map's tiles, those this run computed, and those already done.
    pub tiles: usize,
    pub computed: usize,
    pub skipped: usize,
    /// The shard this run was, if one.
    pub shard: Option<crate::io::tiles::Shard>,
    /// How many files the table is: more than one where it is a Parquet
    /// dataset's part files; unsaid where it is one (or not written).
    #[serde(skip_serializing_if = "crate::study::sweep::is_one")]
    pub table_files: usize,
}

/// The regime of a cell: which sides its window visited, in the model's
/// words ("slip forward + stick"), or "diverged".
pub(super) fn regime_name(system: &System, visited: u8) -> String {
    let words: Vec<&str> = Side::ALL
        .iter()
        .filter(|s| visited & (1 << (**s as usize)) != 0)
        .map(|&s| system.regimes.of(s))
        .collect();
    if words.is_empty() {
        "none".into()
    } else {
        words.join(" + ")
    }
}

/// The colours of the seven regimes (bit sets of sides) and of "diverged".
pub(crate) fn regime_palette(system: &System) -> Vec<(String, plotters::style::RGBColor)> {
    use style::palette::{BLACK, BLUE, GREEN, GREY, ORANGE, PURPLE, SKY_BLUE, VERMILION, YELLOW};
    let colours = [
        GREY, SKY_BLUE, ORANGE, GREEN, BLUE, PURPLE, YELLOW, VERMILION,
    ];
    let mut palette: Vec<(String, plotters::style::RGBColor)> = (0..8u8)
        .map(|v| (regime_name(system, v), colours[v as usize]))
        .collect();
    palette[0].0 = "none".into();
    palette.push(("diverged".into(), BLACK));
    palette
}

/// The colour the regime figure gives each of `categories` (regime
/// names of `system`), as `#rrggbb`; none where one is not a regime.
pub fn regime_colours(system: &System, categories: &[String]) -> Option<Vec<String>> {
    let palette = regime_palette(system);
    categories
        .iter()
        .map(|c| {
            let (_, colour) = palette.iter().find(|(n, _)| n == c)?;
            Some(style::hex(*colour))
        })
        .collect()
}

/// A map's instances, steps and horizon, checked, before any work.
pub(super) struct Plan<'a> {
    pub job: ModelJob<'a>,
    pub base: Vec<f64>,
    pub x0: Vec<f64>,
}

impl ModelMapConfig {
    /// What the two axes sweep, checked: two different names of the
    /// model, each parameter's ends within its bounds.
    pub fn check_axes(&self) -> Result<[Target; 2]> {
        let sys = &self.model.system;
        let target = |a: &Axis| {
            self.model.target(&a.name).ok_or_else(|| {
                Error::Conflict(format!(
                    "unknown axis '{}' of the model '{}'",
                    a.name, sys.id
                ))
            })
        };
        let targets = [target(&self.x)?, target(&self.y)?];
        if self.x.name == self.y.name {
            return Err(Error::Conflict(format!(
                "--x and --y both sweep '{}'",
                self.x.name
            )));
        }
        for (axis, target) in [&self.x, &self.y].iter().zip(&targets) {
            if let Target::Param(k) = target {
                for v in [axis.start, axis.end] {
                    sys.check(*k, v).map_err(Error::Conflict)?;
                }
            }
        }
        Ok(targets)
    }
}

/// The job of every cell of the map (x fastest), with the base parameters
/// and the initial state.
pub(super) fn plan<'a>(config: &ModelMapConfig, sys: &'a System) -> Result<Plan<'a>> {
    let cells = crate::core::size::instances("`x` by `y`", &[config.x.count, config.y.count])?;
    plan_cells(config, sys, cells as usize, |i| i)
}

/// The bytes a planned cell takes (its parameters and start) and its
/// outcome, for the memory checks of a map or a shard of one.
pub(super) fn cell_bytes(sys: &System) -> usize {
    let real = std::mem::size_of::<f64>();
    let row = std::mem::size_of::<Vec<f64>>();
    std::mem::size_of::<crate::ensemble::model::ModelOutcome>()
        + 3 * row
        + (sys.params.len() + 2 * sys.dimension() + 1) * real
}

/// [`plan`] for `count` cells alone, the i-th of them grid cell `cell(i)`
/// (x fastest): what a shard plans, which holds only its own tiles.
pub(super) fn plan_cells<'a>(
    config: &ModelMapConfig,
    sys: &'a System,
    count: usize,
    cell: impl Fn(usize) -> usize,
) -> Result<Plan<'a>> {
    let base = config.model.params()?;
    let targets = config.check_axes()?;
    let x0 = config.model.start(config.x0.as_deref())?;
    let (xs, ys) = (config.x.values(), config.y.values());
    let mut params = Vec::with_capacity(count);
    let mut starts = Vec::with_capacity(count);
    for k in (0..count).map(&cell) {
        let (xv, yv) = (xs[k % xs.len()], ys[k / xs.len()]);
        let (mut p, mut s) = (base.clone(), x0.clone());
        for (target, v) in targets.iter().zip([xv, yv]) {
            match *target {
                Target::Param(k) => p[k] = v,
                Target::Start(i) => s[i] = v,
            }
        }
        params.push(p);
        starts.push(s);
    }
    let mut scratch = Scratch::new();
    let (steps, transient_steps, window_steps, strobe_every) = match sys.clock {
        Clock::Forced { .. } => {
            if config.steps_per_period < 4 {
                return Err(Error::setting(
                    "steps_per_period",
                    config.steps_per_period,
                    "must be at least 4",
                ));
            }
            // Every instance runs the same whole number of periods: those
            // of the base parameters' period (as the paper's maps do).
            let period = sys.period(&base, &mut scratch).unwrap_or(1.0);
            let periods = |t: f64| (t / period).round().max(0.0) as u64;
            let n = config.steps_per_period as u64;
            let steps: Vec<f64> = params
                .iter()
                .map(|p| sys.period(p, &mut scratch).unwrap_or(period) / n as f64)
                .collect();
            (
                steps,
                periods(config.times.transient) * n,
                periods(config.times.window).max(1) * n,
                n,
            )
        }
        Clock::Autonomous { .. } => {
            if !(config.dt.is_finite() && config.dt > 0.0) {
                return Err(Error::setting("dt", config.dt, "must be a number > 0"));
            }
            let count = |t: f64| (t / config.dt).round().max(0.0) as u64;
            (
                vec![config.dt; params.len()],
                count(config.times.transient),
                count(config.times.window).max(1),
                0,
            )
        }
    };
    for (i, s) in steps.iter().enumerate() {
        if !(s.is_finite() && *s > 0.0) {
            let i = cell(i);
            return Err(Error::Conflict(format!(
                "the period of the model '{}' is {} at cell {i}; it must be a number > 0",
                sys.id,
                s * config.steps_per_period as f64
            )));
        }
    }
    // Each instance's steps, counted in 32 bits; how many instances there
    // are is the grid's to check (against memory, by the map's size checks).
    crate::core::size::steps(transient_steps + window_steps, 1)?;
    if !(1..=PERIOD_SEARCH_MAX).contains(&config.period_max) {
        return Err(Error::setting(
            "period_max",
            config.period_max,
            format!("must be from 1 to {PERIOD_SEARCH_MAX}"),
        ));
    }
    let job = ModelJob {
        system: sys,
        params,
        x0: starts,
        steps,
        transient_steps,
        window_steps,
        strobe_every,
        event_cap: config.event_cap,
        period_max: config.period_max,
        lyapunov: config.lyapunov,
        precision: config.precision,
    };
    Ok(Plan { job, base, x0 })
}

/// The limits a model file's CPU ensemble must keep against its reference,
/// on the largest difference of a cell's three side shares. Set from what
/// the ensemble measured on the four shipped models at their tests' grids
/// (at most 1.1e-4 in f32, 4.8e-5 in f64), with a margin for models and
/// grids the tests do not see.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModelTolerance {
    pub median_share: f64,
    pub p95_share: f64,
    /// The least fraction of cells whose regime (the sides visited) agrees.
    pub regime_agreement: f64,
}

pub const MODEL_TOLERANCE: ModelTolerance = ModelTolerance {
    median_share: 1e-3,
    p95_share: 1e-2,
    regime_agreement: 0.9,
};

/// One precision of the ensemble against the reference.
#[derive(Debug, Clone, Serialize)]
pub struct ModelComparison {
    pub label: String,
    pub median_share: f64,
    pub p95_share: f64,
    pub max_share: f64,
    pub regime_agreement: f64,
}

/// What a model's validation found.
#[derive(Debug, Clone, Serialize)]
pub struct ModelValidateReport {
    pub out: String,
    pub instances: usize,
    pub comparisons: Vec<ModelComparison>,
    pub tolerance: ModelTolerance,
    pub passed: bool,
    pub failures: Vec<String>,
    pub reference_seconds: f64,
}

/// The CPU ensemble in f32 and f64 against the reference integrator (at
/// `rtol`), cell by cell over the grid of `config` (its precision is not
/// used), with `instances.csv` and run.json in its folder.
pub fn validate(
    config: &ModelMapConfig,
    rtol: f64,
    progress: &dyn Progress,
) -> Result<ModelValidateReport> {
    use rayon::prelude::*;
    let sys = config.model.system.clone();
    OutDir::check(&config.out, Command::ModelValidate)?;
    let Plan { job, base, x0 } = plan(config, &sys)?;
    let count = job.params.len();
    let started = Instant::now();
    progress.begin("reference", count as u64);
    let reference: Vec<SystemRecord> = (0..count)
        .into_par_iter()
        .map(|i| {
            let step = job.steps[i];
            let t_window = job.transient_steps as f64 * step;
            let t_end = (job.transient_steps + job.window_steps) as f64 * step;
            let mut run = SystemRun::new(&sys, job.params[i].clone(), t_window, t_end)?;
            run.x0 = job.x0[i].clone();
            run.solver.rtol = rtol;
            let r = run.integrate().map_err(|source| Error::ReferenceAt {
                at: format!(
                    "cell {i} ({}, {})",
                    config.x.value(i % config.x.count),
                    config.y.value(i / config.x.count)
                ),
                source,
            });
            progress.advance(1);
            r
        })
        .collect::<Result<_>>()?;
    progress.end();
    let reference_seconds = started.elapsed().as_secs_f64();
    let visited = |shares: &[f64; 3]| {
        shares
            .iter()
            .enumerate()
            .filter(|(_, &s)| s > 0.0)
            .fold(0u8, |m, (k, _)| m | 1 << k)
    };
    let mut comparisons = Vec::new();
    let mut failures = Vec::new();
    let mut columns: Vec<Vec<ModelOutcome>> = Vec::new();
    for precision in [Precision::F32, Precision::F64] {
        let mut j = job.clone();
        j.precision = precision;
        let got = j.run(progress)?;
        let mut far: Vec<f64> = got
            .iter()
            .zip(&reference)
            .map(|(g, r)| {
                g.shares
                    .iter()
                    .zip(&r.shares)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            })
            .collect();
        let agree = got
            .iter()
            .zip(&reference)
            .filter(|(g, r)| !g.diverged && g.visited() == visited(&r.shares))
            .count() as f64
            / count as f64;
        far.sort_by(f64::total_cmp);
        let at = |q: f64| far[((far.len() - 1) as f64 * q).round() as usize];
        let c = ModelComparison {
            label: format!("cpu-{}", precision.name()),
            median_share: at(0.5),
            p95_share: at(0.95),
            max_share: *far.last().expect("a grid has cells"),
            regime_agreement: agree,
        };
        let t = MODEL_TOLERANCE;
        for (what, value, limit, above) in [
            (
                "median share difference",
                c.median_share,
                t.median_share,
                false,
            ),
            ("p95 share difference", c.p95_share, t.p95_share, false),
            (
                "regime agreement",
                c.regime_agreement,
                t.regime_agreement,
                true,
            ),
        ] {
            let bad = if above { value < limit } else { value > limit };
            if bad {
                failures.push(format!(
                    "{}: {what} {value:.3e} (limit {limit:.1e})",
                    c.label
                ));
            }
        }
        comparisons.push(c);
        columns.push(got);
    }
    let out = OutDir::create(&config.out, Command::ModelValidate)?;
    let mut header: Vec<String> = vec![config.x.name.clone(), config.y.name.clone()];
    for who in ["reference", "cpu_f32", "cpu_f64"] {
        for side in ["minus", "plus", "sliding"] {
            header.push(format!("{who}_{side}"));
        }
    }
    let refs: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = Table::create(&out.path().join("instances.csv"), &refs)?;
    for i in 0..count {
        let mut row = vec![
            num(config.x.value(i % config.x.count)),
            num(config.y.value(i / config.x.count)),
        ];
        row.extend(reference[i].shares.iter().map(|v| num(*v)));
        for col in &columns {
            row.extend(col[i].shares.iter().map(|v| num(*v)));
        }
        table.row(&row)?;
    }
    table.save()?;
    let report = ModelValidateReport {
        out: config.out.display().to_string(),
        instances: count,
        comparisons,
        tolerance: MODEL_TOLERANCE,
        passed: failures.is_empty(),
        failures,
        reference_seconds,
    };
    #[derive(Serialize)]
    struct ValidateRecord {
        model: ModelRecord,
        x: Axis,
        y: Axis,
        x0: Vec<f64>,
        times: Times,
        rtol: f64,
    }
    RunInfo {
        version: VERSION,
        config: ValidateRecord {
            model: config.model.record(&base),
            x: config.x.clone(),
            y: config.y.clone(),
            x0,
            times: config.times,
            rtol,
        },
        backend: "cpu".into(),
        adapter: None,
        seconds: started.elapsed().as_secs_f64(),
    }
    .save(out, &report)?;
    Ok(report)
}

/// One backend's time on a model's workload.
#[derive(Debug, Clone, Serialize)]
pub struct ModelBenchRow {
    pub backend: String,
    pub device: String,
    /// The kernel's compilation (wgpu), timed apart.
    pub pipeline_seconds: f64,
    pub seconds: f64,
    pub instance_steps_per_second: f64,
    /// The CPU time of the run, all threads, and the rate per CPU-second
    /// (a GPU's kernel compile, inside the run, is in it).
    pub cpu_seconds: f64,
    pub instance_steps_per_cpu_second: f64,
    /// On the CPU without the spectrum: the share of one core's FMA peak.
    #[serde(flatten)]
    pub peak: Option<PeakShare>,
}

/// What a model's bench measured.
#[derive(Debug, Clone, Serialize)]
pub struct ModelBenchReport {
    pub out: String,
    pub instances: usize,
    pub instance_steps: u64,
    pub rows: Vec<ModelBenchRow>,
}

/// Times a model's map (the grid of `config`, its precision not used) on
/// the CPU ensemble in f32 and f64, and on `gpu` in both precisions where
/// it has them, one after the other; run.json keeps the table.
pub fn bench(
    config: &ModelMapConfig,
    cpu: bool,
    progress: &dyn Progress,
) -> Result<ModelBenchReport> {
    let sys = config.model.system.clone();
    OutDir::check(&config.out, Command::ModelBench)?;
    let Plan { job, base, .. } = plan(config, &sys)?;
    let steps = job.params.len() as u64 * (job.transient_steps + job.window_steps);
    let mut rows = Vec::new();
    let mut compiles = Vec::new();
    let mut time = |backend: String,
                    device: String,
                    run: &dyn Fn(&ModelJob) -> Result<f64>,
                    precision: Precision|
     -> Result<()> {
        let mut j = job.clone();
        j.precision = precision;
        let started = crate::io::process::Stopwatch::start();
        let pipeline_seconds = run(&j)?;
        let (wall, cpu_seconds) = started.elapsed();
        let seconds = wall - pipeline_seconds;
        let per_cpu_second = steps as f64 / cpu_seconds.max(1e-9);
        let peak = (backend.starts_with("cpu") && !job.lyapunov)
            .then(|| PeakShare::of(&sys, precision, per_cpu_second))
            .flatten();
        rows.push(ModelBenchRow {
            backend: if job.lyapunov {
                format!("{backend}+lyap")
            } else {
                backend
            },
            device,
            pipeline_seconds,
            seconds,
            instance_steps_per_second: steps as f64 / seconds.max(1e-9),
            cpu_seconds,
            instance_steps_per_cpu_second: per_cpu_second,
            peak,
        });
        Ok(())
    };
    for precision in [Precision::F32, Precision::F64] {
        if cpu {
            // The compile (or the cached library's load) timed apart, as a
            // GPU's pipeline is.
            let began = Instant::now();
            let tapes = job.compile();
            let compile = began.elapsed().as_secs_f64();
            let device = format!(
                "native CPU, {} threads, {tapes}",
                rayon::current_num_threads()
            );
            time(
                format!("cpu-{}", precision.name()),
                device,
                &|j| j.run(progress).map(|_| 0.0).map_err(Error::from),
                precision,
            )?;
            compiles.push((format!("cpu-{}", precision.name()), compile));
        }
        if let Some(g) = &config.gpu {
            if precision == Precision::F64 && !g.supports_f64 {
                continue;
            }
            let run = |j: &ModelJob| -> Result<f64> {
                let before = g.pipeline_seconds.lock().map(|s| *s).unwrap_or(0.0);
                g.run_model(j, progress)?;
                let after = g.pipeline_seconds.lock().map(|s| *s).unwrap_or(0.0);
                Ok(after - before)
            };
            time(
                format!("wgpu-{}", precision.name()),
                g.describe(),
                &run,
                precision,
            )?;
        }
    }
    for (backend, compile) in compiles {
        if let Some(row) = rows.iter_mut().find(|r| r.backend.starts_with(&backend)) {
            row.pipeline_seconds = compile;
        }
    }
    let out = OutDir::create(&config.out, Command::ModelBench)?;
    let report = ModelBenchReport {
        out: config.out.display().to_string(),
        instances: job.params.len(),
        instance_steps: steps,
        rows,
    };
    #[derive(Serialize)]
    struct BenchRecord<'a> {
        model: ModelRecord,
        x: &'a Axis,
        y: &'a Axis,
        times: Times,
    }
    RunInfo {
        version: VERSION,
        config: BenchRecord {
            model: config.model.record(&base),
            x: &config.x,
            y: &config.y,
            times: config.times,
        },
        backend: "all".into(),
        adapter: config.gpu.as_ref().map(|g| g.describe()),
        seconds: report
            .rows
            .iter()
            .map(|r| r.seconds + r.pipeline_seconds)
            .sum(),
    }
    .save(out, &report)?;
    Ok(report)
}

/// What a model's boundary search is asked to do: along one parameter,
/// or over a map of two.
#[derive(Debug, Clone)]
pub struct ModelBoundaryConfig {
    pub model: ModelSetup,
    /// The parameter searched along (x on a map).
    pub param: Axis,
    /// On a map, the second parameter (y): every row is searched along
    /// `param` and every column along it.
    pub y: Option<Axis>,
    pub x0: Option<Vec<f64>>,
    pub times: Times,
    pub rtol: f64,
    pub tol: f64,
    pub out: PathBuf,
}

/// One located change of regime.
#[derive(Debug, Clone, Serialize)]
pub struct ModelBoundary {
    /// The bracket: below `lo` the regime is `from`, above `hi` it is `to`.
    pub lo: f64,
    pub hi: f64,
    pub from: String,
    pub to: String,
    /// On a map: the parameter the bracket runs along, and the other's
    /// value there.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub along: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at: Option<f64>,
}

/// What a model's boundary search found.
#[derive(Debug, Clone, Serialize)]
pub struct ModelBoundaryReport {
    pub out: String,
    pub boundaries: Vec<ModelBoundary>,
    pub reference_runs: usize,
    pub seconds: f64,
}

/// The sides a reference run's window visited, as a bit set.
fn visited_by(r: &SystemRecord) -> u8 {
    r.shares
        .iter()
        .enumerate()
        .filter(|(_, &s)| s > 0.0)
        .fold(0u8, |m, (i, _)| m | 1 << i)
}

/// Every change of regime along a line, from its `coarse` regimes at
/// `values`: each bracket bisected with `regime` to its first change down
/// to `tol`; where the regime found there is not the bracket's far end,
/// the rest of the bracket is searched again, so that a regime narrower
/// than the coarse grid between two others is found too. As (lo, hi,
/// from, to).
fn bisect_line(
    values: &[f64],
    coarse: &[u8],
    tol: f64,
    regime: &(dyn Fn(f64) -> Result<u8> + Sync),
) -> Result<Vec<(f64, f64, u8, u8)>> {
    let mut found = Vec::new();
    for i in (1..values.len()).filter(|&i| coarse[i] != coarse[i - 1]) {
        let (mut start, mut from) = (values[i - 1], coarse[i - 1]);
        let (end, last) = (values[i], coarse[i]);
        loop {
            let (mut lo, mut hi, mut to) = (start, end, last);
            while (hi - lo).abs() > tol {
                let mid = 0.5 * (lo + hi);
                if mid == lo || mid == hi {
                    break;
                }
                let r = regime(mid)?;
                if r == from {
                    lo = mid;
                } else {
                    (hi, to) = (mid, r);
                }
            }
            found.push((lo, hi, from, to));
            if to == last || hi == end {
                break;
            }
            (start, from) = (hi, to);
        }
    }
    Ok(found)
}

/// Runs a model's boundary search: along one parameter, the reference at
/// each value, then every change of regime bisected; on a map (`y`), the
/// reference at every cell, then every row searched along x and every
/// column along y. Writes boundary.csv (lo, hi, from, to; on a map the two
/// parameters at the bracket's middle first, and the one it runs along)
/// and run.json.
pub fn boundary(
    config: &ModelBoundaryConfig,
    progress: &dyn Progress,
) -> Result<ModelBoundaryReport> {
    use rayon::prelude::*;
    let sys = config.model.system.clone();
    let base = config.model.params()?;
    let kx = config.model.param_axis(&config.param)?;
    let ky = config
        .y
        .as_ref()
        .map(|y| config.model.param_axis(y))
        .transpose()?;
    if ky == Some(kx) {
        return Err(Error::Conflict(format!(
            "--param and --y both sweep '{}'",
            config.param.name
        )));
    }
    if !(config.tol.is_finite() && config.tol > 0.0) {
        return Err(Error::setting("tol", config.tol, "must be a number > 0"));
    }
    let x0 = config.model.start(config.x0.as_deref())?;
    OutDir::check(&config.out, Command::ModelBoundary)?;
    let started = Instant::now();
    let runs = std::sync::atomic::AtomicUsize::new(0);
    // The regime at parameter k = v from `base`: the sides the reference's
    // window visits.
    let regime = |base: &[f64], k: usize, name: &str, v: f64| -> Result<u8> {
        let r = config
            .model
            .reference_at(base, (k, v), &x0, config.times, config.rtol, name)?;
        runs.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Ok(visited_by(&r))
    };
    let xs = config.param.values();
    let ys = config.y.as_ref().map_or(vec![f64::NAN], |y| y.values());
    // The base of row j: y's parameter set to its value.
    let row_base = |j: usize| -> Vec<f64> {
        let mut b = base.clone();
        if let Some(ky) = ky {
            b[ky] = ys[j];
        }
        b
    };
    let cells: Vec<(usize, usize)> = (0..ys.len())
        .flat_map(|j| (0..xs.len()).map(move |i| (i, j)))
        .collect();
    progress.begin("reference", cells.len() as u64);
    let coarse: Vec<u8> = cells
        .par_iter()
        .map(|&(i, j)| {
            let r = regime(&row_base(j), kx, &config.param.name, xs[i]);
            progress.advance(1);
            r
        })
        .collect::<Result<_>>()?;
    progress.end();
    let at = |i: usize, j: usize| coarse[j * xs.len() + i];
    // Each line: (along x or y, its index, its values and coarse regimes).
    let mut lines: Vec<(bool, usize)> = (0..ys.len()).map(|j| (true, j)).collect();
    if ky.is_some() {
        lines.extend((0..xs.len()).map(|i| (false, i)));
    }
    progress.begin("bisecting", lines.len() as u64);
    let found: Vec<Vec<ModelBoundary>> = lines
        .par_iter()
        .map(|&(along_x, index)| {
            let (values, line, k, name, other) = if along_x {
                let line: Vec<u8> = (0..xs.len()).map(|i| at(i, index)).collect();
                (&xs, line, kx, &config.param.name, ys[index])
            } else {
                let y = config.y.as_ref().expect("a map has y");
                let line: Vec<u8> = (0..ys.len()).map(|j| at(index, j)).collect();
                (&ys, line, ky.expect("a map has y"), &y.name, xs[index])
            };
            let mut b = base.clone();
            match (along_x, ky) {
                (true, Some(ky)) => b[ky] = other,
                (false, _) => b[kx] = other,
                _ => {}
            }
            let search = |v: f64| regime(&b, k, name, v);
            let found = bisect_line(values, &line, config.tol, &search)?;
            progress.advance(1);
            Ok(found
                .into_iter()
                .map(|(lo, hi, from, to)| ModelBoundary {
                    lo,
                    hi,
                    from: regime_name(&sys, from),
                    to: regime_name(&sys, to),
                    along: ky.map(|_| name.clone()),
                    at: ky.map(|_| other),
                })
                .collect())
        })
        .collect::<Result<_>>()?;
    let boundaries: Vec<ModelBoundary> = found.into_iter().flatten().collect();
    progress.end();
    let seconds = started.elapsed().as_secs_f64();
    let out = OutDir::create(&config.out, Command::ModelBoundary)?;
    let path = out.path().join("boundary.csv");
    match &config.y {
        None => {
            let mut table = Table::create(&path, &["lo", "hi", "from", "to"])?;
            for b in &boundaries {
                table.row([num(b.lo), num(b.hi), b.from.clone(), b.to.clone()])?;
            }
            table.save()?;
        }
        Some(y) => {
            // The two parameters at the bracket's middle, so that the
            // explore page draws the points over a map of this plane.
            let header = [
                config.param.name.as_str(),
                y.name.as_str(),
                "along",
                "lo",
                "hi",
                "from",
                "to",
            ];
            let mut table = Table::create(&path, &header)?;
            for b in &boundaries {
                let mid = 0.5 * (b.lo + b.hi);
                let along = b.along.clone().unwrap_or_default();
                let other = b.at.unwrap_or(f64::NAN);
                let (xv, yv) = if along == config.param.name {
                    (mid, other)
                } else {
                    (other, mid)
                };
                table.row([
                    num(xv),
                    num(yv),
                    along,
                    num(b.lo),
                    num(b.hi),
                    b.from.clone(),
                    b.to.clone(),
                ])?;
            }
            table.save()?;
        }
    }
    let report = ModelBoundaryReport {
        out: config.out.display().to_string(),
        boundaries,
        reference_runs: runs.into_inner(),
        seconds,
    };
    #[derive(Serialize)]
    struct BoundaryRecord<'a> {
        model: ModelRecord,
        param: &'a Axis,
        #[serde(skip_serializing_if = "Option::is_none")]
        y: Option<&'a Axis>,
        x0: Vec<f64>,
        times: Times,
        rtol: f64,
        tol: f64,
    }
    RunInfo::of_reference(
        BoundaryRecord {
            model: config.model.record(&base),
            param: &config.param,
            y: config.y.as_ref(),
            x0,
            times: config.times,
            rtol: config.rtol,
            tol: config.tol,
        },
        seconds,
    )
    .save(out, &report)?;
    Ok(report)
}

/// What a model's bifurcation diagram is asked to do: the reference run
/// at each value of one parameter, its section points over the window
/// (x(kT) of a forced model, the upward crossings of an autonomous one's
/// section) plotted against the parameter.
#[derive(Debug, Clone)]
pub struct ModelBifurcationConfig {
    pub model: ModelSetup,
    pub param: Axis,
    pub x0: Option<Vec<f64>>,
    /// The transient and the window, in time units (a forced model's
    /// rounded to whole periods).
    pub times: Times,
    pub rtol: f64,
    pub figures: FigureStyle,
    pub out: PathBuf,
}

/// What a model's bifurcation diagram did.
#[derive(Debug, Clone, Serialize)]
pub struct ModelBifurcationReport {
    pub out: String,
    pub values: usize,
    pub points: usize,
    pub seconds: f64,
}

/// Runs a model's bifurcation diagram: bifurcation.csv (the parameter,
/// then each section point's t, states and side), bifurcation.png (one
/// panel a state) and run.json.
pub fn bifurcation(
    config: &ModelBifurcationConfig,
    progress: &dyn Progress,
) -> Result<ModelBifurcationReport> {
    use rayon::prelude::*;
    let sys = config.model.system.clone();
    let base = config.model.params()?;
    let k = config.model.param_axis(&config.param)?;
    let x0 = config.model.start(config.x0.as_deref())?;
    OutDir::check(&config.out, Command::ModelBifurcation)?;
    let values = config.param.values();
    let started = Instant::now();
    progress.begin("reference", values.len() as u64);
    let records: Vec<SystemRecord> = values
        .par_iter()
        .map(|&v| {
            let r = config.model.reference_at(
                &base,
                (k, v),
                &x0,
                config.times,
                config.rtol,
                &config.param.name,
            );
            progress.advance(1);
            r
        })
        .collect::<Result<_>>()?;
    progress.end();
    let seconds = started.elapsed().as_secs_f64();
    let out = OutDir::create(&config.out, Command::ModelBifurcation)?;
    let work = out.path().to_path_buf();
    let mut header = vec![config.param.name.clone(), "t".into()];
    header.extend(sys.states.iter().map(|q| q.name.clone()));
    header.push("side".into());
    let refs: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = Table::create(&work.join("bifurcation.csv"), &refs)?;
    let mut points = 0;
    for (v, r) in values.iter().zip(&records) {
        for pt in &r.sections {
            let mut row = vec![num(*v), num(pt.t)];
            row.extend(pt.x.iter().map(|x| num(*x)));
            row.push(side_name(pt.side).into());
            table.row(&row)?;
            points += 1;
        }
    }
    table.save()?;
    let panels: Vec<Panel> = sys
        .states
        .iter()
        .enumerate()
        .map(|(i, q)| Panel {
            y_label: q.label(),
            series: vec![(
                q.symbol.clone(),
                style::palette::BLUE,
                values
                    .iter()
                    .zip(&records)
                    .flat_map(|(v, r)| r.sections.iter().map(move |pt| (*v, pt.x[i])))
                    .collect(),
            )],
            level: None,
            dots: true,
        })
        .collect();
    let section = match sys.clock {
        Clock::Forced { .. } => "stroboscopic points x(kT)",
        Clock::Autonomous { .. } => "Poincaré section points",
    };
    let figure = TimeHistory {
        title: format!("{}: {section} over the window", sys.name),
        subtitle: format!(
            "reference (rtol {:e}), {} values",
            config.rtol,
            values.len()
        ),
        t_range: (
            config.param.start.min(config.param.end),
            config.param.start.max(config.param.end),
        ),
        t_label: config.model.label(&config.param.name),
        shaded: Vec::new(),
        shaded_name: String::new(),
        panels,
    };
    plot::save(&work.join("bifurcation"), &config.figures, figure)?;
    let report = ModelBifurcationReport {
        out: config.out.display().to_string(),
        values: values.len(),
        points,
        seconds,
    };
    #[derive(Serialize)]
    struct BifurcationRecord {
        model: ModelRecord,
        param: Axis,
        x0: Vec<f64>,
        times: Times,
        rtol: f64,
    }
    RunInfo::of_reference(
        BifurcationRecord {
            model: config.model.record(&base),
            param: config.param.clone(),
            x0,
            times: config.times,
            rtol: config.rtol,
        },
        seconds,
    )
    .save(out, &report)?;
    Ok(report)
}

/// What a reference trace of a model file is asked to do.
#[derive(Debug, Clone)]
pub struct ModelTraceConfig {
    pub model: ModelSetup,
    pub x0: Option<Vec<f64>>,
    /// The run's length, in time units; the figure shows its last `shown`.
    pub t_end: f64,
    /// Where its window starts: the shares and exponents are measured
    /// from here to `t_end`.
    pub t_window: f64,
    pub shown: f64,
    /// Samples per time unit in trace.csv.
    pub samples: f64,
    pub rtol: f64,
    pub atol: f64,
    /// Whether to carry the tangent basis and give the Lyapunov spectrum.
    pub lyapunov: bool,
    pub figures: FigureStyle,
    pub out: PathBuf,
}

/// What a model trace did.
#[derive(Debug, Clone, Serialize)]
pub struct ModelTraceReport {
    pub out: String,
    pub switches: usize,
    /// The share of the window on each side, by the model's words.
    pub shares: BTreeMap<String, f64>,
    pub end: Vec<f64>,
    /// The Lyapunov exponents over the run, largest first (with
    /// `lyapunov`); −∞ for a direction a sliding entry removed.
    pub exponents: Option<Vec<f64>>,
    pub seconds: f64,
}

/// Runs a model's reference trace.
pub fn trace(config: &ModelTraceConfig, progress: &dyn Progress) -> Result<ModelTraceReport> {
    let sys = config.model.system.clone();
    let params = config.model.params()?;
    if !(config.t_end.is_finite() && config.t_end > 0.0) {
        return Err(Error::setting(
            "t_end",
            config.t_end,
            "must be a number > 0",
        ));
    }
    if !(config.samples.is_finite() && config.samples > 0.0) {
        return Err(Error::setting(
            "samples",
            config.samples,
            "must be a number > 0",
        ));
    }
    OutDir::check(&config.out, Command::ModelTrace)?;
    if !(config.t_window >= 0.0 && config.t_window < config.t_end) {
        return Err(Error::setting(
            "transient",
            config.t_window,
            format!(
                "must be at least 0 and less than the run's end {}",
                config.t_end
            ),
        ));
    }
    let mut run = SystemRun::new(&sys, params.clone(), config.t_window, config.t_end)?;
    run.x0 = config.model.start(config.x0.as_deref())?;
    run.solver.rtol = config.rtol;
    run.solver.atol = config.atol;
    run.lyapunov = config.lyapunov;
    run.dt_out = Some(1.0 / config.samples);
    crate::core::size::steps((config.t_end * config.samples) as u64, 1)?;
    progress.begin("reference", 1);
    let started = Instant::now();
    let record = run.integrate()?;
    let seconds = started.elapsed().as_secs_f64();
    progress.advance(1);
    progress.end();
    let out = OutDir::create(&config.out, Command::ModelTrace)?;
    let work = out.path().to_path_buf();
    write_samples(&work.join("trace.csv"), &sys, &record)?;
    write_switches(&work.join("switches.csv"), &sys, &record)?;
    let from = (config.t_end - config.shown).max(0.0);
    let figure = time_history(&sys, &params, &record, (from, config.t_end), config.rtol);
    plot::save(&work.join("trace"), &config.figures, figure)?;
    if let Some(phase) = phase_portrait(&sys, &record, from) {
        plot::save(&work.join("phase"), &config.figures, phase)?;
    }
    let report = ModelTraceReport {
        out: config.out.display().to_string(),
        switches: record.switches.len(),
        shares: Side::ALL
            .iter()
            .map(|&s| (sys.regimes.of(s).to_string(), record.shares[s as usize]))
            .collect(),
        end: record.end.x.clone(),
        exponents: record.exponents.clone(),
        seconds,
    };
    #[derive(Serialize)]
    struct TraceRecord {
        model: ModelRecord,
        x0: Vec<f64>,
        t_window: f64,
        t_end: f64,
        rtol: f64,
        atol: f64,
        lyapunov: bool,
    }
    RunInfo::of_reference(
        TraceRecord {
            model: config.model.record(&params),
            x0: run.x0.clone(),
            t_window: config.t_window,
            t_end: config.t_end,
            rtol: config.rtol,
            atol: config.atol,
            lyapunov: config.lyapunov,
        },
        seconds,
    )
    .save(out, &report)?;
    Ok(report)
}

/// A reference run's time history: each state, and h with Σ at zero, over
/// `from` to `t_end`, the slides shaded.
pub(crate) fn time_history(
    sys: &System,
    params: &[f64],
    record: &SystemRecord,
    (from, t_end): (f64, f64),
    rtol: f64,
) -> TimeHistory {
    let shown: Vec<_> = record.samples.iter().filter(|s| s.t >= from).collect();
    let colours = [
        style::palette::BLUE,
        style::palette::VERMILION,
        style::palette::GREEN,
        style::palette::ORANGE,
        style::palette::PURPLE,
        style::palette::SKY_BLUE,
    ];
    let mut panels: Vec<Panel> = sys
        .states
        .iter()
        .enumerate()
        .map(|(i, q)| Panel {
            y_label: q.label(),
            series: vec![(
                q.symbol.clone(),
                colours[i % colours.len()],
                shown.iter().map(|s| (s.t, s.x[i])).collect(),
            )],
            level: None,
            dots: false,
        })
        .collect();
    let mut scratch = Scratch::new();
    panels.push(Panel {
        y_label: "h".into(),
        series: vec![(
            "h (Σ at 0)".into(),
            style::palette::VERMILION,
            shown
                .iter()
                .map(|s| (s.t, sys.switching(s.t, &s.x, params, &mut scratch)[0]))
                .collect(),
        )],
        level: Some(("Σ".into(), 0.0)),
        dots: false,
    });
    let mut shaded = Vec::new();
    let mut entered =
        (record.end.side == Side::Sliding && record.switches.is_empty()).then_some(0.0);
    for s in &record.switches {
        if s.to == Side::Sliding {
            entered = Some(s.t);
        } else if s.from == Side::Sliding {
            shaded.push((entered.take().unwrap_or(0.0).max(from), s.t));
        }
    }
    if let Some(t) = entered {
        shaded.push((t.max(from), t_end));
    }
    shaded.retain(|(a, b)| b > a);
    let figure = TimeHistory {
        title: format!(
            "{}: the last {} time units",
            sys.name,
            style::tick(t_end - from)
        ),
        subtitle: format!(
            "reference (rtol {:e}); shaded: {}",
            rtol, sys.regimes.sliding
        ),
        t_range: (from, t_end),
        t_label: "t".into(),
        shaded,
        shaded_name: sys.regimes.sliding.clone(),
        panels,
    };
    figure
}

pub(crate) fn side_name(s: Side) -> &'static str {
    match s {
        Side::Minus => "minus",
        Side::Plus => "plus",
        Side::Sliding => "sliding",
    }
}

fn write_samples(path: &std::path::Path, sys: &System, record: &SystemRecord) -> Result<()> {
    let mut header = vec!["t".to_string()];
    header.extend(sys.states.iter().map(|q| q.name.clone()));
    header.push("side".into());
    let refs: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = Table::create(path, &refs)?;
    for s in &record.samples {
        let mut row = vec![num(s.t)];
        row.extend(s.x.iter().map(|v| num(*v)));
        row.push(side_name(s.side).into());
        table.row(&row)?;
    }
    table.save()?;
    Ok(())
}

fn write_switches(path: &std::path::Path, sys: &System, record: &SystemRecord) -> Result<()> {
    let mut header = vec!["t".to_string(), "from".into(), "to".into()];
    header.extend(sys.states.iter().map(|q| q.name.clone()));
    let refs: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = Table::create(path, &refs)?;
    for s in &record.switches {
        let mut row = vec![num(s.t), side_name(s.from).into(), side_name(s.to).into()];
        row.extend(s.x.iter().map(|v| num(*v)));
        table.row(&row)?;
    }
    table.save()?;
    Ok(())
}

/// A model run's phase portrait in its first two states: the orbit from
/// `from` on, in runs of one side in that side's colour, and its section
/// points (x(kT) of a forced model, the section's upward crossings of an
/// autonomous one). None for a model of one state.
pub(crate) fn phase_portrait(
    sys: &System,
    record: &SystemRecord,
    from: f64,
) -> Option<PhasePortrait> {
    if sys.dimension() < 2 {
        return None;
    }
    let sides = [Side::Minus, Side::Plus, Side::Sliding];
    let colours = [
        style::palette::BLUE,
        style::palette::ORANGE,
        style::palette::VERMILION,
    ];
    let names = ["blue", "orange", "vermilion"];
    let words: Vec<String> = sides
        .iter()
        .zip(names)
        .map(|(&s, c)| format!("{c}: {}", sys.regimes.of(s)))
        .collect();
    Some(PhasePortrait {
        title: format!("{}: phase portrait and section points", sys.name),
        subtitle: format!(
            "{}; dots: the section points of the window",
            words.join(", ")
        ),
        labels: (sys.states[0].label(), sys.states[1].label()),
        orbit: record
            .samples
            .iter()
            .filter(|s| s.t >= from)
            .map(|s| (s.x[0], s.x[1], colours[s.side as usize]))
            .collect(),
        section: record
            .sections
            .iter()
            .filter(|p| p.t >= from)
            .map(|p| (p.x[0], p.x[1]))
            .collect(),
    })
}

/// See [`phase_portrait`].
pub(crate) struct PhasePortrait {
    title: String,
    subtitle: String,
    labels: (String, String),
    orbit: Vec<(f64, f64, plotters::style::RGBColor)>,
    section: Vec<(f64, f64)>,
}

impl plot::Figure for PhasePortrait {
    fn size(&self, style: &FigureStyle) -> (u32, u32) {
        (style.width_px, (style.width_px as f64 * 0.75) as u32)
    }

    fn draw<DB: plotters::prelude::DrawingBackend>(
        &self,
        root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
        style: &FigureStyle,
        _raster: &mut plot::Raster,
    ) -> plot::Drawn {
        use plotters::prelude::*;
        let root = plot::titles(root, style, &self.title, &self.subtitle)?;
        let points = self
            .orbit
            .iter()
            .map(|p| (p.0, p.1))
            .chain(self.section.iter().copied());
        let x = plot::padded_range(points.clone().map(|p| p.0));
        let y = plot::padded_range(points.map(|p| p.1));
        let mut chart = crate::study::trace::panel(&root, style, "", x, y)?;
        plot::axes(
            &mut chart,
            style,
            (Some(&self.labels.0), &self.labels.1),
            (5, 5),
        )?;
        let line = style.pt(0.8);
        for run in self.orbit.chunk_by(|a, b| a.2 == b.2) {
            chart
                .draw_series(LineSeries::new(
                    run.iter().map(|p| (p.0, p.1)),
                    run[0].2.stroke_width(line),
                ))
                .map_err(plot::err)?;
        }
        let r = style.pt(1.4);
        chart
            .draw_series(
                self.section
                    .iter()
                    .map(|&p| Circle::new(p, r, BLACK.mix(0.7).filled())),
            )
            .map_err(plot::err)?;
        Ok(())
    }
}
