//! A map's table: its columns (indices, the 15 parameters, the initial
//! state, the observables), one row per instance, and their fixed category
//! lists; writing it row by row as Parquet (one file, or a Parquet
//! dataset of part files for a map too long for one) or CSV, and holding
//! it in memory column by column for a front end.

use crate::core::grid::{Grid, STATE_AXES};
use crate::core::model::{Params, PARAM_NAMES};
use crate::core::observe::{Cell, Kind, Observables, Regime};
use crate::core::spectrum::Dynamics;
use crate::core::system::System;
use crate::io::dataset::{ParquetTable, ReadError, ReadTable};
use crate::io::export::{cell_text, Table, WriteError};
use std::fs;
use std::path::{Path, PathBuf};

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

/// The most rows a map's Parquet table holds in one file: a map with more
/// is written as a Parquet dataset, a folder of part files of at most
/// this many rows each ([`PartedTable`]; about 5 GB a file).
pub const FILE_ROWS: u64 = 1 << 27;

/// A table's columns (name and kind) and its Parquet key-value metadata.
pub(crate) type Schema<'a> = (&'a [(&'a str, Kind)], &'a [(String, String)]);

/// A table streamed row by row to a temporary file beside `path` and
/// renamed into place by [`TableWriter::save`]: CSV text, Parquet with
/// `metadata`, or a Parquet dataset ([`PartedTable`]). Dropped unsaved,
/// it leaves nothing behind.
pub(crate) enum TableWriter {
    Csv(Table, PathBuf),
    Parquet(ParquetTable, PathBuf),
    Parted(PartedTable),
}

impl TableWriter {
    /// The table `path` of `rows` rows: in a Parquet dataset of part
    /// files of at most `file_rows` rows each where it has more.
    pub(crate) fn create(
        path: &Path,
        format: TableFormat,
        (columns, metadata): Schema<'_>,
        rows: u64,
        file_rows: u64,
    ) -> Result<Self, WriteError> {
        Ok(match format {
            TableFormat::Csv => {
                let header: Vec<&str> = columns.iter().map(|c| c.0).collect();
                TableWriter::Csv(Table::create(path, &header)?, path.to_path_buf())
            }
            TableFormat::Parquet if rows > file_rows => {
                TableWriter::Parted(PartedTable::create(path, columns, metadata, file_rows)?)
            }
            TableFormat::Parquet => TableWriter::Parquet(
                ParquetTable::create(path, columns, metadata)?,
                path.to_path_buf(),
            ),
        })
    }

    pub(crate) fn row(&mut self, cells: &[Cell<'_>]) -> Result<(), WriteError> {
        match self {
            TableWriter::Csv(t, _) => t.row(cells.iter().copied().map(cell_text)),
            TableWriter::Parquet(t, _) => t.row(cells),
            TableWriter::Parted(t) => t.row(cells),
        }
    }

    /// Moves the table into place, in place of an earlier map's (a file,
    /// or a dataset's folder); how many files it is.
    pub(crate) fn save(self) -> Result<usize, WriteError> {
        match self {
            TableWriter::Csv(t, path) => {
                remove_dataset(&path)?;
                t.save().map(|()| 1)
            }
            TableWriter::Parquet(t, path) => {
                remove_dataset(&path)?;
                t.save().map(|()| 1)
            }
            TableWriter::Parted(t) => t.save(),
        }
    }
}

/// Why the eager readers refuse the table `path` where it is a Parquet
/// dataset (a folder of part files, written for a map of more than
/// [`FILE_ROWS`] cells, larger than they hold): what reads it instead.
pub(crate) fn dataset_refusal(path: &Path) -> Option<String> {
    matches!(crate::io::disk::Entry::at(path), crate::io::disk::Entry::Folder).then(|| {
        format!(
            "it is a Parquet dataset, a folder of part files, as merge writes a map of more rows than a file holds ({FILE_ROWS} unless --file-rows says); open it lazily with Python's slidemap.open_map(path, chunks=...), or read it with pyarrow, polars or DuckDB"
        )
    })
}

/// Removes the Parquet dataset at `path` (a folder of part files) if there
/// is one, so that a table can take its place. Only a slidemap table's
/// dataset is removed: a folder that holds anything but part files, or
/// parts that are not all of one slidemap table (their footers' metadata
/// the same, and a slidemap table's), is refused and left as it is; a
/// symbolic link or anything else at `path` is left alone.
pub(crate) fn remove_dataset(path: &Path) -> Result<(), WriteError> {
    if !matches!(
        crate::io::disk::Entry::at(path),
        crate::io::disk::Entry::Folder
    ) {
        return Ok(());
    }
    let refused = |why: String| WriteError {
        doing: "replace",
        path: path.display().to_string(),
        why: format!("{why}; it was left as it is"),
    };
    let parts = crate::io::dataset::dataset_parts(path).map_err(refused)?;
    let (metadata, _) = crate::io::dataset::footer(path).map_err(|e| refused(e.0))?;
    if !metadata.keys().any(|k| k.starts_with("slidemap")) {
        return Err(refused(
            "its parts are not a slidemap table's (their metadata names no slidemap)".into(),
        ));
    }
    for p in parts {
        fs::remove_file(&p).map_err(WriteError::at("remove", &p))?;
    }
    fs::remove_dir_all(path).map_err(WriteError::at("remove", path))
}

/// A Parquet dataset: a table too long for one file, written as a folder
/// of part files (`part-00000.parquet`, …) of at most `file_rows` rows
/// each, every one with the table's columns and metadata, so that pyarrow,
/// pandas, polars and DuckDB read the folder as one table. It is written
/// in a hidden folder beside its path and renamed into place whole by
/// [`PartedTable::save`]; dropped unsaved, it leaves nothing behind.
pub(crate) struct PartedTable {
    tmp: PathBuf,
    target: PathBuf,
    columns: Vec<(String, Kind)>,
    metadata: Vec<(String, String)>,
    file_rows: u64,
    part: Option<(ParquetTable, u64)>,
    parts: usize,
    saved: bool,
}

impl PartedTable {
    fn create(
        target: &Path,
        columns: &[(&str, Kind)],
        metadata: &[(String, String)],
        file_rows: u64,
    ) -> Result<Self, WriteError> {
        let tmp = crate::io::export::temp_beside(target);
        fs::create_dir(&tmp).map_err(WriteError::at("create the folder", &tmp))?;
        Ok(Self {
            tmp,
            target: target.to_path_buf(),
            columns: columns.iter().map(|&(n, k)| (n.to_string(), k)).collect(),
            metadata: metadata.to_vec(),
            file_rows: file_rows.max(1),
            part: None,
            parts: 0,
            saved: false,
        })
    }

    fn row(&mut self, cells: &[Cell<'_>]) -> Result<(), WriteError> {
        if self.part.as_ref().is_none_or(|(_, n)| *n == self.file_rows) {
            if let Some((full, _)) = self.part.take() {
                full.save()?;
            }
            let kinds: Vec<(&str, Kind)> =
                self.columns.iter().map(|(n, k)| (n.as_str(), *k)).collect();
            let path = self.tmp.join(crate::io::dataset::part_name(self.parts));
            self.part = Some((ParquetTable::create(&path, &kinds, &self.metadata)?, 0));
            self.parts += 1;
        }
        let (table, n) = self.part.as_mut().expect("a part is open");
        *n += 1;
        table.row(cells)
    }

    fn save(mut self) -> Result<usize, WriteError> {
        if let Some((last, _)) = self.part.take() {
            last.save()?;
        }
        remove_dataset(&self.target)?;
        if matches!(
            crate::io::disk::Entry::at(&self.target),
            crate::io::disk::Entry::File { .. }
        ) {
            fs::remove_file(&self.target).map_err(WriteError::at("remove", &self.target))?;
        }
        fs::rename(&self.tmp, &self.target)
            .map_err(WriteError::at("move into place", &self.target))?;
        self.saved = true;
        Ok(self.parts)
    }
}

impl Drop for PartedTable {
    fn drop(&mut self) {
        if !self.saved {
            self.part = None;
            let _ = fs::remove_dir_all(&self.tmp);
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
    /// In a Parquet dataset of part files of at most `file_rows` rows
    /// where the grid has more cells.
    pub(crate) fn create(
        dir: &Path,
        (format, file_rows): (TableFormat, u64),
        (grid, x0): (&'g Grid, [f64; 3]),
        (lyapunov, basin): (bool, bool),
        metadata: &[(String, String)],
    ) -> Result<Self, WriteError> {
        let columns = map_columns(lyapunov, basin);
        let path = dir.join(format.file_name());
        let rows = grid.len() as u64;
        Ok(Self {
            table: TableWriter::create(&path, format, (&columns, metadata), rows, file_rows)?,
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

    /// Moves the table into place; how many files it is.
    pub(crate) fn save(self) -> Result<usize, WriteError> {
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
        (format, FILE_ROWS),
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
    let mut table = TableWriter::create(path, format, (&kinds, metadata), rows as u64, FILE_ROWS)?;
    let mut row = Vec::with_capacity(columns.len());
    for k in 0..rows {
        row.clear();
        row.extend(columns.iter().map(|(_, v)| v.cell(k)));
        table.row(&row)?;
    }
    table.save().map(|_| ())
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

    /// The table of a map with no row, with the spectrum's columns if
    /// `lyapunov` and, for a basin map of at most `basin_max` attractors,
    /// their column: its columns, their kinds and categories, for a
    /// reader that reads the rows itself.
    pub fn layout(lyapunov: bool, basin_max: Option<usize>) -> Self {
        let columns = map_columns(lyapunov, basin_max.is_some());
        Self::new(&columns, &map_categories(basin_max), 0)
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
