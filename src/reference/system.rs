//! The reference integrator for a model file: this module's adaptive
//! Dormand–Prince 5(4) solver with its located events, driven by the
//! model's own Filippov rules. It watches h on either side, and K₋ and K₊
//! while sliding; at each switch it applies the rule of `sigma_rule`,
//! lands a sliding entry on Σ, and carries the tangent basis through the
//! derived saltation matrices. Kinks of `abs`, `min`, `max` and `if`
//! inside a field are left to the step-size control.

use super::{
    Arming, DenseStep, Direction, EventSpec, ReferenceError, Solver, SolverConfig, Stop, Vector,
    STEPS_PER_PERIOD_BUDGET,
};
use crate::core::system::basis::TangentBasis;
use crate::core::system::{Clock, Scratch, Side, System, MAX_STATES};
use std::cell::RefCell;

/// How often an autonomous system's tangent basis is re-orthonormalised,
/// in its time units (a forced one's is every period).
pub const AUTONOMOUS_INTERVAL: f64 = 1.0;
/// Largest step of an autonomous system, in its time units, unless set.
pub const AUTONOMOUS_H_MAX: f64 = 1.0 / 64.0;
/// Switches at one instant before the run is stopped as a cascade.
const CASCADE: u32 = 64;

/// One run of a model from one initial state.
#[derive(Debug, Clone)]
pub struct SystemRun<'a> {
    pub system: &'a System,
    pub params: Vec<f64>,
    pub x0: Vec<f64>,
    pub t0: f64,
    /// Where the window starts: shares, section points and the spectrum
    /// are measured over [t_window, t_end].
    pub t_window: f64,
    pub t_end: f64,
    pub solver: SolverConfig,
    /// Sample the dense output every `dt_out` (none if `None`).
    pub dt_out: Option<f64>,
    /// Whether to carry the tangent basis and measure the spectrum.
    pub lyapunov: bool,
}

/// A change of side, where the rules made one.
#[derive(Debug, Clone, PartialEq)]
pub struct Switch {
    pub t: f64,
    pub from: Side,
    pub to: Side,
    pub x: Vec<f64>,
}

/// A state at a time, and the side it is on.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub t: f64,
    pub x: Vec<f64>,
    pub side: Side,
}

/// Everything one run produced.
#[derive(Debug, Clone)]
pub struct SystemRecord {
    pub switches: Vec<Switch>,
    pub samples: Vec<Point>,
    /// The section's points in the window: x(kT) of a forced system, or
    /// where an autonomous one crosses its section upwards.
    pub sections: Vec<Point>,
    pub end: Point,
    /// The share of the window spent on each side, in [`Side`] order.
    pub shares: [f64; 3],
    /// The Lyapunov exponents over the window, largest first; −∞ for a
    /// direction removed by a sliding entry in the window.
    pub exponents: Option<Vec<f64>>,
    /// The tangent basis at the end, column by column: since the last
    /// re-orthonormalisation (a period boundary, or for an autonomous
    /// system a multiple of [`AUTONOMOUS_INTERVAL`]), so over a run
    /// shorter than that it is the flow map's Jacobian.
    pub tangent: Option<Vec<f64>>,
    pub accepted_steps: u64,
    pub rejected_steps: u64,
}

impl<'a> SystemRun<'a> {
    /// A run of `system` at `params` from its start state over [0, t_end],
    /// measured over [t_window, t_end], at rtol 1e-10 and atol 1e-12.
    pub fn new(
        system: &'a System,
        params: Vec<f64>,
        t_window: f64,
        t_end: f64,
    ) -> Result<Self, ReferenceError> {
        let mut s = Scratch::new();
        let h_max = match system.period(&params, &mut s) {
            Some(period) => period / 16.0,
            None => AUTONOMOUS_H_MAX,
        };
        Ok(Self {
            system,
            x0: system.start.clone(),
            params,
            t0: 0.0,
            t_window,
            t_end,
            solver: SolverConfig::new(1e-10, 1e-12, h_max)?,
            dt_out: None,
            lyapunov: false,
        })
    }

    /// Integrates the run.
    pub fn integrate(&self) -> Result<SystemRecord, ReferenceError> {
        macro_rules! dimensions {
            ($($n:literal => $full:literal),*) => {
                match (self.system.dimension(), self.lyapunov) {
                    $(
                        ($n, false) => self.integrate_n::<$n>(),
                        ($n, true) => self.integrate_n::<$full>(),
                    )*
                    (n, _) => Err(ReferenceError::InvalidOption {
                        name: "states",
                        value: n as f64,
                        why: "the reference integrates models of 1 to 6 states",
                    }),
                }
            };
        }
        const _: () = assert!(MAX_STATES == 6);
        dimensions!(1 => 2, 2 => 6, 3 => 12, 4 => 20, 5 => 30, 6 => 42)
    }

