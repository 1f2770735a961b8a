//! Output files and folders: every file is written to a temporary name
//! beside its target and renamed into place only when complete, and every
//! command writes into a staging folder that replaces its output folder
//! only when the whole result is there ([`OutDir`], with a lock against
//! concurrent runs). Also the `run.json` record of each command.

use anyhow::{Context, Result};
use serde::Serialize;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an output folder cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OutputError {
    /// Another live process is writing the same folder.
    #[error("{dir} is being written by another slidemap (pid {pid}); wait for it or choose another --out")]
    Busy { dir: String, pid: u32 },
    /// The folder holds other files than a slidemap result.
    #[error("{dir} exists and is not a slidemap output folder (it has no run.json); choose another --out")]
    Foreign { dir: String },
}

/// An output folder being written. The files go into a staging folder
/// beside it (`.NAME.staging-PID`), which [`OutDir::commit`] renames into
/// place, so the folder always holds one run's whole result: the old one
/// until the new one is complete. A lock file (`.NAME.lock`, holding the
/// PID) refuses a concurrent run into the same folder; the staging folders
/// and locks of dead processes are removed. Dropped uncommitted (an error),
/// it removes its staging folder and leaves the old result as it was.
#[derive(Debug)]
pub struct OutDir {
    target: PathBuf,
    staging: PathBuf,
    lock: Option<PathBuf>,
    /// Written in place ([`OutDir::in_place`]): nothing to move or remove.
    in_place: bool,
    done: bool,
}

/// Whether process `pid` is alive (Linux: it has a /proc entry and is not
/// a zombie, as a killed process is until it is reaped; elsewhere every
/// process is taken as alive, so nothing is removed by mistake).
fn alive(pid: u32) -> bool {
    if !cfg!(target_os = "linux") {
        return true;
    }
    let Ok(stat) = fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    // The state follows the command name, which is in parentheses.
    let state = stat
        .rsplit(')')
        .next()
        .and_then(|r| r.split_whitespace().next());
    !matches!(state, Some("Z") | Some("X"))
}

impl OutDir {
    /// An output folder written through a staging folder.
    pub fn create(target: &Path) -> Result<Self> {
        let out = Self::open(target, true, false)?;
        let _ = fs::remove_dir_all(&out.staging);
        prepare_out_dir(&out.staging).with_context(|| format!("--out {}", target.display()))?;
        Ok(out)
    }

    /// An output folder whose files are written into it directly, each
    /// one atomically (a tiled sweep's, which must keep its finished tiles
    /// across runs); with `lock`, under the same lock against concurrent
    /// runs as [`OutDir::create`]. Nothing in it is removed.
    pub fn in_place(target: &Path, lock: bool) -> Result<Self> {
        let out = Self::open(target, lock, true)?;
        prepare_out_dir(target).with_context(|| format!("--out {}", target.display()))?;
        Ok(out)
    }

