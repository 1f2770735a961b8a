//! Tables as Parquet files: typed columns (unsigned integers for indices
//! and counters, doubles, booleans, and dictionary-encoded text such as the
//! regime), key-value metadata for the configuration, and the Arrow schema
//! Arrow readers look for; written to a temporary name beside the target
//! and renamed into place when complete; the reader that turns such a
//! file back into cells; and the footer and part files of a Parquet
//! dataset, a folder of such files that holds one long table.
//!
//! It uses the parquet crate's column writers and readers directly, with
//! the writer settings, row groups and column chunks of arrow-rs's
//! `ArrowWriter`, so that a file has the same bytes as when it was written
//! through arrow-rs (whose Arrow arrays cost minutes of build and nothing
//! here needs).

use crate::core::observe::{Cell, Kind};
use crate::io::arrow_schema;
use crate::io::export::{TempFile, WriteError};
use parquet::basic::{
    Compression, ConvertedType, IntType, LogicalType, Repetition, Type as Physical,
};
use parquet::column::page::{CompressedPage, PageWriteSpec, PageWriter};
use parquet::column::reader::{get_typed_column_reader, ColumnReaderImpl};
use parquet::column::writer::{get_column_writer, get_typed_column_writer_mut, ColumnWriter};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DataType, DoubleType, Int32Type};
use parquet::errors::ParquetError;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{WriterProperties, WriterPropertiesPtr};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::{SerializedFileWriter, SerializedPageWriter, TrackedWrite};
use parquet::schema::types::{ColumnDescriptor, SchemaDescriptor, Type};
use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Rows gathered before they go to the column writers: bounds the
/// writer's memory whatever the table's size.
const BATCH: usize = 1 << 16;

/// Rows per row group: arrow-rs's default, a whole number of batches.
const ROW_GROUP: usize = 1 << 20;

/// Distinct texts a column may hold: its dictionary keys are `int8`.
const TEXTS: usize = 128;

/// The Parquet type of a column: doubles, unsigned 32-bit integers,
/// booleans, or UTF-8 text; never null.
fn parquet_type(name: &str, kind: Kind) -> Result<Type, ParquetError> {
    let (physical, logical) = match kind {
        Kind::Real => (Physical::DOUBLE, None),
        Kind::Count => (Physical::INT32, Some(LogicalType::integer(32, false))),
        Kind::Flag => (Physical::BOOLEAN, None),
        Kind::Text => (Physical::BYTE_ARRAY, Some(LogicalType::String)),
    };
    Type::primitive_type_builder(name, physical)
        .with_logical_type(logical)
        .with_repetition(Repetition::REQUIRED)
        .build()
}

/// The Arrow name of a column kind's type, as messages give it.
fn kind_name(kind: Kind) -> &'static str {
    match kind {
        Kind::Real => "Float64",
        Kind::Count => "UInt32",
        Kind::Flag => "Boolean",
        Kind::Text => "Utf8",
    }
}

/// The column kind a Parquet column holds, or the name of its type when
/// it is none of them.
fn kind_of(column: &ColumnDescriptor) -> Result<Kind, String> {
    let unsigned_32 = matches!(
        column.logical_type_ref(),
        Some(LogicalType::Integer(IntType {
            bit_width: 32,
            is_signed: false
        }))
    ) || column.converted_type() == ConvertedType::UINT_32;
    let text = matches!(column.logical_type_ref(), Some(LogicalType::String))
        || column.converted_type() == ConvertedType::UTF8;
    match column.physical_type() {
        _ if column.max_rep_level() > 0 => Err("a repeated column".into()),
        Physical::DOUBLE => Ok(Kind::Real),
        Physical::INT32 if unsigned_32 => Ok(Kind::Count),
        Physical::BOOLEAN => Ok(Kind::Flag),
        Physical::BYTE_ARRAY if text => Ok(Kind::Text),
        Physical::INT32 => Err(match column.logical_type_ref() {
            Some(LogicalType::Integer(IntType {
                bit_width,
                is_signed,
            })) => format!("{}Int{bit_width}", if *is_signed { "" } else { "U" }),
            _ => "Int32".into(),
        }),
        Physical::INT64 => Err("Int64".into()),
        Physical::FLOAT => Err("Float32".into()),
        Physical::BYTE_ARRAY => Err("Binary".into()),
        other => Err(format!("{other}")),
    }
}

