//! The fixed-step switched scheme, for one instance, generic
//! over precision and backlash law. This is the algorithm; the native CPU
//! backend runs it on SIMD lanes and `shaders/sweep.wgsl` is its line-by-line
//! WGSL port (same names, same order of operations).
//!
//! Each step integrates the instance's mode with RK4. When the step's end
//! violates the mode, the event is located on the step's dense output (a
//! cubic built from the RK4 stages), the Filippov rule is applied there,
//! and the rest of the step is integrated in the new mode, up to an event
//! cap. Every event costs the same one partial RK4 step (four field
//! evaluations; nine in a step that crosses a kink of the dead zone), so
//! the lanes of a warp that meet events in the same step wait for each
//! other no longer than that.

use crate::model::{self, BacklashLaw, Coeffs, Mode};
use crate::observe::{Tally, RUNAWAY};
use crate::real::Real;

/// Iterations of the event locator (Illinois converges in far fewer).
pub const LOCATE_ITERATIONS: u32 = 24;

/// sin(a) and cos(a) by Taylor polynomials, for |a| <= pi/2 (a partial
/// step's phase advance). Without libm, so the hot loop and WGSL f64 can use it.
#[inline(always)]
pub fn sin_cos_small<R: Real>(a: R) -> (R, R) {
    let r = R::from_f64;
    let a2 = a * a;
    let s = a
        * (R::ONE
            + a2 * (r(-1.0 / 6.0)
                + a2 * (r(1.0 / 120.0)
                    + a2 * (r(-1.0 / 5040.0)
                        + a2 * (r(1.0 / 362880.0)
                            + a2 * (r(-1.0 / 39916800.0)
                                + a2 * (r(1.0 / 6227020800.0)
                                    + a2 * r(-1.0 / 1307674368000.0))))))));
    let c = R::ONE
        + a2 * (r(-0.5)
            + a2 * (r(1.0 / 24.0)
                + a2 * (r(-1.0 / 720.0)
                    + a2 * (r(1.0 / 40320.0)
                        + a2 * (r(-1.0 / 3628800.0)
                            + a2 * (r(1.0 / 479001600.0) + a2 * r(-1.0 / 87178291200.0)))))));
    (s, c)
}

/// The forcing phase of one step: sin and cos of omega t_k = 2 pi k / N
/// (from a table made on the host in f64), and the phase advance of a whole
/// step, 2 pi / N, which is the same for every instance.
#[derive(Debug, Clone, Copy)]
pub struct StepPhase<R> {
    pub sin_k: R,
    pub cos_k: R,
    pub dphi: R,
}

impl<R: Real> StepPhase<R> {
    /// sin(omega (t_k + u h)) for a fraction u in [0, 1] of the step.
    #[inline(always)]
    pub fn forcing_sin(&self, u: R) -> R {
        let (s, c) = sin_cos_small(u * self.dphi);
        self.sin_k * c + self.cos_k * s
    }
}

/// The per-period phase table: sin and cos of 2 pi k / N for k in 0..N.
pub fn phase_table(steps_per_period: u32) -> (Vec<f64>, Vec<f64>) {
    (0..steps_per_period)
        .map(|k| {
            let phi = std::f64::consts::TAU * k as f64 / steps_per_period as f64;
            (phi.sin(), phi.cos())
        })
        .unzip()
}

