//! `slidemap model FILE`, and the `--model` forms of `sweep` and `trace`:
//! a model file (or a shipped model by name) read, checked and described,
//! mapped on the CPU ensemble, or traced with the reference integrator
//! ([`slidemap::study::model`]).

use super::bench::BenchArgs;
use super::bifurcation::{BifurcationArgs, SectionVar, Var};
use super::boundary::BoundaryArgs;
use super::explore::ExploreArgs;
use super::sweep::SweepArgs;
use super::trace::TraceArgs;
use super::validate::ValidateArgs;
use super::{report, Bar};
use anyhow::{bail, Context, Result};
use clap::Args;
use slidemap::core::parse;
use slidemap::core::system::{wgsl, Clock, Side, System, SHIPPED};
use slidemap::ensemble::BackendChoice;
use slidemap::study::bench::PeakShare;
use slidemap::study::model::{
    self, ModelBifurcationConfig, ModelBoundaryConfig, ModelMapConfig, ModelSetup,
    ModelTraceConfig, DEFAULT_DT,
};
use slidemap::Backlash;
use std::path::Path;
use std::sync::Arc;

#[derive(Debug, Clone, Args)]
pub struct ModelFileArgs {
    /// The model file, or the name of a shipped model.
    #[arg(value_name = "FILE|NAME")]
    pub model: String,
    /// Print the WGSL generated from the model (f64 with --precision f64).
    #[arg(long)]
    pub wgsl: bool,
    /// With --wgsl: the precision of the generated code.
    #[arg(long, value_enum, default_value = slidemap::study::defaults::PRECISION)]
    pub precision: slidemap::Precision,
    /// Print what the model declares as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The flags of a model's map that `sweep`, `validate` and `bench` share.
#[derive(Debug, Clone, Args)]
pub struct ModelMapArgs {
    /// A model file (or the name of a shipped model) to run instead of the
    /// paper's system.
    #[arg(long = "model", value_name = "FILE|NAME")]
    pub file: Option<String>,
    /// With --model: the longest period looked for among the section
    /// points (1 to 1024; default 16).
    #[arg(long, requires = "file")]
    pub period_max: Option<u32>,
    /// An autonomous model's fixed step, in its time units (default 1e-3).
    #[arg(long, requires = "file")]
    pub dt: Option<f64>,
}

impl ModelMapArgs {
    /// Whether a flag only the run-time path has was given.
    pub fn run_time(&self) -> bool {
        self.period_max.is_some() || self.dt.is_some()
    }
}

/// The model a `--model` names: a file if there is one at that path, else
/// a shipped model of that name.
pub fn model_arg(text: &str) -> Result<System> {
    let path = Path::new(text);
    if path.exists() {
        return Ok(System::from_file(path)?);
    }
    if let Some(sys) = System::shipped(text) {
        return Ok(sys);
    }
    let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
    bail!(
        "--model '{text}': no such file, and no shipped model of that name (the shipped models: {})",
        names.join(", ")
    )
}

/// Where a `--model` runs. One of the paper's two files, unchanged, runs on
/// the built-in engine that is its compiled form ([`System::compiled`]):
/// this sets `backlash` to its law and returns `None`, and the command goes
/// on as without `--model`. Any other model, or the paper's when
/// `run_time` (a flag only the run-time path has was given), comes back to
/// run on the run-time path. `backlash` must be the default: a model file
/// writes its own law.
pub fn engine(text: &str, backlash: &mut Backlash, run_time: bool) -> Result<Option<System>> {
    if *backlash != Backlash::Cubic {
        bail!("--backlash chooses the paper's backlash law; a model file writes its own (the dead zone ships as --model relative_rotation_deadzone)");
    }
    let system = model_arg(text)?;
    match system.compiled() {
        Some(law) if !run_time => {
            *backlash = law;
            Ok(None)
        }
        _ => Ok(Some(system)),
    }
}

/// `slidemap model FILE`.
pub fn check(a: ModelFileArgs) -> Result<()> {
    let sys = model_arg(&a.model)?;
    if a.wgsl {
        print!(
            "{}",
            wgsl::source(&sys, a.precision == slidemap::Precision::F64)
        );
        return Ok(());
    }
    #[derive(serde::Serialize)]
    struct Described<'a> {
        id: &'a str,
        name: &'a str,
        source: &'a str,
        hash: &'a str,
        states: &'a [slidemap::core::system::Quantity],
        start: &'a [f64],
        parameters: &'a [slidemap::core::system::Parameter],
        period: Option<f64>,
        regimes: &'a slidemap::core::system::Regimes,
        graph_nodes: usize,
        stage_operations: usize,
    }
    let mut scratch = Vec::new();
    let period = sys.period(&sys.defaults(), &mut scratch);
    let d = Described {
        id: &sys.id,
        name: &sys.name,
        source: &sys.source,
        hash: &sys.hash,
        states: &sys.states,
        start: &sys.start,
        parameters: &sys.params,
        period,
        regimes: &sys.regimes,
        graph_nodes: sys.graph.len(),
        stage_operations: sys.stage_size().0,
    };
    report(a.json, &d, || {
        println!("{} ({}, hash {})", sys.name, sys.id, sys.hash);
        if !sys.source.is_empty() {
            println!("source: {}", sys.source);
        }
        let states: Vec<String> = sys
            .states
            .iter()
            .map(|q| quantity(&q.name, &q.symbol, &q.unit))
            .collect();
        println!(
            "{} states: {}; start {:?}",
            sys.dimension(),
            states.join(", "),
            sys.start
        );
        let params: Vec<String> = sys
            .params
            .iter()
            .map(|p| {
                format!(
                    "{} = {}",
                    quantity(&p.quantity.name, &p.quantity.symbol, &p.quantity.unit),
                    p.default
                )
            })
            .collect();
        println!("{} parameters: {}", sys.params.len(), params.join(", "));
        match (sys.clock, period) {
            (Clock::Forced { .. }, Some(t)) => {
                println!("forced: period {t} at the defaults (stroboscopic map)")
            }
            _ => println!("autonomous: Poincaré section where its function crosses zero upwards"),
        }
        println!(
            "regimes: {} (h < 0), {} (h > 0), {} (on Σ)",
            sys.regimes.of(Side::Minus),
            sys.regimes.of(Side::Plus),
            sys.regimes.of(Side::Sliding)
        );
        let (ops, moving) = sys.stage_size();
        println!(
            "derived: ∇h, ∂h/∂t, K₋, K₊, the sliding field and three Jacobians, in a graph of {} nodes; a stage evaluates {ops} ({moving} of them move with t and x)",
            sys.graph.len()
        );
    })
}

