//! The command line: clap definitions, the argument types every command
//! shares (`--set`, `--backlash`, `--transient`, `--window`, `--out`), and
//! their validation into typed options, naming the flag of any bad value.
//! Each command lives in its own file as parse → call the library → report,
//! and imports nothing from another command's file.

mod bench;
mod bifurcation;
mod boundary;
mod devices;
mod merge;
mod reproduce;
mod sweep;
mod trace;
mod validate;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use slidemap::core::grid::{Axis, Grid, GridError};
use slidemap::core::model::{Backlash, Params};
use slidemap::core::observe::Horizon;
use slidemap::core::parse;
use slidemap::ensemble::{BackendChoice, Precision};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "slidemap",
    version,
    arg_required_else_help = true,
    about = "Sliding-bifurcation maps of a Filippov relative rotation system with backlash and dry friction"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// 1-D sliding bifurcation diagram along one parameter (Figs. 6, 7, 9, 10).
    Bifurcation(bifurcation::BifurcationArgs),
    /// Where the regime changes (stick appears or vanishes...), refined with the reference.
    Boundary(boundary::BoundaryArgs),
    /// 2-D map over two parameters (default: the paper's fs x f0 map).
    Sweep(sweep::SweepArgs),
    /// One run with the reference integrator: time history, K1/K2, events.
    Trace(trace::TraceArgs),
    /// Every ensemble backend against the reference integrator on a grid.
    Validate(validate::ValidateArgs),
    /// Regenerates every figure of the paper into a folder, with an index.
    Reproduce(reproduce::ReproduceArgs),
    /// Throughput of each backend, in instance-steps per second.
    Bench(bench::BenchArgs),
    /// The GPU adapters there are, for --adapter.
    Devices(devices::DevicesArgs),
    /// Gathers a sharded sweep's tiles into its map, once every tile is there.
    Merge(merge::MergeArgs),
}

/// clap's whole message on one line: every line before its usage block,
/// joined (so "cannot be used with: ..." and the names of missing
/// arguments stay).
pub fn usage_message(text: &str) -> String {
    text.lines()
        .take_while(|l| !l.starts_with("Usage:"))
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The error for an argument that is not UTF-8 where text is wanted (a
/// path may be anything): names the flag it was given to, as clap does not.
pub fn not_text(args: &[std::ffi::OsString]) -> String {
    let Some(i) = args
        .iter()
        .skip(1)
        .position(|a| a.to_str().is_none())
        .map(|i| i + 1)
    else {
        return "error: an argument is not valid UTF-8 text".into();
    };
    let mut bad = args[i].to_string_lossy().into_owned();
    let flag = match bad.clone().split_once('=') {
        Some((flag, value)) if flag.starts_with("--") => {
            bad = value.to_string();
            Some(flag.to_string())
        }
        _ => args[i - 1]
            .to_str()
            .filter(|a| a.starts_with("--") && i > 1)
            .map(str::to_string),
    };
    match flag {
        Some(flag) => format!("error: {flag} '{bad}' is not valid UTF-8 text"),
        None => format!("error: the argument '{bad}' is not valid UTF-8 text"),
    }
}

/// The kind of an error, for `--json`: `size` (work too large to run),
/// `backend` (no adapter, no f64), `reference` (the reference integrator
/// gave up), `output` (a file or folder could not be written), for a tiled
/// folder `incomplete` (tiles missing), `corrupt` (a part of another
/// configuration, or unreadable) or `config` (another configuration's
/// folder), or `input`.
pub fn error_kind(e: &anyhow::Error) -> &'static str {
    use slidemap::io::tiles::TileError;
    for cause in e.chain() {
        match cause.downcast_ref::<TileError>() {
            Some(TileError::Missing { .. }) => return "incomplete",
            Some(
                TileError::OtherHash { .. }
                | TileError::Corrupt { .. }
                | TileError::NotAPart { .. }
                | TileError::BadManifest { .. },
            ) => return "corrupt",
            Some(TileError::OtherConfig { .. }) => return "config",
            Some(TileError::NoManifest { .. }) => return "input",
            None => {}
        }
        if cause.is::<slidemap::core::size::SizeError>() {
            return "size";
        }
        if cause.is::<slidemap::ensemble::BackendError>() {
            return "backend";
        }
        if cause.is::<slidemap::reference::ReferenceError>() {
            return "reference";
        }
        if cause.is::<std::io::Error>() || cause.is::<slidemap::io::output::OutputError>() {
            return "output";
        }
    }
    "input"
}

/// The exit status of an error of `kind`: 3 for a folder with tiles
/// missing (merge again later), 4 for a corrupt one, 1 otherwise (2 is a
/// usage error, from clap).
pub fn exit_code(kind: &str) -> i32 {
    match kind {
        "incomplete" => 3,
        "corrupt" => 4,
        _ => 1,
    }
}

/// Refuses `--set` on a parameter that an axis sweeps, which would be ignored.
pub fn not_swept(model: &ModelArgs, axes: &[&str]) -> Result<()> {
    for s in &model.set {
        if let Ok((name, _)) = parse::assignment(s) {
            if axes.contains(&name.as_str()) {
                bail!("--set {s}: {name} is swept by an axis, which gives its values; drop the --set or sweep another parameter");
            }
        }
    }
    Ok(())
}

/// Runs the parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Bifurcation(a) => bifurcation::run(a),
        Command::Boundary(a) => boundary::run(a),
        Command::Sweep(a) => sweep::run(a),
        Command::Trace(a) => trace::run(a),
        Command::Validate(a) => validate::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Devices(a) => devices::run(a),
        Command::Merge(a) => merge::run(a),
    }
}

