//! Tiled sweeps: the grid cut into fixed tiles, each finished tile written
//! atomically as a Parquet part of the output folder (`parts/`), under a
//! manifest that holds a hash of everything that determines the numbers.
//! Built on them: resume (a rerun skips the finished tiles), shards (a
//! deterministic subset of the tiles, from `--shard` or a Slurm job array's
//! or Kubernetes Indexed Job's environment) and merge (every tile present
//! under one hash, gathered into the map in grid order).

use crate::dataset::{self, ParquetTable};
use crate::ensemble::Precision;
use crate::export::{prepare_out_dir, write_bytes, VERSION};
use crate::map::{
    attractor_labels, draw_attractors, draw_maps, map_cells, map_columns, subtitle,
    write_map_table, Attractor, TableFormat,
};
use crate::model::Backlash;
use crate::observe::{Cell, Horizon, Kind, Observables, Regime};
use crate::sweep::{progress_bar, Grid};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::{Path, PathBuf};

/// A basin map's attractor labelling: tolerance and most labels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Basin {
    pub tol: f64,
    pub max: usize,
}

/// Everything that determines a sweep's numbers. Its hash names the
/// configuration of a tiled output folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapConfig {
    pub grid: Grid,
    pub backlash: Backlash,
    pub horizon: Horizon,
    pub steps_per_period: u32,
    pub event_cap: u32,
    pub lyapunov: bool,
    pub x0: [f64; 3],
    pub precision: Precision,
    /// The backend kind: `cpu` or `wgpu`.
    pub backend: String,
    /// The slidemap version.
    pub version: String,
    /// Tile width and height, in grid cells.
    pub tile: [usize; 2],
    pub basin: Option<Basin>,
}

impl MapConfig {
    /// The hash of the configuration: 64-bit FNV-1a of its JSON (fields in
    /// declaration order, floats in shortest round-trip form), as hex. It
    /// tells configurations apart; it is not meant to resist forgery.
    pub fn hash(&self) -> String {
        let text = serde_json::to_string(self).expect("a config always serialises");
        let h = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
        });
        format!("{h:016x}")
    }

    pub fn tiling(&self) -> Tiling {
        Tiling::new(
            self.grid.x.count,
            self.grid.y.count,
            self.tile[0],
            self.tile[1],
        )
    }
}

/// Instance-steps a default tile aims at: about three seconds of the CPU
/// backend on two cores.
pub const TILE_WORK: u64 = 1 << 30;

/// The default tile of an `nx` by `ny` grid of instances of `steps` steps
/// each: about [`TILE_WORK`] instance-steps (a side between 16 and 1024;
/// on a GPU at least 512, as 2^18 instances fill a large GPU), evened out
/// so that the tiles of each axis have the same size give or take one.
pub fn default_tile(nx: usize, ny: usize, steps: u64, gpu: bool) -> [usize; 2] {
    let side = (((TILE_WORK / steps.max(1)) as f64).sqrt() as usize).clamp(16, 1024);
    let side = if gpu { side.max(512) } else { side };
    [nx, ny].map(|n| n.div_ceil(n.div_ceil(side).max(1)).max(1))
}

/// A grid of `nx` by `ny` cells cut into tiles of `w` by `h` cells (the
/// last column and row of tiles may be narrower), numbered row by row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tiling {
    pub nx: usize,
    pub ny: usize,
    pub w: usize,
    pub h: usize,
}

impl Tiling {
    pub fn new(nx: usize, ny: usize, w: usize, h: usize) -> Self {
        Self {
            nx,
            ny,
            w: w.clamp(1, nx.max(1)),
            h: h.clamp(1, ny.max(1)),
        }
    }

    fn columns(&self) -> usize {
        self.nx.div_ceil(self.w)
    }

    pub fn count(&self) -> usize {
        self.columns() * self.ny.div_ceil(self.h)
    }