    /// Checks the folder, clears what dead processes left beside it and,
    /// with `lock`, takes its lock; the files go into the folder itself
    /// when `in_place`, else into this process's staging folder beside it.
    fn open(target: &Path, lock: bool, in_place: bool) -> Result<Self> {
        let shown = target.display().to_string();
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .filter(|n| n != "." && n != "..")
            .ok_or_else(|| anyhow::anyhow!("--out {shown} must name a folder"))?;
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        fs::create_dir_all(&parent)
            .with_context(|| format!("cannot create the output folder {}", parent.display()))?;
        let ours = ["run.json", "manifest.json"]
            .iter()
            .any(|f| target.join(f).is_file());
        if target.is_dir() && !ours {
            // Empty but for what a tiled sweep starting in it this moment
            // makes before its manifest appears.
            let empty = fs::read_dir(target).is_ok_and(|d| {
                d.flatten().all(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    name == "parts" || name.contains(".partial-")
                })
            });
            if !empty {
                return Err(OutputError::Foreign { dir: shown }.into());
            }
        }
        // What dead processes left: staging folders, moved-aside results, locks.
        for entry in fs::read_dir(&parent).into_iter().flatten().flatten() {
            let file = entry.file_name().to_string_lossy().into_owned();
            for kind in ["staging", "old"] {
                let prefix = format!(".{name}.{kind}-");
                if let Some(pid) = file.strip_prefix(&prefix).and_then(|p| p.parse().ok()) {
                    if !alive(pid) {
                        let _ = fs::remove_dir_all(entry.path());
                    }
                }
            }
        }
        let me = std::process::id();
        let mut out = Self {
            target: target.to_path_buf(),
            staging: if in_place {
                target.to_path_buf()
            } else {
                parent.join(format!(".{name}.staging-{me}"))
            },
            lock: None,
            in_place,
            done: false,
        };
        if !lock {
            return Ok(out);
        }
        let lock = parent.join(format!(".{name}.lock"));
        for _ in 0..2 {
            match fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&lock)
            {
                Ok(mut f) => {
                    out.lock = Some(lock.clone());
                    f.write_all(me.to_string().as_bytes())
                        .with_context(|| format!("cannot write {}", lock.display()))?;
                    break;
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = fs::read_to_string(&lock)
                        .ok()
                        .and_then(|t| t.trim().parse().ok());
                    match holder {
                        Some(pid) if alive(pid) => {
                            return Err(OutputError::Busy { dir: shown, pid }.into())
                        }
                        _ => {
                            let _ = fs::remove_file(&lock);
                        }
                    }
                }
                Err(e) => {
                    return Err(anyhow::Error::new(e)
                        .context(format!("cannot create the output folder {shown}")))
                }
            }
        }
        Ok(out)
    }

    /// Where the files go until [`OutDir::commit`].
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Puts the staging folder in place of the old result.
    pub fn commit(mut self) -> Result<()> {
        if self.in_place {
            self.done = true;
            self.unlock();
            return Ok(());
        }
        let shown = self.target.display().to_string();
        let aside = self.staging.with_file_name(
            self.staging
                .file_name()
                .map(|n| n.to_string_lossy().replace(".staging-", ".old-"))
                .unwrap_or_default(),
        );
        if self.target.exists() {
            fs::rename(&self.target, &aside)
                .with_context(|| format!("cannot replace the old result in {shown}"))?;
        }
        fs::rename(&self.staging, &self.target)
            .with_context(|| format!("cannot move the new result into {shown}"))?;
        let _ = fs::remove_dir_all(&aside);
        self.done = true;
        self.unlock();
        Ok(())
    }

    fn unlock(&mut self) {
        if let Some(lock) = self.lock.take() {
            let _ = fs::remove_file(lock);
        }
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.done && !self.in_place {
            let _ = fs::remove_dir_all(&self.staging);
        }
        self.unlock();
    }
}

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
pub fn cell_text(c: crate::observe::Cell) -> String {
    use crate::observe::Cell;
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

/// The `run.json` record: what ran, with which configuration, where and how long.
#[derive(Debug, Serialize)]
pub struct RunInfo<C: Serialize> {
    pub command: &'static str,
    pub version: &'static str,
    pub config: C,
    pub backend: String,
    pub adapter: Option<String>,
    pub seconds: f64,
}

impl<C: Serialize> RunInfo<C> {
    /// The record of a command that ran on an ensemble backend.
    pub fn on_backend(
        command: &'static str,
        config: C,
        backend: &dyn crate::ensemble::Backend,
        seconds: f64,
    ) -> Self {
        Self {
            command,
            version: VERSION,
            config,
            backend: backend.label(),
            adapter: Some(backend.device()),
            seconds,
        }
    }

    /// Saves run.json into `out`, with `summary` as its `summary`, puts
    /// the folder in place, then prints `summary` as JSON on stdout with
    /// `--json`, or the human report otherwise.
    pub fn finish<S: Serialize>(
        &self,
        out: OutDir,
        json: bool,
        summary: &S,
        human: impl FnOnce(),
    ) -> Result<()> {
        let mut record = serde_json::to_value(self)?;
        record["summary"] = serde_json::to_value(summary)?;
        write_bytes(
            &out.path().join("run.json"),
            &serde_json::to_vec_pretty(&record)?,
        )?;
        out.commit()?;
        if json {
            println!("{}", serde_json::to_string_pretty(summary)?);
        } else {
            human();
        }
        Ok(())
    }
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