/// The model: parameters and backlash law.
#[derive(Debug, Clone, Args)]
pub struct ModelArgs {
    /// Set a parameter (repeatable): alpha k1 k2 c1 c2 c3 c4 mu1 mu2 rl v f0 f1 omega fs.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// The backlash law g(x1).
    #[arg(long, value_enum, default_value_t = Backlash::Cubic)]
    pub backlash: Backlash,
}

impl ModelArgs {
    /// The paper's parameters with every `--set` applied and checked.
    pub fn params(&self) -> Result<Params> {
        let mut p = Params::default();
        for s in &self.set {
            let (name, value) = parse::assignment(s).with_context(|| format!("--set '{s}'"))?;
            p.set(&name, value).with_context(|| format!("--set {s}"))?;
        }
        Ok(p)
    }
}

/// Parses the state given to `flag`.
pub fn state_arg(text: &str, flag: &str) -> Result<[f64; 3]> {
    parse::state(text).with_context(|| flag.to_string())
}

/// Parses the axis given to `flag`.
fn parse_axis(text: &str, flag: &str) -> Result<Axis> {
    Axis::parse(text).with_context(|| format!("{flag} '{text}'"))
}

/// Parses the axis given to `flag` and checks its values around `base`.
pub fn axis_arg(text: &str, flag: &str, base: &Params) -> Result<Axis> {
    let axis = parse_axis(text, flag)?;
    axis.check(base)
        .with_context(|| format!("{flag} {}", axis.name))?;
    Ok(axis)
}

/// The `--x` by `--y` grid around `base`, sized before anything is made.
pub fn grid_arg(x: &str, y: &str, base: Params) -> Result<Grid> {
    let axes = [parse_axis(x, "--x")?, parse_axis(y, "--y")?];
    let count = slidemap::core::size::instances("--x by --y", &[axes[0].count, axes[1].count])?;
    slidemap::core::size::results_fit(
        "--x by --y",
        count,
        std::mem::size_of::<slidemap::core::observe::Observables>(),
    )?;
    let names = axes.clone().map(|a| a.name);
    let [x, y] = axes;
    Grid::new(x, y, base).map_err(|e| match e {
        GridError::SameParameter(name) => {
            anyhow::anyhow!("--x and --y both sweep '{name}'; choose two different parameters")
        }
        GridError::Value { axis, error } => {
            anyhow::Error::new(error).context(format!("{} {}", ["--x", "--y"][axis], names[axis]))
        }
    })
}

