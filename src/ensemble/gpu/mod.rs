//! The wgpu backend: one WGSL thread per instance. A [`GpuContext`] owns the
//! adapter, device, queue and the compiled pipelines (one per [`Kernel`]:
//! precision, backlash law, record and spectrum, built once and cached). A run uploads each chunk of
//! instances, encodes many dispatches of `STEPS_PER_DISPATCH` steps each
//! (llvmpipe silently stops a shader's loops after 65,535 iterations, and
//! real GPUs have watchdogs), each after a copy of its first step into the
//! uniform config, submits them in a few batches for progress, and reads
//! the tallies back.

pub mod layout;
pub mod model;

use self::layout::{Config, Instance, Kernel, Lane, Layout, BINDINGS};
use super::record::LaneRecord;
use super::scheme::{initial_sign, PhaseTable};
use super::{Backend, BackendError, Job, Outcome, Precision, Tile};
use crate::core::fields::FieldMajor;
use crate::core::model::{Backlash, BacklashLaw, Cubic, Deadzone};
use crate::core::progress::Progress;
use crate::core::real::Real;
use crate::core::spectrum::Tangent;
use serde::Serialize;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use wgpu::util::DeviceExt;

/// Steps each thread takes per dispatch (well under llvmpipe's loop cap,
/// counting the inner event and strobe loops too).
pub(crate) const STEPS_PER_DISPATCH: u32 = 1024;
const WORKGROUP: u32 = 64;
/// The tile of the grid one workgroup runs: 8 x 8 cells, so each of its two
/// 32-lane warps holds an 8 x 4 half (the shader's workgroup is 64 threads).
pub(crate) const LANE_TILE: Tile = Tile { w: 8, h: 8 };
/// The most dispatches per submission; each submission ends with a
/// progress report and a look at whether to stop.
const DISPATCHES_PER_SUBMIT: u32 = 8;
/// The time a submission is sized to take, where one dispatch is shorter.
const SUBMIT_SECONDS: f64 = 0.25;

/// The adapter and device, with the pipelines compiled so far.
pub struct GpuContext {
    pub info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    limits: wgpu::Limits,
    pub supports_f64: bool,
    /// The device has subgroup operations (and they are enabled).
    pub subgroups: bool,
    pipelines: Mutex<HashMap<Kernel, Arc<wgpu::ComputePipeline>>>,
    /// The kernels of model files, by the model's hash, the precision and
    /// whether the kernel carries tangent bases.
    model_pipelines: Mutex<HashMap<(String, Precision, bool), Arc<wgpu::ComputePipeline>>>,
    /// Total time spent creating pipelines (reported apart from throughput).
    pub pipeline_seconds: Mutex<f64>,
}

/// Which adapter to open (`--adapter`).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub enum AdapterChoice {
    /// The best one (a high-performance adapter first).
    #[default]
    Best,
    /// The one at this index of [`adapters`].
    Index(usize),
    /// The first whose name contains this (case-insensitive).
    Name(String),
    /// The index Slurm gives the task on its node (`SLURM_LOCALID`).
    Local,
}

/// A failure of the GPU at `what`.
fn device_error(what: impl Into<String>, why: impl std::fmt::Display) -> BackendError {
    BackendError::Device {
        what: what.into(),
        why: why.to_string(),
    }
}

/// An adapter choice that names nothing (empty, or only blanks), which
/// would match every adapter's name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "'{0}' names no adapter: give an index or part of a name from `slidemap devices`, or local"
)]
pub struct EmptyAdapterChoice(pub String);

impl std::str::FromStr for AdapterChoice {
    type Err = EmptyAdapterChoice;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let s = text.trim();
        if s.is_empty() {
            return Err(EmptyAdapterChoice(text.to_string()));
        }
        Ok(if s.eq_ignore_ascii_case("local") {
            AdapterChoice::Local
        } else if let Ok(i) = s.parse() {
            AdapterChoice::Index(i)
        } else {
            AdapterChoice::Name(s.to_string())
        })
    }
}