/// A page writer that keeps a column chunk's pages in memory until its row
/// group is written, as arrow-rs's writer does; the chunk stays shared
/// with the table, which takes it when the column closes.
struct MemoryPages(Arc<Mutex<TrackedWrite<Vec<u8>>>>);

impl PageWriter for MemoryPages {
    fn write_page(&mut self, page: CompressedPage) -> Result<PageWriteSpec, ParquetError> {
        let mut chunk = self.0.lock().expect("a page writer panicked");
        SerializedPageWriter::new(&mut chunk).write_page(page)
    }

    fn close(&mut self) -> Result<(), ParquetError> {
        Ok(())
    }
}

/// One column's writer in the row group being written, and its pages.
struct Chunk {
    writer: ColumnWriter<'static>,
    pages: Arc<Mutex<TrackedWrite<Vec<u8>>>>,
}

/// Rows gathered for one column.
enum Gathered {
    Real(Vec<f64>),
    Count(Vec<i32>),
    Flag(Vec<bool>),
    /// The texts as byte arrays (cheap clones of the column's distinct ones).
    Text(Vec<ByteArray>, Vec<(String, ByteArray)>),
}

impl Gathered {
    fn new(kind: Kind) -> Self {
        match kind {
            Kind::Real => Gathered::Real(Vec::with_capacity(BATCH)),
            Kind::Count => Gathered::Count(Vec::with_capacity(BATCH)),
            Kind::Flag => Gathered::Flag(Vec::with_capacity(BATCH)),
            Kind::Text => Gathered::Text(Vec::with_capacity(BATCH), Vec::new()),
        }
    }

    /// Appends a cell of the column's kind (the table's rows are made from
    /// the same column list as its schema, so kinds always agree).
    fn push(&mut self, cell: Cell<'_>) -> Result<(), String> {
        match (self, cell) {
            (Gathered::Real(v), Cell::Real(x)) => v.push(x),
            // The Parquet type is signed; the logical type reads it back unsigned.
            (Gathered::Count(v), Cell::Count(x)) => v.push(x as i32),
            (Gathered::Flag(v), Cell::Flag(x)) => v.push(x),
            (Gathered::Text(v, distinct), Cell::Text(x)) => {
                let bytes = match distinct.iter().find(|(t, _)| t == x) {
                    Some((_, b)) => b.clone(),
                    None if distinct.len() == TEXTS => {
                        return Err(format!("more than {TEXTS} distinct texts in one column"))
                    }
                    None => {
                        let b = ByteArray::from(x.as_bytes().to_vec());
                        distinct.push((x.to_string(), b.clone()));
                        b
                    }
                };
                v.push(bytes);
            }
            (_, c) => return Err(format!("a {:?} cell in a column of another kind", c.kind())),
        }
        Ok(())
    }

    /// Hands the gathered rows to the column's writer and empties them.
    fn write(&mut self, writer: &mut ColumnWriter<'static>) -> Result<(), ParquetError> {
        fn put<T: DataType>(
            writer: &mut ColumnWriter<'static>,
            values: &mut Vec<T::T>,
        ) -> Result<(), ParquetError> {
            get_typed_column_writer_mut::<T>(writer).write_batch(values, None, None)?;
            values.clear();
            Ok(())
        }
        match self {
            Gathered::Real(v) => put::<DoubleType>(writer, v),
            Gathered::Count(v) => put::<Int32Type>(writer, v),
            Gathered::Flag(v) => put::<BoolType>(writer, v),
            Gathered::Text(v, _) => put::<ByteArrayType>(writer, v),
        }
    }
}

/// A Parquet table streamed to a temporary file beside its target and
/// renamed into place by [`ParquetTable::save`]; dropped unsaved, it leaves
/// nothing behind.
pub(crate) struct ParquetTable {
    columns: Vec<Gathered>,
    pending: usize,
    /// The row group being written, and its rows so far.
    group: Vec<Chunk>,
    group_rows: usize,
    schema: Arc<SchemaDescriptor>,
    props: WriterPropertiesPtr,
    writer: SerializedFileWriter<fs::File>,
    file: TempFile,
}

