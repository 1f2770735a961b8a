//! The sweep study: a 2-D map over any two parameters (or two components
//! of the initial state, a basin map), computed tile by tile into its
//! output folder (resumable, shardable), then finished from its parts as
//! one table, one heatmap per observable and run.json; merge, which
//! finishes a sharded sweep's folder; and for a front end that holds maps
//! in memory, the same sweep with nothing written, and a finished folder
//! opened.

use crate::core::grid::{Axis, Grid};
use crate::core::model::PARAM_NAMES;
use crate::core::observe::{Observables, Regime};
use crate::core::progress::Progress;
use crate::ensemble::BackendChoice;
use crate::error::{Error, Result};
use crate::io::dataset::{self, ReadError};
use crate::io::export::VERSION;
use crate::io::output::{Command, Found, OutDir, RunInfo};
use crate::io::style::FigureStyle;
use crate::io::table::{MapTable, MapTableWriter, TableFormat};
use crate::io::tiles::{
    default_tile, Basin, MapConfig, Shard, TileError, TileStore, CONFIG_KEY, MAX_ATTRACTORS,
};
use crate::study::map::{attractor_labels, draw_maps, subtitle, Attractor, Drawn, Labeller};
use crate::study::setup::{self, Device, Ensemble, Model, Scheme, Setup, Times};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a sweep is asked to do. [`SweepConfig::default`] is the paper's
/// map into `out/sweep`.
#[derive(Debug, Clone, Serialize)]
pub struct SweepConfig {
    pub x: Axis,
    pub y: Axis,
    #[serde(flatten)]
    pub ensemble: Ensemble,
    #[serde(flatten)]
    pub device: Device,
    /// Tile width and height (default: about 2^30 instance-steps a tile).
    pub tile: Option<[usize; 2]>,
    /// Run only this shard's tiles (the map is then made by [`merge`]).
    pub shard: Option<Shard>,
    /// Basin maps: two instances land on the same attractor when their
    /// periods agree and their extrema agree to this relative tolerance.
    pub attractor_tol: Option<f64>,
    /// Basin maps: the most attractors labelled; later ones are `other`.
    pub attractors: Option<usize>,
    pub format: TableFormat,
    /// The figures' format and width.
    pub figures: FigureStyle,
    /// Replace a sweep of another configuration in `out`.
    pub overwrite: bool,
    pub out: PathBuf,
}

impl Default for SweepConfig {
    fn default() -> Self {
        let (x, y) = Axis::paper_plane(256);
        Self {
            x,
            y,
            ensemble: Ensemble::default(),
            device: Device::default(),
            tile: None,
            shard: None,
            attractor_tol: None,
            attractors: None,
            format: TableFormat::Parquet,
            figures: FigureStyle::default(),
            overwrite: false,
            out: PathBuf::from("out/sweep"),
        }
    }
}

/// What a sweep did: the map (a whole-map run), and how this run went.
#[derive(Debug, Serialize)]
pub struct SweepReport {
    /// What the run does, in one line (its first note).
    pub plan: String,
    #[serde(flatten)]
    pub map: Option<MapSummary>,
    pub backend: String,
    pub device: String,
    pub hash: String,
    pub tile: [usize; 2],
    /// The tiles this run computed, and those it found done.
    pub computed: usize,
    pub skipped: usize,
    /// The map's tiles, all shards together.
    pub tiles: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    pub seconds: f64,
    pub instance_steps_per_second: f64,
    pub out: String,
}

impl SweepConfig {
    /// The sweep that computes map `map` again over `x` by `y` (a zoom):
    /// the same model, horizon, scheme, backend kind and precision, into
    /// the default folder with the default tiles.
    pub fn of_map(map: &MapConfig, x: Axis, y: Axis) -> Self {
        let base = &map.grid.base;
        let swept = [x.name.as_str(), y.name.as_str()];
        Self {
            ensemble: Ensemble {
                model: Model::of_params(base, &swept, map.backlash),
                times: Times::of_horizon(map.horizon, base),
                scheme: Scheme {
                    steps_per_period: map.steps_per_period,
                    event_cap: map.event_cap,
                    x0: map.x0,
                    lyapunov: map.lyapunov,
                },
            },
            device: Device {
                backend: match map.backend.as_str() {
                    "cpu" => BackendChoice::Cpu,
                    _ => BackendChoice::Gpu,
                },
                precision: map.precision,
                ..Device::default()
            },
            attractor_tol: map.basin.map(|b| b.tol),
            attractors: map.basin.map(|b| b.max),
            x,
            y,
            ..Self::default()
        }
    }

