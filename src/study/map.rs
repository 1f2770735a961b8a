//! A 2-D map's presentation: its table (map.csv: indices, the parameters
//! and the observable columns) and its figures (three continuous heatmaps,
//! the period and regime maps with categorical palettes, with the
//! Lyapunov spectrum the lambda1 and dynamics maps, and for a basin map
//! the attractor labels).

use crate::core::grid::{Axis, Grid};
use crate::core::observe::{Observables, LAMBDA_ZERO};
use crate::io::export::WriteError;
use crate::io::plot::{heatmap, HeatAxis, HeatScale};
use crate::io::tiles::MAX_ATTRACTORS;
use plotters::style::RGBColor;
use std::path::Path;

/// The categorical palette of the period map: none found, 1 to 6, and 7 or more.
pub(crate) const PERIOD_COLOURS: [(&str, RGBColor); 8] = [
    ("none found", RGBColor(60, 60, 60)),
    ("period 1", RGBColor(190, 215, 235)),
    ("period 2", RGBColor(70, 130, 200)),
    ("period 3", RGBColor(240, 150, 40)),
    ("period 4", RGBColor(60, 170, 80)),
    ("period 5", RGBColor(150, 90, 190)),
    ("period 6", RGBColor(200, 40, 40)),
    ("period 7-16", RGBColor(240, 220, 60)),
];

/// The categorical palette of the regime map, in [`crate::core::observe::Regime::ALL`] order.
pub(crate) const REGIME_COLOURS: [(&str, RGBColor); 5] = [
    ("no contact", RGBColor(190, 190, 190)),
    ("slip", RGBColor(70, 130, 200)),
    ("stick-slip", RGBColor(240, 150, 40)),
    ("stick", RGBColor(200, 40, 40)),
    ("diverged", RGBColor(30, 30, 30)),
];

/// A map's subtitle: the parameters neither axis sweeps among fs, f0, f1
/// and omega, and the backlash law.
pub(crate) fn subtitle(grid: &Grid, backlash: crate::core::model::Backlash) -> String {
    let fixed: Vec<String> = ["fs", "f0", "f1", "omega"]
        .iter()
        .filter(|n| **n != grid.x.name && **n != grid.y.name)
        .map(|n| format!("{n} = {}", grid.base.get(n).unwrap_or(f64::NAN)))
        .collect();
    format!("{} ({backlash} backlash)", fixed.join(", "))
}

/// The attractor an instance of a basin map lands on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Attractor {
    /// The k-th distinct attractor, in the order the map first meets them.
    Label(u32),
    /// More distinct attractors than labels were asked for.
    Other,
    Diverged,
}

impl Attractor {
    pub(crate) fn name(&self) -> String {
        match self {
            Attractor::Label(k) => k.to_string(),
            Attractor::Other => "other".into(),
            Attractor::Diverged => "diverged".into(),
        }
    }
}

/// Labels the attractors of a basin map. An attractor is told by its
/// stroboscopic period (all non-periodic motion counts as one kind) and the
/// box its orbit fills over the window (the extrema of x1, x2 and x3),
/// which does not depend on where on the orbit an instance sits when the
/// window starts: two instances land on the same attractor when their
/// periods agree and every extremum agrees to `tol` (1 + |value|). At most
/// `max` labels are handed out; later attractors are [`Attractor::Other`].
pub(crate) fn attractor_labels(obs: &[Observables], tol: f64, max: usize) -> Vec<Attractor> {
    let key = |o: &Observables| [o.x1_min, o.x1_max, o.x2_min, o.x2_max, o.x3_min, o.x3_max];
    let mut seen: Vec<(u32, [f64; 6])> = Vec::new();
    obs.iter()
        .map(|o| {
            if o.flags.diverged {
                return Attractor::Diverged;
            }
            let k = key(o);
            let same = |(period, b): &(u32, [f64; 6])| {
                *period == o.period
                    && (0..6).all(|i| (k[i] - b[i]).abs() <= tol * (1.0 + b[i].abs()))
            };
            match seen.iter().position(same) {
                Some(i) => Attractor::Label(i as u32),
                None if seen.len() < max => {
                    seen.push((o.period, k));
                    Attractor::Label(seen.len() as u32 - 1)
                }
                None => Attractor::Other,
            }
        })
        .collect()
}

