//! The paper's claims, each checked on a fresh computation: one function
//! per figure (Figs. 6–12 and the default map) computes what the figure
//! shows, draws it into the output folder, judges the paper's claim with a
//! stated rule and writes a section of index.md. `slidemap reproduce` is
//! `reproduce` plus the report.

use crate::core::grid::{Axis, Grid};
use crate::core::model::{Backlash, Params};
use crate::core::observe::{Horizon, Observables, Regime};
use crate::core::progress::Progress;
use crate::core::spectrum::{Dynamics, LAMBDA_ZERO};
use crate::ensemble::{Backend, Job, DEFAULT_EVENT_CAP, DEFAULT_STEPS_PER_PERIOD};
use crate::error::Result;
use crate::io::export::{num, prepare_out_dir, Table};
use crate::io::export::{write_bytes, VERSION};
use crate::io::output::{Command, OutDir, RunInfo};
use crate::io::style::FigureStyle;
use crate::reference::{Method, Run};
use crate::study::bifurcation::{compute, diagram_title, draw, write_csv, PanelChoice, Point};
use crate::study::boundary::{Boundary, Refiner};
use crate::study::map::{draw_maps, subtitle, Drawn};
use crate::study::setup::{run_instances, Device};
use crate::study::trace::draw_trace;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One figure's verdict on the paper's claim.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Verdict {
    pub figure: &'static str,
    pub agrees: bool,
}

/// What `reproduce` made: index.md's text, the verdicts in figure order
/// and the two located boundaries (stick onset along fs, stick vanishing
/// along f0).
#[derive(Debug, Clone, Serialize)]
pub struct Reproduction {
    #[serde(skip)]
    pub markdown: String,
    pub verdicts: Vec<Verdict>,
    pub onset: Option<Boundary>,
    pub vanish: Option<Boundary>,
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
fn trace_figure(dir: &Path, stem: &str, p: Params, style: &FigureStyle) -> Result<Observables> {
    let h = horizon(&p);
    let t_end = h.total_periods() as f64 * p.period();
    let run = Run {
        t_end,
        dt_out: Some(0.005),
        ..Run::new(p, Backlash::Cubic, [0.0; 3], h)
    };
    let record = run.integrate()?;
    draw_trace(&dir.join(stem), &run, &record, t_end, 5, style)?;
    Ok(record.observables)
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
        method: Method::Taylor,
        tol: 1e-6,
    }
    .refine(name, lo, hi)
}

/// What Figs. 6 and 7 show along fs, and whether it is the paper's claim.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FsTrend {
    pub agrees: bool,
    /// The first fs with stick, and the first with permanent stick.
    pub first_stick: Option<f64>,
    pub first_permanent: Option<f64>,
    /// Of the `steps` between neighbouring sticking points, how many keep
    /// the duty from falling.
    pub rising: usize,
    pub steps: usize,
}

/// The claim of Figs. 6 and 7 along fs: no stick at first, then stick
/// that grows (duty non-decreasing over 95 % of the sticking steps), then
/// permanent stick, with the onset confirmed by the reference.
pub(crate) fn figs_6_7_agree(points: &[Point], onset_found: bool) -> FsTrend {
    let first_stick = points
        .iter()
        .find(|p| p.observables.duty > 0.0)
        .map(|p| p.value);
    let first_permanent = points
        .iter()
        .find(|p| p.observables.regime == Regime::Stick)
        .map(|p| p.value);
    let sticking: Vec<&Point> = points.iter().filter(|p| p.observables.duty > 0.0).collect();
    let rising = sticking
        .windows(2)
        .filter(|w| w[1].observables.duty >= w[0].observables.duty - 1e-9)
        .count();
    let steps = sticking.len().saturating_sub(1);
    let grows = rising as f64 >= 0.95 * steps as f64;
    let no_stick_first = points.first().is_some_and(|p| p.observables.duty == 0.0);
    FsTrend {
        agrees: no_stick_first
            && first_stick.is_some()
            && first_permanent.is_some()
            && grows
            && onset_found,
        first_stick,
        first_permanent,
        rising,
        steps,
    }
}

