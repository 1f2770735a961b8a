//! The sweep study: a map finished from its tiles (the table, the
//! heatmaps and, for a basin map, the attractor labels), with what it
//! holds for run.json and the reports.

use crate::core::observe::Regime;
use crate::io::table::{write_map_table, TableFormat};
use crate::io::tiles::TileStore;
use crate::study::map::{attractor_labels, draw_attractors, draw_maps, subtitle, Attractor};
use crate::study::run::progress_bar;
use anyhow::Result;
use serde::Serialize;

/// What a finished map holds, for run.json and the reports.
#[derive(Debug, Serialize)]
pub struct MapSummary {
    pub instances: usize,
    pub tiles: usize,
    pub regimes: std::collections::BTreeMap<&'static str, usize>,
    pub flagged: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lyapunov: Option<crate::study::summary::SpectrumSummary>,
    /// A basin map's distinct attractors (labelled ones; "other" not counted).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attractors: Option<usize>,
    /// The table's file and the figures, in the folder.
    pub files: Vec<String>,
}

/// Writes the finished map into the store's folder from its parts: the
/// table (with the configuration in a Parquet table's metadata), the
/// heatmaps, and for a basin map the attractor labels. Refuses, before
/// writing anything, a folder whose tiles are not all there and whole.
/// A progress bar (on a terminal) follows the reading of the parts.
pub fn finish_map(store: &mut TileStore, format: TableFormat) -> Result<MapSummary> {
    let tiling = store.tiling();
    let pb = progress_bar((tiling.nx * tiling.ny) as u64, "reading tiles");
    let obs = store.gather(&|n| pb.inc(n))?;
    pb.finish_and_clear();
    store.clear_partials();
    // Listed before they are written, so that --overwrite finds them
    // whenever they exist.
    store.note_files(&[format.file_name().into(), "run.json".into()])?;
    let config = store.config();
    let labels = config.basin.map(|b| attractor_labels(&obs, b.tol, b.max));
    let names: Option<Vec<String>> = labels
        .as_ref()
        .map(|l| l.iter().map(Attractor::name).collect());
    let dir = store.dir();
    let mut files = vec![write_map_table(
        dir,
        format,
        &config.grid,
        config.x0,
        &obs,
        names.as_deref(),
        &store.metadata(),
    )?
    .to_string()];
    let subtitle = subtitle(&config.grid, config.backlash);
    files.extend(draw_maps(dir, &config.grid, &obs, &subtitle)?);
    if let Some(labels) = &labels {
        files.extend(draw_attractors(dir, &config.grid, labels, &subtitle)?);
    }
    let attractors = labels.as_ref().map(|l| {
        l.iter()
            .filter_map(|a| match a {
                Attractor::Label(k) => Some(*k as usize + 1),
                _ => None,
            })
            .max()
            .unwrap_or(0)
    });
    store.note_files(&files)?;
    let mut regimes = std::collections::BTreeMap::new();
    for r in Regime::ALL {
        regimes.insert(r.name(), obs.iter().filter(|o| o.regime == r).count());
    }
    Ok(MapSummary {
        instances: obs.len(),
        tiles: store.tiling().count(),
        regimes,
        flagged: obs.iter().filter(|o| o.flags.any()).count(),
        lyapunov: crate::study::summary::SpectrumSummary::of(&obs),
        attractors,
        files,
    })
}
