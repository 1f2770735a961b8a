//! The Filippov driver: one reference run from its start to its end, a
//! mode at a time. The solver integrates the mode's field up to its next
//! event, stroboscopic time or the end, tallying the observables and
//! taking samples along each step's dense output; at each event the rules
//! of [`super::filippov`] give the next mode, the state and the step limit.

use super::filippov::{self, Cascade};
use super::{
    taylor, Arming, DenseStep, Event, EventKind, EventSpec, Field, Method, Record, ReferenceError,
    Run, Sample, Solver, Stop, Vector, STEPS_PER_PERIOD_BUDGET,
};
use crate::core::model::{self, Backlash, Coeffs, Mode};
use crate::core::observe::{Flags, PeriodDetector, Tally, RUNAWAY};
use crate::core::spectrum::{Lyapunov, Tangent};

/// How many samples are taken between two looks at whether to stop.
const HALT_EVERY: usize = 4096;

/// The field of one mode, as the Filippov driver hands it to the solver:
/// the state's, and with N = 12 the tangent basis moved by the mode's
/// Jacobian; the state's Taylor series for [`Method::Taylor`].
struct ModeField<'a> {
    c: &'a Coeffs<f64>,
    backlash: Backlash,
    mode: Mode,
    /// g' where x1 sits exactly on a kink of the dead zone.
    kink_slope: f64,
}

impl<const N: usize> Field<N> for ModeField<'_> {
    fn at(&self, _t: f64, forcing_sin: f64, v: &Vector<N>) -> Vector<N> {
        let (c, bl) = (self.c, self.backlash);
        let x = [v[0], v[1], v[2]];
        let mut out = Vector::<N>::zeros();
        let fx = model::field_dyn(c, bl, x, self.mode, forcing_sin);
        for i in 0..3 {
            out[i] = fx[i];
        }
        if N == 12 {
            let dg = match bl {
                Backlash::Deadzone if x[0].abs() == 1.0 => self.kink_slope,
                _ => model::dg_dyn(bl, x[0]),
            };
            let jac = model::Jacobian::at(c, x, self.mode.friction_sign(), dg);
            for j in 0..3 {
                let w = [v[3 + 3 * j], v[4 + 3 * j], v[5 + 3 * j]];
                let jw = jac.apply(c, w);
                for i in 0..3 {
                    out[3 + 3 * j + i] = jw[i];
                }
            }
        }
        out
    }

    fn series(&self, v: &Vector<N>, omega: f64, sin0: f64, cos0: f64) -> Option<taylor::Series> {
        (N == 3).then(|| {
            let x = [v[0], v[1], v[2]];
            taylor::series(self.c, self.backlash, self.mode, x, sin0, cos0, omega)
        })
    }
}

/// One run under way, for the state alone (N = 3) or with a tangent basis
/// (N = 12).
pub(super) struct Driver<'r, 's, const N: usize> {
    run: &'r Run,
    pub c: Coeffs<f64>,
    period: f64,
    /// The window, [t_w0, t_w1), and the end of the run.
    t_w0: f64,
    t_w1: f64,
    t_end: f64,
    /// |K| below this is a tangency.
    tangency: f64,
    pub mode: Mode,
    /// g' where x1 sits exactly on a kink of the dead zone (after a kink
    /// event): the slope of the side the flow moves into.
    kink_slope: f64,
    tangent: Tangent<f64>,
    solver: Solver<N>,
    events: Vec<Event>,
    samples: Vec<Sample>,
    /// Where samples go as they are taken (else to `samples`); it says
    /// whether to go on.
    on_sample: Option<&'s mut dyn FnMut(&Sample) -> bool>,
    /// Whether the run is to stop (asked between periods, and every
    /// [`HALT_EVERY`] samples).
    halt: &'s dyn Fn() -> bool,
    /// A sample's taker said stop, or `halt` did.
    stopped: bool,
    next_sample: usize,
    strobe: Vec<[f64; 3]>,
    detector: PeriodDetector<f64>,
    tally: Tally<f64>,
    cascade: Cascade,
}

impl<'r, 's, const N: usize> Driver<'r, 's, N> {
    const SPECTRUM: bool = N == 12;

