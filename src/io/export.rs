//! Output files: every file is written to a temporary name beside its
//! target and renamed into place only when complete (the folders they go
//! into, and who owns them, are [`crate::io::output`]'s), and CSV tables
//! streamed row by row.

use anyhow::{Context, Result};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Creates a folder and proves it is writable, before any long work.
pub fn prepare_out_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the output folder {}", dir.display()))?;
    let probe = dir.join(format!(".slidemap-probe-{}", std::process::id()));
    fs::write(&probe, b"")
        .with_context(|| format!("cannot write to the output folder {}", dir.display()))?;
    let _ = fs::remove_file(probe);
    Ok(())
}

/// A temporary path beside `target`: hidden, and with an image's own
/// extension (plotters picks the image format from it) or else `.partial`,
/// so that no glob of the finished files (`*.parquet`, `*.csv`) matches a
/// file still being written.
pub fn temp_beside(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = target
        .extension()
        .and_then(|e| e.to_str())
        .filter(|e| ["png", "svg"].contains(e))
        .unwrap_or("partial");
    target.with_file_name(format!(".{}.partial-{}.{ext}", name, std::process::id()))
}

/// Writes a file by letting `fill` produce it at a temporary path, then
/// renaming it into place; on failure the temporary file is removed.
pub fn write_via_temp(target: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temp_beside(target);
    match fill(&tmp).and_then(|()| {
        fs::rename(&tmp, target)
            .with_context(|| format!("cannot move {} into place", target.display()))
    }) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            Err(e.context(format!("writing {}", target.display())))
        }
    }
}

/// Writes bytes atomically.
pub fn write_bytes(target: &Path, bytes: &[u8]) -> Result<()> {
    write_via_temp(target, |tmp| {
        let mut f = fs::File::create(tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        Ok(())
    })
}

/// A file being written at a temporary path beside its target (see
/// [`temp_beside`]): [`TempFile::persist`] syncs it and renames it into
/// place; dropped before that, it is removed.
pub struct TempFile {
    tmp: PathBuf,
    target: PathBuf,
    saved: bool,
}

impl TempFile {
    pub fn create(target: &Path) -> Result<(Self, fs::File)> {
        let tmp = temp_beside(target);
        let file =
            fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        let me = Self {
            tmp,
            target: target.to_path_buf(),
            saved: false,
        };
        Ok((me, file))
    }

    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Syncs the written `file` and moves it into place.
    pub fn persist(mut self, file: fs::File) -> Result<()> {
        file.sync_all()
            .with_context(|| format!("writing {}", self.target.display()))?;
        fs::rename(&self.tmp, &self.target)
            .with_context(|| format!("cannot move {} into place", self.target.display()))?;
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
pub struct Table {
    writer: csv::Writer<std::io::BufWriter<fs::File>>,
    file: TempFile,
}

impl Table {
    pub fn create(target: &Path, header: &[&str]) -> Result<Self> {
        let (file, f) = TempFile::create(target)?;
        let mut table = Self {
            writer: csv::Writer::from_writer(std::io::BufWriter::new(f)),
            file,
        };
        table.row(header)?;
        Ok(table)
    }

    pub fn row<I, S>(&mut self, fields: I) -> Result<()>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<[u8]>,
    {
        self.writer
            .write_record(fields)
            .with_context(|| format!("writing {}", self.file.target().display()))
    }

    /// Flushes the rows and moves the file into place.
    pub fn save(self) -> Result<()> {
        let shown = self.file.target().display().to_string();
        let f = self
            .writer
            .into_inner()
            .map_err(|e| anyhow::anyhow!("writing {shown}: {e}"))?
            .into_inner()
            .map_err(|e| anyhow::anyhow!("writing {shown}: {e}"))?;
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
pub fn num(v: f64) -> String {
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
