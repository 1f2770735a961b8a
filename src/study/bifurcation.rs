//! The bifurcation study: a 1-D sliding bifurcation diagram, one ensemble
//! instance per parameter value (and per initial condition), with each
//! instance's record: stick phases, duty, stroboscopic points and
//! Sigma-section points. Written as a long-format CSV and drawn as four
//! stacked panels on one parameter axis (five with the Lyapunov spectrum:
//! lambda1 along the axis), with run.json.

use crate::core::grid::Axis;
use crate::core::model::Params;
use crate::core::observe::{Observables, Regime};
use crate::core::progress::Progress;
use crate::core::size;
use crate::ensemble::record::InstanceRecord;
use crate::ensemble::{Backend, Job, Precision};
use crate::error::{Error, Result};
use crate::io::export::{num, Table, WriteError};
use crate::io::output::{Command, OutDir, RunInfo};
use crate::io::plot::{axes, err, save, titles, Drawn, Figure, Raster, FONT};
use crate::io::style::{label, palette, symbol, unit, FigureStyle};
use crate::study::map::{attractor_labels, fixed_parameters, Attractor, ATTRACTOR_TOL};
use crate::study::setup::{self, Device, Ensemble};
use crate::study::summary::SpectrumSummary;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a diagram is asked to do. [`BifurcationConfig::default`] is the
/// paper's Figs. 6 and 7 (fs over [0, 3] at f0 = 3) into `out/bifurcation`.
#[derive(Debug, Clone, Serialize)]
pub struct BifurcationConfig {
    /// The parameter axis.
    pub param: Axis,
    /// Initial states per parameter value (deterministic).
    pub ics: usize,
    /// What the third and fourth panels show.
    pub panels: PanelChoice,
    #[serde(flatten)]
    pub ensemble: Ensemble,
    #[serde(flatten)]
    pub device: Device,
    /// The figure's format and width.
    pub figures: FigureStyle,
    pub out: PathBuf,
}

impl Default for BifurcationConfig {
    fn default() -> Self {
        Self {
            param: Axis {
                name: "fs".into(),
                start: 0.0,
                end: 3.0,
                count: 301,
            },
            ics: 1,
            panels: PanelChoice::default(),
            ensemble: Ensemble::default(),
            device: Device::default(),
            figures: FigureStyle::default(),
            out: PathBuf::from("out/bifurcation"),
        }
    }
}

/// What a diagram found.
#[derive(Debug, Serialize)]
pub struct BifurcationReport {
    pub instances: usize,
    pub values: usize,
    pub ics: usize,
    /// Instances that stick at some time in the window.
    pub sticking: usize,
    pub lyapunov: Option<SpectrumSummary>,
    pub backend: String,
    pub seconds: f64,
    pub out: String,
}

/// The diagram's configuration as run.json keeps it.
#[derive(Debug, Serialize)]
struct BifurcationRecord<'a> {
    axis: &'a Axis,
    base: Params,
    ics: Vec<[f64; 3]>,
    backlash: crate::core::model::Backlash,
    horizon: crate::core::observe::Horizon,
    steps_per_period: u32,
    lyapunov: bool,
    precision: Precision,
}

