//! Tiled sweeps: the grid cut into fixed tiles, each finished tile written
//! atomically as a Parquet part of the output folder (`parts/`), under a
//! manifest that holds a hash of everything that determines the numbers.
//! Built on them: resume (a rerun skips the finished tiles), shards (a
//! deterministic subset of the tiles, from `--shard` or a Slurm job array's
//! or Kubernetes Indexed Job's environment) and merge (every tile present
//! under one hash, gathered into the map in grid order). The paper's
//! sweeps ([`MapConfig`]) and a model file's maps ([`ModelTileConfig`])
//! share it through [`TileConfig`].

use crate::core::grid::{Axis, Grid};
use crate::core::model::Backlash;
use crate::core::observe::{Horizon, Kind, Observables};
use crate::core::progress::Progress;
use crate::ensemble::Precision;
use crate::io::dataset::{self, ParquetTable};
use crate::io::disk::Entry;
use crate::io::export::{prepare_out_dir, write_bytes, WriteError, VERSION};
use crate::io::table::{coordinates_agree, map_categories, map_cells, map_columns, COORDINATES};
use serde::{Deserialize, Serialize};
use std::fs;
use std::path::{Path, PathBuf};

/// The most labels an attractor map can draw.
pub(crate) const MAX_ATTRACTORS: usize = 8;

/// A basin map's attractor labelling: tolerance and most labels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Basin {
    pub tol: f64,
    pub max: usize,
}

/// Everything that determines a sweep's numbers. Its hash names the
/// configuration of a tiled output folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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

/// What a tiled folder's manifest holds: everything that determines a
/// map's numbers, for the paper's system ([`MapConfig`]) or a model file
/// ([`ModelTileConfig`]).
pub trait TileConfig: Clone + Serialize + serde::de::DeserializeOwned {
    /// The manifest's `kind`: none for the paper's sweeps (whose manifests
    /// predate it), `model-map` for a model file's.
    const KIND: Option<&'static str>;

    /// The hash of the configuration: 64-bit FNV-1a of its JSON (fields in
    /// declaration order, floats in shortest round-trip form), as hex. It
    /// tells configurations apart; it is not meant to resist forgery.
    fn hash(&self) -> String {
        let text = serde_json::to_string(self).expect("a config always serialises");
        crate::core::system::fnv_hex(text.as_bytes())
    }

    fn tiling(&self) -> Tiling;

    /// Checks a configuration read from disk as a command line's is
    /// checked; says what is wrong.
    fn check(&self) -> Result<(), String>;

    /// Each setting by its name, with its value as one would type it, for
    /// the error that compares two configurations.
    fn settings(&self) -> Vec<(String, String)>;

    /// The columns of a tile's part.
    fn part_columns(&self) -> Vec<(String, Kind)>;
}

impl MapConfig {
    /// The hash of the configuration ([`TileConfig::hash`]).
    pub fn hash(&self) -> String {
        TileConfig::hash(self)
    }

    pub(crate) fn tiling(&self) -> Tiling {
        Tiling::new(
            self.grid.x.count,
            self.grid.y.count,
            self.tile[0],
            self.tile[1],
        )
    }
}

impl TileConfig for MapConfig {
    const KIND: Option<&'static str> = None;

    fn tiling(&self) -> Tiling {
        MapConfig::tiling(self)
    }

    fn check(&self) -> Result<(), String> {
        MapConfig::check(self)
    }

    fn settings(&self) -> Vec<(String, String)> {
        MapConfig::settings(self)
    }

    fn part_columns(&self) -> Vec<(String, Kind)> {
        map_columns(self.lyapunov, false)
            .into_iter()
            .map(|(n, k)| (n.to_string(), k))
            .collect()
    }
}

/// A model file's tiled map: the map's settings as its run.json keeps
/// them (the model's id, hash, text and parameters, the axes, the times,
/// the scheme), the backend kind, the slidemap version and the tile. The
/// model is read from the text kept here and checked against its hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelTileConfig {
    pub record: serde_json::Value,
    /// `cpu` or `wgpu`.
    pub backend: String,
    pub version: String,
    pub tile: [usize; 2],
}

impl ModelTileConfig {
    /// The model the record keeps, read from its text and checked
    /// against the hash beside it.
    pub fn system(&self) -> Result<crate::core::system::System, String> {
        let model = &self.record["model"];
        let (id, text, hash) = (
            model["id"].as_str().ok_or("it names no model id")?,
            model["text"].as_str().ok_or("it keeps no model text")?,
            model["hash"].as_str().ok_or("it keeps no model hash")?,
        );
        let sys = crate::core::system::System::parse(
            id,
            "the model kept in manifest.json",
            text.as_bytes(),
        )
        .map_err(|e| e.to_string())?;
        if sys.hash != hash {
            return Err(format!(
                "the model text kept in it has hash {}, not the {hash} recorded beside it",
                sys.hash
            ));
        }
        Ok(sys)
    }

    /// Axis `which` ("x" or "y") of the record, over a parameter of `sys`
    /// or the start of one of its states (`x1_0`).
    pub fn axis(&self, which: &str, sys: &crate::core::system::System) -> Result<Axis, String> {
        let a: Axis = serde_json::from_value(self.record[which].clone())
            .map_err(|e| format!("its axis {which}: {e}"))?;
        let known = |name: &str| {
            sys.param_index(name).is_some()
                || name
                    .strip_suffix("_0")
                    .is_some_and(|s| sys.state_index(s).is_some())
        };
        Axis::parse_with(
            &format!("{}={}:{}:{}", a.name, a.start, a.end, a.count),
            known,
        )
        .map_err(|e| format!("its axis {which}: {e}"))?;
        Ok(a)
    }

    /// Whether the map measures each cell's Lyapunov spectrum.
    pub fn lyapunov(&self) -> bool {
        self.record["lyapunov"].as_bool() == Some(true)
    }

    fn counts(&self) -> [usize; 2] {
        ["x", "y"].map(|w| self.record[w]["count"].as_u64().unwrap_or(0) as usize)
    }
}

impl TileConfig for ModelTileConfig {
    const KIND: Option<&'static str> = Some("model-map");

    fn tiling(&self) -> Tiling {
        let [nx, ny] = self.counts();
        Tiling::new(nx, ny, self.tile[0], self.tile[1])
    }