    /// The command line of this sweep's numbers (`slidemap sweep --x … --y
    /// …`): every setting that changes a value, the defaults left out, and
    /// the backend and precision always.
    pub fn command(&self) -> String {
        let axis = |a: &Axis| format!("{}={}:{}:{}", a.name, a.start, a.end, a.count);
        let mut w: Vec<String> = vec![
            "slidemap".into(),
            "sweep".into(),
            "--x".into(),
            axis(&self.x),
            "--y".into(),
            axis(&self.y),
        ];
        w.extend(self.ensemble.model.words());
        w.extend(self.ensemble.times.words());
        w.extend(self.ensemble.scheme.words());
        if let Some(tol) = self.attractor_tol {
            w.extend(["--attractor-tol".into(), tol.to_string()]);
        }
        if let Some(max) = self.attractors {
            w.extend(["--attractors".into(), max.to_string()]);
        }
        let backend = match self.device.backend {
            BackendChoice::Auto => "auto",
            BackendChoice::Gpu => "gpu",
            BackendChoice::Cpu => "cpu",
        };
        w.extend(["--backend".into(), backend.into()]);
        w.extend(["--precision".into(), self.device.precision.name().into()]);
        w.join(" ")
    }

    /// Checks every setting, as [`run`] and [`compute`] do before they open
    /// the backend.
    pub fn check(&self) -> Result<()> {
        let setup = self.ensemble.setup()?;
        self.checked(&setup).map(|_| ())
    }

    /// The settings at their defaults, by name (`x`, `tile`, `set fs`):
    /// the error that compares a folder's map with this one says which
    /// values came from a default.
    pub fn defaulted(&self) -> Vec<String> {
        let d = Self::default();
        let (e, de) = (&self.ensemble, &d.ensemble);
        let same = [
            ("x", self.x == d.x),
            ("y", self.y == d.y),
            ("tile", self.tile.is_none()),
            ("transient", e.times.transient == de.times.transient),
            ("window", e.times.window == de.times.window),
            (
                "steps_per_period",
                e.scheme.steps_per_period == de.scheme.steps_per_period,
            ),
            ("event_cap", e.scheme.event_cap == de.scheme.event_cap),
            ("x0", e.scheme.x0 == de.scheme.x0),
            ("lyapunov", e.scheme.lyapunov == de.scheme.lyapunov),
            ("backlash", e.model.backlash == de.model.backlash),
            ("precision", self.device.precision == d.device.precision),
            ("backend", self.device.backend == d.device.backend),
            ("attractor_tol", self.attractor_tol.is_none()),
            ("attractors", self.attractors.is_none()),
        ];
        let mut out: Vec<String> = same.iter().filter(|s| s.1).map(|s| s.0.into()).collect();
        let set = |n: &str| e.model.set.iter().any(|s| s.0 == n);
        out.extend(
            PARAM_NAMES
                .iter()
                .filter(|n| !set(n))
                .map(|n| format!("set {n}")),
        );
        out
    }

    /// The attractor labelling of a basin map, checked.
    fn basin(&self, basin_map: bool) -> Result<Option<Basin>> {
        if !basin_map {
            if self.attractor_tol.is_some() || self.attractors.is_some() {
                return Err(Error::Conflict(
                    "`attractor_tol` and `attractors` label a basin map: sweep x1_0, x2_0 or x3_0 on an axis".into(),
                ));
            }
            return Ok(None);
        }
        let tol = self
            .attractor_tol
            .unwrap_or(crate::study::map::ATTRACTOR_TOL);
        if !(tol.is_finite() && tol > 0.0) {
            return Err(Error::setting(
                "attractor_tol",
                tol,
                "must be a finite number > 0",
            ));
        }
        let max = self.attractors.unwrap_or(MAX_ATTRACTORS);
        if !(1..=MAX_ATTRACTORS).contains(&max) {
            return Err(Error::setting(
                "attractors",
                max,
                format!("must be 1 to {MAX_ATTRACTORS}"),
            ));
        }
        Ok(Some(Basin { tol, max }))
    }

