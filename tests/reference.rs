//! The reference integrator's own accuracy: order on a smooth problem, event
//! location on an analytic problem, a Filippov problem with an exact
//! solution, convergence on the paper's system and the paper's results,
//! for both ways it steps (Dormand–Prince and the Taylor series), and the
//! two against each other.

use slidemap::core::model::{Backlash, Mode, Params};
use slidemap::core::observe::{Horizon, Observables, Regime};
use slidemap::reference::{
    Arming, Direction, EventKind, EventSpec, Method, ReferenceError, Run, Solver, SolverConfig,
    State, Stop,
};
use std::f64::consts::PI;

/// The harmonic oscillator x1' = x2, x2' = -x1 (x3 idle): x1 = cos t from (1, 0).
fn oscillator(_t: f64, _forcing: f64, x: &State) -> State {
    State::new(x[1], -x[0], 0.0)
}

fn oscillator_error(cfg: SolverConfig, t_end: f64) -> f64 {
    let mut s = Solver::new(cfg, 0.0, State::new(1.0, 0.0, 0.0));
    let mut arming = Arming::new(&[], s.t, &s.x);
    assert_eq!(
        s.advance(&oscillator, t_end, &[], &mut arming, |_, _| {})
            .unwrap(),
        Stop::Reached
    );
    ((s.x[0] - t_end.cos()).powi(2) + (s.x[1] + t_end.sin()).powi(2)).sqrt()
}

#[test]
fn fixed_step_error_falls_at_fifth_order() {
    let errs: Vec<f64> = [0.2, 0.1, 0.05]
        .iter()
        .map(|&h| {
            let mut cfg = SolverConfig::new(1e-6, 1e-6, h).unwrap();
            cfg.fixed_step = Some(h);
            oscillator_error(cfg, 10.0)
        })
        .collect();
    for w in errs.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!(
            order > 4.6 && order < 5.6,
            "observed order {order} from errors {errs:?}"
        );
    }
}

#[test]
fn adaptive_error_tracks_the_tolerance() {
    let mut last = f64::INFINITY;
    for rtol in [1e-6, 1e-8, 1e-10, 1e-12] {
        let err = oscillator_error(SolverConfig::new(rtol, rtol, 1.0).unwrap(), 20.0);
        assert!(err < last, "error {err} did not fall at rtol {rtol}");
        assert!(err < 200.0 * rtol, "error {err} far above rtol {rtol}");
        last = err;
    }
}

#[test]
fn events_are_located_to_1e_10_with_direction_filter() {
    let cfg = SolverConfig::new(1e-12, 1e-14, 0.5).unwrap();
    let mut s = Solver::new(cfg, 0.0, State::new(1.0, 0.0, 0.0));
    let g = |_: f64, x: &State| x[0];
    let specs = [EventSpec {
        g: &g,
        direction: Direction::Falling,
        model: None,
    }];
    // x1 = cos t falls through 0 at pi/2 and 5pi/2; the rising zero at
    // 3pi/2 must be skipped, and restarting on the zero must not re-fire.
    let mut arming = Arming::new(&specs, s.t, &s.x);
    for expected in [PI / 2.0, 5.0 * PI / 2.0] {
        let stop = s
            .advance(&oscillator, 20.0, &specs, &mut arming, |_, _| {})
            .unwrap();
        assert_eq!(stop, Stop::Event { index: 0 });
        assert!(
            (s.t - expected).abs() < 1e-10,
            "event at {} expected {expected}",
            s.t
        );
        assert!(s.x[0].abs() < 1e-10);
        arming.disarm(0);
    }
}

/// Both ways the reference steps.
const METHODS: [Method; 2] = [Method::Dopri5, Method::Taylor];

fn paper_run_with(fs: f64, f0: f64, method: Method) -> Run {
    let params = Params {
        fs,
        f0,
        ..Params::default()
    };
    let mut run = Run::new(
        params,
        Backlash::Cubic,
        [0.0; 3],
        Horizon::from_times(200.0, 100.0, params.period()),
    );
    run.solver.method = method;
    run
}

fn paper_run(fs: f64, f0: f64) -> Run {
    paper_run_with(fs, f0, Method::Dopri5)
}

fn observe_with(fs: f64, f0: f64, method: Method) -> Observables {
    paper_run_with(fs, f0, method)
        .integrate()
        .unwrap()
        .observables
}