    fn check(&self) -> Result<(), String> {
        let sys = self.system()?;
        let (x, y) = (self.axis("x", &sys)?, self.axis("y", &sys)?);
        crate::core::size::instances("the grid", &[x.count, y.count]).map_err(|e| e.to_string())?;
        if self.tile.contains(&0) {
            return Err("a tile side of 0".into());
        }
        if !["cpu", "wgpu"].contains(&self.backend.as_str()) {
            return Err(format!("a backend '{}'", self.backend));
        }
        Ok(())
    }

    fn settings(&self) -> Vec<(String, String)> {
        let model = &self.record["model"];
        let short = crate::core::parse::short;
        let text = |v: &serde_json::Value| match v {
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Number(n) => n.as_f64().map_or(n.to_string(), short),
            v => match serde_json::from_value::<Axis>(v.clone()) {
                Ok(a) => format!("{}={}:{}:{}", a.name, short(a.start), short(a.end), a.count),
                Err(_) => v.to_string(),
            },
        };
        let mut s = vec![(
            "model".to_string(),
            format!("'{}' (hash {})", text(&model["id"]), text(&model["hash"])),
        )];
        if let Some(params) = model["params"].as_object() {
            s.extend(params.iter().map(|(k, v)| (format!("set {k}"), text(v))));
        }
        if let Some(record) = self.record.as_object() {
            s.extend(
                record
                    .iter()
                    .filter(|(k, _)| *k != "model")
                    .map(|(k, v)| (k.clone(), text(v))),
            );
        }
        s.extend([
            ("backend".into(), self.backend.clone()),
            ("version".into(), self.version.clone()),
            ("tile".into(), format!("{}x{}", self.tile[0], self.tile[1])),
        ]);
        s
    }

    fn part_columns(&self) -> Vec<(String, Kind)> {
        let Ok(sys) = self.system() else {
            return Vec::new();
        };
        let (Ok(x), Ok(y)) = (self.axis("x", &sys), self.axis("y", &sys)) else {
            return Vec::new();
        };
        crate::io::table::model_map_columns(&sys, (&x.name, &y.name), self.lyapunov())
    }
}

/// Instance-steps a default tile aims at: about three seconds of the CPU
/// backend on two cores.
pub(crate) const TILE_WORK: u64 = 1 << 30;

/// The default tile of an `nx` by `ny` grid of instances of `steps` steps
/// each: about [`TILE_WORK`] instance-steps (a side between 16 and 1024;
/// on a GPU at least 512, as 2^18 instances fill a large GPU), evened out
/// so that the tiles of each axis have the same size give or take one.
pub(crate) fn default_tile(nx: usize, ny: usize, steps: u64, gpu: bool) -> [usize; 2] {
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
    pub(crate) fn rect(&self, t: usize) -> (usize, usize, usize, usize) {
        let (x, y) = ((t % self.columns()) * self.w, (t / self.columns()) * self.h);
        (x, y, self.w.min(self.nx - x), self.h.min(self.ny - y))
    }

    /// The rows of tiles, from the lowest: each band's first grid row and
    /// its height, and its tiles.
    pub(crate) fn bands(
        &self,
    ) -> impl Iterator<Item = (usize, usize, std::ops::Range<usize>)> + '_ {
        let columns = self.columns();
        (0..self.ny.div_ceil(self.h)).map(move |b| {
            let y = b * self.h;
            (y, self.h.min(self.ny - y), b * columns..(b + 1) * columns)
        })
    }

    /// The grid indices (row-major, x fastest) of tile `t`'s cells, row by row.
    pub(crate) fn cells(&self, t: usize) -> Vec<usize> {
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
    #[error("{var} is not valid UTF-8 text")]
    NotText { var: &'static str },
    /// Job-array variables that contradict one another.
    #[error("{what}; a job array's variables must agree")]
    Array { what: String },
    /// A job array's variable that the shard needs is not set.
    #[error("{set} is set but {missing} is not, so the shard count is unknown")]
    Unset {
        set: &'static str,
        missing: &'static str,
    },
    #[error("JOB_COMPLETION_INDEX={index} needs the shard count: give --shards N or set SLIDEMAP_SHARDS")]
    NoCount { index: usize },
    #[error("{from} {count} must be at least 1")]
    NoShards { from: &'static str, count: usize },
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
    /// `SLURM_ARRAY_TASK_MIN` in steps of `SLURM_ARRAY_TASK_STEP` (1 if
    /// unset), of `SLURM_ARRAY_TASK_COUNT` (or MIN to MAX) tasks; else a
    /// Kubernetes Indexed Job's `JOB_COMPLETION_INDEX`, of `shards` (or
    /// `SLIDEMAP_SHARDS`). `None` outside both. `env` looks a variable up.
    /// Variables that contradict one another (an ID off the MIN..MAX grid,
    /// a COUNT that MIN..MAX does not give, STEP 0) are refused by name.
    pub fn from_env(
        env: impl Fn(&str) -> Option<std::ffi::OsString>,
        shards: Option<usize>,
    ) -> Result<Option<Self>, ShardError> {
        let number = |var: &'static str| -> Result<Option<usize>, ShardError> {
            let Some(value) = env(var) else {
                return Ok(None);
            };
            let text = value
                .into_string()
                .map_err(|_| ShardError::NotText { var })?;
            let n = text.trim().parse().map_err(|_| ShardError::Env {
                var,
                text: text.clone(),
            })?;
            Ok(Some(n))
        };
        let array = |what: String| ShardError::Array { what };
        if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            const ID: &str = "SLURM_ARRAY_TASK_ID";
            let min = number("SLURM_ARRAY_TASK_MIN")?.ok_or(ShardError::Unset {
                set: ID,
                missing: "SLURM_ARRAY_TASK_MIN",
            })?;
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1);
            if step == 0 {
                return Err(array("SLURM_ARRAY_TASK_STEP is 0".into()));
            }
            if id < min {
                return Err(array(format!(
                    "SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"
                )));
            }
            if (id - min) % step != 0 {
                return Err(array(format!(
                    "SLURM_ARRAY_TASK_ID={id} is not on the grid SLURM_ARRAY_TASK_MIN={min} + k * SLURM_ARRAY_TASK_STEP={step}"
                )));
            }
            let from_max = match number("SLURM_ARRAY_TASK_MAX")? {
                Some(max) if max < min => {
                    return Err(array(format!(
                        "SLURM_ARRAY_TASK_MAX={max} is below SLURM_ARRAY_TASK_MIN={min}"
                    )))
                }
                Some(max) if id > max => {
                    return Err(array(format!(
                        "SLURM_ARRAY_TASK_ID={id} is above SLURM_ARRAY_TASK_MAX={max}"
                    )))
                }
                Some(max) => Some((max - min) / step + 1),
                None => None,
            };
            let count = match (number("SLURM_ARRAY_TASK_COUNT")?, from_max) {
                (Some(n), Some(m)) if n != m => {
                    return Err(array(format!(
                    "SLURM_ARRAY_TASK_COUNT={n}, but MIN to MAX in steps of {step} makes {m} tasks"
                )))
                }
                (Some(n), _) => n,
                (None, Some(m)) => m,
                (None, None) => {
                    return Err(ShardError::Unset {
                        set: ID,
                        missing: "SLURM_ARRAY_TASK_COUNT (or SLURM_ARRAY_TASK_MAX)",
                    })
                }
            };
            return Self::new((id - min) / step, count, ID).map(Some);
        }
        if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = match shards {
                Some(n) => n,
                None => number("SLIDEMAP_SHARDS")?.ok_or(ShardError::NoCount { index })?,
            };
            if count == 0 {
                let from = if shards.is_some() {
                    "--shards"
                } else {
                    "SLIDEMAP_SHARDS"
                };
                return Err(ShardError::NoShards { from, count });
            }
            return Self::new(index, count, "JOB_COMPLETION_INDEX").map(Some);
        }
        Ok(None)
    }

    pub(crate) fn owns(&self, tile: usize) -> bool {
        tile % self.count == self.index
    }

    /// How many tiles of `tiling` this shard owns, once their cells'
    /// results (`bytes` each) are known to fit in memory: a shard holds
    /// only its own ([`crate::core::size::shard_results_fit`]).
    pub(crate) fn fits(
        &self,
        tiling: &Tiling,
        bytes: usize,
    ) -> Result<usize, crate::core::size::SizeError> {
        let (mut tiles, mut cells) = (0, 0);
        for t in (0..tiling.count()).filter(|&t| self.owns(t)) {
            let (_, _, w, h) = tiling.rect(t);
            (tiles, cells) = (tiles + 1, cells + w * h);
        }
        crate::core::size::shard_results_fit(
            &format!("{}/{}", self.index, self.count),
            cells as u64,
            (tiling.nx * tiling.ny) as u64,
            bytes,
        )?;
        Ok(tiles)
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
    /// A part of a map of another model (or other settings of it).
    #[error("{part} is {why}; remove it and rerun the shard that owns it with this map's model")]
    OtherModel { part: String, why: String },
    #[error("{part} is corrupt or truncated ({why}); remove it and rerun the shard that owns it")]
    Corrupt { part: String, why: String },
    /// Something other than a part is where a part (or parts/, or the
    /// manifest) goes, or it cannot be read.
    #[error("{what}; nothing was written")]
    NotAPart { what: String },
    #[error("{dir} holds a sweep of another configuration ({diff}); rerun with `overwrite` to replace it, or choose another output folder")]
    OtherConfig { dir: String, diff: String },
    /// A tile's part, the manifest or a folder that could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("{dir} has no manifest.json, so it is not a tiled sweep's folder")]
    NoManifest { dir: String },
    /// A manifest that is not a true record of a sweep.
    #[error("{path} is not a slidemap manifest: {why}")]
    BadManifest { path: String, why: String },
}

