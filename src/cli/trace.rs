//! `slidemap trace`: one run of the reference integrator (with its
//! variational equations for the Lyapunov spectrum, with `--lyapunov`),
//! written as a sampled time history, an event list, a Fig. 8-style
//! figure and run.json ([`slidemap::study::trace`]).

use super::{report, state_arg, Bar, FigureArgs, HorizonArgs, ModelArgs, OutputArgs};
use anyhow::Result;
use clap::Args;
use slidemap::study::trace::{self, TraceConfig};

#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct TraceArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub horizon: HorizonArgs,
    /// End time (default: transient + window).
    #[arg(long)]
    pub t_end: Option<f64>,
    /// Relative tolerance of the reference integrator.
    #[arg(long, default_value_t = slidemap::study::defaults::RTOL)]
    pub rtol: f64,
    /// Absolute tolerance of the reference integrator.
    #[arg(long, default_value_t = slidemap::study::defaults::ATOL)]
    pub atol: f64,
    /// Initial state x1,x2,x3 at t = 0 (default 0,0,0; with --model, the
    /// model's start, one value a state).
    #[arg(long, value_name = "X1,X2,X3", allow_hyphen_values = true)]
    pub x0: Option<String>,
    /// A model file (or the name of a shipped model) to trace instead of
    /// the paper's system.
    #[arg(long = "model", value_name = "FILE|NAME")]
    pub model_file: Option<String>,
    /// Sampling interval of trace.csv.
    #[arg(long, default_value_t = slidemap::study::defaults::DT_OUT)]
    pub dt_out: f64,
    /// Forcing periods the time history (trace.png) and the phase portrait
    /// show, at the end of the run.
    #[arg(long = "periods", alias = "plot-periods", default_value_t = slidemap::study::defaults::PERIODS)]
    pub plot_periods: u32,
    /// Also integrate the variational equations through every event and
    /// report the Lyapunov spectrum (about 1.4 times the work).
    #[arg(long)]
    pub lyapunov: bool,
    #[command(flatten)]
    pub figures: FigureArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

impl TraceArgs {
    pub fn config(&self) -> Result<TraceConfig> {
        Ok(TraceConfig {
            figures: self.figures.style(),
            model: self.model.model()?,
            times: self.horizon.times(),
            t_end: self.t_end,
            rtol: self.rtol,
            atol: self.atol,
            x0: state_arg(self.x0.as_deref().unwrap_or("0,0,0"), "--x0")?,
            dt_out: self.dt_out,
            plot_periods: self.plot_periods,
            lyapunov: self.lyapunov,
            out: self.output.dir("out/trace"),
        })
    }
}

pub fn run(mut a: TraceArgs) -> Result<()> {
    if let Some(model) = &a.model_file {
        if let Some(model) = super::model::engine(model, &mut a.model.backlash, false)? {
            return super::model::trace(&a, model);
        }
    }
    let r = trace::run(&a.config()?, &Bar::default())?;
    report(a.output.json, &r, || {
        let o = &r.observables;
        println!(
            "regime {}  duty {:.6}  stick/period {:.3}  cross/period {:.3}  period {}",
            o.regime, o.duty, o.stick_per_period, o.cross_per_period, o.period
        );
        if let (Some(l), Some(d)) = (o.lyapunov, o.dynamics()) {
            println!(
                "Lyapunov spectrum {:.6} {:.6} {:.6} (1/time)  {}  stuck direction {}",
                o.exponent(0),
                o.exponent(1),
                o.exponent(2),
                d.name(),
                l.stuck_direction
            );
        }
        println!(
            "{} events, {} steps ({} rejected) in {:.3} s; wrote {}",
            r.events, r.accepted_steps, r.rejected_steps, r.seconds, r.out
        );
    })
}