/// A block dragged by a belt through Coulomb friction, written as a special
/// case of the paper's model: alpha = k1 = k2 = 0 (no backlash), c1 = c2 = 0,
/// c3 = 1, c4 = mu1 = mu2 = 0, v = 0, f0 = 0, f1 = 1, omega = 1, fs = 1/2.
/// Then x2 = 1 - cos t is a prescribed drive, and x3' = x2 - x3 -+ fs off
/// Sigma, so every stick and slip phase has a closed form.
#[test]
fn coulomb_block_stick_times_match_the_exact_solution() {
    let params = Params {
        alpha: 0.0,
        k1: 0.0,
        k2: 0.0,
        c1: 0.0,
        c2: 0.0,
        c3: 1.0,
        c4: 0.0,
        mu1: 0.0,
        mu2: 0.0,
        rl: 1.0,
        v: 0.0,
        f0: 0.0,
        f1: 1.0,
        omega: 1.0,
        fs: 0.5,
    };
    let horizon = Horizon {
        transient_periods: 0,
        window_periods: 2,
    };
    for method in METHODS {
        let run = Run {
            solver: SolverConfig {
                method,
                ..SolverConfig::new(1e-12, 1e-14, params.period() / 16.0).unwrap()
            },
            ..Run::new(params, Backlash::Cubic, [0.0; 3], horizon)
        };
        coulomb_block_matches(&run.integrate().unwrap(), method);
    }
}

fn coulomb_block_matches(rec: &slidemap::reference::Record, method: Method) {
    // It starts on Sigma with K1 = 1/2 > 0 > K2 = -1/2: stuck.
    assert_eq!(rec.events[0].to, Mode::Stick);
    // Stuck until K2 = x2 - fs rises to 0: 1 - cos t = 1/2, t1 = pi/3.
    let t1 = PI / 3.0;
    // Then x3 = 1/2 - (cos t + sin t)/2 + D e^-(t - t1) in Omega2, back on
    // Sigma at its next zero t2, where K1 > 0 > K2 again: stuck until
    // 2 pi + pi/3.
    let d = -(0.5 - 0.5 * t1.cos() - 0.5 * t1.sin());
    let x3 = |t: f64| 0.5 - 0.5 * (t.cos() + t.sin()) + d * (-(t - t1)).exp();
    let dx3 = |t: f64| 0.5 * (t.sin() - t.cos()) - d * (-(t - t1)).exp();
    let mut t2 = 2.0 * PI;
    for _ in 0..50 {
        t2 -= x3(t2) / dx3(t2);
    }
    let t3 = 2.0 * PI + PI / 3.0;
    let times = |kind: EventKind| -> Vec<f64> {
        rec.events
            .iter()
            .filter(|e| e.kind == kind)
            .map(|e| e.t)
            .collect()
    };
    let exits = times(EventKind::StickExit);
    let entries = times(EventKind::StickEntry);
    assert!(
        (exits[0] - t1).abs() < 1e-8,
        "{method:?}: exit {} vs {t1}",
        exits[0]
    );
    assert!(
        (entries[0] - t2).abs() < 1e-8,
        "{method:?}: entry {} vs {t2}",
        entries[0]
    );
    assert!(
        (exits[1] - t3).abs() < 1e-8,
        "{method:?}: exit {} vs {t3}",
        exits[1]
    );
    assert_eq!(
        rec.events
            .iter()
            .find(|e| e.kind == EventKind::StickExit)
            .unwrap()
            .to,
        Mode::Omega2
    );
}

#[test]
fn duty_is_converged_in_the_tolerance() {
    for method in METHODS {
        let duty = |rtol: f64| {
            let mut run = paper_run_with(1.5, 3.0, method);
            run.solver.rtol = rtol;
            run.solver.atol = rtol * 1e-2;
            run.integrate().unwrap().observables.duty
        };
        let (coarse, fine) = (duty(1e-8), duty(1e-11));
        assert!(
            (coarse - fine).abs() < 1e-6,
            "{method:?}: duty {coarse} at 1e-8 vs {fine} at 1e-11"
        );
    }
}

#[test]
fn paper_results_along_fs() {
    for method in METHODS {
        paper_results_along_fs_with(method);
    }
}

fn paper_results_along_fs_with(method: Method) {
    let observe = |fs, f0| observe_with(fs, f0, method);
    let low = observe(1.2, 3.0);
    assert_eq!(low.duty, 0.0);
    assert_eq!(low.regime, Regime::Slip);
    assert!(
        low.cross_per_period >= 1.0,
        "crossings per period {}",
        low.cross_per_period
    );
    let mid = observe(1.5, 3.0);
    let high = observe(1.8, 3.0);
    assert_eq!(mid.regime, Regime::StickSlip);
    assert_eq!(high.regime, Regime::StickSlip);
    assert!(0.0 < mid.duty && mid.duty < high.duty && high.duty < 1.0);
    let stuck = observe(2.5, 3.0);
    assert_eq!(stuck.regime, Regime::Stick);
    assert_eq!(stuck.duty, 1.0);
}

