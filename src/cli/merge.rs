//! `slidemap merge DIR`: checks that every tile of a tiled sweep's folder
//! is there under one configuration hash, then writes the map's table and
//! figures from the parts (what a sharded run's last step does;
//! [`slidemap::study::sweep::merge`]).

use super::{report, Bar, FigureArgs};
use anyhow::Result;
use clap::Args;
use slidemap::io::table::TableFormat;
use std::path::PathBuf;

#[derive(Debug, Clone, Args)]
pub struct MergeArgs {
    /// The sweep's output folder (its --out), holding manifest.json and parts/.
    pub dir: PathBuf,
    /// The map's table: map.parquet or map.csv.
    #[arg(long, value_enum, default_value_t = TableFormat::Parquet)]
    pub format: TableFormat,
    #[command(flatten)]
    pub figures: FigureArgs,
    /// Print a machine-readable summary on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: MergeArgs) -> Result<()> {
    let r = slidemap::study::sweep::merge(&a.dir, a.format, &a.figures.style(), &Bar::default())?;
    report(a.json, &r, || {
        println!(
            "merged {} tiles ({} instances) in {:.2} s; regimes {:?}; wrote {}",
            r.map.tiles, r.map.instances, r.seconds, r.map.regimes, r.out
        );
    })
}
