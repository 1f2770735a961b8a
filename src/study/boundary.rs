//! Located bifurcation boundaries: where the regime changes along a
//! parameter (stick appears or vanishes, contact with Sigma begins, the
//! free phase closes). An ensemble sweep brackets each change and narrows
//! all brackets at once in batched rounds; the reference integrator then
//! confirms the two regimes on the two sides of each, bisects it to the
//! tolerance, and tells a continuous bifurcation (such as
//! grazing-sliding: the stick segment shrinks to nothing on an orbit that
//! moves continuously) from a sudden change of attractor (the orbit jumps).

use crate::core::grid::{Axis, Grid};
use crate::core::model::{Backlash, Params};
use crate::core::observe::{strobe_close, Horizon, Observables, Regime};
use crate::core::progress::Progress;
use crate::ensemble::{Backend, Job};
use crate::error::{Error, Result};
use crate::io::export::{num, Table};
use crate::io::output::{Command, OutDir, RunInfo};
use crate::io::plot::{Mark, Marked};
use crate::io::style::{tick, FigureStyle};
use crate::reference::{Method, Record, ReferenceError, Run, SolverConfig};
use crate::study::map::{draw_regime, subtitle};
use crate::study::setup::{self, Device, Ensemble, Setup};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What happens at a boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryKind {
    /// The stick segment shrinks to zero length while the orbit moves
    /// continuously (K1 or K2 becomes tangent at the segment).
    GrazingSliding,
    /// Without stick on either side, the orbit starts or stops touching
    /// Sigma (a grazing of the switching surface).
    GrazingContact,
    /// Between stick-slip and permanent stick, the free phase closes.
    FreePhaseCloses,
    /// The orbit itself jumps to another attractor across the boundary.
    AttractorChange,
}

impl BoundaryKind {
    pub fn name(self) -> &'static str {
        match self {
            BoundaryKind::GrazingSliding => "grazing_sliding",
            BoundaryKind::GrazingContact => "grazing_contact",
            BoundaryKind::FreePhaseCloses => "free_phase_closes",
            BoundaryKind::AttractorChange => "attractor_change",
        }
    }
}

/// One located boundary.
#[derive(Debug, Clone, Serialize)]
pub struct Boundary {
    pub param: String,
    /// The midpoint of the final bracket.
    pub value: f64,
    /// The final bracket and the reference's regime and duty at its ends.
    pub lo: f64,
    pub hi: f64,
    pub regime_lo: Regime,
    pub regime_hi: Regime,
    pub duty_lo: f64,
    pub duty_hi: f64,
    /// The shortest stick interval in the window, on the end that sticks
    /// more (infinite when neither sticks).
    pub shortest_stick: f64,
    /// Largest relative difference of the last stroboscopic samples across
    /// the bracket.
    pub orbit_jump: f64,
    pub kind: BoundaryKind,
    /// Reference runs spent on this boundary.
    pub reference_runs: usize,
}

/// Adjacent pairs of `values` where the regime changes.
/// Each comes low end first, with the regime seen there.
pub(crate) fn brackets(values: &[f64], obs: &[Observables]) -> Vec<(f64, f64, Regime)> {
    values
        .windows(2)
        .zip(obs.windows(2))
        .filter(|(_, o)| o[0].regime != o[1].regime)
        .map(|(v, o)| {
            if v[0] <= v[1] {
                (v[0], v[1], o[0].regime)
            } else {
                (v[1], v[0], o[1].regime)
            }
        })
        .collect()
}

/// Bisects brackets with the reference integrator.
#[derive(Debug, Clone, Serialize)]
pub struct Refiner {
    pub base: Params,
    pub backlash: Backlash,
    pub x0: [f64; 3],
    pub horizon: Horizon,
    pub rtol: f64,
    /// How the reference steps.
    pub method: Method,
    /// Bisect until the bracket is at most this wide.
    pub tol: f64,
}

/// Below this shortest stick (in periods) a vanishing stick counts as grazing.
const GRAZING_STICK: f64 = 0.02;
/// Below this relative orbit difference the orbit moves continuously.
const CONTINUOUS_ORBIT: f64 = 1e-2;