impl AdapterChoice {
    /// The index, among adapters named `names`, that this choice names.
    /// (`Best` is the first, where the caller has not asked wgpu for one.)
    pub(crate) fn pick(&self, names: &[String]) -> Result<usize, BackendError> {
        let index = match self {
            AdapterChoice::Best => Some(0),
            AdapterChoice::Index(i) => Some(*i),
            AdapterChoice::Name(n) => names
                .iter()
                .position(|a| a.to_lowercase().contains(&n.to_lowercase())),
            AdapterChoice::Local => Some(
                std::env::var("SLURM_LOCALID")
                    .ok()
                    .and_then(|v| v.trim().parse().ok())
                    .ok_or(BackendError::NoLocalId)?,
            ),
        };
        index
            .filter(|&i| i < names.len())
            .ok_or_else(|| BackendError::UnknownAdapter {
                asked: match self {
                    AdapterChoice::Name(n) => n.clone(),
                    AdapterChoice::Index(i) => i.to_string(),
                    _ => format!("local ({})", index.unwrap_or(0)),
                },
                available: names
                    .iter()
                    .enumerate()
                    .map(|(i, n)| format!("{i}: {n}"))
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

/// One adapter, as `slidemap devices` lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct AdapterSummary {
    pub index: usize,
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub f64: bool,
    pub driver: String,
}

/// Without XDG_RUNTIME_DIR, Mesa's Vulkan loader prints "error:
/// XDG_RUNTIME_DIR is invalid or not set" on stderr for every instance,
/// behind the caller's back (a notebook's cells included). Before the
/// first instance, a process without one gets the temporary folder.
fn quiet_loaders() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
        }
    });
}

/// The wgpu backends to look on (`WGPU_BACKEND` narrows them).
fn backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all())
}

fn instance() -> wgpu::Instance {
    quiet_loaders();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends();
    wgpu::Instance::new(desc)
}

/// Every adapter this machine has, in the order `--adapter INDEX` counts.
pub fn adapters() -> Vec<AdapterSummary> {
    let all = pollster::block_on(instance().enumerate_adapters(backends()));
    all.iter()
        .enumerate()
        .map(|(index, a)| {
            let info = a.get_info();
            AdapterSummary {
                index,
                name: info.name,
                backend: format!("{:?}", info.backend),
                device_type: format!("{:?}", info.device_type),
                f64: a.features().contains(wgpu::Features::SHADER_F64),
                driver: format!("{} {}", info.driver, info.driver_info)
                    .trim()
                    .to_string(),
            }
        })
        .collect()
}

impl GpuContext {
    /// Opens the best adapter; `Ok(None)` when the machine has none.
    pub fn new() -> Result<Option<Arc<Self>>, BackendError> {
        Self::open(&AdapterChoice::Best)
    }

    /// [`GpuContext::open`], for the front ends.
    pub fn open_choice(choice: &AdapterChoice) -> Result<Option<Arc<Self>>, BackendError> {
        Self::open(choice)
    }

