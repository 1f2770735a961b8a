//! The reference integrator: adaptive Dormand–Prince 5(4) with Hairer's
//! dense output (f64, nalgebra), event location on the dense output with a
//! direction filter, and the Filippov driver that applies the model's rules
//! at every event. It is the ground truth every ensemble result is checked
//! against.

mod driver;
mod filippov;
pub mod system;
pub mod taylor;

use crate::core::model::{self, Backlash, Mode, Params};
use crate::core::observe::{Horizon, Observables, RUNAWAY};
use nalgebra::{SVector, Vector3};
use serde::Serialize;

/// The state vector (x1, x2, x3).
pub type State = Vector3<f64>;

/// A vector the solver integrates: the state, or the state followed by a
/// tangent basis (`N` = 12) for the variational equations.
pub(crate) type Vector<const N: usize> = SVector<f64, N>;

/// Why the reference integrator could not go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// The error control drove the step below what f64 can resolve.
    #[error("step size underflow at t = {t}: h = {h:e}")]
    StepSizeTooSmall { t: f64, h: f64 },
    /// More steps than the run's budget (a flow that chatters).
    #[error("more than {steps} steps by t = {t} (at most {per_period} per forcing period)")]
    StepBudget { t: f64, steps: u64, per_period: u64 },
    /// The state became non-finite or ran away past the runaway bound.
    #[error("the state diverged at t = {t}")]
    Diverged { t: f64 },
    /// Events kept firing at one instant (a Zeno-like cascade).
    #[error("{count} events at one instant near t = {t}")]
    EventCascade { t: f64, count: u32 },
    /// Whoever watched the run asked it to stop, or could take no more
    /// of its samples.
    #[error("the run was stopped at t = {t}")]
    Stopped { t: f64 },
    /// A tolerance or option that makes no sense.
    #[error("{name} = {value} is invalid: {why}")]
    InvalidOption {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
}

/// How the solver steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Dormand–Prince 5(4) with Hairer's quartic dense output, for any field.
    #[default]
    Dopri5,
    /// The Taylor series of the solution to order `taylor::ORDER`, for
    /// the model's state (not its variational equations); several times
    /// faster at the reference's tolerance.
    Taylor,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Dopri5 => "dopri5",
            Method::Taylor => "taylor",
        }
    }
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolverConfig {
    pub method: Method,
    pub rtol: f64,
    pub atol: f64,
    /// Largest step. Dormand–Prince brackets events on 8 samples a step, so
    /// events closer together than about h_max / 8 may merge; a Taylor step
    /// is scanned to 1/4096 of its length.
    pub h_max: f64,
    /// Take fixed steps of this size instead of adapting (for order tests).
    pub fixed_step: Option<f64>,
}

impl SolverConfig {
    pub fn new(rtol: f64, atol: f64, h_max: f64) -> Result<Self, ReferenceError> {
        let bad = |name, value: f64| ReferenceError::InvalidOption {
            name,
            value,
            why: "must be a finite number > 0",
        };
        if !(rtol.is_finite() && rtol > 0.0) {
            return Err(bad("rtol", rtol));
        }
        if !(atol.is_finite() && atol > 0.0) {
            return Err(bad("atol", atol));
        }
        if !(h_max.is_finite() && h_max > 0.0) {
            return Err(bad("h_max", h_max));
        }
        Ok(Self {
            method: Method::Dopri5,
            rtol,
            atol,
            h_max,
            fixed_step: None,
        })
    }

    /// Tolerances for the model with `params`: the step is capped at a
    /// sixteenth of the forcing period, so that the 8 event samples of a
    /// step resolve events closer than T/100.
    pub fn for_params(params: &Params, rtol: f64, atol: f64) -> Result<Self, ReferenceError> {
        Self::for_method(params, rtol, atol, Method::Dopri5)
    }

    /// [`SolverConfig::for_params`] stepping by `method`. A Taylor step's
    /// events are scanned to 1/4096 of the step whatever its length
    /// (`TAYLOR_EVENT_DEPTH`), so its cap is an eighth of the period: it
    /// only bounds how far one series reaches (at rtol 1e-10 the series
    /// rarely reach further).
    pub fn for_method(
        params: &Params,
        rtol: f64,
        atol: f64,
        method: Method,
    ) -> Result<Self, ReferenceError> {
        let h_max = match method {
            Method::Dopri5 => params.period() / 16.0,
            Method::Taylor => params.period() / 8.0,
        };
        Ok(Self {
            method,
            ..Self::new(rtol, atol, h_max)?
        })
    }
}