/// Runs a diagram: checks every setting and the output folder, runs every
/// instance with its record, then writes the table, the figure and
/// run.json.
pub fn run(config: &BifurcationConfig, progress: &dyn Progress) -> Result<BifurcationReport> {
    let ensemble = &config.ensemble;
    let s = ensemble.setup()?;
    let axis = &config.param;
    setup::axis(axis, "param", &s.base)?;
    ensemble.model.not_swept(&[&axis.name])?;
    if config.ics == 0 {
        return Err(Error::setting("ics", 0, "must be at least 1"));
    }
    if config.panels.strobe_var > 2 || config.panels.section_var > 1 {
        return Err(Error::Conflict(
            "the panels show x1, x2 or x3, and on Sigma x1 or x2".into(),
        ));
    }
    let count = size::instances("`param` by `ics`", &[axis.count, config.ics])?;
    // Each instance keeps its record too (about 1.2 KB in f64).
    size::results_fit("`param` by `ics`", count, 1280)?;
    let out = OutDir::create(&config.out, Command::Bifurcation)?;
    let work = out.path().to_path_buf();
    let backend = config.device.open(progress)?;
    let ics = initial_conditions(config.ics, ensemble.scheme.x0, &s.base);
    let started = Instant::now();
    let job = ensemble.job(&s, vec![s.base])?;
    progress.begin("bifurcation", count * ensemble.steps(&s));
    let points = compute(backend.as_ref(), s.base, axis, &ics, job, progress);
    progress.end();
    let points = points?;
    let seconds = started.elapsed().as_secs_f64();
    write_csv(&work.join("bifurcation.csv"), &axis.name, &points)?;
    let (title, subtitle) = diagram_title(axis, &s.base, ensemble.model.backlash);
    draw(
        &work.join("bifurcation"),
        (&title, &subtitle),
        axis,
        s.base.period(),
        &points,
        config.panels,
        &config.figures,
    )?;
    let obs: Vec<_> = points.iter().map(|p| p.observables).collect();
    let report = BifurcationReport {
        instances: points.len(),
        values: axis.count,
        ics: ics.len(),
        sticking: points.iter().filter(|p| p.observables.duty > 0.0).count(),
        lyapunov: SpectrumSummary::of(&obs),
        backend: backend.label(),
        seconds,
        out: config.out.display().to_string(),
    };
    let record = BifurcationRecord {
        axis,
        base: s.base,
        ics,
        backlash: ensemble.model.backlash,
        horizon: s.horizon,
        steps_per_period: ensemble.scheme.steps_per_period,
        lyapunov: ensemble.scheme.lyapunov,
        precision: config.device.precision,
    };
    RunInfo::on_backend(record, backend.as_ref(), seconds).save(out, &report)?;
    Ok(report)
}

/// One instance of a diagram: its parameter value and initial condition.
#[derive(Debug, Clone)]
pub(crate) struct Point {
    pub value: f64,
    pub ic: usize,
    pub observables: Observables,
    pub record: InstanceRecord,
}

/// `k` deterministic initial states: `base` first, then a Halton sequence
/// over x1 in [-2, 2] and x2, x3 in [0, 2 v/Rl], to reveal coexisting
/// attractors.
pub(crate) fn initial_conditions(k: usize, base: [f64; 3], params: &Params) -> Vec<[f64; 3]> {
    fn halton(mut i: usize, b: usize) -> f64 {
        let (mut f, mut r) = (1.0, 0.0);
        while i > 0 {
            f /= b as f64;
            r += f * (i % b) as f64;
            i /= b;
        }
        r
    }
    let top = 2.0 * params.sigma_speed().abs().max(1.0);
    (0..k)
        .map(|j| {
            if j == 0 {
                base
            } else {
                [
                    -2.0 + 4.0 * halton(j, 2),
                    top * halton(j, 3),
                    top * halton(j, 5),
                ]
            }
        })
        .collect()
}

/// Runs the diagram's instances: every value of `axis` times every initial state.
pub(crate) fn compute(
    backend: &dyn Backend,
    base: Params,
    axis: &Axis,
    ics: &[[f64; 3]],
    job: Job,
    progress: &dyn Progress,
) -> Result<Vec<Point>> {
    let mut points = Vec::with_capacity(axis.count * ics.len());
    for v in axis.values() {
        let mut p = base;
        p.set(&axis.name, v)?;
        points.extend(ics.iter().enumerate().map(|(ic, &x0)| (v, ic, p, x0)));
    }
    run_points(backend, &points, job, progress)
}

/// Runs one instance, with its record, for each (value, initial state's
/// place among its value's, parameters, initial state) of `points`: the
/// points of a diagram along any line of parameters or initial states.
pub(crate) fn run_points(
    backend: &dyn Backend,
    points: &[(f64, usize, Params, [f64; 3])],
    mut job: Job,
    progress: &dyn Progress,
) -> Result<Vec<Point>> {
    job.instances = points.iter().map(|p| p.2).collect();
    job.x0_each = Some(points.iter().map(|p| p.3).collect());
    let out = backend.run_recorded(&job, progress)?;
    Ok(out
        .into_iter()
        .zip(points)
        .map(|((observables, record), &(value, ic, _, _))| Point {
            value,
            ic,
            observables,
            record,
        })
        .collect())
}