    /// The grid and the basin labelling, once every setting they depend
    /// on is checked.
    fn checked(&self, setup: &Setup) -> Result<(Grid, Option<Basin>)> {
        let grid = match self.shard.filter(|s| s.count > 1) {
            Some(_) => setup::grid_of_shards(&self.x, &self.y, setup.base)?,
            None => setup::grid(&self.x, &self.y, setup.base)?,
        };
        self.ensemble
            .model
            .not_swept(&[&grid.x.name, &grid.y.name])?;
        let basin = self.basin(grid.has_state_axis())?;
        if self.tile.is_some_and(|t| t.contains(&0)) {
            return Err(Error::setting(
                "tile",
                "0",
                "must have sides of at least 1 cell",
            ));
        }
        Ok((grid, basin))
    }

    /// What the map is, on a backend of `kind` (its tiles are larger on a
    /// GPU) taking `steps` steps per instance.
    fn map(
        &self,
        grid: Grid,
        basin: Option<Basin>,
        setup: &Setup,
        kind: String,
        steps: u64,
    ) -> MapConfig {
        let scheme = &self.ensemble.scheme;
        let gpu = kind != "cpu";
        let tile = self
            .tile
            .unwrap_or(default_tile(grid.x.count, grid.y.count, steps, gpu));
        MapConfig {
            tile,
            grid,
            backlash: self.ensemble.model.backlash,
            horizon: setup.horizon,
            steps_per_period: scheme.steps_per_period,
            event_cap: scheme.event_cap,
            lyapunov: scheme.lyapunov,
            x0: scheme.x0,
            precision: self.device.precision,
            backend: kind,
            version: VERSION.into(),
            basin,
        }
    }
}

/// A sweep ready to compute: its checked settings, its map and its backend.
struct Opened {
    setup: Setup,
    map: MapConfig,
    backend: Box<dyn crate::ensemble::Backend>,
    /// The line that says which backend it is.
    backend_note: String,
    /// Instance-steps of one instance.
    steps: u64,
}

impl SweepConfig {
    /// Checks every setting, runs `before_backend` (the output folder's
    /// check: the backend takes seconds to open on a software GPU), then
    /// opens the backend and makes the map's configuration for it.
    fn open(&self, before_backend: impl FnOnce() -> Result<()>) -> Result<Opened> {
        let setup = self.ensemble.setup()?;
        let (grid, basin) = self.checked(&setup)?;
        before_backend()?;
        let (backend, backend_note) = self.device.open_quiet()?;
        let steps = self.ensemble.steps(&setup);
        let map = self.map(grid, basin, &setup, Device::kind(backend.as_ref()), steps);
        Ok(Opened {
            setup,
            map,
            backend,
            backend_note,
            steps,
        })
    }
}