/// The claim of Fig. 8: no stick with periodic crossings at the first fs,
/// then a duty that rises strictly with fs.
pub(crate) fn fig_8_agrees(obs: &[Observables]) -> bool {
    let no_stick_low = obs
        .first()
        .is_some_and(|o| o.duty == 0.0 && o.cross_per_period >= 1.0);
    no_stick_low && obs[1..].windows(2).all(|w| w[1].duty > w[0].duty)
}

/// The claim of Figs. 9 and 10 from the duty at f0 = 3, 3.5 and 4: the
/// sliding region shrinks then grows, and stick vanishes below f0 = 4.6.
pub(crate) fn figs_9_10_agree(duty: &[f64], vanish: Option<f64>) -> bool {
    duty[1] < duty[0] && duty[2] > duty[1] && vanish.is_some_and(|v| v < 4.6)
}

/// The claim of Fig. 12: stick at f0 = 4.52 and 4.531, none at 4.54, and
/// the vanishing located within 0.01 of the paper's 4.532.
pub(crate) fn fig_12_agrees(obs: &[Observables], vanish: Option<f64>) -> bool {
    obs[0].duty > 0.0
        && obs[1].duty > 0.0
        && obs[2].duty == 0.0
        && vanish.is_some_and(|v| (v - 4.532).abs() < 0.01)
}

/// The document being written and the verdicts so far.
struct Doc<'a> {
    backend: &'a dyn Backend,
    progress: &'a dyn Progress,
    dir: &'a Path,
    n1: usize,
    nmap: usize,
    figures: FigureStyle,
    md: String,
    verdicts: Vec<Verdict>,
}