impl ParquetTable {
    /// A table with `columns` (name and kind) and `metadata` as the file's
    /// key-value metadata and the Arrow schema's.
    pub(crate) fn create(
        target: &Path,
        columns: &[(&str, Kind)],
        metadata: &[(String, String)],
    ) -> Result<Self, WriteError> {
        let fail = |e: ParquetError| WriteError::writing(target, e);
        let fields = columns
            .iter()
            .map(|&(name, kind)| parquet_type(name, kind).map(Arc::new))
            .collect::<Result<_, _>>()
            .map_err(fail)?;
        let root = Type::group_type_builder("arrow_schema")
            .with_fields(fields)
            .build()
            .map_err(fail)?;
        let schema = Arc::new(SchemaDescriptor::new(Arc::new(root)));
        // The metadata goes into the Arrow schema too: readers that show
        // the schema's (pyarrow, polars) see it without the footer's.
        let mut pairs: Vec<KeyValue> = metadata
            .iter()
            .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
            .collect();
        pairs.push(KeyValue::new(
            arrow_schema::KEY.to_string(),
            arrow_schema::encode(columns, metadata),
        ));
        let props = Arc::new(
            WriterProperties::builder()
                .set_compression(Compression::SNAPPY)
                .set_key_value_metadata(Some(pairs))
                .build(),
        );
        let (file, f) = TempFile::create(target)?;
        let writer =
            SerializedFileWriter::new(f, schema.root_schema_ptr(), props.clone()).map_err(fail)?;
        Ok(Self {
            columns: columns.iter().map(|&(_, k)| Gathered::new(k)).collect(),
            pending: 0,
            group: Vec::new(),
            group_rows: 0,
            schema,
            props,
            writer,
            file,
        })
    }

    /// Appends one row, its cells in column order.
    pub(crate) fn row(&mut self, cells: &[Cell<'_>]) -> Result<(), WriteError> {
        for (c, &cell) in self.columns.iter_mut().zip(cells) {
            c.push(cell)
                .map_err(|e| WriteError::writing(self.file.target(), e))?;
        }
        self.pending += 1;
        if self.pending == BATCH {
            self.flush()?;
        }
        Ok(())
    }

    /// Hands the gathered rows to the row group's column writers, and
    /// writes the row group when it is full.
    fn flush(&mut self) -> Result<(), WriteError> {
        if self.pending == 0 {
            return Ok(());
        }
        let target = self.file.target().to_path_buf();
        let fail = |e: ParquetError| WriteError::writing(&target, e);
        if self.group.is_empty() {
            self.group = self
                .schema
                .columns()
                .iter()
                .map(|descr| {
                    let pages = Arc::new(Mutex::new(TrackedWrite::new(Vec::new())));
                    let writer = get_column_writer(
                        descr.clone(),
                        self.props.clone(),
                        Box::new(MemoryPages(pages.clone())),
                    );
                    Chunk { writer, pages }
                })
                .collect();
        }
        for (c, chunk) in self.columns.iter_mut().zip(&mut self.group) {
            c.write(&mut chunk.writer).map_err(fail)?;
        }
        self.group_rows += self.pending;
        self.pending = 0;
        if self.group_rows >= ROW_GROUP {
            self.write_group()?;
        }
        Ok(())
    }

    /// Writes the row group's column chunks, one after another.
    fn write_group(&mut self) -> Result<(), WriteError> {
        let fail = |e: ParquetError| WriteError::writing(self.file.target(), e);
        let mut group = self.writer.next_row_group().map_err(fail)?;
        for chunk in std::mem::take(&mut self.group) {
            let close = chunk.writer.close().map_err(fail)?;
            let pages = Arc::try_unwrap(chunk.pages)
                .map_err(|_| {
                    fail(ParquetError::General(
                        "a column's pages are still shared".into(),
                    ))
                })?
                .into_inner()
                .map_err(|_| fail(ParquetError::General("a page writer panicked".into())))?
                .into_inner()
                .map_err(fail)?;
            group
                .append_column(&bytes::Bytes::from(pages), close)
                .map_err(fail)?;
        }
        group.close().map_err(fail)?;
        self.group_rows = 0;
        Ok(())
    }

    /// Writes the remaining rows and the footer, and moves the file into place.
    pub(crate) fn save(mut self) -> Result<(), WriteError> {
        self.flush()?;
        if !self.group.is_empty() {
            self.write_group()?;
        }
        let f = self
            .writer
            .into_inner()
            .map_err(|e| WriteError::writing(self.file.target(), e))?;
        self.file.persist(f)
    }
}

/// Why a Parquet file could not be read back as a table.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ReadError(pub String);

/// A column read back whole, or why it cannot be one of the kinds.
enum Column {
    Real(Vec<f64>),
    Count(Vec<u32>),
    Flag(Vec<bool>),
    /// Each row's index into the column's distinct texts.
    Text(Vec<u32>, Vec<String>),
    /// A column of another type, named as messages give it.
    Other(String),
}

impl Column {
    fn kind(&self) -> Result<Kind, &str> {
        match self {
            Column::Real(_) => Ok(Kind::Real),
            Column::Count(_) => Ok(Kind::Count),
            Column::Flag(_) => Ok(Kind::Flag),
            Column::Text(..) => Ok(Kind::Text),
            Column::Other(name) => Err(name),
        }
    }