/// The attractor map's palette: up to eight labels, then other and diverged.
pub(crate) const ATTRACTOR_COLOURS: [(&str, RGBColor); 10] = [
    ("attractor 0", RGBColor(70, 130, 200)),
    ("attractor 1", RGBColor(240, 150, 40)),
    ("attractor 2", RGBColor(60, 170, 80)),
    ("attractor 3", RGBColor(200, 40, 40)),
    ("attractor 4", RGBColor(150, 90, 190)),
    ("attractor 5", RGBColor(140, 90, 60)),
    ("attractor 6", RGBColor(230, 120, 190)),
    ("attractor 7", RGBColor(240, 220, 60)),
    ("other", RGBColor(190, 190, 190)),
    ("diverged", RGBColor(30, 30, 30)),
];

/// Draws attractor.png, the basin map's attractor labels; returns its
/// name if it was drawn within its budget.
pub(crate) fn draw_attractors(
    dir: &Path,
    grid: &Grid,
    labels: &[Attractor],
    subtitle: &str,
) -> Result<Option<String>, WriteError> {
    let codes: Vec<f64> = labels
        .iter()
        .map(|a| match a {
            Attractor::Label(k) => *k as f64,
            Attractor::Other => MAX_ATTRACTORS as f64,
            Attractor::Diverged => MAX_ATTRACTORS as f64 + 1.0,
        })
        .collect();
    grid_figure(
        dir,
        "attractor.png",
        format!("attractors — {subtitle}"),
        grid,
        codes,
        HeatScale::Categories(&ATTRACTOR_COLOURS),
    )
}

/// Draws `values` over `grid` as `dir/name` with `title` and `scale`;
/// the name if it was drawn within its budget.
fn grid_figure(
    dir: &Path,
    name: &str,
    title: String,
    grid: &Grid,
    values: Vec<f64>,
    scale: HeatScale,
) -> Result<Option<String>, WriteError> {
    let (x, y) = heat_axes(grid);
    let drawn = heatmap(&dir.join(name), title, x, y, values, scale, Vec::new())?;
    Ok(drawn.then(|| name.to_string()))
}

/// A continuous heatmap: file stem, colour-bar label, observable, upper end.
type MapSpec = (&'static str, &'static str, fn(&Observables) -> f64, f64);

/// The heatmap axes of a grid.
fn heat_axes(grid: &Grid) -> (HeatAxis, HeatAxis) {
    fn axis(a: &Axis) -> HeatAxis {
        HeatAxis {
            label: a.name.clone(),
            start: a.start,
            end: a.end,
            count: a.count,
        }
    }
    (axis(&grid.x), axis(&grid.y))
}

/// The categorical regime map of a grid, with `overlay` points on top;
/// whether it was drawn within its budget.
pub(crate) fn draw_regime(
    path: &Path,
    grid: &Grid,
    obs: &[Observables],
    subtitle: &str,
    overlay: &[(f64, f64)],
) -> Result<bool, WriteError> {
    let (x, y) = heat_axes(grid);
    let regimes: Vec<f64> = obs.iter().map(|o| o.regime.code() as f64).collect();
    heatmap(
        path,
        format!("regime — {subtitle}"),
        x,
        y,
        regimes,
        HeatScale::Categories(&REGIME_COLOURS),
        overlay.to_vec(),
    )
}