/// One RK4 step of length `h` in the mode with friction sign `s`, given the
/// forcing at the start, middle and end of the step. Returns the end state
/// and the step's dense output, on which events are located.
#[inline(always)]
pub fn rk4<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    x: [R; 3],
    s: R,
    h: R,
    f: [R; 3],
) -> ([R; 3], Dense<R>) {
    let hh = h * R::HALF;
    let k1 = model::field::<R, B>(c, x, s, f[0]);
    let k2 = model::field::<R, B>(
        c,
        [x[0] + hh * k1[0], x[1] + hh * k1[1], x[2] + hh * k1[2]],
        s,
        f[1],
    );
    let k3 = model::field::<R, B>(
        c,
        [x[0] + hh * k2[0], x[1] + hh * k2[1], x[2] + hh * k2[2]],
        s,
        f[1],
    );
    let k4 = model::field::<R, B>(
        c,
        [x[0] + h * k3[0], x[1] + h * k3[1], x[2] + h * k3[2]],
        s,
        f[2],
    );
    let h6 = h / R::from_f64(6.0);
    let mut y = x;
    let mut k23 = k2;
    for i in 0..3 {
        k23[i] = k2[i] + k3[i];
        y[i] = x[i] + h6 * (k1[i] + R::TWO * k23[i] + k4[i]);
    }
    (
        y,
        Dense {
            x,
            k1,
            k23,
            k4,
            dt: h,
        },
    )
}

/// RK4 over the part [u, u + du] of step k (fractions of the step h).
#[inline(always)]
pub fn rk4_partial<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    phase: &StepPhase<R>,
    h: R,
    x: [R; 3],
    s: R,
    u: R,
    du: R,
) -> ([R; 3], Dense<R>) {
    let f = [
        phase.forcing_sin(u),
        phase.forcing_sin(u + du * R::HALF),
        phase.forcing_sin(u + du),
    ];
    rk4::<R, B>(c, x, s, du * h, f)
}

/// Field evaluations of one RK4 step (the unit of the SIMT cost model).
pub const RK4_EVALS: u32 = 4;

/// The dense output of one RK4 step: the cubic in `tau` in [0, 1] that
/// runs from the step's start to its end, with the field there as its
/// start slope and the last stage as its end slope (third order, exact for
/// cubics). Built from the stages the step evaluated anyway, so locating an
/// event on it, and taking the state there, costs no field evaluation.
#[derive(Debug, Clone, Copy)]
pub struct Dense<R> {
    /// The step's start.
    pub x: [R; 3],
    /// The stages: k1, k2 + k3 and k4.
    pub k1: [R; 3],
    pub k23: [R; 3],
    pub k4: [R; 3],
    /// The step's length in time.
    pub dt: R,
}

impl<R: Real> Dense<R> {
    /// The state at `tau` and its velocity (per unit time).
    #[inline(always)]
    pub fn state(&self, tau: R) -> ([R; 3], [R; 3]) {
        let (two, three) = (R::TWO, R::from_f64(3.0));
        let t2 = tau * tau;
        let b1 = tau - R::from_f64(1.5) * t2 + R::from_f64(2.0 / 3.0) * t2 * tau;
        let b23 = t2 - R::from_f64(2.0 / 3.0) * t2 * tau;
        let b4 = t2 * tau * R::from_f64(2.0 / 3.0) - R::HALF * t2;
        let d1 = R::ONE - three * tau + two * t2;
        let d23 = two * (tau - t2);
        let d4 = two * t2 - tau;
        let mut p = [R::ZERO; 3];
        let mut v = [R::ZERO; 3];
        for i in 0..3 {
            p[i] = self.x[i] + self.dt * (b1 * self.k1[i] + b23 * self.k23[i] + b4 * self.k4[i]);
            v[i] = d1 * self.k1[i] + d23 * self.k23[i] + d4 * self.k4[i];
        }
        (p, v)
    }
}

/// Safeguarded Newton steps on the dense output that locate an event: the
/// same number for every event and every lane.
pub const DENSE_ITERATIONS: u32 = 6;

