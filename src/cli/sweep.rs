//! `slidemap sweep`: a 2-D map over any two parameters, computed tile by
//! tile into the output folder (resumable, shardable), then written as one
//! table (Parquet or CSV), one heatmap per observable and run.json
//! ([`slidemap::study::sweep`]).

use super::{axis_arg, report, BackendArgs, Bar, EnsembleArgs, FigureArgs, OutputArgs};
use anyhow::{bail, Result};
use clap::Args;
use slidemap::io::table::TableFormat;
use slidemap::io::tiles::Shard;
use slidemap::study::sweep::{self, SweepConfig};

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct SweepArgs {
    /// The x axis, NAME=START:END:COUNT (default fs=0:3:256; with --model,
    /// a parameter of the model or a state's start such as x1_0).
    #[arg(long)]
    pub x: Option<String>,
    /// The y axis, NAME=START:END:COUNT (default f0=2:5:256).
    #[arg(long)]
    pub y: Option<String>,
    #[command(flatten)]
    pub model: super::model::ModelMapArgs,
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
    pub figures: FigureArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

/// A sweep's error; after an interruption, with how to resume it (the
/// tiles written before it stay in parts/).
pub(super) fn resumable(e: anyhow::Error, out: &std::path::Path) -> anyhow::Error {
    if !super::interrupted() {
        return e;
    }
    let tiles = std::fs::read_dir(out.join("parts")).map_or(0, |d| {
        d.flatten()
            .filter(|f| {
                let name = f.file_name().to_string_lossy().into_owned();
                name.starts_with("tile-") && name.ends_with(".parquet")
            })
            .count()
    });
    let dir = out.to_path_buf();
    e.context(super::Resumable { dir, tiles })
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
pub(super) fn shard_arg(a: &SweepArgs) -> Result<Option<Shard>> {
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

impl SweepArgs {
    /// The sweep these flags ask for, with the settings left at their defaults.
    pub fn config(&self) -> Result<SweepConfig> {
        let ensemble = self.ensemble.ensemble()?;
        Ok(SweepConfig {
            figures: self.figures.style(),
            x: axis_arg(self.x.as_deref().unwrap_or("fs=0:3:256"), "--x")?,
            y: axis_arg(self.y.as_deref().unwrap_or("f0=2:5:256"), "--y")?,
            ensemble,
            device: self.device.device(),
            tile: self.tile.as_deref().map(tile_arg).transpose()?,
            shard: shard_arg(self)?,
            attractor_tol: self.attractor_tol,
            attractors: self.attractors,
            format: self.format,
            overwrite: self.overwrite,
            out: self.output.dir("out/sweep"),
        })
    }
}

pub fn run(mut a: SweepArgs) -> Result<()> {
    if let Some(model) = &a.model.file {
        let backlash = &mut a.ensemble.model.backlash;
        if let Some(model) = super::model::engine(model, backlash, a.model.run_time())? {
            return super::model::sweep(&a, model);
        }
    }
    let config = a.config()?;
    let r = sweep::run(&config, &Bar::default()).map_err(|e| resumable(e.into(), &config.out))?;
    report(a.output.json, &r, || {
        println!(
            "{} tiles of {}x{} computed, {} already done, on {} in {:.2} s ({:.3e} instance-steps/s)",
            r.computed, r.tile[0], r.tile[1], r.skipped, r.backend, r.seconds, r.instance_steps_per_second,
        );
        let Some(map) = &r.map else {
            if let Some(s) = r.shard.filter(|_| r.computed + r.skipped > 0) {
                println!(
                    "shard {}/{} of {} tiles done; when every shard is, run: slidemap merge {}",
                    s.index, s.count, r.tiles, r.out
                );
            }
            return;
        };
        println!(
            "{} instances; regimes {:?}; {} flagged; wrote {}",
            map.instances, map.regimes, map.flagged, r.out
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
    })
}
