//! `slidemap validate`: every available ensemble backend and precision
//! against the reference integrator on a grid plus the paper's points; a
//! table of the differences, and a non-zero exit when out of tolerance
//! ([`slidemap::study::validate`]).

use super::{axis_arg, report, Bar, EnsembleArgs, OutputArgs};
use anyhow::{bail, Result};
use clap::Args;
use slidemap::study::validate::{self, ValidateConfig};

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct ValidateArgs {
    /// The x axis of the grid, NAME=START:END:COUNT (default fs=0:3:12).
    #[arg(long)]
    pub x: Option<String>,
    /// The y axis of the grid, NAME=START:END:COUNT (default f0=2:5:12).
    #[arg(long)]
    pub y: Option<String>,
    #[command(flatten)]
    pub model: super::model::ModelMapArgs,
    /// Leave out the paper's eight points.
    #[arg(long)]
    pub no_paper_points: bool,
    /// Relative tolerance of the reference integrator.
    #[arg(long, default_value_t = slidemap::study::defaults::RTOL)]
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

impl ValidateArgs {
    pub fn config(&self) -> Result<ValidateConfig> {
        Ok(ValidateConfig {
            x: axis_arg(self.x.as_deref().unwrap_or("fs=0:3:12"), "--x")?,
            y: axis_arg(self.y.as_deref().unwrap_or("f0=2:5:12"), "--y")?,
            paper_points: !self.no_paper_points,
            rtol: self.rtol,
            cpu_only: self.cpu_only,
            adapter: self.adapter.clone().unwrap_or_default(),
            ensemble: self.ensemble.ensemble()?,
            out: self.output.dir("out/validate"),
        })
    }
}

pub fn run(mut a: ValidateArgs) -> Result<()> {
    if a.ensemble.scheme.lyapunov {
        anyhow::bail!("--lyapunov: validate compares the ensemble's observables with the reference's, not the spectrum (`sweep --lyapunov` maps it, and tests/lyapunov.rs checks it against the reference)");
    }
    if let Some(model) = &a.model.file {
        let backlash = &mut a.ensemble.model.backlash;
        if let Some(model) = super::model::engine(model, backlash, a.model.run_time())? {
            return super::model::validate(&a, model);
        }
    }
    let r = validate::run(&a.config()?, &Bar::default())?;
    report(a.output.json, &r, || {
        println!(
            "{} instances ({} grid + {} paper points), reference in {:.2} s",
            r.instances,
            r.instances - r.paper_points,
            r.paper_points,
            r.reference_seconds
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
        for c in &r.comparisons {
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
    verdict(r.passed, &r.failures, a.output.json)
}

/// A validation's exit: an error that lists what failed, or a line that
/// says every backend held.
pub fn verdict(passed: bool, failures: &[String], json: bool) -> Result<()> {
    if !passed {
        bail!("validation failed: {}", failures.join("; "));
    }
    if !json {
        println!("all backends within tolerance");
    }
    Ok(())
}