    /// Tile `t`'s first cell (x, y) and its width and height.
    pub fn rect(&self, t: usize) -> (usize, usize, usize, usize) {
        let (x, y) = ((t % self.columns()) * self.w, (t / self.columns()) * self.h);
        (x, y, self.w.min(self.nx - x), self.h.min(self.ny - y))
    }

    /// The grid indices (row-major, x fastest) of tile `t`'s cells, row by row.
    pub fn cells(&self, t: usize) -> Vec<usize> {
        let (x, y, w, h) = self.rect(t);
        (y..y + h)
            .flat_map(|iy| (x..x + w).map(move |ix| iy * self.nx + ix))
            .collect()
    }
}

/// A deterministic subset of the tiles: tile t belongs to shard t mod count,
/// so every shard gets tiles from all over the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

/// A shard that cannot be.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShardError {
    #[error("{from} '{text}' must be K/N with whole numbers 0 <= K < N, such as 0/4")]
    Form { from: &'static str, text: String },
    #[error("{from}: shard {index} of {count} does not exist; K/N needs 0 <= K < N")]
    Range {
        from: &'static str,
        index: usize,
        count: usize,
    },
    #[error("{var} is '{text}', not a whole number")]
    Env { var: &'static str, text: String },
    #[error("JOB_COMPLETION_INDEX={index} needs the shard count: give --shards N or set SLIDEMAP_SHARDS")]
    NoCount { index: usize },
}

impl Shard {
    fn new(index: usize, count: usize, from: &'static str) -> Result<Self, ShardError> {
        if count == 0 || index >= count {
            return Err(ShardError::Range { from, index, count });
        }
        Ok(Self { index, count })
    }

    /// Parses `K/N` (0-based K).
    pub fn parse(text: &str) -> Result<Self, ShardError> {
        let form = || ShardError::Form {
            from: "--shard",
            text: text.to_string(),
        };
        let (k, n) = text.split_once('/').ok_or_else(form)?;
        let k = k.trim().parse().map_err(|_| form())?;
        let n = n.trim().parse().map_err(|_| form())?;
        Self::new(k, n, "--shard")
    }

    /// The shard a job array's task is: `SLURM_ARRAY_TASK_ID` counted from
    /// `SLURM_ARRAY_TASK_MIN` in steps of `SLURM_ARRAY_TASK_STEP`, of
    /// `SLURM_ARRAY_TASK_COUNT` (or MIN to MAX) tasks; else a Kubernetes
    /// Indexed Job's `JOB_COMPLETION_INDEX`, of `shards` (or
    /// `SLIDEMAP_SHARDS`). `None` outside both. `env` looks a variable up.
    pub fn from_env(
        env: impl Fn(&str) -> Option<String>,
        shards: Option<usize>,
    ) -> Result<Option<Self>, ShardError> {
        let number = |var: &'static str| -> Result<Option<usize>, ShardError> {
            env(var)
                .map(|text| {
                    text.trim()
                        .parse()
                        .map_err(|_| ShardError::Env { var, text })
                })
                .transpose()
        };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let count = match number("SLURM_ARRAY_TASK_COUNT")? {
                Some(n) => n,
                None => match number("SLURM_ARRAY_TASK_MAX")? {
                    Some(max) => max.saturating_sub(min) / step + 1,
                    None => 1,
                },
            };
            let index = id.saturating_sub(min) / step;
            return Self::new(index, count, "SLURM_ARRAY_TASK_ID").map(Some);
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = match shards {
                Some(n) => n,
                None => number("SLIDEMAP_SHARDS")?.ok_or(ShardError::NoCount { index })?,
            };
            return Self::new(index, count, "JOB_COMPLETION_INDEX").map(Some);
        }
        Ok(None)
    }

    pub fn owns(&self, tile: usize) -> bool {
        tile % self.count == self.index
    }
}