    fn integrate_n<const N: usize>(&self) -> Result<SystemRecord, ReferenceError> {
        let sys = self.system;
        let n = sys.dimension();
        let tangent = N > n;
        let p = &self.params;
        let scratch = RefCell::new(Scratch::new());
        let jac = RefCell::new(vec![0.0; n * n]);
        let mut x = Vector::<N>::zeros();
        x.as_mut_slice()[..n].copy_from_slice(&self.x0);
        if tangent {
            for k in 0..n {
                x[n + k * n + k] = 1.0;
            }
        }
        let switching = |t: f64, y: &[f64]| sys.switching(t, &y[..n], p, &mut scratch.borrow_mut());
        let period = sys.period(p, &mut scratch.borrow_mut());
        // A tangency on Σ is decided a millionth of a period (or of a time
        // unit) ahead.
        let probe = 1e-6 * period.unwrap_or(1.0);
        let rule = |t: f64, y: &[f64]| sys.rule_at(t, &y[..n], p, probe, &mut scratch.borrow_mut());
        let [h0, _, _] = switching(self.t0, x.as_slice());
        let mut side = if h0 == 0.0 {
            rule(self.t0, x.as_slice())
        } else {
            Side::of(h0)
        };
        let interval = period.unwrap_or(AUTONOMOUS_INTERVAL);
        // An autonomous system whose section is Σ itself has its points at
        // the switches that leave the minus side.
        let (separate_section, autonomous) = match sys.clock {
            Clock::Forced { .. } => (false, false),
            Clock::Autonomous { section } => (section != sys.derived.h, true),
        };
        let mut tan = TangentBasis::new(n, tangent);
        if tangent && side == Side::Sliding {
            let s = sys.saltation(
                Side::Minus,
                Side::Sliding,
                self.t0,
                &self.x0,
                p,
                &mut scratch.borrow_mut(),
            );
            tan.apply(&s, &mut x.as_mut_slice()[n..]);
        }
        let mut solver = Solver::new(self.solver, self.t0, x);
        solver.state_len = n;
        let periods = ((self.t_end - self.t0) / interval).ceil().max(0.0) + 1.0;
        solver.budget = (periods * STEPS_PER_PERIOD_BUDGET as f64).min(u64::MAX as f64) as u64;

        let mut record = SystemRecord {
            switches: Vec::new(),
            samples: Vec::new(),
            sections: Vec::new(),
            end: Point {
                t: self.t0,
                x: self.x0.clone(),
                side,
            },
            shares: [0.0; 3],
            exponents: None,
            tangent: None,
            accepted_steps: 0,
            rejected_steps: 0,
        };
        let mut next_sample = self.dt_out.map_or(0, |dt| (self.t0 / dt).ceil() as usize);
        let mut cascade = (f64::NAN, 0u32);
        let (t_w0, t_end) = (self.t_window, self.t_end);
        while solver.t < t_end {
            let field = |t: f64, _: f64, y: &Vector<N>| -> Vector<N> {
                let mut s = scratch.borrow_mut();
                let mut out = Vector::<N>::zeros();
                let (state, basis) = y.as_slice().split_at(n);
                sys.field(side, t, state, p, &mut s, &mut out.as_mut_slice()[..n]);
                if tangent {
                    let mut j = jac.borrow_mut();
                    sys.jacobian(side, t, state, p, &mut s, &mut j);
                    for k in 0..n {
                        let column = &basis[k * n..(k + 1) * n];
                        for i in 0..n {
                            let row = &j[i * n..(i + 1) * n];
                            out[n + k * n + i] = row.iter().zip(column).map(|(a, b)| a * b).sum();
                        }
                    }
                }
                out
            };
            let g_h = |t: f64, y: &Vector<N>| switching(t, y.as_slice())[0];
            let g_minus = |t: f64, y: &Vector<N>| switching(t, y.as_slice())[1];
            let g_plus = |t: f64, y: &Vector<N>| switching(t, y.as_slice())[2];
            let g_section = |t: f64, y: &Vector<N>| {
                sys.section(t, &y.as_slice()[..n], p, &mut scratch.borrow_mut())
            };
            let mut specs: Vec<EventSpec<N>> = match side {
                Side::Minus => vec![spec(&g_h, Direction::Rising)],
                Side::Plus => vec![spec(&g_h, Direction::Falling)],
                Side::Sliding => vec![
                    spec(&g_minus, Direction::Falling),
                    spec(&g_plus, Direction::Rising),
                ],
            };
            let section_index = specs.len();
            if separate_section {
                specs.push(spec(&g_section, Direction::Rising));
            }
            let mut arming = Arming::new(&specs, solver.t, &solver.x);
            let boundary = (solver.t / interval * (1.0 + 1e-14)).floor() + 1.0;
            let at_boundary = boundary * interval <= t_end;
            let t_stop = (boundary * interval).min(t_end);
            let (shares, samples) = (&mut record.shares, &mut record.samples);
            let (dt_out, next) = (self.dt_out, &mut next_sample);
            let on_step = |d: &DenseStep<N>, t1: f64| {
                let (a, b) = (d.t0.max(t_w0), t1.min(t_end));
                if b > a {
                    shares[side as usize] += b - a;
                }
                let Some(dt) = dt_out else { return };
                loop {
                    let ts = *next as f64 * dt;
                    if ts >= t1 || ts > t_end {
                        break;
                    }
                    samples.push(Point {
                        t: ts,
                        x: d.at(ts).as_slice()[..n].to_vec(),
                        side,
                    });
                    *next += 1;
                }
            };
            let stop = solver.advance(&field, t_stop, &specs, &mut arming, on_step)?;
            drop(specs);
            let t = solver.t;
            let here = |x: &Vector<N>| x.as_slice()[..n].to_vec();
            match stop {
                Stop::Reached => {
                    if at_boundary && !autonomous && t >= t_w0 * (1.0 - 1e-14) {
                        record.sections.push(Point {
                            t,
                            x: here(&solver.x),
                            side,
                        });
                    }
                    if tangent && at_boundary {
                        let mut x = solver.x;
                        tan.reorthonormalise(
                            &mut x.as_mut_slice()[n..],
                            t,
                            t_w0,
                            side == Side::Sliding,
                        );
                        solver.reset(t, x);
                    }
                }
                Stop::Event { index } if index == section_index => {
                    if t >= t_w0 {
                        record.sections.push(Point {
                            t,
                            x: here(&solver.x),
                            side,
                        });
                    }
                }
                Stop::Event { .. } => {
                    // The rule decides every switch, a slide's end too: a
                    // K that only touches zero (a mass at rest at its
                    // forcing's peak) keeps the slide.
                    let to = rule(t, solver.x.as_slice());
                    if to == side {
                        continue;
                    }
                    cascade = if t == cascade.0 {
                        (t, cascade.1 + 1)
                    } else {
                        (t, 1)
                    };
                    if cascade.1 > CASCADE {
                        return Err(ReferenceError::EventCascade {
                            t,
                            count: cascade.1,
                        });
                    }
                    let mut x = solver.x;
                    if tangent {
                        let s = sys.saltation(
                            side,
                            to,
                            t,
                            &x.as_slice()[..n],
                            p,
                            &mut scratch.borrow_mut(),
                        );
                        tan.apply(&s, &mut x.as_mut_slice()[n..]);
                    }
                    if to == Side::Sliding {
                        land_on_sigma(
                            sys,
                            t,
                            &mut x.as_mut_slice()[..n],
                            p,
                            &mut scratch.borrow_mut(),
                        );
                    }
                    if autonomous && !separate_section && side == Side::Minus && t >= t_w0 {
                        record.sections.push(Point {
                            t,
                            x: here(&x),
                            side: to,
                        });
                    }
                    record.switches.push(Switch {
                        t,
                        from: side,
                        to,
                        x: here(&x),
                    });
                    side = to;
                    solver.reset(t, x);
                }
            }
        }
        let window = (t_end - t_w0).max(f64::MIN_POSITIVE);
        record.shares = record.shares.map(|s| s / window);
        record.end = Point {
            t: solver.t,
            x: solver.x.as_slice()[..n].to_vec(),
            side,
        };
        record.accepted_steps = solver.accepted_steps;
        record.rejected_steps = solver.rejected_steps;
        if tangent {
            record.exponents = Some(tan.exponents(window));
            record.tangent = Some(solver.x.as_slice()[n..].to_vec());
        }
        Ok(record)
    }
}

/// An event on `g` in `direction`, which is none of the paper's.
fn spec<'g, const N: usize>(
    g: &'g dyn Fn(f64, &Vector<N>) -> f64,
    direction: Direction,
) -> EventSpec<'g, N> {
    EventSpec {
        g,
        direction,
        model: None,
    }
}

/// Moves a state that arrived on Σ (to the event's tolerance) onto it, by
/// one Newton step along ∇h: exact for a linear h, as every shipped
/// model's is.
fn land_on_sigma(sys: &System, t: f64, x: &mut [f64], p: &[f64], s: &mut Scratch) {
    let h = sys.switching(t, x, p, s)[0];
    let mut grad = vec![0.0; x.len()];
    sys.gradient(t, x, p, s, &mut grad);
    let norm2: f64 = grad.iter().map(|g| g * g).sum();
    if norm2 > 0.0 {
        for (xi, g) in x.iter_mut().zip(&grad) {
            *xi -= h * g / norm2;
        }
    }
}