// Dormand–Prince 5(4) tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output (Hairer, Nørsett & Wanner, dopri5 `contd5`).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// The dense output of one accepted step, for theta in [0, 1].
#[derive(Debug, Clone, Copy)]
pub struct DenseStep<const N: usize = 3> {
    pub t0: f64,
    pub h: f64,
    interpolant: Interpolant<N>,
}

// One lives on the stack per step; a boxed series would allocate per step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
enum Interpolant<const N: usize> {
    /// Hairer's quartic in theta (Dormand–Prince).
    Quartic([Vector<N>; 5]),
    /// The solution's Taylor series in tau = theta h (the state only).
    Series(taylor::Series),
}

impl<const N: usize> DenseStep<N> {
    /// The state at t0 + theta h.
    pub(crate) fn at_theta(&self, theta: f64) -> Vector<N> {
        match &self.interpolant {
            Interpolant::Quartic(r) => {
                let th1 = 1.0 - theta;
                r[0] + (r[1] + (r[2] + (r[3] + r[4] * th1) * theta) * th1) * theta
            }
            Interpolant::Series(series) => {
                let x = taylor::eval(&series.state, theta * self.h);
                Vector::from_fn(|i, _| x[i])
            }
        }
    }

    /// The state at time t, inside the step.
    pub(crate) fn at(&self, t: f64) -> Vector<N> {
        self.at_theta((t - self.t0) / self.h)
    }

    /// Visits points of the step (cut at `t1`) whose componentwise extremes
    /// are the state's over the part of it in [lo, hi]: for the quartic its
    /// nine samples there, for a series the two ends and each component's
    /// turning points between them, where its rate changes sign between
    /// `TURNING_PARTS` + 1 points (two turning points closer than that, a
    /// bump that small, may go unseen).
    pub(crate) fn extremes(&self, t1: f64, lo: f64, hi: f64, mut visit: impl FnMut(Vector<N>)) {
        match &self.interpolant {
            Interpolant::Quartic(_) => {
                for j in 0..=EVENT_SAMPLES {
                    let t = self.t0 + (t1 - self.t0) * j as f64 / EVENT_SAMPLES as f64;
                    if (lo..=hi).contains(&t) {
                        visit(self.at(t));
                    }
                }
            }
            Interpolant::Series(series) => {
                let (ta, tb) = (self.t0.max(lo), t1.min(hi));
                if tb < ta {
                    return;
                }
                visit(self.at(ta));
                visit(self.at(tb));
                // The state's rate, and its sign at TURNING_PARTS + 1 points.
                let rate: taylor::Coefficients = std::array::from_fn(|k| {
                    let c = series.state.get(k + 1).copied().unwrap_or_default();
                    c.map(|v| (k + 1) as f64 * v)
                });
                let (ua, ub) = (ta - self.t0, tb - self.t0);
                let taus: [f64; TURNING_PARTS + 1] =
                    std::array::from_fn(|j| ua + (ub - ua) * j as f64 / TURNING_PARTS as f64);
                let rates = taus.map(|tau| taylor::eval(&rate, tau));
                for j in 0..TURNING_PARTS {
                    for i in 0..3 {
                        let (r0, r1) = (rates[j][i], rates[j + 1][i]);
                        if r0 != 0.0 && r0 * r1 <= 0.0 {
                            let ri: taylor::Scalar = std::array::from_fn(|k| rate[k][i]);
                            let side = r0.signum();
                            let at = |tau: f64| taylor::eval_scalar(&ri, tau) * side;
                            visit(self.at(self.t0 + bracketed_root(at, taus[j], taus[j + 1])));
                        }
                    }
                }
            }
        }
    }
}

/// Which way an event function must cross zero to fire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    Rising,
    Falling,
    Either,
}

/// A field the solver integrates: its value at a stage, given the time and
/// the forcing sin(omega t) there, and where it has one the recurrence of
/// its solution's Taylor series (which [`Method::Taylor`] needs). Every
/// closure `(t, sin omega t, x) -> x'` is a field without one.
pub trait Field<const N: usize> {
    fn at(&self, t: f64, forcing_sin: f64, x: &Vector<N>) -> Vector<N>;

    /// The solution's Taylor coefficients from `x`, given the forcing's
    /// angular frequency and sin and cos of omega t there.
    fn series(
        &self,
        _x: &Vector<N>,
        _omega: f64,
        _sin0: f64,
        _cos0: f64,
    ) -> Option<taylor::Series> {
        None
    }
}

