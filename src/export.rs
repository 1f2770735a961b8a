//! Output files: every file is written to a temporary name beside its
//! target and renamed into place only when complete, so an output either
//! appears whole or not at all. Also the `run.json` record of each command.

use anyhow::{Context, Result};
use serde::Serialize;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Creates the output folder and proves it is writable, before any long work.
pub fn prepare_out_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir)
        .with_context(|| format!("cannot create --out folder {}", dir.display()))?;
    let probe = dir.join(format!(".slidemap-probe-{}", std::process::id()));
    fs::write(&probe, b"")
        .with_context(|| format!("cannot write to --out folder {}", dir.display()))?;
    let _ = fs::remove_file(probe);
    Ok(())
}

/// A temporary path beside `target` with the same extension (plotters picks
/// the image format from it).
fn temp_beside(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    target.with_file_name(format!(
        ".{}.partial-{}.{}",
        name,
        std::process::id(),
        extension(target)
    ))
}

fn extension(p: &Path) -> String {
    p.extension()
        .map(|e| e.to_string_lossy().into_owned())
        .unwrap_or_else(|| "tmp".into())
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

/// A CSV table built in memory and written atomically.
pub struct Table {
    writer: csv::Writer<Vec<u8>>,
}

impl Table {
    pub fn new(header: &[&str]) -> Result<Self> {
        let mut writer = csv::Writer::from_writer(Vec::new());
        writer.write_record(header)?;
        Ok(Self { writer })
    }

    pub fn row<I, S>(&mut self, fields: I) -> Result<()>
    where
        I: IntoIterator<Item = S>,
        S: AsRef<[u8]>,
    {
        self.writer.write_record(fields)?;
        Ok(())
    }

    pub fn save(self, target: &Path) -> Result<()> {
        let bytes = self
            .writer
            .into_inner()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        write_bytes(target, &bytes)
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
    pub fn save(&self, dir: &Path) -> Result<()> {
        let json = serde_json::to_vec_pretty(self)?;
        write_bytes(&dir.join("run.json"), &json)
    }
}

pub const VERSION: &str = env!("CARGO_PKG_VERSION");
