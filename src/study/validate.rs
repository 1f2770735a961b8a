//! Cross-checking: runs ensemble backends and the reference integrator on
//! the same instances and summarises how far apart they are. The tolerances
//! here were chosen from measurement (see README, "Validation").

use crate::core::model::{Backlash, Params};
use crate::core::observe::Observables;
use crate::ensemble::{cpu::CpuBackend, gpu::GpuBackend, gpu::GpuContext, Backend, Job, Precision};
use crate::reference::{ReferenceError, Run, SolverConfig};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::Arc;

/// The paper's points: fs in {1.2, 1.5, 1.8, 2.0, 2.5} at f0 = 3, and f0 in
/// {3.5, 4, 4.5} at fs = 1.5.
pub const PAPER_POINTS: [(f64, f64); 8] = [
    (1.2, 3.0),
    (1.5, 3.0),
    (1.8, 3.0),
    (2.0, 3.0),
    (2.5, 3.0),
    (1.5, 3.5),
    (1.5, 4.0),
    (1.5, 4.5),
];

/// Acceptance limits for one backend against the reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tolerance {
    pub median_duty: f64,
    pub p95_duty: f64,
    /// Least fraction of instances whose regime agrees.
    pub regime_agreement: f64,
    /// Least fraction of instances whose period agrees.
    pub period_agreement: f64,
    /// Largest |duty difference| on each of the paper's points.
    pub paper_point_duty: f64,
}

impl Tolerance {
    /// The limits for a precision and backlash law at the default 64 steps
    /// per period, each chosen with a margin over what `validate` measured
    /// on the default 12 x 12 grid and a 40 x 40 grid (see README).
    pub fn for_precision(p: Precision, backlash: Backlash) -> Self {
        match (p, backlash) {
            // Measured on the 12 x 12 and 40 x 40 grids: median 0, p95
            // 8.2e-6 / 6.9e-6, paper points 2.0e-5, 100 % of regimes and
            // 99.9 % of periods (3.6e-5 / 4.6e-5 and 3.0e-5 when the bounds
            // were set).
            (Precision::F32, Backlash::Cubic) => Self {
                median_duty: 5e-5,
                p95_duty: 5e-4,
                regime_agreement: 0.97,
                period_agreement: 0.95,
                paper_point_duty: 1e-4,
            },
            // Measured: median 0, p95 6.9e-6 / 5.1e-6, paper points 1.05e-5
            // (4.3e-6 / 6.4e-6 and 8.0e-6 when the bounds were set).
            (Precision::F64, Backlash::Cubic) => Self {
                median_duty: 1e-5,
                p95_duty: 1e-4,
                regime_agreement: 0.97,
                period_agreement: 0.95,
                paper_point_duty: 3e-5,
            },
            // Measured with the dead zone (its kinks located as events), on
            // the 12 x 12 and 40 x 40 grids: median 1.2e-7 / 2.1e-7, p95
            // 6.3e-6 / 5.3e-6; paper points 7.8e-6. When the bounds were
            // set, with the previous locator: p95 2.9e-5 / 3.2e-5 and paper
            // points 1.5e-4, all at (fs, f0) = (2, 3), where f32 rounding
            // moved a stick interval.
            (Precision::F32, Backlash::Deadzone) => Self {
                median_duty: 5e-5,
                p95_duty: 5e-4,
                regime_agreement: 0.97,
                period_agreement: 0.95,
                paper_point_duty: 5e-4,
            },
            // Measured: median 3.0e-7 / 3.2e-7, p95 3.3e-6 / 3.0e-6, paper
            // points 2.2e-6 (1.3e-7, 2.3e-6 / 2.5e-6 and 2.3e-6 when set).
            (Precision::F64, Backlash::Deadzone) => Self {
                median_duty: 1e-5,
                p95_duty: 1e-4,
                regime_agreement: 0.97,
                period_agreement: 0.95,
                paper_point_duty: 3e-5,
            },
        }
    }
}

/// How one set of results compares with another.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub label: String,
    pub against: String,
    pub instances: usize,
    pub median_duty: f64,
    pub p95_duty: f64,
    pub max_duty: f64,
    pub regime_agreement: f64,
    pub period_agreement: f64,
    /// The largest |duty difference| over the paper's points (if included).
    pub paper_point_duty: f64,
    pub paper_regimes_agree: bool,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Compares `a` with `b` instance by instance; the last `paper` instances