/// The transient and the measuring window.
#[derive(Debug, Clone, Args)]
pub struct HorizonArgs {
    /// Transient time discarded before measuring (rounded to whole periods).
    #[arg(long, default_value_t = 200.0)]
    pub transient: f64,
    /// Measuring window (rounded to whole periods; at least one period long).
    #[arg(long, default_value_t = 100.0)]
    pub window: f64,
}

impl HorizonArgs {
    pub fn horizon(&self, params: &Params) -> Result<Horizon> {
        let period = params.period();
        if !(self.transient.is_finite() && self.transient >= 0.0) {
            bail!(
                "--transient {} must be a finite number >= 0",
                self.transient
            );
        }
        if !self.window.is_finite() {
            bail!("--window {} must be a finite number", self.window);
        }
        if self.window < period * (1.0 - 1e-9) {
            bail!(
                "--window {} is shorter than one forcing period (T = {period:.6})",
                self.window
            );
        }
        let transient = slidemap::core::size::periods(self.transient, period, "--transient")?;
        let window = slidemap::core::size::periods(self.window, period, "--window")?;
        slidemap::core::size::horizon(transient, window)?;
        Ok(Horizon {
            transient_periods: transient as u32,
            window_periods: (window as u32).max(1),
        })
    }
}

/// Where outputs go, and whether to print JSON.
#[derive(Debug, Clone, Args)]
pub struct OutputArgs {
    /// Output folder (default: out/<command>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print a machine-readable summary on stdout.
    #[arg(long)]
    pub json: bool,
}

impl OutputArgs {
    pub fn dir(&self, default: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| PathBuf::from(default))
    }
}

/// Everything an ensemble run needs besides its instances.
#[derive(Debug, Clone, Args)]
pub struct EnsembleArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub horizon: HorizonArgs,
    #[command(flatten)]
    pub scheme: SchemeArgs,
}

/// [`EnsembleArgs`] checked: the base parameters, horizon and initial state.
pub struct EnsembleSetup {
    pub base: Params,
    pub horizon: Horizon,
    pub x0: [f64; 3],
}

impl EnsembleArgs {
    pub fn setup(&self) -> Result<EnsembleSetup> {
        let base = self.model.params()?;
        let horizon = self.horizon.horizon(&base)?;
        let x0 = self.scheme.validate()?;
        Ok(EnsembleSetup { base, horizon, x0 })
    }

    /// A job over `instances` with these settings.
    pub fn job(
        &self,
        setup: &EnsembleSetup,
        instances: Vec<Params>,
    ) -> Result<slidemap::ensemble::Job> {
        let mut job = slidemap::ensemble::Job::new(
            instances,
            self.model.backlash,
            setup.horizon,
            self.scheme.steps_per_period,
        )?;
        job.x0 = setup.x0;
        job.event_cap = self.scheme.event_cap;
        job.lyapunov = self.scheme.lyapunov;
        Ok(job)
    }
}

/// Which ensemble backend runs, in which precision.
#[derive(Debug, Clone, Args)]
pub struct BackendArgs {
    /// auto: a hardware GPU if present, else the native CPU backend.
    #[arg(long, value_enum, default_value_t = slidemap::ensemble::BackendChoice::Auto)]
    pub backend: slidemap::ensemble::BackendChoice,
    /// Working precision of the ensemble backend.
    #[arg(long, value_enum, default_value_t = slidemap::ensemble::Precision::F32)]
    pub precision: slidemap::ensemble::Precision,
    /// The GPU adapter: an index or part of a name from `slidemap devices`,
    /// or `local` for the one SLURM_LOCALID gives.
    #[arg(long, value_name = "INDEX|NAME|local")]
    pub adapter: Option<slidemap::ensemble::gpu::AdapterChoice>,
}

