//! `slidemap merge DIR`: checks that every tile of a tiled sweep's folder
//! is there under one configuration hash, then writes the map's table and
//! figures from the parts (what a sharded run's last step does).

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use slidemap::export::{OutDir, RunInfo};
use slidemap::map::TableFormat;
use slidemap::tiles::{finish_map, MapSummary, TileStore};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Clone, Args)]
pub struct MergeArgs {
    /// The sweep's output folder (its --out), holding manifest.json and parts/.
    pub dir: PathBuf,
    /// The map's table: map.parquet or map.csv.
    #[arg(long, value_enum, default_value_t = TableFormat::Parquet)]
    pub format: TableFormat,
    /// Print a machine-readable summary on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct MergeSummary {
    #[serde(flatten)]
    map: MapSummary,
    hash: String,
    seconds: f64,
    out: String,
}

pub fn run(a: MergeArgs) -> Result<()> {
    let started = Instant::now();
    let store = TileStore::load(&a.dir)?;
    // The lock sits beside the folder, which `.` or `..` do not name.
    let dir = std::fs::canonicalize(&a.dir).unwrap_or_else(|_| a.dir.clone());
    let out = OutDir::in_place(&dir, true)?;
    let map = finish_map(&store, a.format)?;
    let seconds = started.elapsed().as_secs_f64();
    let summary = MergeSummary {
        map,
        hash: store.manifest.hash.clone(),
        seconds,
        out: a.dir.display().to_string(),
    };
    let info = RunInfo {
        command: "merge",
        version: slidemap::export::VERSION,
        config: store.config(),
        backend: store.config().backend.clone(),
        adapter: None,
        seconds,
    };
    info.finish(out, a.json, &summary, || {
        println!(
            "merged {} tiles ({} instances) in {:.2} s; regimes {:?}; wrote {}",
            summary.map.tiles,
            summary.map.instances,
            seconds,
            summary.map.regimes,
            a.dir.display()
        );
    })
}