    fn cell(&self, i: usize) -> Cell<'_> {
        match self {
            Column::Real(v) => Cell::Real(v[i]),
            Column::Count(v) => Cell::Count(v[i]),
            Column::Flag(v) => Cell::Flag(v[i]),
            Column::Text(keys, texts) => Cell::Text(&texts[keys[i] as usize]),
            Column::Other(_) => unreachable!("cells are read only from columns of a kind"),
        }
    }
}

/// A Parquet table read back whole.
pub struct ReadTable {
    pub metadata: BTreeMap<String, String>,
    rows: usize,
    /// Every column's name, values and null count, in file order.
    columns: Vec<(String, Column, usize)>,
}

/// Reads a Parquet file written by `ParquetTable` (or any file whose
/// columns have the kinds it writes).
pub fn read(path: &Path) -> Result<ReadTable, ReadError> {
    read_file(fs::File::open(path).map_err(|e| ReadError(e.to_string()))?)
}

/// A part file's name in a Parquet dataset's folder.
pub(crate) fn part_name(k: usize) -> String {
    format!("part-{k:05}.parquet")
}

/// Whether `name` is a part file's of a dataset's folder.
pub(crate) fn is_part_name(name: &str) -> bool {
    name.strip_prefix("part-")
        .and_then(|n| n.strip_suffix(".parquet"))
        .is_some_and(|n| n.len() == 5 && n.bytes().all(|b| b.is_ascii_digit()))
}

/// The part files of the Parquet dataset at `path` (a folder), in order;
/// refuses a folder with anything else in it but hidden partial files.
pub(crate) fn dataset_parts(path: &Path) -> Result<Vec<PathBuf>, String> {
    let mut parts = Vec::new();
    let entries = fs::read_dir(path).map_err(|e| format!("it cannot be listed: {e}"))?;
    for entry in entries {
        let entry = entry.map_err(|e| format!("it cannot be listed: {e}"))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if is_part_name(&name) {
            parts.push(entry.path());
        } else if !(name.starts_with('.') && name.ends_with(".partial")) {
            return Err(format!(
                "it holds {name}, which is not a part file of a slidemap table (part-NNNNN.parquet)"
            ));
        }
    }
    parts.sort();
    Ok(parts)
}

/// A Parquet file's key-value metadata.
fn key_values(meta: &parquet::file::metadata::ParquetMetaData) -> BTreeMap<String, String> {
    meta.file_metadata()
        .key_value_metadata()
        .into_iter()
        .flatten()
        .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
        .collect()
}

