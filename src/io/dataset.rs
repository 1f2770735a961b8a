//! Tables as Parquet files through arrow-rs: typed columns (unsigned
//! integers for indices and counters, doubles, booleans, and a dictionary
//! for text such as the regime), key-value metadata for the configuration,
//! written to a temporary name beside the target and renamed into place
//! when complete; and the reader that turns such a file back into cells.

use crate::core::observe::{Cell, Kind};
use crate::io::export::{TempFile, WriteError};
use arrow_array::builder::{
    BooleanBuilder, Float64Builder, StringDictionaryBuilder, UInt32Builder,
};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int8Type, UInt32Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::sync::Arc;

/// Rows per record batch: bounds the writer's memory whatever the table's size.
const BATCH: usize = 1 << 16;

/// The Arrow type of a column kind.
fn data_type(kind: Kind) -> DataType {
    match kind {
        Kind::Real => DataType::Float64,
        Kind::Count => DataType::UInt32,
        Kind::Flag => DataType::Boolean,
        Kind::Text => DataType::Dictionary(Box::new(DataType::Int8), Box::new(DataType::Utf8)),
    }
}

enum Builder {
    Real(Float64Builder),
    Count(UInt32Builder),
    Text(StringDictionaryBuilder<Int8Type>),
    Flag(BooleanBuilder),
}

impl Builder {
    fn new(kind: Kind) -> Self {
        match kind {
            Kind::Real => Builder::Real(Float64Builder::with_capacity(BATCH)),
            Kind::Count => Builder::Count(UInt32Builder::with_capacity(BATCH)),
            Kind::Text => Builder::Text(StringDictionaryBuilder::new()),
            Kind::Flag => Builder::Flag(BooleanBuilder::with_capacity(BATCH)),
        }
    }

    /// Appends a cell of the builder's kind (the table's rows are made
    /// from the same column list as its schema, so kinds always agree).
    fn push(&mut self, cell: Cell<'_>) -> Result<(), String> {
        match (self, cell) {
            (Builder::Real(b), Cell::Real(v)) => b.append_value(v),
            (Builder::Count(b), Cell::Count(v)) => b.append_value(v),
            (Builder::Flag(b), Cell::Flag(v)) => b.append_value(v),
            (Builder::Text(b), Cell::Text(v)) => {
                b.append(v)
                    .map_err(|_| "more than 127 distinct texts in one column".to_string())?;
            }
            (_, c) => return Err(format!("a {:?} cell in a column of another kind", c.kind())),
        }
        Ok(())
    }

    fn finish(&mut self) -> ArrayRef {
        match self {
            Builder::Real(b) => Arc::new(b.finish()),
            Builder::Count(b) => Arc::new(b.finish()),
            Builder::Text(b) => Arc::new(b.finish()),
            Builder::Flag(b) => Arc::new(b.finish()),
        }
    }
}

