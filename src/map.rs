//! A 2-D map's presentation: its table (map.csv: indices, the parameters
//! and the observable columns) and its figures (three continuous heatmaps,
//! the period and regime maps with categorical palettes, and with the
//! Lyapunov spectrum the lambda1 and dynamics maps).

use crate::export::{cell_text, num, Table};
use crate::model::{Params, PARAM_NAMES};
use crate::observe::{Observables, LAMBDA_ZERO};
use crate::plot::{heatmap, HeatAxis, HeatScale};
use crate::sweep::{Axis, Grid};
use anyhow::Result;
use plotters::style::RGBColor;
use std::path::Path;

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

/// The categorical palette of the regime map, in [`crate::observe::Regime::ALL`] order.
pub const REGIME_COLOURS: [(&str, RGBColor); 5] = [
    ("no contact", RGBColor(190, 190, 190)),
    ("slip", RGBColor(70, 130, 200)),
    ("stick-slip", RGBColor(240, 150, 40)),
    ("stick", RGBColor(200, 40, 40)),
    ("diverged", RGBColor(30, 30, 30)),
];

/// The map's CSV header: indices, the parameters, the observable columns
/// (with the Lyapunov spectrum's if `lyapunov`).
pub fn map_header(lyapunov: bool) -> Vec<&'static str> {
    let mut h = vec!["ix", "iy"];
    h.extend(PARAM_NAMES);
    h.extend(Observables::column_names(lyapunov));
    h
}

/// One CSV row of the map.
pub fn map_row(ix: usize, iy: usize, p: &Params, o: &Observables) -> Vec<String> {
    let mut r = vec![ix.to_string(), iy.to_string()];
    r.extend(p.to_array().iter().map(|&v| num(v)));
    r.extend(o.cells().map(cell_text));
    r
}

/// A continuous heatmap: file stem, colour-bar label, observable, upper end.
type MapSpec = (&'static str, &'static str, fn(&Observables) -> f64, f64);

/// The heatmap axes of a grid.
fn heat_axes(grid: &Grid) -> (HeatAxis<'_>, HeatAxis<'_>) {
    fn axis(a: &Axis) -> HeatAxis<'_> {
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
    if obs.first().is_some_and(|o| o.lyapunov.is_some()) {
        files.extend(draw_lyapunov(dir, grid, obs, subtitle)?);
    }
    Ok(files)
}

/// The categorical palette of the dynamics map, in [`crate::spectrum::Dynamics::NAMES`] order.
pub const DYNAMICS_COLOURS: [(&str, RGBColor); 5] = [
    ("periodic (k <= 16)", RGBColor(70, 130, 200)),
    ("longer period", RGBColor(150, 200, 230)),
    ("quasi-periodic", RGBColor(60, 170, 80)),
    ("chaotic", RGBColor(200, 40, 40)),
    ("diverged", RGBColor(60, 60, 60)),
];

/// The lambda1 map (diverging palette centred at 0, each side saturating
/// at the map's extreme) and the dynamics map.
fn draw_lyapunov(
    dir: &Path,
    grid: &Grid,
    obs: &[Observables],
    subtitle: &str,
) -> Result<Vec<String>> {
    let (x, y) = heat_axes(grid);
    let lambda1: Vec<f64> = obs.iter().map(|o| o.exponent(0)).collect();
    let (lo, hi) = lambda1
        .iter()
        .filter(|v| v.is_finite())
        .fold((-LAMBDA_ZERO, LAMBDA_ZERO), |(a, b): (f64, f64), &v| {
            (a.min(v), b.max(v))
        });
    heatmap(
        &dir.join("lyapunov.png"),
        &format!("largest Lyapunov exponent λ1 (1/time) — {subtitle}"),
        &x,
        &y,
        &lambda1,
        &HeatScale::Diverging {
            label: "lambda1",
            lo,
            hi,
        },
        &[],
    )?;
    let kinds: Vec<f64> = obs
        .iter()
        .map(|o| o.dynamics().map_or(f64::NAN, |d| d.code() as f64))
        .collect();
    heatmap(
        &dir.join("dynamics.png"),
        &format!("dynamics (period detector and λ1) — {subtitle}"),
        &x,
        &y,
        &kinds,
        &HeatScale::Categories(&DYNAMICS_COLOURS),
        &[],
    )?;
    Ok(vec!["lyapunov.png".into(), "dynamics.png".into()])
}

/// Writes map.csv for a grid, row by row in instance order.
pub fn write_map_csv(path: &Path, grid: &Grid, obs: &[Observables]) -> Result<()> {
    let lyapunov = obs.first().is_some_and(|o| o.lyapunov.is_some());
    let mut table = Table::create(path, &map_header(lyapunov))?;
    for (k, o) in obs.iter().enumerate() {
        let (ix, iy, p) = grid.instance(k);
        table.row(map_row(ix, iy, &p, o))?;
    }
    table.save()
}