impl Refiner {
    /// One reference run with `name` set to `value`.
    pub(crate) fn evaluate(&self, name: &str, value: f64) -> Result<Record> {
        let mut params = self.base;
        params.set(name, value)?;
        let solver = SolverConfig::for_method(&params, self.rtol, self.rtol * 1e-2, self.method)?;
        let run = Run {
            solver,
            ..Run::new(params, self.backlash, self.x0, self.horizon)
        };
        run.integrate()
            .map_err(|source: ReferenceError| Error::ReferenceAt {
                at: format!("{name} = {value}"),
                source,
            })
    }

    /// Refines the bracket [a, b]; `None` if the reference sees the same
    /// regime at both ends.
    pub fn refine(&self, name: &str, a: f64, b: f64) -> Result<Option<Boundary>> {
        self.refine_within(name, (a, b), (a, b), None)
    }

    /// Refines a boundary that lies in `outer`, starting from the narrower
    /// bracket `inner` (which an ensemble has found). The reference runs
    /// both ends of `inner`; where it sees one regime on both, the boundary
    /// lies outside, and the bracket walks outward in doubling steps within
    /// `outer`, upward when that regime is `below` (the regime expected on
    /// the low side) and downward otherwise. Then it bisects to the
    /// tolerance. `None` if the walk reaches an end of `outer` first.
    pub(crate) fn refine_within(
        &self,
        name: &str,
        inner: (f64, f64),
        outer: (f64, f64),
        below: Option<Regime>,
    ) -> Result<Option<Boundary>> {
        let (a, b) = (outer.0.min(outer.1), outer.0.max(outer.1));
        let (mut lo, mut hi) = (inner.0.min(inner.1).max(a), inner.0.max(inner.1).min(b));
        let mut rec_lo = self.evaluate(name, lo)?;
        let mut rec_hi = self.evaluate(name, hi)?;
        let mut runs = 2;
        // A bracket of zero width still walks (by at least the tolerance).
        let mut step = (hi - lo)
            .max(self.tol)
            .max(f64::EPSILON * hi.abs().max(1.0));
        while rec_lo.observables.regime == rec_hi.observables.regime {
            let up = below.is_none_or(|r| r == rec_lo.observables.regime);
            step *= 2.0;
            if up && hi < b {
                let next = (hi + step).min(b);
                let rec = self.evaluate(name, next)?;
                (lo, rec_lo) = (hi, std::mem::replace(&mut rec_hi, rec));
                hi = next;
            } else if !up && lo > a {
                let next = (lo - step).max(a);
                let rec = self.evaluate(name, next)?;
                (hi, rec_hi) = (lo, std::mem::replace(&mut rec_lo, rec));
                lo = next;
            } else {
                return Ok(None);
            }
            runs += 1;
        }
        let regime_lo = rec_lo.observables.regime;
        while hi - lo > self.tol {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                // The bracket is as narrow as f64 can make it.
                break;
            }
            let rec = self.evaluate(name, mid)?;
            runs += 1;
            if rec.observables.regime == regime_lo {
                lo = mid;
                rec_lo = rec;
            } else {
                hi = mid;
                rec_hi = rec;
            }
        }
        let (ol, oh) = (rec_lo.observables, rec_hi.observables);
        // The side that sticks more carries the shrinking stick segment.
        let (rs, rn, stick_side) = if ol.duty >= oh.duty {
            (&rec_lo, &rec_hi, lo)
        } else {
            (&rec_hi, &rec_lo, hi)
        };
        let mut params = self.base;
        params.set(name, stick_side)?;
        let period = params.period();
        let t_w0 = self.horizon.transient_periods as f64 * period;
        let t_w1 = self.horizon.total_periods() as f64 * period;
        let shortest_stick = rs
            .stick_intervals(t_w1)
            .iter()
            .filter(|(s, _)| *s >= t_w0)
            .map(|(s, e)| e - s)
            .fold(f64::INFINITY, f64::min);
        let orbit_jump = match (rs.strobe.last(), rn.strobe.last()) {
            (Some(p), Some(q)) => (0..3)
                .map(|i| (p[i] - q[i]).abs() / (1.0 + q[i].abs()))
                .fold(0.0, f64::max),
            _ => f64::INFINITY,
        };
        let continuous = match (rs.strobe.last(), rn.strobe.last()) {
            (Some(&p), Some(&q)) => strobe_close(p, q) || orbit_jump < CONTINUOUS_ORBIT,
            _ => false,
        };
        let stick_either = ol.duty > 0.0 || oh.duty > 0.0;
        let stick_both = ol.duty > 0.0 && oh.duty > 0.0;
        let kind = if !continuous {
            BoundaryKind::AttractorChange
        } else if !stick_either {
            BoundaryKind::GrazingContact
        } else if stick_both {
            BoundaryKind::FreePhaseCloses
        } else if shortest_stick < GRAZING_STICK * period {
            BoundaryKind::GrazingSliding
        } else {
            BoundaryKind::AttractorChange
        };
        Ok(Some(Boundary {
            param: name.to_string(),
            value: 0.5 * (lo + hi),
            lo,
            hi,
            regime_lo,
            regime_hi: oh.regime,
            duty_lo: ol.duty,
            duty_hi: oh.duty,
            shortest_stick,
            orbit_jump,
            kind,
            reference_runs: runs,
        }))
    }

    /// Refines many brackets along `name` (see [`refine_batched`]);
    /// returns the located boundaries and the number of brackets the
    /// reference did not confirm.
    pub(crate) fn refine_all(
        &self,
        name: &str,
        brackets: &[(f64, f64, Regime)],
        ensemble: &Batch,
    ) -> Result<(Vec<Boundary>, usize)> {
        let open: Vec<Bracket> = brackets
            .iter()
            .map(|&(lo, hi, regime)| Bracket::new(name, self.base, lo, hi).knowing_low(regime))
            .collect();
        let found = refine_batched(open, ensemble, &|_| self.clone(), &|_| {})?;
        let unconfirmed = found.iter().filter(|b| b.is_none()).count();
        Ok((found.into_iter().flatten().collect(), unconfirmed))
    }
}

