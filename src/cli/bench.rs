//! `slidemap bench`: instance-steps per second of every available backend
//! and precision on one workload (the default map unless told otherwise),
//! including upload and read-back, with pipeline creation timed apart
//! ([`slidemap::study::bench`]).

use super::{axis_arg, report, Bar, EnsembleArgs, OutputArgs};
use anyhow::Result;
use clap::Args;
use slidemap::study::bench::{self, BenchConfig};

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct BenchArgs {
    /// The x axis of the workload, NAME=START:END:COUNT (default fs=0:3:256).
    #[arg(long)]
    pub x: Option<String>,
    /// The y axis of the workload, NAME=START:END:COUNT (default f0=2:5:256).
    #[arg(long)]
    pub y: Option<String>,
    #[command(flatten)]
    pub model: super::model::ModelMapArgs,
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
    /// Lanes per warp in the SIMT cost model (1 to 1024).
    #[arg(long, default_value_t = slidemap::ensemble::simt::DEFAULT_WARP)]
    pub warp: usize,
    /// Skip the SIMT cost model (it reruns the workload on the CPU).
    #[arg(long)]
    pub no_simt: bool,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

impl BenchArgs {
    pub fn config(&self) -> Result<BenchConfig> {
        Ok(BenchConfig {
            x: axis_arg(self.x.as_deref().unwrap_or("fs=0:3:256"), "--x")?,
            y: axis_arg(self.y.as_deref().unwrap_or("f0=2:5:256"), "--y")?,
            cpu_only: self.cpu_only,
            gpu_only: self.gpu_only,
            adapter: self.adapter.clone().unwrap_or_default(),
            warp: self.warp,
            simt: !self.no_simt,
            ensemble: self.ensemble.ensemble()?,
            out: self.output.dir("out/bench"),
        })
    }
}

pub fn run(mut a: BenchArgs) -> Result<()> {
    if let Some(model) = &a.model.file {
        let backlash = &mut a.ensemble.model.backlash;
        if let Some(model) = super::model::engine(model, backlash, a.model.run_time())? {
            return super::model::bench(&a, model);
        }
    }
    let r = bench::run(&a.config()?, &Bar::default())?;
    report(a.output.json, &r, || {
        println!(
            "workload: {} instances x {} steps ({} periods of {} steps)",
            r.instances, r.steps, r.periods, r.steps_per_period
        );
        println!(
            "{:<15} {:>10} {:>16} {:>18} {:>9}  device",
            "backend", "seconds", "inst-steps/s", "inst-steps/CPU-s", "FMA peak"
        );
        for row in &r.rows {
            let plain = r
                .rows
                .iter()
                .find(|p| p.backend == row.backend && !p.lyapunov);
            let cost = match plain {
                Some(p) if row.lyapunov => {
                    format!(" (spectrum: {:.2}x the time)", row.seconds / p.seconds)
                }
                _ => String::new(),
            };
            let label = format!("{}{}", row.backend, if row.lyapunov { "+lyap" } else { "" });
            println!(
                "{:<15} {:>10.3} {:>16.3e} {:>18.3e} {:>9}  {}{cost}",
                label,
                row.seconds,
                row.instance_steps_per_second,
                row.instance_steps_per_cpu_second,
                super::model::peak_column(row.peak.as_ref()),
                row.device
            );
        }
        super::model::peak_note(r.rows.iter().filter_map(|r| r.peak.as_ref()));
        if let Some(s) = r.pipeline_seconds {
            println!("pipeline creation (excluded above): {s:.3} s");
        }
        if let Some(m) = &r.simt {
            println!(
                "SIMT model (f32, warps of {}): {:.3} field evaluations per lane-step, {:.4} events per lane-step at {:.2} evaluations each; lane efficiency {:.3}; {:.1}% of warp-steps divergent",
                m.cost.warp, m.evals_per_lane_step, m.events_per_lane_step, m.evals_per_event,
                m.lane_efficiency, 100.0 * m.divergent_share
            );
        }
    })
}