#[test]
fn paper_results_along_f0() {
    for method in METHODS {
        let stick = observe_with(1.5, 4.5, method);
        assert!(stick.duty > 0.0 && stick.regime == Regime::StickSlip);
        let none = observe_with(1.5, 4.6, method);
        assert_eq!(none.duty, 0.0);
        assert_ne!(none.regime, Regime::StickSlip);
    }
}

#[test]
fn deadzone_backlash_runs_and_differs() {
    for method in METHODS {
        let mut run = paper_run_with(1.5, 3.0, method);
        let cubic = run.integrate().unwrap();
        run.backlash = Backlash::Deadzone;
        let dz = run.integrate().unwrap();
        let o = dz.observables;
        assert!(o.duty.is_finite() && o.x1_min.is_finite() && o.x3_max.is_finite());
        assert!(
            (o.duty - cubic.observables.duty).abs() > 1e-3 || o.x1_max != cubic.observables.x1_max
        );
        assert!(
            dz.events.iter().any(|e| e.kind == EventKind::Kink),
            "{method:?}: no kink event recorded"
        );
    }
}

#[test]
fn start_on_sigma_uses_the_filippov_rule() {
    for method in METHODS {
        let mut run = paper_run_with(2.5, 3.0, method);
        run.x0 = [1.0, 10.0, 10.0];
        let rec = run.integrate().unwrap();
        let start = rec.events[0];
        assert_eq!(start.kind, EventKind::Start);
        assert!(start.k1 > 0.0 && start.k2 < 0.0);
        assert_eq!(start.to, Mode::Stick);
    }
}

#[test]
fn events_never_repeat_at_one_instant() {
    for method in METHODS {
        let rec = paper_run_with(1.5, 3.0, method).integrate().unwrap();
        for w in rec.events.windows(2) {
            assert!(
                w[1].t > w[0].t,
                "{method:?}: events at {} and {} out of order",
                w[0].t,
                w[1].t
            );
            assert!(
                !(w[1].t - w[0].t < 1e-12 && w[1].kind == w[0].kind),
                "{method:?}: event {:?} repeated at t = {}",
                w[1].kind,
                w[1].t
            );
        }
    }
}

/// A grazing case found in the paper's map: at f0 = 4 the flow crosses into
/// Omega1 with K1 just below 0 and turning up, so it returns to Sigma within
/// about 1e-5 time units. Missing that return once left the flow in Omega1
/// above Sigma; the ensemble scheme (an independent algorithm) agrees with
/// the fixed reference to 1e-5 in duty.
#[test]
fn short_excursions_after_a_crossing_are_resolved() {
    for method in METHODS {
        let o = observe_with(1.5, 4.0, method);
        assert_eq!(o.regime, Regime::StickSlip);
        assert!(
            o.x3_max < 11.0,
            "{method:?}: the flow escaped: x3 max {}",
            o.x3_max
        );
    }
}

/// Where stick-slip turns into permanent stick (fs = 1.95885, f0 = 2.8268,
/// on the default map's boundary), some free phases last a few
/// thousandths of a period, a fraction of one Taylor step. The Taylor
/// method at rtol 1e-10 and 1e-12 must see them (the duty of Dormand–Prince
/// at 1e-12 to 1e-8); missing the return to Sigma once left the flow in
/// Omega2 below Sigma for good.
#[test]
fn free_phases_shorter_than_a_step_are_resolved() {
    let mut tight = paper_run_with(1.95885, 2.826771653543307, Method::Dopri5);
    tight.solver.rtol = 1e-12;
    tight.solver.atol = 1e-14;
    let want = tight.integrate().unwrap();
    assert_eq!(want.observables.regime, Regime::StickSlip);
    for rtol in [1e-10, 1e-12] {
        let mut run = tight;
        run.solver.method = Method::Taylor;
        run.solver.rtol = rtol;
        run.solver.atol = rtol * 1e-2;
        let got = run.integrate().unwrap();
        assert_eq!(got.observables.regime, Regime::StickSlip, "rtol {rtol}");
        assert!(
            (got.observables.duty - want.observables.duty).abs() < 1e-8,
            "rtol {rtol}: duty {} vs {}",
            got.observables.duty,
            want.observables.duty
        );
        let o = got.observables;
        assert!(
            o.x3_max < 11.0,
            "rtol {rtol}: the flow escaped: x3 max {}",
            o.x3_max
        );
    }
}

