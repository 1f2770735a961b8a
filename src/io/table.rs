//! A map's table: its columns (indices, the 15 parameters, the initial
//! state, the observables), one row per instance, and their fixed category
//! lists; writing it as Parquet or CSV, and holding it in memory column by
//! column for a front end.

use crate::core::grid::{Grid, STATE_AXES};
use crate::core::model::{Params, PARAM_NAMES};
use crate::core::observe::{Cell, Kind, Observables, Regime};
use crate::core::spectrum::Dynamics;
use crate::core::system::System;
use crate::io::dataset::{ParquetTable, ReadError, ReadTable};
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

/// The columns of a model map's table, name and kind, for a model with
/// its states, swept over `x` and `y`, with `lyapunov` its spectrum's.
pub fn model_map_columns(
    sys: &System,
    (x, y): (&str, &str),
    lyapunov: bool,
) -> Vec<(String, Kind)> {
    let mut c: Vec<(String, Kind)> = vec![(x.into(), Kind::Real), (y.into(), Kind::Real)];
    c.extend(
        [
            ("ix", Kind::Count),
            ("iy", Kind::Count),
            ("share_minus", Kind::Real),
            ("share_plus", Kind::Real),
            ("share_sliding", Kind::Real),
            ("switches", Kind::Count),
            ("period", Kind::Count),
            ("diverged", Kind::Flag),
            ("regime", Kind::Text),
        ]
        .map(|(n, k)| (n.to_string(), k)),
    );
    c.extend(
        sys.states
            .iter()
            .map(|q| (format!("{}_end", q.name), Kind::Real)),
    );
    if lyapunov {
        c.extend((1..=sys.dimension()).map(|k| (format!("lyap{k}"), Kind::Real)));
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
    let mut r: Vec<Cell<'a>> = coordinate_cells((ix, iy), p, x0).collect();
    for c in o.cells() {
        r.push(c);
    }
    r.extend(attractor.map(Cell::Text));
    r
}

/// The first [`COORDINATES`] cells of a row: its cell's indices, its
/// parameters and its initial state.
fn coordinate_cells<'a>(
    (ix, iy): (usize, usize),
    p: &Params,
    x0: [f64; 3],
) -> impl Iterator<Item = Cell<'a>> {
    [Cell::Count(ix as u32), Cell::Count(iy as u32)]
        .into_iter()
        .chain(p.to_array().into_iter().map(Cell::Real))
        .chain(x0.into_iter().map(Cell::Real))
}

/// The columns that place a row: the indices, the parameters and the
/// initial state (the first of [`map_columns`]).
pub(crate) const COORDINATES: usize = 2 + PARAM_NAMES.len() + STATE_AXES.len();

