//! The Lyapunov spectrum through sliding, against independent expectations:
//! a linear case with known exponents, the exact sum rules (area in stick,
//! Liouville with saltations in slip), the monodromy matrices of periodic
//! orbits by finite differences of the reference integrator, and a
//! two-trajectory (Benettin) estimate of a chaotic orbit that uses no
//! saltation matrix at all. Each runs on every backend this machine has.

use crate::common;

use slidemap::core::model::{Backlash, Jacobian, Params};
use slidemap::core::observe::{Horizon, Observables};
use slidemap::ensemble::{Backend, Job, Precision};
use slidemap::reference::{EventKind, Run};

fn backends() -> Vec<Box<dyn Backend>> {
    common::backends("the Lyapunov tests")
}

/// One instance's observables with the spectrum, from `backend`, at the
/// default 64 steps per period.
fn spectrum(backend: &dyn Backend, params: Params, backlash: Backlash, h: Horizon) -> Observables {
    spectrum_at(backend, params, backlash, h, 64)
}

/// [`spectrum`] with `steps` steps per period.
fn spectrum_at(
    backend: &dyn Backend,
    params: Params,
    backlash: Backlash,
    h: Horizon,
    steps: u32,
) -> Observables {
    let mut job = Job::new(vec![params], backlash, h, steps).unwrap();
    job.lyapunov = true;
    backend.run(&job, &|_| {}).unwrap()[0]
}

fn paper(fs: f64, f0: f64) -> Params {
    Params {
        fs,
        f0,
        ..Params::default()
    }
}

fn horizon(p: &Params, transient: f64, window: f64) -> Horizon {
    Horizon::from_times(transient, window, p.period())
}

/// With alpha = 0, x1 stays at 0, inside the dead zone (g = 0, g' = 0); with
/// mu2 = 0 and v = 100 the load never reaches Sigma. The field is then
/// linear, with the constant Jacobian ((0, 0, 0), (0, -(c1 + c2), c1),
/// (0, c3, Rl mu1 - (c3 + c4))) = ((0, 0, 0), (0, -0.3, 0.2), (0, 0.2,
/// -0.3)): its exponents are the real parts of its eigenvalues, 0, -0.1
/// and -0.5.
#[test]
fn a_linear_system_has_the_real_parts_of_its_eigenvalues() {
    let p = Params {
        alpha: 0.0,
        mu2: 0.0,
        v: 100.0,
        ..Params::default()
    };
    let expected = [0.0, -0.1, -0.5];
    for b in backends() {
        let o = spectrum(b.as_ref(), p, Backlash::Deadzone, horizon(&p, 60.0, 60.0));
        let l = o.lyapunov.unwrap();
        let err = (0..3)
            .map(|k| (l.exponents[k] - expected[k]).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "{}: linear case {:?}, error {err:.2e}",
            b.label(),
            l.exponents
        );
        let bound = match b.precision() {
            Precision::F32 => 1e-5,
            Precision::F64 => 1e-9,
        };
        assert!(err <= bound, "{}: {:?}", b.label(), l.exponents);
        assert_eq!((l.stuck_direction, o.x3_max < 100.0), (0, true));
    }
}

/// In permanent stick the tangent dynamics is the 2-D linearisation of
/// (x1, x2) at x3 = v / Rl, whose trace is -(c1 + c2) whatever x1 does: the
/// area of the basis's first two vectors shrinks at exactly that rate, and
/// the Sigma-normal direction is gone (lambda3 = -inf).
#[test]
fn permanent_stick_contracts_area_at_the_damping_rate() {
    for (fs, f0) in [(2.5, 3.0), (2.29, 2.21)] {
        let p = paper(fs, f0);
        for b in backends() {
            let o = spectrum(b.as_ref(), p, Backlash::Cubic, horizon(&p, 100.0, 100.0));
            assert_eq!(o.duty, 1.0, "({fs}, {f0}) sticks throughout");
            let l = o.lyapunov.unwrap();
            let sum = l.exponents[0] + l.exponents[1];
            let err = (sum + (p.c1 + p.c2)).abs();
            eprintln!(
                "{} ({fs}, {f0}): lambda1 + lambda2 = {sum:.9}, error {err:.2e}",
                b.label()
            );
            let bound = match b.precision() {
                Precision::F32 => 2e-5,
                Precision::F64 => 2e-7,
            };
            assert!(err <= bound, "{}: {sum}", b.label());
            assert_eq!(l.exponents[2], f64::NEG_INFINITY);
            assert!(l.stuck_direction >= 1);
        }
    }
}