/// Runs the ensemble backend on a batch of instances (one job).
pub(crate) type Batch<'a> = dyn Fn(&[Params]) -> Result<Vec<Observables>> + 'a;

/// A regime change bracketed along one parameter, with the instance that
/// fixes the others.
#[derive(Debug, Clone)]
pub struct Bracket<'a> {
    pub name: &'a str,
    pub base: Params,
    /// Where the ensemble first saw the change (the grid's neighbours).
    pub outer: (f64, f64),
    /// The bracket the ensemble has narrowed it to.
    pub lo: f64,
    pub hi: f64,
    /// The ensemble's regime at `lo`, once known (from the sweep that
    /// found the bracket, or from the first round).
    pub regime_lo: Option<Regime>,
}

impl<'a> Bracket<'a> {
    pub fn new(name: &'a str, base: Params, lo: f64, hi: f64) -> Self {
        let (lo, hi) = (lo.min(hi), lo.max(hi));
        Self {
            name,
            base,
            outer: (lo, hi),
            lo,
            hi,
            regime_lo: None,
        }
    }

    /// The bracket, with the ensemble's regime at its low end already known.
    pub(crate) fn knowing_low(self, regime: Regime) -> Self {
        Self {
            regime_lo: Some(regime),
            ..self
        }
    }

    fn at(&self, value: f64) -> Params {
        let mut p = self.base;
        // The value lies between two valid ones, so it is valid too.
        let _ = p.set(self.name, value);
        p
    }
}

/// Most rounds of ensemble bisection (each halves every open bracket).
pub(crate) const ENSEMBLE_ROUNDS: usize = 60;

