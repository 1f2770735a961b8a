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
use crate::io::plot::{err, png, Drawn, FONT};
use crate::study::setup::{self, Device, Ensemble};
use crate::study::summary::SpectrumSummary;
use plotters::coord::types::RangedCoordf64;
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
    let title = diagram_title(axis, &s.base, ensemble.model.backlash);
    draw(
        &work.join("bifurcation.png"),
        &title,
        axis,
        s.base.period(),
        &points,
        config.panels,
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
    mut job: Job,
    progress: &dyn Progress,
) -> Result<Vec<Point>> {
    let values = axis.values();
    let mut instances = Vec::with_capacity(values.len() * ics.len());
    let mut x0s = Vec::with_capacity(instances.capacity());
    for &v in &values {
        let mut p = base;
        p.set(&axis.name, v)?;
        for &x0 in ics {
            instances.push(p);
            x0s.push(x0);
        }
    }
    job.instances = instances;
    job.x0_each = Some(x0s);
    let out = backend.run_recorded(&job, progress)?;
    Ok(out
        .into_iter()
        .enumerate()
        .map(|(k, (observables, record))| Point {
            value: values[k / ics.len()],
            ic: k % ics.len(),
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
    RGBColor(20, 60, 160),
    RGBColor(220, 90, 20),
    RGBColor(30, 150, 60),
    RGBColor(170, 30, 140),
    RGBColor(120, 120, 20),
    RGBColor(20, 150, 170),
    RGBColor(200, 40, 40),
    RGBColor(90, 90, 90),
];

fn ic_colour(ic: usize) -> RGBColor {
    IC_COLOURS[ic % IC_COLOURS.len()]
}

/// What panels (c) and (d) show.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PanelChoice {
    /// The state component of the stroboscopic points (0, 1, 2 = x1, x2, x3).
    pub strobe_var: usize,
    /// The component of the Sigma-section points (0 = x1, 1 = x2).
    pub section_var: usize,
}

/// The four-panel figure: (a) stick phases, (b) duty, (c) stroboscopic
/// points, (d) the Sigma section; with the Lyapunov spectrum, (e) lambda1.
/// Returns whether it was drawn within its budget.
pub(crate) fn draw(
    path: &Path,
    title: &str,
    axis: &Axis,
    period: f64,
    points: &[Point],
    choice: PanelChoice,
) -> Result<bool, WriteError> {
    let names = ["x1", "x2", "x3"];
    let (x0, x1) = crate::io::plot::pad_range(axis.start, axis.end, 0.01);
    let xr = x0..x1;
    let ics = points.iter().map(|p| p.ic + 1).max().unwrap_or(1);
    let lyapunov = points.iter().any(|p| p.observables.lyapunov.is_some());
    let rows = 4 + lyapunov as usize;
    let (title, axis, points) = (title.to_string(), axis.clone(), points.to_vec());
    png(path, (1200, 315 * rows as u32), move |root| {
        let root = root.titled(&title, (FONT, 22)).map_err(err)?;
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
            ("(c) stroboscopic", strobe_range),
            ("(d) Sigma section", section_range),
            ("(e) largest Lyapunov exponent", lambda_range),
        ];
        let y_labels = [
            "phase (t mod T)".to_string(),
            "duty".to_string(),
            format!("{}(nT)", names[choice.strobe_var]),
            format!("{} on Sigma", names[choice.section_var]),
            "λ1 (1/time)".to_string(),
        ];
        let points = &points;
        for (k, (area, (caption, yr))) in panels.iter().zip(specs).enumerate() {
            let mut chart = ChartBuilder::on(area)
                .margin(10)
                .caption(caption, (FONT, 18))
                .x_label_area_size(40)
                .y_label_area_size(80)
                .build_cartesian_2d(xr.clone(), yr.0..yr.1)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc(axis.name.as_str())
                .y_desc(y_labels[k].as_str())
                .label_style((FONT, 15))
                .axis_desc_style((FONT, 16))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(err)?;
            match k {
                0 => stick_panel(&mut chart, points, period)?,
                1 => duty_panel(&mut chart, points, ics)?,
                2 => dots(&mut chart, points, |p| {
                    p.record
                        .strobe
                        .iter()
                        .map(|x| x[choice.strobe_var])
                        .collect()
                })?,
                3 => dots(&mut chart, points, |p| {
                    p.record
                        .sigma_hits
                        .iter()
                        .map(|h| h[choice.section_var])
                        .collect()
                })?,
                _ => lambda_panel(&mut chart, points, &xr)?,
            }
        }
        Ok(())
    })
}

/// One panel of the diagram, over the parameter axis.
type Panel<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Panel (a): each value's stick phases within the period, as vertical
/// segments (the whole period where the regime is permanent stick; a
/// phase that wraps around t = T in two pieces).
fn stick_panel<DB: DrawingBackend>(chart: &mut Panel<DB>, points: &[Point], period: f64) -> Drawn {
    let mut segments = Vec::new();
    for p in points {
        let c = ic_colour(p.ic);
        let mut segment = |a: f64, b: f64| {
            segments.push(PathElement::new(
                vec![(p.value, a), (p.value, b)],
                c.stroke_width(2),
            ))
        };
        if p.observables.regime == Regime::Stick {
            segment(0.0, period);
        }
        for s in &p.record.stick {
            let (a, b) = (s[0], s[1]);
            if b >= a {
                segment(a, b);
            } else {
                segment(a, period);
                segment(0.0, b);
            }
        }
    }
    chart.draw_series(segments).map_err(err)?;
    Ok(())
}

/// Panel (b): the duty along the axis, one colour per initial condition
/// (with a legend where there are several).
fn duty_panel<'a, DB: DrawingBackend + 'a>(
    chart: &mut Panel<'a, DB>,
    points: &[Point],
    ics: usize,
) -> Drawn {
    for ic in 0..ics {
        let c = ic_colour(ic);
        let series: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.ic == ic && p.observables.duty.is_finite())
            .map(|p| (p.value, p.observables.duty))
            .collect();
        let s = chart
            .draw_series(series.iter().map(|&q| Circle::new(q, 2, c.filled())))
            .map_err(err)?;
        if ics > 1 {
            s.label(format!("initial state {ic}"))
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, c.filled()));
        }
    }
    if ics > 1 {
        chart
            .configure_series_labels()
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// Panels (c) and (d): every value's `values` (its stroboscopic points or
/// its Sigma-section points) as dots above it.
fn dots<DB: DrawingBackend>(
    chart: &mut Panel<DB>,
    points: &[Point],
    values: impl Fn(&Point) -> Vec<f64>,
) -> Drawn {
    chart
        .draw_series(points.iter().flat_map(|p| {
            let c = ic_colour(p.ic);
            values(p)
                .into_iter()
                .map(move |v| Circle::new((p.value, v), 1, c.filled()))
        }))
        .map_err(err)?;
    Ok(())
}

/// Panel (e): lambda1 along the axis, with the zero line.
fn lambda_panel<DB: DrawingBackend>(
    chart: &mut Panel<DB>,
    points: &[Point],
    xr: &std::ops::Range<f64>,
) -> Drawn {
    chart
        .draw_series(LineSeries::new(
            [(xr.start, 0.0), (xr.end, 0.0)],
            BLACK.mix(0.5),
        ))
        .map_err(err)?;
    chart
        .draw_series(
            points
                .iter()
                .filter(|p| p.observables.exponent(0).is_finite())
                .map(|p| {
                    let q = (p.value, p.observables.exponent(0));
                    Circle::new(q, 2, ic_colour(p.ic).filled())
                }),
        )
        .map_err(err)?;
    Ok(())
}

/// The title naming the fixed parameters.
pub(crate) fn diagram_title(
    axis: &Axis,
    base: &Params,
    backlash: crate::core::model::Backlash,
) -> String {
    let fixed: Vec<String> = ["fs", "f0", "f1", "omega"]
        .iter()
        .filter(|n| **n != axis.name)
        .map(|n| format!("{n} = {}", base.get(n).unwrap_or(f64::NAN)))
        .collect();
    format!(
        "sliding bifurcation along {} — {} ({backlash} backlash)",
        axis.name,
        fixed.join(", ")
    )
}
