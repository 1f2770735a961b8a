//! `slidemap reproduce`: regenerates every figure of the paper (Figs. 6–12)
//! and the default map into one folder, locates the two boundaries the
//! paper reads off by eye, and writes an index.md that shows each figure
//! with what it shows and how it compares with the paper's claim.

use super::bifurcation::diagram_title;
use super::sweep::draw_maps;
use super::trace::draw_trace;
use super::{BackendArgs, OutputArgs};
use crate::bifurcation::{compute, draw, write_csv, PanelChoice, Point};
use crate::boundary::{Boundary, Refiner};
use crate::ensemble::{Backend, Job, DEFAULT_EVENT_CAP, DEFAULT_STEPS_PER_PERIOD};
use crate::export::{num, prepare_out_dir, write_bytes, RunInfo, Table};
use crate::model::{Backlash, Params};
use crate::observe::{Horizon, Observables, Regime};
use crate::reference::Run;
use crate::sweep::{progress_bar, run_instances, Axis, Grid};
use anyhow::{Context, Result};
use clap::Args;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

#[derive(Debug, Clone, Args)]
pub struct ReproduceArgs {
    /// Reduced resolution (61-point diagrams, a 48 x 48 map), for CI.
    #[arg(long)]
    pub quick: bool,
    #[command(flatten)]
    pub device: BackendArgs,
    #[command(flatten)]
    pub output: OutputArgs,
}

fn verdict(ok: bool) -> &'static str {
    if ok {
        "**agrees**"
    } else {
        "**differs**"
    }
}

/// The transient and window of every figure: the defaults, 200 and 100.
fn horizon(p: &Params) -> Horizon {
    Horizon::from_times(200.0, 100.0, p.period())
}

fn paper(fs: f64, f0: f64) -> Params {
    Params {
        fs,
        f0,
        ..Params::default()
    }
}

/// A reference trace figure; returns its observables.
fn trace_figure(dir: &Path, file: &str, p: Params) -> Result<Observables> {
    let h = horizon(&p);
    let t_end = h.total_periods() as f64 * p.period();
    let run = Run {
        params: p,
        backlash: Backlash::Cubic,
        x0: [0.0; 3],
        solver: Run::paper_solver(&p),
        horizon: h,
        t_end,
        dt_out: Some(0.005),
    };
    let record = run
        .integrate()
        .with_context(|| format!("trace for {file}"))?;
    draw_trace(&dir.join(file), &run, &record, t_end, 5)?;
    Ok(record.observables)
}

/// A bifurcation diagram along `axis` around `base`.
fn diagram(
    backend: &dyn Backend,
    dir: &Path,
    stem: &str,
    base: Params,
    axis: &Axis,
) -> Result<Vec<Point>> {
    let job = Job::new(
        vec![base],
        Backlash::Cubic,
        horizon(&base),
        DEFAULT_STEPS_PER_PERIOD,
    )?;
    let points = compute(backend, base, axis, &[[0.0; 3]], job)?;
    write_csv(&dir.join(format!("{stem}.csv")), &axis.name, &points)?;
    draw(
        &dir.join(format!("{stem}.png")),
        &diagram_title(axis, &base, Backlash::Cubic),
        axis,
        base.period(),
        &points,
        PanelChoice {
            strobe_var: 0,
            section_var: 0,
        },
    )?;
    Ok(points)
}

/// The duty of the diagram point nearest `v`.
fn duty_near(points: &[Point], v: f64) -> f64 {
    points
        .iter()
        .min_by(|a, b| (a.value - v).abs().total_cmp(&(b.value - v).abs()))
        .map_or(f64::NAN, |p| p.observables.duty)
}

fn locate(name: &str, base: Params, lo: f64, hi: f64) -> Result<Option<Boundary>> {
    Refiner {
        base,
        backlash: Backlash::Cubic,
        x0: [0.0; 3],
        horizon: horizon(&base),
        rtol: 1e-10,
        tol: 1e-6,
    }
    .refine(name, lo, hi)
}