/// Why a tiled folder cannot be used or merged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TileError {
    #[error("{dir}: {missing} of {total} tiles are missing (tiles {list}); run the shards that own them (tile t belongs to shard t mod N), then merge again")]
    Missing {
        dir: String,
        missing: usize,
        total: usize,
        list: String,
    },
    #[error("{part} was made by another configuration (hash {found}; the manifest's is {expected}); remove it and rerun the shard that owns it")]
    OtherHash {
        part: String,
        found: String,
        expected: String,
    },
    #[error("{part} is corrupt or truncated ({why}); remove it and rerun the shard that owns it")]
    Corrupt { part: String, why: String },
    #[error("{dir} holds a sweep of another configuration ({diff}); rerun with --overwrite to replace it, or choose another --out")]
    OtherConfig { dir: String, diff: String },
    #[error("{dir} has no manifest.json, so it is not a tiled sweep's folder")]
    NoManifest { dir: String },
}

/// The manifest of a tiled folder (manifest.json).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Manifest {
    pub slidemap: String,
    pub hash: String,
    pub tiles: usize,
    pub config: MapConfig,
}

/// Key-value metadata keys of the parts and the map table.
pub const HASH_KEY: &str = "slidemap.hash";
pub const CONFIG_KEY: &str = "slidemap.config";
const TILE_KEY: &str = "slidemap.tile";

/// What a sweep writes into its folder: these files and `parts/`, and its
/// figures (every `.png`). `--overwrite` removes these and nothing else.
const RESULT_FILES: [&str; 5] = [
    "manifest.json",
    "run.json",
    "map.parquet",
    "map.csv",
    "parts",
];