/// Refines brackets in batched rounds: one ensemble job gives the regime
/// at each bracket's low end where the caller does not know it, then each round runs the midpoints of all
/// open brackets as one ensemble job and halves each bracket, until each
/// is no wider than the refiner's tolerance. The reference then confirms both sides of each
/// final bracket, walks outward where it places the boundary elsewhere,
/// and bisects further where the tolerance asks for more than the
/// ensemble resolves (`Refiner::refine_within`). `progress` hears the
/// number of brackets once per confirmed one. `None` for a bracket the
/// reference does not confirm.
pub fn refine_batched(
    mut brackets: Vec<Bracket>,
    ensemble: &Batch,
    refiner: &(dyn Fn(Params) -> Refiner + Sync),
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Vec<Option<Boundary>>> {
    let tol: Vec<f64> = brackets.iter().map(|b| refiner(b.base).tol).collect();
    // The ensemble's regime at the low end of every bracket not known yet.
    let unknown: Vec<usize> = (0..brackets.len())
        .filter(|&i| brackets[i].regime_lo.is_none())
        .collect();
    if !unknown.is_empty() {
        let lows: Vec<Params> = unknown
            .iter()
            .map(|&i| brackets[i].at(brackets[i].lo))
            .collect();
        for (&i, o) in unknown.iter().zip(ensemble(&lows)?) {
            brackets[i].regime_lo = Some(o.regime);
        }
    }
    for _ in 0..ENSEMBLE_ROUNDS {
        let open: Vec<usize> = (0..brackets.len())
            .filter(|&i| {
                let b = &brackets[i];
                let mid = 0.5 * (b.lo + b.hi);
                b.hi - b.lo > tol[i] && mid > b.lo && mid < b.hi
            })
            .collect();
        if open.is_empty() {
            break;
        }
        let mids: Vec<Params> = open
            .iter()
            .map(|&i| brackets[i].at(0.5 * (brackets[i].lo + brackets[i].hi)))
            .collect();
        for (&i, o) in open.iter().zip(ensemble(&mids)?) {
            let b = &mut brackets[i];
            let mid = 0.5 * (b.lo + b.hi);
            if Some(o.regime) == b.regime_lo {
                b.lo = mid;
            } else {
                b.hi = mid;
            }
        }
    }
    let total = brackets.len() as u64;
    brackets
        .par_iter()
        .map(|b| {
            let r = refiner(b.base).refine_within(b.name, (b.lo, b.hi), b.outer, b.regime_lo);
            progress(total);
            r
        })
        .collect()
}

/// A boundary found on a map, refined along x within a row or along y
/// within a column; `x` and `y` are its place on the map.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct CurvePoint {
    pub x: f64,
    pub y: f64,
    pub boundary: Boundary,
}

/// The located points of a map's boundaries, kind by kind, each kind by
/// its own mark (the kinds a map has, in [`BoundaryKind`]'s order).
pub(crate) fn marked(curve: &[CurvePoint]) -> Vec<Marked> {
    use BoundaryKind::*;
    [
        (GrazingSliding, Mark::Dot),
        (GrazingContact, Mark::Ring),
        (FreePhaseCloses, Mark::Triangle),
        (AttractorChange, Mark::Cross),
    ]
    .into_iter()
    .filter_map(|(kind, mark)| {
        let points: Vec<(f64, f64)> = curve
            .iter()
            .filter(|c| c.boundary.kind == kind)
            .map(|c| (c.x, c.y))
            .collect();
        (!points.is_empty()).then(|| Marked {
            name: kind.name().replace('_', " "),
            mark,
            points,
        })
    })
    .collect()
}

/// The columns of boundary.csv.
pub(crate) const BOUNDARY_HEADER: [&str; 11] = [
    "param",
    "value",
    "lo",
    "hi",
    "regime_lo",
    "regime_hi",
    "kind",
    "duty_lo",
    "duty_hi",
    "shortest_stick",
    "orbit_jump",
];

/// One row of boundary.csv.
pub(crate) fn boundary_row(b: &Boundary) -> Vec<String> {
    vec![
        b.param.clone(),
        num(b.value),
        num(b.lo),
        num(b.hi),
        b.regime_lo.name().to_string(),
        b.regime_hi.name().to_string(),
        b.kind.name().to_string(),
        num(b.duty_lo),
        num(b.duty_hi),
        num(b.shortest_stick),
        num(b.orbit_jump),
    ]
}

