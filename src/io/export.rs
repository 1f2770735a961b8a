//! Output files: every file is written to a temporary name beside its
//! target and renamed into place only when complete (the folders they go
//! into, and who owns them, are [`crate::io::output`]'s), and CSV tables
//! streamed row by row.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A file or folder that could not be written: its path and why (the OS
/// error, such as a full disk or a read-only folder).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cannot {doing} {path}: {why}")]
pub struct WriteError {
    pub doing: &'static str,
    pub path: String,
    pub why: String,
}

impl WriteError {
    /// An error at `path`, doing `doing` ("write", "create", "move into place").
    pub(crate) fn at(doing: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.display().to_string();
        move |e| Self {
            doing,
            path,
            why: io_why(&e),
        }
    }

    /// An error of the writer of `path` (a Parquet or CSV library's).
    pub(crate) fn writing(path: &Path, why: impl std::fmt::Display) -> Self {
        // A library's wrapping of the OS's words for a full disk
        // ("External: No space left on device (os error 28)").
        let why = why.to_string();
        let full = why.contains("(os error 28)") || why.contains("No space left on device");
        Self {
            doing: "write",
            path: path.display().to_string(),
            why: if full {
                "no space left on the device".into()
            } else {
                why
            },
        }
    }

    /// An error of the CSV writer of `path`: a full disk said plainly.
    pub(crate) fn csv(path: &Path, e: csv::Error) -> Self {
        match e.kind() {
            csv::ErrorKind::Io(io) => Self::writing(path, io_why(io)),
            _ => Self::writing(path, e),
        }
    }

    /// The error with what was kept of the work said after it.
    pub(crate) fn kept(mut self, what: &str) -> Self {
        self.why = format!("{}; {what}", self.why);
        self
    }
}

/// An OS error as a message says it, a full disk plainly.
fn io_why(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::StorageFull => "no space left on the device".into(),
        std::io::ErrorKind::QuotaExceeded => "the disk quota is used up".into(),
        _ => e.to_string(),
    }
}

/// Creates a folder and proves it is writable, before any long work.
pub(crate) fn prepare_out_dir(dir: &Path) -> Result<(), WriteError> {
    fs::create_dir_all(dir).map_err(WriteError::at("create the folder", dir))?;
    let probe = dir.join(format!(".slidemap-probe-{}", std::process::id()));
    fs::write(&probe, b"").map_err(WriteError::at("write into the folder", dir))?;
    let _ = fs::remove_file(probe);
    Ok(())
}

/// A temporary path beside `target`: hidden, and ending in `.partial`, so
/// that no glob of the finished files (`*.parquet`, `*.csv`) matches a
/// file still being written.
pub(crate) fn temp_beside(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    target.with_file_name(format!(".{}.partial-{}.partial", name, std::process::id()))
}

/// Writes bytes atomically: to a temporary file beside `target`, synced,
/// then renamed into place.
pub(crate) fn write_bytes(target: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let (file, mut f) = TempFile::create(target)?;
    f.write_all(bytes)
        .map_err(WriteError::at("write", target))?;
    file.persist(f)
}

/// A file being written at a temporary path beside its target (see
/// [`temp_beside`]): [`TempFile::persist`] syncs it and renames it into
/// place; dropped before that, it is removed.
pub(crate) struct TempFile {
    tmp: PathBuf,
    target: PathBuf,
    saved: bool,
}

impl TempFile {
    pub(crate) fn create(target: &Path) -> Result<(Self, fs::File), WriteError> {
        let tmp = temp_beside(target);
        let file = fs::File::create(&tmp).map_err(WriteError::at("create", &tmp))?;
        let me = Self {
            tmp,
            target: target.to_path_buf(),
            saved: false,
        };
        Ok((me, file))
    }

    pub(crate) fn target(&self) -> &Path {
        &self.target
    }

    /// Syncs the written `file` and moves it into place.
    pub(crate) fn persist(mut self, file: fs::File) -> Result<(), WriteError> {
        file.sync_all()
            .map_err(WriteError::at("write", &self.target))?;
        fs::rename(&self.tmp, &self.target)
            .map_err(WriteError::at("move into place", &self.target))?;
        self.saved = true;
        Ok(())
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.saved {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// A CSV table streamed to a temporary file beside its target and renamed
/// into place by [`Table::save`]; dropped unsaved, it leaves nothing behind.
/// Memory stays constant however many rows a map has.
pub(crate) struct Table {
    writer: csv::Writer<std::io::BufWriter<fs::File>>,
    file: TempFile,
}

impl Table {
    pub(crate) fn create(target: &Path, header: &[&str]) -> Result<Self, WriteError> {
        let (file, f) = TempFile::create(target)?;
        let mut table = Self {
            writer: csv::Writer::from_writer(std::io::BufWriter::new(f)),
            file,
        };
        table.row(header)?;
        Ok(table)
    }

    pub(crate) fn row<I, S>(&mut self, fields: I) -> Result<(), WriteError>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<[u8]>,
    {
        self.writer
            .write_record(fields)
            .map_err(|e| WriteError::csv(self.file.target(), e))
    }

    /// Flushes the rows and moves the file into place.
    pub(crate) fn save(self) -> Result<(), WriteError> {
        let target = self.file.target().to_path_buf();
        let f = self
            .writer
            .into_inner()
            .map_err(|e| WriteError::writing(&target, io_why(e.error())))?
            .into_inner()
            .map_err(|e| WriteError::writing(&target, io_why(e.error())))?;
        self.file.persist(f)
    }
}

/// One observable cell as CSV text.
pub fn cell_text(c: crate::core::observe::Cell) -> String {
    use crate::core::observe::Cell;
    match c {
        Cell::Real(v) => num(v),
        Cell::Count(v) => v.to_string(),
        Cell::Text(v) => v.to_string(),
        Cell::Flag(v) => (v as u8).to_string(),
    }
}

/// Formats a float for CSV with full round-trip precision.
pub(crate) fn num(v: f64) -> String {
    format!("{v}")
}

pub const VERSION: &str = env!("CARGO_PKG_VERSION");

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect()
    }

    #[test]
    fn a_table_appears_whole_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("slidemap-table-{}", std::process::id()));
        prepare_out_dir(&dir).unwrap();
        let target = dir.join("t.csv");
        let mut t = Table::create(&target, &["a", "b"]).unwrap();
        t.row(["1", "2"]).unwrap();
        assert!(!target.exists(), "visible before save");
        drop(t);
        assert!(entries(&dir).is_empty(), "left behind: {:?}", entries(&dir));
        let mut t = Table::create(&target, &["a", "b"]).unwrap();
        t.row(["1", "2"]).unwrap();
        t.save().unwrap();
        assert_eq!(fs::read_to_string(&target).unwrap(), "a,b\n1,2\n");
        assert_eq!(entries(&dir), vec!["t.csv".to_string()]);
        fs::remove_dir_all(&dir).unwrap();
    }
}
