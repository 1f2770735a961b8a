//! The command line: clap definitions, the argument types every command
//! shares (`--set`, `--backlash`, `--transient`, `--window`, `--out`) and
//! their parsing into the library's settings, the progress bar, and the
//! errors' flags (the library names a setting in backticks, `window`; the
//! command line says `--window`). Each command lives in its own file as
//! parse → call the library's study → report, and imports nothing from
//! another command's file.

mod bench;
mod bifurcation;
mod boundary;
mod devices;
mod explore;
mod merge;
mod model;
mod reproduce;
mod sweep;
mod trace;
mod validate;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use slidemap::core::grid::Axis;
use slidemap::core::model::Backlash;
use slidemap::core::parse;
use slidemap::core::progress::Progress;
use slidemap::ensemble::gpu::AdapterChoice;
use slidemap::ensemble::{BackendChoice, Precision};
use slidemap::study::setup::{Device, Ensemble, Model, Scheme, Times};
use slidemap::{FigureFormat, FigureStyle};
use std::io::IsTerminal;
use std::sync::Mutex;

#[derive(Debug, Parser)]
#[command(
    name = "slidemap",
    version,
    arg_required_else_help = true,
    about = "Sliding-bifurcation maps of a Filippov relative rotation system with backlash and dry friction, or of your own Filippov system (--model FILE)"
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
    /// A map on a local web page: hover, click for a trace, drag to zoom.
    Explore(explore::ExploreArgs),
    /// Reads a model file: what it declares and derives, or where it is wrong.
    Model(model::ModelFileArgs),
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

/// The settings the library names in backticks, which are flags here.
const SETTINGS: [&str; 44] = [
    "x",
    "y",
    "backlash",
    "transient",
    "window",
    "steps_per_period",
    "event_cap",
    "x0",
    "lyapunov",
    "backend",
    "precision",
    "adapter",
    "tile",
    "shard",
    "shards",
    "attractor_tol",
    "attractors",
    "format",
    "overwrite",
    "out",
    "t_end",
    "rtol",
    "atol",
    "dt_out",
    "plot_periods",
    "param",
    "ics",
    "var",
    "section",
    "points",
    "tol",
    "reference",
    "paper_points",
    "cpu_only",
    "gpu_only",
    "warp",
    "simt",
    "quick",
    "json",
    "set",
    "port",
    "dt",
    "model",
    "period_max",
];

/// A library message in the command line's words: each setting named in
/// backticks (`steps_per_period`, `set fs`) becomes its flag
/// (--steps-per-period, --set fs); other backticked text stays.
pub fn flags(message: &str) -> String {
    slidemap::error::respell(message, |name| {
        let setting = name.split(' ').next().unwrap_or_default();
        if !SETTINGS.contains(&setting) {
            return None;
        }
        Some(match name.strip_prefix("set ") {
            // `set fs` names the parameter, which keeps its spelling.
            Some(param) => format!("--set {param}"),
            // The trace's flag is shorter than its setting.
            None if name == "plot_periods" => "--periods".into(),
            None => format!("--{}", name.replace('_', "-")),
        })
    })
}

/// The kind of an error, for `--json`: `size` (work too large to run),
/// `backend` (no adapter, no f64), `reference` (the reference integrator
/// gave up), `output` (a file or folder could not be written), for a tiled
/// folder `incomplete` (tiles missing), `corrupt` (a part of another
/// configuration, forged or unreadable) or `config` (another
/// configuration's folder), or `input`.
pub fn error_kind(e: &anyhow::Error) -> &'static str {
    use slidemap::io::tiles::TileError;
    use slidemap::Error;
    let Some(e) = e.chain().find_map(|c| c.downcast_ref::<Error>()) else {
        return "input";
    };
    match e {
        e if e.cancelled() && interrupted() => "interrupted",
        Error::Tile(TileError::Missing { .. }) => "incomplete",
        Error::Tile(
            TileError::OtherHash { .. }
            | TileError::Corrupt { .. }
            | TileError::NotAPart { .. }
            | TileError::BadManifest { .. },
        )
        | Error::Disk(_)
        | Error::Read { .. } => "corrupt",
        Error::Tile(TileError::OtherConfig { .. }) => "config",
        Error::Tile(TileError::Write(_)) | Error::Write(_) | Error::Output(_) => "output",
        Error::Size(_) => "size",
        Error::Backend(_) => "backend",
        Error::Reference(_) | Error::ReferenceAt { .. } => "reference",
        _ => "input",
    }
}