/// A Parquet file's key-value metadata and its row count, read from its
/// footer alone, for a reader that reads the rows itself; of a Parquet
/// dataset (a folder of part files, as a table too long for one file is
/// written), its first part's metadata, which every part must have, and
/// the rows of all its parts.
pub fn footer(path: &Path) -> Result<(BTreeMap<String, String>, u64), ReadError> {
    if !matches!(
        crate::io::disk::Entry::at(path),
        crate::io::disk::Entry::Folder
    ) {
        return file_footer(path);
    }
    let parts = dataset_parts(path).map_err(ReadError)?;
    let mut found: Option<BTreeMap<String, String>> = None;
    let mut rows = 0;
    for part in &parts {
        let name = part.file_name().unwrap_or_default().to_string_lossy();
        let (metadata, n) =
            file_footer(part).map_err(|e| ReadError(format!("its part {name}: {}", e.0)))?;
        match &found {
            Some(first) if *first != metadata => {
                return Err(ReadError(format!(
                "its part {name} has other metadata than its first part: the parts are of two maps"
            )))
            }
            Some(_) => {}
            None => found = Some(metadata),
        }
        rows += n;
    }
    let metadata = found.ok_or_else(|| ReadError("it is a folder with no part file".into()))?;
    Ok((metadata, rows))
}

/// [`footer`] of one file.
fn file_footer(path: &Path) -> Result<(BTreeMap<String, String>, u64), ReadError> {
    let bad = |e: ParquetError| ReadError(e.to_string());
    let file = fs::File::open(path).map_err(|e| ReadError(e.to_string()))?;
    let reader = SerializedFileReader::new(file).map_err(bad)?;
    let rows = reader.metadata().file_metadata().num_rows();
    let rows =
        u64::try_from(rows).map_err(|_| ReadError(format!("its footer counts {rows} rows")))?;
    Ok((key_values(reader.metadata()), rows))
}

/// Reads an opened Parquet file, as [`read`].
pub(crate) fn read_file(file: fs::File) -> Result<ReadTable, ReadError> {
    let bad = |e: ParquetError| ReadError(e.to_string());
    let reader = SerializedFileReader::new(file).map_err(bad)?;
    let meta = reader.metadata();
    let metadata = key_values(meta);
    let mut rows = 0;
    let descriptors = meta.file_metadata().schema_descr().columns();
    let mut columns: Vec<(String, Column, usize)> = descriptors
        .iter()
        .map(|d| {
            let column = match kind_of(d) {
                Ok(Kind::Real) => Column::Real(Vec::new()),
                Ok(Kind::Count) => Column::Count(Vec::new()),
                Ok(Kind::Flag) => Column::Flag(Vec::new()),
                Ok(Kind::Text) => Column::Text(Vec::new(), Vec::new()),
                Err(other) => Column::Other(other),
            };
            (d.path().string(), column, 0)
        })
        .collect();
    for g in 0..reader.num_row_groups() {
        let group = reader.get_row_group(g).map_err(bad)?;
        let group_rows = usize::try_from(group.metadata().num_rows()).map_err(|_| {
            ReadError(format!(
                "its row group {g} counts a negative number of rows"
            ))
        })?;
        rows += group_rows;
        for (i, (_, column, nulls)) in columns.iter_mut().enumerate() {
            let max_def = descriptors[i].max_def_level();
            let reader = || group.get_column_reader(i).map_err(bad);
            *nulls += match column {
                // Not read: asking for it is refused by its type.
                Column::Other(_) => continue,
                Column::Real(v) => read_values::<DoubleType>(reader()?, group_rows, max_def, v)?,
                Column::Flag(v) => read_values::<BoolType>(reader()?, group_rows, max_def, v)?,
                Column::Count(v) => {
                    let mut signed = Vec::new();
                    let n = read_values::<Int32Type>(reader()?, group_rows, max_def, &mut signed)?;
                    v.extend(signed.into_iter().map(|x| x as u32));
                    n
                }
                Column::Text(keys, texts) => {
                    let mut values = Vec::new();
                    let n =
                        read_values::<ByteArrayType>(reader()?, group_rows, max_def, &mut values)?;
                    let mut index: HashMap<String, u32> =
                        texts.iter().zip(0..).map(|(t, k)| (t.clone(), k)).collect();
                    for b in values {
                        let s = std::str::from_utf8(b.data())
                            .map_err(|_| ReadError("a text that is not UTF-8".into()))?;
                        let key = match index.get(s) {
                            Some(&k) => k,
                            None => {
                                let k = texts.len() as u32;
                                texts.push(s.to_string());
                                index.insert(s.to_string(), k);
                                k
                            }
                        };
                        keys.push(key);
                    }
                    n
                }
            };
        }
    }
    Ok(ReadTable {
        metadata,
        rows,
        columns,
    })
}