/// The root in [lo, 1] of the event function `which` on the dense output,
/// given its values `glo` and `g1` at the ends of the bracket.
#[inline(always)]
pub fn dense_root<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    dense: &Dense<R>,
    which: EventFn,
    lo: R,
    glo: R,
    g1: R,
) -> R {
    let (mut a, mut b, mut ga) = (lo, R::ONE, glo);
    let d = g1 - glo;
    let mut tau = if d != R::ZERO {
        lo - glo * (R::ONE - lo) / d
    } else {
        R::HALF * (lo + R::ONE)
    };
    if !(tau >= a && tau <= b) {
        tau = R::HALF * (a + b);
    }
    for _ in 0..DENSE_ITERATIONS {
        let (p, v) = dense.state(tau);
        let g = event_value::<R, B>(c, p, which);
        let dg = event_slope::<R, B>(c, p, v, which) * dense.dt;
        if (g < R::ZERO) == (ga < R::ZERO) {
            a = tau;
            ga = g;
        } else {
            b = tau;
        }
        let newton = tau - g / dg;
        tau = if newton >= a && newton <= b {
            newton
        } else {
            R::HALF * (a + b)
        };
    }
    tau
}

/// Whether the state `y` still belongs to the mode with friction sign `s`:
/// on its side of Sigma (or on it), or inside the sliding region.
#[inline(always)]
pub fn mode_holds<R: Real, B: BacklashLaw>(c: &Coeffs<R>, y: [R; 3], s: R) -> bool {
    let (k1, k2) = model::k_rates::<R, B>(c, y);
    let off_sigma = s * model::slip(c, y[2]) <= R::ZERO;
    let sliding = k1 > R::ZERO && k2 < R::ZERO;
    if s == R::ZERO {
        sliding
    } else {
        off_sigma
    }
}

/// The event functions a step can violate; the shader's `EV_*` codes are
/// generated from [`EventFn::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventFn {
    /// r = Rl x3 - v, while in Omega1 or Omega2.
    Sigma,
    /// K1, falling to 0 while sticking.
    K1,
    /// K2, rising to 0 while sticking.
    K2,
    /// x1 - 1, the dead zone's upper kink (either direction, any mode).
    KinkHi,
    /// x1 + 1, the dead zone's lower kink.
    KinkLo,
}

impl EventFn {
    /// Every event function with its shader name, in code order.
    pub const ALL: [(EventFn, &'static str); 5] = [
        (EventFn::Sigma, "SIGMA"),
        (EventFn::K1, "K1"),
        (EventFn::K2, "K2"),
        (EventFn::KinkHi, "KINK_HI"),
        (EventFn::KinkLo, "KINK_LO"),
    ];
}

/// The kink of the dead zone that a step from x1 = `x0` to `y0` crosses,
/// if any (never for a smooth backlash law).
#[inline(always)]
pub fn kink_crossed<R: Real, B: BacklashLaw>(x0: R, y0: R) -> Option<EventFn> {
    if !B::KINKS {
        None
    } else if (x0 - R::ONE) * (y0 - R::ONE) < R::ZERO {
        Some(EventFn::KinkHi)
    } else if (x0 + R::ONE) * (y0 + R::ONE) < R::ZERO {
        Some(EventFn::KinkLo)
    } else {
        None
    }
}

/// [`kink_crossed`] as a branch-free test for the lanes of a block.
#[inline(always)]
pub fn kink_free<R: Real, B: BacklashLaw>(x0: R, y0: R) -> bool {
    !B::KINKS
        || ((x0 - R::ONE) * (y0 - R::ONE) >= R::ZERO && (x0 + R::ONE) * (y0 + R::ONE) >= R::ZERO)
}

/// The value of an event function at `x`.
#[inline(always)]
pub fn event_value<R: Real, B: BacklashLaw>(c: &Coeffs<R>, x: [R; 3], which: EventFn) -> R {
    match which {
        EventFn::Sigma => model::slip(c, x[2]),
        EventFn::K1 => model::k_rates::<R, B>(c, x).0,
        EventFn::K2 => model::k_rates::<R, B>(c, x).1,
        EventFn::KinkHi => x[0] - R::ONE,
        EventFn::KinkLo => x[0] + R::ONE,
    }
}

/// The rate of change of an event function at `x` along the velocity `v`.
#[inline(always)]
pub fn event_slope<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    x: [R; 3],
    v: [R; 3],
    which: EventFn,
) -> R {
    match which {
        EventFn::Sigma => c.rl * v[2],
        EventFn::K1 | EventFn::K2 => {
            let g = model::load_rate_gradient::<R, B>(c, x);
            g[0] * v[0] + g[1] * v[1] + g[2] * v[2]
        }
        EventFn::KinkHi | EventFn::KinkLo => v[0],
    }
}