impl<F: Fn(f64, f64, &Vector<N>) -> Vector<N>, const N: usize> Field<N> for F {
    fn at(&self, t: f64, forcing_sin: f64, x: &Vector<N>) -> Vector<N> {
        self(t, forcing_sin, x)
    }
}

/// An event function g(x) and its direction filter.
pub struct EventSpec<'a, const N: usize = 3> {
    /// g(t, x).
    pub g: &'a dyn Fn(f64, &Vector<N>) -> f64,
    pub direction: Direction,
    /// Which of the model's functions g is, where it is one: a Taylor step
    /// then scans g's own series (`TAYLOR_EVENT_DEPTH`).
    pub model: Option<taylor::ModelEvent>,
}

/// Per-event arming. An event only fires after its function has been
/// strictly on the pre-event side: a restart on the zero set of the event
/// just handled (g = 0 there) can therefore never re-detect it.
#[derive(Debug, Clone)]
pub struct Arming {
    /// The sign of g on the armed side, or 0 while disarmed.
    side: Vec<f64>,
}

impl Arming {
    pub fn new<const N: usize>(events: &[EventSpec<N>], t: f64, x: &Vector<N>) -> Self {
        let mut a = Self {
            side: vec![0.0; events.len()],
        };
        for (i, e) in events.iter().enumerate() {
            a.update(i, e.direction, (e.g)(t, x));
        }
        a
    }

    fn update(&mut self, i: usize, dir: Direction, g: f64) {
        let side = match dir {
            Direction::Rising if g < 0.0 => -1.0,
            Direction::Falling if g > 0.0 => 1.0,
            Direction::Either if g != 0.0 => g.signum(),
            _ => return,
        };
        self.side[i] = side;
    }

    /// Disarms event `i`, e.g. the one just applied, whose function is zero
    /// (to rounding) at the restart point.
    pub fn disarm(&mut self, i: usize) {
        self.side[i] = 0.0;
    }

    /// Whether g fires given the armed side.
    fn fires(&self, i: usize, g: f64) -> bool {
        let s = self.side[i];
        s != 0.0 && (g * s <= 0.0)
    }
}

/// How [`Solver::advance`] stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// It reached the requested time.
    Reached,
    /// Event `index` fired at the solver's current (t, x).
    Event { index: usize },
}

/// The adaptive solver state: time, state, next step size and the
/// first-same-as-last derivative.
pub struct Solver<const N: usize = 3> {
    pub cfg: SolverConfig,
    /// The angular frequency of the forcing: the field is handed
    /// sin(omega t) at each stage (0 without forcing).
    pub omega: f64,
    pub t: f64,
    pub x: Vector<N>,
    h: f64,
    k1: Option<Vector<N>>,
    pub accepted_steps: u64,
    pub rejected_steps: u64,
    /// Steps (accepted and rejected) it may take before giving up.
    pub budget: u64,
    /// How many leading components are the state (the rest, a tangent
    /// basis, is only checked to be finite).
    pub(crate) state_len: usize,
}

/// Steps per forcing period a run may take: about 200 are usual, so a run
/// that needs this many chatters on an event and would never end.
pub(crate) const STEPS_PER_PERIOD_BUDGET: u64 = 100_000;

/// Sub-samples of the dense output per step used to bracket events.
const EVENT_SAMPLES: usize = 8;
/// Parts of a Taylor step in which the state's turning points are looked
/// for (for its extremes).
const TURNING_PARTS: usize = 4;
/// How often a Taylor step is halved, at most, to look for an event
/// function's zero: down to 1/4096 of the step (about T / 65,000 at the
/// step cap), where a free phase closing to nothing still shows.
pub(crate) const TAYLOR_EVENT_DEPTH: u32 = 12;
/// Most event functions watched at once (K1, K2 and the two kinks).
const MAX_EVENTS: usize = 4;

impl<const N: usize> Solver<N> {
    pub fn new(cfg: SolverConfig, t0: f64, x0: Vector<N>) -> Self {
        // Dormand–Prince starts small and grows; a Taylor step takes its
        // size from its series.
        let h = match cfg.method {
            Method::Dopri5 => cfg.fixed_step.unwrap_or(cfg.h_max * 1e-3),
            Method::Taylor => f64::INFINITY,
        };
        Self {
            cfg,
            omega: 0.0,
            t: t0,
            x: x0,
            h,
            k1: None,
            accepted_steps: 0,
            rejected_steps: 0,
            budget: u64::MAX,
            state_len: 3,
        }
    }