/// are the paper's points.
pub fn compare(
    label: &str,
    against: &str,
    a: &[Observables],
    b: &[Observables],
    paper: usize,
) -> Comparison {
    let mut d: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(x, y)| {
            let v = (x.duty - y.duty).abs();
            if x.flags.diverged && y.flags.diverged {
                // Both flag the instance diverged: they agree.
                0.0
            } else if v.is_nan() {
                f64::INFINITY
            } else {
                v
            }
        })
        .collect();
    let n = a.len();
    let tail = n - paper.min(n);
    let paper_point_duty = d[tail..].iter().cloned().fold(0.0, f64::max);
    let paper_regimes_agree = a[tail..]
        .iter()
        .zip(&b[tail..])
        .all(|(x, y)| x.regime == y.regime);
    d.sort_by(|x, y| x.total_cmp(y));
    let frac = |f: &dyn Fn(&Observables, &Observables) -> bool| {
        a.iter().zip(b).filter(|(x, y)| f(x, y)).count() as f64 / n.max(1) as f64
    };
    Comparison {
        label: label.into(),
        against: against.into(),
        instances: n,
        median_duty: quantile(&d, 0.5),
        p95_duty: quantile(&d, 0.95),
        max_duty: d.last().copied().unwrap_or(f64::NAN),
        regime_agreement: frac(&|x, y| x.regime == y.regime),
        period_agreement: frac(&|x, y| x.period == y.period),
        paper_point_duty,
        paper_regimes_agree,
    }
}

impl Comparison {
    /// The limits this comparison breaks, as sentences.
    pub fn failures(&self, tol: &Tolerance) -> Vec<String> {
        let mut f = Vec::new();
        let mut check = |ok: bool, what: String| {
            if !ok {
                f.push(format!("{} vs {}: {what}", self.label, self.against));
            }
        };
        check(
            self.median_duty <= tol.median_duty,
            format!(
                "median |dduty| {:.3e} > {:.1e}",
                self.median_duty, tol.median_duty
            ),
        );
        check(
            self.p95_duty <= tol.p95_duty,
            format!("p95 |dduty| {:.3e} > {:.1e}", self.p95_duty, tol.p95_duty),
        );
        check(
            self.regime_agreement >= tol.regime_agreement,
            format!(
                "regime agreement {:.3} < {:.2}",
                self.regime_agreement, tol.regime_agreement
            ),
        );
        check(
            self.period_agreement >= tol.period_agreement,
            format!(
                "period agreement {:.3} < {:.2}",
                self.period_agreement, tol.period_agreement
            ),
        );
        check(
            self.paper_point_duty <= tol.paper_point_duty,
            format!(
                "paper-point |dduty| {:.3e} > {:.1e}",
                self.paper_point_duty, tol.paper_point_duty
            ),
        );
        check(
            self.paper_regimes_agree,
            "a paper point's regime differs".into(),
        );
        f
    }
}

/// Runs the reference integrator on every instance of a job, in parallel.
pub fn reference_observables(
    job: &Job,
    solver: impl Fn(&Params) -> SolverConfig + Sync,
) -> Result<Vec<Observables>, ReferenceError> {
    job.instances
        .par_iter()
        .map(|p| {
            Run {
                solver: solver(p),
                ..Run::new(*p, job.backlash, job.x0, job.horizon)
            }
            .integrate()
            .map(|r| r.observables)
        })
        .collect()
}

/// Every ensemble backend available here: the native CPU backend in both
/// precisions, and wgpu in f32 (and f64 where the adapter offers it).
pub fn available_backends(ctx: Option<Arc<GpuContext>>) -> Vec<Box<dyn Backend>> {
    let mut v: Vec<Box<dyn Backend>> = vec![
        Box::new(CpuBackend {
            precision: Precision::F32,
        }),
        Box::new(CpuBackend {
            precision: Precision::F64,
        }),
    ];
    if let Some(ctx) = ctx {
        v.push(Box::new(GpuBackend::new(ctx.clone(), Precision::F32)));
        if ctx.supports_f64 {
            v.push(Box::new(GpuBackend::new(ctx, Precision::F64)));
        }
    }
    v
}
