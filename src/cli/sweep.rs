//! `slidemap sweep`: a 2-D map over any two parameters, written as a tidy
//! CSV, one heatmap per observable and run.json.

use super::{BackendArgs, EnsembleArgs, OutputArgs};
use crate::ensemble::Precision;
use crate::export::{cell_text, num, prepare_out_dir, RunInfo, Table};
use crate::model::PARAM_NAMES;
use crate::observe::{Observables, Regime};
use crate::plot::{heatmap, HeatAxis, HeatScale};
use crate::sweep::{progress_bar, run_instances, Grid};
use anyhow::Result;
use clap::Args;
use plotters::style::RGBColor;
use serde::Serialize;
use std::path::Path;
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
    #[command(flatten)]
    pub ensemble: EnsembleArgs,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

/// The categorical palette of the period map: none found, 1 to 6, and 7 or more.
pub const PERIOD_COLOURS: [(&str, RGBColor); 8] = [
    ("none found", RGBColor(60, 60, 60)),
    ("period 1", RGBColor(190, 215, 235)),
    ("period 2", RGBColor(70, 130, 200)),
    ("period 3", RGBColor(240, 150, 40)),
    ("period 4", RGBColor(60, 170, 80)),
    ("period 5", RGBColor(150, 90, 190)),
    ("period 6", RGBColor(200, 40, 40)),
    ("period 7-16", RGBColor(240, 220, 60)),
];

/// The categorical palette of the regime map, in [`Regime::ALL`] order.
pub const REGIME_COLOURS: [(&str, RGBColor); 4] = [
    ("no contact", RGBColor(190, 190, 190)),
    ("slip", RGBColor(70, 130, 200)),
    ("stick-slip", RGBColor(240, 150, 40)),
    ("stick", RGBColor(200, 40, 40)),
];

#[derive(Debug, Serialize)]
struct SweepConfig<'a> {
    grid: &'a Grid,
    backlash: crate::model::Backlash,
    horizon: crate::observe::Horizon,
    steps_per_period: u32,
    event_cap: u32,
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
    out: String,
}

/// The map's CSV header: indices, the parameters, the observable columns.
pub fn map_header() -> Vec<&'static str> {
    let mut h = vec!["ix", "iy"];
    h.extend(PARAM_NAMES);
    h.extend(Observables::column_names());
    h
}

/// One CSV row of the map.
pub fn map_row(ix: usize, iy: usize, p: &crate::model::Params, o: &Observables) -> Vec<String> {
    let mut r = vec![ix.to_string(), iy.to_string()];
    r.extend(p.to_array().iter().map(|&v| num(v)));
    r.extend(o.cells().map(cell_text));
    r
}

/// A continuous heatmap: file stem, colour-bar label, observable, upper end.
type MapSpec = (&'static str, &'static str, fn(&Observables) -> f64, f64);

/// The heatmap axes of a grid.
fn heat_axes(grid: &Grid) -> (HeatAxis<'_>, HeatAxis<'_>) {
    fn axis(a: &crate::sweep::Axis) -> HeatAxis<'_> {
        HeatAxis {
            label: &a.name,
            start: a.start,
            end: a.end,
            count: a.count,
        }
    }
    (axis(&grid.x), axis(&grid.y))
}

/// The categorical regime map of a grid, with `overlay` points on top.
pub fn draw_regime(
    path: &Path,
    grid: &Grid,
    obs: &[Observables],
    subtitle: &str,
    overlay: &[(f64, f64)],
) -> Result<()> {
    let (x, y) = heat_axes(grid);
    let regimes: Vec<f64> = obs.iter().map(|o| o.regime.code() as f64).collect();
    heatmap(
        path,
        &format!("regime — {subtitle}"),
        &x,
        &y,
        &regimes,
        &HeatScale::Categories(&REGIME_COLOURS),
        overlay,
    )
}

/// Draws the five heatmaps of a map into `dir`.
pub fn draw_maps(
    dir: &Path,
    grid: &Grid,
    obs: &[Observables],
    subtitle: &str,
) -> Result<Vec<String>> {
    let (x, y) = heat_axes(grid);
    let max_of = |f: fn(&Observables) -> f64| {
        obs.iter()
            .map(f)
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max)
    };
    let maps: [MapSpec; 3] = [
        ("duty", "duty (fraction of time sticking)", |o| o.duty, 1.0),
        (
            "stick_per_period",
            "stick entries per period",
            |o| o.stick_per_period,
            max_of(|o| o.stick_per_period).max(1.0),
        ),
        (
            "cross_per_period",
            "crossings of Sigma per period",
            |o| o.cross_per_period,
            max_of(|o| o.cross_per_period).max(1.0),
        ),
    ];
    let mut files = Vec::new();
    for (name, label, f, hi) in maps {
        let values: Vec<f64> = obs.iter().map(f).collect();
        let file = format!("{name}.png");
        heatmap(
            &dir.join(&file),
            &format!("{label} — {subtitle}"),
            &x,
            &y,
            &values,
            &HeatScale::Continuous {
                label: name,
                lo: 0.0,
                hi,
            },
            &[],
        )?;
        files.push(file);
    }
    // Periods are categories: a continuous scale would hide 0 next to 1.
    let periods: Vec<f64> = obs
        .iter()
        .map(|o| (o.period as usize).min(PERIOD_COLOURS.len() - 1) as f64)
        .collect();
    heatmap(
        &dir.join("period.png"),
        &format!("stroboscopic period — {subtitle}"),
        &x,
        &y,
        &periods,
        &HeatScale::Categories(&PERIOD_COLOURS),
        &[],
    )?;
    files.push("period.png".into());
    draw_regime(&dir.join("regime.png"), grid, obs, subtitle, &[])?;
    files.push("regime.png".into());
    Ok(files)
}

pub fn run(a: SweepArgs) -> Result<()> {
    let setup = a.ensemble.setup()?;
    let (base, horizon, x0) = (setup.base, setup.horizon, setup.x0);
    let grid = Grid::parse(&a.x, &a.y, base)?;
    let dir = a.output.dir("out/sweep");
    prepare_out_dir(&dir)?;
    let backend = a.device.open()?;

    let steps = horizon.total_periods() as u64 * a.ensemble.scheme.steps_per_period as u64;
    let pb = progress_bar(steps * grid.len() as u64, "sweep");
    let started = Instant::now();
    let obs = run_instances(
        backend.as_ref(),
        grid.len(),
        |k| grid.instance(k).2,
        x0,
        a.ensemble.model.backlash,
        horizon,
        a.ensemble.scheme.steps_per_period,
        a.ensemble.scheme.event_cap,
        &pb,
    )?;
    let seconds = started.elapsed().as_secs_f64();
    pb.finish_and_clear();

    let mut table = Table::create(&dir.join("map.csv"), &map_header())?;
    for (k, o) in obs.iter().enumerate() {
        let (ix, iy, p) = grid.instance(k);
        table.row(map_row(ix, iy, &p, o))?;
    }
    table.save()?;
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
    draw_maps(&dir, &grid, &obs, &subtitle)?;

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
        out: dir.display().to_string(),
    };
    RunInfo::on_backend("sweep", SweepConfig {
            grid: &grid,
            backlash: a.ensemble.model.backlash,
            horizon,
            steps_per_period: a.ensemble.scheme.steps_per_period,
            event_cap: a.ensemble.scheme.event_cap,
            x0,
            precision: a.device.precision,
        }, backend.as_ref(), seconds)
    .finish(&dir, a.output.json, &summary, || {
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
    })?;
    Ok(())
}