/// Every regime boundary of a map: the brackets along x in each row and
/// along y in each column, from the instance that fixes the other
/// parameter, refined in batched ensemble rounds and then by the reference
/// ([`refine_batched`]). `progress` hears the total once per refined
/// bracket. Returns the confirmed points, the number of
/// brackets and how many the reference did not confirm.
pub(crate) fn map_boundaries(
    grid: &Grid,
    obs: &[Observables],
    ensemble: &Batch,
    refiner: &(dyn Fn(Params) -> Refiner + Sync),
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(Vec<CurvePoint>, usize, usize)> {
    let (xs, ys) = (grid.x.values(), grid.y.values());
    let (nx, ny) = (grid.x.count, grid.y.count);
    // Brackets along x in every row, and along y in every column: (the
    // refined parameter, the instance fixing the other, the bracket).
    let mut jobs: Vec<(&str, crate::core::model::Params, (f64, f64, Regime))> = Vec::new();
    for iy in 0..ny {
        let row: Vec<_> = (0..nx).map(|ix| obs[iy * nx + ix]).collect();
        let base = grid.instance(iy * nx).2;
        jobs.extend(
            brackets(&xs, &row)
                .into_iter()
                .map(|br| (grid.x.name.as_str(), base, br)),
        );
    }
    for ix in 0..nx {
        let col: Vec<_> = (0..ny).map(|iy| obs[iy * nx + ix]).collect();
        let base = grid.instance(ix).2;
        jobs.extend(
            brackets(&ys, &col)
                .into_iter()
                .map(|br| (grid.y.name.as_str(), base, br)),
        );
    }
    let brackets = jobs
        .iter()
        .map(|&(name, base, (lo, hi, regime))| Bracket::new(name, base, lo, hi).knowing_low(regime))
        .collect();
    let refined: Vec<Option<CurvePoint>> = refine_batched(brackets, ensemble, refiner, progress)?
        .into_iter()
        .zip(&jobs)
        .map(|(b, &(name, base, _))| {
            b.map(|boundary| {
                let mut p = base;
                let _ = p.set(name, boundary.value);
                CurvePoint {
                    x: p.get(&grid.x.name).unwrap_or(f64::NAN),
                    y: p.get(&grid.y.name).unwrap_or(f64::NAN),
                    boundary,
                }
            })
        })
        .collect();
    let unconfirmed = refined.iter().filter(|c| c.is_none()).count();
    let found = refined.len();
    Ok((refined.into_iter().flatten().collect(), found, unconfirmed))
}
/// Where a boundary search looks: along one parameter, or across a map.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Along {
    /// The parameter axis (its count: the ensemble points along it).
    Param(Axis),
    /// Every row and column of the `x` by `y` map.
    Map { x: Axis, y: Axis },
}

/// What a boundary search is asked to do.
#[derive(Debug, Clone, Serialize)]
pub struct BoundaryConfig {
    pub along: Along,
    /// Bracket width to bisect to (default 1e-6 along a parameter, 1e-4
    /// on a map).
    pub tol: Option<f64>,
    /// The reference integrator's relative tolerance, and how it steps.
    pub rtol: f64,
    pub reference: Method,
    #[serde(flatten)]
    pub ensemble: Ensemble,
    #[serde(flatten)]
    pub device: Device,
    /// The figure's format and width.
    pub figures: FigureStyle,
    pub out: PathBuf,
}

impl Default for BoundaryConfig {
    fn default() -> Self {
        Self {
            along: Along::Param(Axis {
                name: "fs".into(),
                start: 0.0,
                end: 3.0,
                count: 64,
            }),
            tol: None,
            rtol: 1e-10,
            reference: Method::Taylor,
            ensemble: Ensemble::default(),
            device: Device::default(),
            figures: FigureStyle::default(),
            out: PathBuf::from("out/boundary"),
        }
    }
}

