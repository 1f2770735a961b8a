//! `slidemap bifurcation`: a 1-D sliding bifurcation diagram along one
//! parameter (the paper's Figs. 6, 7, 9 and 10), computed by an ensemble
//! backend, written as a long-format CSV, a four-panel PNG (five with
//! `--lyapunov`) and run.json ([`slidemap::study::bifurcation`]).

use super::{axis_arg, report, BackendArgs, Bar, EnsembleArgs, FigureArgs, OutputArgs};
use anyhow::Result;
use clap::{Args, ValueEnum};
use slidemap::study::bifurcation::{self, BifurcationConfig, PanelChoice};

/// A state component.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Var {
    X1,
    X2,
    X3,
}

/// A component of a point on Sigma (where x3 = v/Rl is fixed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SectionVar {
    X1,
    X2,
}

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct BifurcationArgs {
    /// The parameter axis, NAME=START:END:COUNT.
    #[arg(long, default_value = slidemap::study::defaults::BIFURCATION_PARAM)]
    pub param: String,
    /// Initial states per parameter value (deterministic), to reveal coexisting attractors.
    #[arg(long, default_value_t = slidemap::study::defaults::ICS)]
    pub ics: usize,
    /// State component of the stroboscopic panel.
    #[arg(long, value_enum, default_value = slidemap::study::defaults::STROBE_VAR)]
    pub var: Var,
    /// Component of the Sigma-section panel (on Sigma x3 is v/Rl).
    #[arg(long, value_enum, default_value = slidemap::study::defaults::SECTION_VAR)]
    pub section: SectionVar,
    /// A model file (or the name of a shipped model) whose diagram to draw
    /// instead of the paper's: the reference at each value, its section
    /// points against the parameter, one panel a state.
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

impl BifurcationArgs {
    pub fn config(&self) -> Result<BifurcationConfig> {
        Ok(BifurcationConfig {
            figures: self.figures.style(),
            param: axis_arg(&self.param, "--param")?,
            ics: self.ics,
            panels: PanelChoice {
                strobe_var: self.var as usize,
                section_var: self.section as usize,
            },
            ensemble: self.ensemble.ensemble()?,
            device: self.device.device(),
            out: self.output.dir("out/bifurcation"),
        })
    }
}

pub fn run(mut a: BifurcationArgs) -> Result<()> {
    if let Some(model) = &a.model_file {
        let backlash = &mut a.ensemble.model.backlash;
        if let Some(model) = super::model::engine(model, backlash, false)? {
            return super::model::bifurcation(&a, model);
        }
    }
    let r = bifurcation::run(&a.config()?, &Bar::default())?;
    report(a.output.json, &r, || {
        println!(
            "{} instances ({} values x {} initial states) on {} in {:.2} s; {} stick; wrote {}",
            r.instances, r.values, r.ics, r.backend, r.seconds, r.sticking, r.out
        );
    })
}