/// Reads a row group's `rows` values of one column onto `values` (nulls
/// skipped) and returns how many of them were null.
fn read_values<T: DataType>(
    reader: parquet::column::reader::ColumnReader,
    rows: usize,
    max_def: i16,
    values: &mut Vec<T::T>,
) -> Result<usize, ReadError> {
    let bad = |e: ParquetError| ReadError(e.to_string());
    let mut reader: ColumnReaderImpl<T> = get_typed_column_reader(reader);
    let mut levels = Vec::new();
    let mut nulls = 0;
    let mut read = 0;
    while read < rows {
        levels.clear();
        let (records, _, _) = reader
            .read_records(
                rows - read,
                (max_def > 0).then_some(&mut levels),
                None,
                values,
            )
            .map_err(bad)?;
        if records == 0 {
            return Err(ReadError(format!(
                "a column ends after {read} of its row group's {rows} rows"
            )));
        }
        nulls += levels.iter().filter(|&&l| l < max_def).count();
        read += records;
    }
    Ok(nulls)
}

/// Checks that a column read back is of `kind` and has no nulls.
fn check(name: &str, column: &Column, nulls: usize, kind: Kind) -> Result<(), ReadError> {
    let found = column.kind();
    if found != Ok(kind) {
        let found = found.map(kind_name).unwrap_or_else(|other| other);
        return Err(ReadError(format!(
            "its column {name} is {found}, not {}",
            kind_name(kind)
        )));
    }
    if nulls > 0 {
        return Err(ReadError(format!("its column {name} has nulls")));
    }
    Ok(())
}

impl ReadTable {
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Checks that the table has exactly `columns`, in order and with the
    /// types [`ParquetTable`] gives them, and no null anywhere (the writer
    /// never writes one).
    pub(crate) fn exactly(&self, columns: &[(&str, Kind)]) -> Result<(), ReadError> {
        let names: Vec<&str> = self.columns.iter().map(|c| c.0.as_str()).collect();
        let wanted: Vec<&str> = columns.iter().map(|c| c.0).collect();
        if let Some(c) = wanted.iter().find(|c| !names.contains(c)) {
            return Err(ReadError(format!("it has no column {c}")));
        }
        if let Some(c) = names.iter().find(|c| !wanted.contains(c)) {
            return Err(ReadError(format!("it has a column {c} that no part has")));
        }
        if names != wanted {
            return Err(ReadError("its columns are out of order".into()));
        }
        for ((_, column, nulls), &(name, kind)) in self.columns.iter().zip(columns) {
            check(name, column, *nulls, kind)?;
        }
        Ok(())
    }

    /// Every column's name and kind, in file order; a column of a type
    /// the writer never writes is left out.
    pub fn kinds(&self) -> Vec<(&str, Kind)> {
        self.columns
            .iter()
            .filter_map(|(name, c, _)| {
                let kind = match c {
                    Column::Real(_) => Kind::Real,
                    Column::Count(_) => Kind::Count,
                    Column::Flag(_) => Kind::Flag,
                    Column::Text(..) => Kind::Text,
                    Column::Other(_) => return None,
                };
                Some((name.as_str(), kind))
            })
            .collect()
    }

    /// Whether the table has a column of this name.
    pub fn has(&self, name: &str) -> bool {
        self.columns.iter().any(|c| c.0 == name)
    }