/// What a boundary search found.
#[derive(Debug, Serialize)]
pub struct BoundaryReport {
    /// The refinement's settings.
    pub refiner: Refiner,
    pub brackets: usize,
    pub confirmed: usize,
    pub unconfirmed: usize,
    /// Along a parameter, every boundary; on a map they are in boundary.csv.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub boundaries: Vec<Boundary>,
    /// On a map, the reference runs that confirmed the boundaries.
    pub reference_runs: usize,
    pub seconds: f64,
    pub out: String,
}

/// Runs a boundary search: ensemble brackets, refined in batched rounds
/// and confirmed by the reference integrator; writes boundary.csv (and on
/// a map boundary.png) and run.json.
pub fn run(config: &BoundaryConfig, progress: &dyn Progress) -> Result<BoundaryReport> {
    let s = config.ensemble.setup()?;
    let (tol, grid) = config.checked(&s)?;
    let out = OutDir::create(&config.out, Command::Boundary)?;
    let backend = config.device.open(progress)?;
    let started = Instant::now();
    let mut template = config.ensemble.job(&s, vec![s.base])?;
    // The brackets come from the plain observables.
    template.lyapunov = false;
    let search = Search {
        config,
        setup: &s,
        tol,
        backend: backend.as_ref(),
        template,
        progress,
        work: out.path(),
    };
    let mut report = match (&config.along, grid) {
        (Along::Param(axis), _) => search.along(axis)?,
        (Along::Map { .. }, Some(grid)) => search.over_map(&grid)?,
        (Along::Map { .. }, None) => unreachable!("a map has its grid"),
    };
    report.seconds = started.elapsed().as_secs_f64();
    RunInfo::on_backend(config, backend.as_ref(), report.seconds).save(out, &report)?;
    Ok(report)
}

impl BoundaryConfig {
    /// The bracket width to refine to, and on a map its grid, once every
    /// setting is checked.
    fn checked(&self, s: &Setup) -> Result<(f64, Option<Grid>)> {
        if !(self.rtol.is_finite() && self.rtol > 0.0) {
            return Err(Error::setting(
                "rtol",
                self.rtol,
                "must be a finite number > 0",
            ));
        }
        let on_map = matches!(self.along, Along::Map { .. });
        let tol = self.tol.unwrap_or(if on_map { 1e-4 } else { 1e-6 });
        if !(tol.is_finite() && tol > 0.0) {
            return Err(Error::setting("tol", tol, "must be a finite number > 0"));
        }
        let grid = match &self.along {
            Along::Param(axis) => {
                setup::axis(axis, "param", &s.base)?;
                self.ensemble.model.not_swept(&[&axis.name])?;
                let results = std::mem::size_of::<Observables>();
                crate::core::size::results_fit("`param`", axis.count as u64, results)?;
                if axis.count < 2 {
                    return Err(Error::setting(
                        "param",
                        &axis.name,
                        "needs at least 2 points for a boundary",
                    ));
                }
                None
            }
            Along::Map { x, y } => {
                let grid = setup::grid(x, y, s.base)?;
                self.ensemble
                    .model
                    .not_swept(&[&grid.x.name, &grid.y.name])?;
                Some(grid)
            }
        };
        Ok((tol, grid))
    }

    /// The refinement around `base`, to `tol`.
    fn refiner(&self, s: &Setup, tol: f64, base: Params) -> Refiner {
        Refiner {
            base,
            backlash: self.ensemble.model.backlash,
            x0: self.ensemble.scheme.x0,
            horizon: s.horizon,
            rtol: self.rtol,
            method: self.reference,
            tol,
        }
    }
}

/// A boundary search under way: its settings, its backend and the job its
/// ensemble rounds copy.
struct Search<'a> {
    config: &'a BoundaryConfig,
    setup: &'a Setup,
    tol: f64,
    backend: &'a dyn Backend,
    template: Job,
    progress: &'a dyn Progress,
    /// The output's staging folder.
    work: &'a Path,
}

