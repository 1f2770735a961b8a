//! The parity matrix, written once: every available backend and precision,
//! with both backlash laws, plain and recorded, on one scenario. Every
//! observable (duty, both counters, all extrema, flags, period, regime)
//! and every record (strobe, Sigma hits, stick phases) of wgpu is compared
//! with the native backend at the same precision, with max-based bounds in
//! f64; recorded runs must give the plain run's observables exactly. A
//! backend that cannot run here is reported as SKIPPED on stderr.

use crate::common;

use slidemap::core::model::{Backlash, Params};
use slidemap::core::observe::{Cell, Observables};
use slidemap::ensemble::{Backend, Outcome, Precision};
use slidemap::study::validate::PAPER_POINTS;

/// A 6 x 6 grid over the default map and the paper's points.
fn scenario(backlash: Backlash) -> slidemap::ensemble::Job {
    let mut pts = common::grid(6);
    pts.extend(PAPER_POINTS);
    let mut job = common::job(&pts, 60.0, 30.0);
    job.backlash = backlash;
    job
}

/// The largest difference of the real observables, and how many instances
/// differ in a discrete one (period, regime or a flag).
fn differences(a: &[Observables], b: &[Observables]) -> (f64, usize) {
    let mut worst = 0.0f64;
    let mut discrete = 0;
    for (x, y) in a.iter().zip(b) {
        let mut differs = false;
        for (p, q) in x.cells().zip(y.cells()) {
            match (p, q) {
                (Cell::Real(p), Cell::Real(q)) => {
                    if p == q {
                        // Equal, infinities (lambda3 = -inf) included.
                    } else if p.is_nan() != q.is_nan() || p.is_infinite() || q.is_infinite() {
                        worst = f64::INFINITY;
                    } else if !p.is_nan() {
                        worst = worst.max((p - q).abs() / (1.0 + q.abs()));
                    }
                }
                (p, q) => differs |= p != q,
            }
        }
        discrete += differs as usize;
    }
    (worst, discrete)
}

/// The largest difference of the spectra's growth rates of areas
/// (lambda1 + lambda2) and of lambda3. Over a finite window the QR splits
/// the growth of two nearly equal exponents between them in a way one
/// rounding can move (a period-2 orbit of the dead zone here: lambda1
/// -0.5335 on one backend, -0.5360 on the other, the sums equal to 1e-6);
/// their sum is well defined.
fn spectrum_difference(a: &[Observables], b: &[Observables]) -> f64 {
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        let (p, q) = (x.lyapunov.unwrap().exponents, y.lyapunov.unwrap().exponents);
        for (u, v) in [(p[0] + p[1], q[0] + q[1]), (p[2], q[2])] {
            if u != v {
                worst = worst.max((u - v).abs() / (1.0 + v.abs()));
            }
        }
    }
    worst
}

/// The largest difference between two sets of records.
fn record_difference(a: &[Outcome], b: &[Outcome]) -> f64 {
    let mut worst = 0.0f64;
    for ((_, ra), (_, rb)) in a.iter().zip(b) {
        let (ra, rb) = (ra.as_ref().unwrap(), rb.as_ref().unwrap());
        if ra.strobe.len() != rb.strobe.len()
            || ra.sigma_hits.len() != rb.sigma_hits.len()
            || ra.stick.len() != rb.stick.len()
        {
            return f64::INFINITY;
        }
        let flat = |r: &slidemap::ensemble::record::InstanceRecord| -> Vec<f64> {
            r.strobe
                .iter()
                .flatten()
                .chain(r.sigma_hits.iter().flatten())
                .chain(r.stick.iter().flatten())
                .copied()
                .collect()
        };
        for (p, q) in flat(ra).iter().zip(flat(rb)) {
            worst = worst.max((p - q).abs() / (1.0 + q.abs()));
        }
    }
    worst
}

fn backends() -> Vec<Box<dyn Backend>> {
    common::backends("the parity matrix")
}