/// The manifest of a tiled folder (manifest.json): the configuration and
/// its hash, written before any tile; the files that finishing the map
/// wrote beside the parts; and which of this configuration's settings
/// were the command line's defaults, for the error that compares two.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, bound = "C: TileConfig")]
pub struct Manifest<C = MapConfig> {
    pub slidemap: String,
    /// What the folder maps ([`TileConfig::KIND`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    pub hash: String,
    pub tiles: usize,
    pub config: C,
    #[serde(default)]
    pub files: Vec<String>,
    #[serde(default)]
    pub defaults: Vec<String>,
}

/// The largest manifest read back (a real one is about 2 KB).
const MANIFEST_CAP: u64 = 1 << 20;

/// A tiled folder's manifest, of either kind.
#[derive(Debug, Clone)]
pub enum AnyManifest {
    Paper(Box<Manifest>),
    Model(Box<Manifest<ModelTileConfig>>),
}

impl AnyManifest {
    /// The manifest in `dir` of the kind it names, read as
    /// [`Manifest::read`] reads it.
    pub fn read(dir: &Path) -> Result<Self, TileError> {
        let bytes = read_manifest(dir)?;
        let kind: Option<String> = serde_json::from_slice::<serde_json::Value>(&bytes)
            .ok()
            .and_then(|v| v["kind"].as_str().map(String::from));
        match kind.as_deref() {
            Some(k) if Some(k) == ModelTileConfig::KIND => {
                Manifest::of(dir, &bytes).map(|m| Self::Model(Box::new(m)))
            }
            _ => Manifest::of(dir, &bytes).map(|m| Self::Paper(Box::new(m))),
        }
    }

    /// Whether it is a model file's map's.
    pub fn is_model(&self) -> bool {
        matches!(self, Self::Model(_))
    }
}

/// The bytes of the manifest in `dir`: a regular file of at most
/// `MANIFEST_CAP` bytes.
fn read_manifest(dir: &Path) -> Result<Vec<u8>, TileError> {
    let path = dir.join("manifest.json");
    match crate::io::disk::read_capped(&path, MANIFEST_CAP) {
        Err(crate::io::disk::DiskError::Missing { .. }) => Err(TileError::NoManifest {
            dir: dir.display().to_string(),
        }),
        other => other.map_err(|e| TileError::NotAPart {
            what: e.to_string(),
        }),
    }
}

