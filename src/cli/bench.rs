//! `slidemap bench`: instance-steps per second of every available backend
//! and precision on one workload (the default map unless told otherwise),
//! including upload and read-back, with pipeline creation timed apart.

use super::{EnsembleArgs, OutputArgs};
use anyhow::Result;
use clap::Args;
use serde::Serialize;
use slidemap::ensemble::gpu::GpuContext;
use slidemap::ensemble::simt::{self, SimtReport};
use slidemap::ensemble::Precision;
use slidemap::io::output::{Command, OutDir, RunInfo};
use slidemap::study::validate::available_backends;
use std::time::Instant;

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct BenchArgs {
    /// The x axis of the workload, NAME=START:END:COUNT.
    #[arg(long, default_value = "fs=0:3:256")]
    pub x: String,
    /// The y axis of the workload, NAME=START:END:COUNT.
    #[arg(long, default_value = "f0=2:5:256")]
    pub y: String,
    /// Skip the wgpu backends even if an adapter exists.
    #[arg(long, conflicts_with = "gpu_only")]
    pub cpu_only: bool,
    /// The GPU adapter: an index or part of a name from `slidemap devices`,
    /// or `local` for the one SLURM_LOCALID gives.
    #[arg(long, value_name = "INDEX|NAME|local", conflicts_with = "cpu_only")]
    pub adapter: Option<slidemap::ensemble::gpu::AdapterChoice>,
    /// Skip the native CPU backend.
    #[arg(long)]
    pub gpu_only: bool,
    /// Lanes per warp in the SIMT cost model.
    #[arg(long, default_value_t = slidemap::ensemble::simt::DEFAULT_WARP, value_parser = clap::value_parser!(usize))]
    pub warp: usize,
    /// Skip the SIMT cost model (it reruns the workload on the CPU).
    #[arg(long)]
    pub no_simt: bool,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

#[derive(Debug, Serialize)]
pub struct BenchRow {
    pub backend: String,
    /// Whether the run carried the tangent basis (`--lyapunov`).
    pub lyapunov: bool,
    pub device: String,
    pub instances: usize,
    pub instance_steps: u64,
    pub seconds: f64,
    pub instance_steps_per_second: f64,
}

#[derive(Debug, Serialize)]
struct BenchReport {
    rows: Vec<BenchRow>,
    pipeline_seconds: Option<f64>,
    /// The SIMT cost model of the workload in f32, warps in the wgpu
    /// backend's thread order.
    simt: Option<SimtReport>,
}

/// The widest warp the SIMT model takes (GPUs have 32 or 64 lanes).
const MAX_WARP: usize = 1024;

pub fn run(a: BenchArgs) -> Result<()> {
    if !(1..=MAX_WARP).contains(&a.warp) {
        anyhow::bail!("--warp {} must be 1 to {MAX_WARP} lanes", a.warp);
    }
    let setup = a.ensemble.setup()?;
    let (base, horizon) = (setup.base, setup.horizon);
    let grid = super::grid_arg(&a.x, &a.y, base)?;
    super::not_swept(&a.ensemble.model, &[&grid.x.name, &grid.y.name])?;
    let dir = a.output.dir("out/bench");
    let out = OutDir::create(&dir, Command::Bench)?;
    let mut job = a.ensemble.job(
        &setup,
        (0..grid.len()).map(|k| grid.instance(k).2).collect(),
    )?;
    job.grid = Some(slidemap::ensemble::GridRows {
        nx: grid.x.count,
        first: 0,
    });
    let adapter = a.adapter.clone().unwrap_or_default();
    let ctx = if a.cpu_only {
        None
    } else {
        GpuContext::open(&adapter)?
    };
    let mut backends = available_backends(ctx.clone());
    if a.gpu_only {
        backends.retain(|b| b.label().starts_with("wgpu"));
        if backends.is_empty() {
            anyhow::bail!("--gpu-only: no GPU adapter found, so there is nothing to run");
        }
    }
    // Build the pipelines first, so their creation is timed apart.
    let mut warm = job.clone();
    warm.instances.truncate(1);
    warm.horizon = slidemap::core::observe::Horizon {
        transient_periods: 0,
        window_periods: 1,
    };
    // With --lyapunov every backend runs the map twice, without and with
    // the tangent basis, so that the spectrum's cost is measured.
    let spectra: &[bool] = if job.lyapunov {
        &[false, true]
    } else {
        &[false]
    };
    for b in backends.iter().filter(|b| b.label().starts_with("wgpu")) {
        for &lyapunov in spectra {
            b.run(
                &slidemap::ensemble::Job {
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
    for b in &backends {
        for &lyapunov in spectra {
            let job = slidemap::ensemble::Job {
                lyapunov,
                ..job.clone()
            };
            let what = if lyapunov { " with the spectrum" } else { "" };
            eprintln!("slidemap bench: {} on {}{what} ...", b.label(), b.device());
            let started = Instant::now();
            b.run(&job, &|_| {})?;
            let seconds = started.elapsed().as_secs_f64();
            rows.push(BenchRow {
                backend: b.label(),
                lyapunov,
                device: b.device(),
                instances: job.instances.len(),
                instance_steps: job.instance_steps(),
                seconds,
                instance_steps_per_second: job.instance_steps() as f64 / seconds,
            });
        }
    }
    let simt = (!a.no_simt).then(|| {
        eprintln!("slidemap bench: SIMT cost model, warps of {} ...", a.warp);
        simt::simulate(&job, Precision::F32, a.warp)
    });
    let report = BenchReport {
        rows,
        pipeline_seconds,
        simt,
    };
    RunInfo {
        version: slidemap::io::export::VERSION,
        config: &report,
        backend: report
            .rows
            .iter()
            .map(|r| r.backend.clone())
            .collect::<Vec<_>>()
            .join(", "),
        adapter: ctx.as_ref().map(|c| c.describe()),
        seconds: report.rows.iter().map(|r| r.seconds).sum(),
    }
    .finish(out, a.output.json, &report, || {
        println!(
            "workload: {} instances x {} steps ({} periods of {} steps)",
            job.instances.len(),
            job.total_steps(),
            horizon.total_periods(),
            job.steps_per_period
        );
        println!(
            "{:<15} {:>10} {:>16}  device",
            "backend", "seconds", "inst-steps/s"
        );
        for r in &report.rows {
            let plain = report
                .rows
                .iter()
                .find(|p| p.backend == r.backend && !p.lyapunov);
            let cost = match plain {
                Some(p) if r.lyapunov => format!(" (spectrum: {:.2}x the time)", r.seconds / p.seconds),
                _ => String::new(),
            };
            let label = format!("{}{}", r.backend, if r.lyapunov { "+lyap" } else { "" });
            println!(
                "{:<15} {:>10.3} {:>16.3e}  {}{cost}",
                label, r.seconds, r.instance_steps_per_second, r.device
            );
        }
        if let Some(s) = pipeline_seconds {
            println!("pipeline creation (excluded above): {s:.3} s");
        }
        if let Some(m) = &report.simt {
            println!(
                "SIMT model (f32, warps of {}): {:.3} field evaluations per lane-step, {:.4} events per lane-step at {:.2} evaluations each; lane efficiency {:.3}; {:.1}% of warp-steps divergent",
                m.cost.warp,
                m.evals_per_lane_step,
                m.events_per_lane_step,
                m.evals_per_event,
                m.lane_efficiency,
                100.0 * m.divergent_share
            );
        }
    })?;
    Ok(())
}
