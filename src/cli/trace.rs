//! `slidemap trace`: one run of the reference integrator (with its
//! variational equations for the Lyapunov spectrum, with `--lyapunov`),
//! written as a sampled time history, an event list, a Fig. 8-style
//! figure and run.json.

use super::{HorizonArgs, ModelArgs, OutputArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use slidemap::io::output::{Command, OutDir, RunInfo};
use slidemap::reference::{Run, SolverConfig};
use slidemap::study::trace::{draw_trace, shown_from, write_events, SampleStream};
use std::time::Instant;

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
    #[arg(long, default_value_t = 1e-10)]
    pub rtol: f64,
    /// Absolute tolerance of the reference integrator.
    #[arg(long, default_value_t = 1e-12)]
    pub atol: f64,
    /// Initial state x1,x2,x3 at t = 0.
    #[arg(
        long,
        default_value = "0,0,0",
        value_name = "X1,X2,X3",
        allow_hyphen_values = true
    )]
    pub x0: String,
    /// Sampling interval of trace.csv.
    #[arg(long, default_value_t = 0.01)]
    pub dt_out: f64,
    /// Periods shown at the end of trace.png.
    #[arg(long, default_value_t = 5)]
    pub plot_periods: u32,
    /// Also integrate the variational equations through every event and
    /// report the Lyapunov spectrum (about three times the work).
    #[arg(long)]
    pub lyapunov: bool,
    #[command(flatten)]
    pub output: OutputArgs,
}

/// The summary printed with `--json`, and stored in run.json.
#[derive(Debug, Serialize)]
struct TraceSummary {
    #[serde(flatten)]
    observables: slidemap::core::observe::Observables,
    /// Whether the Lyapunov spectrum was computed, and how to get it.
    spectrum: &'static str,
    events: usize,
    accepted_steps: u64,
    rejected_steps: u64,
}

#[derive(Debug, Serialize)]
struct TraceConfig {
    params: slidemap::core::model::Params,
    backlash: slidemap::core::model::Backlash,
    x0: [f64; 3],
    horizon: slidemap::core::observe::Horizon,
    t_end: f64,
    solver: SolverConfig,
    dt_out: f64,
    lyapunov: bool,
}

pub fn run(a: TraceArgs) -> Result<()> {
    let params = a.model.params()?;
    let horizon = a.horizon.horizon(&params)?;
    let period = params.period();
    let t_window_end = horizon.total_periods() as f64 * period;
    let t_end = match a.t_end {
        Some(t) => {
            if !(t.is_finite() && t > a.horizon.transient) {
                bail!(
                    "--t-end {t} must be greater than --transient {}",
                    a.horizon.transient
                );
            }
            slidemap::core::size::periods(t, period, "--t-end")?;
            t
        }
        None => t_window_end,
    };
    let x0 = super::state_arg(&a.x0, "--x0")?;
    if !(a.dt_out.is_finite() && a.dt_out > 0.0) {
        bail!("--dt-out {} must be a finite number > 0", a.dt_out);
    }
    slidemap::core::size::samples(t_end, a.dt_out)?;
    let solver = SolverConfig::for_params(&params, a.rtol, a.atol)?;
    let dir = a.output.dir("out/trace");
    let out = OutDir::create(&dir, Command::Trace)?;
    let work = out.path().to_path_buf();

    let started = Instant::now();
    let run = Run {
        solver,
        t_end,
        dt_out: Some(a.dt_out),
        ..Run::new(params, a.model.backlash, x0, horizon)
    };
    let mut stream = SampleStream::create(
        &work.join("trace.csv"),
        shown_from(&run, t_end, a.plot_periods),
    )?;
    let mut record = run
        .integrate_streaming(a.lyapunov, &mut |s| stream.push(s))
        .context("reference integration failed")?;
    record.samples = stream.save()?;
    let seconds = started.elapsed().as_secs_f64();
    let o = record.observables;

    write_events(&work.join("events.csv"), &record)?;
    draw_trace(
        &work.join("trace.png"),
        &run,
        &record,
        t_end,
        a.plot_periods,
    )?;

    let summary = TraceSummary {
        observables: o,
        spectrum: if a.lyapunov {
            "computed"
        } else {
            "not computed: give --lyapunov to compute it"
        },
        events: record.events.len(),
        accepted_steps: record.accepted_steps,
        rejected_steps: record.rejected_steps,
    };
    RunInfo {
        version: slidemap::io::export::VERSION,
        config: TraceConfig {
            params,
            backlash: a.model.backlash,
            x0,
            horizon,
            t_end,
            solver,
            dt_out: a.dt_out,
            lyapunov: a.lyapunov,
        },
        backend: "reference (f64 Dormand-Prince 5(4), event-located)".into(),
        adapter: None,
        seconds,
    }
    .finish(out, a.output.json, &summary, || {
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
            record.events.len(),
            record.accepted_steps,
            record.rejected_steps,
            seconds,
            dir.display()
        );
    })?;
    Ok(())
}