impl<C: TileConfig> Manifest<C> {
    /// The manifest in `dir`, trusted for nothing: a regular file of at
    /// most `MANIFEST_CAP` bytes, of exactly this form, whose hash is its
    /// configuration's and whose configuration passes every check a
    /// command line's does.
    pub fn read(dir: &Path) -> Result<Self, TileError> {
        Self::of(dir, &read_manifest(dir)?)
    }

    /// The manifest of `dir` from its bytes, checked as [`Manifest::read`]
    /// says.
    fn of(dir: &Path, bytes: &[u8]) -> Result<Self, TileError> {
        let shown = dir.join("manifest.json").display().to_string();
        let bad = |why: String| TileError::BadManifest {
            path: shown.clone(),
            why,
        };
        let m: Self = serde_json::from_slice(bytes).map_err(|e| bad(e.to_string()))?;
        if m.kind.as_deref() != C::KIND {
            let what = |k: Option<&str>| match k {
                None => "the paper's system's sweep".to_string(),
                Some(k) => format!("a {k}"),
            };
            return Err(bad(format!(
                "it is {}'s, not {}'s",
                what(m.kind.as_deref()),
                what(C::KIND)
            )));
        }
        if m.config.hash() != m.hash {
            return Err(bad(format!(
                "its hash {} is not its configuration's ({})",
                m.hash,
                m.config.hash()
            )));
        }
        m.config.check().map_err(bad)?;
        let tiles = m.config.tiling().count();
        if m.tiles != tiles {
            return Err(bad(format!(
                "it counts {} tiles, its configuration makes {tiles}",
                m.tiles
            )));
        }
        if let Some(f) = m
            .files
            .iter()
            .find(|f| !RESULT_NAMES.contains(&f.as_str()) && !is_figure(f))
        {
            return Err(bad(format!("it lists '{f}', which no sweep writes")));
        }
        Ok(m)
    }
}

/// Whether a name is one of a sweep's figures (a plain `NAME.png` or
/// `NAME.svg`).
fn is_figure(name: &str) -> bool {
    let stem = name
        .strip_suffix(".png")
        .or_else(|| name.strip_suffix(".svg"));
    stem.is_some_and(|stem| {
        !stem.is_empty() && stem.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    })
}

/// Key-value metadata keys of the parts and the map table.
pub(crate) const HASH_KEY: &str = "slidemap.hash";
pub(crate) const CONFIG_KEY: &str = "slidemap.config";
/// The map table's own keys: the parameter (or state component) of each
/// axis, and the category lists of its categorical columns (JSON).
const X_KEY: &str = "slidemap.x";
const Y_KEY: &str = "slidemap.y";
const CATEGORIES_KEY: &str = "slidemap.categories";
const TILE_KEY: &str = "slidemap.tile";

/// What finishing a map writes beside its figures.
const RESULT_NAMES: [&str; 3] = ["run.json", "map.parquet", "map.csv"];

impl MapConfig {
    /// The key-value metadata of the parts: the hash and the configuration.
    pub(crate) fn metadata(&self) -> Vec<(String, String)> {
        vec![
            (HASH_KEY.into(), self.hash()),
            (
                CONFIG_KEY.into(),
                serde_json::to_string(self).expect("serialises"),
            ),
        ]
    }

    /// The map table's metadata: the parts' keys, each axis's name, and
    /// every categorical column's full category list in code order.
    pub fn table_metadata(&self) -> Vec<(String, String)> {
        let mut m = self.metadata();
        m.push((X_KEY.into(), self.grid.x.name.clone()));
        m.push((Y_KEY.into(), self.grid.y.name.clone()));
        let categories: serde_json::Map<String, serde_json::Value> =
            map_categories(self.basin.map(|b| b.max))
                .into_iter()
                .filter(|(name, _)| *name != "dynamics" || self.lyapunov)
                .map(|(name, list)| (name.to_string(), list.into()))
                .collect();
        m.push((
            CATEGORIES_KEY.into(),
            serde_json::Value::Object(categories).to_string(),
        ));
        m
    }

    /// Whether the whole map's results fit in memory, for what holds them
    /// all (a merge, a map read back); a shard checks its own
    /// ([`Shard::fits`]).
    pub(crate) fn fits_whole(&self) -> Result<(), crate::core::size::SizeError> {
        let count = self.grid.len() as u64;
        crate::core::size::results_fit("the map", count, std::mem::size_of::<Observables>())
    }

    /// Checks a configuration read from disk as a command line's is
    /// checked: every size through [`crate::core::size`] (but the whole
    /// map's results against memory, which only what holds them all
    /// checks), every value as the model takes it. Says what is wrong.
    pub(crate) fn check(&self) -> Result<(), String> {
        let grid = &self.grid;
        for a in [&grid.x, &grid.y] {
            Axis::parse(&format!("{}={}:{}:{}", a.name, a.start, a.end, a.count))
                .map_err(|e| format!("axis {}: {e}", a.name))?;
        }
        grid.base.validate().map_err(|e| e.to_string())?;
        Grid::new(grid.x.clone(), grid.y.clone(), grid.base).map_err(|e| e.to_string())?;
        // The whole map's results are checked against memory by what holds
        // them all (a merge, a map read whole); a shard holds its own.
        crate::core::size::instances("the grid", &[grid.x.count, grid.y.count])
            .map_err(|e| e.to_string())?;
        let h = self.horizon;
        let total = crate::core::size::horizon(h.transient_periods as u64, h.window_periods as u64)
            .map_err(|e| e.to_string())?;
        if h.window_periods == 0 {
            return Err("its window has no period".into());
        }
        if self.steps_per_period < 4 {
            return Err(format!(
                "{} steps per period, fewer than 4",
                self.steps_per_period
            ));
        }
        crate::core::size::steps(total, self.steps_per_period as u64).map_err(|e| e.to_string())?;
        if self.event_cap < 1 {
            return Err("an event cap of 0".into());
        }
        if self.x0.iter().any(|v| !v.is_finite()) {
            return Err("an initial state that is not finite".into());
        }
        if self.tile.contains(&0) {
            return Err("a tile side of 0".into());
        }
        if !["cpu", "wgpu"].contains(&self.backend.as_str()) {
            return Err(format!("a backend '{}'", self.backend));
        }
        match (&self.basin, grid.has_state_axis()) {
            (Some(b), true)
                if b.tol.is_finite() && b.tol > 0.0 && (1..=MAX_ATTRACTORS).contains(&b.max) =>
            {
                Ok(())
            }
            (Some(b), true) => Err(format!(
                "attractor labels of tolerance {} and at most {}",
                b.tol, b.max
            )),
            (None, false) => Ok(()),
            (Some(_), false) => Err("attractor labels without an initial-state axis".into()),
            (None, true) => Err("an initial-state axis without attractor labels".into()),
        }
    }