fn quantity(name: &str, symbol: &str, unit: &str) -> String {
    let shown = if symbol == name {
        name.to_string()
    } else {
        format!("{name} ({symbol})")
    };
    if unit.is_empty() {
        shown
    } else {
        format!("{shown} [{unit}]")
    }
}

fn setup(system: System, set: &[String]) -> Result<ModelSetup> {
    let system = Arc::new(system);
    let set = set
        .iter()
        .map(|s| parse::any_assignment(s).with_context(|| format!("--set '{s}'")))
        .collect::<Result<_>>()?;
    Ok(ModelSetup { system, set })
}

/// A state given as comma-separated numbers, one a state of the model.
fn start_arg(text: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|v| parse::number(v).map_err(anyhow::Error::from))
        .collect::<Result<Vec<f64>>>()
        .with_context(|| format!("--x0 '{text}'"))
}

/// What the paper's map has and a model's map has not yet, refused by name.
fn refuse(flags: &[(bool, &str)]) -> Result<()> {
    for (given, flag) in flags {
        if *given {
            bail!("{flag} is not available with --model yet");
        }
    }
    Ok(())
}

/// `slidemap sweep --model FILE`.
pub fn sweep(a: &SweepArgs, model: System) -> Result<()> {
    let setup = setup(model, &a.ensemble.model.set)?;
    refuse(&[(
        a.attractor_tol.is_some() || a.attractors.is_some(),
        "--attractor-tol/--attractors",
    )])?;
    let mut config = map_config(
        setup,
        (&a.x, &a.y),
        &a.ensemble,
        (a.model.dt, a.model.period_max),
        a.device.precision,
        a.figures.style(),
        a.output.dir("out/sweep"),
    )?;
    config.gpu = model_gpu(&a.device)?;
    config.format = a.format;
    config.overwrite = a.overwrite;
    config.tile = a.tile.as_deref().map(super::sweep::tile_arg).transpose()?;
    config.shard = super::sweep::shard_arg(a)?;
    let r = slidemap::study::model_map::map(&config, &Bar::default())
        .map_err(|e| super::sweep::resumable(e.into(), &config.out))?;
    report(a.output.json, &r, || {
        if let Some(s) = r.shard {
            println!(
                "{} tiles computed, {} already done, on {} in {:.2} s ({:.3e} instance-steps/s); shard {}/{} of {} tiles done; when every shard is, run: slidemap merge {}",
                r.computed, r.skipped, r.backend, r.seconds, r.instance_steps_per_second, s.index, s.count, r.tiles, r.out
            );
            return;
        }
        println!(
            "{} instances in {} tiles ({} computed, {} already done) on {} in {:.2} s ({:.3e} instance-steps/s); regimes {:?}; {} diverged; wrote {}",
            r.instances, r.tiles, r.computed, r.skipped, r.backend, r.seconds, r.instance_steps_per_second, r.regimes, r.diverged, r.out
        );
    })
}