/// What one step did, for the observables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome<R> {
    pub x: [R; 3],
    pub s: R,
    /// The fraction of the step spent sticking.
    pub stick_fraction: R,
    /// Some part of the step was spent off Sigma.
    pub free: bool,
    pub arrivals: u32,
    pub stick_entries: u32,
    pub crossings: u32,
    pub cap_hit: bool,
}

impl<R: Real> StepOutcome<R> {
    /// Adds a step of the window to lane `l` of a tally.
    #[inline(always)]
    pub fn tally<const L: usize>(&self, t: &mut Tally<R, L>, l: usize) {
        if self.stick_fraction == R::ONE {
            t.whole_step(l, true);
        } else {
            t.stuck_for(l, self.stick_fraction);
        }
        if self.free {
            t.free(l);
        }
        t.arrivals[l] += self.arrivals;
        t.stick_entries[l] += self.stick_entries;
        t.crossings[l] += self.crossings;
    }
}

/// Halvings tried, on the dense output, to find where a flow that starts
/// on Sigma has left it.
pub const DEPARTURE_PROBES: u32 = 12;

/// Where [`switched_step`] reports its events, for the 1-D diagrams, and
/// what it costs, for the SIMT cost model; sweeps pass [`NoSink`], which
/// compiles away.
pub trait EventSink<R> {
    /// Arrived on Sigma at fraction `u` of the step, at `x`, into the mode
    /// with friction sign `next`.
    fn arrival(&mut self, u: R, x: [R; 3], next: R);
    /// Left the stick at fraction `u` of the step.
    fn stick_exit(&mut self, u: R);
    /// The step evaluated the field `n` more times.
    #[inline(always)]
    fn field_evals(&mut self, _n: u32) {}
    /// The step met one more event (of any kind).
    #[inline(always)]
    fn event(&mut self) {}
}

/// An [`EventSink`] that records nothing.
pub struct NoSink;

impl<R> EventSink<R> for NoSink {
    #[inline(always)]
    fn arrival(&mut self, _: R, _: [R; 3], _: R) {}
    #[inline(always)]
    fn stick_exit(&mut self, _: R) {}
}

