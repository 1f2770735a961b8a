//! `slidemap sweep`: a 2-D map over any two parameters, computed tile by
//! tile into the output folder (resumable, shardable), then written as one
//! table (Parquet or CSV), one heatmap per observable and run.json.

use super::{BackendArgs, EnsembleArgs, OutputArgs};
use anyhow::{bail, Result};
use clap::Args;
use serde::Serialize;
use slidemap::io::output::{Command, Found, OutDir, RunInfo};
use slidemap::io::table::TableFormat;
use slidemap::io::tiles::MAX_ATTRACTORS;
use slidemap::io::tiles::{default_tile, Basin, MapConfig, Shard, TileStore};
use slidemap::study::run::{progress_bar, run_instances};
use slidemap::study::sweep::{finish_map, MapSummary};
use std::time::Instant;

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct SweepArgs {
    /// The x axis, NAME=START:END:COUNT.
    #[arg(long, default_value = "fs=0:3:256")]
    pub x: String,
    /// The y axis, NAME=START:END:COUNT.
    #[arg(long, default_value = "f0=2:5:256")]
    pub y: String,
    /// Basin maps (an initial-state axis): two instances land on the same
    /// attractor when their periods agree and their orbits' extrema agree
    /// to this (relative) tolerance.
    #[arg(long)]
    pub attractor_tol: Option<f64>,
    /// Basin maps: the most attractors labelled (1 to 8); later ones are "other".
    #[arg(long)]
    pub attractors: Option<usize>,
    /// Tile size, N or WxH cells (default: about 2^30 instance-steps a
    /// tile, a few seconds on a CPU; at least 512 on a GPU). Finished tiles
    /// are kept, so a rerun of the same command resumes.
    #[arg(long, value_name = "N|WxH")]
    pub tile: Option<String>,
    /// Run only shard K of N (0 <= K < N): tiles t with t mod N = K. Without
    /// it, SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX give the shard.
    /// Shards write their tiles only; `slidemap merge` makes the map.
    #[arg(long, value_name = "K/N", allow_hyphen_values = true)]
    pub shard: Option<String>,
    /// The shard count for JOB_COMPLETION_INDEX (else SLIDEMAP_SHARDS).
    #[arg(long, value_name = "N", conflicts_with = "shard")]
    pub shards: Option<usize>,
    /// Replace a sweep of another configuration in --out.
    #[arg(long)]
    pub overwrite: bool,
    /// The map's table: map.parquet or map.csv.
    #[arg(long, value_enum, default_value_t = TableFormat::Parquet)]
    pub format: TableFormat,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

/// What a sweep reports: the map and how this run went.
#[derive(Debug, Serialize)]
struct SweepSummary {
    /// What the run does (its first line on stderr).
    plan: String,
    #[serde(flatten)]
    map: Option<MapSummary>,
    backend: String,
    device: String,
    hash: String,
    tile: [usize; 2],
    /// The tiles this run computed, and those it found done.
    computed: usize,
    skipped: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    shard: Option<Shard>,
    seconds: f64,
    instance_steps_per_second: f64,
    out: String,
}

/// Parses `--tile N` or `--tile WxH`.
pub fn tile_arg(text: &str) -> Result<[usize; 2]> {
    let side = |t: &str| -> Option<usize> { t.trim().parse().ok().filter(|&n| n > 0) };
    let tile = match text.split_once(['x', 'X']) {
        Some((w, h)) => side(w).zip(side(h)).map(|(w, h)| [w, h]),
        None => side(text).map(|n| [n, n]),
    };
    tile.ok_or_else(|| {
        anyhow::anyhow!(
            "--tile '{text}' must be N or WxH with whole numbers > 0, such as 64 or 128x32"
        )
    })
}

/// The shard this process runs: `--shard`, else the job array's environment.
fn shard_arg(a: &SweepArgs) -> Result<Option<Shard>> {
    if let Some(text) = &a.shard {
        return Ok(Some(Shard::parse(text)?));
    }
    if let Some(n) = a.shards {
        if n == 0 {
            bail!("--shards 0 must be at least 1");
        }
        if std::env::var_os("JOB_COMPLETION_INDEX").is_none() {
            bail!("--shards {n} counts the shards of a Kubernetes Indexed Job, but JOB_COMPLETION_INDEX is not set; to run one shard by hand, give --shard K/{n}");
        }
    }
    Ok(Shard::from_env(|k| std::env::var_os(k), a.shards)?)
}

/// The settings of `a` that are the command line's defaults, by flag
/// (as [`MapConfig`] names them in a mismatch).
fn defaults(a: &SweepArgs) -> Vec<String> {
    let e = &a.ensemble;
    let defaulted = [
        ("--x", a.x == "fs=0:3:256"),
        ("--y", a.y == "f0=2:5:256"),
        ("--tile", a.tile.is_none()),
        ("--transient", e.horizon.transient == 200.0),
        ("--window", e.horizon.window == 100.0),
        (
            "--steps-per-period",
            e.scheme.steps_per_period == slidemap::ensemble::DEFAULT_STEPS_PER_PERIOD,
        ),
        (
            "--event-cap",
            e.scheme.event_cap == slidemap::ensemble::DEFAULT_EVENT_CAP,
        ),
        ("--x0", e.scheme.x0 == "0,0,0"),
        ("--lyapunov", !e.scheme.lyapunov),
        (
            "--backlash",
            e.model.backlash == slidemap::core::model::Backlash::Cubic,
        ),
        (
            "--precision",
            a.device.precision == slidemap::ensemble::Precision::F32,
        ),
        (
            "--backend",
            a.device.backend == slidemap::ensemble::BackendChoice::Auto,
        ),
        ("--attractor-tol", a.attractor_tol.is_none()),
        ("--attractors", a.attractors.is_none()),
    ];
    let set: Vec<String> = e
        .model
        .set
        .iter()
        .filter_map(|s| slidemap::core::parse::assignment(s).ok().map(|(n, _)| n))
        .collect();
    let params = slidemap::core::model::PARAM_NAMES
        .iter()
        .filter(|n| !set.iter().any(|s| s == *n))
        .map(|n| format!("--set {n}"));
    defaulted
        .iter()
        .filter(|d| d.1)
        .map(|d| d.0.to_string())
        .chain(params)
        .collect()
}

pub fn run(a: SweepArgs) -> Result<()> {
    let setup = a.ensemble.setup()?;
    let (base, horizon, x0) = (setup.base, setup.horizon, setup.x0);
    let grid = super::grid_arg(&a.x, &a.y, base)?;
    super::not_swept(&a.ensemble.model, &[&grid.x.name, &grid.y.name])?;
    let basin = if grid.has_state_axis() {
        let tol = a.attractor_tol.unwrap_or(1e-2);
        if !(tol.is_finite() && tol > 0.0) {
            bail!("--attractor-tol {tol} must be a finite number > 0");
        }
        let max = a.attractors.unwrap_or(MAX_ATTRACTORS);
        if !(1..=MAX_ATTRACTORS).contains(&max) {
            bail!("--attractors {max} must be 1 to {MAX_ATTRACTORS}");
        }
        Some(Basin { tol, max })
    } else if a.attractor_tol.is_some() || a.attractors.is_some() {
        bail!("--attractor-tol and --attractors label a basin map: sweep x1_0, x2_0 or x3_0 on an axis");
    } else {
        None
    };
    let tile = a.tile.as_deref().map(tile_arg).transpose()?;
    let shard = shard_arg(&a)?.filter(|s| s.count > 1);
    let dir = a.output.dir("out/sweep");
    // Before the backend opens (seconds on a software GPU).
    OutDir::check(&dir, Command::Sweep)?;
    let (backend, note) = a.device.open_quiet()?;
    let kind = backend
        .label()
        .split('-')
        .next()
        .unwrap_or_default()
        .to_string();
    let scheme = &a.ensemble.scheme;
    let steps = horizon.total_periods() as u64 * scheme.steps_per_period as u64;
    let tile = tile.unwrap_or(default_tile(
        grid.x.count,
        grid.y.count,
        steps,
        kind != "cpu",
    ));
    let config = MapConfig {
        tile,
        grid,
        backlash: a.ensemble.model.backlash,
        horizon,
        steps_per_period: scheme.steps_per_period,
        event_cap: scheme.event_cap,
        lyapunov: scheme.lyapunov,
        x0,
        precision: a.device.precision,
        backend: kind,
        version: slidemap::io::export::VERSION.into(),
        basin,
    };
    let tiling = config.tiling();
    let mut plan = config.plan(&backend.label());
    if let Some(s) = shard {
        let owned = (0..tiling.count()).filter(|&t| s.owns(t)).count();
        plan += &format!("; shard {}/{} owns {owned} of the tiles", s.index, s.count);
    }
    eprintln!("slidemap: {plan}");
    eprintln!("slidemap: {note}");
    if let Some(s) = shard.filter(|s| s.index >= tiling.count()) {
        eprintln!(
            "slidemap: shard {}/{} owns no tile of this map's {} (tile t belongs to shard t mod {}); nothing to do",
            s.index,
            s.count,
            tiling.count(),
            s.count
        );
        if a.output.json {
            println!(
                "{}",
                serde_json::json!({ "plan": plan, "computed": 0, "shard": s })
            );
        }
        return Ok(());
    }
    // Shards write one folder together: their tiles are disjoint and
    // every file appears atomically, so only a whole-map run takes the lock.
    let (mut out, found) = OutDir::in_place(&dir, Command::Sweep, shard.is_none())?;
    let manifest = match found {
        Found::Own { manifest, .. } => manifest.map(|m| *m),
        Found::Free => None,
    };
    let mut store = TileStore::open(out.path(), &config, defaults(&a), manifest, a.overwrite)?;
    if shard.is_none() {
        store.clear_partials();
    }
    let owned: Vec<usize> = (0..tiling.count())
        .filter(|&t| shard.is_none_or(|s| s.owns(t)))
        .collect();
    let mut todo = Vec::new();
    for &t in &owned {
        if !store.is_done(t)? {
            todo.push(t);
        }
    }
    let skipped = owned.len() - todo.len();
    let cells: usize = todo
        .iter()
        .map(|&t| {
            let (_, _, w, h) = tiling.rect(t);
            w * h
        })
        .sum();
    let pb = progress_bar(steps * cells as u64, "sweep");
    let started = Instant::now();
    let grid = &config.grid;
    for &t in &todo {
        let (_, _, w, _) = tiling.rect(t);
        let cells = tiling.cells(t);
        let obs = run_instances(
            backend.as_ref(),
            cells.len(),
            |i| grid.instance(cells[i]).2,
            &|i| grid.x0_of(cells[i], x0),
            config.backlash,
            horizon,
            config.steps_per_period,
            config.event_cap,
            config.lyapunov,
            Some(w),
            &pb,
        )?;
        store.write(t, &obs)?;
    }
    let seconds = started.elapsed().as_secs_f64();
    pb.finish_and_clear();

    let map = match shard {
        None => Some(finish_map(&mut store, a.format)?),
        Some(_) => None,
    };
    if let Some(map) = &map {
        out.wrote(map.files.iter().cloned());
    }
    let summary = SweepSummary {
        plan,
        map,
        backend: backend.label(),
        device: backend.device(),
        hash: store.manifest.hash.clone(),
        tile: config.tile,
        computed: todo.len(),
        skipped,
        shard,
        seconds,
        instance_steps_per_second: (steps * cells as u64) as f64 / seconds,
        out: dir.display().to_string(),
    };
    let report = || {
        println!(
            "{} tiles of {}x{} computed, {} already done, on {} in {:.2} s ({:.3e} instance-steps/s)",
            summary.computed,
            config.tile[0],
            config.tile[1],
            summary.skipped,
            summary.backend,
            seconds,
            summary.instance_steps_per_second,
        );
        let Some(map) = &summary.map else {
            if let Some(s) = shard {
                println!(
                    "shard {}/{} of {} tiles done; when every shard is, run: slidemap merge {}",
                    s.index,
                    s.count,
                    tiling.count(),
                    dir.display()
                );
            }
            return;
        };
        println!(
            "{} instances; regimes {:?}; {} flagged; wrote {}",
            map.instances,
            map.regimes,
            map.flagged,
            dir.display()
        );
        if let Some(n) = map.attractors {
            println!("{n} attractors found (--attractor-tol, --attractors)");
        }
        if let Some(l) = &map.lyapunov {
            println!(
                "Lyapunov: lambda1 in [{:.4}, {:.4}]; dynamics {:?}",
                l.lambda1_min, l.lambda1_max, l.dynamics
            );
        }
    };
    if shard.is_some() {
        // A shard's part of the map is its tiles; merge writes the rest.
        if a.output.json {
            println!("{}", serde_json::to_string_pretty(&summary)?);
        } else {
            report();
        }
        return Ok(());
    }
    RunInfo::on_backend(&config, backend.as_ref(), seconds).finish(
        out,
        a.output.json,
        &summary,
        report,
    )
}