/// The long-format CSV: one row per duty value, stick interval,
/// stroboscopic sample and Sigma hit.
pub(crate) fn write_csv(path: &Path, name: &str, points: &[Point]) -> Result<(), WriteError> {
    let mut t = Table::create(path, &[name, "ic", "kind", "a", "b", "c", "regime"])?;
    for p in points {
        let head = |kind: &str| vec![num(p.value), p.ic.to_string(), kind.to_string()];
        let regime = p.observables.regime.name().to_string();
        let mut row = head("duty");
        row.extend([
            num(p.observables.duty),
            String::new(),
            String::new(),
            regime.clone(),
        ]);
        t.row(row)?;
        for s in &p.record.stick {
            let mut row = head("stick_phase");
            row.extend([num(s[0]), num(s[1]), String::new(), regime.clone()]);
            t.row(row)?;
        }
        for x in &p.record.strobe {
            let mut row = head("strobe");
            row.extend([num(x[0]), num(x[1]), num(x[2]), regime.clone()]);
            t.row(row)?;
        }
        for h in &p.record.sigma_hits {
            let mut row = head("sigma_hit");
            row.extend([num(h[0]), num(h[1]), String::new(), regime.clone()]);
            t.row(row)?;
        }
        if p.observables.lyapunov.is_some() {
            let mut row = head("lyapunov");
            row.extend((0..3).map(|k| num(p.observables.exponent(k))));
            row.push(regime.clone());
            t.row(row)?;
        }
    }
    t.save()
}

/// Colours for up to eight initial conditions.
const IC_COLOURS: [RGBColor; 8] = [
    palette::BLUE,
    palette::ORANGE,
    palette::GREEN,
    palette::VERMILION,
    palette::PURPLE,
    palette::SKY_BLUE,
    palette::YELLOW,
    palette::BLACK,
];

fn ic_colour(ic: usize) -> RGBColor {
    IC_COLOURS[ic % IC_COLOURS.len()]
}

/// Where a point of a diagram with several initial states lands, among
/// the attractors its value's initial states reach (told apart as a basin
/// map tells them, by period and extrema).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Landing {
    /// Every initial state of its value lands on this one attractor.
    Shared,
    /// The k-th (from 0, in the order of the initial states) of several
    /// attractors that coexist at its value.
    Among(u32),
    /// It diverged, or its attractor is one more than can be labelled.
    Apart,
}

/// The colour of [`Landing::Shared`]; each of several attractors takes
/// one of the first [`AMONG`] initial-state colours (none of them black).
const SHARED_COLOUR: RGBColor = palette::BLACK;
const AMONG: usize = 6;

fn among_colour(k: usize) -> RGBColor {
    IC_COLOURS[k % AMONG]
}

/// Each point's landing, and whether it is the first point of its
/// attractor at its value: the one drawn, so that initial states that
/// land together are drawn once and none paints over another.
pub(crate) fn landings(points: &[Point]) -> Vec<(Landing, bool)> {
    let mut out = vec![(Landing::Apart, true); points.len()];
    let mut start = 0;
    while start < points.len() {
        let value = points[start].value;
        let end = (start..points.len())
            .find(|&k| points[k].value != value)
            .unwrap_or(points.len());
        let obs: Vec<Observables> = points[start..end].iter().map(|p| p.observables).collect();
        let labels = attractor_labels(&obs, ATTRACTOR_TOL, AMONG);
        let distinct = {
            let mut names: Vec<String> = labels.iter().map(Attractor::name).collect();
            names.sort();
            names.dedup();
            names.len()
        };
        let mut seen = Vec::new();
        for (i, a) in labels.iter().enumerate() {
            let first = !seen.contains(a);
            seen.push(*a);
            out[start + i] = match a {
                Attractor::Label(_) if distinct == 1 => (Landing::Shared, first),
                Attractor::Label(k) => (Landing::Among(*k), first),
                _ => (Landing::Apart, true),
            };
        }
        start = end;
    }
    out
}

