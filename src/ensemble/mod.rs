//! The ensemble engine: one fixed-step switched integration per parameter
//! instance, on the native CPU backend (SIMD lanes + rayon) or on wgpu
//! (one WGSL thread per instance). Both run the algorithm in [`scheme`] and
//! keep the same `Tally`, turned into [`Observables`] by `Job::observables`.
//! A model file's instances run on their own scheme ([`model`] on the CPU,
//! `gpu::model` on wgpu), the same algorithm over the model's tapes.

pub mod cpu;
pub mod gpu;
pub mod model;
pub mod record;
pub mod scheme;
pub mod simt;
pub mod tangent;

use crate::core::model::{Backlash, Params};
use crate::core::observe::{Horizon, Lyapunov, Observables, Tally};
use crate::core::progress::Progress;
use crate::core::real::Real;
use crate::core::spectrum::Tangent;
use record::InstanceRecord;
use serde::Serialize;

/// Default fixed steps per forcing period.
pub const DEFAULT_STEPS_PER_PERIOD: u32 = 64;
/// Default cap on events inside one step.
pub const DEFAULT_EVENT_CAP: u32 = 8;

/// The working precision of an ensemble backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    F32,
    F64,
}

impl Precision {
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

/// A batch of instances to integrate, with the shared settings.
#[derive(Debug, Clone, Serialize)]
pub struct Job {
    /// One parameter set per instance.
    #[serde(skip)]
    pub instances: Vec<Params>,
    /// The initial state of every instance, at t = 0 ...
    pub x0: [f64; 3],
    /// ... unless each instance has its own (one per instance).
    #[serde(skip)]
    pub x0_each: Option<Vec<[f64; 3]>>,
    pub backlash: Backlash,
    pub steps_per_period: u32,
    pub horizon: Horizon,
    pub event_cap: u32,
    /// Where the instances sit in a 2-D grid, if they come from one; the
    /// backends then give their lanes in tiles of it.
    #[serde(skip)]
    pub grid: Option<GridRows>,
    /// Whether to carry the tangent basis and measure the Lyapunov spectrum.
    pub lyapunov: bool,
}

/// Where a job's instances sit in a grid stored row by row (x fastest):
/// instance k is cell `first + k` of a grid `nx` cells wide.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GridRows {
    pub nx: usize,
    pub first: usize,
}

/// A 2-D tile of the grid, `w` cells along x by `h` along y: the lanes of
/// one CPU block or one GPU warp come from one tile, so they have
/// neighbouring parameters and tend to meet their events in the same steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Tile {
    pub w: usize,
    pub h: usize,
}

impl Job {
    pub fn new(
        instances: Vec<Params>,
        backlash: Backlash,
        horizon: Horizon,
        steps_per_period: u32,
    ) -> Result<Self, BackendError> {
        if steps_per_period < 4 {
            return Err(BackendError::TooFewSteps(steps_per_period));
        }
        let periods = horizon.transient_periods as u64 + horizon.window_periods as u64;
        crate::core::size::steps(periods, steps_per_period as u64)?;
        if instances.is_empty() {
            return Err(BackendError::NoInstances);
        }
        Ok(Self {
            instances,
            x0: [0.0; 3],
            x0_each: None,
            backlash,
            steps_per_period,
            horizon,
            event_cap: DEFAULT_EVENT_CAP,
            grid: None,
            lyapunov: false,
        })
    }