    /// Opens the adapter `choice` names; `Ok(None)` when the machine has
    /// none at all, an error when it has some but not the one named.
    pub(crate) fn open(choice: &AdapterChoice) -> Result<Option<Arc<Self>>, BackendError> {
        let instance = instance();
        let adapter = match choice {
            AdapterChoice::Best => {
                match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::HighPerformance,
                    ..Default::default()
                })) {
                    Ok(a) => a,
                    Err(_) => return Ok(None),
                }
            }
            named => {
                let all = pollster::block_on(instance.enumerate_adapters(backends()));
                if all.is_empty() {
                    return Ok(None);
                }
                let names: Vec<String> = all.iter().map(|a| a.get_info().name).collect();
                let i = named.pick(&names)?;
                all.into_iter().nth(i).expect("picked in range")
            }
        };
        let info = adapter.get_info();
        let supports_f64 = adapter.features().contains(wgpu::Features::SHADER_F64);
        let subgroups = adapter.features().contains(wgpu::Features::SUBGROUP);
        let limits = adapter.limits();
        let features = adapter.features() & (wgpu::Features::SHADER_F64 | wgpu::Features::SUBGROUP);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("slidemap"),
            required_features: features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| device_error(format!("opening a device on adapter {}", info.name), e))?;
        Ok(Some(Arc::new(Self {
            info,
            device,
            queue,
            limits,
            supports_f64,
            subgroups,
            pipelines: Mutex::new(HashMap::new()),
            model_pipelines: Mutex::new(HashMap::new()),
            pipeline_seconds: Mutex::new(0.0),
        })))
    }

    /// "name (backend)", for reports and run.json.
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    /// The compiled pipeline of a kernel (built on first use).
    pub(crate) fn pipeline(
        &self,
        kernel: Kernel,
    ) -> Result<Arc<wgpu::ComputePipeline>, BackendError> {
        if kernel.precision == Precision::F64 && !self.supports_f64 {
            return Err(BackendError::NoF64(self.info.name.clone()));
        }
        let mut cache = self
            .pipelines
            .lock()
            .map_err(|_| device_error("the pipeline cache", "a thread panicked holding it"))?;
        if let Some(p) = cache.get(&kernel) {
            return Ok(p.clone());
        }
        let started = Instant::now();
        let scope = ErrorScopes::push(&self.device);
        let source = layout::shader_source(kernel);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("sweep.wgsl"),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
        let pipeline = Arc::new(self.device.create_compute_pipeline(
            &wgpu::ComputePipelineDescriptor {
                label: Some("sweep"),
                layout: None,
                module: &module,
                entry_point: Some("sweep"),
                compilation_options: Default::default(),
                cache: None,
            },
        ));
        scope.check("compiling the sweep kernel")?;
        *self
            .pipeline_seconds
            .lock()
            .map_err(|_| device_error("the pipeline timer", "a thread panicked holding it"))? +=
            started.elapsed().as_secs_f64();
        cache.insert(kernel, pipeline.clone());
        Ok(pipeline)
    }

    /// The most instances one chunk may hold under the adapter's limits
    /// (the record buffer, when bound, is the widest).
    pub(crate) fn max_chunk(&self, precision: Precision, record: bool) -> usize {
        let word = match precision {
            Precision::F32 => 4,
            Precision::F64 => 8,
        } as u64;
        let binding = self
            .limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size);
        let layout = Layout::new();
        let widest = BINDINGS
            .iter()
            .filter(|(name, _)| record || !name.starts_with("record"))
            .map(|(name, _)| layout.words_per_instance(name))
            .max()
            .unwrap_or(1)
            .max(1);
        let by_state = binding / (widest as u64 * word);
        let by_groups = self.limits.max_compute_workgroups_per_dimension as u64 * WORKGROUP as u64;
        let n = by_state.min(by_groups).min(1 << 20);
        ((n / WORKGROUP as u64) * WORKGROUP as u64).max(WORKGROUP as u64) as usize
    }
}

/// Validation and out-of-memory error scopes, so that a device error
/// becomes an error of ours instead of wgpu's default panic.
struct ErrorScopes {
    out_of_memory: wgpu::ErrorScopeGuard,
    validation: wgpu::ErrorScopeGuard,
}

impl ErrorScopes {
    fn push(device: &wgpu::Device) -> Self {
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let out_of_memory = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        Self {
            out_of_memory,
            validation,
        }
    }

    fn check(self, what: &str) -> Result<(), BackendError> {
        if let Some(e) = pollster::block_on(self.out_of_memory.pop()) {
            return Err(device_error(
                what,
                format!("the GPU ran out of memory ({e})"),
            ));
        }
        if let Some(e) = pollster::block_on(self.validation.pop()) {
            return Err(device_error(what, e));
        }
        Ok(())
    }
}

/// The wgpu backend in one precision.
pub struct GpuBackend {
    pub ctx: Arc<GpuContext>,
    pub precision: Precision,
    /// Largest chunk to use (tests lower it to exercise chunking).
    pub chunk_limit: Option<usize>,
    /// Use subgroup operations where the device has them (tests turn
    /// them off to run the kernel without).
    pub subgroups: bool,
}

impl Backend for GpuBackend {
    fn label(&self) -> String {
        format!("wgpu-{}", self.precision.name())
    }

    fn device(&self) -> String {
        self.ctx.describe()
    }

    fn precision(&self) -> Precision {
        self.precision
    }