/// Draws the five heatmaps of a map into `dir` (seven with the Lyapunov
/// spectrum); returns the names of those drawn within their budget.
pub(crate) fn draw_maps(
    dir: &Path,
    grid: &Grid,
    obs: &[Observables],
    subtitle: &str,
) -> Result<Vec<String>, WriteError> {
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
        files.extend(grid_figure(
            dir,
            &format!("{name}.png"),
            format!("{label} — {subtitle}"),
            grid,
            values,
            HeatScale::Continuous {
                label: name.into(),
                lo: 0.0,
                hi,
            },
        )?);
    }
    // Periods are categories: a continuous scale would hide 0 next to 1.
    let periods: Vec<f64> = obs
        .iter()
        .map(|o| (o.period as usize).min(PERIOD_COLOURS.len() - 1) as f64)
        .collect();
    files.extend(grid_figure(
        dir,
        "period.png",
        format!("stroboscopic period — {subtitle}"),
        grid,
        periods,
        HeatScale::Categories(&PERIOD_COLOURS),
    )?);
    if draw_regime(&dir.join("regime.png"), grid, obs, subtitle, &[])? {
        files.push("regime.png".into());
    }
    if obs.first().is_some_and(|o| o.lyapunov.is_some()) {
        files.extend(draw_lyapunov(dir, grid, obs, subtitle)?);
    }
    Ok(files)
}

/// The categorical palette of the dynamics map, in [`crate::core::spectrum::Dynamics::NAMES`] order.
pub(crate) const DYNAMICS_COLOURS: [(&str, RGBColor); 5] = [
    ("periodic (k <= 16)", RGBColor(70, 130, 200)),
    ("longer period", RGBColor(150, 200, 230)),
    ("quasi-periodic", RGBColor(60, 170, 80)),
    ("chaotic", RGBColor(200, 40, 40)),
    ("diverged", RGBColor(60, 60, 60)),
];

/// The lambda1 map (diverging palette centred at 0, each side saturating
/// at the map's extreme) and the dynamics map; the names of those drawn.
fn draw_lyapunov(
    dir: &Path,
    grid: &Grid,
    obs: &[Observables],
    subtitle: &str,
) -> Result<Vec<String>, WriteError> {
    let lambda1: Vec<f64> = obs.iter().map(|o| o.exponent(0)).collect();
    let (lo, hi) = lambda1
        .iter()
        .filter(|v| v.is_finite())
        .fold((-LAMBDA_ZERO, LAMBDA_ZERO), |(a, b): (f64, f64), &v| {
            (a.min(v), b.max(v))
        });
    let mut files: Vec<String> = grid_figure(
        dir,
        "lyapunov.png",
        format!("largest Lyapunov exponent λ1 (1/time) — {subtitle}"),
        grid,
        lambda1,
        HeatScale::Diverging {
            label: "lambda1".into(),
            lo,
            hi,
        },
    )?
    .into_iter()
    .collect();
    let kinds: Vec<f64> = obs
        .iter()
        .map(|o| o.dynamics().map_or(f64::NAN, |d| d.code() as f64))
        .collect();
    files.extend(grid_figure(
        dir,
        "dynamics.png",
        format!("dynamics (period detector and λ1) — {subtitle}"),
        grid,
        kinds,
        HeatScale::Categories(&DYNAMICS_COLOURS),
    )?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::observe::{Flags, Regime};

    fn orbit(period: u32, x1_max: f64) -> Observables {
        Observables {
            duty: 0.5,
            stick_per_period: 1.0,
            cross_per_period: 0.0,
            period,
            regime: Regime::StickSlip,
            x1_min: -1.0,
            x1_max,
            x2_min: 9.0,
            x2_max: 10.0,
            x3_min: 8.0,
            x3_max: 10.0,
            flags: Flags::default(),
            lyapunov: None,
        }
    }

    #[test]
    fn attractors_are_told_by_period_and_extrema() {
        let mut diverged = orbit(0, 1.0);
        diverged.flags.diverged = true;
        let obs = [
            orbit(1, 1.0),
            orbit(1, 1.0 + 1e-4), // the same orbit, seen from another start
            orbit(2, 1.0),        // same box, another period
            orbit(1, 1.5),        // another box
            diverged,
            orbit(0, 3.0),
        ];
        let labels = attractor_labels(&obs, 1e-3, 3);
        use Attractor::*;
        assert_eq!(
            labels,
            [Label(0), Label(0), Label(1), Label(2), Diverged, Other]
        );
        // A looser tolerance merges the two boxes of period 1.
        assert_eq!(attractor_labels(&obs, 0.5, 8)[3], Label(0));
    }
}