/// One switched step from state `x` in mode `s`, given `y` and `dense`, the
/// plain RK4 step from x over the whole step and its dense output (the
/// caller has both already).
///
/// Every event costs the same: it is located on the sub-step's dense
/// output by [`dense_root`], the state there is taken from it, and one
/// partial RK4 step (4 field evaluations) goes on to the end of the step in
/// the new mode. Where the sub-step crosses a kink of the dead zone, the
/// state at the event comes from a partial RK4 step and a Newton correction
/// instead (5 more).
#[allow(clippy::too_many_arguments)]
pub fn switched_step<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    phase: &StepPhase<R>,
    h: R,
    x: [R; 3],
    s: R,
    y: [R; 3],
    dense: Dense<R>,
    event_cap: u32,
    sink: &mut impl EventSink<R>,
) -> StepOutcome<R> {
    let sigma = c.v / c.rl;
    let mut out = StepOutcome {
        x: y,
        s,
        stick_fraction: R::ZERO,
        free: false,
        arrivals: 0,
        stick_entries: 0,
        crossings: 0,
        cap_hit: false,
    };
    let mut x = x;
    let mut s = s;
    let mut y = y;
    let mut dense = dense;
    let mut u = R::ZERO;
    let mut ev = 0u32;
    loop {
        let rem = R::ONE - u;
        let holds = mode_holds::<R, B>(c, y, s);
        let kink = kink_crossed::<R, B>(x[0], y[0]);
        if (holds && kink.is_none()) || ev >= event_cap {
            out.cap_hit = ev >= event_cap && !(holds && kink.is_none());
            if s == R::ZERO {
                out.stick_fraction += rem;
            } else {
                out.free = true;
            }
            x = y;
            break;
        }
        sink.event();
        // The first event on the dense output: the mode's, or a kink of the
        // dead zone that comes before it.
        let mut which = EventFn::Sigma;
        let mut tau = R::ONE;
        if !holds {
            which = if s != R::ZERO {
                EventFn::Sigma
            } else if model::k_rates::<R, B>(c, y).0 <= R::ZERO {
                EventFn::K1
            } else {
                EventFn::K2
            };
            let mut lo = R::ZERO;
            let mut glo = event_value::<R, B>(c, x, which);
            if s != R::ZERO && s * glo >= R::ZERO {
                // The sub-step starts on Sigma (just crossed or left it) and
                // ends back across it: the zero at its start is the
                // departure, not the event. Find where the flow is on its
                // own side first.
                let mut p = R::HALF;
                for _ in 0..DEPARTURE_PROBES {
                    let gp = model::slip(c, dense.state(p).0[2]);
                    if s * gp < R::ZERO {
                        lo = p;
                        glo = gp;
                        break;
                    }
                    p = p * R::HALF;
                }
            }
            let g1 = event_value::<R, B>(c, y, which);
            tau = dense_root::<R, B>(c, &dense, which, lo, glo, g1);
        }
        if let Some(k) = kink {
            let gk0 = event_value::<R, B>(c, x, k);
            let gk1 = event_value::<R, B>(c, y, k);
            let tk = dense_root::<R, B>(c, &dense, k, R::ZERO, gk0, gk1);
            if holds || tk < tau {
                which = k;
                tau = tk;
            }
        }
        let mut theta = tau * rem;
        let mut z = dense.state(tau).0;
        if kink.is_some() {
            // Across a kink of the dead zone the field is not smooth, and
            // the dense output is only second order: reach the event by a
            // partial RK4 step on its near side instead, then one Newton
            // step along the field there.
            z = rk4_partial::<R, B>(c, phase, h, x, s, u, theta).0;
            let fz = model::field::<R, B>(c, z, s, phase.forcing_sin(u + theta));
            sink.field_evals(RK4_EVALS + 1);
            let dt = -event_value::<R, B>(c, z, which) / event_slope::<R, B>(c, z, fz, which);
            let moved = (theta + dt / h).max(R::ZERO).min(rem);
            if moved.abs() <= rem {
                let dt = (moved - theta) * h;
                for i in 0..3 {
                    z[i] += dt * fz[i];
                }
                theta = moved;
            }
        }
        if s == R::ZERO {
            out.stick_fraction += theta;
        } else {
            out.free = true;
        }
        x = z;
        u += theta;
        match which {
            EventFn::KinkHi | EventFn::KinkLo => {
                // Land on the kink and go on in the same mode.
                x[0] = if which == EventFn::KinkHi {
                    R::ONE
                } else {
                    -R::ONE
                };
            }
            EventFn::Sigma => {
                x[2] = sigma;
                let (mut k1, mut k2) = model::k_rates::<R, B>(c, x);
                // Arriving from Omega1 the flow rises (K1 > 0), from Omega2
                // it falls (K2 < 0). The other sign is a tangency located to
                // rounding, or a departure too shallow to resolve that
                // returns at once: either way the flow arrives from side s.
                if s > R::ZERO {
                    k1 = k1.max(R::EPSILON);
                } else {
                    k2 = k2.min(-R::EPSILON);
                }
                let next = model::sigma_rule(k1, k2).friction_sign::<R>();
                sink.arrival(u, x, next);
                out.arrivals += 1;
                if next == R::ZERO {
                    out.stick_entries += 1;
                } else if next != s {
                    out.crossings += 1;
                }
                s = next;
            }
            EventFn::K1 | EventFn::K2 => {
                x[2] = sigma;
                sink.stick_exit(u);
                s = if which == EventFn::K1 {
                    R::ONE
                } else {
                    -R::ONE
                };
            }
        }
        ev += 1;
        if R::ONE - u <= R::from_f64(4.0) * R::EPSILON {
            break;
        }
        (y, dense) = rk4_partial::<R, B>(c, phase, h, x, s, u, R::ONE - u);
        sink.field_evals(RK4_EVALS);
    }
    out.x = x;
    out.s = s;
    out
}

