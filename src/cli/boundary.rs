//! `slidemap boundary`: locates where the regime changes, along one
//! parameter (`--param`) or across a 2-D map (`--x`, `--y`): brackets from an
//! ensemble sweep, bisected with the reference integrator.

use super::{BackendArgs, EnsembleArgs, OutputArgs};
use anyhow::{bail, Result};
use clap::Args;
use serde::Serialize;
use slidemap::core::grid::Axis;
use slidemap::io::export::{num, Table};
use slidemap::io::output::{Command, OutDir, RunInfo};
use slidemap::reference::Method;
use slidemap::study::boundary::{
    boundary_row, brackets, map_boundaries, Boundary, Refiner, BOUNDARY_HEADER,
};
use slidemap::study::map::draw_regime;
use slidemap::study::run::{progress_bar, run_instances};
use std::time::Instant;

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
    #[arg(long, default_value_t = 64)]
    pub points: usize,
    /// Bracket width to bisect to (default 1e-6 along --param, 1e-4 on a map).
    #[arg(long)]
    pub tol: Option<f64>,
    /// Relative tolerance of the reference integrator.
    #[arg(long, default_value_t = 1e-10)]
    pub rtol: f64,
    /// How the reference integrator steps: the solution's Taylor series, or
    /// Dormand–Prince 5(4) (several times slower at --rtol 1e-10).
    #[arg(long, value_enum, default_value_t = Method::Taylor)]
    pub reference: Method,
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

#[derive(Debug, Serialize)]
struct BoundaryReport<'a> {
    refiner: &'a Refiner,
    brackets: usize,
    unconfirmed: usize,
    boundaries: Vec<&'a Boundary>,
}

fn axis_1d(text: &str, points: usize, base: &slidemap::core::model::Params) -> Result<Axis> {
    let parts = text
        .split_once('=')
        .map(|(_, r)| r.split(':').count())
        .unwrap_or(0);
    if parts == 2 {
        if points < 2 {
            bail!("--points {points} must be at least 2");
        }

        super::axis_arg(&format!("{text}:{points}"), "--param", base)
    } else {
        super::axis_arg(text, "--param", base)
    }
}