    /// Caps the next step (to resolve a short excursion after an event).
    pub(crate) fn limit_next_step(&mut self, h: f64) {
        self.h = self.h.min(h);
    }

    /// Restarts from a new state (after an event changed the state or the field).
    pub(crate) fn reset(&mut self, t: f64, x: Vector<N>) {
        self.t = t;
        self.x = x;
        self.k1 = None;
    }

    /// The field at the current (t, x).
    fn field_here(&self, f: &impl Field<N>) -> Vector<N> {
        f.at(self.t, (self.omega * self.t).sin(), &self.x)
    }

    /// One Dormand–Prince step of size h from (t, x); returns the new state,
    /// the scaled error norm, the FSAL derivative and the dense output.
    fn try_step(
        &self,
        f: &impl Field<N>,
        k1: Vector<N>,
        h: f64,
    ) -> (Vector<N>, f64, Vector<N>, DenseStep<N>) {
        let (t, x) = (self.t, self.x);
        let stage = |t: f64, y: &Vector<N>| f.at(t, (self.omega * t).sin(), y);
        let k2 = stage(t + C2 * h, &(x + k1 * (h * A21)));
        let k3 = stage(t + C3 * h, &(x + (k1 * A31 + k2 * A32) * h));
        let k4 = stage(t + C4 * h, &(x + (k1 * A41 + k2 * A42 + k3 * A43) * h));
        let k5 = stage(
            t + C5 * h,
            &(x + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h),
        );
        let k6 = stage(
            t + h,
            &(x + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h),
        );
        let y = x + (k1 * A71 + k3 * A73 + k4 * A74 + k5 * A75 + k6 * A76) * h;
        let k7 = stage(t + h, &y);
        let err = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h;
        let mut sum = 0.0;
        for i in 0..N {
            let sc = self.cfg.atol + self.cfg.rtol * x[i].abs().max(y[i].abs());
            sum += (err[i] / sc).powi(2);
        }
        let norm = (sum / N as f64).sqrt();
        let ydiff = y - x;
        let bspl = k1 * h - ydiff;
        let dense = DenseStep {
            t0: t,
            h,
            interpolant: Interpolant::Quartic([
                x,
                ydiff,
                bspl,
                ydiff - k7 * h - bspl,
                (k1 * D1 + k3 * D3 + k4 * D4 + k5 * D5 + k6 * D6 + k7 * D7) * h,
            ]),
        };
        (y, norm, k7, dense)
    }

    /// Integrates the field `f` from the current time to `t_stop`, or to the
    /// first event that fires, whichever comes first. `on_step` sees the
    /// dense output of every accepted step, cut at the event if one fired.
    pub fn advance(
        &mut self,
        f: &impl Field<N>,
        t_stop: f64,
        events: &[EventSpec<N>],
        arming: &mut Arming,
        mut on_step: impl FnMut(&DenseStep<N>, f64),
    ) -> Result<Stop, ReferenceError> {
        while self.t < t_stop {
            if self.accepted_steps + self.rejected_steps > self.budget {
                return Err(ReferenceError::StepBudget {
                    t: self.t,
                    steps: self.budget,
                    per_period: STEPS_PER_PERIOD_BUDGET,
                });
            }
            let step = match self.cfg.method {
                Method::Dopri5 => self.dopri_step(f, t_stop)?,
                Method::Taylor => Some(self.taylor_step(f, t_stop)?),
            };
            let Some(step) = step else { continue };
            // The state runs away; a tangent basis is only finite.
            let state_len = self.state_len;
            let runs_away =
                |(i, v): (usize, &f64)| !v.is_finite() || (i < state_len && v.abs() >= RUNAWAY);
            if step.y.iter().enumerate().any(runs_away) {
                return Err(ReferenceError::Diverged { t: self.t + step.h });
            }
            self.accepted_steps += 1;
            if let Some(stop) = self.locate(f, &step, events, arming, &mut on_step) {
                return Ok(stop);
            }
            on_step(&step.dense, self.t + step.h);
            self.t = if step.last { t_stop } else { self.t + step.h };
            self.x = step.y;
            self.k1 = step.fsal.map(|(_, k7)| k7);
        }
        Ok(Stop::Reached)
    }