impl Doc<'_> {
    /// The diagram along `name` from `start` to `end` around the paper's
    /// point (fs, f0) = (1.5, 3), written as `stem`.csv and the figure `stem`.
    fn diagram(&self, stem: &str, name: &str, start: f64, end: f64) -> Result<Vec<Point>> {
        let base = paper(1.5, 3.0);
        let axis = Axis {
            name: name.into(),
            start,
            end,
            count: self.n1,
        };
        let job = Job::new(
            vec![base],
            Backlash::Cubic,
            horizon(&base),
            DEFAULT_STEPS_PER_PERIOD,
        )?;
        let points = compute(self.backend, base, &axis, &[[0.0; 3]], job, self.progress)?;
        write_csv(&self.dir.join(format!("{stem}.csv")), name, &points)?;
        let (title, subtitle) = diagram_title(&axis, &base, Backlash::Cubic);
        draw(
            &self.dir.join(stem),
            (&title, &subtitle),
            &axis,
            base.period(),
            &points,
            PanelChoice {
                strobe_var: 0,
                section_var: 0,
            },
            &self.figures,
        )?;
        Ok(points)
    }

    /// The extension of the figures' format, for the index's links.
    fn ext(&self) -> &'static str {
        self.figures.format.extension()
    }

    fn verdict(&mut self, figure: &'static str, agrees: bool) -> &'static str {
        self.verdicts.push(Verdict { figure, agrees });
        if agrees {
            "**agrees**"
        } else {
            "**differs**"
        }
    }

    /// Figs. 6 and 7: the sliding bifurcation and duty along fs (f0 = 3).
    fn figs_6_7(&mut self) -> Result<Option<Boundary>> {
        const FIGURE: &str = "Figs. 6 and 7";
        let fs_points = self.diagram("fig6_7_fs", "fs", 0.0, 3.0)?;
        let onset = locate("fs", paper(1.5, 3.0), 1.2, 1.5)?;
        let FsTrend {
            agrees,
            first_stick,
            first_permanent,
            rising,
            steps,
        } = figs_6_7_agree(&fs_points, onset.is_some());
        let verdict = self.verdict(FIGURE, agrees);
        let ext = self.ext();
        let _ = writeln!(
        self.md,
        "## Figs. 6 and 7: sliding bifurcation and duty cycle against fs (f0 = 3)\n\n\
         ![sliding bifurcation along fs](fig6_7_fs.{ext})\n\n\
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
        steps,
        first_permanent.map_or("-".into(), |v| format!("{v:.3}")),
        verdict,
    );
        Ok(onset)
    }

    /// Fig. 8: time histories and K-functions along fs.
    fn fig_8(&mut self) -> Result<()> {
        const FIGURE: &str = "Fig. 8";
        // Fig. 8: time histories for fs = 1.2 .. 2.5.
        let mut fig8 = Vec::new();
        for fs in [1.2, 1.5, 1.8, 2.0, 2.5] {
            let stem = format!("fig8_fs_{fs}");
            let o = trace_figure(self.dir, &stem, paper(fs, 3.0), &self.figures)?;
            fig8.push((fs, o, format!("{stem}.{}", self.ext())));
        }
        let obs: Vec<Observables> = fig8.iter().map(|f| f.1).collect();
        let no_stick_low = obs[0].duty == 0.0 && obs[0].cross_per_period >= 1.0;
        let verdict = self.verdict(FIGURE, fig_8_agrees(&obs));
        let _ = writeln!(
            self.md,
            "## Fig. 8: time histories and K-functions, fs = 1.2, 1.5, 1.8, 2.0, 2.5 (f0 = 3)\n\n\
         Each figure shows the last five periods: x3 against the level v/Rl of Sigma, and K1, K2 \
         against zero, with the stick intervals shaded.\n"
        );
        for (fs, o, file) in &fig8 {
            let _ = writeln!(
            self.md,
            "![fs = {fs}]({file})\n\nfs = {fs}: {}, duty {:.4}, {:.2} crossings and {:.2} stick entries per period.\n",
            o.regime, o.duty, o.cross_per_period, o.stick_per_period
        );
        }
        let _ = writeln!(
        self.md,
        "Paper: at fs = 1.2 the flow crosses Sigma periodically without stick; as fs grows the sliding \
         region grows. Here: {} at fs = 1.2; the duty rises {} from fs = 1.5 to 2.5. {}\n",
        if no_stick_low { "no stick and periodic crossings" } else { "not so" },
        fig8[1..].iter().map(|f| format!("{:.3}", f.1.duty)).collect::<Vec<_>>().join(" → "),
        verdict
    );

        Ok(())
    }

    /// Figs. 9 and 10: the sliding bifurcation and duty along f0 (fs = 1.5).
    fn figs_9_10(&mut self) -> Result<Option<Boundary>> {
        const FIGURE: &str = "Figs. 9 and 10";
        let f0_points = self.diagram("fig9_10_f0", "f0", 2.0, 5.0)?;
        let d: Vec<f64> = [3.0, 3.5, 4.0, 4.5]
            .iter()
            .map(|&v| duty_near(&f0_points, v))
            .collect();
        let vanish = locate("f0", paper(1.5, 3.0), 4.4, 4.7)?;
        let verdict = self.verdict(
            FIGURE,
            figs_9_10_agree(&d, vanish.as_ref().map(|b| b.value)),
        );
        let ext = self.ext();
        let _ = writeln!(
        self.md,
        "## Figs. 9 and 10: sliding bifurcation and duty cycle against f0 (fs = 1.5)\n\n\
         ![sliding bifurcation along f0](fig9_10_f0.{ext})\n\n\
         Paper: the sliding region first shrinks as f0 grows, then grows, and at last disappears \
         through a grazing-sliding bifurcation. Here: duty {:.3} at f0 = 3, {:.3} at 3.5, {:.3} at 4 \
         and {:.3} at 4.5, and stick vanishes at f0 = {}. {}\n",
        d[0],
        d[1],
        d[2],
        d[3],
        vanish.as_ref().map_or("(not confirmed)".into(), |b| format!("{:.6} ({})", b.value, b.kind.name())),
        verdict
    );

        Ok(vanish)
    }

    /// Time histories along f0 under a heading, with a closing claim.
    fn along_f0(
        &mut self,
        title: &str,
        claim: &str,
        values: &[f64],
        fig: &str,
    ) -> Result<Vec<Observables>> {
        let _ = writeln!(self.md, "## {title}\n");
        let mut out = Vec::new();
        for &f0 in values {
            let stem = format!("{fig}_f0_{f0}");
            let o = trace_figure(self.dir, &stem, paper(1.5, f0), &self.figures)?;
            let file = format!("{stem}.{}", self.ext());
            let _ = writeln!(
                self.md,
                "![f0 = {f0}]({file})\n\nf0 = {f0}: {}, duty {:.4}.\n",
                o.regime, o.duty
            );
            out.push(o);
        }
        let _ = writeln!(self.md, "{claim}");
        Ok(out)
    }

    /// Fig. 11: time histories along f0.
    fn fig_11(&mut self) -> Result<()> {
        self.along_f0(
            "Fig. 11: time histories and K-functions, f0 = 3.5, 4, 4.5 (fs = 1.5)",
            "These are the three cases the paper uses to read the trend of Figs. 9 and 10.\n",
            &[3.5, 4.0, 4.5],
            "fig11",
        )?;
        Ok(())
    }

    /// Fig. 12: time histories across the grazing-sliding bifurcation.
    fn fig_12(&mut self, vanish: &Option<Boundary>) -> Result<()> {
        const FIGURE: &str = "Fig. 12";
        let fig12 = self.along_f0(
            "Fig. 12: time histories, f0 = 4.52, 4.531, 4.54 (fs = 1.5)",
            "",
            &[4.52, 4.531, 4.54],
            "fig12",
        )?;
        let verdict = self.verdict(
            FIGURE,
            fig_12_agrees(&fig12, vanish.as_ref().map(|b| b.value)),
        );
        let _ = writeln!(
        self.md,
        "Paper: the grazing-sliding bifurcation occurs at f0 = 4.532, after which the sliding region \
         disappears. Here: stick at 4.52 and 4.531, none at 4.54, and the reference locates the \
         vanishing of stick at f0 = {}, {} from the paper's value (we call within 0.01 agreement: \
         the paper reads its value off time histories). {}\n",
        vanish.as_ref().map_or("(not confirmed)".into(), |b| format!("{:.6} ({})", b.value, b.kind.name())),
        vanish.as_ref().map_or("-".into(), |b| format!("{:+.4}", b.value - 4.532)),
        verdict
    );

        Ok(())
    }

    /// The default map, drawn; its regime counts go into index.md.
    fn default_map(&mut self) -> Result<()> {
        let (x, y) = Axis::paper_plane(self.nmap);
        let grid = Grid::new(x, y, Params::default())?;
        let h = horizon(&Params::default());
        let mut template = Job::new(
            vec![Params::default()],
            Backlash::Cubic,
            h,
            DEFAULT_STEPS_PER_PERIOD,
        )?;
        template.event_cap = DEFAULT_EVENT_CAP;
        template.lyapunov = true;
        self.progress
            .begin("map", grid.len() as u64 * template.total_steps());
        let obs = run_instances(
            self.backend,
            &template,
            grid.len(),
            |k| grid.instance(k).2,
            &|_| [0.0; 3],
            Some(grid.x.count),
            self.progress,
        );
        self.progress.end();
        let obs = obs?;
        let map_dir = self.dir.join("map");
        prepare_out_dir(&map_dir)?;
        draw_maps(
            &map_dir,
            &grid,
            &Drawn::whole(obs.clone(), None),
            &subtitle(&grid, Backlash::Cubic),
            &self.figures,
        )?;
        let count = |r: Regime| obs.iter().filter(|o| o.regime == r).count();
        let ext = self.ext();
        let _ = writeln!(
            self.md,
            "## The default map: regime and duty over fs × f0\n\n\
         ![regime map](map/regime.{ext})\n\n![duty map](map/duty.{ext})\n\n\
         {n} × {n} instances: {} no contact, {} slip, {} stick-slip, {} stick. The paper's \
         two diagrams are the lines f0 = 3 and fs = 1.5 of this map.\n",
            count(Regime::NoContact),
            count(Regime::Slip),
            count(Regime::StickSlip),
            count(Regime::Stick),
            n = self.nmap
        );
        self.lyapunov_map(&grid, &obs);
        Ok(())
    }

    /// What the lambda1 map says about the instances without a period.
    fn lyapunov_map(&mut self, grid: &Grid, obs: &[Observables]) {
        let aperiodic: Vec<(Params, &Observables)> = obs
            .iter()
            .enumerate()
            .filter(|(_, o)| o.period == 0 && !o.flags.diverged)
            .map(|(k, o)| (grid.instance(k).2, o))
            .collect();
        let of = |d: Dynamics| {
            aperiodic
                .iter()
                .filter(|(_, o)| o.dynamics() == Some(d))
                .count()
        };
        let (chaotic, quasi, long) = (
            of(Dynamics::Chaotic),
            of(Dynamics::QuasiPeriodic),
            of(Dynamics::LongPeriod),
        );
        let span = |f: fn(&Params) -> f64| {
            aperiodic
                .iter()
                .map(|(p, _)| f(p))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                })
        };
        let (fs, f0) = (span(|p| p.fs), span(|p| p.f0));
        let top = aperiodic
            .iter()
            .map(|(_, o)| o.exponent(0))
            .fold(f64::NEG_INFINITY, f64::max);
        let verdict = if chaotic * 2 > aperiodic.len() {
            "Most of them have a positive largest exponent: they are chaotic, not orbits of a \
             longer period."
        } else {
            "Most of them do not have a positive largest exponent: they are long periods or \
             quasi-periodic motion rather than chaos."
        };
        let ext = self.ext();
        let _ = writeln!(
            self.md,
            "## The largest Lyapunov exponent over the same plane\n\n\
         ![lambda1 map](map/lyapunov.{ext})\n\n![dynamics map](map/dynamics.{ext})\n\n\
         The tangent basis goes through every crossing and stick entry with its saltation \
         matrix. Of the {} instances where the stroboscopic detector finds no period up to {}, \
         all with fs in [{:.3}, {:.3}] and f0 in [{:.3}, {:.3}], {chaotic} have \
         lambda1 > {LAMBDA_ZERO} (chaotic; the largest is {top:.3}), {quasi} have \
         |lambda1| <= {LAMBDA_ZERO} (quasi-periodic) and {long} have lambda1 < -{LAMBDA_ZERO} \
         (an attracting orbit of a longer period). {verdict}\n",
            aperiodic.len(),
            crate::core::observe::PERIOD_MAX,
            fs.0,
            fs.1,
            f0.0,
            f0.1,
        );
    }
}