/// Whether `found`, a row's first [`COORDINATES`] cells, are those of cell
/// `k` of `grid` from `x0` (reals to 1e-12 relative, which no rounding of
/// ours reaches and any change of a value does); why not, naming the
/// column.
pub(crate) fn coordinates_agree(
    grid: &Grid,
    k: usize,
    x0: [f64; 3],
    found: &[Cell],
) -> Result<(), String> {
    let (ix, iy, p) = grid.instance(k);
    let expected = coordinate_cells((ix, iy), &p, grid.x0_of(k, x0));
    for (column, (f, e)) in found.iter().zip(expected).enumerate() {
        let same = match (f, &e) {
            (Cell::Real(a), Cell::Real(b)) => {
                (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
            }
            (a, b) => a == b,
        };
        if !same {
            let (name, _) = map_columns(false, false)[column];
            return Err(format!(
                "its {name} is {}, where cell ({ix}, {iy}) of the configuration's grid has {}",
                cell_text(*f),
                cell_text(e)
            ));
        }
    }
    Ok(())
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

/// A table streamed row by row to a temporary file beside `path` and
/// renamed into place by [`TableWriter::save`]: CSV text, or Parquet with
/// `metadata`. Dropped unsaved, it leaves nothing behind.
pub(crate) enum TableWriter {
    Csv(Table),
    Parquet(ParquetTable),
}

impl TableWriter {
    pub(crate) fn create(
        path: &Path,
        format: TableFormat,
        columns: &[(&str, Kind)],
        metadata: &[(String, String)],
    ) -> Result<Self, WriteError> {
        Ok(match format {
            TableFormat::Csv => {
                let header: Vec<&str> = columns.iter().map(|c| c.0).collect();
                TableWriter::Csv(Table::create(path, &header)?)
            }
            TableFormat::Parquet => {
                TableWriter::Parquet(ParquetTable::create(path, columns, metadata)?)
            }
        })
    }

    pub(crate) fn row(&mut self, cells: &[Cell<'_>]) -> Result<(), WriteError> {
        match self {
            TableWriter::Csv(t) => t.row(cells.iter().copied().map(cell_text)),
            TableWriter::Parquet(t) => t.row(cells),
        }
    }

    pub(crate) fn save(self) -> Result<(), WriteError> {
        match self {
            TableWriter::Csv(t) => t.save(),
            TableWriter::Parquet(t) => t.save(),
        }
    }
}

/// The map's table in `dir` (map.parquet or map.csv), written row by row
/// in instance order as the cells come ([`MapTableWriter::push`]).
pub(crate) struct MapTableWriter<'g> {
    table: TableWriter,
    grid: &'g Grid,
    x0: [f64; 3],
}

impl<'g> MapTableWriter<'g> {
    /// The table of `grid`'s cells from the base initial state `x0`, with
    /// the Lyapunov spectrum's columns if `lyapunov` and a basin map's
    /// attractor column if `basin`; a Parquet table carries `metadata`.
    pub(crate) fn create(
        dir: &Path,
        format: TableFormat,
        (grid, x0): (&'g Grid, [f64; 3]),
        (lyapunov, basin): (bool, bool),
        metadata: &[(String, String)],
    ) -> Result<Self, WriteError> {
        let columns = map_columns(lyapunov, basin);
        Ok(Self {
            table: TableWriter::create(&dir.join(format.file_name()), format, &columns, metadata)?,
            grid,
            x0,
        })
    }

    /// Cell `k`'s row (the next in instance order): its observables `o`
    /// and a basin map's attractor `label`.
    pub(crate) fn push(
        &mut self,
        k: usize,
        o: &Observables,
        label: Option<&str>,
    ) -> Result<(), WriteError> {
        let (ix, iy, p) = self.grid.instance(k);
        let row = map_cells((ix, iy), &p, self.grid.x0_of(k, self.x0), o, label);
        self.table.row(&row)
    }

    pub(crate) fn save(self) -> Result<(), WriteError> {
        self.table.save()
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
    let mut table = MapTableWriter::create(
        dir,
        format,
        (grid, x0),
        (lyapunov, attractors.is_some()),
        metadata,
    )?;
    for (k, o) in obs.iter().enumerate() {
        table.push(k, o, attractors.map(|n| n[k].as_str()))?;
    }
    table.save()?;
    Ok(format.file_name())
}

/// Writes `columns`, held in memory, as the table `path` in `format`, row
/// by row; a Parquet table carries `metadata`.
pub(crate) fn write_columns(
    path: &Path,
    format: TableFormat,
    columns: &[(String, Values)],
    metadata: &[(String, String)],
) -> Result<(), WriteError> {
    let rows = columns.first().map_or(0, |c| c.1.len());
    let kinds: Vec<(&str, Kind)> = columns
        .iter()
        .map(|(n, v)| (n.as_str(), v.kind()))
        .collect();
    let mut table = TableWriter::create(path, format, &kinds, metadata)?;
    let mut row = Vec::with_capacity(columns.len());
    for k in 0..rows {
        row.clear();
        row.extend(columns.iter().map(|(_, v)| v.cell(k)));
        table.row(&row)?;
    }
    table.save()
}

/// Every categorical column's full category list, in code order: the
/// regimes, the dynamics classes and a basin map's attractor labels (`max`
/// of them, then `other` and `diverged`). A table's categories are these
/// whichever classes it holds, so that two maps' columns agree.
pub fn map_categories(basin_max: Option<usize>) -> Vec<(&'static str, Vec<String>)> {
    let names = |n: &[&str]| n.iter().map(|s| s.to_string()).collect();
    let mut c = vec![
        ("regime", names(&Regime::ALL.map(Regime::name)[..])),
        ("dynamics", names(&Dynamics::NAMES)),
    ];
    if let Some(max) = basin_max {
        let mut labels: Vec<String> = (0..max).map(|k| k.to_string()).collect();
        labels.extend(["other".into(), "diverged".into()]);
        c.push(("attractor", labels));
    }
    c
}

/// One column of a table held in memory.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    Real(Vec<f64>),
    Count(Vec<u32>),
    Flag(Vec<bool>),
    /// Codes into `categories`; a text outside the fixed list (a file of
    /// another version) is added at the end.
    Text {
        codes: Vec<u16>,
        categories: Vec<String>,
    },
}

impl Values {
    /// Row `k`'s value as a cell.
    pub fn cell(&self, k: usize) -> Cell<'_> {
        match self {
            Values::Real(v) => Cell::Real(v[k]),
            Values::Count(v) => Cell::Count(v[k]),
            Values::Flag(v) => Cell::Flag(v[k]),
            Values::Text { codes, categories } => Cell::Text(&categories[codes[k] as usize]),
        }
    }

    /// A column of `kind` with room for `rows` values.
    fn new(kind: Kind, categories: Vec<String>, rows: usize) -> Self {
        match kind {
            Kind::Real => Values::Real(Vec::with_capacity(rows)),
            Kind::Count => Values::Count(Vec::with_capacity(rows)),
            Kind::Flag => Values::Flag(Vec::with_capacity(rows)),
            Kind::Text => Values::Text {
                codes: Vec::with_capacity(rows),
                categories,
            },
        }
    }

    /// The values in the order `rows` gives (value k is row `rows[k]`'s).
    fn permute(&mut self, rows: &[usize]) {
        fn pick<T: Copy>(v: &mut Vec<T>, rows: &[usize]) {
            *v = rows.iter().map(|&r| v[r]).collect();
        }
        match self {
            Values::Real(v) => pick(v, rows),
            Values::Count(v) => pick(v, rows),
            Values::Flag(v) => pick(v, rows),
            Values::Text { codes, .. } => pick(codes, rows),
        }
    }

    /// How many values it holds.
    pub fn len(&self) -> usize {
        match self {
            Values::Real(v) => v.len(),
            Values::Count(v) => v.len(),
            Values::Flag(v) => v.len(),
            Values::Text { codes, .. } => codes.len(),
        }
    }

    /// Whether it holds no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The kind of its values.
    pub fn kind(&self) -> Kind {
        match self {
            Values::Real(_) => Kind::Real,
            Values::Count(_) => Kind::Count,
            Values::Flag(_) => Kind::Flag,
            Values::Text { .. } => Kind::Text,
        }
    }

    /// The bytes one value of a column of `kind` takes in memory.
    pub fn cell_bytes(kind: Kind) -> usize {
        match kind {
            Kind::Real => 8,
            Kind::Count => 4,
            Kind::Flag => 1,
            Kind::Text => 2,
        }
    }

    /// The bytes the column's values take, as allocated.
    pub fn bytes(&self) -> usize {
        match self {
            Values::Real(v) => v.capacity() * 8,
            Values::Count(v) => v.capacity() * 4,
            Values::Flag(v) => v.capacity(),
            Values::Text { codes, categories } => {
                codes.capacity() * 2 + categories.iter().map(|c| c.capacity()).sum::<usize>()
            }
        }
    }

    /// Appends a cell of the column's kind (the rows come from the same
    /// column list, so kinds always agree).
    fn push(&mut self, cell: Cell<'_>) {
        match (self, cell) {
            (Values::Real(v), Cell::Real(x)) => v.push(x),
            (Values::Count(v), Cell::Count(x)) => v.push(x),
            (Values::Flag(v), Cell::Flag(x)) => v.push(x),
            (Values::Text { codes, categories }, Cell::Text(x)) => {
                let code = match categories.iter().position(|c| c == x) {
                    Some(k) => k,
                    None => {
                        categories.push(x.to_string());
                        categories.len() - 1
                    }
                };
                codes.push(code as u16);
            }
            (v, c) => unreachable!("a {:?} cell in a column of {v:?}", c.kind()),
        }
    }
}

/// A map's table in memory, column by column: what a front end (the
/// Python package) hands on as arrays. The same rows as the table files,
/// made by the same code.
#[derive(Debug, Clone, PartialEq)]
pub struct MapTable {
    pub columns: Vec<(&'static str, Values)>,
    /// The Parquet table's key-value metadata.
    pub metadata: Vec<(String, String)>,
}

impl MapTable {
    /// An empty table of `columns`, the categorical ones with `categories`.
    fn new(
        columns: &[(&'static str, Kind)],
        categories: &[(&str, Vec<String>)],
        rows: usize,
    ) -> Self {
        let fixed = |name: &str| {
            categories
                .iter()
                .find(|c| c.0 == name)
                .map_or(Vec::new(), |c| c.1.clone())
        };
        Self {
            columns: columns
                .iter()
                .map(|&(name, kind)| (name, Values::new(kind, fixed(name), rows)))
                .collect(),
            metadata: Vec::new(),
        }
    }

    fn push(&mut self, row: &[Cell<'_>]) {
        for ((_, v), &c) in self.columns.iter_mut().zip(row) {
            v.push(c);
        }
    }

    /// The table of a computed map over `grid` from the base initial state
    /// `x0`, with a basin map's attractor labels (of at most `basin_max`),
    /// as [`write_map_table`] would write it; its metadata is left empty.
    pub fn of_map(
        grid: &Grid,
        x0: [f64; 3],
        obs: &[Observables],
        attractors: Option<&[String]>,
        basin_max: Option<usize>,
    ) -> Self {
        let lyapunov = obs.first().is_some_and(|o| o.lyapunov.is_some());
        let columns = map_columns(lyapunov, attractors.is_some());
        let mut table = Self::new(&columns, &map_categories(basin_max), obs.len());
        for (k, o) in obs.iter().enumerate() {
            let (ix, iy, p) = grid.instance(k);
            let label = attractors.map(|n| n[k].as_str());
            table.push(&map_cells((ix, iy), &p, grid.x0_of(k, x0), o, label));
        }
        table
    }

    /// The table of a map file read back, every column checked to be what
    /// the writer writes, with the file's metadata.
    pub fn of_file(file: ReadTable, basin_max: Option<usize>) -> Result<Self, ReadError> {
        let columns = map_columns(file.has("lyap1"), file.has("attractor"));
        file.exactly(&columns)?;
        let mut table = Self::new(&columns, &map_categories(basin_max), file.rows());
        file.for_each_row(&columns, |row| {
            table.push(row);
            Ok(())
        })?;
        table.metadata = file.metadata.into_iter().collect();
        Ok(table)
    }

    /// The table with every row in its cell's place (row iy·nx + ix of
    /// `grid`), whatever order the file had them in: refused where a cell
    /// is outside the grid, twice or missing, or where a row's parameters
    /// or initial state are not its cell's on `grid` from `x0`.
    pub fn placed(mut self, grid: &Grid, x0: [f64; 3]) -> Result<Self, ReadError> {
        let (nx, ny) = (grid.x.count, grid.y.count);
        let cells = nx * ny;
        let rows = self.rows();
        if rows != cells {
            return Err(ReadError(format!(
                "it has {rows} rows where its grid has {cells} cells ({nx} by {ny})"
            )));
        }
        let index = |name: &str| match self.columns.iter().find(|c| c.0 == name) {
            Some((_, Values::Count(v))) => Ok(v),
            _ => Err(ReadError(format!(
                "it has no column {name} of cell indices"
            ))),
        };
        let (ix, iy) = (index("ix")?, index("iy")?);
        // The row of each cell.
        let mut row_of = vec![usize::MAX; cells];
        for r in 0..rows {
            let (x, y) = (ix[r] as usize, iy[r] as usize);
            if x >= nx || y >= ny {
                return Err(ReadError(format!(
                    "row {r} is cell ({x}, {y}), outside its {nx} by {ny} grid"
                )));
            }
            let k = y * nx + x;
            if row_of[k] != usize::MAX {
                return Err(ReadError(format!(
                    "rows {} and {r} are both cell ({x}, {y}) (and so a cell is missing)",
                    row_of[k]
                )));
            }
            row_of[k] = r;
        }
        // As many rows as cells, none twice: every cell is there.
        for (k, &r) in row_of.iter().enumerate() {
            let found: Vec<Cell> = self.columns[..COORDINATES]
                .iter()
                .map(|(_, v)| v.cell(r))
                .collect();
            coordinates_agree(grid, k, x0, &found)
                .map_err(|why| ReadError(format!("row {r}: {why}")))?;
        }
        for (_, values) in &mut self.columns {
            values.permute(&row_of);
        }
        Ok(self)
    }

    /// Each row's observables, as the integrators gave them (the table's
    /// observable columns read back).
    pub fn observables(&self) -> Vec<Observables> {
        let lyapunov = self.columns.iter().any(|c| c.0 == "lyap1");
        let columns: Vec<_> = Observables::columns(lyapunov)
            .filter_map(|c| Some((c, &self.columns.iter().find(|t| t.0 == c.name)?.1)))
            .collect();
        (0..self.rows())
            .map(|k| {
                let mut o = Observables::BLANK;
                for (column, values) in &columns {
                    // Kinds agree: the table was made from these columns.
                    let _ = (column.set)(&mut o, values.cell(k));
                }
                o
            })
            .collect()
    }

    /// The number of rows.
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, v)| match v {
            Values::Real(v) => v.len(),
            Values::Count(v) => v.len(),
            Values::Flag(v) => v.len(),
            Values::Text { codes, .. } => codes.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn categories_are_in_code_order_and_a_table_codes_into_them() {
        let cats = map_categories(Some(2));
        let regimes = &cats.iter().find(|c| c.0 == "regime").unwrap().1;
        for r in Regime::ALL {
            assert_eq!(regimes[r.code() as usize], r.name());
        }
        let labels = &cats.iter().find(|c| c.0 == "attractor").unwrap().1;
        assert_eq!(labels, &["0", "1", "other", "diverged"]);
        assert!(map_categories(None).iter().all(|c| c.0 != "attractor"));

        let grid = Grid::new(
            crate::core::grid::Axis::parse("fs=1:2:3").unwrap(),
            crate::core::grid::Axis::parse("f0=2:3:2").unwrap(),
            Params::default(),
        )
        .unwrap();
        let mut obs = vec![Observables::BLANK; 6];
        obs[4].regime = Regime::Stick;
        let table = MapTable::of_map(&grid, [0.0; 3], &obs, None, None);
        assert_eq!(table.rows(), 6);
        let names: Vec<&str> = table.columns.iter().map(|c| c.0).collect();
        let wanted: Vec<&str> = map_columns(false, false).iter().map(|c| c.0).collect();
        assert_eq!(names, wanted);
        let (_, regime) = table.columns.iter().find(|c| c.0 == "regime").unwrap();
        let Values::Text { codes, categories } = regime else {
            panic!("regime is text")
        };
        assert_eq!(categories, regimes, "the full list, whatever occurs");
        assert_eq!(categories[codes[4] as usize], "stick");
        let (_, fs) = table.columns.iter().find(|c| c.0 == "fs").unwrap();
        assert_eq!(fs, &Values::Real(vec![1.0, 1.5, 2.0, 1.0, 1.5, 2.0]));
    }

    #[test]
    fn a_tables_observables_are_the_ones_it_was_made_of() {
        let grid = Grid::new(
            crate::core::grid::Axis::parse("fs=1:2:2").unwrap(),
            crate::core::grid::Axis::parse("f0=2:3:2").unwrap(),
            Params::default(),
        )
        .unwrap();
        let mut obs = vec![Observables::BLANK; 4];
        for (k, o) in obs.iter_mut().enumerate() {
            o.duty = 0.25 * k as f64;
            o.period = k as u32;
            o.x3_max = -1.5 * k as f64;
            o.flags.event_cap = k == 2;
        }
        obs[3].regime = Regime::Stick;
        let text = |o: &[Observables]| -> Vec<Vec<String>> {
            o.iter()
                .map(|o| o.cells().map(cell_text).collect())
                .collect()
        };
        let table = MapTable::of_map(&grid, [0.0; 3], &obs, None, None);
        assert_eq!(text(&table.observables()), text(&obs));
    }
}