    /// What a run of this configuration does, in one line: the axes with
    /// their ranges and counts, the instances, the tiles, and `backend`
    /// (its label, which names the precision).
    pub(crate) fn plan(&self, backend: &str) -> String {
        let short = crate::core::parse::short;
        let axis = |a: &Axis| {
            format!(
                "{} from {} to {} ({} values)",
                a.name,
                short(a.start),
                short(a.end),
                a.count
            )
        };
        let tiles = self.tiling().count();
        format!(
            "sweep of {} by {}: {} instances in {tiles} tile{} of {}x{}, on {backend}",
            axis(&self.grid.x),
            axis(&self.grid.y),
            self.grid.len(),
            if tiles == 1 { "" } else { "s" },
            self.tiling().w,
            self.tiling().h,
        )
    }

    /// Each setting by its name in a sweep's configuration (`set NAME` for
    /// a parameter), with its value as one would type it.
    fn settings(&self) -> Vec<(String, String)> {
        let short = crate::core::parse::short;
        let axis = |a: &Axis| format!("{}={}:{}:{}", a.name, short(a.start), short(a.end), a.count);
        let mut s = vec![
            ("x".to_string(), axis(&self.grid.x)),
            ("y".to_string(), axis(&self.grid.y)),
        ];
        for (name, value) in crate::core::model::PARAM_NAMES
            .iter()
            .zip(self.grid.base.to_array())
        {
            s.push((format!("set {name}"), short(value)));
        }
        let periods = |n: u32| format!("{n} periods");
        let basin = self.basin.as_ref();
        s.extend([
            ("backlash".to_string(), self.backlash.to_string()),
            ("transient".into(), periods(self.horizon.transient_periods)),
            ("window".into(), periods(self.horizon.window_periods)),
            ("steps_per_period".into(), self.steps_per_period.to_string()),
            ("event_cap".into(), self.event_cap.to_string()),
            (
                "lyapunov".into(),
                if self.lyapunov { "on" } else { "off" }.into(),
            ),
            ("x0".into(), self.x0.map(|v| v.to_string()).join(",")),
            ("precision".into(), self.precision.name().into()),
            ("backend".into(), self.backend.clone()),
            ("version".into(), self.version.clone()),
            ("tile".into(), format!("{}x{}", self.tile[0], self.tile[1])),
            (
                "attractor_tol".into(),
                basin.map_or("none".into(), |b| b.tol.to_string()),
            ),
            (
                "attractors".into(),
                basin.map_or("none".into(), |b| b.max.to_string()),
            ),
        ]);
        s
    }
}