    /// Calls `each` with every row's cells of `columns` (name and kind), in order.
    pub fn for_each_row(
        &self,
        columns: &[(&str, Kind)],
        mut each: impl FnMut(&[Cell<'_>]) -> Result<(), ReadError>,
    ) -> Result<(), ReadError> {
        let chosen: Vec<&Column> = columns
            .iter()
            .map(|&(name, kind)| {
                let (_, column, nulls) = self
                    .columns
                    .iter()
                    .find(|c| c.0 == name)
                    .ok_or_else(|| ReadError(format!("it has no column {name}")))?;
                check(name, column, *nulls, kind)?;
                Ok(column)
            })
            .collect::<Result<_, ReadError>>()?;
        let mut row = Vec::with_capacity(columns.len());
        for r in 0..self.rows {
            row.clear();
            row.extend(chosen.iter().map(|c| c.cell(r)));
            each(&row)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const COLUMNS: [(&str, Kind); 4] = [
        ("k", Kind::Count),
        ("x", Kind::Real),
        ("regime", Kind::Text),
        ("flag", Kind::Flag),
    ];

    fn write(path: &Path, rows: usize, cell: impl Fn(usize) -> [Cell<'static>; 4]) {
        let meta = [("m".to_string(), "v".to_string())];
        let mut t = ParquetTable::create(path, &COLUMNS, &meta).unwrap();
        for r in 0..rows {
            t.row(&cell(r)).unwrap();
        }
        t.save().unwrap();
    }

    const TEXT: [&str; 3] = ["slip", "stick", "stick_slip"];

    fn cells(r: usize) -> [Cell<'static>; 4] {
        [
            Cell::Count(u32::MAX - r as u32),
            Cell::Real(if r == 1 {
                f64::NEG_INFINITY
            } else {
                r as f64 * 0.1
            }),
            Cell::Text(TEXT[r % 3]),
            Cell::Flag(r.is_multiple_of(2)),
        ]
    }

    /// What is written reads back cell for cell, across a row group
    /// boundary (2^20 + 3 rows: two row groups, every double distinct, so
    /// the dictionary falls back to plain), with its metadata and the
    /// Arrow schema beside it.
    #[test]
    fn a_table_reads_back_cell_for_cell_across_row_groups() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let rows = ROW_GROUP + 3;
        write(&path, rows, cells);
        let t = read(&path).unwrap();
        assert_eq!(t.rows(), rows);
        t.exactly(&COLUMNS).unwrap();
        assert_eq!(t.metadata["m"], "v");
        assert!(t.metadata[arrow_schema::KEY].starts_with("/////"));
        let mut r = 0;
        t.for_each_row(&COLUMNS, |row| {
            assert_eq!(row, cells(r));
            r += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!(r, rows);
        let groups = SerializedFileReader::new(fs::File::open(&path).unwrap())
            .unwrap()
            .num_row_groups();
        assert_eq!(groups, 2);
    }

    /// Text columns hold at most 128 distinct values (their Arrow keys are
    /// `int8`); the 129th is refused and nothing is left behind.
    #[test]
    fn a_129th_distinct_text_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let mut t = ParquetTable::create(&path, &[("s", Kind::Text)], &[]).unwrap();
        let texts: Vec<String> = (0..=TEXTS).map(|i| format!("t{i}")).collect();
        for s in &texts[..TEXTS] {
            t.row(&[Cell::Text(s)]).unwrap();
        }
        let e = t.row(&[Cell::Text(&texts[TEXTS])]).unwrap_err();
        assert!(
            e.to_string().contains("more than 128 distinct texts"),
            "{e}"
        );
        drop(t);
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    /// Reading asks for kinds: a column of another kind is named with both.
    #[test]
    fn a_column_of_another_kind_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        write(&path, 4, cells);
        let t = read(&path).unwrap();
        let wrong = [COLUMNS[1], COLUMNS[0], COLUMNS[2], COLUMNS[3]];
        let e = t.exactly(&wrong).unwrap_err();
        assert_eq!(e.0, "its columns are out of order");
        let e = t
            .for_each_row(&[("x", Kind::Count)], |_| Ok(()))
            .unwrap_err();
        assert_eq!(e.0, "its column x is Float64, not UInt32");
    }
}