impl Search<'_> {
    /// One ensemble job of `count` instances (a grid's rows `width` wide).
    fn ensemble(
        &self,
        count: usize,
        instance: &dyn Fn(usize) -> Params,
        width: Option<usize>,
    ) -> Result<Vec<Observables>> {
        let steps = self.config.ensemble.steps(self.setup);
        self.progress.begin("ensemble", steps * count as u64);
        let x0 = self.config.ensemble.scheme.x0;
        let obs = setup::run_instances(
            self.backend,
            &self.template,
            count,
            instance,
            &|_| x0,
            width,
            self.progress,
        );
        self.progress.end();
        obs
    }

    /// One round of the batched refinement.
    fn batch(&self, instances: &[Params]) -> Result<Vec<Observables>> {
        self.ensemble(instances.len(), &|k| instances[k], None)
    }

    /// The boundaries along one parameter, in boundary.csv.
    fn along(&self, axis: &Axis) -> Result<BoundaryReport> {
        let base = self.setup.base;
        let values = axis.values();
        let instance = |k| {
            let mut p = base;
            let _ = p.set(&axis.name, values[k]);
            p
        };
        let obs = self.ensemble(values.len(), &instance, None)?;
        let found = brackets(&values, &obs);
        let refiner = self.config.refiner(self.setup, self.tol, base);
        let (boundaries, unconfirmed) =
            refiner.refine_all(&axis.name, &found, &|i| self.batch(i))?;
        let mut table = Table::create(&self.work.join("boundary.csv"), &BOUNDARY_HEADER)?;
        for b in &boundaries {
            table.row(boundary_row(b))?;
        }
        table.save()?;
        let reference_runs = boundaries.iter().map(|b| b.reference_runs).sum();
        Ok(self.report(
            refiner,
            found.len(),
            boundaries.len(),
            unconfirmed,
            boundaries,
            reference_runs,
        ))
    }

    /// The boundaries on a map, in boundary.csv and drawn over its regimes
    /// in boundary.png.
    fn over_map(&self, grid: &Grid) -> Result<BoundaryReport> {
        let obs = self.ensemble(grid.len(), &|k| grid.instance(k).2, Some(grid.x.count))?;
        let (config, s, tol) = (self.config, self.setup, self.tol);
        let refiner = |base| config.refiner(s, tol, base);
        self.progress.begin("refine", 0);
        let advance = |_| self.progress.advance(1);
        let found = map_boundaries(grid, &obs, &|i| self.batch(i), &refiner, &advance);
        self.progress.end();
        let (curve, brackets_found, unconfirmed) = found?;
        let mut header = vec![grid.x.name.as_str(), grid.y.name.as_str()];
        header.extend(BOUNDARY_HEADER);
        let mut table = Table::create(&self.work.join("boundary.csv"), &header)?;
        for c in &curve {
            let mut row = vec![num(c.x), num(c.y)];
            row.extend(boundary_row(&c.boundary));
            table.row(row)?;
        }
        table.save()?;
        draw_regime(
            &self.work.join("boundary"),
            grid,
            &obs,
            (
                "regime, with its located boundaries by kind",
                &format!(
                    "{}; each boundary refined to {} by the reference",
                    subtitle(grid, config.ensemble.model.backlash),
                    tick(tol)
                ),
            ),
            &marked(&curve),
            &config.figures,
        )?;
        let reference_runs = curve.iter().map(|c| c.boundary.reference_runs).sum();
        let refiner = refiner(s.base);
        Ok(self.report(
            refiner,
            brackets_found,
            curve.len(),
            unconfirmed,
            Vec::new(),
            reference_runs,
        ))
    }

    /// The report (its time is set when the search ends).
    fn report(
        &self,
        refiner: Refiner,
        brackets: usize,
        confirmed: usize,
        unconfirmed: usize,
        boundaries: Vec<Boundary>,
        reference_runs: usize,
    ) -> BoundaryReport {
        BoundaryReport {
            refiner,
            brackets,
            confirmed,
            unconfirmed,
            boundaries,
            reference_runs,
            seconds: 0.0,
            out: self.config.out.display().to_string(),
        }
    }
}
