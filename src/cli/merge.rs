//! `slidemap merge DIR`: checks that every tile of a tiled sweep's folder
//! is there under one configuration hash, then writes the map's table and
//! figures from the parts (what a sharded run's last step does;
//! [`slidemap::study::sweep::merge`], or for a model file's map
//! [`slidemap::study::model_map::merge`]).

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
    /// The most rows map.parquet holds in one file: a map with more is
    /// written as a Parquet dataset, a folder map.parquet/ of part files
    /// of at most this many rows each, which pyarrow, pandas, polars and
    /// DuckDB read as one table.
    #[arg(long, value_name = "N", default_value_t = slidemap::io::table::FILE_ROWS, value_parser = clap::value_parser!(u64).range(1..))]
    pub file_rows: u64,
    #[command(flatten)]
    pub figures: FigureArgs,
    /// Print a machine-readable summary on stdout.
    #[arg(long)]
    pub json: bool,
    /// The model the parts must be of (a file, or a shipped model's
    /// name): parts of another are refused.
    #[arg(long = "model", value_name = "FILE|NAME")]
    pub model: Option<String>,
}

pub fn run(a: MergeArgs) -> Result<()> {
    let model_map = matches!(
        slidemap::io::tiles::AnyManifest::read(&a.dir),
        Ok(slidemap::io::tiles::AnyManifest::Model(_))
    );
    let mut law = slidemap::Backlash::Cubic;
    let system = match &a.model {
        Some(text) => super::model::engine(text, &mut law, false)?,
        None => None,
    };
    if let (Some(system), false) = (&system, model_map) {
        if let Ok(slidemap::io::tiles::AnyManifest::Paper(_)) =
            slidemap::io::tiles::AnyManifest::read(&a.dir)
        {
            anyhow::bail!(
                "{}: its parts are of the paper's system, not of --model '{}' (hash {}); nothing was merged",
                a.dir.display(),
                system.id,
                system.hash
            );
        }
    }
    if model_map || system.is_some() {
        let r = slidemap::study::model_map::merge(
            &a.dir,
            system.as_ref(),
            (a.format, a.file_rows),
            &a.figures.style(),
            &Bar::default(),
        )?;
        return report(a.json, &r, || {
            println!(
                "merged {} tiles ({} instances) in {:.2} s; regimes {:?}; {} diverged; wrote {}{}",
                r.tiles,
                r.instances,
                r.seconds,
                r.regimes,
                r.diverged,
                r.out,
                dataset_words(r.table_files, a.file_rows)
            );
        });
    }
    if let Some(text) = &a.model {
        // The paper's files are compiled: their parts are the built-in
        // engine's, of one backlash law.
        let found = slidemap::io::tiles::TileStore::load(&a.dir)?
            .config()
            .backlash;
        if found != law {
            anyhow::bail!(
                "{}: its parts are of the paper's system with the {found} backlash law, not of --model '{text}' (the {law} law); nothing was merged",
                a.dir.display()
            );
        }
    }
    let r = slidemap::study::sweep::merge(
        &a.dir,
        (a.format, a.file_rows),
        &a.figures.style(),
        &Bar::default(),
    )?;
    report(a.json, &r, || {
        println!(
            "merged {} tiles ({} instances) in {:.2} s; regimes {:?}; wrote {}{}",
            r.map.tiles,
            r.map.instances,
            r.seconds,
            r.map.regimes,
            r.out,
            dataset_words(r.map.table_files, a.file_rows)
        );
    })
}

/// What the summary line says of a table written as a Parquet dataset of
/// `files` part files; nothing for one file.
fn dataset_words(files: usize, file_rows: u64) -> String {
    if files > 1 {
        format!(" (map.parquet is a Parquet dataset: a folder of {files} part files of at most {file_rows} rows each)")
    } else {
        String::new()
    }
}