/// Runs a sweep: checks every setting and the output folder before the
/// backend opens, computes the tiles this run owns that are not done yet,
/// and (a whole-map run) finishes the map. `progress` hears the plan, the
/// backend, the instance-steps and the reading of the parts.
pub fn run(config: &SweepConfig, progress: &dyn Progress) -> Result<SweepReport> {
    let shard = config.shard.filter(|s| s.count > 1);
    let Opened {
        setup,
        map,
        backend,
        backend_note,
        steps,
    } = config.open(|| {
        OutDir::check(&config.out, Command::Sweep)
            .map(drop)
            .map_err(Into::into)
    })?;
    let tile = map.tile;
    let tiling = map.tiling();
    let mut plan = map.plan(&backend.label());
    if let Some(s) = shard {
        let owned = s.fits(&tiling, std::mem::size_of::<Observables>())?;
        plan += &format!("; shard {}/{} owns {owned} of the tiles", s.index, s.count);
    }
    progress.note(&plan);
    progress.note(&backend_note);
    let report = |computed, skipped, seconds: f64, cells: usize, map_summary, hash| SweepReport {
        plan: plan.clone(),
        map: map_summary,
        backend: backend.label(),
        device: backend.device(),
        hash,
        tile,
        computed,
        skipped,
        tiles: tiling.count(),
        shard,
        seconds,
        instance_steps_per_second: (steps * cells as u64) as f64 / seconds.max(1e-9),
        out: config.out.display().to_string(),
    };
    if let Some(s) = shard.filter(|s| s.index >= tiling.count()) {
        progress.note(&format!(
            "shard {}/{} owns no tile of this map's {} (tile t belongs to shard t mod {}); nothing to do",
            s.index,
            s.count,
            tiling.count(),
            s.count
        ));
        return Ok(report(0, 0, 0.0, 0, None, map.hash()));
    }
    // Shards write one folder together: their tiles are disjoint and
    // every file appears atomically, so only a whole-map run takes the lock.
    let (mut out, found) = OutDir::in_place(&config.out, Command::Sweep, shard.is_none())?;
    let manifest = match found {
        // `check` found a sweep's manifest, if any.
        Found::Own { manifest, .. } => manifest.and_then(|m| match *m {
            crate::io::tiles::AnyManifest::Paper(m) => Some(*m),
            crate::io::tiles::AnyManifest::Model(_) => None,
        }),
        Found::Free => None,
    };
    let mut store = TileStore::open(
        out.path(),
        &map,
        config.defaulted(),
        manifest,
        config.overwrite,
    )?;
    if shard.is_none() {
        store.clear_partials();
    }
    let (owned, todo) = store.owned(shard)?;
    let cells: usize = todo.iter().map(|&t| tiling.cells(t).len()).sum();
    let template = config.ensemble.job(&setup, vec![setup.base])?;
    let started = Instant::now();
    progress.begin("sweep", steps * cells as u64);
    let computed = compute_tiles(
        &map,
        &todo,
        backend.as_ref(),
        &template,
        progress,
        |t, obs| {
            store.write(t, &obs).map_err(TileError::resumable)?;
            Ok(())
        },
    );
    progress.end();
    computed?;
    let seconds = started.elapsed().as_secs_f64();
    let summary = match shard {
        None => Some(finish_map(
            &mut store,
            (config.format, crate::io::table::FILE_ROWS),
            &config.figures,
            progress,
        )?),
        Some(_) => None,
    };
    let hash = store.manifest.hash.clone();
    let report = report(
        todo.len(),
        owned.len() - todo.len(),
        seconds,
        cells,
        summary,
        hash,
    );
    if shard.is_none() {
        // A shard's part of the map is its tiles; merge writes the rest.
        if let Some(m) = &report.map {
            out.wrote(m.files.iter().cloned());
        }
        RunInfo::on_backend(&map, backend.as_ref(), seconds).save(out, &report)?;
    }
    Ok(report)
}

/// Computes tiles `todo` of `config`'s map and gives each (its
/// observables in [`crate::io::tiles::Tiling::cells`] order) to `done`.
fn compute_tiles(
    config: &MapConfig,
    todo: &[usize],
    backend: &dyn crate::ensemble::Backend,
    template: &crate::ensemble::Job,
    progress: &dyn Progress,
    mut done: impl FnMut(usize, Vec<Observables>) -> Result<()>,
) -> Result<()> {
    let (grid, tiling) = (&config.grid, config.tiling());
    for &t in todo {
        let (_, _, w, _) = tiling.rect(t);
        let cells = tiling.cells(t);
        let obs = setup::run_instances(
            backend,
            template,
            cells.len(),
            |i| grid.instance(cells[i]).2,
            &|i| grid.x0_of(cells[i], config.x0),
            Some(w),
            progress,
        )?;
        done(t, obs)?;
    }
    Ok(())
}

/// A map computed in memory, for a front end that holds it (the Python
/// package): its configuration, its table and how the run went.
#[derive(Debug)]
pub struct ComputedMap {
    pub config: MapConfig,
    pub table: MapTable,
    pub backend: String,
    pub device: String,
    pub seconds: f64,
}