/// The GPU a model's map runs on: with `--backend gpu` only. `auto` keeps
/// to the CPU ensemble: a model's kernel has not been measured on a
/// hardware GPU yet, and on a software one it is slower.
fn model_gpu(b: &super::BackendArgs) -> Result<Option<Arc<slidemap::ensemble::gpu::GpuContext>>> {
    if b.backend == BackendChoice::Gpu {
        let choice = b.adapter.clone().unwrap_or_default();
        let Some(gpu) = slidemap::ensemble::gpu::GpuContext::open_choice(&choice)? else {
            bail!("--backend gpu: this machine has no GPU adapter (slidemap devices lists them)");
        };
        return Ok(Some(gpu));
    }
    if b.adapter.is_some() {
        bail!("--adapter chooses a GPU; with --model it needs --backend gpu");
    }
    Ok(None)
}

/// The axes a model's command needs, parsed for the model.
fn axes(
    setup: &ModelSetup,
    x: &Option<String>,
    y: &Option<String>,
) -> Result<(slidemap::Axis, slidemap::Axis)> {
    let (Some(x), Some(y)) = (x, y) else {
        bail!(
            "--model needs --x and --y, NAME=START:END:COUNT over two of its parameters ({}) or initial states",
            setup.names()
        );
    };
    Ok((
        setup.axis(x).with_context(|| format!("--x '{x}'"))?,
        setup.axis(y).with_context(|| format!("--y '{y}'"))?,
    ))
}

/// A model map's settings from the flags a map and a validation share.
fn map_config(
    setup: ModelSetup,
    (x, y): (&Option<String>, &Option<String>),
    ensemble: &super::EnsembleArgs,
    (dt, period_max): (Option<f64>, Option<u32>),
    precision: slidemap::Precision,
    figures: slidemap::FigureStyle,
    out: std::path::PathBuf,
) -> Result<ModelMapConfig> {
    if matches!(setup.system.clock, Clock::Forced { .. }) && dt.is_some() {
        bail!("--dt sets an autonomous model's step; the model '{}' is forced, so its step is its period over --steps-per-period", setup.system.id);
    }
    let s = &ensemble.scheme;
    let (x, y) = axes(&setup, x, y)?;
    Ok(ModelMapConfig {
        x,
        y,
        x0: s.x0.as_deref().map(start_arg).transpose()?,
        times: ensemble.horizon.times(),
        steps_per_period: s.steps_per_period,
        dt: dt.unwrap_or(DEFAULT_DT),
        event_cap: s.event_cap,
        period_max: period_max.unwrap_or(slidemap::core::observe::PERIOD_MAX as u32),
        lyapunov: s.lyapunov,
        precision,
        gpu: None,
        figures,
        format: slidemap::io::table::TableFormat::Csv,
        overwrite: false,
        tile: None,
        shard: None,
        out,
        model: setup,
    })
}

/// The model map `slidemap explore --model FILE` computes first.
pub fn explore_config(a: &ExploreArgs, model: System) -> Result<ModelMapConfig> {
    let setup = setup(model, &a.ensemble.model.set)?;
    let mut config = map_config(
        setup,
        (&a.x, &a.y),
        &a.ensemble,
        (a.model.dt, a.model.period_max),
        a.backend.precision,
        slidemap::FigureStyle::default(),
        std::path::PathBuf::new(),
    )?;
    config.gpu = model_gpu(&a.backend)?;
    Ok(config)
}

