//! A map's table: its columns (indices, the 15 parameters, the initial
//! state, the observables), one row per instance, and writing it as
//! Parquet or CSV.

use crate::core::grid::{Grid, STATE_AXES};
use crate::core::model::{Params, PARAM_NAMES};
use crate::core::observe::{Cell, Kind, Observables};
use crate::io::dataset::ParquetTable;
use crate::io::export::{cell_text, Table, WriteError};
use std::path::Path;

/// The map table's columns, name and kind: indices, the parameters, the
/// initial state, the observable columns (with the Lyapunov spectrum's if
/// `lyapunov`), and the attractor label of a basin map if `attractors`.
pub fn map_columns(lyapunov: bool, attractors: bool) -> Vec<(&'static str, Kind)> {
    let mut c = vec![("ix", Kind::Count), ("iy", Kind::Count)];
    c.extend(PARAM_NAMES.iter().map(|&n| (n, Kind::Real)));
    c.extend(STATE_AXES.iter().map(|&n| (n, Kind::Real)));
    c.extend(Observables::columns(lyapunov).map(|col| (col.name, col.kind())));
    if attractors {
        c.push(("attractor", Kind::Text));
    }
    c
}

/// One row of the map, in [`map_columns`] order.
pub(crate) fn map_cells<'a>(
    (ix, iy): (usize, usize),
    p: &Params,
    x0: [f64; 3],
    o: &Observables,
    attractor: Option<&'a str>,
) -> Vec<Cell<'a>> {
    let mut r = vec![Cell::Count(ix as u32), Cell::Count(iy as u32)];
    r.extend(p.to_array().iter().map(|&v| Cell::Real(v)));
    r.extend(x0.iter().map(|&v| Cell::Real(v)));
    for c in o.cells() {
        r.push(c);
    }
    r.extend(attractor.map(Cell::Text));
    r
}

/// The file format of a map's table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum TableFormat {
    /// map.parquet: typed columns, the configuration in its metadata.
    #[default]
    Parquet,
    /// map.csv: one text row per instance.
    Csv,
}

impl TableFormat {
    pub(crate) fn file_name(self) -> &'static str {
        match self {
            TableFormat::Parquet => "map.parquet",
            TableFormat::Csv => "map.csv",
        }
    }
}

/// Writes the map's table into `dir` (map.parquet or map.csv), row by
/// row in instance order, from the base initial state `x0`, with the
/// attractor labels of a basin map; a Parquet table carries `metadata`.
/// Returns the file's name.
pub fn write_map_table(
    dir: &Path,
    format: TableFormat,
    grid: &Grid,
    x0: [f64; 3],
    obs: &[Observables],
    attractors: Option<&[String]>,
    metadata: &[(String, String)],
) -> Result<&'static str, WriteError> {
    let lyapunov = obs.first().is_some_and(|o| o.lyapunov.is_some());
    let columns = map_columns(lyapunov, attractors.is_some());
    let path = dir.join(format.file_name());
    let rows = obs.iter().enumerate().map(|(k, o)| {
        let (ix, iy, p) = grid.instance(k);
        let label = attractors.map(|n| n[k].as_str());
        map_cells((ix, iy), &p, grid.x0_of(k, x0), o, label)
    });
    match format {
        TableFormat::Csv => {
            let header: Vec<&str> = columns.iter().map(|c| c.0).collect();
            let mut table = Table::create(&path, &header)?;
            for row in rows {
                table.row(row.into_iter().map(cell_text))?;
            }
            table.save()?;
        }
        TableFormat::Parquet => {
            let mut table = ParquetTable::create(&path, &columns, metadata)?;
            for row in rows {
                table.row(&row)?;
            }
            table.save()?;
        }
    }
    Ok(format.file_name())
}