/// Runs a sweep in memory: the settings, checks, tiles and numbers of
/// [`run`], with nothing written (`out`, `shard`, `format` and
/// `overwrite` are not used). The table equals the one [`run`] writes.
pub fn compute(config: &SweepConfig, progress: &dyn Progress) -> Result<ComputedMap> {
    let Opened {
        setup,
        map,
        backend,
        backend_note,
        steps,
    } = config.open(|| Ok(()))?;
    progress.note(&map.plan(&backend.label()));
    progress.note(&backend_note);
    let template = config.ensemble.job(&setup, vec![setup.base])?;
    let tiling = map.tiling();
    let all: Vec<usize> = (0..tiling.count()).collect();
    let mut obs = vec![Observables::BLANK; tiling.nx * tiling.ny];
    let started = Instant::now();
    progress.begin("sweep", steps * obs.len() as u64);
    let computed = compute_tiles(
        &map,
        &all,
        backend.as_ref(),
        &template,
        progress,
        |t, part| {
            for (k, o) in tiling.cells(t).into_iter().zip(part) {
                obs[k] = o;
            }
            Ok(())
        },
    );
    progress.end();
    computed?;
    let seconds = started.elapsed().as_secs_f64();
    let names = attractor_names(&map, &obs);
    let mut table = MapTable::of_map(
        &map.grid,
        map.x0,
        &obs,
        names.as_deref(),
        map.basin.map(|b| b.max),
    );
    table.metadata = map.table_metadata();
    Ok(ComputedMap {
        config: map,
        table,
        backend: backend.label(),
        device: backend.device(),
        seconds,
    })
}

/// The finished map of folder `dir` (`map.parquet`, written by [`run`] or
/// [`merge`]) with its configuration, trusting nothing it reads.
pub fn open(dir: &Path) -> Result<(MapConfig, MapTable)> {
    let path = table_path(dir)?;
    let read = |why: ReadError| Error::Read {
        path: path.display().to_string(),
        why,
    };
    if let Some(why) = crate::io::table::dataset_refusal(&path) {
        return Err(read(ReadError(why)));
    }
    let file = dataset::read(&path).map_err(read)?;
    let config = config_of(&file.metadata).map_err(read)?;
    config
        .fits_whole()
        .map_err(|e| read(ReadError(e.to_string())))?;
    let table = MapTable::of_file(file, config.basin.map(|b| b.max))
        .and_then(|t| t.placed(&config.grid, config.x0))
        .map_err(read)?;
    Ok((config, table))
}

/// The configuration of folder `dir`'s finished map and its table's
/// metadata, from the table's footer alone (its rows unread), checked as
/// [`open`] checks them, with as many rows as the grid has cells: for a
/// reader that reads the rows itself, a part at a time, and checks that
/// each is of its cell (Python's `open_map(path, chunks=...)`).
pub fn open_layout(dir: &Path) -> Result<(MapConfig, Vec<(String, String)>)> {
    let path = table_path(dir)?;
    let read = |why: ReadError| Error::Read {
        path: path.display().to_string(),
        why,
    };
    let (metadata, rows) = dataset::footer(&path).map_err(read)?;
    let config = config_of(&metadata).map_err(read)?;
    if rows != config.grid.len() as u64 {
        return Err(read(ReadError(format!(
            "{rows} rows, where its {} by {} grid has {} cells",
            config.grid.x.count,
            config.grid.y.count,
            config.grid.len()
        ))));
    }
    Ok((config, metadata.into_iter().collect()))
}

/// Folder `dir`'s map.parquet (a file, or a Parquet dataset's folder),
/// where there is one.
fn table_path(dir: &Path) -> Result<PathBuf> {
    let path = dir.join(TableFormat::Parquet.file_name());
    if path.exists() {
        return Ok(path);
    }
    let model = crate::io::output::RunRecord::read(dir)
        .ok()
        .flatten()
        .is_some_and(|r| r.command == Command::ModelSweep);
    let why = if model {
        "no such file: this folder holds a model file's map (`sweep --model`), which study::model_map::open reads (`slidemap explore` and Python's slidemap.open_map do)"
    } else {
        "no such file (a map folder of `sweep` or `merge`, its table written as Parquet)"
    };
    Err(Error::Read {
        path: path.display().to_string(),
        why: ReadError(why.into()),
    })
}

/// A map's configuration from its table's metadata, checked as a command
/// line's is.
fn config_of(
    metadata: &std::collections::BTreeMap<String, String>,
) -> Result<MapConfig, ReadError> {
    let config: MapConfig = metadata
        .get(CONFIG_KEY)
        .and_then(|c| serde_json::from_str(c).ok())
        .ok_or_else(|| ReadError("its metadata holds no slidemap configuration".into()))?;
    config.check().map_err(ReadError)?;
    Ok(config)
}

/// A basin map's attractor names as the table holds them.
fn attractor_names(config: &MapConfig, obs: &[Observables]) -> Option<Vec<String>> {
    let labels = config.basin.map(|b| attractor_labels(obs, b.tol, b.max))?;
    Some(labels.iter().map(Attractor::name).collect())
}