/// One whole step of one instance: the plain RK4 step, and the switched
/// step where it ends in an event. The GPU kernel takes its steps this way;
/// the CPU block loop does the plain part for all its lanes at once.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn lane_step<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    phase: &StepPhase<R>,
    h: R,
    x: [R; 3],
    s: R,
    event_cap: u32,
    sink: &mut impl EventSink<R>,
) -> StepOutcome<R> {
    let (y, dense) = rk4_partial::<R, B>(c, phase, h, x, s, R::ZERO, R::ONE);
    sink.field_evals(RK4_EVALS);
    if mode_holds::<R, B>(c, y, s) && kink_free::<R, B>(x[0], y[0]) {
        let stuck = s == R::ZERO;
        StepOutcome {
            x: y,
            s,
            stick_fraction: if stuck { R::ONE } else { R::ZERO },
            free: !stuck,
            arrivals: 0,
            stick_entries: 0,
            crossings: 0,
            cap_hit: false,
        }
    } else {
        switched_step::<R, B>(c, phase, h, x, s, y, dense, event_cap, sink)
    }
}

/// Whether a state has run away (or is NaN): such an instance is flagged
/// diverged at the end of the period and parked on its own start.
#[inline(always)]
pub fn runaway<R: Real>(x: [R; 3]) -> bool {
    let big = R::from_f64(RUNAWAY);
    // Comparisons are false for NaN, so this also catches it.
    !x.iter().all(|v| v.abs() < big)
}