/// The Taylor method against Dormand–Prince at a far tighter tolerance, on
/// the paper's system with both backlash laws across the regimes: the same
/// events in the same order at the same times, the stroboscopic samples,
/// the duty and the extremes to well within the tolerance they were asked
/// for.
#[test]
fn taylor_agrees_with_a_tight_dormand_prince() {
    for backlash in [Backlash::Cubic, Backlash::Deadzone] {
        for (fs, f0) in [(0.1, 2.1), (1.0, 3.0), (1.5, 3.5), (2.0, 4.0), (2.8, 4.8)] {
            let mut run = paper_run_with(fs, f0, Method::Dopri5);
            run.backlash = backlash;
            run.horizon = Horizon::from_times(40.0, 20.0, run.params.period());
            let mut tight = run;
            tight.solver.rtol = 1e-13;
            tight.solver.atol = 1e-15;
            let want = tight.integrate().unwrap();
            run.solver.method = Method::Taylor;
            let got = run.integrate().unwrap();
            let at = format!("{backlash:?} fs {fs} f0 {f0}");
            assert_eq!(got.events.len(), want.events.len(), "{at}");
            for (a, b) in got.events.iter().zip(&want.events) {
                assert_eq!((a.kind, a.to), (b.kind, b.to), "{at}: at t = {}", b.t);
                assert!(
                    (a.t - b.t).abs() < 1e-8,
                    "{at}: event at {} vs {}",
                    a.t,
                    b.t
                );
            }
            for (p, q) in got.strobe.iter().zip(&want.strobe) {
                for i in 0..3 {
                    assert!((p[i] - q[i]).abs() < 1e-8, "{at}: strobe {p:?} vs {q:?}");
                }
            }
            let (a, b) = (got.observables, want.observables);
            assert_eq!(a.regime, b.regime, "{at}");
            assert!(
                (a.duty - b.duty).abs() < 1e-8,
                "{at}: duty {} vs {}",
                a.duty,
                b.duty
            );
            // The series' extremes are its turning points; Dormand–Prince
            // samples its quartic 8 times a step (within about 1e-7 here,
            // 3e-6 at rtol 1e-10).
            let extremes =
                |o: &Observables| [o.x1_min, o.x1_max, o.x2_min, o.x2_max, o.x3_min, o.x3_max];
            for (p, q) in extremes(&a).iter().zip(extremes(&b)) {
                assert!(
                    (p - q).abs() < 1e-6,
                    "{at}: extremes {:?} vs {:?}",
                    extremes(&a),
                    extremes(&b)
                );
            }
        }
    }
}

#[test]
fn failures_are_structured_errors() {
    for method in METHODS {
        failures_are_structured_errors_with(method);
    }
}

fn failures_are_structured_errors_with(method: Method) {
    let mut run = paper_run_with(1.5, 3.0, method);
    run.params.k1 = -10.0; // a repelling cubic spring: finite-time blow-up
    run.params.k2 = -10.0;
    // A blow-up is flagged, as the ensemble flags it, not an error.
    let o = run.integrate().unwrap().observables;
    assert!(o.flags.diverged && o.duty.is_nan(), "{o:?}");
    assert_eq!(o.regime, Regime::Diverged);
    run.params.mu2 = -1000.0; // so fast that the steps underflow first
    assert!(run.integrate().unwrap().observables.flags.diverged);
    assert!(matches!(
        SolverConfig::new(0.0, 1e-12, 0.1),
        Err(ReferenceError::InvalidOption { name: "rtol", .. })
    ));
    let mut run = paper_run_with(1.5, 3.0, method);
    run.solver.rtol = 1e-300;
    run.solver.atol = 1e-300;
    assert!(matches!(
        run.integrate(),
        Err(ReferenceError::StepSizeTooSmall { .. })
    ));
    // Steps forced far below what the flow needs run out of budget.
    let mut run = paper_run_with(1.5, 3.0, method);
    run.horizon = Horizon {
        transient_periods: 0,
        window_periods: 2,
    };
    run.solver.h_max = run.params.period() / 200_000.0;
    assert!(matches!(
        run.integrate(),
        Err(ReferenceError::StepBudget { .. })
    ));
}

/// With steps as long as a whole forcing period, several events (arrival,
/// stick exit, the next arrival) fall inside one step; each is located and
/// applied in turn, and the result matches the default step limit.
#[test]
fn several_events_inside_one_step_are_all_applied() {
    let base = paper_run(1.5, 3.0);
    several_events_inside_one_step_with(base);
    // The Taylor method's steps are long already: one period makes them
    // longer still.
    several_events_inside_one_step_with(Run {
        solver: SolverConfig {
            method: Method::Taylor,
            ..base.solver
        },
        ..base
    });
}

fn several_events_inside_one_step_with(base: Run) {
    let mut long = base;
    long.solver.h_max = base.params.period();
    let (a, b) = (base.integrate().unwrap(), long.integrate().unwrap());
    assert_eq!(a.observables.regime, b.observables.regime);
    assert_eq!(
        a.observables.stick_per_period,
        b.observables.stick_per_period
    );
    assert!(
        (a.observables.duty - b.observables.duty).abs() < 1e-6,
        "{} vs {}",
        a.observables.duty,
        b.observables.duty
    );
}