    /// The step toward `t_stop` from a proposed size: the proposal capped
    /// at h_max, stretched to land on `t_stop` when it nearly reaches it.
    /// Returns it and whether it lands there.
    fn step_toward(&self, proposed: f64, t_stop: f64) -> Result<(f64, bool), ReferenceError> {
        let remaining = t_stop - self.t;
        let h = proposed.min(self.cfg.h_max);
        let last = h >= remaining * (1.0 - 1e-12);
        if h <= 1e-14 * self.t.abs().max(1.0) && !last {
            return Err(ReferenceError::StepSizeTooSmall { t: self.t, h });
        }
        Ok(if last { (remaining, true) } else { (h, false) })
    }

    /// One Dormand–Prince step with error control: the accepted step, or
    /// `None` after a rejected one (which shrank the next proposal).
    fn dopri_step(
        &mut self,
        f: &impl Field<N>,
        t_stop: f64,
    ) -> Result<Option<Accepted<N>>, ReferenceError> {
        let k1 = match self.k1 {
            Some(k) => k,
            None => self.field_here(f),
        };
        let (h, last) = self.step_toward(self.h, t_stop)?;
        let (y, norm, k7, dense) = self.try_step(f, k1, h);
        let fixed = self.cfg.fixed_step.is_some();
        if !fixed && (norm.is_nan() || norm > 1.0) {
            self.rejected_steps += 1;
            let fac = if norm.is_finite() {
                (0.9 * norm.powf(-0.2)).max(0.2)
            } else {
                0.1
            };
            self.h = h * fac;
            self.k1 = Some(k1);
            if self.h <= 1e-14 * self.t.abs().max(1.0) {
                return Err(ReferenceError::StepSizeTooSmall {
                    t: self.t,
                    h: self.h,
                });
            }
            return Ok(None);
        }
        if !fixed {
            let fac = if norm > 0.0 {
                (0.9 * norm.powf(-0.2)).clamp(0.2, 10.0)
            } else {
                10.0
            };
            // A step cut short to land on t_stop says nothing about the
            // natural step size; keep the previous one then.
            if !last || fac < 1.0 {
                self.h = h * fac;
            }
        }
        Ok(Some(Accepted {
            y,
            h,
            last,
            dense,
            fsal: Some((k1, k7)),
        }))
    }

    /// One step of the solution's Taylor series, as long as its last two
    /// terms allow at the tolerance (scaled per component as Dormand–Prince
    /// scales its error); a cap from [`Solver::limit_next_step`] holds for
    /// this step only.
    fn taylor_step(
        &mut self,
        f: &impl Field<N>,
        t_stop: f64,
    ) -> Result<Accepted<N>, ReferenceError> {
        let (sin0, cos0) = (self.omega * self.t).sin_cos();
        let series = f
            .series(&self.x, self.omega, sin0, cos0)
            .expect("the Taylor method needs a field with a Taylor series");
        let scale = std::array::from_fn(|i| self.cfg.atol + self.cfg.rtol * self.x[i].abs());
        let natural = taylor::natural_step(&series.state, scale);
        let (h, last) = self.step_toward(natural.min(self.h), t_stop)?;
        self.h = f64::INFINITY;
        let dense = DenseStep {
            t0: self.t,
            h,
            interpolant: Interpolant::Series(series),
        };
        Ok(Accepted {
            y: dense.at_theta(1.0),
            h,
            last,
            dense,
            fsal: None,
        })
    }

    /// Scans an accepted step for the earliest event; on a hit, moves the
    /// solver to the event: with a fresh (5th-order) partial Dormand–Prince
    /// step, or on the Taylor series, which is the solution to the
    /// tolerance throughout its step.
    fn locate(
        &mut self,
        f: &impl Field<N>,
        step: &Accepted<N>,
        events: &[EventSpec<N>],
        arming: &mut Arming,
        on_step: &mut impl FnMut(&DenseStep<N>, f64),
    ) -> Option<Stop> {
        if events.is_empty() {
            return None;
        }
        assert!(
            events.len() <= MAX_EVENTS,
            "{} event functions",
            events.len()
        );
        let dense = &step.dense;
        // On a Taylor step every model event function is scanned on its own
        // series.
        let mut own = [[0.0; taylor::ORDER + 1]; MAX_EVENTS];
        let on_series = match &dense.interpolant {
            Interpolant::Series(s) => events
                .iter()
                .zip(&mut own)
                .all(|(e, o)| e.model.map(|m| *o = s.of(m)).is_some()),
            Interpolant::Quartic(_) => false,
        };
        let found = if on_series {
            first_on_series(&own[..events.len()], dense.h, events, arming)
        } else {
            let thetas = (1..=EVENT_SAMPLES).map(|j| j as f64 / EVENT_SAMPLES as f64);
            let sample = |theta: f64, g: &mut [f64; MAX_EVENTS]| {
                let x = dense.at_theta(theta);
                let t = dense.t0 + theta * dense.h;
                for (gi, e) in g.iter_mut().zip(events) {
                    *gi = (e.g)(t, &x);
                }
            };
            let value = |i: usize, theta: f64| {
                (events[i].g)(dense.t0 + theta * dense.h, &dense.at_theta(theta))
            };
            first_firing(events, arming, &mut 0.0, thetas, sample, value)
        };
        let (theta_ev, index) = found?;
        let t_ev = dense.t0 + theta_ev * dense.h;
        on_step(dense, t_ev);
        let y = match step.fsal {
            // Its state is 5th-order accurate, unlike the quartic.
            Some((k1, _)) => self.try_step(f, k1, theta_ev * dense.h).0,
            None => dense.at_theta(theta_ev),
        };
        self.reset(t_ev, y);
        Some(Stop::Event { index })
    }
}