/// The colour each point is drawn in, or `None` for a point that lands
/// where an earlier initial state of its value already did: with one
/// initial state its own colour; with several its [`Landing`]'s.
fn shades(points: &[Point], ics: usize) -> Vec<Option<RGBColor>> {
    if ics <= 1 {
        return points.iter().map(|p| Some(ic_colour(p.ic))).collect();
    }
    landings(points)
        .into_iter()
        .map(|(landing, first)| match landing {
            _ if !first => None,
            Landing::Shared => Some(SHARED_COLOUR),
            Landing::Among(k) => Some(among_colour(k as usize)),
            Landing::Apart => Some(palette::GREY),
        })
        .collect()
}

/// What panels (c) and (d) show.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PanelChoice {
    /// The state component of the stroboscopic points (0, 1, 2 = x1, x2, x3).
    pub strobe_var: usize,
    /// The component of the Sigma-section points (0 = x1, 1 = x2).
    pub section_var: usize,
}

/// The four-panel figure as `stem`: (a) stick phases, (b) duty, (c)
/// stroboscopic points, (d) the Σ section; with the Lyapunov spectrum, (e)
/// λ₁. Returns the file's name if it was drawn within its budget.
pub(crate) fn draw(
    stem: &Path,
    (title, subtitle): (&str, &str),
    axis: &Axis,
    period: f64,
    points: &[Point],
    choice: PanelChoice,
    style: &FigureStyle,
) -> Result<Option<String>, WriteError> {
    let figure = Diagram {
        title: title.to_string(),
        subtitle: subtitle.to_string(),
        axis: axis.clone(),
        period,
        points: points.to_vec(),
        choice,
    };
    save(stem, style, figure)
}

/// The bifurcation diagram's figure.
struct Diagram {
    title: String,
    subtitle: String,
    axis: Axis,
    period: f64,
    points: Vec<Point>,
    choice: PanelChoice,
}

impl Diagram {
    fn rows(&self) -> usize {
        4 + self.points.iter().any(|p| p.observables.lyapunov.is_some()) as usize
    }
}

