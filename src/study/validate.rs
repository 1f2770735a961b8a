//! Cross-checking: runs ensemble backends and the reference integrator on
//! the same instances and summarises how far apart they are. The tolerances
//! here were chosen from measurement (see README, "Validation").

use crate::core::grid::Axis;
use crate::core::model::{Backlash, Params};
use crate::core::observe::Observables;
use crate::core::progress::Progress;
use crate::ensemble::gpu::AdapterChoice;
use crate::ensemble::{cpu::CpuBackend, gpu::GpuBackend, gpu::GpuContext, Backend, Job, Precision};
use crate::error::{Error, Result};
use crate::io::export::{num, Table, WriteError, VERSION};
use crate::io::output::{Command, OutDir, RunInfo};
use crate::reference::{ReferenceError, Run, SolverConfig};
use crate::study::setup::{self, Ensemble};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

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
    reference_observables_until(job, solver, &|| false)
}

/// [`reference_observables`], every run stopped as soon as `halt` says so
/// ([`ReferenceError::Stopped`]).
pub(crate) fn reference_observables_until(
    job: &Job,
    solver: impl Fn(&Params) -> SolverConfig + Sync,
    halt: &(dyn Fn() -> bool + Sync),
) -> Result<Vec<Observables>, ReferenceError> {
    job.instances
        .par_iter()
        .map(|p| {
            Run {
                solver: solver(p),
                ..Run::new(*p, job.backlash, job.x0, job.horizon)
            }
            .integrate_until(halt)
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

/// What a validation is asked to do.
#[derive(Debug, Clone, Serialize)]
pub struct ValidateConfig {
    /// The grid's axes.
    pub x: Axis,
    pub y: Axis,
    /// Also run the paper's eight points.
    pub paper_points: bool,
    /// The reference integrator's relative tolerance.
    pub rtol: f64,
    /// Skip the wgpu backends even if an adapter exists.
    pub cpu_only: bool,
    pub adapter: AdapterChoice,
    #[serde(flatten)]
    pub ensemble: Ensemble,
    pub out: PathBuf,
}

impl Default for ValidateConfig {
    fn default() -> Self {
        let (x, y) = Axis::paper_plane(12);
        Self {
            x,
            y,
            paper_points: true,
            rtol: 1e-10,
            cpu_only: false,
            adapter: AdapterChoice::Best,
            ensemble: Ensemble::default(),
            out: PathBuf::from("out/validate"),
        }
    }
}

/// What a validation found: each backend against the reference (and wgpu
/// against the native backend), the tolerances, and whether all held.
#[derive(Debug, Serialize)]
pub struct ValidateReport {
    pub comparisons: Vec<Comparison>,
    pub tolerances: Vec<(String, Tolerance)>,
    pub failures: Vec<String>,
    pub passed: bool,
    /// The grid's instances and the paper's points run.
    pub instances: usize,
    pub paper_points: usize,
    pub reference_seconds: f64,
    pub out: String,
}

/// Runs a validation: the reference and every available backend and
/// precision on the grid plus the paper's points; writes validate.csv and
/// run.json. A backend out of tolerance is reported (`passed` false), not
/// an error.
pub fn run(config: &ValidateConfig, progress: &dyn Progress) -> Result<ValidateReport> {
    let ensemble = &config.ensemble;
    let s = ensemble.setup()?;
    let grid = setup::grid(&config.x, &config.y, s.base)?;
    ensemble.model.not_swept(&[&grid.x.name, &grid.y.name])?;
    // Checks the tolerance before any work.
    SolverConfig::for_params(&s.base, config.rtol, config.rtol * 1e-2)?;
    let out = OutDir::create(&config.out, Command::Validate)?;
    let work = out.path().to_path_buf();
    let mut instances: Vec<_> = (0..grid.len()).map(|k| grid.instance(k).2).collect();
    let paper = if config.paper_points {
        PAPER_POINTS.len()
    } else {
        0
    };
    for &(fs, f0) in PAPER_POINTS.iter().take(paper) {
        let mut p = s.base;
        p.set("fs", fs)?;
        p.set("f0", f0)?;
        instances.push(p);
    }
    let job = ensemble.job(&s, instances)?;
    let started = Instant::now();
    progress.begin("reference", 0);
    let halt = || progress.cancelled();
    let reference = reference_observables_until(
        &job,
        |p| SolverConfig::for_params(p, config.rtol, config.rtol * 1e-2).expect("checked above"),
        &halt,
    );
    progress.end();
    let reference = reference.map_err(|source| match source {
        ReferenceError::Stopped { .. } => Error::Backend(crate::ensemble::BackendError::Cancelled),
        source => Error::ReferenceAt {
            at: "one of the grid's instances".into(),
            source,
        },
    })?;
    let reference_seconds = started.elapsed().as_secs_f64();
    let ctx = match config.cpu_only {
        true => None,
        false => GpuContext::open(&config.adapter)?,
    };
    let adapter = ctx.as_ref().map(|c| c.describe());
    let backends = available_backends(ctx);
    let mut results = Vec::new();
    let (mut comparisons, mut tolerances, mut failures) = (Vec::new(), Vec::new(), Vec::new());
    for b in &backends {
        progress.begin(&b.label(), job.instance_steps());
        let obs = b.run(&job, progress);
        progress.end();
        let obs = obs?;
        let c = compare(&b.label(), "reference", &obs, &reference, paper);
        let tol = Tolerance::for_precision(b.precision(), job.backlash);
        failures.extend(c.failures(&tol));
        tolerances.push((b.label(), tol));
        comparisons.push(c);
        results.push((b.label(), b.precision(), obs));
    }
    // wgpu against the native backend at the same precision: the same
    // algorithm, so only rounding separates them.
    for (label, prec, obs) in results.iter().filter(|r| r.0.starts_with("wgpu")) {
        if let Some((cl, _, cpu)) = results
            .iter()
            .find(|r| r.0.starts_with("cpu") && r.1 == *prec)
        {
            comparisons.push(compare(label, cl, obs, cpu, paper));
        }
    }
    write_table(&work.join("validate.csv"), &job, &reference, &results)?;
    let labels: Vec<String> = results.iter().map(|r| r.0.clone()).collect();
    let report = ValidateReport {
        comparisons,
        tolerances,
        passed: failures.is_empty(),
        failures,
        instances: job.instances.len(),
        paper_points: paper,
        reference_seconds,
        out: config.out.display().to_string(),
    };
    RunInfo {
        version: VERSION,
        config,
        backend: labels.join(", "),
        adapter,
        seconds: started.elapsed().as_secs_f64(),
    }
    .save(out, &report)?;
    Ok(report)
}

/// validate.csv: per instance, the reference's duty, regime and period and
/// every backend's.
fn write_table(
    path: &Path,
    job: &Job,
    reference: &[Observables],
    results: &[(String, Precision, Vec<Observables>)],
) -> Result<(), WriteError> {
    let mut header: Vec<String> = [
        "instance",
        "fs",
        "f0",
        "reference_duty",
        "reference_regime",
        "reference_period",
    ]
    .map(String::from)
    .to_vec();
    for (l, _, _) in results {
        header.extend([
            format!("{l}_duty"),
            format!("{l}_regime"),
            format!("{l}_period"),
        ]);
    }
    let header: Vec<&str> = header.iter().map(|s| s.as_str()).collect();
    let mut table = Table::create(path, &header)?;
    for (i, p) in job.instances.iter().enumerate() {
        let r = &reference[i];
        let mut row = vec![
            i.to_string(),
            num(p.fs),
            num(p.f0),
            num(r.duty),
            r.regime.name().into(),
            r.period.to_string(),
        ];
        for (_, _, obs) in results {
            row.extend([
                num(obs[i].duty),
                obs[i].regime.name().into(),
                obs[i].period.to_string(),
            ]);
        }
        table.row(row)?;
    }
    table.save()
}