/// Scans the samples `thetas` of a step, after `prev`, for the first at
/// which an armed event fires, and returns where it fired (the earliest
/// root at that sample) and which. `sample` writes every event function's
/// value at a theta; `value` gives one function's anywhere (for its root).
fn first_firing<const N: usize>(
    events: &[EventSpec<N>],
    arming: &mut Arming,
    prev: &mut f64,
    thetas: impl Iterator<Item = f64>,
    mut sample: impl FnMut(f64, &mut [f64; MAX_EVENTS]),
    value: impl Fn(usize, f64) -> f64,
) -> Option<(f64, usize)> {
    let mut g = [0.0; MAX_EVENTS];
    for theta in thetas {
        sample(theta, &mut g);
        let mut best: Option<(f64, usize)> = None;
        for (i, &gi) in g.iter().enumerate().take(events.len()) {
            if arming.fires(i, gi) {
                let side = arming.side[i];
                let root = bracketed_root(|th| value(i, th) * side, *prev, theta);
                if best.is_none_or(|(b, _)| root < b) {
                    best = Some((root, i));
                }
            }
        }
        if best.is_some() {
            return best;
        }
        for (i, e) in events.iter().enumerate() {
            arming.update(i, e.direction, g[i]);
        }
        *prev = theta;
    }
    None
}

/// [`first_firing`] on the series of the event functions over a Taylor
/// step of length `h`. The step is halved, depth first, down to
/// 2^-[`TAYLOR_EVENT_DEPTH`] of its length, wherever some function may
/// reach zero; a stretch whose ends have the same sign and are farther
/// from zero than the function's largest slope up to its end can bridge
/// keeps that sign throughout, which arming then sees once.
fn first_on_series<const N: usize>(
    series: &[taylor::Scalar],
    h: f64,
    events: &[EventSpec<N>],
    arming: &mut Arming,
) -> Option<(f64, usize)> {
    let scan = SeriesScan { series, h, events };
    let (g0, g1) = (scan.values(0.0), scan.values(1.0));
    scan.first(0.0, 1.0, &g0, &g1, 0, arming, &mut 0.0)
}

/// The event functions' series over one Taylor step.
struct SeriesScan<'a, 'e, const N: usize> {
    series: &'a [taylor::Scalar],
    h: f64,
    events: &'a [EventSpec<'e, N>],
}

impl<const N: usize> SeriesScan<'_, '_, N> {
    fn value(&self, i: usize, theta: f64) -> f64 {
        taylor::eval_scalar(&self.series[i], theta * self.h)
    }

    fn values(&self, theta: f64) -> [f64; MAX_EVENTS] {
        let mut g = [0.0; MAX_EVENTS];
        for (i, gi) in g.iter_mut().enumerate().take(self.series.len()) {
            *gi = self.value(i, theta);
        }
        g
    }

    /// The first firing in [a, b] (everything before a is scanned: `prev`
    /// is a), given the functions' values at its ends.
    #[allow(clippy::too_many_arguments)]
    fn first(
        &self,
        a: f64,
        b: f64,
        ga: &[f64; MAX_EVENTS],
        gb: &[f64; MAX_EVENTS],
        depth: u32,
        arming: &mut Arming,
        prev: &mut f64,
    ) -> Option<(f64, usize)> {
        // The slope bound up to b, in theta.
        let reach = |c: &taylor::Scalar| taylor::slope_bound(c, b * self.h) * self.h * (b - a);
        let clear = self
            .series
            .iter()
            .enumerate()
            .all(|(i, c)| ga[i] * gb[i] > 0.0 && ga[i].abs() + gb[i].abs() > reach(c));
        if clear {
            for (i, e) in self.events.iter().enumerate() {
                arming.update(i, e.direction, gb[i]);
            }
            *prev = b;
            return None;
        }
        if depth == TAYLOR_EVENT_DEPTH {
            let sample = |_: f64, g: &mut [f64; MAX_EVENTS]| *g = *gb;
            let value = |i: usize, theta: f64| self.value(i, theta);
            return first_firing(self.events, arming, prev, std::iter::once(b), sample, value);
        }
        let m = 0.5 * (a + b);
        let gm = self.values(m);
        self.first(a, m, ga, &gm, depth + 1, arming, prev)
            .or_else(|| self.first(m, b, &gm, gb, depth + 1, arming, prev))
    }
}