impl Figure for Diagram {
    fn size(&self, style: &FigureStyle) -> (u32, u32) {
        let w = style.width_px;
        (
            w,
            style.pt(30.0) + (w as f64 * 0.27) as u32 * self.rows() as u32,
        )
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        style: &FigureStyle,
        _raster: &mut Raster,
    ) -> Drawn {
        let (axis, period, choice) = (&self.axis, self.period, self.choice);
        let names = ["x1", "x2", "x3"];
        let (x0, x1) = crate::io::plot::pad_range(axis.start, axis.end, 0.01);
        let xr = x0..x1;
        let ics = self.points.iter().map(|p| p.ic + 1).max().unwrap_or(1);
        let rows = self.rows();
        let points = &self.points;
        let mut root = titles(root, style, &self.title, &self.subtitle)?;
        let shades = shades(points, ics);
        if ics > 1 {
            let (legend, rest) = root.split_vertically(style.pt(12.0));
            let among = landings(points)
                .iter()
                .filter_map(|(l, _)| match l {
                    Landing::Among(k) => Some(*k as usize + 1),
                    _ => None,
                })
                .max()
                .unwrap_or(0);
            landing_legend(&legend, style, ics, among)?;
            root = rest;
        }
        let panels = root.split_evenly((rows, 1));
        let range_of = |vals: &mut dyn Iterator<Item = f64>| crate::io::plot::padded_range(vals);
        let strobe_range = range_of(
            &mut points
                .iter()
                .flat_map(|p| p.record.strobe.iter().map(|x| x[choice.strobe_var])),
        );
        let section_range = range_of(
            &mut points
                .iter()
                .flat_map(|p| p.record.sigma_hits.iter().map(|h| h[choice.section_var])),
        );
        let lambda_range = range_of(
            &mut points
                .iter()
                .map(|p| p.observables.exponent(0))
                .chain([0.0])
                .filter(|v| v.is_finite()),
        );
        let specs: [(&str, (f64, f64)); 5] = [
            ("(a) stick phase in [0, T)", (0.0, period)),
            ("(b) duty", (-0.02, 1.02)),
            ("(c) stroboscopic points", strobe_range),
            ("(d) the Σ section", section_range),
            ("(e) largest Lyapunov exponent", lambda_range),
        ];
        let y_labels = [
            "t mod T (s)".to_string(),
            "duty".to_string(),
            format!(
                "{}(nT){}",
                symbol(names[choice.strobe_var]),
                in_unit(names[choice.strobe_var])
            ),
            format!(
                "{} on Σ{}",
                symbol(names[choice.section_var]),
                in_unit(names[choice.section_var])
            ),
            label("lambda1"),
        ];
        for (k, (area, (caption, yr))) in panels.iter().zip(specs).enumerate() {
            // One shared x label, under the last panel.
            let last = k + 1 == rows;
            let mut chart = ChartBuilder::on(area)
                .margin(style.pt(3.0))
                .caption(caption, (FONT, style.pt(8.0)))
                .x_label_area_size(style.pt(if last { 22.0 } else { 10.0 }))
                .y_label_area_size(style.pt(30.0))
                .build_cartesian_2d(xr.clone(), yr.0..yr.1)
                .map_err(err)?;
            let x_label = label(&axis.name);
            let x_label = last.then_some(x_label.as_str());
            axes(&mut chart, style, (x_label, &y_labels[k]), (6, 4))?;
            let radius = style.pt(if k == 1 || k == 4 { 0.8 } else { 0.55 });
            match k {
                0 => {
                    let half = 0.5 * (axis.end - axis.start) / (axis.count.max(2) - 1) as f64;
                    stick_panel(&mut chart, points, &shades, (period, half.abs()))?
                }
                1 => dots(&mut chart, points, &shades, radius, |p| {
                    vec![p.observables.duty]
                })?,
                2 => dots(&mut chart, points, &shades, radius, |p| {
                    p.record
                        .strobe
                        .iter()
                        .map(|x| x[choice.strobe_var])
                        .collect()
                })?,
                3 => dots(&mut chart, points, &shades, radius, |p| {
                    p.record
                        .sigma_hits
                        .iter()
                        .map(|h| h[choice.section_var])
                        .collect()
                })?,
                _ => {
                    zero_line(&mut chart, &xr)?;
                    dots(&mut chart, points, &shades, radius, |p| {
                        vec![p.observables.exponent(0)]
                    })?
                }
            }
        }
        Ok(())
    }
}

/// One panel of the diagram, over the parameter axis.
type Panel<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Panel (a): each value's stick phases within the period, as a band
/// one value wide (the whole period where the regime is permanent stick; a
/// phase that wraps around t = T in two pieces), in each point's shade
/// ([`shades`]: initial states that land together are drawn once).
fn stick_panel<DB: DrawingBackend>(
    chart: &mut Panel<DB>,
    points: &[Point],
    shades: &[Option<RGBColor>],
    (period, half): (f64, f64),
) -> Drawn {
    let mut bands = Vec::new();
    for (p, shade) in points.iter().zip(shades) {
        let Some(c) = shade else { continue };
        let c = c.mix(1.0);
        let mut band = |a: f64, b: f64| {
            bands.push(Rectangle::new(
                [(p.value - half, a), (p.value + half, b)],
                c.filled(),
            ))
        };
        if p.observables.regime == Regime::Stick {
            band(0.0, period);
        }
        for s in &p.record.stick {
            let (a, b) = (s[0], s[1]);
            if b >= a {
                band(a, b);
            } else {
                band(a, period);
                band(0.0, b);
            }
        }
    }
    chart.draw_series(bands).map_err(err)?;
    Ok(())
}

/// Panels (b) to (e): a value per point (its duty, its λ₁) or several (its
/// stroboscopic or Σ-section points), as translucent dots above it in its
/// shade; a point whose attractor an earlier initial state drew is not
/// drawn again.
fn dots<DB: DrawingBackend>(
    chart: &mut Panel<DB>,
    points: &[Point],
    shades: &[Option<RGBColor>],
    radius: u32,
    values: impl Fn(&Point) -> Vec<f64>,
) -> Drawn {
    chart
        .draw_series(points.iter().zip(shades).flat_map(|(p, shade)| {
            let c = shade.unwrap_or(palette::GREY).mix(0.55);
            let values = if shade.is_some() {
                values(p)
            } else {
                Vec::new()
            };
            values
                .into_iter()
                .filter(|v| v.is_finite())
                .map(move |v| Circle::new((p.value, v), radius, c.filled()))
        }))
        .map_err(err)?;
    Ok(())
}