/// The mode an instance starts in: by side, or by the rule if it starts on Sigma.
pub fn initial_sign<R: Real, B: BacklashLaw>(c: &Coeffs<R>, x: [R; 3]) -> R {
    let r = model::slip(c, x[2]);
    if r == R::ZERO {
        let (k1, k2) = model::k_rates::<R, B>(c, x);
        model::sigma_rule(k1, k2).friction_sign()
    } else if r < R::ZERO {
        Mode::Omega1.friction_sign()
    } else {
        Mode::Omega2.friction_sign()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_angle_sin_cos_is_accurate() {
        for i in 0..=100 {
            let a = -1.6 + 3.2 * i as f64 / 100.0;
            let (s, c) = sin_cos_small(a);
            assert!((s - a.sin()).abs() < 1e-10, "sin {a}");
            assert!((c - a.cos()).abs() < 1e-10, "cos {a}");
        }
        let (s, c) = sin_cos_small(0.05f64);
        assert!((s - 0.05f64.sin()).abs() < 1e-17 && (c - 0.05f64.cos()).abs() < 1e-17);
    }

    /// A model whose fields are linear in time: x2 grows at f0, and x3 at
    /// s fs off Sigma (every other coefficient is zero, c3 = 1, c4 = -1 so
    /// that the load rate is x2 alone); RK4 integrates it exactly.
    fn linear_model() -> (Coeffs<f64>, StepPhase<f64>) {
        let p = crate::model::Params::linear_ramp();
        let phase = StepPhase {
            sin_k: 0.0,
            cos_k: 1.0,
            dphi: 0.1,
        };
        (p.coeffs(), phase)
    }

    #[test]
    fn switched_step_arrives_on_sigma_at_the_known_fraction() {
        use crate::model::Cubic;
        let (c, phase) = linear_model();
        let h = 0.1;
        // In Omega1 (s = 1) x3 rises at fs + x2 = 1.0 (x2 = 0 here, rising
        // by f0 h = 0.05 over the step, so the rate is 1 + 0.5 t): from
        // x3 = 10 - d it meets Sigma where t + t^2 / 4 = d.
        let theta: f64 = 0.3;
        let t = theta * h;
        let x = [0.0, 0.0, 10.0 - (t + 0.25 * t * t)];
        let (y, dense) = rk4::<f64, Cubic>(&c, x, 1.0, h, [0.0; 3]);
        assert!(y[2] > 10.0, "the plain step crosses Sigma");
        let out = switched_step::<f64, Cubic>(&c, &phase, h, x, 1.0, y, dense, 8, &mut NoSink);
        // On Sigma K1 = x2 + fs > 0 and K2 = x2 - fs < 0: it sticks.
        assert_eq!((out.arrivals, out.stick_entries, out.crossings), (1, 1, 0));
        assert_eq!(out.s, 0.0);
        assert!(
            (out.stick_fraction - (1.0 - theta)).abs() < 1e-12,
            "{}",
            out.stick_fraction
        );
        assert_eq!(out.x[2], 10.0);
        assert!(out.free && !out.cap_hit);
        // x2 = f0 t over the whole step, stuck or not.
        assert!((out.x[1] - 0.5 * h).abs() < 1e-15);
    }

    #[test]
    fn switched_step_leaves_the_stick_when_k2_reaches_zero() {
        use crate::model::Cubic;
        let (c, phase) = linear_model();
        let h = 0.1;
        // Stuck on Sigma, K2 = x2 - fs rises at f0 = 0.5: from x2 = 1 - 0.5 t
        // it reaches zero at t, and the flow leaves into Omega2.
        let theta = 0.4;
        let x = [0.0, 1.0 - 0.5 * theta * h, 10.0];
        let (y, dense) = rk4::<f64, Cubic>(&c, x, 0.0, h, [0.0; 3]);
        assert!(!mode_holds::<f64, Cubic>(&c, y, 0.0));
        let out = switched_step::<f64, Cubic>(&c, &phase, h, x, 0.0, y, dense, 8, &mut NoSink);
        assert_eq!(out.s, -1.0);
        assert_eq!((out.arrivals, out.stick_entries, out.crossings), (0, 0, 0));
        assert!(
            (out.stick_fraction - theta).abs() < 1e-12,
            "{}",
            out.stick_fraction
        );
        assert!(out.x[2] > 10.0 && out.free);
    }

    #[test]
    fn dense_output_is_exact_for_a_cubic_and_ends_on_the_step() {
        use crate::model::Cubic;
        let (c, phase) = linear_model();
        // x2 = x2(0) + f0 t is linear and x3 quadratic in Omega1: the dense
        // output reproduces them everywhere in the step, with their rates.
        let h = 0.1;
        let x = [0.0, 0.2, 3.0];
        let (y, dense) = rk4::<f64, Cubic>(&c, x, 1.0, h, [0.0; 3]);
        for tau in [0.0, 0.25, 0.5, 0.9, 1.0] {
            let t = tau * h;
            let (p, v) = dense.state(tau);
            assert!((p[1] - (0.2 + 0.5 * t)).abs() < 1e-15);
            assert!((p[2] - (3.0 + 1.2 * t + 0.25 * t * t)).abs() < 1e-14);
            assert!((v[2] - (1.2 + 0.5 * t)).abs() < 1e-13);
        }
        let end = dense.state(1.0).0;
        assert!((0..3).all(|i| (end[i] - y[i]).abs() < 1e-15));
        let _ = phase;
    }

    #[test]
    fn partial_phase_matches_libm() {
        let n = 64;
        let (sin_t, cos_t) = phase_table(n);
        let k = 17;
        let phase = StepPhase {
            sin_k: sin_t[k],
            cos_k: cos_t[k],
            dphi: std::f64::consts::TAU / n as f64,
        };
        for u in [0.0, 0.25, 0.5, 0.9, 1.0] {
            let exact = (std::f64::consts::TAU * (k as f64 + u) / n as f64).sin();
            assert!((phase.forcing_sin(u) - exact).abs() < 1e-15);
        }
    }
}
