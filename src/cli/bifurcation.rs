//! `slidemap bifurcation`: a 1-D sliding bifurcation diagram along one
//! parameter (the paper's Figs. 6, 7, 9 and 10), computed by an ensemble
//! backend, written as a long-format CSV, a four-panel PNG (five with
//! `--lyapunov`) and run.json.

use super::{BackendArgs, EnsembleArgs, OutputArgs};
use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use serde::Serialize;
use slidemap::core::grid::Axis;
use slidemap::core::model::Params;
use slidemap::ensemble::Precision;
use slidemap::io::output::{Command, OutDir, RunInfo};
use slidemap::study::bifurcation::{
    compute, diagram_title, draw, initial_conditions, write_csv, PanelChoice,
};
use std::time::Instant;

/// A state component.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ValueEnum)]
pub enum Var {
    X1,
    X2,
    X3,
}

/// A component of a point on Sigma (where x3 = v/Rl is fixed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ValueEnum)]
pub enum SectionVar {
    X1,
    X2,
}

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct BifurcationArgs {
    /// The parameter axis, NAME=START:END:COUNT.
    #[arg(long, default_value = "fs=0:3:301")]
    pub param: String,
    /// Initial states per parameter value (deterministic), to reveal coexisting attractors.
    #[arg(long, default_value_t = 1)]
    pub ics: usize,
    /// State component of the stroboscopic panel.
    #[arg(long, value_enum, default_value_t = Var::X1)]
    pub var: Var,
    /// Component of the Sigma-section panel (on Sigma x3 is v/Rl).
    #[arg(long, value_enum, default_value_t = SectionVar::X1)]
    pub section: SectionVar,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

#[derive(Debug, Serialize)]
struct BifurcationConfig<'a> {
    axis: &'a Axis,
    base: Params,
    ics: Vec<[f64; 3]>,
    backlash: slidemap::core::model::Backlash,
    horizon: slidemap::core::observe::Horizon,
    steps_per_period: u32,
    lyapunov: bool,
    precision: Precision,
}

pub fn run(a: BifurcationArgs) -> Result<()> {
    let setup = a.ensemble.setup()?;
    let axis = super::axis_arg(&a.param, "--param", &setup.base)?;
    super::not_swept(&a.ensemble.model, &[&axis.name])?;
    if a.ics == 0 {
        bail!("--ics 0 must be at least 1");
    }
    let count = slidemap::core::size::instances("--param by --ics", &[axis.count, a.ics])?;
    // Each instance keeps its record too (about 1.2 KB in f64).
    slidemap::core::size::results_fit("--param by --ics", count, 1280)?;
    let dir = a.output.dir("out/bifurcation");
    let out = OutDir::create(&dir, Command::Bifurcation)?;
    let work = out.path().to_path_buf();
    let backend = a.device.open()?;
    let ics = initial_conditions(a.ics, setup.x0, &setup.base);
    let started = Instant::now();
    let job = a.ensemble.job(&setup, vec![setup.base])?;
    let points = compute(backend.as_ref(), setup.base, &axis, &ics, job)?;
    let seconds = started.elapsed().as_secs_f64();
    write_csv(&work.join("bifurcation.csv"), &axis.name, &points)?;
    let choice = PanelChoice {
        strobe_var: a.var as usize,
        section_var: a.section as usize,
    };
    draw(
        &work.join("bifurcation.png"),
        &diagram_title(&axis, &setup.base, a.ensemble.model.backlash),
        &axis,
        setup.base.period(),
        &points,
        choice,
    )?;
    let sticking = points.iter().filter(|p| p.observables.duty > 0.0).count();
    let obs: Vec<_> = points.iter().map(|p| p.observables).collect();
    let summary = serde_json::json!({
        "instances": points.len(),
        "sticking": sticking,
        "lyapunov": slidemap::study::summary::SpectrumSummary::of(&obs),
        "backend": backend.label(),
        "seconds": seconds,
        "out": dir.display().to_string(),
    });
    RunInfo::on_backend(
        BifurcationConfig {
            axis: &axis,
            base: setup.base,
            ics: ics.clone(),
            backlash: a.ensemble.model.backlash,
            horizon: setup.horizon,
            steps_per_period: a.ensemble.scheme.steps_per_period,
            lyapunov: a.ensemble.scheme.lyapunov,
            precision: a.device.precision,
        },
        backend.as_ref(),
        seconds,
    )
    .finish(out, a.output.json, &summary, || {
        println!(
            "{} instances ({} values x {} initial states) on {} in {:.2} s; {} stick; wrote {}",
            points.len(),
            axis.count,
            ics.len(),
            backend.label(),
            seconds,
            sticking,
            dir.display()
        );
    })
}
