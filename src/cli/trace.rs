//! `slidemap trace`: one run of the reference integrator, written as a
//! sampled time history, an event list, a Fig. 8-style figure and run.json.

use super::{parse_number, HorizonArgs, ModelArgs, OutputArgs};
use crate::export::{num, prepare_out_dir, RunInfo, Table};
use crate::plot::{time_history, Panel};
use crate::reference::{Record, Run, SolverConfig};
use anyhow::{bail, Context, Result};
use clap::Args;
use plotters::style::{RGBColor, BLUE, RED};
use serde::Serialize;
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
    #[arg(long, default_value = "0,0,0", value_name = "X1,X2,X3")]
    pub x0: String,
    /// Sampling interval of trace.csv.
    #[arg(long, default_value_t = 0.01)]
    pub dt_out: f64,
    /// Periods shown at the end of trace.png.
    #[arg(long, default_value_t = 5)]
    pub plot_periods: u32,
    #[command(flatten)]
    pub output: OutputArgs,
}

/// Parses `a,b,c` into a state.
pub fn parse_state(text: &str) -> Result<[f64; 3]> {
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() != 3 {
        bail!("--x0 '{text}' must be three numbers X1,X2,X3");
    }
    let mut x = [0.0; 3];
    for (i, p) in parts.iter().enumerate() {
        x[i] = parse_number(p.trim(), "--x0")?;
    }
    Ok(x)
}

/// The summary printed with `--json`, and stored in run.json.
#[derive(Debug, Serialize)]
struct TraceSummary {
    #[serde(flatten)]
    observables: crate::observe::Observables,
    events: usize,
    accepted_steps: u64,
    rejected_steps: u64,
}

#[derive(Debug, Serialize)]
struct TraceConfig {
    params: crate::model::Params,
    backlash: crate::model::Backlash,
    x0: [f64; 3],
    horizon: crate::observe::Horizon,
    t_end: f64,
    solver: SolverConfig,
    dt_out: f64,
}

/// The Fig. 8-style figure of a run: x3 against v/Rl and K1, K2 against 0
/// over the last `plot_periods` periods before `t_end`, stick shaded.
pub fn draw_trace(
    path: &std::path::Path,
    run: &Run,
    record: &Record,
    t_end: f64,
    plot_periods: u32,
) -> Result<()> {
    let params = run.params;
    let o = record.observables;
    let t0 = (t_end - plot_periods.max(1) as f64 * params.period()).max(0.0);
    let shown: Vec<_> = record.samples.iter().filter(|s| s.t >= t0).collect();
    let line = |f: fn(&crate::reference::Sample) -> f64| -> Vec<(f64, f64)> {
        shown.iter().map(|s| (s.t, f(s))).collect()
    };
    let title = format!(
        "fs = {}, f0 = {}, f1 = {}, omega = {} ({} backlash): {}, duty {:.4}",
        params.fs, params.f0, params.f1, params.omega, run.backlash, o.regime, o.duty
    );
    time_history(
        path,
        &title,
        (t0, t_end),
        &record.stick_intervals(t_end),
        &[
            Panel {
                y_label: "x3 (load speed)",
                series: vec![("x3", BLUE, line(|s| s.x[2]))],
                level: Some(("v / Rl (Sigma)", params.sigma_speed())),
            },
            Panel {
                y_label: "K1, K2",
                series: vec![
                    ("K1 = n.F1", RGBColor(0, 110, 190), line(|s| s.k1)),
                    ("K2 = n.F2", RED, line(|s| s.k2)),
                ],
                level: Some(("0", 0.0)),
            },
        ],
    )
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
            t
        }
        None => t_window_end,
    };
    let x0 = parse_state(&a.x0)?;
    if !(a.dt_out.is_finite() && a.dt_out > 0.0) {
        bail!("--dt-out {} must be a finite number > 0", a.dt_out);
    }
    let solver = SolverConfig::for_params(&params, a.rtol, a.atol)?;
    let dir = a.output.dir("out/trace");
    prepare_out_dir(&dir)?;

    let started = Instant::now();
    let run = Run {
        params,
        backlash: a.model.backlash,
        x0,
        solver,
        horizon,
        t_end,
        dt_out: Some(a.dt_out),
    };
    let record = run.integrate().context("reference integration failed")?;
    let seconds = started.elapsed().as_secs_f64();
    let o = record.observables;

    let mut trace = Table::create(
        &dir.join("trace.csv"),
        &["t", "x1", "x2", "x3", "mode", "K1", "K2"],
    )?;
    for s in &record.samples {
        trace.row([
            num(s.t),
            num(s.x[0]),
            num(s.x[1]),
            num(s.x[2]),
            s.mode.name().to_string(),
            num(s.k1),
            num(s.k2),
        ])?;
    }
    trace.save()?;
    let mut events = Table::create(
        &dir.join("events.csv"),
        &["t", "kind", "from", "to", "x1", "x2", "x3", "K1", "K2"],
    )?;
    for e in &record.events {
        events.row([
            num(e.t),
            e.kind.name().to_string(),
            e.from.name().to_string(),
            e.to.name().to_string(),
            num(e.x[0]),
            num(e.x[1]),
            num(e.x[2]),
            num(e.k1),
            num(e.k2),
        ])?;
    }
    events.save()?;

    draw_trace(&dir.join("trace.png"), &run, &record, t_end, a.plot_periods)?;

    let summary = TraceSummary {
        observables: o,
        events: record.events.len(),
        accepted_steps: record.accepted_steps,
        rejected_steps: record.rejected_steps,
    };
    RunInfo {
        command: "trace",
        version: crate::export::VERSION,
        config: TraceConfig {
            params,
            backlash: a.model.backlash,
            x0,
            horizon,
            t_end,
            solver,
            dt_out: a.dt_out,
        },
        backend: "reference (f64 Dormand-Prince 5(4), event-located)".into(),
        adapter: None,
        seconds,
    }
    .finish(&dir, a.output.json, &summary, || {
        println!(
            "regime {}  duty {:.6}  stick/period {:.3}  cross/period {:.3}  period {}",
            o.regime, o.duty, o.stick_per_period, o.cross_per_period, o.period
        );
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