#[test]
fn every_backend_precision_law_and_record_choice_agrees() {
    let backends = backends();
    for backlash in [Backlash::Cubic, Backlash::Deadzone] {
        let mut job = scenario(backlash);
        let run_all = |job: &slidemap::ensemble::Job, record: bool| -> Vec<Vec<Outcome>> {
            backends
                .iter()
                .map(|b| b.run_with(job, record, &|_| {}).unwrap())
                .collect()
        };
        let (plain, recorded) = (run_all(&job, false), run_all(&job, true));
        job.lyapunov = true;
        let (spectrum, both) = (run_all(&job, false), run_all(&job, true));
        for (k, b) in backends.iter().enumerate() {
            let what = format!("{} {backlash}", b.label());
            let obs = |o: &[Outcome]| o.iter().map(|o| o.0).collect::<Vec<_>>();
            // Recording changes nothing the sweep measures, and neither
            // does the tangent basis, which only adds the spectrum.
            assert_eq!(
                obs(&plain[k]),
                obs(&recorded[k]),
                "{what}: recorded vs plain"
            );
            assert_eq!(
                obs(&spectrum[k]),
                obs(&both[k]),
                "{what}: spectrum, recorded"
            );
            let without = |o: &[Outcome]| {
                o.iter()
                    .map(|o| Observables {
                        lyapunov: None,
                        ..o.0
                    })
                    .collect::<Vec<_>>()
            };
            assert_eq!(
                obs(&plain[k]),
                without(&spectrum[k]),
                "{what}: spectrum vs plain"
            );
            assert!(spectrum[k].iter().all(|o| o.0.lyapunov.is_some()));
            if !b.label().starts_with("wgpu") {
                continue;
            }
            let cpu = backends
                .iter()
                .position(|c| c.label() == format!("cpu-{}", b.precision().name()))
                .unwrap();
            let (worst, discrete) = differences(&obs(&plain[k]), &obs(&plain[cpu]));
            let (lyap, lyap_discrete) = differences(&obs(&spectrum[k]), &obs(&spectrum[cpu]));
            let areas = spectrum_difference(&obs(&spectrum[k]), &obs(&spectrum[cpu]));
            let records = record_difference(&recorded[k], &recorded[cpu]);
            eprintln!(
                "{what} vs cpu: max rel. observable difference {worst:.2e}, {discrete} discrete, records {records:.2e}; with the spectrum {lyap:.2e} (areas {areas:.2e}), {lyap_discrete} discrete"
            );
            match b.precision() {
                // f64: the same scheme in the same order of operations,
                // but the CPU rounds each multiply-add once (`Real::mul_add`)
                // where lavapipe rounds twice (Mesa's gallivm lowers every
                // fma to a multiply and an add): one rounding's difference,
                // carried through the events of the window, reaches 3e-11
                // here (1e-13 when neither side fused).
                Precision::F64 => {
                    assert!(worst <= 1e-9, "{what}: observables differ by {worst:e}");
                    assert_eq!(discrete, 0, "{what}: a period, regime or flag differs");
                    assert!(records <= 1e-9, "{what}: records differ by {records:e}");
                    assert!(lyap <= 1e-9, "{what}: spectra differ by {lyap:e}");
                    assert_eq!(lyap_discrete, 0, "{what}: a dynamics class differs");
                }
                // f32: rounding (and the multiply-adds the CPU fuses and
                // lavapipe does not) may move an event by a few ulp.
                Precision::F32 => {
                    assert!(worst <= 1e-3, "{what}: observables differ by {worst:e}");
                    assert!(
                        discrete <= 1,
                        "{what}: {discrete} periods, regimes or flags differ"
                    );
                    assert!(records <= 1e-3, "{what}: records differ by {records:e}");
                    assert!(areas <= 1e-3, "{what}: spectra differ by {areas:e}");
                    assert!(lyap_discrete <= 1, "{what}: {lyap_discrete} classes differ");
                }
            }
        }
    }
}

#[test]
fn diverged_instances_restart_from_their_own_start() {
    // mu2 = -1000 makes the load's damping explode; each instance has its
    // own start, and after diverging it must be parked there on every
    // backend: the extrema of the window then agree between backends.
    let base = Params {
        mu2: -1000.0,
        ..Params::default()
    };
    let mut job = common::job(&[(1.5, 3.0), (1.5, 3.0), (1.5, 3.0)], 6.0, 3.0);
    for p in &mut job.instances {
        *p = Params { ..base };
    }
    job.x0_each = Some(vec![[0.0, 0.0, 0.0], [0.5, 1.0, 2.0], [-1.0, 3.0, 9.0]]);
    // At the default event cap: a lane is parked in the step it diverges,
    // so no non-finite state ever runs into llvmpipe's limit of 65,535
    // loop iterations per thread (which f64 once did).
    let backends = backends();
    let runs: Vec<Vec<Observables>> = backends
        .iter()
        .map(|b| b.run(&job, &|_| {}).unwrap())
        .collect();
    for (b, obs) in backends.iter().zip(&runs) {
        for o in obs {
            assert!(o.flags.diverged, "{}: not flagged", b.label());
            assert!(o.duty.is_nan(), "{}: duty {}", b.label(), o.duty);
            assert_eq!(
                o.regime,
                slidemap::core::observe::Regime::Diverged,
                "{}",
                b.label()
            );
        }
    }
    for p in [Precision::F32, Precision::F64] {
        let of = |label: String| {
            runs[backends.iter().position(|b| b.label() == label)?]
                .clone()
                .into()
        };
        let cpu: Option<Vec<Observables>> = of(format!("cpu-{}", p.name()));
        let gpu: Option<Vec<Observables>> = of(format!("wgpu-{}", p.name()));
        if let (Some(cpu), Some(gpu)) = (cpu, gpu) {
            let (worst, discrete) = differences(&gpu, &cpu);
            assert!(
                worst <= 1e-3 && discrete == 0,
                "{p:?}: {worst:e}, {discrete}\n{gpu:?}\n{cpu:?}"
            );
        }
    }
}
