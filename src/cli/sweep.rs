//! `slidemap sweep`: a 2-D map over any two parameters, written as a tidy
//! CSV, one heatmap per observable and run.json.

use super::{BackendArgs, EnsembleArgs, OutputArgs};
use anyhow::{bail, Result};
use clap::Args;
use serde::Serialize;
use slidemap::ensemble::Precision;
use slidemap::export::{OutDir, RunInfo};
use slidemap::map::{attractor_labels, draw_attractors, draw_maps, write_map_csv, MAX_ATTRACTORS};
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
    /// Basin maps (an initial-state axis): two instances land on the same
    /// attractor when their periods agree and their orbits' extrema agree
    /// to this (relative) tolerance.
    #[arg(long)]
    pub attractor_tol: Option<f64>,
    /// Basin maps: the most attractors labelled (1 to 8); later ones are "other".
    #[arg(long)]
    pub attractors: Option<usize>,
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
    /// A basin map's distinct attractors (labelled ones; "other" not counted).
    #[serde(skip_serializing_if = "Option::is_none")]
    attractors: Option<usize>,
    out: String,
}

pub fn run(a: SweepArgs) -> Result<()> {
    let setup = a.ensemble.setup()?;
    let (base, horizon, x0) = (setup.base, setup.horizon, setup.x0);
    let grid = super::grid_arg(&a.x, &a.y, base)?;
    super::not_swept(&a.ensemble.model, &[&grid.x.name, &grid.y.name])?;
    let basin = if grid.has_state_axis() {
        let tol = a.attractor_tol.unwrap_or(1e-2);
        if !(tol.is_finite() && tol > 0.0) {
            bail!("--attractor-tol {tol} must be a finite number > 0");
        }
        let max = a.attractors.unwrap_or(MAX_ATTRACTORS);
        if !(1..=MAX_ATTRACTORS).contains(&max) {
            bail!("--attractors {max} must be 1 to {MAX_ATTRACTORS}");
        }
        Some((tol, max))
    } else if a.attractor_tol.is_some() || a.attractors.is_some() {
        bail!("--attractor-tol and --attractors label a basin map: sweep x1_0, x2_0 or x3_0 on an axis");
    } else {
        None
    };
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
        &|k| grid.x0_of(k, x0),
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

    let labels = basin.map(|(tol, max)| attractor_labels(&obs, tol, max));
    write_map_csv(&work.join("map.csv"), &grid, x0, &obs, labels.as_deref())?;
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
    if let Some(labels) = &labels {
        draw_attractors(&work, &grid, labels, &subtitle)?;
    }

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
        attractors: labels.as_ref().map(|l| {
            l.iter()
                .filter_map(|a| match a {
                    slidemap::map::Attractor::Label(k) => Some(*k),
                    _ => None,
                })
                .max()
                .map_or(0, |k| k as usize + 1)
        }),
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
        if let Some(n) = summary.attractors {
            println!("{n} attractors found (--attractor-tol, --attractors)");
        }
        if let Some(l) = &summary.lyapunov {
            println!(
                "Lyapunov: lambda1 in [{:.4}, {:.4}]; dynamics {:?}",
                l.lambda1_min, l.lambda1_max, l.dynamics
            );
        }
    })?;
    Ok(())
}