/// The exit status of an error of `kind`: 3 for a folder with tiles
/// missing (merge again later), 4 for a corrupt one, 1 otherwise (2 is a
/// usage error, from clap).
pub fn exit_code(kind: &str) -> i32 {
    match kind {
        "incomplete" => 3,
        "corrupt" => 4,
        // The shell's convention for a run stopped by SIGINT.
        "interrupted" => 130,
        _ => 1,
    }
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
        Command::Model(a) => model::check(a),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Devices(a) => devices::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Explore(a) => explore::run(a),
    }
}

/// Prints a study's report: as JSON with `--json`, else the human lines.
pub fn report<S: serde::Serialize>(json: bool, summary: &S, human: impl FnOnce()) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(summary)?);
    } else {
        human();
    }
    Ok(())
}

/// The progress bar of a study on a terminal (hidden elsewhere), and its
/// notes on stderr.
#[derive(Default)]
pub struct Bar {
    bar: Mutex<Option<indicatif::ProgressBar>>,
}

/// Set by the first Ctrl-C (SIGINT): every study watching a [`Bar`] stops
/// at its next check, leaving what it finished (a sweep's tiles) and no
/// half-written output.
static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether Ctrl-C was pressed.
pub fn interrupted() -> bool {
    INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed)
}

/// The flag Ctrl-C sets, for a loop that stops on it (the explore server).
pub fn interrupt_flag() -> &'static std::sync::atomic::AtomicBool {
    &INTERRUPTED
}

/// An interrupted sweep's folder and the finished tiles it keeps, said
/// with the interruption.
#[derive(Debug)]
pub struct Resumable {
    pub dir: std::path::PathBuf,
    pub tiles: usize,
}

impl std::fmt::Display for Resumable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} finished tiles are kept in {}, and the same command resumes from them",
            self.tiles,
            self.dir.display()
        )
    }
}

/// What an interrupted run says: how much it kept and how to go on.
pub fn interrupted_message(e: &anyhow::Error) -> String {
    match e.downcast_ref::<Resumable>() {
        Some(r) => format!("slidemap: interrupted (Ctrl-C): {r}"),
        None => "slidemap: interrupted (Ctrl-C); nothing half-written was left".into(),
    }
}

/// Catches Ctrl-C: the first asks the running study to stop (see
/// [`INTERRUPTED`]), a second ends the process at once.
pub fn catch_interrupts() {
    extern "C" fn on_sigint(_: libc::c_int) {
        // Only async-signal-safe calls here: an atomic, write and _exit.
        if INTERRUPTED.swap(true, std::sync::atomic::Ordering::Relaxed) {
            unsafe { libc::_exit(130) };
        }
        const SAID: &[u8] =
            b"\nslidemap: stopping at the next check (Ctrl-C again stops at once)\n";
        unsafe { libc::write(2, SAID.as_ptr().cast(), SAID.len()) };
    }
    // SAFETY: the handler touches only an atomic and calls `write` and
    // `_exit`, all async-signal-safe.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_sigint as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
}