impl BackendArgs {
    /// Opens the backend and says on stderr which one it is.
    pub fn open(&self) -> Result<Box<dyn slidemap::ensemble::Backend>> {
        let (backend, note) = self.open_quiet()?;
        eprintln!("slidemap: {note}");
        Ok(backend)
    }

    /// Opens the backend, and gives back the note that says which it is.
    pub fn open_quiet(&self) -> Result<(Box<dyn slidemap::ensemble::Backend>, String)> {
        let adapter = self.adapter.clone().unwrap_or_default();
        slidemap::ensemble::select_backend(self.backend, self.precision, &adapter).with_context(
            || match (self.backend, self.precision, &self.adapter) {
                (_, _, Some(_)) => "--adapter",
                (BackendChoice::Gpu, Precision::F64, _) => "--backend gpu --precision f64",
                (BackendChoice::Gpu, _, _) => "--backend gpu",
                _ => "--backend",
            },
        )
    }
}

/// The fixed-step ensemble scheme's settings.
#[derive(Debug, Clone, Args)]
pub struct SchemeArgs {
    /// Fixed steps per forcing period (at least 4).
    #[arg(long, default_value_t = slidemap::ensemble::DEFAULT_STEPS_PER_PERIOD)]
    pub steps_per_period: u32,
    /// Most events resolved inside one step (hitting it sets a flag).
    #[arg(long, default_value_t = slidemap::ensemble::DEFAULT_EVENT_CAP)]
    pub event_cap: u32,
    /// Initial state x1,x2,x3 of every instance at t = 0.
    #[arg(
        long,
        default_value = "0,0,0",
        value_name = "X1,X2,X3",
        allow_hyphen_values = true
    )]
    pub x0: String,
    /// Also carry a tangent basis through every step and event (saltation
    /// matrices) and report the Lyapunov spectrum; about twice the work.
    #[arg(long)]
    pub lyapunov: bool,
}

impl SchemeArgs {
    pub fn validate(&self) -> Result<[f64; 3]> {
        if self.steps_per_period < 4 {
            bail!(
                "--steps-per-period {} must be at least 4",
                self.steps_per_period
            );
        }
        if self.event_cap < 1 {
            bail!("--event-cap {} must be at least 1", self.event_cap);
        }
        slidemap::core::size::steps(1, self.steps_per_period as u64)
            .context("--steps-per-period")?;
        state_arg(&self.x0, "--x0")
    }
}