/// What a reproduction is asked to do.
#[derive(Debug, Clone, Serialize)]
pub struct ReproduceConfig {
    /// Reduced resolution (61-point diagrams, a 48 x 48 map).
    pub quick: bool,
    #[serde(flatten)]
    pub device: Device,
    /// The figures' format and width.
    pub figures: FigureStyle,
    pub out: PathBuf,
}

impl Default for ReproduceConfig {
    fn default() -> Self {
        Self {
            quick: false,
            device: Device::default(),
            figures: FigureStyle::default(),
            out: PathBuf::from("out/reproduce"),
        }
    }
}

/// Regenerates every figure of the paper into `config.out` with index.md,
/// boundaries.csv and run.json, and judges each of the paper's claims.
pub fn run(config: &ReproduceConfig, progress: &dyn Progress) -> Result<Reproduction> {
    let out = OutDir::create(&config.out, Command::Reproduce)?;
    let work = out.path().to_path_buf();
    let backend = config.device.open(progress)?;
    let started = Instant::now();
    let done = reproduce(
        backend.as_ref(),
        &work,
        config.quick,
        &config.figures,
        progress,
    )?;
    write_bytes(&work.join("index.md"), done.markdown.as_bytes())?;
    let seconds = started.elapsed().as_secs_f64();
    RunInfo::on_backend(
        serde_json::json!({ "quick": config.quick }),
        backend.as_ref(),
        seconds,
    )
    .save(out, &done)?;
    Ok(done)
}