/// The same rule over every instance of a grid that sticks throughout,
/// among them stick entries so tangential that f32 sees n . f_b as zero
/// (as at (fs, f0) = (1.976, 2.482)): a stick entry removes the normal
/// deviation however it arrives.
#[test]
fn every_permanent_stick_of_a_grid_contracts_area_at_the_damping_rate() {
    let mut pts: Vec<(f64, f64)> = (0..16)
        .flat_map(|j| (0..16).map(move |i| (1.5 + 0.1 * i as f64, 2.0 + 0.08 * j as f64)))
        .collect();
    pts.push((1.9764705882352942, 2.4823529411764707));
    let mut job = common::job(&pts, 200.0, 100.0);
    job.lyapunov = true;
    for b in backends() {
        let obs = b.run(&job, &|_| {}).unwrap();
        let stuck: Vec<_> = obs.iter().filter(|o| o.duty == 1.0).collect();
        let worst = stuck
            .iter()
            .map(|o| (o.exponent(0) + o.exponent(1) + 0.3).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "{}: {} instances in permanent stick, worst |lambda1 + lambda2 + (c1 + c2)| {worst:.2e}",
            b.label(),
            stuck.len()
        );
        assert!(stuck.len() >= 50, "{}", stuck.len());
        assert!(obs.last().unwrap().duty == 1.0);
        let bound = match b.precision() {
            Precision::F32 => 2e-5,
            Precision::F64 => 2e-7,
        };
        assert!(worst <= bound, "{}: {worst:e}", b.label());
        assert!(stuck.iter().all(|o| o.exponent(2) == f64::NEG_INFINITY));
    }
}

/// The reference's trajectory of `p` over the window, sampled finely, with
/// its events.
fn reference(p: Params, h: Horizon, dt_out: Option<f64>) -> slidemap::reference::Record {
    Run {
        dt_out,
        ..Run::new(p, Backlash::Cubic, [0.0; 3], h)
    }
    .integrate()
    .unwrap()
}

