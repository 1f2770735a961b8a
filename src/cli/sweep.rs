//! `slidemap sweep`: a 2-D map over any two parameters, written as a tidy
//! CSV, one heatmap per observable and run.json.

use super::{BackendArgs, EnsembleArgs, OutputArgs};
use anyhow::Result;
use clap::Args;
use serde::Serialize;
use slidemap::ensemble::Precision;
use slidemap::export::{OutDir, RunInfo};
use slidemap::map::{draw_maps, write_map_csv};
use slidemap::observe::Regime;
use slidemap::sweep::{progress_bar, run_instances, Grid};
use std::time::Instant;

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct SweepArgs {
    /// The x axis, NAME=START:END:COUNT.
    #[arg(long, default_value = "fs=0:3:256")]
    pub x: String,
    /// The y axis, NAME=START:END:COUNT.
    #[arg(long, default_value = "f0=2:5:256")]
    pub y: String,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

#[derive(Debug, Serialize)]
struct SweepConfig<'a> {
    grid: &'a Grid,
    backlash: slidemap::model::Backlash,
    horizon: slidemap::observe::Horizon,
    steps_per_period: u32,
    event_cap: u32,
    lyapunov: bool,
    x0: [f64; 3],
    precision: Precision,
}

#[derive(Debug, Serialize)]
struct SweepSummary {
    instances: usize,
    backend: String,
    device: String,
    seconds: f64,
    instance_steps_per_second: f64,
    regimes: std::collections::BTreeMap<&'static str, usize>,
    flagged: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    lyapunov: Option<slidemap::spectrum::SpectrumSummary>,
    out: String,
}

pub fn run(a: SweepArgs) -> Result<()> {
    let setup = a.ensemble.setup()?;
    let (base, horizon, x0) = (setup.base, setup.horizon, setup.x0);
    let grid = super::grid_arg(&a.x, &a.y, base)?;
    super::not_swept(&a.ensemble.model, &[&grid.x.name, &grid.y.name])?;
    let dir = a.output.dir("out/sweep");
    let out = OutDir::create(&dir)?;
    let work = out.path().to_path_buf();
    let backend = a.device.open()?;

    let steps = horizon.total_periods() as u64 * a.ensemble.scheme.steps_per_period as u64;
    let pb = progress_bar(steps * grid.len() as u64, "sweep");
    let started = Instant::now();
    let obs = run_instances(
        backend.as_ref(),
        grid.len(),
        |k| grid.instance(k).2,
        x0,
        a.ensemble.model.backlash,
        horizon,
        a.ensemble.scheme.steps_per_period,
        a.ensemble.scheme.event_cap,
        a.ensemble.scheme.lyapunov,
        Some(grid.x.count),
        &pb,
    )?;
    let seconds = started.elapsed().as_secs_f64();
    pb.finish_and_clear();

    write_map_csv(&work.join("map.csv"), &grid, &obs)?;
    let fixed: Vec<String> = ["fs", "f0", "f1", "omega"]
        .iter()
        .filter(|n| **n != grid.x.name && **n != grid.y.name)
        .map(|n| format!("{n} = {}", base.get(n).unwrap_or(f64::NAN)))
        .collect();
    let subtitle = format!(
        "{} ({} backlash)",
        fixed.join(", "),
        a.ensemble.model.backlash
    );
    draw_maps(&work, &grid, &obs, &subtitle)?;

    let mut regimes = std::collections::BTreeMap::new();
    for r in Regime::ALL {
        regimes.insert(r.name(), obs.iter().filter(|o| o.regime == r).count());
    }
    let summary = SweepSummary {
        instances: grid.len(),
        backend: backend.label(),
        device: backend.device(),
        seconds,
        instance_steps_per_second: (steps * grid.len() as u64) as f64 / seconds,
        regimes,
        flagged: obs.iter().filter(|o| o.flags.any()).count(),
        lyapunov: slidemap::spectrum::SpectrumSummary::of(&obs),
        out: dir.display().to_string(),
    };
    RunInfo::on_backend("sweep", SweepConfig {
            grid: &grid,
            backlash: a.ensemble.model.backlash,
            horizon,
            steps_per_period: a.ensemble.scheme.steps_per_period,
            event_cap: a.ensemble.scheme.event_cap,
            lyapunov: a.ensemble.scheme.lyapunov,
            x0,
            precision: a.device.precision,
        }, backend.as_ref(), seconds)
    .finish(out, a.output.json, &summary, || {
        println!(
            "{} instances on {} in {:.2} s ({:.3e} instance-steps/s); regimes {:?}; {} flagged; wrote {}",
            summary.instances,
            summary.backend,
            seconds,
            summary.instance_steps_per_second,
            summary.regimes,
            summary.flagged,
            dir.display()
        );
        if let Some(l) = &summary.lyapunov {
            println!(
                "Lyapunov: lambda1 in [{:.4}, {:.4}]; dynamics {:?}",
                l.lambda1_min, l.lambda1_max, l.dynamics
            );
        }
    })?;
    Ok(())
}