/// `slidemap validate --model FILE`.
pub fn validate(a: &ValidateArgs, model: System) -> Result<()> {
    let setup = setup(model, &a.ensemble.model.set)?;
    let s = &a.ensemble.scheme;
    refuse(&[
        (s.lyapunov, "--lyapunov"),
        (a.adapter.is_some(), "--adapter"),
    ])?;
    // The precision is not used: a validation runs both.
    let config = map_config(
        setup,
        (&a.x, &a.y),
        &a.ensemble,
        (a.model.dt, a.model.period_max),
        slidemap::Precision::F64,
        slidemap::FigureStyle::default(),
        a.output.dir("out/validate"),
    )?;
    let r = model::validate(&config, a.rtol, &Bar::default())?;
    report(a.output.json, &r, || {
        println!(
            "{} instances, reference in {:.2} s",
            r.instances, r.reference_seconds
        );
        println!(
            "{:<10} {:>13} {:>13} {:>13} {:>8}",
            "backend", "median|dshare|", "p95|dshare|", "max|dshare|", "regime"
        );
        for c in &r.comparisons {
            println!(
                "{:<10} {:>13.3e} {:>13.3e} {:>13.3e} {:>7.1}%",
                c.label,
                c.median_share,
                c.p95_share,
                c.max_share,
                100.0 * c.regime_agreement
            );
        }
    })?;
    super::validate::verdict(r.passed, &r.failures, a.output.json)
}

/// `slidemap bench --model FILE`.
pub fn bench(a: &BenchArgs, model: System) -> Result<()> {
    let setup = setup(model, &a.ensemble.model.set)?;
    let mut config = map_config(
        setup,
        (&a.x, &a.y),
        &a.ensemble,
        (a.model.dt, a.model.period_max),
        slidemap::Precision::F32,
        slidemap::FigureStyle::default(),
        a.output.dir("out/bench"),
    )?;
    if !a.cpu_only {
        let choice = a.adapter.clone().unwrap_or_default();
        config.gpu = slidemap::ensemble::gpu::GpuContext::open_choice(&choice)?;
    }
    let r = model::bench(&config, !a.gpu_only, &Bar::default())?;
    report(a.output.json, &r, || {
        println!(
            "{} instances, {:.3e} instance-steps",
            r.instances, r.instance_steps
        );
        println!(
            "{:<14} {:>10} {:>10} {:>16} {:>18} {:>9}  device",
            "backend", "pipeline", "seconds", "instance-steps/s", "inst-steps/CPU-s", "FMA peak"
        );
        for row in &r.rows {
            println!(
                "{:<14} {:>10.3} {:>10.3} {:>16.3e} {:>18.3e} {:>9}  {}",
                row.backend,
                row.pipeline_seconds,
                row.seconds,
                row.instance_steps_per_second,
                row.instance_steps_per_cpu_second,
                peak_column(row.peak.as_ref()),
                row.device
            );
        }
        peak_note(r.rows.iter().filter_map(|r| r.peak.as_ref()));
    })
}

/// A bench row's share of the FMA peak as a table column ("-" where none).
pub(super) fn peak_column(peak: Option<&PeakShare>) -> String {
    peak.map_or("-".into(), |p| format!("{:.1} %", 100.0 * p.fma_peak_share))
}

/// What the FMA-peak column counted, once per precision it has.
pub(super) fn peak_note<'a>(peaks: impl Iterator<Item = &'a PeakShare>) {
    let mut said = Vec::new();
    for p in peaks {
        if !said.contains(&p.fma_peak.basis) {
            println!(
                "FMA peak: {} flops a plain step (an FMA two), of one core's {:.1} GFLOP/s ({})",
                p.flops_per_instance_step,
                p.fma_peak.flops() * 1e-9,
                p.fma_peak.basis
            );
            said.push(p.fma_peak.basis.clone());
        }
    }
}