/// An accepted step: the end state, the step's size, whether it lands on
/// the stop time, its dense output, and for Dormand–Prince its first and
/// last stage derivatives (k1 for a partial step to an event, k7 for FSAL).
struct Accepted<const N: usize> {
    y: Vector<N>,
    h: f64,
    last: bool,
    dense: DenseStep<N>,
    fsal: Option<(Vector<N>, Vector<N>)>,
}

/// The first zero of `g` in [a, b], given g(a) > 0 >= g(b) (Illinois
/// regula falsi, falling back to bisection). Returns the end on the fired
/// side, to near machine precision in theta.
fn bracketed_root(g: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let mut ga = g(a);
    let mut gb = g(b);
    if ga <= 0.0 {
        return a;
    }
    let mut side = 0;
    for _ in 0..200 {
        if b - a <= 4.0 * f64::EPSILON * b.abs().max(1e-3) {
            break;
        }
        let mut m = b - gb * (b - a) / (gb - ga);
        if !(m > a && m < b) {
            m = 0.5 * (a + b);
        }
        let gm = g(m);
        if gm > 0.0 {
            a = m;
            ga = gm;
            if side == 1 {
                gb *= 0.5;
            }
            side = 1;
        } else {
            b = m;
            gb = gm;
            if gm == 0.0 {
                break;
            }
            if side == -1 {
                ga *= 0.5;
            }
            side = -1;
        }
    }
    b
}

/// What happened at an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The run started here (on Sigma or off it).
    Start,
    /// Arrived at Sigma and crossed it (eq. 15).
    Cross,
    /// Arrived at Sigma and stuck (eq. 16).
    StickEntry,
    /// Touched Sigma tangentially and turned back into the same region.
    Graze,
    /// Left the stick into Omega1 (K1 = 0, eq. 19) or Omega2 (K2 = 0, eq. 20).
    StickExit,
    /// Passed a dead-zone kink at |x1| = 1.
    Kink,
}

impl EventKind {
    pub(crate) fn name(self) -> &'static str {
        match self {
            EventKind::Start => "start",
            EventKind::Cross => "cross",
            EventKind::StickEntry => "stick_entry",
            EventKind::Graze => "graze",
            EventKind::StickExit => "stick_exit",
            EventKind::Kink => "kink",
        }
    }
}

/// One recorded event.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Event {
    pub t: f64,
    pub kind: EventKind,
    pub from: Mode,
    pub to: Mode,
    pub x: [f64; 3],
    pub k1: f64,
    pub k2: f64,
}

/// A sample of the dense output, for time histories.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    pub t: f64,
    pub x: [f64; 3],
    pub mode: Mode,
    pub k1: f64,
    pub k2: f64,
}

/// One Filippov run: the problem, the solver settings and what to record.
#[derive(Debug, Clone, Copy)]
pub struct Run {
    pub params: Params,
    pub backlash: Backlash,
    pub x0: [f64; 3],
    /// The start time (the forcing starts at phase omega t0); the horizon
    /// still counts periods from t = 0.
    pub t0: f64,
    pub solver: SolverConfig,
    pub horizon: Horizon,
    /// Integrate to this time (at least to the end of the window).
    pub t_end: f64,
    /// Sample the dense output every `dt_out` (none if `None`).
    pub dt_out: Option<f64>,
}

/// Everything one run produced.
#[derive(Debug, Clone)]
pub struct Record {
    pub events: Vec<Event>,
    pub samples: Vec<Sample>,
    /// x(nT) for every n in the window.
    pub strobe: Vec<[f64; 3]>,
    pub observables: Observables,
    /// The state at the end of the run.
    pub end: [f64; 3],
    pub accepted_steps: u64,
    pub rejected_steps: u64,
}