/// Where a configuration's differences from another's are, as
/// `path: there vs here` for the first few leaves that differ.
fn differences(there: &serde_json::Value, here: &serde_json::Value) -> String {
    fn walk(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
        use serde_json::Value::Object;
        match (a, b) {
            (Object(x), Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                let null = serde_json::Value::Null;
                for k in keys {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(
                        &p,
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => out.push(format!("{path}: {a} there, {b} here")),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", there, here, &mut out);
    let more = out.len().saturating_sub(3);
    out.truncate(3);
    if more > 0 {
        out.push(format!("{more} more"));
    }
    out.join("; ")
}

/// Tile numbers as ranges: `0, 3-5, 9`.
fn ranges(tiles: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < tiles.len() {
        let mut j = i;
        while j + 1 < tiles.len() && tiles[j + 1] == tiles[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            tiles[i].to_string()
        } else {
            format!("{}-{}", tiles[i], tiles[j])
        });
        i = j + 1;
    }
    parts.join(", ")
}

/// A tiled output folder: manifest.json and the parts of finished tiles.
#[derive(Debug)]
pub struct TileStore {
    dir: PathBuf,
    pub manifest: Manifest,
    tiling: Tiling,
}

impl TileStore {
    /// Opens `dir` for `config`: writes its manifest if it has none (without
    /// replacing one another process wrote meanwhile), or checks that the
    /// one there has the same hash. A folder of another configuration is
    /// refused unless `overwrite`, which removes that sweep's files first.
    pub fn open(dir: &Path, config: &MapConfig, overwrite: bool) -> Result<Self> {
        let shown = dir.display().to_string();
        let manifest = Manifest {
            slidemap: VERSION.to_string(),
            hash: config.hash(),
            tiles: config.tiling().count(),
            config: config.clone(),
        };
        let path = dir.join("manifest.json");
        let existing = Self::read_manifest(dir);
        let other = match &existing {
            Ok(m) if m.hash == manifest.hash => None,
            Ok(m) => Some(differences(
                &serde_json::to_value(&m.config)?,
                &serde_json::to_value(config)?,
            )),
            // A finished result of an untiled run, or an unreadable manifest.
            Err(_) if path.exists() || dir.join("run.json").exists() => {
                Some("a result without a readable manifest".into())
            }
            Err(_) => None,
        };
        if let Some(diff) = other {
            if !overwrite {
                return Err(TileError::OtherConfig { dir: shown, diff }.into());
            }
            let figures = fs::read_dir(dir)
                .into_iter()
                .flatten()
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "png"));
            for p in RESULT_FILES.iter().map(|n| dir.join(n)).chain(figures) {
                let removed = if p.is_dir() {
                    fs::remove_dir_all(&p)
                } else {
                    fs::remove_file(&p)
                };
                match removed {
                    Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                        return Err(anyhow::Error::new(e)
                            .context(format!("--overwrite: cannot remove {}", p.display())));
                    }
                    _ => {}
                }
            }
        }
        if !path.exists() {
            let text = serde_json::to_vec_pretty(&manifest)?;
            let tmp = dir.join(format!(".manifest.json.partial-{}", std::process::id()));
            write_bytes(&tmp, &text)?;
            // A hard link does not replace: of shards starting together, one
            // manifest wins, and the others check theirs against it.
            let linked = fs::hard_link(&tmp, &path);
            let _ = fs::remove_file(&tmp);
            match linked {
                Err(e) if e.kind() != std::io::ErrorKind::AlreadyExists => {
                    return Err(
                        anyhow::Error::new(e).context(format!("cannot write {}", path.display()))
                    );
                }
                _ => {}
            }
            let written = Self::read_manifest(dir)?;
            if written.hash != manifest.hash {
                let diff = differences(
                    &serde_json::to_value(&written.config)?,
                    &serde_json::to_value(config)?,
                );
                return Err(TileError::OtherConfig { dir: shown, diff }.into());
            }
        }
        // After the manifest: a folder with parts/ always has one.
        prepare_out_dir(&dir.join("parts")).with_context(|| format!("--out {shown}"))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            tiling: config.tiling(),
            manifest,
        })
    }

    fn read_manifest(dir: &Path) -> Result<Manifest> {
        let path = dir.join("manifest.json");
        let text = fs::read(&path).map_err(|_| TileError::NoManifest {
            dir: dir.display().to_string(),
        })?;
        serde_json::from_slice(&text)
            .with_context(|| format!("{} is not a slidemap manifest", path.display()))
    }

    /// Opens a tiled folder as it is, for merging.
    pub fn load(dir: &Path) -> Result<Self> {
        let manifest = Self::read_manifest(dir)?;
        if manifest.config.hash() != manifest.hash {
            return Err(TileError::Corrupt {
                part: dir.join("manifest.json").display().to_string(),
                why: "its hash does not match its configuration".into(),
            }
            .into());
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            tiling: manifest.config.tiling(),
            manifest,
        })
    }

    pub fn config(&self) -> &MapConfig {
        &self.manifest.config
    }

    pub fn tiling(&self) -> Tiling {
        self.tiling
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where tile `t`'s part is.
    pub fn part(&self, t: usize) -> PathBuf {
        self.dir.join("parts").join(format!("tile-{t:06}.parquet"))
    }

    /// Whether tile `t` is finished (parts appear only whole).
    pub fn is_done(&self, t: usize) -> bool {
        self.part(t).is_file()
    }

    /// Removes the temporary files of parts that killed runs left (for a
    /// process that is the folder's only writer: the locked whole-map run,
    /// or merge once every tile is there).
    pub fn clear_partials(&self) {
        let parts = self.dir.join("parts");
        for entry in fs::read_dir(parts).into_iter().flatten().flatten() {
            if entry.file_name().to_string_lossy().contains(".partial-") {
                let _ = fs::remove_file(entry.path());
            }
        }
    }

    /// The tiles without a part.
    pub fn missing(&self) -> Vec<usize> {
        (0..self.tiling.count())
            .filter(|&t| !self.is_done(t))
            .collect()
    }

    /// The metadata every part and the map table carry.
    pub fn metadata(&self) -> Vec<(String, String)> {
        vec![
            (HASH_KEY.into(), self.manifest.hash.clone()),
            (
                CONFIG_KEY.into(),
                serde_json::to_string(&self.manifest.config).expect("serialises"),
            ),
        ]
    }

    /// Writes tile `t`'s observables (in [`Tiling::cells`] order) as its part.
    pub fn write(&self, t: usize, obs: &[Observables]) -> Result<()> {
        let config = self.config();
        let mut meta = self.metadata();
        meta.push((TILE_KEY.into(), t.to_string()));
        let mut table =
            ParquetTable::create(&self.part(t), &map_columns(config.lyapunov, false), &meta)?;
        for (&k, o) in self.tiling.cells(t).iter().zip(obs) {
            let (ix, iy, p) = config.grid.instance(k);
            table.row(&map_cells(
                (ix, iy),
                &p,
                config.grid.x0_of(k, config.x0),
                o,
                None,
            ))?;
        }
        table.save()
    }

    /// Reads tile `t`'s part back, checking its hash and its cells.
    pub fn read(&self, t: usize) -> Result<Vec<Observables>, TileError> {
        let part = self.part(t).display().to_string();
        let corrupt = |why: String| TileError::Corrupt {
            part: part.clone(),
            why,
        };
        let table = dataset::read(&self.part(t)).map_err(|e| corrupt(e.0))?;
        let found = table.metadata.get(HASH_KEY).cloned().unwrap_or_default();
        if found != self.manifest.hash {
            return Err(TileError::OtherHash {
                part,
                found,
                expected: self.manifest.hash.clone(),
            });
        }
        let cells = self.tiling.cells(t);
        if table.rows() != cells.len() {
            return Err(corrupt(format!(
                "{} rows, the tile has {} cells",
                table.rows(),
                cells.len()
            )));
        }
        let lyapunov = self.config().lyapunov;
        let observed: Vec<_> = Observables::columns(lyapunov).collect();
        let mut columns = vec![("ix", Kind::Count), ("iy", Kind::Count)];
        columns.extend(observed.iter().map(|c| (c.name, c.kind())));
        let nx = self.tiling.nx;
        let mut out = Vec::with_capacity(cells.len());
        table
            .for_each_row(&columns, |row| {
                let k = cells[out.len()];
                if row[..2] != [Cell::Count((k % nx) as u32), Cell::Count((k / nx) as u32)] {
                    return Err(dataset::ReadError(format!(
                        "row {} is not cell ({}, {})",
                        out.len(),
                        k % nx,
                        k / nx
                    )));
                }
                let mut o = Observables::BLANK;
                for (c, &cell) in observed.iter().zip(&row[2..]) {
                    (c.set)(&mut o, cell).ok_or_else(|| {
                        dataset::ReadError(format!("column {} holds {cell:?}", c.name))
                    })?;
                }
                out.push(o);
                Ok(())
            })
            .map_err(|e| corrupt(e.0))?;
        Ok(out)
    }

    /// Every tile's observables, in grid order: refuses a folder with a
    /// missing tile (naming them all), a part of another configuration, or
    /// a corrupt one, before anything is written. `progress` hears each
    /// tile's cells as it is read.
    pub fn gather(&self, progress: &dyn Fn(u64)) -> Result<Vec<Observables>, TileError> {
        let missing = self.missing();
        if !missing.is_empty() {
            return Err(TileError::Missing {
                dir: self.dir.display().to_string(),
                missing: missing.len(),
                total: self.tiling.count(),
                list: ranges(&missing),
            });
        }
        let mut obs = vec![Observables::BLANK; self.tiling.nx * self.tiling.ny];
        for t in 0..self.tiling.count() {
            let cells = self.tiling.cells(t);
            progress(cells.len() as u64);
            for (k, o) in cells.into_iter().zip(self.read(t)?) {
                obs[k] = o;
            }
        }
        Ok(obs)
    }
}