/// The legend of where the initial states land, one row under the
/// titles: one attractor that all `ics` reach, then each of the `among`
/// attractors that coexist where several do.
fn landing_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    style: &FigureStyle,
    ics: usize,
    among: usize,
) -> Drawn {
    let text = TextStyle::from((FONT, style.pt(8.0)).into_font());
    let r = style.pt(2.5) as i32;
    let mut x = style.pt(40.0) as i32;
    let mut entries = vec![(format!("all {ics} initial states agree"), SHARED_COLOUR)];
    for k in 0..among.min(AMONG) {
        let name = match k {
            0 => "coexisting: 1st".to_string(),
            1 => "2nd".to_string(),
            2 => "3rd".to_string(),
            k => format!("{}th", k + 1),
        };
        entries.push((name, among_colour(k)));
    }
    for (name, colour) in entries {
        area.draw(&Circle::new((x, r * 2), r as u32, colour.filled()))
            .map_err(err)?;
        area.draw(&Text::new(name.clone(), (x + 2 * r, r / 2), text.clone()))
            .map_err(err)?;
        x += 3 * r
            + area.estimate_text_size(&name, &text).map_err(err)?.0 as i32
            + style.pt(8.0) as i32;
    }
    Ok(())
}

/// The line at λ₁ = 0 of panel (e).
fn zero_line<DB: DrawingBackend>(chart: &mut Panel<DB>, xr: &std::ops::Range<f64>) -> Drawn {
    chart
        .draw_series(LineSeries::new(
            [(xr.start, 0.0), (xr.end, 0.0)],
            BLACK.mix(0.5),
        ))
        .map_err(err)?;
    Ok(())
}

/// " (unit)" of a state component, for a label.
fn in_unit(name: &str) -> String {
    unit(name).map_or(String::new(), |u| format!(" ({u})"))
}

/// The title and subtitle: the swept parameter, and the fixed ones.
pub(crate) fn diagram_title(
    axis: &Axis,
    base: &Params,
    backlash: crate::core::model::Backlash,
) -> (String, String) {
    (
        format!("sliding bifurcation along {}", symbol(&axis.name)),
        fixed_parameters(base, &[&axis.name], backlash),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point at `value` of initial state `ic`, on the orbit of `period`
    /// whose x1 peaks at `x1_max`.
    fn point(value: f64, ic: usize, period: u32, x1_max: f64) -> Point {
        Point {
            value,
            ic,
            observables: crate::study::map::orbit(period, x1_max),
            record: InstanceRecord::default(),
        }
    }

    /// Where every initial state of a value agrees, its points are one
    /// attractor, drawn once; where they split, each attractor has its own
    /// colour, drawn once, so that "all agree" and "only one lands here"
    /// differ on the page.
    #[test]
    fn initial_states_are_coloured_by_where_they_land() {
        let points = [
            point(1.0, 0, 1, 1.0),
            point(1.0, 1, 1, 1.0 + 1e-4),
            point(1.0, 2, 1, 1.0),
            point(2.0, 0, 1, 1.0),
            point(2.0, 1, 2, 1.0),
            point(2.0, 2, 1, 1.0),
        ];
        use Landing::*;
        assert_eq!(
            landings(&points),
            [
                (Shared, true),
                (Shared, false),
                (Shared, false),
                (Among(0), true),
                (Among(1), true),
                (Among(0), false),
            ]
        );
        let drawn = shades(&points, 3);
        assert_eq!(drawn[0], Some(SHARED_COLOUR));
        assert_eq!(drawn[1..3], [None, None]);
        assert_eq!(
            drawn[3..],
            [Some(among_colour(0)), Some(among_colour(1)), None]
        );
        assert!((0..AMONG).all(|k| among_colour(k) != SHARED_COLOUR));
        // One initial state: every point drawn, in its initial state's colour.
        let single = shades(&points[..1], 1);
        assert_eq!(single, [Some(ic_colour(0))]);
    }
}
