//! `slidemap boundary`: locates where the regime changes, along one
//! parameter (`--param`) or across a 2-D map (`--x`, `--y`): brackets from an
//! ensemble sweep, bisected with the reference integrator
//! ([`slidemap::study::boundary`]).

use super::{axis_arg, report, BackendArgs, Bar, EnsembleArgs, FigureArgs, OutputArgs};
use anyhow::{bail, Result};
use clap::Args;
use slidemap::reference::Method;
use slidemap::study::boundary::{self, Along, BoundaryConfig};

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct BoundaryArgs {
    /// 1-D: the parameter range, NAME=START:END (or NAME=START:END:COUNT).
    #[arg(long, conflicts_with_all = ["x", "y"])]
    pub param: Option<String>,
    /// 2-D: the x axis, NAME=START:END:COUNT (with --y).
    #[arg(long, requires = "y")]
    pub x: Option<String>,
    /// 2-D: the y axis, NAME=START:END:COUNT (with --x).
    #[arg(long, requires = "x")]
    pub y: Option<String>,
    /// 1-D: ensemble points along the range, when --param gives no count.
    #[arg(long, default_value_t = slidemap::study::defaults::BOUNDARY_POINTS)]
    pub points: usize,
    /// Bracket width to bisect to (default 1e-6 along --param, 1e-4 on a map).
    #[arg(long)]
    pub tol: Option<f64>,
    /// Relative tolerance of the reference integrator.
    #[arg(long, default_value_t = slidemap::study::defaults::RTOL)]
    pub rtol: f64,
    /// How the reference integrator steps: the solution's Taylor series, or
    /// Dormand–Prince 5(4) (several times slower at --rtol 1e-10).
    #[arg(long, value_enum, default_value = slidemap::study::defaults::REFERENCE)]
    pub reference: Method,
    /// A model file (or the name of a shipped model) whose regime changes
    /// to locate along --param or over --x and --y, with its reference
    /// integrator.
    #[arg(long = "model", value_name = "FILE|NAME")]
    pub model_file: Option<String>,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub figures: FigureArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

impl BoundaryArgs {
    pub fn config(&self) -> Result<BoundaryConfig> {
        let along = match (&self.param, &self.x, &self.y) {
            (Some(p), None, None) => {
                let ranged = p
                    .split_once('=')
                    .is_some_and(|(_, r)| r.split(':').count() == 2);
                if ranged && self.points < 2 {
                    bail!("--points {} must be at least 2", self.points);
                }
                let text = match ranged {
                    true => format!("{p}:{}", self.points),
                    false => p.clone(),
                };
                Along::Param(axis_arg(&text, "--param")?)
            }
            (None, Some(x), Some(y)) => Along::Map {
                x: axis_arg(x, "--x")?,
                y: axis_arg(y, "--y")?,
            },
            _ => bail!("give either --param NAME=START:END, or --x and --y"),
        };
        Ok(BoundaryConfig {
            figures: self.figures.style(),
            along,
            tol: self.tol,
            rtol: self.rtol,
            reference: self.reference,
            ensemble: self.ensemble.ensemble()?,
            device: self.device.device(),
            out: self.output.dir("out/boundary"),
        })
    }
}

pub fn run(mut a: BoundaryArgs) -> Result<()> {
    if a.ensemble.scheme.lyapunov {
        anyhow::bail!("--lyapunov: a boundary search brackets changes of regime and carries no spectrum (`sweep --lyapunov` maps it)");
    }
    if let Some(model) = &a.model_file {
        let backlash = &mut a.ensemble.model.backlash;
        if let Some(model) = super::model::engine(model, backlash, false)? {
            return super::model::boundary(&a, model);
        }
    }
    let config = a.config()?;
    let r = boundary::run(&config, &Bar::default())?;
    report(a.output.json, &r, || {
        match &config.along {
        Along::Param(axis) => {
            println!(
                "{} brackets along {} from {} ensemble points; {} confirmed by the reference ({} not), {:.2} s",
                r.brackets, axis.name, axis.count, r.confirmed, r.unconfirmed, r.seconds
            );
            for b in &r.boundaries {
                println!(
                    "  {} = {:.7}  {} -> {} as {} grows  ({}; duty {:.3e} at {:.7}, {:.3e} at {:.7}; shortest stick {:.3e})",
                    b.param, b.value, b.regime_lo, b.regime_hi, b.param, b.kind.name(),
                    b.duty_lo, b.lo, b.duty_hi, b.hi, b.shortest_stick
                );
            }
        }
        Along::Map { x, y } => println!(
            "{} brackets on a {}x{} map; {} refined to {:e} and confirmed ({} not) with {} reference runs, in {:.1} s; wrote {}",
            r.brackets, x.count, y.count, r.confirmed, r.refiner.tol, r.unconfirmed, r.reference_runs, r.seconds, r.out
        ),
    }
    })
}