/// `slidemap boundary --model FILE --param ...`.
pub fn boundary(a: &BoundaryArgs, model: System) -> Result<()> {
    let setup = setup(model, &a.ensemble.model.set)?;
    let (param, y) = match (&a.param, &a.x, &a.y) {
        (Some(param), None, None) => {
            let ranged = param
                .split_once('=')
                .is_some_and(|(_, r)| r.split(':').count() == 2);
            if ranged && a.points < 2 {
                bail!("--points {} must be at least 2", a.points);
            }
            let text = if ranged {
                format!("{param}:{}", a.points)
            } else {
                param.clone()
            };
            let axis = setup.axis(&text).with_context(|| format!("--param '{param}'"))?;
            (axis, None)
        }
        (None, Some(x), Some(y)) => (
            setup.axis(x).with_context(|| format!("--x '{x}'"))?,
            Some(setup.axis(y).with_context(|| format!("--y '{y}'"))?),
        ),
        _ => bail!(
            "--model needs --param NAME=START:END(:COUNT) along one of its parameters, or --x and --y NAME=START:END:COUNT over two ({})",
            setup.names()
        ),
    };
    let config = ModelBoundaryConfig {
        param,
        y,
        x0: a.ensemble.scheme.x0.as_deref().map(start_arg).transpose()?,
        times: a.ensemble.horizon.times(),
        rtol: a.rtol,
        tol: a.tol.unwrap_or(1e-6),
        out: a.output.dir("out/boundary"),
        model: setup,
    };
    let r = model::boundary(&config, &Bar::default())?;
    report(a.output.json, &r, || {
        for b in &r.boundaries {
            match (&b.along, b.at) {
                (Some(along), Some(at)) => println!(
                    "{} → {} along {along} between {} and {} (the other at {at})",
                    b.from, b.to, b.lo, b.hi
                ),
                _ => println!("{} → {} between {} and {}", b.from, b.to, b.lo, b.hi),
            }
        }
        println!(
            "{} boundaries, {} reference runs in {:.2} s; wrote {}",
            r.boundaries.len(),
            r.reference_runs,
            r.seconds,
            r.out
        );
    })
}

/// `slidemap bifurcation --model FILE`.
pub fn bifurcation(a: &BifurcationArgs, model: System) -> Result<()> {
    let setup = setup(model, &a.ensemble.model.set)?;
    refuse(&[
        (a.ics != 1, "--ics"),
        (
            a.var != Var::X1 || a.section != SectionVar::X1,
            "--var/--section (every state has its panel)",
        ),
        (a.ensemble.scheme.lyapunov, "--lyapunov"),
        (
            a.device.backend == BackendChoice::Gpu,
            "--backend gpu (the diagram runs the reference)",
        ),
    ])?;
    let param = setup
        .axis(&a.param)
        .with_context(|| format!("--param '{}'", a.param))?;
    let config = ModelBifurcationConfig {
        param,
        x0: a.ensemble.scheme.x0.as_deref().map(start_arg).transpose()?,
        times: a.ensemble.horizon.times(),
        rtol: model::BIFURCATION_RTOL,
        figures: a.figures.style(),
        out: a.output.dir("out/bifurcation"),
        model: setup,
    };
    let r = model::bifurcation(&config, &Bar::default())?;
    report(a.output.json, &r, || {
        println!(
            "{} values, {} section points in {:.2} s; wrote {}",
            r.values, r.points, r.seconds, r.out
        );
    })
}

/// `slidemap trace --model FILE`.
pub fn trace(a: &TraceArgs, model: System) -> Result<()> {
    let setup = setup(model, &a.model.set)?;
    let mut scratch = Vec::new();
    let period = setup.system.period(&setup.params()?, &mut scratch);
    let times = a.horizon.times();
    let t_end = a.t_end.unwrap_or(times.transient + times.window);
    let config = ModelTraceConfig {
        x0: a.x0.as_deref().map(start_arg).transpose()?,
        t_end,
        // The window starts after the transient, or at 0 for a run that
        // ends before it.
        t_window: if times.transient < t_end {
            times.transient
        } else {
            0.0
        },
        // The figure's periods, or as many time units for an autonomous model.
        shown: period.unwrap_or(1.0) * a.plot_periods as f64,
        samples: 1.0 / a.dt_out,
        rtol: a.rtol,
        atol: a.atol,
        lyapunov: a.lyapunov,
        figures: a.figures.style(),
        out: a.output.dir("out/trace"),
        model: setup,
    };
    let r = model::trace(&config, &Bar::default())?;
    report(a.output.json, &r, || {
        println!(
            "{} switches; shares {:?}; end state {:?}; {:.3} s; wrote {}",
            r.switches, r.shares, r.end, r.seconds, r.out
        );
        if let Some(l) = &r.exponents {
            println!("Lyapunov spectrum {l:?} (1/time)");
        }
    })
}