/// Where two configurations differ, setting by setting in backticks:
/// `` `tile` 128x128 (the default) there, 64x64 here``, for the first few
/// settings that differ; a value that was its front end's default says so.
fn differences<C: TileConfig>(there: &Manifest<C>, here: &Manifest<C>) -> String {
    let mark = |m: &Manifest<C>, name: &str| match m.defaults.iter().any(|d| d == name) {
        true => " (the default)",
        false => "",
    };
    let out: Vec<String> = there
        .config
        .settings()
        .into_iter()
        .zip(here.config.settings())
        .filter(|(a, b)| a.1 != b.1)
        .map(|((name, a), (_, b))| {
            let shown = match name.as_str() {
                "version" => "the slidemap version".to_string(),
                _ => format!("`{name}`"),
            };
            format!(
                "{shown} {a}{} there, {b}{} here",
                mark(there, &name),
                mark(here, &name)
            )
        })
        .collect();
    let more = out.len().saturating_sub(4);
    let mut shown: Vec<String> = out.into_iter().take(4).collect();
    if more > 0 {
        shown.push(format!("{more} more"));
    }
    shown.join("; ")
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

/// The process that a temporary file's name (`.NAME.partial-PID.EXT`)
/// says is writing it.
fn partial_pid(name: &str) -> Option<u32> {
    let rest = &name[name.find(".partial-")? + ".partial-".len()..];
    rest.split('.').next()?.parse().ok()
}

/// A tiled output folder: manifest.json and the parts of finished tiles.
#[derive(Debug)]
pub struct TileStore<C: TileConfig = MapConfig> {
    dir: PathBuf,
    pub manifest: Manifest<C>,
    tiling: Tiling,
    /// The columns of every part ([`TileConfig::part_columns`], taken
    /// once: a model's are read from its text).
    columns: Vec<(String, Kind)>,
}

impl<C: TileConfig> TileStore<C> {
    /// Opens `dir` for `config` (with `defaults`, the settings that were
    /// the command line's defaults), given the manifest found there (see
    /// [`crate::io::output::OutDir::in_place`]): writes the manifest if there
    /// is none (without replacing one another process wrote meanwhile), or
    /// checks that the one there has the same hash. A folder of another
    /// configuration is refused unless `overwrite`, which first removes
    /// what that sweep wrote, as its manifest lists it, and nothing else.
    pub(crate) fn open(
        dir: &Path,
        config: &C,
        defaults: Vec<String>,
        found: Option<Manifest<C>>,
        overwrite: bool,
    ) -> Result<Self, TileError> {
        let shown = dir.display().to_string();
        let manifest = Manifest {
            slidemap: VERSION.to_string(),
            kind: C::KIND.map(String::from),
            hash: config.hash(),
            tiles: config.tiling().count(),
            config: config.clone(),
            files: Vec::new(),
            defaults,
        };
        let mut store = Self {
            dir: dir.to_path_buf(),
            tiling: config.tiling(),
            columns: config.part_columns(),
            manifest,
        };
        let found = match found {
            Some(m) if m.hash != store.manifest.hash => {
                if !overwrite {
                    let diff = differences(&m, &store.manifest);
                    return Err(TileError::OtherConfig { dir: shown, diff });
                }
                store.remove_sweep(&m)?;
                None
            }
            other => other,
        };
        match found {
            Some(m) => store.manifest = m,
            None => store.link_manifest()?,
        }
        // After the manifest: a folder with parts/ always has one.
        match Entry::at(&dir.join("parts")) {
            Entry::Missing | Entry::Folder => {}
            other => {
                return Err(TileError::NotAPart {
                    what: format!("{}/parts is {}, not a folder", shown, other.describe()),
                })
            }
        }
        prepare_out_dir(&dir.join("parts"))?;
        Ok(store)
    }

    /// Writes the manifest into the folder, unless another process's
    /// appeared first (shards start together), which must then agree. It
    /// is made beside the folder and linked in, so the folder never holds
    /// a partial one.
    fn link_manifest(&mut self) -> Result<(), TileError> {
        let path = self.dir.join("manifest.json");
        let name = self
            .dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = self
            .dir
            .with_file_name(format!(".{name}.manifest.partial-{}", std::process::id()));
        write_bytes(&tmp, &self.manifest_bytes())?;
        let linked = fs::hard_link(&tmp, &path);
        let _ = fs::remove_file(&tmp);
        match linked {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let written = Manifest::read(&self.dir)?;
                if written.hash != self.manifest.hash {
                    let diff = differences(&written, &self.manifest);
                    let dir = self.dir.display().to_string();
                    return Err(TileError::OtherConfig { dir, diff });
                }
                self.manifest = written;
                Ok(())
            }
            Err(e) => Err(WriteError::at("write", &path)(e).into()),
        }
    }

    /// Removes what the sweep of manifest `m` wrote into the folder: the
    /// files its manifest lists, its parts, its manifest; the user's own
    /// files stay.
    fn remove_sweep(&self, m: &Manifest<C>) -> Result<(), TileError> {
        let parts = self.dir.join("parts");
        let tiling = m.config.tiling();
        let mut doomed: Vec<PathBuf> = (0..tiling.count())
            .map(|t| parts.join(format!("tile-{t:06}.parquet")))
            .collect();
        doomed.extend(
            m.files
                .iter()
                .chain(&["run.json".to_string()])
                .map(|f| self.dir.join(f)),
        );
        doomed.push(self.dir.join("manifest.json"));
        for p in doomed {
            if matches!(Entry::at(&p), Entry::Folder) && m.files.iter().any(|f| p.ends_with(f)) {
                // A table written as a Parquet dataset: its part files.
                crate::io::table::remove_dataset(&p)?;
                continue;
            }
            if !matches!(Entry::at(&p), Entry::File { .. }) {
                continue;
            }
            fs::remove_file(&p).map_err(WriteError::at("remove", &p))?;
        }
        self.clear_partials();
        // Only if nothing else is in it.
        let _ = fs::remove_dir(parts);
        Ok(())
    }

    /// Opens a tiled folder as it is, for merging: its manifest must pass
    /// every check of [`Manifest::read`] ([`TileStore::load`] for the
    /// paper's sweeps).
    pub fn load_as(dir: &Path) -> Result<Self, TileError> {
        let manifest = Manifest::<C>::read(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            tiling: manifest.config.tiling(),
            columns: manifest.config.part_columns(),
            manifest,
        })
    }

    pub fn config(&self) -> &C {
        &self.manifest.config
    }

    pub(crate) fn tiling(&self) -> Tiling {
        self.tiling
    }

    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    /// Where tile `t`'s part is.
    pub(crate) fn part(&self, t: usize) -> PathBuf {
        self.dir.join("parts").join(format!("tile-{t:06}.parquet"))
    }

    /// Whether tile `t` is finished (parts appear only whole); anything
    /// but a regular file or nothing at its place is an error that says
    /// what is there.
    pub(crate) fn is_done(&self, t: usize) -> Result<bool, TileError> {
        let parts = self.dir.join("parts");
        match Entry::at(&parts) {
            Entry::Folder => {}
            Entry::Missing => return Ok(false),
            other => {
                return Err(TileError::NotAPart {
                    what: format!("{} is {}, not a folder", parts.display(), other.describe()),
                })
            }
        }
        match Entry::at(&self.part(t)) {
            Entry::File { .. } => Ok(true),
            Entry::Missing => Ok(false),
            other => Err(TileError::NotAPart {
                what: format!(
                    "tile {t} ({}) is {}: remove it and rerun the shard that owns it",
                    self.part(t).display(),
                    other.describe()
                ),
            }),
        }
    }

    /// Removes the temporary files of parts that dead runs left (for a
    /// process that is the folder's only writer: the locked whole-map run,
    /// or merge once every tile is there); a live process's stay.
    pub(crate) fn clear_partials(&self) {
        let parts = self.dir.join("parts");
        for entry in fs::read_dir(parts).into_iter().flatten().flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let dead = partial_pid(&name).is_some_and(|pid| !crate::io::process::alive(pid));
            if name.starts_with('.')
                && dead
                && matches!(Entry::at(&entry.path()), Entry::File { .. })
            {
                let _ = fs::remove_file(entry.path());
            }
        }
    }

    /// The tiles without a part.
    pub(crate) fn missing(&self) -> Result<Vec<usize>, TileError> {
        let mut missing = Vec::new();
        for t in 0..self.tiling.count() {
            if !self.is_done(t)? {
                missing.push(t);
            }
        }
        Ok(missing)
    }

    /// The metadata every part carries: the hash and the configuration.
    pub(crate) fn metadata(&self) -> Vec<(String, String)> {
        vec![
            (HASH_KEY.into(), self.manifest.hash.clone()),
            (
                CONFIG_KEY.into(),
                serde_json::to_string(self.config()).expect("serialises"),
            ),
        ]
    }

    /// Adds `files` to what the manifest says finishing the map wrote.
    pub(crate) fn note_files(&mut self, files: &[String]) -> Result<(), TileError> {
        let mut all: Vec<String> = self.manifest.files.iter().chain(files).cloned().collect();
        all.sort();
        all.dedup();
        if all != self.manifest.files {
            self.manifest.files = all;
            write_bytes(&self.dir.join("manifest.json"), &self.manifest_bytes())?;
        }
        Ok(())
    }

    /// Writes tile `t`'s part: the row of each of its cells (in
    /// [`Tiling::cells`] order), which `row` gives for the cell's grid
    /// index and its place in the tile.
    pub(crate) fn write_rows<'a>(
        &self,
        t: usize,
        mut row: impl FnMut(usize, usize, &mut Vec<crate::core::observe::Cell<'a>>),
    ) -> Result<(), TileError> {
        let mut meta = self.metadata();
        meta.push((TILE_KEY.into(), t.to_string()));
        let columns = &self.columns;
        let kinds: Vec<(&str, Kind)> = columns.iter().map(|(n, k)| (n.as_str(), *k)).collect();
        let mut table = ParquetTable::create(&self.part(t), &kinds, &meta)?;
        let mut cells = Vec::new();
        for (i, &k) in self.tiling.cells(t).iter().enumerate() {
            cells.clear();
            row(k, i, &mut cells);
            table.row(&cells)?;
        }
        Ok(table.save()?)
    }

    /// The manifest as written.
    fn manifest_bytes(&self) -> Vec<u8> {
        serde_json::to_vec_pretty(&self.manifest).expect("a manifest always serialises")
    }

    /// Reads tile `t`'s part back, trusting nothing in it: a regular file
    /// of a size a part of its cells can have, its hash and tile number,
    /// exactly the columns the writer writes with their types and no
    /// nulls, and its rows, each given to `row` with its cell's grid index
    /// (the rows of `wanted`'s columns, all of them if `None`). `other`
    /// says what a part of another configuration is, from its metadata.
    pub(crate) fn read_rows(
        &self,
        t: usize,
        wanted: Option<&[(&str, Kind)]>,
        other: impl Fn(&std::collections::BTreeMap<String, String>) -> Option<String>,
        mut row: impl FnMut(usize, &[crate::core::observe::Cell]) -> Result<(), String>,
    ) -> Result<(), TileError> {
        let path = self.part(t);
        let part = path.display().to_string();
        let corrupt = |why: String| TileError::Corrupt {
            part: part.clone(),
            why,
        };
        let cells = self.tiling.cells(t);
        let columns = &self.columns;
        let kinds: Vec<(&str, Kind)> = columns.iter().map(|(n, k)| (n.as_str(), *k)).collect();
        // Every value at most 8 bytes, and room for the footer.
        let cap = (cells.len() * columns.len() * 16 + (1 << 20)) as u64;
        let file = crate::io::disk::open_regular(&path, cap).map_err(|e| match e {
            crate::io::disk::DiskError::TooLarge { .. } => corrupt(e.to_string()),
            e => TileError::NotAPart {
                what: format!("tile {t}: {e}: remove it and rerun the shard that owns it"),
            },
        })?;
        let table = dataset::read_file(file).map_err(|e| corrupt(e.0))?;
        let found = table.metadata.get(HASH_KEY).cloned().unwrap_or_default();
        if found != self.manifest.hash {
            if let Some(why) = other(&table.metadata) {
                return Err(TileError::OtherModel { part, why });
            }
            return Err(TileError::OtherHash {
                part,
                found,
                expected: self.manifest.hash.clone(),
            });
        }
        if table.metadata.get(TILE_KEY).map(String::as_str) != Some(t.to_string().as_str()) {
            return Err(corrupt(format!(
                "its metadata names tile {:?}, not {t}",
                table.metadata.get(TILE_KEY)
            )));
        }
        table.exactly(&kinds).map_err(|e| corrupt(e.0))?;
        if table.rows() != cells.len() {
            return Err(corrupt(format!(
                "{} rows, the tile has {} cells",
                table.rows(),
                cells.len()
            )));
        }
        let mut i = 0;
        table
            .for_each_row(wanted.unwrap_or(&kinds), |cells_of_row| {
                let k = cells[i];
                row(k, cells_of_row)
                    .map_err(|why| dataset::ReadError(format!("row {i}: {why}")))?;
                i += 1;
                Ok(())
            })
            .map_err(|e| corrupt(e.0))?;
        Ok(())
    }

    /// The tiles a run of `shard` (all of them without one) owns, and
    /// those of them not done yet.
    pub(crate) fn owned(
        &self,
        shard: Option<Shard>,
    ) -> Result<(Vec<usize>, Vec<usize>), TileError> {
        let owned: Vec<usize> = (0..self.tiling.count())
            .filter(|&t| shard.is_none_or(|s| s.owns(t)))
            .collect();
        let mut todo = Vec::new();
        for &t in &owned {
            if !self.is_done(t)? {
                todo.push(t);
            }
        }
        Ok((owned, todo))
    }

    /// Every cell's value in grid order (row-major, x fastest), one band
    /// of tiles ([`Tiling::bands`]) in memory at a time: `read` gives a
    /// tile's values in [`Tiling::cells`] order, `each` hears every cell's
    /// grid index and value, and `progress` each tile's cells as they are
    /// read. Refuses a folder with a missing tile, naming them all, before
    /// reading any.
    pub(crate) fn in_grid_order<T: Clone, E: From<TileError>>(
        &self,
        blank: T,
        progress: &dyn Progress,
        mut read: impl FnMut(usize) -> Result<Vec<T>, E>,
        mut each: impl FnMut(usize, &T) -> Result<(), E>,
    ) -> Result<(), E> {
        self.all_there()?;
        let nx = self.tiling.nx;
        let mut band = Vec::new();
        for (y, h, tiles) in self.tiling.bands() {
            band.clear();
            band.resize(nx * h, blank.clone());
            let first = y * nx;
            for t in tiles {
                let cells = self.tiling.cells(t);
                let values = read(t)?;
                debug_assert_eq!(values.len(), cells.len());
                progress.advance(cells.len() as u64);
                for (k, v) in cells.into_iter().zip(values) {
                    band[k - first] = v;
                }
            }
            for (i, v) in band.iter().enumerate() {
                each(first + i, v)?;
            }
        }
        Ok(())
    }

    /// Whether finishing the map fits in memory at `bytes` a cell: it
    /// holds one band of tiles ([`TileStore::in_grid_order`]) and the
    /// cells its figures (drawn in `style`) are drawn from
    /// ([`crate::io::plot::picks`]), whatever the whole map's size.
    pub(crate) fn finish_fits(
        &self,
        bytes: usize,
        style: &crate::io::style::FigureStyle,
    ) -> Result<(), crate::core::size::SizeError> {
        let t = self.tiling;
        let drawn = crate::io::plot::Picked::new(t.nx, t.ny, style).len(t.ny);
        let cells = t.nx * t.h + drawn;
        crate::core::size::results_fit(
            "finishing the map (one row of tiles and the cells its figures draw)",
            cells as u64,
            bytes,
        )
    }

    /// Refuses a folder with a missing tile, naming them all.
    pub(crate) fn all_there(&self) -> Result<(), TileError> {
        let missing = self.missing()?;
        if !missing.is_empty() {
            return Err(TileError::Missing {
                dir: self.dir.display().to_string(),
                missing: missing.len(),
                total: self.tiling.count(),
                list: ranges(&missing),
            });
        }
        Ok(())
    }
}