    fn run_with(
        &self,
        job: &Job,
        record: bool,
        progress: &dyn Progress,
    ) -> Result<Vec<Outcome>, BackendError> {
        if job.total_steps() > u32::MAX as u64 {
            return Err(device_error(
                "the job",
                format!(
                    "{} steps per instance exceed the GPU kernel's u32 step counter",
                    job.total_steps()
                ),
            ));
        }
        job.in_tiles(LANE_TILE, |job| match (self.precision, job.backlash) {
            (Precision::F32, Backlash::Cubic) => {
                self.run_typed::<f32, Cubic>(job, record, progress)
            }
            (Precision::F32, Backlash::Deadzone) => {
                self.run_typed::<f32, Deadzone>(job, record, progress)
            }
            (Precision::F64, Backlash::Cubic) => {
                self.run_typed::<f64, Cubic>(job, record, progress)
            }
            (Precision::F64, Backlash::Deadzone) => {
                self.run_typed::<f64, Deadzone>(job, record, progress)
            }
        })
    }
}

/// A chunk's instances in the layout's field-major buffers: their
/// parameters, their lanes (state and counters) and their record rings (a
/// placeholder for the unused bindings when nothing is recorded).
struct Packed<R> {
    params: FieldMajor<R>,
    lanes: FieldMajor<R>,
    records: FieldMajor<R>,
}

impl<R: Real> Packed<R> {
    /// Instances `offset..` of `job` (the parameters `part`), at their starts.
    fn new<B: BacklashLaw>(
        job: &Job,
        offset: usize,
        part: &[crate::core::model::Params],
        record: bool,
    ) -> Self {
        let n = part.len();
        let n_steps = job.steps_per_period as usize;
        let layout = Layout::new();
        let words = |name| layout.words_per_instance(name);
        let mut params = FieldMajor::<R>::new(n, (words("params"), 0));
        let mut lanes = FieldMajor::<R>::new(n, (words("state"), words("counters")));
        let mut records = FieldMajor::<R>::new(
            if record { n } else { 1 },
            (words("record").max(1), words("record_counts").max(1)),
        );
        let window_starts = job.horizon.transient_periods == 0;
        for (i, p) in part.iter().enumerate() {
            let mut c = p.coeffs::<R>();
            let x0 = job.x0_of(offset + i).map(R::from_f64);
            let mut inst = Instance {
                h: R::from_f64(p.period() / n_steps as f64),
                x0,
            };
            params.store(i, &mut c, 0, layout.coeffs.start);
            params.store(i, &mut inst, 0, layout.instance.start);
            let s = initial_sign::<R, B>(&c, x0);
            let mut lane = Lane::<R> {
                x: x0,
                s,
                tangent: Tangent::start(s == R::ZERO, window_starts),
                ..Default::default()
            };
            if window_starts {
                // The start is the window's first stroboscopic sample.
                lane.strobe.push(x0);
            }
            lanes.store(i, &mut lane, 0, layout.lane.start);
            if record {
                let mut r = LaneRecord::<R>::new(lane.s == R::ZERO);
                records.store(i, &mut r, 0, layout.record.start);
            }
        }
        Self {
            params,
            lanes,
            records,
        }
    }

    /// The outcomes in the buffers read back after `total` steps; an error
    /// where an instance did not take them all.
    fn outcomes(
        &mut self,
        job: &Job,
        part: &[crate::core::model::Params],
        record: bool,
        total: u32,
    ) -> Result<Vec<Outcome>, BackendError> {
        let layout = Layout::new();
        let mut out = Vec::with_capacity(part.len());
        for (i, p) in part.iter().enumerate() {
            let mut lane = Lane::<R>::default();
            self.lanes.load(i, &mut lane, 0, layout.lane.start);
            if lane.step != total {
                return Err(device_error(
                    format!("instance {i}"),
                    format!(
                        "stopped at step {} of {total}: the device did not run every dispatch",
                        lane.step
                    ),
                ));
            }
            let rec = record.then(|| {
                let mut r = LaneRecord::<R>::new(false);
                self.records.load(i, &mut r, 0, layout.record.start);
                r.finish(lane.strobe.recent(), p.period())
            });
            let period = lane.strobe.period();
            out.push((
                job.observables_with(&lane.tally, 0, period, &lane.tangent, p),
                rec,
            ));
        }
        Ok(out)
    }
}