    /// The run at its start: on Sigma in the mode the rule gives, else on
    /// its side, with the tangent basis (N = 12) at the identity.
    pub fn start(
        run: &'r Run,
        on_sample: Option<&'s mut dyn FnMut(&Sample) -> bool>,
        halt: &'s dyn Fn() -> bool,
    ) -> Self {
        let p = run.params;
        let c: Coeffs<f64> = p.coeffs();
        let period = p.period();
        let t_w0 = run.horizon.transient_periods as f64 * period;
        let t_w1 = run.horizon.total_periods() as f64 * period;
        let t_end = run.t_end.max(t_w1);
        let tangency = filippov::TANGENCY * (1.0 + p.fs);
        let mut x = Vector::<N>::zeros();
        for i in 0..3 {
            x[i] = run.x0[i];
        }
        let mode = if p.rl * x[2] == p.v {
            let forcing = (p.omega * run.t0).sin();
            model::sigma_rule_tangent(&p, run.backlash, run.x0, forcing, tangency)
        } else {
            Mode::of_side(p.rl, p.v, x[2])
        };
        let window_starts = run.horizon.transient_periods == 0;
        let tangent = Tangent::<f64>::start(mode == Mode::Stick, window_starts);
        if Self::SPECTRUM {
            for (j, b) in tangent.basis.iter().enumerate() {
                for i in 0..3 {
                    x[3 + 3 * j + i] = b[i];
                }
            }
        }
        // The Taylor series covers the state, not its variational equations.
        let mut cfg = run.solver;
        if Self::SPECTRUM {
            cfg.method = Method::Dopri5;
        }
        let mut solver = Solver::new(cfg, run.t0, x);
        solver.omega = p.omega;
        let periods = ((t_end - run.t0) / period).ceil().max(0.0) + 1.0;
        solver.budget = (periods * STEPS_PER_PERIOD_BUDGET as f64).min(u64::MAX as f64) as u64;
        let mut driver = Self {
            run,
            c,
            period,
            t_w0,
            t_w1,
            t_end,
            tangency,
            mode,
            kink_slope: 1.0,
            tangent,
            solver,
            events: Vec::new(),
            samples: Vec::new(),
            on_sample,
            halt,
            stopped: false,
            next_sample: run.dt_out.map_or(0, |dt| (run.t0 / dt).ceil() as usize),
            strobe: Vec::new(),
            detector: PeriodDetector::default(),
            tally: Tally::default(),
            cascade: Cascade::default(),
        };
        let start = driver.event(run.t0, EventKind::Start, mode, &x);
        driver.events.push(start);
        driver
    }

    fn event(&self, t: f64, kind: EventKind, from: Mode, x: &Vector<N>) -> Event {
        let (k1, k2) = model::k_rates_dyn(&self.c, self.run.backlash, [x[0], x[1], x[2]]);
        let to = self.mode;
        let x = [x[0], x[1], x[2]];
        Event {
            t,
            kind,
            from,
            to,
            x,
            k1,
            k2,
        }
    }

    /// Integrates the current mode, watching `specs`, up to its first
    /// event (its index in `specs`), or to the end (`None`; also where
    /// the run diverges, which is flagged and ends it, as an ensemble
    /// instance does).
    pub fn until_event(&mut self, specs: &[EventSpec<N>]) -> Result<Option<usize>, ReferenceError> {
        let mut arming = Arming::new(specs, self.solver.t, &self.solver.x);
        let coeffs = self.c;
        let f = ModeField {
            c: &coeffs,
            backlash: self.run.backlash,
            mode: self.mode,
            kink_slope: self.kink_slope,
        };
        let (period, t_end) = (self.period, self.t_end);
        loop {
            // Land exactly on every stroboscopic time nT.
            let n_next = (self.solver.t / period * (1.0 + 1e-14)).floor() as u64 + 1;
            let t_stop = (n_next as f64 * period).min(t_end);
            let (t_w0, t_w1, mode) = (self.t_w0, self.t_w1, self.mode);
            let (c, bl, dt_out) = (&self.c, self.run.backlash, self.run.dt_out);
            let tally = &mut self.tally;
            let next_sample = &mut self.next_sample;
            let (samples, on_sample) = (&mut self.samples, &mut self.on_sample);
            let (halt, stopped) = (self.halt, &mut self.stopped);
            let on_step = |d: &DenseStep<N>, t1: f64| {
                let (a, b) = (d.t0.max(t_w0), t1.min(t_w1));
                if b > a {
                    if mode == Mode::Stick {
                        tally.stuck_for(0, b - a);
                    } else {
                        tally.free(0);
                    }
                    d.extremes(t1, t_w0, t_w1, |s| tally.extrema(0, [s[0], s[1], s[2]]));
                }
                let Some(dt) = dt_out else { return };
                while !*stopped {
                    let ts = *next_sample as f64 * dt;
                    if ts >= t1 || ts > t_end {
                        break;
                    }
                    let s = d.at(ts);
                    let (k1, k2) = model::k_rates_dyn(c, bl, [s[0], s[1], s[2]]);
                    let sample = Sample {
                        t: ts,
                        x: [s[0], s[1], s[2]],
                        mode,
                        k1,
                        k2,
                    };
                    match on_sample.as_mut() {
                        Some(f) => *stopped |= !f(&sample),
                        None => samples.push(sample),
                    }
                    *next_sample += 1;
                    if (*next_sample).is_multiple_of(HALT_EVERY) {
                        *stopped |= halt();
                    }
                }
            };
            let solver = &mut self.solver;
            match solver.advance(&f, t_stop, specs, &mut arming, on_step) {
                Ok(Stop::Event { index }) => return Ok(Some(index)),
                Ok(Stop::Reached) => {}
                Err(ReferenceError::Diverged { .. }) => {
                    self.tally.flag(0, Flags::DIVERGED);
                    return Ok(None);
                }
                // A step that underflows where the state moves faster
                // than RUNAWAY per unit time is a blow-up in finite time.
                Err(ReferenceError::StepSizeTooSmall { .. })
                    if solver
                        .field_here(&f)
                        .iter()
                        .take(3)
                        .any(|v| v.is_nan() || v.abs() >= RUNAWAY) =>
                {
                    self.tally.flag(0, Flags::DIVERGED);
                    return Ok(None);
                }
                Err(e) => return Err(e),
            }
            self.stopped |= (self.halt)();
            if self.stopped {
                return Err(ReferenceError::Stopped { t: self.solver.t });
            }
            self.at_strobe();
            if self.solver.t >= t_end {
                return Ok(None);
            }
        }
    }