/// What a merge did.
#[derive(Debug, Serialize)]
pub struct MergeReport {
    #[serde(flatten)]
    pub map: MapSummary,
    pub hash: String,
    pub seconds: f64,
    pub out: String,
}

/// Finishes a sharded sweep's folder `dir`: checks that every tile is
/// there under one configuration (trusting nothing it reads), then writes
/// the table, the figures and run.json; nothing is written before every
/// check has passed.
pub fn merge(
    dir: &Path,
    (format, file_rows): (TableFormat, u64),
    figures: &FigureStyle,
    progress: &dyn Progress,
) -> Result<MergeReport> {
    let started = Instant::now();
    let mut store = match TileStore::load(dir) {
        Ok(store) => store,
        // Not a folder, or another command's: said as such.
        Err(e @ TileError::NoManifest { .. }) => {
            use crate::io::output::{survey, OutputError};
            return Err(match survey(dir, Command::Merge) {
                Err(o @ (OutputError::NotAFolder { .. } | OutputError::OtherCommand { .. })) => {
                    o.into()
                }
                _ => e.into(),
            });
        }
        Err(e) => return Err(e.into()),
    };
    store.finish_fits(std::mem::size_of::<Observables>(), figures)?;
    let (mut out, _) = OutDir::in_place(dir, Command::Merge, true)?;
    let map = finish_map(&mut store, (format, file_rows), figures, progress)?;
    out.wrote(map.files.iter().cloned());
    let seconds = started.elapsed().as_secs_f64();
    let report = MergeReport {
        map,
        hash: store.manifest.hash.clone(),
        seconds,
        out: dir.display().to_string(),
    };
    let info = RunInfo {
        version: VERSION,
        config: store.config(),
        backend: store.config().backend.clone(),
        adapter: None,
        seconds,
    };
    info.save(out, &report)?;
    Ok(report)
}

/// What a finished map holds, for run.json and the reports.
#[derive(Debug, Serialize)]
pub struct MapSummary {
    pub instances: usize,
    pub tiles: usize,
    pub regimes: std::collections::BTreeMap<&'static str, usize>,
    pub flagged: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lyapunov: Option<crate::study::summary::SpectrumSummary>,
    /// A basin map's distinct attractors (labelled ones; "other" not counted).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attractors: Option<usize>,
    /// What each of a basin map's attractors is, as its legend says it
    /// ("0: permanent stick, period 1 (15 %)").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attractor_names: Option<Vec<String>>,
    /// The table's file and the figures, in the folder.
    pub files: Vec<String>,
    /// How many files the table is: more than one where it is a Parquet
    /// dataset's part files (a map of more rows than a file holds);
    /// unsaid where it is one.
    #[serde(skip_serializing_if = "is_one")]
    pub table_files: usize,
}

/// Whether `n` is 1 (a table in one file, which the reports leave unsaid).
pub(crate) fn is_one(n: &usize) -> bool {
    *n == 1
}