fn storage(device: &wgpu::Device, label: &str, contents: &[u8], writable: bool) -> wgpu::Buffer {
    let usage = if writable {
        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC
    } else {
        wgpu::BufferUsages::STORAGE
    };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage,
    })
}

impl GpuBackend {
    /// The backend on `ctx` in `precision`, chunked to the adapter's limits.
    pub fn new(ctx: Arc<GpuContext>, precision: Precision) -> Self {
        Self {
            ctx,
            precision,
            chunk_limit: None,
            subgroups: true,
        }
    }

    fn run_typed<R: Real, B: BacklashLaw>(
        &self,
        job: &Job,
        record: bool,
        progress: &dyn Progress,
    ) -> Result<Vec<Outcome>, BackendError> {
        let pipeline = self.ctx.pipeline(Kernel {
            precision: self.precision,
            backlash: B::KIND,
            record,
            lyapunov: job.lyapunov,
            subgroups: self.subgroups && self.ctx.subgroups,
        })?;
        let chunk = self
            .chunk_limit
            .unwrap_or(usize::MAX)
            .min(self.ctx.max_chunk(self.precision, record))
            .max(1);
        let mut out = Vec::with_capacity(job.instances.len());
        for (ci, part) in job.instances.chunks(chunk).enumerate() {
            let start = ci * chunk;
            let outcomes = self
                .run_chunk::<R, B>(job, &pipeline, start, part, record, progress)
                .map_err(|e| match e {
                    BackendError::Device { what, why } => BackendError::Device {
                        what: format!("the chunk at instance {start}: {what}"),
                        why,
                    },
                    e => e,
                })?;
            out.extend(outcomes);
        }
        Ok(out)
    }