    /// Where the solver stopped on a stroboscopic time n T: the state to
    /// the window's samples, and the tangent basis re-orthonormalised.
    fn at_strobe(&mut self) {
        let (t, period, horizon) = (self.solver.t, self.period, self.run.horizon);
        let n = (t / period).round();
        if (t - n * period).abs() > 1e-9 * period {
            return;
        }
        let n = n as u32;
        if n >= horizon.transient_periods && n < horizon.total_periods() {
            let s = [self.solver.x[0], self.solver.x[1], self.solver.x[2]];
            self.strobe.push(s);
            self.detector.push(s);
        }
        if Self::SPECTRUM && n > 0 && n <= horizon.total_periods() {
            let stuck = self.mode == Mode::Stick;
            filippov::tangent_at_strobe(&mut self.tangent, &mut self.solver.x, n, horizon, stuck);
            let x = self.solver.x;
            self.solver.reset(t, x);
        }
    }

    /// Applies the rules of the model at the solver's event `index`.
    pub fn at_event(&mut self, index: usize) -> Result<(), ReferenceError> {
        let (p, bl) = (&self.run.params, self.run.backlash);
        let t = self.solver.t;
        let mut x = self.solver.x;
        let from = self.mode;
        let in_window = t >= self.t_w0 && t < self.t_w1;
        let forcing = (p.omega * t).sin();
        let state = [x[0], x[1], x[2]];
        let d = filippov::decide(p, bl, from, index, state, forcing, self.tangency);
        for i in 0..3 {
            x[i] = d.x[i];
        }
        self.mode = d.mode;
        self.kink_slope = d.kink_slope.unwrap_or(self.kink_slope);
        let at_sigma = matches!(d.kind, EventKind::Cross | EventKind::StickEntry);
        if in_window && (at_sigma || d.kind == EventKind::Graze) {
            self.tally.arrival(0, d.mode == Mode::Stick, d.mode != from);
        }
        if Self::SPECTRUM && at_sigma {
            let grazes = filippov::saltation(&self.c, bl, &mut x, from, d.mode);
            if in_window {
                self.tangent.collapses += (d.mode == Mode::Stick) as u32;
                self.tangent.grazings += grazes as u32;
            }
        }
        let e = self.event(t, d.kind, from, &x);
        self.events.push(e);
        self.cascade.note(t)?;
        self.solver.reset(t, x);
        let rates = (e.k1, e.k2);
        let h_max = self.run.solver.h_max;
        if let Some(h) = filippov::step_limit(p, bl, &d, rates, forcing, self.tangency, h_max) {
            self.solver.limit_next_step(h);
        }
        Ok(())
    }

    /// The record of the run: its events, samples, window and observables.
    pub fn finish(self) -> Record {
        let window = self.t_w1 - self.t_w0;
        let horizon = self.run.horizon;
        let period = self.detector.period();
        let mut observables = self
            .tally
            .observables(0, window, horizon.window_periods, period);
        if Self::SPECTRUM {
            let t = &self.tangent;
            observables.lyapunov =
                Some(Lyapunov::new(t.exponents(window), t.collapses, t.grazings));
        }
        Record {
            events: self.events,
            samples: self.samples,
            strobe: self.strobe,
            observables,
            end: [self.solver.x[0], self.solver.x[1], self.solver.x[2]],
            accepted_steps: self.solver.accepted_steps,
            rejected_steps: self.solver.rejected_steps,
        }
    }
}