impl TileError {
    /// A tile's write error that says the finished tiles are kept and how
    /// to resume from them.
    pub(crate) fn resumable(self) -> Self {
        match self {
            TileError::Write(w) => TileError::Write(w.kept(
                "the tiles finished before it are kept, and the same command resumes from them once there is room",
            )),
            e => e,
        }
    }
}

impl TileStore<MapConfig> {
    /// Opens a sweep's tiled folder as it is ([`TileStore::load_as`]).
    pub fn load(dir: &Path) -> Result<Self, TileError> {
        Self::load_as(dir)
    }

    /// Writes tile `t`'s observables (in [`Tiling::cells`] order) as its part.
    pub(crate) fn write(&self, t: usize, obs: &[Observables]) -> Result<(), TileError> {
        let config = self.config();
        self.write_rows(t, |k, i, out| {
            let (ix, iy, p) = config.grid.instance(k);
            out.extend(map_cells(
                (ix, iy),
                &p,
                config.grid.x0_of(k, config.x0),
                &obs[i],
                None,
            ));
        })
    }

    /// Reads tile `t`'s part back ([`TileStore::read_rows`]), its cells'
    /// coordinates checked against the grid.
    pub fn read(&self, t: usize) -> Result<Vec<Observables>, TileError> {
        let config = self.config();
        let columns = map_columns(config.lyapunov, false);
        let observed: Vec<_> = Observables::columns(config.lyapunov).collect();
        let mut wanted = columns[..COORDINATES].to_vec();
        wanted.extend(observed.iter().map(|c| (c.name, c.kind())));
        let mut out = Vec::new();
        self.read_rows(
            t,
            Some(&wanted),
            |_| None,
            |k, row| {
                coordinates_agree(&config.grid, k, config.x0, &row[..COORDINATES])?;
                let mut o = Observables::BLANK;
                for (c, &cell) in observed.iter().zip(&row[COORDINATES..]) {
                    (c.set)(&mut o, cell)
                        .ok_or_else(|| format!("column {} holds {cell:?}", c.name))?;
                }
                out.push(o);
                Ok(())
            },
        )?;
        Ok(out)
    }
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
                    .map(|(_, v)| std::ffi::OsString::from(v))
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
    fn job_array_variables_that_contradict_are_refused_by_name() {
        let refused = |vars: &[(&str, &[u8])], needles: &[&str]| {
            let vars: Vec<(String, std::ffi::OsString)> = vars
                .iter()
                .map(|(k, v)| {
                    use std::os::unix::ffi::OsStringExt;
                    (k.to_string(), std::ffi::OsString::from_vec(v.to_vec()))
                })
                .collect();
            let env = |k: &str| vars.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
            let e = Shard::from_env(env, None).expect_err("refused").to_string();
            for n in needles {
                assert!(e.contains(n), "{n:?} not in {e}");
            }
        };
        let id = "SLURM_ARRAY_TASK_ID";
        let (min, max, step, count) = (
            "SLURM_ARRAY_TASK_MIN",
            "SLURM_ARRAY_TASK_MAX",
            "SLURM_ARRAY_TASK_STEP",
            "SLURM_ARRAY_TASK_COUNT",
        );
        refused(
            &[(id, b"2"), (min, b"4"), (max, b"8")],
            &["ID=2 is below", "MIN=4"],
        );
        refused(
            &[(id, b"5"), (min, b"4"), (max, b"8"), (step, b"2")],
            &["ID=5 is not on the grid"],
        );
        refused(
            &[(id, b"4"), (min, b"4"), (max, b"8"), (step, b"0")],
            &["STEP is 0"],
        );
        refused(&[(id, b"4"), (min, b"4"), (max, b"2")], &["MAX=2 is below"]);
        refused(&[(id, b"9"), (min, b"4"), (max, b"8")], &["ID=9 is above"]);
        refused(
            &[(id, b"4"), (min, b"4"), (max, b"8"), (count, b"3")],
            &["COUNT=3", "makes 5"],
        );
        refused(
            &[(id, b"\xff")],
            &["SLURM_ARRAY_TASK_ID is not valid UTF-8"],
        );
        refused(
            &[(id, b"1"), (min, b"\xfe")],
            &["SLURM_ARRAY_TASK_MIN is not valid UTF-8"],
        );
        refused(&[(id, b"1")], &["SLURM_ARRAY_TASK_MIN is not"]);
        refused(
            &[(id, b"1"), (min, b"0")],
            &["SLURM_ARRAY_TASK_COUNT (or SLURM_ARRAY_TASK_MAX) is not"],
        );
        let job = "JOB_COMPLETION_INDEX";
        refused(
            &[(job, b"\xff"), ("SLIDEMAP_SHARDS", b"4")],
            &["JOB_COMPLETION_INDEX is not valid UTF-8"],
        );
        refused(
            &[(job, b"1"), ("SLIDEMAP_SHARDS", b"0")],
            &["SLIDEMAP_SHARDS 0"],
        );
        refused(
            &[(job, b"1"), ("SLIDEMAP_SHARDS", b"x")],
            &["SLIDEMAP_SHARDS is 'x'"],
        );
        refused(&[(job, b"4"), ("SLIDEMAP_SHARDS", b"4")], &["shard 4 of 4"]);
    }

    #[test]
    fn missing_tiles_read_as_ranges() {
        assert_eq!(ranges(&[0, 3, 4, 5, 9]), "0, 3-5, 9");
        assert_eq!(ranges(&[]), "");
    }
}