    /// The order in which a backend with tiles `tile` gives the instances
    /// to its lanes: tile after tile along x then y, each tile row by row.
    /// Lane j runs instance `order[j]`. Without a grid, the job's order.
    pub(crate) fn lane_order(&self, tile: Tile) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.instances.len()).collect();
        if let Some(g) = self.grid {
            order.sort_by_key(|&k| {
                let (ix, iy) = ((g.first + k) % g.nx, (g.first + k) / g.nx);
                (iy / tile.h, ix / tile.w, iy % tile.h, ix % tile.w)
            });
        }
        order
    }

    /// The job with its instances in `order` (see [`Job::lane_order`]).
    pub(crate) fn reordered(&self, order: &[usize]) -> Job {
        Job {
            instances: order.iter().map(|&k| self.instances[k]).collect(),
            x0: self.x0,
            x0_each: self
                .x0_each
                .as_ref()
                .map(|v| order.iter().map(|&k| v[k]).collect()),
            backlash: self.backlash,
            steps_per_period: self.steps_per_period,
            horizon: self.horizon,
            event_cap: self.event_cap,
            grid: None,
            lyapunov: self.lyapunov,
        }
    }

    /// Runs `run` on the job in tile order and gives its results back in
    /// the job's order.
    pub(crate) fn in_tiles<T>(
        &self,
        tile: Tile,
        run: impl FnOnce(&Job) -> Result<Vec<T>, BackendError>,
    ) -> Result<Vec<T>, BackendError> {
        if self.grid.is_none() {
            return run(self);
        }
        let order = self.lane_order(tile);
        let mut lanes: Vec<(usize, T)> = order
            .iter()
            .copied()
            .zip(run(&self.reordered(&order))?)
            .collect();
        lanes.sort_by_key(|p| p.0);
        Ok(lanes.into_iter().map(|p| p.1).collect())
    }

    /// The initial state of instance `i`.
    pub(crate) fn x0_of(&self, i: usize) -> [f64; 3] {
        self.x0_each.as_ref().map_or(self.x0, |v| v[i])
    }

    pub fn total_steps(&self) -> u64 {
        self.horizon.total_periods() as u64 * self.steps_per_period as u64
    }

    pub(crate) fn transient_steps(&self) -> u64 {
        self.horizon.transient_periods as u64 * self.steps_per_period as u64
    }

    pub(crate) fn window_steps(&self) -> u64 {
        self.horizon.window_periods as u64 * self.steps_per_period as u64
    }

    /// Lane `l`'s observables from its tally and detected period (the
    /// window is measured in steps).
    pub(crate) fn observables<R: Real, const L: usize>(
        &self,
        tally: &Tally<R, L>,
        l: usize,
        period: u32,
    ) -> Observables {
        tally.observables(
            l,
            self.window_steps() as f64,
            self.horizon.window_periods,
            period,
        )
    }

    /// [`Job::observables`] with the Lyapunov spectrum from the instance's
    /// tangent state, where the job measures one (`params` gives its period).
    pub(crate) fn observables_with<R: Real, const L: usize>(
        &self,
        tally: &Tally<R, L>,
        l: usize,
        period: u32,
        tangent: &Tangent<R>,
        params: &Params,
    ) -> Observables {
        let mut o = self.observables(tally, l, period);
        if self.lyapunov {
            let window = self.horizon.window_periods as f64 * params.period();
            let t = tangent;
            o.lyapunov = Some(Lyapunov::new(t.exponents(window), t.collapses, t.grazings));
        }
        o
    }

    /// Instance-steps of the whole job (the unit of throughput).
    pub fn instance_steps(&self) -> u64 {
        self.total_steps() * self.instances.len() as u64
    }
}

/// An ensemble backend.
pub trait Backend {
    /// A short label such as `cpu-f32` or `wgpu-f64`.
    fn label(&self) -> String;
    /// The device or CPU it runs on, for run.json.
    fn device(&self) -> String;
    fn precision(&self) -> Precision;
    /// Integrates every instance of the job, telling `progress` the
    /// instance-steps done and stopping when it asks; with `record`, each
    /// instance also returns its [`InstanceRecord`].
    fn run_with(
        &self,
        job: &Job,
        record: bool,
        progress: &dyn Progress,
    ) -> Result<Vec<Outcome>, BackendError>;

    /// Integrates every instance of the job.
    fn run(&self, job: &Job, progress: &dyn Progress) -> Result<Vec<Observables>, BackendError> {
        Ok(self
            .run_with(job, false, progress)?
            .into_iter()
            .map(|o| o.0)
            .collect())
    }

    /// Integrates every instance and returns its record too.
    fn run_recorded(
        &self,
        job: &Job,
        progress: &dyn Progress,
    ) -> Result<Vec<(Observables, InstanceRecord)>, BackendError> {
        Ok(self
            .run_with(job, true, progress)?
            .into_iter()
            .map(|(o, r)| (o, r.unwrap_or_default()))
            .collect())
    }
}

/// One instance's observables, and its record when one was asked for.
pub type Outcome = (Observables, Option<InstanceRecord>);

/// Which backend the user asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// A hardware GPU if there is one, else the native CPU backend.
    Auto,
    /// wgpu, on whatever adapter exists (software ones included).
    Gpu,
    /// The native CPU backend.
    Cpu,
}

/// Why the backend asked for cannot run, or a run failed. Settings are
/// named in backticks by their name in a study's configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// No wgpu adapter exists on this machine.
    #[error("`backend` gpu: no GPU adapter found (install a Vulkan driver, e.g. mesa-vulkan-drivers, or run on the CPU)")]
    NoAdapter,
    /// The adapter cannot run f64 shaders.
    #[error("`precision` f64: adapter {0} has no SHADER_F64 (run in f32, or on the CPU)")]
    NoF64(String),
    /// The adapter asked for is none of those there are.
    #[error(
        "`adapter` '{asked}': no such adapter here; there are: {available} (see slidemap devices)"
    )]
    UnknownAdapter { asked: String, available: String },
    /// `adapter` local outside a Slurm task.
    #[error(
        "`adapter` local takes the adapter from SLURM_LOCALID, which is not set to a number here"
    )]
    NoLocalId,
    /// An adapter named for the CPU backend, which has none.
    #[error("`adapter` chooses a GPU adapter; it does nothing with `backend` cpu")]
    AdapterWithCpu,
    /// Fewer steps per period than the scheme needs.
    #[error("{0} steps per period are too few (at least 4)")]
    TooFewSteps(u32),
    /// A job without instances.
    #[error("the job has no instances")]
    NoInstances,
    /// A job too large to run.
    #[error(transparent)]
    Size(#[from] crate::core::size::SizeError),
    /// The GPU failed at something.
    #[error("{what}: {why}")]
    Device { what: String, why: String },
    /// The run's watcher asked it to stop.
    #[error("stopped before the end, as asked")]
    Cancelled,
}