    fn run_chunk<R: Real, B: BacklashLaw>(
        &self,
        job: &Job,
        pipeline: &wgpu::ComputePipeline,
        offset: usize,
        part: &[crate::core::model::Params],
        record: bool,
        progress: &dyn Progress,
    ) -> Result<Vec<Outcome>, BackendError> {
        let device = &self.ctx.device;
        let n = part.len();
        let mut packed = Packed::<R>::new::<B>(job, offset, part, record);
        let table = layout::phase_buffer(&PhaseTable::<R>::new(job.steps_per_period));
        let total = job.total_steps() as u32;
        let config = Config {
            n_instances: n as u32,
            steps_per_period: job.steps_per_period,
            total_steps: total,
            transient_steps: job.transient_steps() as u32,
            transient_periods: job.horizon.transient_periods,
            total_periods: job.horizon.total_periods(),
            steps_per_dispatch: STEPS_PER_DISPATCH,
            event_cap: job.event_cap,
            first_step: 0,
        };
        let scope = ErrorScopes::push(device);
        let config_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("config"),
            contents: bytemuck::bytes_of(&config),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let buffers: Vec<wgpu::Buffer> = BINDINGS
            .iter()
            .map(|&(name, space)| {
                let writable = matches!(space, layout::Space::Storage { writable: true, .. });
                let bytes: &[u8] = match name {
                    "cfg" => return config_buf.clone(),
                    "params" => bytemuck::cast_slice(&packed.params.reals),
                    "state" => bytemuck::cast_slice(&packed.lanes.reals),
                    "counters" => bytemuck::cast_slice(&packed.lanes.words),
                    "table" => bytemuck::cast_slice(table.as_flattened()),
                    "record" => bytemuck::cast_slice(&packed.records.reals),
                    "record_counts" => bytemuck::cast_slice(&packed.records.words),
                    other => unreachable!("binding {other} has no buffer"),
                };
                storage(device, name, bytes, writable)
            })
            .collect();
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(k, b)| wgpu::BindGroupEntry {
                binding: k as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("sweep"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let buffer =
            |name: &str| &buffers[BINDINGS.iter().position(|b| b.0 == name).expect("bound")];
        scope.check(&format!("allocating the buffers of {n} instances"))?;

        self.dispatch(pipeline, &bind, &config_buf, n, total, progress)?;
        packed.lanes.reals = self.read_back(buffer("state"))?;
        packed.lanes.words = self.read_back(buffer("counters"))?;
        if record {
            packed.records.reals = self.read_back(buffer("record"))?;
            packed.records.words = self.read_back(buffer("record_counts"))?;
        }
        packed.outcomes(job, part, record, total)
    }

    /// Every dispatch of a chunk of `n` instances, `total` steps in all, up
    /// to [`DISPATCHES_PER_SUBMIT`] to a submission (each with its first
    /// step copied into the config before it), reporting after each
    /// submission.
    fn dispatch(
        &self,
        pipeline: &wgpu::ComputePipeline,
        bind: &wgpu::BindGroup,
        config_buf: &wgpu::Buffer,
        n: usize,
        total: u32,
        progress: &dyn Progress,
    ) -> Result<(), BackendError> {
        let device = &self.ctx.device;
        let dispatches = total.div_ceil(STEPS_PER_DISPATCH);
        let first_steps: Vec<u32> = (0..dispatches).map(|d| d * STEPS_PER_DISPATCH).collect();
        let first_steps_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("first steps"),
            contents: bytemuck::cast_slice(&first_steps),
            usage: wgpu::BufferUsages::COPY_SRC,
        });
        let first_step_at = std::mem::offset_of!(Config, first_step) as u64;
        let groups = (n as u32).div_ceil(WORKGROUP);
        let mut done = 0u32;
        // Start with one dispatch, then size submissions to about
        // SUBMIT_SECONDS each, so that progress moves and a cancellation
        // is heard within about that time even on a slow (software) GPU.
        let mut per_submit = 1u32;
        while done < dispatches {
            let batch = per_submit.min(dispatches - done);
            let started = std::time::Instant::now();
            let mut encoder = device.create_command_encoder(&Default::default());
            for d in done..done + batch {
                encoder.copy_buffer_to_buffer(
                    &first_steps_buf,
                    4 * d as u64,
                    config_buf,
                    first_step_at,
                    4,
                );
                let mut pass = encoder.begin_compute_pass(&Default::default());
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, bind, &[]);
                pass.dispatch_workgroups(groups, 1, 1);
            }
            self.ctx.queue.submit([encoder.finish()]);
            self.wait()?;
            let steps_before = (done * STEPS_PER_DISPATCH).min(total) as u64;
            done += batch;
            let steps_after = (done * STEPS_PER_DISPATCH).min(total) as u64;
            progress.advance((steps_after - steps_before) * n as u64);
            if progress.cancelled() {
                return Err(BackendError::Cancelled);
            }
            let seconds = started.elapsed().as_secs_f64().max(1e-6);
            per_submit =
                ((batch as f64 * SUBMIT_SECONDS / seconds) as u32).clamp(1, DISPATCHES_PER_SUBMIT);
        }
        Ok(())
    }

    fn wait(&self) -> Result<(), BackendError> {
        self.ctx.wait()
    }

    fn read_back<T: bytemuck::Pod>(&self, src: &wgpu::Buffer) -> Result<Vec<T>, BackendError> {
        self.ctx.read_back(src)
    }
}

impl GpuContext {
    /// Waits for every submission.
    pub(crate) fn wait(&self) -> Result<(), BackendError> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: Some(Duration::from_secs(600)),
            })
            .map_err(|e| device_error("waiting for the GPU", e))?;
        Ok(())
    }

    /// A storage buffer's contents, copied back.
    pub(crate) fn read_back<T: bytemuck::Pod>(
        &self,
        src: &wgpu::Buffer,
    ) -> Result<Vec<T>, BackendError> {
        let device = &self.device;
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: src.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(src, 0, &staging, 0, src.size());
        self.queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|_| device_error("the read-back", "the GPU never answered"))?
            .map_err(|e| device_error("mapping the read-back buffer", e))?;
        let data = staging
            .get_mapped_range(..)
            .map_err(|e| device_error("reading the mapped buffer", format!("{e:?}")))?;
        let out = bytemuck::cast_slice(&data).to_vec();
        drop(data);
        staging.unmap();
        Ok(out)
    }
}
