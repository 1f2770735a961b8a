//! Located bifurcation boundaries: where the regime changes along a
//! parameter (stick appears or vanishes, contact with Sigma begins, the
//! free phase closes). An ensemble sweep brackets each change; the reference
//! integrator then bisects the bracket to a tolerance, confirms the two
//! regimes on its two sides, and tells a continuous bifurcation (such as
//! grazing-sliding: the stick segment shrinks to nothing on an orbit that
//! moves continuously) from a sudden change of attractor (the orbit jumps).

use crate::export::num;
use crate::model::{Backlash, Params};
use crate::observe::{strobe_close, Horizon, Observables, Regime};
use crate::reference::{Record, ReferenceError, Run, SolverConfig};
use crate::sweep::Grid;
use anyhow::{Context, Result};
use rayon::prelude::*;
use serde::Serialize;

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
pub fn brackets(values: &[f64], obs: &[Observables]) -> Vec<(f64, f64)> {
    values
        .windows(2)
        .zip(obs.windows(2))
        .filter(|(_, o)| o[0].regime != o[1].regime)
        .map(|(v, _)| (v[0], v[1]))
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
    /// Bisect until the bracket is at most this wide.
    pub tol: f64,
}

/// Below this shortest stick (in periods) a vanishing stick counts as grazing.
const GRAZING_STICK: f64 = 0.02;
/// Below this relative orbit difference the orbit moves continuously.
const CONTINUOUS_ORBIT: f64 = 1e-2;

impl Refiner {
    /// One reference run with `name` set to `value`.
    pub fn evaluate(&self, name: &str, value: f64) -> Result<Record> {
        let mut params = self.base;
        params.set(name, value)?;
        let solver = SolverConfig::for_params(&params, self.rtol, self.rtol * 1e-2)?;
        let run = Run {
            params,
            backlash: self.backlash,
            x0: self.x0,
            solver,
            horizon: self.horizon,
            t_end: 0.0,
            dt_out: None,
        };
        run.integrate()
            .map_err(|e: ReferenceError| anyhow::anyhow!(e))
            .with_context(|| format!("reference run at {name} = {value}"))
    }

    /// Refines the bracket [a, b]; `None` if the reference sees the same
    /// regime at both ends.
    pub fn refine(&self, name: &str, a: f64, b: f64) -> Result<Option<Boundary>> {
        let (mut lo, mut hi) = (a.min(b), a.max(b));
        let mut rec_lo = self.evaluate(name, lo)?;
        let mut rec_hi = self.evaluate(name, hi)?;
        let mut runs = 2;
        let regime_lo = rec_lo.observables.regime;
        if regime_lo == rec_hi.observables.regime {
            return Ok(None);
        }
        while hi - lo > self.tol {
            let mid = 0.5 * (lo + hi);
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

    /// Refines many brackets in parallel; returns the located boundaries
    /// and the number of brackets the reference did not confirm.
    pub fn refine_all(
        &self,
        name: &str,
        brackets: &[(f64, f64)],
    ) -> Result<(Vec<Boundary>, usize)> {
        let found: Vec<Option<Boundary>> = brackets
            .par_iter()
            .map(|&(a, b)| self.refine(name, a, b))
            .collect::<Result<_>>()?;
        let unconfirmed = found.iter().filter(|b| b.is_none()).count();
        Ok((found.into_iter().flatten().collect(), unconfirmed))
    }
}

/// A boundary found on a map, refined along x within a row or along y
/// within a column; `x` and `y` are its place on the map.
#[derive(Debug, Clone, Serialize)]
pub struct CurvePoint {
    pub x: f64,
    pub y: f64,
    pub boundary: Boundary,
}

/// The columns of boundary.csv.
pub const BOUNDARY_HEADER: [&str; 11] = [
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
pub fn boundary_row(b: &Boundary) -> Vec<String> {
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
/// along y in each column, each refined with the reference from the
/// instance that fixes the other parameter. `progress` hears the total
/// once per refined bracket. Returns the confirmed points, the number of
/// brackets and how many the reference did not confirm.
pub fn map_boundaries(
    grid: &Grid,
    obs: &[Observables],
    refiner: &(dyn Fn(Params) -> Refiner + Sync),
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(Vec<CurvePoint>, usize, usize)> {
    let (xs, ys) = (grid.x.values(), grid.y.values());
    let (nx, ny) = (grid.x.count, grid.y.count);
    // Brackets along x in every row, and along y in every column: (the
    // refined parameter, the instance fixing the other, the bracket).
    let mut jobs: Vec<(&str, crate::model::Params, (f64, f64))> = Vec::new();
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
    let total = jobs.len() as u64;
    let refined: Vec<Option<CurvePoint>> = jobs
        .par_iter()
        .map(|&(name, base, (lo, hi))| {
            let r = refiner(base).refine(name, lo, hi);
            progress(total);
            r.map(|b| {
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
        })
        .collect::<Result<_>>()?;
    let unconfirmed = refined.iter().filter(|c| c.is_none()).count();
    let found = refined.len();
    Ok((refined.into_iter().flatten().collect(), found, unconfirmed))
}