/// The wgpu backend on `adapter`.
fn gpu_backend(
    precision: Precision,
    adapter: &gpu::AdapterChoice,
) -> Result<(Box<dyn Backend>, String), BackendError> {
    let ctx = gpu::GpuContext::open(adapter)?.ok_or(BackendError::NoAdapter)?;
    if precision == Precision::F64 && !ctx.supports_f64 {
        return Err(BackendError::NoF64(ctx.describe()));
    }
    let note = format!("wgpu on {}", ctx.describe());
    Ok((Box::new(gpu::GpuBackend::new(ctx, precision)), note))
}

/// Opens the backend the user asked for. `auto` takes a hardware GPU when
/// one exists; a software adapter (llvmpipe) runs our WGSL slower than the
/// native CPU backend, so `auto` prefers the CPU there. The returned note
/// says what was chosen and why.
pub(crate) fn select_backend(
    choice: BackendChoice,
    precision: Precision,
    adapter: &gpu::AdapterChoice,
) -> Result<(Box<dyn Backend>, String), BackendError> {
    let cpu = || -> Box<dyn Backend> { Box::new(cpu::CpuBackend { precision }) };
    let named = *adapter != gpu::AdapterChoice::Best;
    match choice {
        BackendChoice::Cpu if named => Err(BackendError::AdapterWithCpu),
        BackendChoice::Cpu => Ok((cpu(), "native CPU backend (asked for)".into())),
        // A named adapter is used as asked, software or not.
        BackendChoice::Gpu => gpu_backend(precision, adapter),
        BackendChoice::Auto if named => gpu_backend(precision, adapter),
        BackendChoice::Auto => {
            let ctx = gpu::GpuContext::new().ok().flatten();
            match ctx {
                Some(ctx)
                    if ctx.info.device_type != wgpu::DeviceType::Cpu
                        && (precision == Precision::F32 || ctx.supports_f64) =>
                {
                    let note = format!("auto: wgpu on {}", ctx.describe());
                    Ok((Box::new(gpu::GpuBackend::new(ctx, precision)), note))
                }
                Some(ctx) => Ok((
                    cpu(),
                    format!(
                        "auto: only {} found, which is slower than the native CPU backend here; using the native CPU backend",
                        ctx.describe()
                    ),
                )),
                None => Ok((cpu(), "auto: no GPU adapter found; using the native CPU backend".into())),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_job(nx: usize, ny: usize, first: usize) -> Job {
        let mut job = Job::new(
            vec![Params::default(); nx * ny - first],
            Backlash::Cubic,
            Horizon {
                transient_periods: 0,
                window_periods: 1,
            },
            8,
        )
        .unwrap();
        job.grid = Some(GridRows { nx, first });
        job
    }

    #[test]
    fn lane_order_is_a_permutation_in_whole_tiles() {
        // A 10 x 7 grid starting mid-row, in 4 x 4 tiles.
        let job = grid_job(10, 7, 3);
        let tile = Tile { w: 4, h: 4 };
        let order = job.lane_order(tile);
        let mut sorted = order.clone();
        sorted.sort();
        assert_eq!(sorted, (0..job.instances.len()).collect::<Vec<_>>());
        // Cells of one tile are consecutive, and tiles come in row order.
        let tile_of = |k: usize| {
            let g = k + 3;
            ((g / 10) / 4, (g % 10) / 4)
        };
        let tiles: Vec<_> = order.iter().map(|&k| tile_of(k)).collect();
        let mut runs = tiles.clone();
        runs.dedup();
        let mut sorted_runs = runs.clone();
        sorted_runs.sort();
        assert_eq!(runs, sorted_runs, "each tile appears as one run, in order");
        assert_eq!(tiles[0], (0, 0));
    }

    #[test]
    fn in_tiles_gives_results_back_in_the_jobs_order() {
        let mut job = grid_job(9, 5, 0);
        // Each instance carries its index in its start, and each lane
        // reports the start it ran from.
        job.x0_each = Some(
            (0..job.instances.len())
                .map(|k| [k as f64, 0.0, 0.0])
                .collect(),
        );
        let out = job
            .in_tiles(Tile { w: 8, h: 8 }, |tiled| {
                assert_ne!(tiled.x0_of(8)[0], 8.0, "the lanes run in tile order");
                Ok((0..tiled.instances.len())
                    .map(|j| tiled.x0_of(j)[0] as usize)
                    .collect::<Vec<_>>())
            })
            .unwrap();
        assert_eq!(out, (0..job.instances.len()).collect::<Vec<_>>());
    }
}