/// Regenerates every figure into `dir` and judges each of the paper's
/// claims; `quick` lowers the resolution (61-point diagrams, a 48 x 48 map).
pub(crate) fn reproduce(
    backend: &dyn Backend,
    dir: &Path,
    quick: bool,
    figures: &FigureStyle,
    progress: &dyn Progress,
) -> Result<Reproduction> {
    let n1 = if quick { 61 } else { 301 };
    let nmap = if quick { 48 } else { 256 };
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# The paper's figures, reproduced by slidemap {}\n\n\
         Parameters of eq. (21) unless named; transient 200 and window 100 (whole periods), \
         initial state (0, 0, 0), cubic backlash. Diagrams and the map: the {} ensemble backend at \
         {} steps per period; time histories and located boundaries: the f64 reference integrator.{}\n",
        VERSION,
        backend.label(),
        DEFAULT_STEPS_PER_PERIOD,
        if quick { " Reduced resolution (`--quick`)." } else { "" }
    );

    let mut doc = Doc {
        backend,
        progress,
        dir,
        n1,
        nmap,
        figures: *figures,
        md,
        verdicts: Vec::new(),
    };
    let onset = doc.figs_6_7()?;
    doc.fig_8()?;
    let vanish = doc.figs_9_10()?;
    doc.fig_11()?;
    doc.fig_12(&vanish)?;
    doc.default_map()?;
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
    Ok(Reproduction {
        markdown: doc.md,
        verdicts: doc.verdicts,
        onset,
        vanish,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::observe::Flags;

    fn obs(duty: f64, cross_per_period: f64) -> Observables {
        Observables {
            duty,
            stick_per_period: 0.0,
            cross_per_period,
            period: 1,
            regime: Regime::Slip,
            x1_min: 0.0,
            x1_max: 0.0,
            x2_min: 0.0,
            x2_max: 0.0,
            x3_min: 0.0,
            x3_max: 0.0,
            flags: Flags::default(),
            lyapunov: None,
        }
    }

    #[test]
    fn each_claim_can_fail() {
        let fig8 = |d: [f64; 5]| d.map(|d| obs(d, 2.0)).to_vec();
        assert!(fig_8_agrees(&fig8([0.0, 0.1, 0.5, 0.7, 1.0])));
        assert!(
            !fig_8_agrees(&fig8([0.0, 0.1, 0.5, 0.4, 1.0])),
            "duty falls"
        );
        assert!(
            !fig_8_agrees(&fig8([0.05, 0.1, 0.5, 0.7, 1.0])),
            "sticks at 1.2"
        );
        assert!(figs_9_10_agree(&[0.15, 0.1, 0.2], Some(4.53)));
        assert!(
            !figs_9_10_agree(&[0.15, 0.2, 0.3], Some(4.53)),
            "never shrinks"
        );
        assert!(
            !figs_9_10_agree(&[0.15, 0.1, 0.2], Some(4.7)),
            "vanishes late"
        );
        assert!(!figs_9_10_agree(&[0.15, 0.1, 0.2], None), "never located");
        let fig12 = |d: [f64; 3]| d.map(|d| obs(d, 1.0)).to_vec();
        assert!(fig_12_agrees(&fig12([0.01, 0.001, 0.0]), Some(4.535)));
        assert!(!fig_12_agrees(&fig12([0.01, 0.0, 0.0]), Some(4.535)));
        assert!(!fig_12_agrees(&fig12([0.01, 0.001, 0.0]), Some(4.55)));
    }
}