impl Progress for Bar {
    fn begin(&self, stage: &str, total: u64) {
        let mut bar = self.bar.lock().expect("not poisoned");
        if let Some(b) = bar.take() {
            b.finish_and_clear();
        }
        if !std::io::stderr().is_terminal() || total == 0 {
            return;
        }
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {percent}% {elapsed_precise} eta {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b.set_message(stage.to_string());
        *bar = Some(b);
    }

    fn advance(&self, done: u64) {
        if let Some(b) = self.bar.lock().expect("not poisoned").as_ref() {
            b.inc(done);
        }
    }

    fn end(&self) {
        if let Some(b) = self.bar.lock().expect("not poisoned").take() {
            b.finish_and_clear();
        }
    }

    fn cancelled(&self) -> bool {
        interrupted()
    }

    fn note(&self, line: &str) {
        let line = format!("slidemap: {}", flags(line));
        match self.bar.lock().expect("not poisoned").as_ref() {
            Some(b) => b.println(line),
            None => eprintln!("{line}"),
        }
    }
}

/// The model: parameters and backlash law.
#[derive(Debug, Clone, Args)]
pub struct ModelArgs {
    /// Set a parameter (repeatable): alpha k1 k2 c1 c2 c3 c4 mu1 mu2 rl v f0 f1 omega fs.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// The backlash law g(x1).
    #[arg(long, value_enum, default_value = slidemap::study::defaults::BACKLASH)]
    pub backlash: Backlash,
}

impl ModelArgs {
    pub fn model(&self) -> Result<Model> {
        let set = self
            .set
            .iter()
            .map(|s| parse::assignment(s).with_context(|| format!("--set '{s}'")))
            .collect::<Result<_>>()?;
        Ok(Model {
            set,
            backlash: self.backlash,
        })
    }
}

/// Parses the state given to `flag`.
pub fn state_arg(text: &str, flag: &str) -> Result<[f64; 3]> {
    parse::state(text).with_context(|| flag.to_string())
}

/// Parses the axis given to `flag`.
pub fn axis_arg(text: &str, flag: &str) -> Result<Axis> {
    Axis::parse(text).with_context(|| format!("{flag} '{text}'"))
}

/// The transient and the measuring window.
#[derive(Debug, Clone, Args)]
pub struct HorizonArgs {
    /// Transient time discarded before measuring (rounded to whole periods).
    #[arg(long, default_value_t = slidemap::study::defaults::TRANSIENT)]
    pub transient: f64,
    /// Measuring window (rounded to whole periods; at least one period long).
    #[arg(long, default_value_t = slidemap::study::defaults::WINDOW)]
    pub window: f64,
}

impl HorizonArgs {
    pub fn times(&self) -> Times {
        Times {
            transient: self.transient,
            window: self.window,
        }
    }
}

/// Where outputs go, and whether to print JSON.
#[derive(Debug, Clone, Args)]
pub struct OutputArgs {
    /// Output folder (default: out/<command>).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Print a machine-readable summary on stdout.
    #[arg(long)]
    pub json: bool,
}

impl OutputArgs {
    pub fn dir(&self, default: &str) -> std::path::PathBuf {
        self.out.clone().unwrap_or_else(|| default.into())
    }
}

/// How figures are written.
#[derive(Debug, Clone, Args)]
pub struct FigureArgs {
    /// Figure format: png, or svg (its text stays text).
    #[arg(long, value_enum, default_value_t = FigureFormat::Png)]
    pub figure_format: FigureFormat,
    /// Figure width: inches in print (3.5in, a journal column) or pixels
    /// (1050px); type is sized for print at 300 pixels an inch, so tick
    /// labels are 8 pt whatever the width.
    #[arg(long, default_value = "3.5in", value_parser = width_arg)]
    pub figure_width: u32,
}

fn width_arg(text: &str) -> std::result::Result<u32, String> {
    FigureStyle::parse_width(text).map_err(|e| e.to_string())
}

impl FigureArgs {
    pub fn style(&self) -> FigureStyle {
        FigureStyle {
            format: self.figure_format,
            width_px: self.figure_width,
        }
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

impl EnsembleArgs {
    pub fn ensemble(&self) -> Result<Ensemble> {
        Ok(Ensemble {
            model: self.model.model()?,
            times: self.horizon.times(),
            scheme: self.scheme.scheme()?,
        })
    }
}

/// Which ensemble backend runs, in which precision.
#[derive(Debug, Clone, Args)]
pub struct BackendArgs {
    /// auto: a hardware GPU if present, else the native CPU backend.
    #[arg(long, value_enum, default_value = slidemap::study::defaults::BACKEND)]
    pub backend: BackendChoice,
    /// Working precision of the ensemble backend.
    #[arg(long, value_enum, default_value = slidemap::study::defaults::PRECISION)]
    pub precision: Precision,
    /// The GPU adapter: an index or part of a name from `slidemap devices`,
    /// or `local` for the one SLURM_LOCALID gives.
    #[arg(long, value_name = "INDEX|NAME|local")]
    pub adapter: Option<AdapterChoice>,
}

impl BackendArgs {
    pub fn device(&self) -> Device {
        Device {
            backend: self.backend,
            precision: self.precision,
            adapter: self.adapter.clone().unwrap_or_default(),
        }
    }
}

/// The fixed-step ensemble scheme's settings.
#[derive(Debug, Clone, Args)]
pub struct SchemeArgs {
    /// Fixed steps per forcing period (at least 4).
    #[arg(long, default_value_t = slidemap::study::defaults::STEPS_PER_PERIOD)]
    pub steps_per_period: u32,
    /// Most events resolved inside one step (hitting it sets a flag).
    #[arg(long, default_value_t = slidemap::study::defaults::EVENT_CAP)]
    pub event_cap: u32,
    /// Initial state x1,x2,x3 of every instance at t = 0 (default 0,0,0;
    /// with --model, the model's start, one value a state).
    #[arg(long, value_name = "X1,X2,X3", allow_hyphen_values = true)]
    pub x0: Option<String>,
    /// Also carry a tangent basis through every step and event (saltation
    /// matrices) and report the Lyapunov spectrum; about twice the work.
    #[arg(long)]
    pub lyapunov: bool,
}

impl SchemeArgs {
    pub fn scheme(&self) -> Result<Scheme> {
        Ok(Scheme {
            steps_per_period: self.steps_per_period,
            event_cap: self.event_cap,
            x0: state_arg(self.x0.as_deref().unwrap_or("0,0,0"), "--x0")?,
            lyapunov: self.lyapunov,
        })
    }
}

/// The fuzz test of the argument and axis parsers: generated command lines
/// and texts, none of which may panic or take long.
#[cfg(test)]
mod fuzz {
    use super::*;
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
        "--periods",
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

    /// Cases drawn from a fixed seed (SplitMix64), the same every run.
    struct Cases(u64);

    impl Cases {
        fn below(&mut self, n: usize) -> usize {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) % n as u64) as usize
        }

        fn pick<'a>(&mut self, from: &[&'a str]) -> &'a str {
            from[self.below(from.len())]
        }

        /// Up to five pieces.
        fn text(&mut self) -> String {
            (0..self.below(6)).map(|_| self.pick(PIECES)).collect()
        }

        /// A command and up to seven flags and texts.
        fn argv(&mut self) -> Vec<String> {
            let mut v = vec!["slidemap".to_string(), self.pick(COMMANDS).to_string()];
            for _ in 0..self.below(8) {
                let token = match self.below(2) {
                    0 => self.pick(FLAGS).to_string(),
                    _ => self.text(),
                };
                v.push(token);
            }
            v
        }
    }

    /// Runs `each` on `n` cases, naming the case that panics, and checks
    /// that none took long (a run would).
    fn never_panic_or_hang<T: std::fmt::Debug>(
        n: usize,
        seed: u64,
        make: impl Fn(&mut Cases) -> T,
        each: impl Fn(&T),
    ) {
        let mut cases = Cases(seed);
        let mut slowest = Duration::ZERO;
        for _ in 0..n {
            let case = make(&mut cases);
            let t = Instant::now();
            let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| each(&case)));
            slowest = slowest.max(t.elapsed());
            assert!(outcome.is_ok(), "{case:?} panicked");
        }
        assert!(slowest < Duration::from_millis(200), "{slowest:?}");
    }

    /// Everything that checks a command line before any work starts:
    /// its parsing into a study's settings, and the checks of those that
    /// need no folder and no backend.
    fn check(cli: Cli) {
        use slidemap::study::setup;
        let ensemble = |e: &slidemap::study::setup::Ensemble| e.setup().map(|s| s.base);
        fn grid(
            x: &slidemap::core::grid::Axis,
            y: &slidemap::core::grid::Axis,
            e: &slidemap::study::setup::Ensemble,
        ) -> slidemap::Result<()> {
            slidemap::study::setup::grid(x, y, e.setup()?.base).map(|_| ())
        }
        let _ = match cli.command {
            Command::Sweep(a) => a.config().map(|c| grid(&c.x, &c.y, &c.ensemble)),
            Command::Bench(a) => a.config().map(|c| grid(&c.x, &c.y, &c.ensemble)),
            Command::Validate(a) => a.config().map(|c| grid(&c.x, &c.y, &c.ensemble)),
            Command::Bifurcation(a) => a.config().map(|c| {
                let base = ensemble(&c.ensemble)?;
                setup::axis(&c.param, "param", &base)
            }),
            Command::Boundary(a) => a.config().map(|c| ensemble(&c.ensemble).map(|_| ())),
            Command::Trace(a) => a.config().map(|c| {
                let p = c.model.params()?;
                c.times.horizon(&p).map(|_| ())
            }),
            Command::Model(a) => Ok(model::model_arg(&a.model)
                .map(|_| ())
                .map_err(|_| slidemap::Error::Conflict("no such model".into()))),
            Command::Reproduce(_)
            | Command::Devices(_)
            | Command::Merge(_)
            | Command::Explore(_) => Ok(Ok(())),
        };
    }

    /// `n` generated command lines from `seed`, parsed and checked.
    fn command_lines(n: usize, seed: u64) {
        never_panic_or_hang(n, seed, Cases::argv, |args| {
            if let Ok(cli) = Cli::try_parse_from(args) {
                check(cli);
            }
        });
    }

    // 60,000 command lines, in two tests that the two test threads share.
    #[test]
    fn generated_command_lines_never_panic_or_hang() {
        command_lines(30_000, 1);
    }

    #[test]
    fn more_generated_command_lines_never_panic_or_hang() {
        command_lines(30_000, 3);
    }

    #[test]
    fn generated_texts_never_panic_or_hang() {
        never_panic_or_hang(40_000, 2, Cases::text, |t| {
            let _ = parse::number(t);
            let _ = parse::assignment(t);
            let _ = parse::state(t);
            let _ = parse::count(t, "fs");
            if let Ok(axis) = Axis::parse(t) {
                let _ = axis.check(&slidemap::core::model::Params::default());
                let _ = slidemap::core::size::instances("axis", &[axis.count, axis.count]);
            }
        });
    }
}