/// A Parquet table streamed to a temporary file beside its target and
/// renamed into place by [`ParquetTable::save`]; dropped unsaved, it leaves
/// nothing behind.
pub(crate) struct ParquetTable {
    schema: SchemaRef,
    builders: Vec<Builder>,
    pending: usize,
    writer: ArrowWriter<fs::File>,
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
        // The metadata goes into the Arrow schema too: readers that show
        // the schema's (pyarrow, polars) see it without the footer's.
        let schema: SchemaRef = Arc::new(Schema::new_with_metadata(
            columns
                .iter()
                .map(|&(name, kind)| Field::new(name, data_type(kind), false))
                .collect::<Vec<_>>(),
            metadata.iter().cloned().collect(),
        ));
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_key_value_metadata(Some(
                metadata
                    .iter()
                    .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
                    .collect(),
            ))
            .build();
        let (file, f) = TempFile::create(target)?;
        let writer = ArrowWriter::try_new(f, schema.clone(), Some(props))
            .map_err(|e| WriteError::writing(target, e))?;
        Ok(Self {
            builders: columns.iter().map(|&(_, k)| Builder::new(k)).collect(),
            schema,
            pending: 0,
            writer,
            file,
        })
    }

    /// Appends one row, its cells in column order.
    pub(crate) fn row(&mut self, cells: &[Cell<'_>]) -> Result<(), WriteError> {
        for (b, &c) in self.builders.iter_mut().zip(cells) {
            b.push(c)
                .map_err(|e| WriteError::writing(self.file.target(), e))?;
        }
        self.pending += 1;
        if self.pending == BATCH {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), WriteError> {
        if self.pending == 0 {
            return Ok(());
        }
        let arrays = self.builders.iter_mut().map(Builder::finish).collect();
        let batch = RecordBatch::try_new(self.schema.clone(), arrays)
            .map_err(|e| WriteError::writing(self.file.target(), e))?;
        self.pending = 0;
        self.writer
            .write(&batch)
            .map_err(|e| WriteError::writing(self.file.target(), e))
    }

    /// Writes the remaining rows and the footer, and moves the file into place.
    pub(crate) fn save(mut self) -> Result<(), WriteError> {
        self.flush()?;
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

/// A Parquet table read back whole.
pub struct ReadTable {
    pub metadata: BTreeMap<String, String>,
    schema: SchemaRef,
    batches: Vec<RecordBatch>,
}

/// Reads a Parquet file written by `ParquetTable` (or any file whose
/// columns have the kinds it writes).
pub fn read(path: &Path) -> Result<ReadTable, ReadError> {
    read_file(fs::File::open(path).map_err(|e| ReadError(e.to_string()))?)
}

/// Reads an opened Parquet file, as [`read`].
pub(crate) fn read_file(file: fs::File) -> Result<ReadTable, ReadError> {
    let bad = |e: &dyn std::fmt::Display| ReadError(e.to_string());
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| bad(&e))?;
    let metadata = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .into_iter()
        .flatten()
        .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
        .collect();
    let schema = builder.schema().clone();
    let batches = builder
        .build()
        .map_err(|e| bad(&e))?
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad(&e))?;
    Ok(ReadTable {
        metadata,
        schema,
        batches,
    })
}

/// A column of a batch, typed by kind.
enum Values<'a> {
    Real(&'a arrow_array::Float64Array),
    Count(&'a arrow_array::UInt32Array),
    Text(
        &'a arrow_array::Int8DictionaryArray,
        &'a arrow_array::StringArray,
    ),
    Flag(&'a arrow_array::BooleanArray),
}

impl<'a> Values<'a> {
    fn of(array: &'a ArrayRef, kind: Kind) -> Option<Self> {
        Some(match kind {
            Kind::Real => Values::Real(array.as_primitive_opt::<Float64Type>()?),
            Kind::Count => Values::Count(array.as_primitive_opt::<UInt32Type>()?),
            Kind::Flag => Values::Flag(array.as_boolean_opt()?),
            Kind::Text => {
                let d = array.as_dictionary_opt::<Int8Type>()?;
                Values::Text(d, d.values().as_string_opt::<i32>()?)
            }
        })
    }

    fn cell(&self, i: usize) -> Cell<'a> {
        match self {
            Values::Real(a) => Cell::Real(a.value(i)),
            Values::Count(a) => Cell::Count(a.value(i)),
            Values::Flag(a) => Cell::Flag(a.value(i)),
            Values::Text(d, v) => {
                let key = d.keys().value(i);
                Cell::Text(if key >= 0 && (key as usize) < v.len() {
                    v.value(key as usize)
                } else {
                    ""
                })
            }
        }
    }
}

impl ReadTable {
    pub fn rows(&self) -> usize {
        self.batches.iter().map(|b| b.num_rows()).sum()
    }

    /// Checks that the table has exactly `columns`, in order and with the
    /// types [`ParquetTable`] gives them, and no null anywhere (the writer
    /// never writes one).
    pub(crate) fn exactly(&self, columns: &[(&str, Kind)]) -> Result<(), ReadError> {
        let names: Vec<&str> = self
            .schema
            .fields()
            .iter()
            .map(|f| f.name().as_str())
            .collect();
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
        for (field, &(name, kind)) in self.schema.fields().iter().zip(columns) {
            if *field.data_type() != data_type(kind) {
                return Err(ReadError(format!(
                    "its column {name} is {}, not {}",
                    field.data_type(),
                    data_type(kind)
                )));
            }
        }
        for batch in &self.batches {
            for (array, &(name, _)) in batch.columns().iter().zip(columns) {
                if array.null_count() > 0 {
                    return Err(ReadError(format!("its column {name} has nulls")));
                }
            }
        }
        Ok(())
    }

    /// Whether the table has a column of this name.
    pub fn has(&self, name: &str) -> bool {
        self.schema.index_of(name).is_ok()
    }

    /// Calls `each` with every row's cells of `columns` (name and kind), in order.
    pub fn for_each_row(
        &self,
        columns: &[(&str, Kind)],
        mut each: impl FnMut(&[Cell<'_>]) -> Result<(), ReadError>,
    ) -> Result<(), ReadError> {
        let index: Vec<usize> = columns
            .iter()
            .map(|(name, _)| {
                self.schema
                    .index_of(name)
                    .map_err(|_| ReadError(format!("it has no column {name}")))
            })
            .collect::<Result<_, _>>()?;
        let mut row = Vec::with_capacity(columns.len());
        for batch in &self.batches {
            let values: Vec<Values<'_>> = index
                .iter()
                .zip(columns)
                .map(|(&i, &(name, kind))| {
                    Values::of(batch.column(i), kind).ok_or_else(|| {
                        ReadError(format!(
                            "its column {name} is {}, not {}",
                            batch.column(i).data_type(),
                            data_type(kind)
                        ))
                    })
                })
                .collect::<Result<_, _>>()?;
            for r in 0..batch.num_rows() {
                row.clear();
                row.extend(values.iter().map(|v| v.cell(r)));
                each(&row)?;
            }
        }
        Ok(())
    }
}
