//! `slidemap validate`: every available ensemble backend and precision
//! against the reference integrator on a grid plus the paper's points; a
//! table of the differences, and a non-zero exit when out of tolerance.

use super::{EnsembleArgs, OutputArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use slidemap::ensemble::gpu::GpuContext;
use slidemap::io::export::{num, Table};
use slidemap::io::output::{Command, OutDir, RunInfo};
use slidemap::reference::SolverConfig;
use slidemap::study::validate::{
    available_backends, compare, reference_observables, Comparison, Tolerance, PAPER_POINTS,
};
use std::time::Instant;

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct ValidateArgs {
    /// The x axis of the grid, NAME=START:END:COUNT.
    #[arg(long, default_value = "fs=0:3:12")]
    pub x: String,
    /// The y axis of the grid, NAME=START:END:COUNT.
    #[arg(long, default_value = "f0=2:5:12")]
    pub y: String,
    /// Leave out the paper's eight points.
    #[arg(long)]
    pub no_paper_points: bool,
    /// Relative tolerance of the reference integrator.
    #[arg(long, default_value_t = 1e-10)]
    pub rtol: f64,
    /// Skip the wgpu backends even if an adapter exists.
    #[arg(long)]
    pub cpu_only: bool,
    /// The GPU adapter: an index or part of a name from `slidemap devices`,
    /// or `local` for the one SLURM_LOCALID gives.
    #[arg(long, value_name = "INDEX|NAME|local", conflicts_with = "cpu_only")]
    pub adapter: Option<slidemap::ensemble::gpu::AdapterChoice>,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

#[derive(Debug, Serialize)]
struct ValidateReport {
    comparisons: Vec<Comparison>,
    tolerances: Vec<(String, Tolerance)>,
    failures: Vec<String>,
    passed: bool,
}

pub fn run(a: ValidateArgs) -> Result<()> {
    let setup = a.ensemble.setup()?;
    let base = setup.base;
    let grid = super::grid_arg(&a.x, &a.y, base)?;
    super::not_swept(&a.ensemble.model, &[&grid.x.name, &grid.y.name])?;
    // Checks the tolerance before any work.
    SolverConfig::for_params(&base, a.rtol, a.rtol * 1e-2)?;
    let dir = a.output.dir("out/validate");
    let out = OutDir::create(&dir, Command::Validate)?;
    let work = out.path().to_path_buf();

    let mut instances: Vec<_> = (0..grid.len()).map(|k| grid.instance(k).2).collect();
    let paper = if a.no_paper_points {
        0
    } else {
        PAPER_POINTS.len()
    };
    for &(fs, f0) in PAPER_POINTS.iter().take(paper) {
        let mut p = base;
        p.set("fs", fs)?;
        p.set("f0", f0)?;
        instances.push(p);
    }
    let job = a.ensemble.job(&setup, instances)?;

    let started = Instant::now();
    let reference = reference_observables(&job, |p| {
        SolverConfig::for_params(p, a.rtol, a.rtol * 1e-2).expect("checked above")
    })
    .context("the reference integrator failed")?;
    let ref_seconds = started.elapsed().as_secs_f64();
    let adapter = a.adapter.clone().unwrap_or_default();
    let ctx = if a.cpu_only {
        None
    } else {
        GpuContext::open(&adapter)?
    };
    let adapter = ctx.as_ref().map(|c| c.describe());
    let backends = available_backends(ctx);

    let mut results = Vec::new();
    let mut comparisons = Vec::new();
    let mut tolerances = Vec::new();
    let mut failures = Vec::new();
    for b in &backends {
        let obs = b.run(&job, &|_| {})?;
        let c = compare(&b.label(), "reference", &obs, &reference, paper);
        let tol = Tolerance::for_precision(b.precision(), job.backlash);
        failures.extend(c.failures(&tol));
        tolerances.push((b.label(), tol));
        comparisons.push(c);
        results.push((b.label(), b.precision(), obs));
    }
    // wgpu against the native backend at the same precision: the same
    // algorithm, so only rounding separates them.
    for (label, prec, obs) in results.iter().filter(|r| r.0.starts_with("wgpu")) {
        if let Some((cl, _, cpu)) = results
            .iter()
            .find(|r| r.0.starts_with("cpu") && r.1 == *prec)
        {
            comparisons.push(compare(label, cl, obs, cpu, paper));
        }
    }

    let mut header = vec![
        "instance",
        "fs",
        "f0",
        "reference_duty",
        "reference_regime",
        "reference_period",
    ];
    let labels: Vec<String> = results.iter().map(|r| r.0.clone()).collect();
    let cols: Vec<String> = labels
        .iter()
        .flat_map(|l| {
            [
                format!("{l}_duty"),
                format!("{l}_regime"),
                format!("{l}_period"),
            ]
        })
        .collect();
    header.extend(cols.iter().map(|s| s.as_str()));
    let mut table = Table::create(&work.join("validate.csv"), &header)?;
    for (i, p) in job.instances.iter().enumerate() {
        let r = &reference[i];
        let mut row = vec![
            i.to_string(),
            num(p.fs),
            num(p.f0),
            num(r.duty),
            r.regime.name().into(),
            r.period.to_string(),
        ];
        for (_, _, obs) in &results {
            row.extend([
                num(obs[i].duty),
                obs[i].regime.name().into(),
                obs[i].period.to_string(),
            ]);
        }
        table.row(row)?;
    }
    table.save()?;

    let passed = failures.is_empty();
    let report = ValidateReport {
        comparisons,
        tolerances,
        failures,
        passed,
    };
    RunInfo {
        version: slidemap::io::export::VERSION,
        config: &report,
        backend: labels.join(", "),
        adapter,
        seconds: started.elapsed().as_secs_f64(),
    }
    .finish(out, a.output.json, &report, || {
        println!(
            "{} instances ({} grid + {paper} paper points), reference in {:.2} s",
            job.instances.len(),
            grid.len(),
            ref_seconds
        );
        println!(
            "{:<10} {:<10} {:>11} {:>11} {:>11} {:>8} {:>8} {:>11}",
            "backend",
            "against",
            "median|dd|",
            "p95|dd|",
            "max|dd|",
            "regime",
            "period",
            "paper|dd|"
        );
        for c in &report.comparisons {
            println!(
                "{:<10} {:<10} {:>11.3e} {:>11.3e} {:>11.3e} {:>7.1}% {:>7.1}% {:>11.3e}",
                c.label,
                c.against,
                c.median_duty,
                c.p95_duty,
                c.max_duty,
                100.0 * c.regime_agreement,
                100.0 * c.period_agreement,
                c.paper_point_duty
            );
        }
    })?;
    if !passed {
        bail!("validation failed: {}", report.failures.join("; "));
    }
    if !a.output.json {
        println!("all backends within tolerance");
    }
    Ok(())
}