/// For an orbit that slips but never sticks the basis's volume changes by
/// Liouville's formula between events and by det S = f_a3 / f_b3 at each
/// crossing: lambda1 + lambda2 + lambda3 is the window's mean of tr J plus
/// the sum of ln |f_a3 / f_b3| over its crossings, divided by its length.
/// Both are measured here on the reference's trajectory, by quadrature of
/// tr J = -(c1 + c2) - (c3 + c4) + Rl (mu1 - 3 mu2 r^2) over its dense
/// samples and from the K-rates at its located crossings.
#[test]
fn slip_orbits_obey_liouville_with_saltations() {
    for (fs, f0) in [(1.2, 3.0), (0.685, 2.4488)] {
        let p = paper(fs, f0);
        let h = horizon(&p, 100.0, 60.0);
        let period = p.period();
        let (t0, t1) = (
            h.transient_periods as f64 * period,
            h.total_periods() as f64 * period,
        );
        let dt = period / 4096.0;
        let rec = reference(p, h, Some(dt));
        assert_eq!(rec.observables.duty, 0.0, "({fs}, {f0}) never sticks");
        let c = p.coeffs::<f64>();
        // Trapezoid rule over the samples in the window (the trace is
        // smooth across crossings: it does not depend on the side).
        let inside: Vec<_> = rec
            .samples
            .iter()
            .filter(|s| s.t >= t0 - 1e-9 && s.t <= t1 + 1e-9)
            .collect();
        let mut integral = 0.0;
        for w in inside.windows(2) {
            let g = |x: [f64; 3]| {
                let dg = slidemap::core::model::dg_dyn(Backlash::Cubic, x[0]);
                Jacobian::at(&c, x, 1.0, dg).trace(&c)
            };
            integral += 0.5 * (w[1].t - w[0].t) * (g(w[0].x) + g(w[1].x));
        }
        let jumps: f64 = rec
            .events
            .iter()
            .filter(|e| e.kind == EventKind::Cross && e.t >= t0 && e.t < t1)
            .map(|e| {
                let (before, after) = match e.from {
                    slidemap::core::model::Mode::Omega1 => (e.k1, e.k2),
                    _ => (e.k2, e.k1),
                };
                (after / before).abs().ln()
            })
            .sum();
        let expected = (integral + jumps) / (t1 - t0);
        for b in backends() {
            // f64 at 256 steps per period, where the scheme's own error is
            // below the check's; f32 at the default 64 (more steps only add
            // rounding: lambda3 sums ln(K2 / K1) over crossings where K2 is
            // small, near the sliding boundary, and f32 resolves K2 poorly).
            let steps = match b.precision() {
                Precision::F32 => 64,
                Precision::F64 => 256,
            };
            let o = spectrum_at(b.as_ref(), p, Backlash::Cubic, h, steps);
            let l = o.lyapunov.unwrap();
            let sum: f64 = l.exponents.iter().sum();
            let err = (sum - expected).abs();
            eprintln!(
                "{} ({fs}, {f0}): sum {sum:.8}, Liouville with saltations {expected:.8}, error {err:.2e}",
                b.label()
            );
            let bound = match b.precision() {
                Precision::F32 => 5e-3,
                Precision::F64 => 1e-5,
            };
            assert!(err <= bound, "{}: {sum} vs {expected}", b.label());
            assert_eq!(l.stuck_direction, 0);
        }
    }
}

/// In stick the sliding field keeps x3 on Sigma: after the saltation of a
/// stick entry every deviation has dx3 = 0, and the tangent dynamics (the
/// Jacobian's last row is zero there) keeps it at 0 to the bit.
#[test]
fn deviations_stay_on_sigma_while_sticking() {
    use slidemap::core::model::Cubic;
    use slidemap::ensemble::scheme::{initial_sign, lane_step, PhaseTable};
    use slidemap::ensemble::tangent::TangentSink;
    let p = paper(1.5, 3.0);
    let c = p.coeffs::<f64>();
    let n = 64;
    let phases = PhaseTable::<f64>::new(n);
    let h = p.period() / n as f64;
    let (mut x, mut sink) = (
        [0.0; 3],
        TangentSink::new(slidemap::core::spectrum::identity(), true),
    );
    let mut s = initial_sign::<f64, Cubic>(&c, x);
    let (mut stuck_steps, mut entries) = (0, 0);
    for k in 0..100 * n as usize {
        let phase = phases.phase(k % n as usize);
        let out = lane_step::<f64, Cubic>(&c, &phase, h, x, s, 8, &mut sink);
        (x, s) = (out.x, out.s);
        entries += out.stick_entries;
        if s == 0.0 {
            stuck_steps += 1;
            for v in &sink.basis {
                assert_eq!(v[2], 0.0, "step {k}: dx3 = {} while sticking", v[2]);
            }
            assert!(sink.basis.iter().any(|v| v[0] != 0.0 || v[1] != 0.0));
        }
    }
    assert!(
        stuck_steps > 100 && entries > 10,
        "{stuck_steps} stuck steps, {entries} entries"
    );
}