pub fn run(a: BoundaryArgs) -> Result<()> {
    let setup = a.ensemble.setup()?;
    if !(a.rtol.is_finite() && a.rtol > 0.0) {
        bail!("--rtol {} must be a finite number > 0", a.rtol);
    }
    let two_d = a.x.is_some();
    let tol = a.tol.unwrap_or(if two_d { 1e-4 } else { 1e-6 });
    if !(tol.is_finite() && tol > 0.0) {
        bail!("--tol {tol} must be a finite number > 0");
    }
    let (axis, grid) = match (&a.param, &a.x, &a.y) {
        (Some(p), None, None) => (Some(axis_1d(p, a.points, &setup.base)?), None),
        (None, Some(x), Some(y)) => (None, Some(super::grid_arg(x, y, setup.base)?)),
        _ => bail!("give either --param NAME=START:END, or --x and --y"),
    };
    let swept: Vec<&str> = match (&axis, &grid) {
        (Some(a), _) => vec![&a.name],
        (_, Some(g)) => vec![&g.x.name, &g.y.name],
        _ => vec![],
    };
    super::not_swept(&a.ensemble.model, &swept)?;
    if let Some(axis) = &axis {
        let results = std::mem::size_of::<slidemap::core::observe::Observables>();
        slidemap::core::size::results_fit("--param", axis.count as u64, results)?;
        if axis.count < 2 {
            bail!("--param {}: a boundary needs at least 2 points", axis.name);
        }
    }
    let dir = a.output.dir("out/boundary");
    let out = OutDir::create(&dir, Command::Boundary)?;
    let work = out.path().to_path_buf();
    let backend = a.device.open()?;
    let refiner_for = |base| Refiner {
        base,
        backlash: a.ensemble.model.backlash,
        x0: setup.x0,
        horizon: setup.horizon,
        rtol: a.rtol,
        method: a.reference,
        tol,
    };
    let started = Instant::now();
    let steps = setup.horizon.total_periods() as u64 * a.ensemble.scheme.steps_per_period as u64;
    let run_ensemble = |count: usize,
                        instance: &dyn Fn(usize) -> slidemap::core::model::Params,
                        grid_width: Option<usize>| {
        let pb = progress_bar(steps * count as u64, "ensemble");
        let obs = run_instances(
            backend.as_ref(),
            count,
            instance,
            &|_| setup.x0,
            a.ensemble.model.backlash,
            setup.horizon,
            a.ensemble.scheme.steps_per_period,
            a.ensemble.scheme.event_cap,
            false,
            grid_width,
            &pb,
        );
        pb.finish_and_clear();
        obs
    };

    // One ensemble job per round of the batched refinement.
    let batch = |instances: &[slidemap::core::model::Params]| {
        run_ensemble(instances.len(), &|k| instances[k], None)
    };

    if let Some(axis) = axis {
        let values = axis.values();
        let obs = run_ensemble(
            values.len(),
            &|k| {
                let mut p = setup.base;
                let _ = p.set(&axis.name, values[k]);
                p
            },
            None,
        )?;
        let found = brackets(&values, &obs);
        let refiner = refiner_for(setup.base);
        let (boundaries, unconfirmed) = refiner.refine_all(&axis.name, &found, &batch)?;
        let mut table = Table::create(&work.join("boundary.csv"), &BOUNDARY_HEADER)?;
        for b in &boundaries {
            table.row(boundary_row(b))?;
        }
        table.save()?;
        let report = BoundaryReport {
            refiner: &refiner,
            brackets: found.len(),
            unconfirmed,
            boundaries: boundaries.iter().collect(),
        };
        let seconds = started.elapsed().as_secs_f64();
        RunInfo::on_backend(&report, backend.as_ref(), seconds)
        .finish(out, a.output.json, &report, || {
            println!(
                "{} brackets along {} from {} ensemble points; {} confirmed by the reference ({} not), {:.2} s",
                found.len(),
                axis.name,
                values.len(),
                boundaries.len(),
                unconfirmed,
                seconds
            );
            for b in &boundaries {
                println!(
                    "  {} = {:.7}  {} -> {} as {} grows  ({}; duty {:.3e} at {:.7}, {:.3e} at {:.7}; shortest stick {:.3e})",
                    b.param,
                    b.value,
                    b.regime_lo,
                    b.regime_hi,
                    b.param,
                    b.kind.name(),
                    b.duty_lo,
                    b.lo,
                    b.duty_hi,
                    b.hi,
                    b.shortest_stick
                );
            }
        })?;
        return Ok(());
    }

    let grid = grid.expect("2-D");
    let obs = run_ensemble(grid.len(), &|k| grid.instance(k).2, Some(grid.x.count))?;
    let pb = progress_bar(0, "refine");
    let (curve, brackets_found, unconfirmed) =
        map_boundaries(&grid, &obs, &batch, &refiner_for, &|total| {
            pb.set_length(total);
            pb.inc(1)
        })?;
    pb.finish_and_clear();
    let mut header = vec![grid.x.name.as_str(), grid.y.name.as_str()];
    header.extend(BOUNDARY_HEADER);
    let mut table = Table::create(&work.join("boundary.csv"), &header)?;
    for c in &curve {
        let mut row = vec![num(c.x), num(c.y)];
        row.extend(boundary_row(&c.boundary));
        table.row(row)?;
    }
    table.save()?;
    let overlay: Vec<(f64, f64)> = curve.iter().map(|c| (c.x, c.y)).collect();
    draw_regime(
        &work.join("boundary.png"),
        &grid,
        &obs,
        &format!("regime boundaries (black) refined to {tol:e}"),
        &overlay,
    )?;
    let seconds = started.elapsed().as_secs_f64();
    let reference_runs: usize = curve.iter().map(|c| c.boundary.reference_runs).sum();
    let summary = serde_json::json!({
        "brackets": brackets_found,
        "confirmed": curve.len(),
        "unconfirmed": unconfirmed,
        "reference_runs_confirmed": reference_runs,
        "seconds": seconds,
        "out": dir.display().to_string(),
    });
    RunInfo::on_backend(serde_json::json!({ "grid": &grid, "tol": tol, "rtol": a.rtol, "reference": a.reference.name(), "horizon": setup.horizon }), backend.as_ref(), seconds)
    .finish(out, a.output.json, &summary, || {
        println!(
            "{} brackets on a {}x{} map; {} refined to {tol:e} and confirmed ({} not) with {} reference runs, in {:.1} s; wrote {}",
            brackets_found,
            grid.x.count,
            grid.y.count,
            curve.len(),
            unconfirmed,
            reference_runs,
            seconds,
            dir.display()
        );
    })
}