/// Writes the finished map into the store's folder from its parts, one
/// band of tiles in memory at a time: the table (with the configuration
/// in a Parquet table's metadata), the heatmaps (from at most as many
/// cells as they have pixels, [`Drawn`]), and for a basin map the
/// attractor labels. Refuses a folder whose tiles are not all there
/// before reading any, and leaves the folder as it was where a part turns
/// out corrupt: the table is renamed into place (and the manifest lists
/// it) only once every part has been read, and the figures come after. `progress` follows the
/// reading of the parts.
pub(crate) fn finish_map(
    store: &mut TileStore,
    (format, file_rows): (TableFormat, u64),
    figures: &FigureStyle,
    progress: &dyn Progress,
) -> Result<MapSummary> {
    store.all_there()?;
    let config = store.config().clone();
    let dir = store.dir().to_path_buf();
    let mut table = MapTableWriter::create(
        &dir,
        (format, file_rows),
        (&config.grid, config.x0),
        (config.lyapunov, config.basin.is_some()),
        &config.table_metadata(),
    )?;
    let mut labeller = config.basin.map(|b| Labeller::new(b.tol, b.max));
    let mut drawn = Drawn::new(&config.grid, figures, config.basin.is_some());
    let mut tally = Tally::default();
    let tiling = store.tiling();
    progress.begin("reading tiles", (tiling.nx * tiling.ny) as u64);
    let read = store.in_grid_order(
        Observables::BLANK,
        progress,
        |t| store.read(t).map_err(Error::from),
        |k, o| {
            let label = labeller.as_mut().map(|l| l.label(o));
            table.push(k, o, label.map(|a| a.name()).as_deref())?;
            drawn.add(k, o, label);
            tally.add(o);
            Ok(())
        },
    );
    progress.end();
    read?;
    // Every part was read: the folder is changed only now. The files are
    // listed before they are written, so that --overwrite finds them
    // whenever they exist.
    store.clear_partials();
    store.note_files(&[format.file_name().into(), "run.json".into()])?;
    let table_files = table.save()?;
    let mut files = vec![format.file_name().to_string()];
    let subtitle = subtitle(&config.grid, config.backlash);
    files.extend(draw_maps(&dir, &config.grid, &drawn, &subtitle, figures)?);
    let attractors = labeller.as_ref().map(|_| {
        drawn
            .tally
            .named()
            .iter()
            .filter(|(code, _)| *code < crate::io::tiles::MAX_ATTRACTORS)
            .count()
    });
    store.note_files(&files)?;
    Ok(MapSummary {
        instances: tally.instances,
        tiles: tiling.count(),
        regimes: tally.regimes,
        flagged: tally.flagged,
        lyapunov: tally.spectrum,
        attractors,
        attractor_names: labeller.map(|_| drawn.tally.names()),
        files,
        table_files,
    })
}

/// What a map's summary counts, one instance at a time.
#[derive(Default)]
struct Tally {
    instances: usize,
    regimes: std::collections::BTreeMap<&'static str, usize>,
    flagged: usize,
    spectrum: Option<crate::study::summary::SpectrumSummary>,
}

impl Tally {
    fn add(&mut self, o: &Observables) {
        if self.instances == 0 {
            for r in Regime::ALL {
                self.regimes.insert(r.name(), 0);
            }
        }
        if self.instances == 0 && o.lyapunov.is_some() {
            self.spectrum = Some(crate::study::summary::SpectrumSummary::empty());
        }
        self.instances += 1;
        *self.regimes.entry(o.regime.name()).or_default() += 1;
        self.flagged += usize::from(o.flags.any());
        if let Some(s) = &mut self.spectrum {
            s.add(o);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the default λ₁ map (its plane, at 64 × 64), every chaotic cell's
    /// colour is far from every periodic cell's: the sign of λ₁ shows at
    /// any magnitude, though the negative side reaches to −2 and beyond.
    #[test]
    fn chaotic_cells_stand_out_on_the_lyapunov_map() {
        let (x, y) = crate::core::grid::Axis::paper_plane(64);
        let mut config = SweepConfig {
            x,
            y,
            ..Default::default()
        };
        config.ensemble.scheme.lyapunov = true;
        config.device.backend = crate::ensemble::BackendChoice::Cpu;
        config.device.precision = crate::ensemble::Precision::F64;
        let map = compute(&config, &crate::core::progress::Silent).unwrap();
        let obs = map.table.observables();
        let [view, _] = crate::study::map::lyapunov_views(&obs);
        let colour = |v: f64| {
            let c = view.scale.colour(v);
            [c.0, c.1, c.2].map(f64::from)
        };
        let (mut chaotic, mut periodic) = (Vec::new(), Vec::new());
        for (o, &l) in obs.iter().zip(&view.values) {
            match o.dynamics() {
                Some(crate::core::observe::Dynamics::Chaotic) => chaotic.push(l),
                Some(crate::core::observe::Dynamics::Periodic(_)) => periodic.push(l),
                _ => {}
            }
        }
        assert!(!chaotic.is_empty() && !periodic.is_empty());
        let lowest = view.values.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(lowest < -2.0, "the negative tail reaches {lowest}");
        let mut nearest = f64::INFINITY;
        for &c in &chaotic {
            for &p in &periodic {
                let (a, b) = (colour(c), colour(p));
                let d = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
                nearest = nearest.min(d);
            }
        }
        // Moreland's light grey at zero and red at 1 are 190 apart in RGB;
        // a sixth of that is told apart at a glance.
        assert!(
            nearest > 32.0,
            "a chaotic and a periodic cell {nearest:.1} apart in RGB"
        );
    }
}