impl Record {
    /// The stick intervals (entry, exit), in time order; one still open at
    /// the end is closed at `t_end`.
    pub fn stick_intervals(&self, t_end: f64) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        let mut entry = None;
        for e in &self.events {
            if e.to == Mode::Stick && entry.is_none() {
                entry = Some(e.t);
            }
            if e.kind == EventKind::StickExit {
                if let Some(a) = entry.take() {
                    out.push((a, e.t));
                }
            }
        }
        if let Some(a) = entry {
            out.push((a, t_end));
        }
        out
    }
}

impl Run {
    /// A run of `params` under `backlash` from `x0` at t = 0 over `horizon`,
    /// with the paper's solver and no samples (set the other fields with
    /// struct update syntax).
    pub fn new(params: Params, backlash: Backlash, x0: [f64; 3], horizon: Horizon) -> Self {
        Self {
            params,
            backlash,
            x0,
            t0: 0.0,
            solver: Self::paper_solver(&params),
            horizon,
            t_end: 0.0,
            dt_out: None,
        }
    }

    /// The default solver settings for the paper's system: tight enough that
    /// the duty is converged to well below 1e-6.
    pub fn paper_solver(params: &Params) -> SolverConfig {
        SolverConfig::for_params(params, 1e-10, 1e-12).expect("valid defaults")
    }

    pub fn integrate(&self) -> Result<Record, ReferenceError> {
        self.integrate_n::<3>(None, &|| false)
    }

    /// [`Run::integrate`], stopped with [`ReferenceError::Stopped`] as
    /// soon as `halt` says so (it is asked once a forcing period).
    pub(crate) fn integrate_until(
        &self,
        halt: &dyn Fn() -> bool,
    ) -> Result<Record, ReferenceError> {
        self.integrate_n::<3>(None, halt)
    }

    /// [`Run::integrate`] with the variational equations integrated beside
    /// the state (a basis of three deviation vectors, moved in the current
    /// mode's Jacobian by the same DOPRI steps), the saltation matrices of
    /// [`crate::core::spectrum`] applied at every located event, and the basis
    /// re-orthonormalised at every stroboscopic time: the record's
    /// observables then carry the Lyapunov spectrum.
    pub fn integrate_with_spectrum(&self) -> Result<Record, ReferenceError> {
        self.integrate_n::<12>(None, &|| false)
    }

    /// [`Run::integrate`], or with `spectrum` [`Run::integrate_with_spectrum`],
    /// with every sample handed to `on_sample` as it is taken instead of
    /// kept in the record, so that a long time history streams in constant
    /// memory. The run stops ([`ReferenceError::Stopped`]) when
    /// `on_sample` gives false or `halt` gives true.
    pub(crate) fn integrate_streaming<'s>(
        &self,
        spectrum: bool,
        on_sample: &'s mut dyn FnMut(&Sample) -> bool,
        halt: &'s dyn Fn() -> bool,
    ) -> Result<Record, ReferenceError> {
        match spectrum {
            true => self.integrate_n::<12>(Some(on_sample), halt),
            false => self.integrate_n::<3>(Some(on_sample), halt),
        }
    }

    /// The driver, for the state alone (N = 3) or with a tangent basis
    /// (N = 12); samples go to `on_sample` where given, else to the record.
    /// It integrates one mode's field up to its next event, stroboscopic
    /// time or the end, and at each event applies the rules of
    /// [`filippov`].
    fn integrate_n<'s, const N: usize>(
        &self,
        on_sample: Option<&'s mut dyn FnMut(&Sample) -> bool>,
        halt: &'s dyn Fn() -> bool,
    ) -> Result<Record, ReferenceError> {
        let mut d = driver::Driver::<N>::start(self, on_sample, halt);
        let (p, c, bl) = (self.params, d.c, self.backlash);
        let k_at = |x: &Vector<N>| model::k_rates_dyn(&c, bl, [x[0], x[1], x[2]]);
        let surfaces = filippov::Surfaces {
            slip: &|_, x: &Vector<N>| p.rl * x[2] - p.v,
            k1: &|_, x: &Vector<N>| k_at(x).0,
            k2: &|_, x: &Vector<N>| k_at(x).1,
            kink_hi: &|_, x: &Vector<N>| x[0] - 1.0,
            kink_lo: &|_, x: &Vector<N>| x[0] + 1.0,
        };
        loop {
            let specs = filippov::watched(d.mode, bl, &surfaces);
            let Some(index) = d.until_event(&specs)? else {
                break;
            };
            d.at_event(index)?;
        }
        Ok(d.finish())
    }
}