pub fn run(a: ReproduceArgs) -> Result<()> {
    let dir = a.output.dir("out/reproduce");
    prepare_out_dir(&dir)?;
    let backend = a.device.open()?;
    let started = Instant::now();
    let n1 = if a.quick { 61 } else { 301 };
    let nmap = if a.quick { 48 } else { 256 };
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# The paper's figures, reproduced by slidemap {}\n\n\
         Parameters of eq. (21) unless named; transient 200 and window 100 (whole periods), \
         initial state (0, 0, 0), cubic backlash. Diagrams and the map: the {} ensemble backend at \
         {} steps per period; time histories and located boundaries: the f64 reference integrator.{}\n",
        crate::export::VERSION,
        backend.label(),
        DEFAULT_STEPS_PER_PERIOD,
        if a.quick { " Reduced resolution (`--quick`)." } else { "" }
    );

    // Figs. 6 and 7: against fs at f0 = 3.
    let fs_axis = Axis {
        name: "fs".into(),
        start: 0.0,
        end: 3.0,
        count: n1,
    };
    let fs_points = diagram(
        backend.as_ref(),
        &dir,
        "fig6_7_fs",
        paper(1.5, 3.0),
        &fs_axis,
    )?;
    let onset = locate("fs", paper(1.5, 3.0), 1.2, 1.5)?;
    let first_stick = fs_points
        .iter()
        .find(|p| p.observables.duty > 0.0)
        .map(|p| p.value);
    let first_permanent = fs_points
        .iter()
        .find(|p| p.observables.regime == Regime::Stick)
        .map(|p| p.value);
    let sticking: Vec<&Point> = fs_points
        .iter()
        .filter(|p| p.observables.duty > 0.0)
        .collect();
    let rising = sticking
        .windows(2)
        .filter(|w| w[1].observables.duty >= w[0].observables.duty - 1e-9)
        .count();
    let grows = rising as f64 >= 0.95 * sticking.len().saturating_sub(1) as f64;
    let _ = writeln!(
        md,
        "## Figs. 6 and 7: sliding bifurcation and duty cycle against fs (f0 = 3)\n\n\
         ![sliding bifurcation along fs](fig6_7_fs.png)\n\n\
         Panel (a) is the sliding time bifurcation diagram (Fig. 6): for each fs, the phases within \
         the forcing period at which the flow sticks. Panel (b) is the duty cycle (Fig. 7). Panels (c) \
         and (d) add the stroboscopic x1(nT) and the Sigma section (x1 at each arrival on Sigma).\n\n\
         Paper: no stick for small fs; as fs grows a sliding bifurcation occurs and the sliding region \
         grows; for large enough fs the flow stays on Sigma. Here: no stick below fs = {} \
         (the reference locates the stick onset at fs = {}), the duty grows with fs over {} of {} \
         steps, and permanent stick from fs = {}. {}\n",
        first_stick.map_or("-".into(), |v| format!("{v:.3}")),
        onset.as_ref().map_or("(not confirmed)".into(), |b| format!("{:.6} ({})", b.value, b.kind.name())),
        rising,
        sticking.len().saturating_sub(1),
        first_permanent.map_or("-".into(), |v| format!("{v:.3}")),
        verdict(first_stick.is_some() && first_permanent.is_some() && grows && onset.is_some()),
    );

    // Fig. 8: time histories for fs = 1.2 .. 2.5.
    let mut fig8 = Vec::new();
    for fs in [1.2, 1.5, 1.8, 2.0, 2.5] {
        let file = format!("fig8_fs_{fs}.png");
        fig8.push((fs, trace_figure(&dir, &file, paper(fs, 3.0))?, file));
    }
    let no_stick_low = fig8[0].1.duty == 0.0 && fig8[0].1.cross_per_period >= 1.0;
    let duty_grows = fig8[1..].windows(2).all(|w| w[1].1.duty > w[0].1.duty);
    let _ = writeln!(
        md,
        "## Fig. 8: time histories and K-functions, fs = 1.2, 1.5, 1.8, 2.0, 2.5 (f0 = 3)\n\n\
         Each figure shows the last five periods: x3 against the level v/Rl of Sigma, and K1, K2 \
         against zero, with the stick intervals shaded.\n"
    );
    for (fs, o, file) in &fig8 {
        let _ = writeln!(
            md,
            "![fs = {fs}]({file})\n\nfs = {fs}: {}, duty {:.4}, {:.2} crossings and {:.2} stick entries per period.\n",
            o.regime, o.duty, o.cross_per_period, o.stick_per_period
        );
    }
    let _ = writeln!(
        md,
        "Paper: at fs = 1.2 the flow crosses Sigma periodically without stick; as fs grows the sliding \
         region grows. Here: {} at fs = 1.2; the duty rises {} from fs = 1.5 to 2.5. {}\n",
        if no_stick_low { "no stick and periodic crossings" } else { "not so" },
        fig8[1..].iter().map(|f| format!("{:.3}", f.1.duty)).collect::<Vec<_>>().join(" → "),
        verdict(no_stick_low && duty_grows)
    );

    // Figs. 9 and 10: against f0 at fs = 1.5.
    let f0_axis = Axis {
        name: "f0".into(),
        start: 2.0,
        end: 5.0,
        count: n1,
    };
    let f0_points = diagram(
        backend.as_ref(),
        &dir,
        "fig9_10_f0",
        paper(1.5, 3.0),
        &f0_axis,
    )?;
    let d: Vec<f64> = [3.0, 3.5, 4.0, 4.5]
        .iter()
        .map(|&v| duty_near(&f0_points, v))
        .collect();
    let vanish = locate("f0", paper(1.5, 3.0), 4.4, 4.7)?;
    let shape = d[1] < d[0] && d[2] > d[1] && vanish.as_ref().is_some_and(|b| b.value < 4.6);
    let _ = writeln!(
        md,
        "## Figs. 9 and 10: sliding bifurcation and duty cycle against f0 (fs = 1.5)\n\n\
         ![sliding bifurcation along f0](fig9_10_f0.png)\n\n\
         Paper: the sliding region first shrinks as f0 grows, then grows, and at last disappears \
         through a grazing-sliding bifurcation. Here: duty {:.3} at f0 = 3, {:.3} at 3.5, {:.3} at 4 \
         and {:.3} at 4.5, and stick vanishes at f0 = {}. {}\n",
        d[0],
        d[1],
        d[2],
        d[3],
        vanish.as_ref().map_or("(not confirmed)".into(), |b| format!("{:.6} ({})", b.value, b.kind.name())),
        verdict(shape)
    );

    // Figs. 11 and 12: time histories along f0.
    let along_f0 = |title: &str,
                    claim: &str,
                    values: &[f64],
                    fig: &str,
                    md: &mut String|
     -> Result<Vec<Observables>> {
        let _ = writeln!(md, "## {title}\n");
        let mut out = Vec::new();
        for &f0 in values {
            let file = format!("{fig}_f0_{f0}.png");
            let o = trace_figure(&dir, &file, paper(1.5, f0))?;
            let _ = writeln!(
                md,
                "![f0 = {f0}]({file})\n\nf0 = {f0}: {}, duty {:.4}.\n",
                o.regime, o.duty
            );
            out.push(o);
        }
        let _ = writeln!(md, "{claim}");
        Ok(out)
    };
    along_f0(
        "Fig. 11: time histories and K-functions, f0 = 3.5, 4, 4.5 (fs = 1.5)",
        "These are the three cases the paper uses to read the trend of Figs. 9 and 10.\n",
        &[3.5, 4.0, 4.5],
        "fig11",
        &mut md,
    )?;
    let fig12 = along_f0(
        "Fig. 12: time histories, f0 = 4.52, 4.531, 4.54 (fs = 1.5)",
        "",
        &[4.52, 4.531, 4.54],
        "fig12",
        &mut md,
    )?;
    let fig12_ok = fig12[0].duty > 0.0 && fig12[1].duty > 0.0 && fig12[2].duty == 0.0;
    let _ = writeln!(
        md,
        "Paper: the grazing-sliding bifurcation occurs at f0 = 4.532, after which the sliding region \
         disappears. Here: stick at 4.52 and 4.531, none at 4.54, and the reference locates the \
         vanishing of stick at f0 = {}, {} from the paper's value (we call within 0.01 agreement: \
         the paper reads its value off time histories). {}\n",
        vanish.as_ref().map_or("(not confirmed)".into(), |b| format!("{:.6} ({})", b.value, b.kind.name())),
        vanish.as_ref().map_or("-".into(), |b| format!("{:+.4}", b.value - 4.532)),
        verdict(fig12_ok && vanish.as_ref().is_some_and(|b| (b.value - 4.532).abs() < 0.01))
    );

    // The default map.
    let grid = Grid::parse(
        &format!("fs=0:3:{nmap}"),
        &format!("f0=2:5:{nmap}"),
        Params::default(),
    )?;
    let h = horizon(&Params::default());
    let pb = progress_bar(
        grid.len() as u64 * h.total_periods() as u64 * DEFAULT_STEPS_PER_PERIOD as u64,
        "map",
    );
    let obs = run_instances(
        backend.as_ref(),
        grid.len(),
        |k| grid.instance(k).2,
        [0.0; 3],
        Backlash::Cubic,
        h,
        DEFAULT_STEPS_PER_PERIOD,
        DEFAULT_EVENT_CAP,
        &pb,
    )?;
    pb.finish_and_clear();
    let map_dir = dir.join("map");
    prepare_out_dir(&map_dir)?;
    draw_maps(
        &map_dir,
        &grid,
        &obs,
        "f1 = 1.5, omega = 10 (cubic backlash)",
    )?;
    let count = |r: Regime| obs.iter().filter(|o| o.regime == r).count();
    let _ = writeln!(
        md,
        "## The default map: regime and duty over fs × f0\n\n\
         ![regime map](map/regime.png)\n\n![duty map](map/duty.png)\n\n\
         {nmap} × {nmap} instances: {} no contact, {} slip, {} stick-slip, {} stick. The paper's \
         two diagrams are the lines f0 = 3 and fs = 1.5 of this map.\n",
        count(Regime::NoContact),
        count(Regime::Slip),
        count(Regime::StickSlip),
        count(Regime::Stick)
    );

    let mut table = Table::create(
        &dir.join("boundaries.csv"),
        &[
            "param",
            "value",
            "kind",
            "lo",
            "hi",
            "regime_lo",
            "regime_hi",
            "paper",
        ],
    )?;
    for (b, paper_value) in [(&onset, "-"), (&vanish, "4.532")] {
        if let Some(b) = b {
            table.row([
                b.param.clone(),
                num(b.value),
                b.kind.name().to_string(),
                num(b.lo),
                num(b.hi),
                b.regime_lo.name().to_string(),
                b.regime_hi.name().to_string(),
                paper_value.to_string(),
            ])?;
        }
    }
    table.save()?;
    write_bytes(&dir.join("index.md"), md.as_bytes())?;
    let seconds = started.elapsed().as_secs_f64();
    RunInfo::on_backend(
        "reproduce",
        serde_json::json!({ "quick": a.quick, "diagram_points": n1, "map": nmap }),
        backend.as_ref(),
        seconds,
    )
    .save(&dir)?;
    println!(
        "reproduced the paper's figures in {:.1} s; see {}",
        seconds,
        dir.join("index.md").display()
    );
    Ok(())
}