/// The command lines the library writes (the explore page shows them for
/// a zoom and a trace) parse back into the settings they were made from.
#[cfg(test)]
mod commands {
    use super::*;
    use slidemap::core::model::Backlash;
    use slidemap::{SweepConfig, TraceConfig};

    /// The command a command line is.
    fn parsed(text: &str) -> Command {
        Cli::try_parse_from(text.split_whitespace())
            .unwrap_or_else(|e| panic!("{text}: {e}"))
            .command
    }

    fn model() -> Model {
        Model {
            set: vec![("fs".into(), 1.75), ("mu2".into(), 0.001)],
            backlash: Backlash::Deadzone,
        }
    }

    #[test]
    fn a_sweeps_command_line_parses_back_into_its_settings() {
        let mut c = SweepConfig {
            x: Axis::parse("omega=5:12.5:33").unwrap(),
            y: Axis::parse("f0=2.25:4:17").unwrap(),
            ..SweepConfig::default()
        };
        c.ensemble = Ensemble {
            model: model(),
            times: Times {
                transient: 150.0,
                window: 40.5,
            },
            scheme: Scheme {
                steps_per_period: 96,
                event_cap: 9,
                x0: [0.5, -1.0, 0.0],
                lyapunov: true,
            },
        };
        c.device.backend = BackendChoice::Cpu;
        c.device.precision = Precision::F64;
        let text = c.command();
        let Command::Sweep(a) = parsed(&text) else {
            panic!("not a sweep: {text}")
        };
        let back = a.config().unwrap();
        assert_eq!((&back.x, &back.y), (&c.x, &c.y));
        assert_eq!(back.ensemble, c.ensemble);
        assert_eq!(
            (back.device.backend, back.device.precision),
            (BackendChoice::Cpu, Precision::F64)
        );

        // A basin map's labelling too; the defaults are left out.
        c.x = Axis::parse("x1_0=-1:1:9").unwrap();
        c.attractor_tol = Some(0.005);
        c.attractors = Some(3);
        c.ensemble = Ensemble::default();
        let text = c.command();
        assert!(
            !text.contains("--transient") && !text.contains("--set"),
            "{text}"
        );
        let Command::Sweep(a) = parsed(&text) else {
            panic!("not a sweep: {text}")
        };
        let back = a.config().unwrap();
        assert_eq!(
            (back.attractor_tol, back.attractors),
            (Some(0.005), Some(3))
        );
        assert_eq!(back.ensemble, c.ensemble);
    }

    #[test]
    fn a_traces_command_line_parses_back_into_its_settings() {
        let c = TraceConfig {
            model: model(),
            times: Times {
                transient: 20.0,
                window: 10.0,
            },
            t_end: Some(45.5),
            x0: [0.25, 0.0, -2.0],
            lyapunov: true,
            ..TraceConfig::default()
        };
        let text = c.command();
        let Command::Trace(a) = parsed(&text) else {
            panic!("not a trace: {text}")
        };
        let back = a.config().unwrap();
        assert_eq!(back.model, c.model);
        assert_eq!(back.times, c.times);
        assert_eq!(
            (back.t_end, back.x0, back.lyapunov),
            (c.t_end, c.x0, c.lyapunov)
        );
    }
}