/// The map over `k` periods of the reference integrator from `x` at time
/// `t0` (a forcing phase of omega t0).
fn period_map(p: Params, x: [f64; 3], t0: f64, k: u32) -> [f64; 3] {
    let window = Horizon {
        transient_periods: 0,
        window_periods: k,
    };
    Run {
        t0,
        solver: slidemap::reference::SolverConfig::for_params(&p, 1e-13, 1e-13).unwrap(),
        t_end: t0 + k as f64 * p.period(),
        ..Run::new(p, Backlash::Cubic, x, window)
    }
    .integrate()
    .unwrap()
    .end
}

/// For a period-k orbit lambda1 = ln |mu1| / (k T), with mu1 the leading
/// eigenvalue of the monodromy matrix: computed here by central finite
/// differences of the reference's k-period map at the orbit's stroboscopic
/// point (off Sigma for slip and stick-slip orbits; on it, necessarily, for
/// the stick orbit), with no tangent basis and no saltation matrix.
#[test]
fn periodic_orbits_match_their_monodromy_matrices() {
    for (fs, f0, regime) in [
        (1.2, 3.0, "slip"),
        (1.5, 3.0, "stick_slip"),
        (1.8, 3.0, "stick_slip"),
        (2.0, 3.0, "stick_slip"),
        (2.5, 3.0, "stick"),
    ] {
        let p = paper(fs, f0);
        let h = horizon(&p, 200.0, 100.0);
        let rec = reference(p, h, Some(p.period() / 64.0));
        assert_eq!(rec.observables.regime.name(), regime, "({fs}, {f0})");
        let k = rec.observables.period;
        assert!(k >= 1, "({fs}, {f0}) is periodic");
        // The section: the point of the last period farthest from Sigma.
        let last = rec.samples.len() - 64;
        let at = rec.samples[last..]
            .iter()
            .max_by(|a, b| {
                let r = |s: &&slidemap::reference::Sample| (p.rl * s.x[2] - p.v).abs();
                r(a).total_cmp(&r(b))
            })
            .unwrap();
        let (t0, xs) = (at.t % p.period(), at.x);
        let off = (p.rl * xs[2] - p.v).abs();
        assert!(
            regime == "stick" || off > 1e-2,
            "({fs}, {f0}): r = {off} at the section"
        );
        let delta = 1e-6;
        let mut m = nalgebra::Matrix3::<f64>::zeros();
        for j in 0..3 {
            let (mut a, mut b) = (xs, xs);
            a[j] += delta;
            b[j] -= delta;
            let (pa, pb) = (period_map(p, a, t0, k), period_map(p, b, t0, k));
            for i in 0..3 {
                m[(i, j)] = (pa[i] - pb[i]) / (2.0 * delta);
            }
        }
        let mut mu: Vec<_> = m.complex_eigenvalues().iter().copied().collect();
        mu.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
        let expected = mu[0].norm().ln() / (k as f64 * p.period());
        // A complex leading pair has lambda1 = lambda2 = ln |mu1| / (k T);
        // over a finite window the QR splits the pair's growth between the
        // two directions (by O(1 / window)), but not their sum.
        let pair = mu[0].im.abs() > 1e-9;
        for b in backends() {
            let l = spectrum(b.as_ref(), p, Backlash::Cubic, h)
                .lyapunov
                .unwrap();
            let measured = if pair {
                0.5 * (l.exponents[0] + l.exponents[1])
            } else {
                l.exponents[0]
            };
            let err = (measured - expected).abs();
            eprintln!(
                "{} ({fs}, {f0}) {regime}: {} {measured:.7}, monodromy {expected:.7} (mu1 = {:.6}), error {err:.2e}",
                b.label(),
                if pair { "(lambda1 + lambda2) / 2" } else { "lambda1" },
                mu[0]
            );
            assert!(err <= 1e-3, "{}: {measured} vs {expected}", b.label());
        }
    }
}