/// What a finished map holds, for run.json and the reports.
#[derive(Debug, Serialize)]
pub struct MapSummary {
    pub instances: usize,
    pub tiles: usize,
    pub regimes: std::collections::BTreeMap<&'static str, usize>,
    pub flagged: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lyapunov: Option<crate::spectrum::SpectrumSummary>,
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
pub fn finish_map(store: &TileStore, format: TableFormat) -> Result<MapSummary> {
    let pb = progress_bar((store.tiling.nx * store.tiling.ny) as u64, "reading tiles");
    let obs = store.gather(&|n| pb.inc(n))?;
    pb.finish_and_clear();
    store.clear_partials();
    let config = store.config();
    let labels = config.basin.map(|b| attractor_labels(&obs, b.tol, b.max));
    let dir = store.dir();
    let mut files = vec![write_map_table(
        dir,
        format,
        &config.grid,
        config.x0,
        &obs,
        labels.as_deref(),
        &store.metadata(),
    )?
    .to_string()];
    let subtitle = subtitle(&config.grid, config.backlash);
    files.extend(draw_maps(dir, &config.grid, &obs, &subtitle)?);
    if let Some(labels) = &labels {
        files.push(draw_attractors(dir, &config.grid, labels, &subtitle)?);
    }
    let mut regimes = std::collections::BTreeMap::new();
    for r in Regime::ALL {
        regimes.insert(r.name(), obs.iter().filter(|o| o.regime == r).count());
    }
    Ok(MapSummary {
        instances: obs.len(),
        tiles: store.tiling().count(),
        regimes,
        flagged: obs.iter().filter(|o| o.flags.any()).count(),
        lyapunov: crate::spectrum::SpectrumSummary::of(&obs),
        attractors: labels.as_ref().map(|l| {
            l.iter()
                .filter_map(|a| match a {
                    Attractor::Label(k) => Some(*k as usize + 1),
                    _ => None,
                })
                .max()
                .unwrap_or(0)
        }),
        files,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_every_cell_once_in_row_order() {
        for (nx, ny, w, h) in [(10, 7, 4, 3), (5, 5, 5, 5), (1, 9, 8, 2), (33, 2, 16, 16)] {
            let tiling = Tiling::new(nx, ny, w, h);
            let mut seen = vec![0; nx * ny];
            for t in 0..tiling.count() {
                let cells = tiling.cells(t);
                assert!(cells.windows(2).all(|p| p[0] < p[1]), "{cells:?}");
                for k in cells {
                    seen[k] += 1;
                }
            }
            assert!(seen.iter().all(|&n| n == 1), "{nx}x{ny} by {w}x{h}");
        }
    }

    #[test]
    fn shards_partition_the_tiles_and_come_from_the_environment() {
        let shards: Vec<Shard> = (0..4).map(|k| Shard::new(k, 4, "t").unwrap()).collect();
        for t in 0..23 {
            assert_eq!(shards.iter().filter(|s| s.owns(t)).count(), 1);
        }
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        for bad in ["5/4", "4/4", "0/0", "a/4", "1", "-1/4", "1/4/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |vars: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                vars.iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "4"),
            ("SLURM_ARRAY_TASK_MAX", "11"),
        ]);
        assert_eq!(
            Shard::from_env(slurm, None),
            Ok(Some(Shard { index: 3, count: 8 }))
        );
        let stepped = env(&[
            ("SLURM_ARRAY_TASK_ID", "6"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::from_env(stepped, None),
            Ok(Some(Shard { index: 3, count: 4 }))
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "2"), ("SLIDEMAP_SHARDS", "3")]);
        assert_eq!(
            Shard::from_env(k8s, None),
            Ok(Some(Shard { index: 2, count: 3 }))
        );
        assert_eq!(
            Shard::from_env(k8s, Some(5)),
            Ok(Some(Shard { index: 2, count: 5 }))
        );
        let no_count = env(&[("JOB_COMPLETION_INDEX", "2")]);
        assert_eq!(
            Shard::from_env(no_count, None),
            Err(ShardError::NoCount { index: 2 })
        );
        let bad = env(&[("SLURM_ARRAY_TASK_ID", "x")]);
        assert!(Shard::from_env(bad, None).is_err());
        assert_eq!(Shard::from_env(env(&[]), None), Ok(None));
    }

    #[test]
    fn missing_tiles_read_as_ranges() {
        assert_eq!(ranges(&[0, 3, 4, 5, 9]), "0, 3-5, 9");
        assert_eq!(ranges(&[]), "");
    }
}
