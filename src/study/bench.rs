//! The bench study: instance-steps per second of every available backend
//! and precision on one workload (the default map unless told otherwise),
//! upload and read-back included, with pipeline creation timed apart, and
//! the SIMT cost model of the workload.

use crate::core::grid::Axis;
use crate::core::observe::Horizon;
use crate::core::progress::Progress;
use crate::core::system::System;
use crate::ensemble::cpu::FmaPeak;
use crate::ensemble::gpu::{AdapterChoice, GpuContext};
use crate::ensemble::scheme::rk4_flops;
use crate::ensemble::simt::{self, SimtReport, DEFAULT_WARP};
use crate::ensemble::{GridRows, Job, Precision};
use crate::error::{Error, Result};
use crate::io::export::VERSION;
use crate::io::output::{Command, OutDir, RunInfo};
use crate::io::process::Stopwatch;
use crate::study::setup::{self, Ensemble};
use crate::study::validate::available_backends;
use serde::Serialize;
use std::path::PathBuf;

/// The widest warp the SIMT model takes (GPUs have 32 or 64 lanes).
pub(crate) const MAX_WARP: usize = 1024;

/// What a bench is asked to do. [`BenchConfig::default`] times the paper's
/// map on every backend there is.
#[derive(Debug, Clone, Serialize)]
pub struct BenchConfig {
    /// The workload's axes.
    pub x: Axis,
    pub y: Axis,
    /// Skip the wgpu backends, or the native one.
    pub cpu_only: bool,
    pub gpu_only: bool,
    pub adapter: AdapterChoice,
    /// Lanes per warp in the SIMT cost model, or no model at all.
    pub warp: usize,
    pub simt: bool,
    /// With `ensemble.scheme.lyapunov`, every backend runs the workload
    /// twice, without and with the spectrum, so that its cost is measured.
    #[serde(flatten)]
    pub ensemble: Ensemble,
    pub out: PathBuf,
}

impl Default for BenchConfig {
    fn default() -> Self {
        let (x, y) = Axis::paper_plane(256);
        Self {
            x,
            y,
            cpu_only: false,
            gpu_only: false,
            adapter: AdapterChoice::Best,
            warp: DEFAULT_WARP,
            simt: true,
            ensemble: Ensemble::default(),
            out: PathBuf::from("out/bench"),
        }
    }
}

/// One backend's run of the workload.
#[derive(Debug, Serialize)]
pub struct BenchRow {
    pub backend: String,
    /// Whether the run carried the tangent basis (the spectrum).
    pub lyapunov: bool,
    pub device: String,
    pub instances: usize,
    pub instance_steps: u64,
    pub seconds: f64,
    pub instance_steps_per_second: f64,
    /// The CPU time the run took, all threads (a software GPU's too).
    pub cpu_seconds: f64,
    /// Instance-steps per CPU-second: what compares on a shared machine,
    /// whose wall rates move with the other jobs.
    pub instance_steps_per_cpu_second: f64,
    /// On the CPU without the spectrum: one plain step's floating-point
    /// operations, and the share of one core's FMA peak that the rate per
    /// CPU-second makes of them ([`PeakShare`]).
    #[serde(flatten)]
    pub peak: Option<PeakShare>,
}

/// What share of this CPU's FMA peak a rate makes: one plain step's
/// floating-point operations (an FMA two), its field's counted on the
/// model's generated stage tape (`System::field_flops`, the side that
/// takes fewer) and the scheme's own by `scheme::rk4_flops`, times the
/// instance-steps per CPU-second, over one core's peak. The events' extra
/// work is not counted, so the share is of useful work.
#[derive(Debug, Clone, Serialize)]
pub struct PeakShare {
    pub flops_per_instance_step: u64,
    pub fma_peak_share: f64,
    pub fma_peak: FmaPeak,
}

impl PeakShare {
    /// The share for `system` at `per_cpu_second` instance-steps per
    /// CPU-second in `precision`; None where the peak is not known.
    pub fn of(system: &System, precision: Precision, per_cpu_second: f64) -> Option<Self> {
        let fma_peak = crate::ensemble::cpu::fma_peak(precision)?;
        let flops = rk4_flops(system.field_flops().arithmetic, system.dimension() as u64);
        Some(Self {
            flops_per_instance_step: flops,
            fma_peak_share: per_cpu_second * flops as f64 / fma_peak.flops(),
            fma_peak,
        })
    }
}