/// A two-trajectory (Benettin) estimate of lambda1 with the reference
/// integrator alone: a companion started `d0` away is mapped over each
/// period beside the orbit, its distance's growth kept and the distance
/// set back to `d0` along the same direction. No tangent basis, no
/// saltation matrix: the nonsmooth flow itself separates the two.
fn benettin(p: Params, x0: [f64; 3], transient: u32, window: u32) -> f64 {
    let d0 = 1e-8;
    let mut x = x0;
    for _ in 0..transient {
        x = period_map(p, x, 0.0, 1);
    }
    let mut y = [x[0] + d0, x[1], x[2]];
    let mut sum = 0.0;
    for _ in 0..window {
        let (px, py) = (period_map(p, x, 0.0, 1), period_map(p, y, 0.0, 1));
        let d: [f64; 3] = std::array::from_fn(|i| py[i] - px[i]);
        let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        sum += (norm / d0).ln();
        x = px;
        y = std::array::from_fn(|i| px[i] + d0 * d[i] / norm);
    }
    sum / (window as f64 * p.period())
}

/// Chaotic instances of the checkerboard at large fs and small f0: the
/// ensemble's lambda1 against the two-trajectory estimate, over 3000
/// periods, each the mean over `CHAOTIC_STARTS` starts 1e-4 apart in x1
/// (all on the same chaotic attractor). The ensemble and the reference
/// follow different trajectories once chaos has separated them, so they
/// agree only as far as finite-time exponents do: over 3000 periods one
/// trajectory's lambda1 scatters by 0.006 (standard deviation of the
/// reference's 8 here), which put a single-trajectory comparison within
/// 1.5 sigma of these bounds; the mean of 8 scatters by 0.002. Measured
/// here, at (2.55, 2) and (2.6, 2): cpu-f64 1.6e-4 and 6.0e-3, wgpu-f64
/// 1.3e-3 and 1.3e-3, cpu-f32 1.9e-3 and 1.3e-2, wgpu-f32 2.1e-3 and
/// 8.1e-3.
#[test]
fn chaotic_lambda1_matches_two_trajectories() {
    use rayon::prelude::*;
    let starts: Vec<[f64; 3]> = (0..CHAOTIC_STARTS)
        .map(|j| [1e-4 * j as f64, 0.0, 0.0])
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for (fs, f0) in [(2.55, 2.0), (2.6, 2.0)] {
        let p = paper(fs, f0);
        let (transient, window) = (300, 3000);
        let each: Vec<f64> = starts
            .par_iter()
            .map(|&x0| benettin(p, x0, transient, window))
            .collect();
        let expected = mean(&each);
        assert!(expected > 0.1, "({fs}, {f0}) is chaotic: {each:?}");
        let h = Horizon {
            transient_periods: transient,
            window_periods: window,
        };
        for b in backends() {
            // The default 64 steps per period shift a chaotic attractor's
            // statistics a little: f64 runs at 512, f32 at 64.
            let (steps, bound) = match b.precision() {
                Precision::F32 => (64, 0.02),
                Precision::F64 => (512, 0.01),
            };
            let mut job = Job::new(vec![p; starts.len()], Backlash::Cubic, h, steps).unwrap();
            job.x0_each = Some(starts.clone());
            job.lyapunov = true;
            let obs = b.run(&job, &|_| {}).unwrap();
            let lambda1: Vec<f64> = obs
                .iter()
                .map(|o| o.lyapunov.unwrap().exponents[0])
                .collect();
            let err = (mean(&lambda1) - expected).abs();
            eprintln!(
                "{} ({fs}, {f0}) at {steps} steps: mean lambda1 {:.5}, two trajectories {expected:.5}, error {err:.2e}",
                b.label(),
                mean(&lambda1),
            );
            assert!(err <= bound, "{}: {lambda1:?} vs {each:?}", b.label());
            for o in &obs {
                assert_eq!(o.period, 0, "no period is found");
                assert_eq!(
                    o.dynamics(),
                    Some(slidemap::core::observe::Dynamics::Chaotic)
                );
            }
        }
    }
}

/// Starts averaged over in [`chaotic_lambda1_matches_two_trajectories`].
const CHAOTIC_STARTS: usize = 8;