/// The fuzz test of the argument and axis parsers: generated command lines
/// and texts, none of which may panic or take long.
#[cfg(test)]
mod fuzz {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, TestRunner};
    use std::time::{Duration, Instant};

    /// Pieces that hostile input is made of.
    const PIECES: &[&str] = &[
        "fs",
        "f0",
        "omega",
        "rl",
        "zeta",
        "=",
        ":",
        ",",
        "-",
        "+",
        "0",
        "1",
        "3.5",
        "-2",
        "1e300",
        "-1e-300",
        "inf",
        "-inf",
        "NaN",
        "18446744073709551615",
        "4294967296",
        "",
        " ",
        "x",
        "é",
        "0x10",
        "1e",
        ".",
        "--",
        "1_000",
        "/",
    ];
    const FLAGS: &[&str] = &[
        "--x",
        "--y",
        "--set",
        "--transient",
        "--window",
        "--steps-per-period",
        "--event-cap",
        "--x0",
        "--param",
        "--points",
        "--tol",
        "--ics",
        "--dt-out",
        "--t-end",
        "--backend",
        "--precision",
        "--backlash",
        "--lyapunov",
        "--json",
        "--quick",
        "--rtol",
        "--atol",
        "--var",
        "--section",
        "--warp",
        "--cpu-only",
        "--gpu-only",
        "--no-simt",
        "--plot-periods",
        "--tile",
        "--shard",
        "--shards",
        "--overwrite",
        "--format",
    ];
    const COMMANDS: &[&str] = &[
        "sweep",
        "trace",
        "bifurcation",
        "boundary",
        "validate",
        "bench",
        "reproduce",
        "merge",
        "nope",
    ];

    use slidemap::io::tiles::Shard;

    fn text() -> impl Strategy<Value = String> {
        prop::collection::vec(prop::sample::select(PIECES), 0..6).prop_map(|p| p.concat())
    }

    fn argv() -> impl Strategy<Value = Vec<String>> {
        let token = prop_oneof![prop::sample::select(FLAGS).prop_map(str::to_string), text(),];
        (
            prop::sample::select(COMMANDS),
            prop::collection::vec(token, 0..8),
        )
            .prop_map(|(c, rest)| {
                let mut v = vec!["slidemap".to_string(), c.to_string()];
                v.extend(rest);
                v
            })
    }

    /// Everything that checks a command line before any work starts.
    fn check(cli: Cli) {
        let ensemble = |e: &EnsembleArgs| e.setup().map(|s| s.base);
        let _ = match cli.command {
            Command::Sweep(a) => ensemble(&a.ensemble).and_then(|base| {
                grid_arg(&a.x, &a.y, base)?;
                a.tile.as_deref().map(sweep::tile_arg).transpose()?;
                a.shard.as_deref().map(Shard::parse).transpose()?;
                Ok(())
            }),
            Command::Bench(a) => {
                ensemble(&a.ensemble).and_then(|base| grid_arg(&a.x, &a.y, base).map(|_| ()))
            }
            Command::Validate(a) => {
                ensemble(&a.ensemble).and_then(|base| grid_arg(&a.x, &a.y, base).map(|_| ()))
            }
            Command::Bifurcation(a) => ensemble(&a.ensemble)
                .and_then(|base| axis_arg(&a.param, "--param", &base).map(|_| ())),
            Command::Boundary(a) => ensemble(&a.ensemble).map(|_| ()),
            Command::Trace(a) => a.model.params().and_then(|p| {
                a.horizon.horizon(&p)?;
                state_arg(&a.x0, "--x0").map(|_| ())
            }),
            Command::Reproduce(_) | Command::Devices(_) | Command::Merge(_) => Ok(()),
        };
    }

    #[test]
    fn generated_command_lines_and_texts_never_panic_or_hang() {
        let slowest = std::cell::Cell::new(Duration::ZERO);
        let timed = |f: &mut dyn FnMut()| {
            let t = Instant::now();
            f();
            slowest.set(slowest.get().max(t.elapsed()));
        };
        let cases = |n: u32| Config {
            cases: n,
            failure_persistence: None,
            ..Config::default()
        };
        TestRunner::new(cases(60_000))
            .run(&argv(), |args| {
                timed(&mut || {
                    if let Ok(cli) = Cli::try_parse_from(&args) {
                        check(cli);
                    }
                });
                Ok(())
            })
            .unwrap();
        TestRunner::new(cases(40_000))
            .run(&text(), |t| {
                timed(&mut || {
                    let _ = parse::number(&t);
                    let _ = parse::assignment(&t);
                    let _ = parse::state(&t);
                    let _ = parse::count(&t, "fs");
                    if let Ok(axis) = Axis::parse(&t) {
                        let _ = axis.check(&Params::default());
                        let _ = slidemap::core::size::instances("axis", &[axis.count, axis.count]);
                    }
                });
                Ok(())
            })
            .unwrap();
        // 100,000 inputs in all; none may take long (a run would).
        assert!(
            slowest.get() < Duration::from_millis(200),
            "{:?}",
            slowest.get()
        );
    }
}
