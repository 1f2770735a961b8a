//! `slidemap merge DIR`: checks that every tile of a tiled sweep's folder
//! is there under one configuration hash, then writes the map's table and
//! figures from the parts (what a sharded run's last step does).

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use slidemap::io::output::{Command, OutDir, RunInfo};
use slidemap::io::table::TableFormat;
use slidemap::io::tiles::{TileError, TileStore};
use slidemap::study::sweep::{finish_map, MapSummary};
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
    // What is there, then its manifest, then every part, all before
    // anything is written.
    let mut store = match TileStore::load(&a.dir) {
        Ok(store) => store,
        // Not a folder, or another command's: said as such.
        Err(e @ TileError::NoManifest { .. }) => {
            use slidemap::io::output::OutputError;
            return Err(match slidemap::io::output::survey(&a.dir, Command::Merge) {
                Err(o @ (OutputError::NotAFolder { .. } | OutputError::OtherCommand { .. })) => {
                    o.into()
                }
                _ => e.into(),
            });
        }
        Err(e) => return Err(e.into()),
    };
    let (mut out, _) = OutDir::in_place(&a.dir, Command::Merge, true)?;
    let map = finish_map(&mut store, a.format)?;
    out.wrote(map.files.iter().cloned());
    let seconds = started.elapsed().as_secs_f64();
    let summary = MergeSummary {
        map,
        hash: store.manifest.hash.clone(),
        seconds,
        out: a.dir.display().to_string(),
    };
    let info = RunInfo {
        version: slidemap::io::export::VERSION,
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