/// What a bench measured.
#[derive(Debug, Serialize)]
pub struct BenchReport {
    pub rows: Vec<BenchRow>,
    pub pipeline_seconds: Option<f64>,
    /// The SIMT cost model of the workload in f32, warps in the wgpu
    /// backend's thread order.
    pub simt: Option<SimtReport>,
    /// The workload: instances, steps of each, periods, steps per period.
    pub instances: usize,
    pub steps: u64,
    pub periods: u32,
    pub steps_per_period: u32,
}

/// Runs a bench: every backend on the workload (warmed up first, so that
/// pipeline creation is timed apart), then the SIMT model; writes run.json.
pub fn run(config: &BenchConfig, progress: &dyn Progress) -> Result<BenchReport> {
    if !(1..=MAX_WARP).contains(&config.warp) {
        return Err(Error::setting(
            "warp",
            config.warp,
            format!("must be 1 to {MAX_WARP} lanes"),
        ));
    }
    let ensemble = &config.ensemble;
    let s = ensemble.setup()?;
    let grid = setup::grid(&config.x, &config.y, s.base)?;
    ensemble.model.not_swept(&[&grid.x.name, &grid.y.name])?;
    let out = OutDir::create(&config.out, Command::Bench)?;
    let mut job = ensemble.job(&s, (0..grid.len()).map(|k| grid.instance(k).2).collect())?;
    job.grid = Some(GridRows {
        nx: grid.x.count,
        first: 0,
    });
    let ctx = match config.cpu_only {
        true => None,
        false => GpuContext::open(&config.adapter)?,
    };
    let mut backends = available_backends(ctx.clone());
    if config.gpu_only {
        backends.retain(|b| b.label().starts_with("wgpu"));
        if backends.is_empty() {
            return Err(Error::Conflict(
                "`gpu_only`: no GPU adapter found, so there is nothing to run".into(),
            ));
        }
    }
    let spectra: &[bool] = if job.lyapunov {
        &[false, true]
    } else {
        &[false]
    };
    let mut warm = job.clone();
    warm.instances.truncate(1);
    warm.horizon = Horizon {
        transient_periods: 0,
        window_periods: 1,
    };
    for b in backends.iter().filter(|b| b.label().starts_with("wgpu")) {
        for &lyapunov in spectra {
            b.run(
                &Job {
                    lyapunov,
                    ..warm.clone()
                },
                &|_| {},
            )?;
        }
    }
    let pipeline_seconds = ctx
        .as_ref()
        .map(|c| *c.pipeline_seconds.lock().expect("lock"));
    let mut rows = Vec::new();
    // The model file of the built-in engine's law, whose flops the share
    // of the FMA peak counts.
    let system = System::built_in(job.backlash);
    for b in &backends {
        for &lyapunov in spectra {
            let job = Job {
                lyapunov,
                ..job.clone()
            };
            let what = if lyapunov { " with the spectrum" } else { "" };
            progress.note(&format!("bench: {} on {}{what} ...", b.label(), b.device()));
            let started = Stopwatch::start();
            progress.begin(&b.label(), job.instance_steps());
            let ran = b.run(&job, progress);
            progress.end();
            ran?;
            let (seconds, cpu_seconds) = started.elapsed();
            let per_cpu_second = job.instance_steps() as f64 / cpu_seconds.max(1e-9);
            let cpu = !b.label().starts_with("wgpu") && !lyapunov;
            rows.push(BenchRow {
                backend: b.label(),
                lyapunov,
                device: b.device(),
                instances: job.instances.len(),
                instance_steps: job.instance_steps(),
                seconds,
                instance_steps_per_second: job.instance_steps() as f64 / seconds,
                cpu_seconds,
                instance_steps_per_cpu_second: per_cpu_second,
                peak: cpu
                    .then(|| PeakShare::of(&system, b.precision(), per_cpu_second))
                    .flatten(),
            });
        }
    }
    let simt = config.simt.then(|| {
        progress.note(&format!(
            "bench: SIMT cost model, warps of {} ...",
            config.warp
        ));
        simt::simulate(&job, Precision::F32, config.warp)
    });
    let report = BenchReport {
        rows,
        pipeline_seconds,
        simt,
        instances: job.instances.len(),
        steps: job.total_steps(),
        periods: s.horizon.total_periods(),
        steps_per_period: job.steps_per_period,
    };
    let labels: Vec<String> = report.rows.iter().map(|r| r.backend.clone()).collect();
    RunInfo {
        version: VERSION,
        config,
        backend: labels.join(", "),
        adapter: ctx.as_ref().map(|c| c.describe()),
        seconds: report.rows.iter().map(|r| r.seconds).sum(),
    }
    .save(out, &report)?;
    Ok(report)
}
