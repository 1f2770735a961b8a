//! The fixed-step switched scheme, generic over precision and backlash law,
//! for one instance or (the switched step, [`switched_lanes`]) for a block
//! of lanes at once. This is the algorithm; the native CPU backend runs it
//! on SIMD lanes and `shaders/sweep.wgsl` is its line-by-line WGSL port of
//! the one-lane case (same names, same order of operations).
//!
//! Each step integrates the instance's mode with RK4. When the step's end
//! violates the mode, the event is located on the step's dense output (a
//! cubic built from the RK4 stages), the Filippov rule is applied there,
//! and the rest of the step is integrated in the new mode, up to an event
//! cap. Every event costs the same one partial RK4 step (four field
//! evaluations; nine in a step that crosses a kink of the dead zone), so
//! the lanes of a warp that meet events in the same step wait for each
//! other no longer than that.
//!
//! The field, the RK4 stages and the dense output's cubic are written with
//! [`Real::mul_add`] (WGSL `fma`) where a product feeds a sum: one rounding
//! instead of two, and one instruction on CPUs with FMA. Slips and event
//! functions, whose signs decide modes on Sigma, keep a product and a sum.

use crate::core::lanes::{blend_lanes, snapshot};
use crate::core::model::{self, BacklashLaw, CoeffLanes, Coeffs, Mode};
use crate::core::observe::{Tally, RUNAWAY};
use crate::core::real::Real;

/// sin(a) and cos(a) by Taylor polynomials, for |a| <= pi/2 (a partial
/// step's phase advance). Without libm, so the hot loop and WGSL f64 can use it.
#[inline(always)]
pub(crate) fn sin_cos_small<R: Real>(a: R) -> (R, R) {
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
/// (from a table made on the host in f64), the phase advance of a whole
/// step, 2 pi / N, which is the same for every instance, and the forcing
/// at the step's start, middle and end (the plain RK4 step's three, so
/// that a plain step evaluates no polynomial of the phase).
#[derive(Debug, Clone, Copy)]
pub struct StepPhase<R> {
    pub sin_k: R,
    pub cos_k: R,
    pub dphi: R,
    pub forcing: [R; 3],
}

impl<R: Real> StepPhase<R> {
    /// The phase of a step from sin and cos at its start and the advance
    /// of a whole step, with its plain-step forcing.
    pub fn new(sin_k: R, cos_k: R, dphi: R) -> Self {
        let mut phase = Self {
            sin_k,
            cos_k,
            dphi,
            forcing: [R::ZERO; 3],
        };
        phase.forcing = [R::ZERO, R::HALF, R::ONE].map(|u| phase.forcing_sin(u));
        phase
    }

    /// sin(omega (t_k + u h)) for a fraction u in [0, 1] of the step.
    #[inline(always)]
    pub(crate) fn forcing_sin(&self, u: R) -> R {
        let (s, c) = sin_cos_small(u * self.dphi);
        self.sin_k * c + self.cos_k * s
    }
}

/// The phase of every step of a period in the working precision (sin and
/// cos of 2 pi k / N made in f64): what the CPU blocks, the SIMT model and
/// (flattened by `layout::phase_buffer`) the GPU kernel step with.
#[derive(Debug, Clone)]
pub struct PhaseTable<R> {
    phases: Vec<StepPhase<R>>,
}

impl<R: Real> PhaseTable<R> {
    pub fn new(steps_per_period: u32) -> Self {
        let n = steps_per_period as f64;
        let dphi = R::from_f64(std::f64::consts::TAU / n);
        let phases = (0..steps_per_period)
            .map(|k| {
                let phi = std::f64::consts::TAU * k as f64 / n;
                StepPhase::new(R::from_f64(phi.sin()), R::from_f64(phi.cos()), dphi)
            })
            .collect();
        Self { phases }
    }

    /// The phase of step `k` of a period.
    #[inline(always)]
    pub fn phase(&self, k: usize) -> StepPhase<R> {
        self.phases[k]
    }

    /// Every step's phase, in order.
    pub(crate) fn phases(&self) -> &[StepPhase<R>] {
        &self.phases
    }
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
    let k2 = model::field::<R, B>(c, stage_point(hh, k1, x), s, f[1]);
    let k3 = model::field::<R, B>(c, stage_point(hh, k2, x), s, f[1]);
    let k4 = model::field::<R, B>(c, stage_point(h, k3, x), s, f[2]);
    rk4_end(x, h, [k1, k2, k3, k4])
}

/// The floating-point operations of one plain step of [`rk4`] in `n`
/// states whose field takes `field` (an FMA two): the four fields, three
/// stage points of n FMAs ([`stage_point`]), the end's n sums k2 + k3, n
/// FMAs, n sums and n FMAs ([`rk4_end`]), and h/2 and h/6.
pub fn rk4_flops(field: u64, n: u64) -> u64 {
    4 * field + 3 * 2 * n + (1 + 2 + 1 + 2) * n + 2
}

/// Where an RK4 stage takes the field: x + a k, one fused multiply-add a
/// component.
#[inline(always)]
fn stage_point<R: Real>(a: R, k: [R; 3], x: [R; 3]) -> [R; 3] {
    [
        a.mul_add(k[0], x[0]),
        a.mul_add(k[1], x[1]),
        a.mul_add(k[2], x[2]),
    ]
}

/// The end of an RK4 step of length h from x, and its dense output, from
/// its four stages.
#[inline(always)]
fn rk4_end<R: Real>(x: [R; 3], h: R, [k1, k2, k3, k4]: [[R; 3]; 4]) -> ([R; 3], Dense<R>) {
    let h6 = h / R::from_f64(6.0);
    let mut y = x;
    let mut k23 = k2;
    for i in 0..3 {
        k23[i] = k2[i] + k3[i];
        y[i] = h6.mul_add(R::TWO.mul_add(k23[i], k1[i]) + k4[i], x[i]);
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

/// [`rk4`] on every lane of a block (states `x` and modes `s` as
/// structure-of-arrays), stage by stage: each stage is one loop over the
/// lanes, so that the block's vectors run their chains of dependent
/// operations side by side, where one vector's chain alone waits on
/// latency. Each lane gets the bits of its own [`rk4`]: its end `y`, and
/// its stages k1, k2 + k3 and k4 (for its dense output) in `stages`.
// Lanes are indexed explicitly: that is the structure-of-arrays layout.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
pub(crate) fn rk4_lanes<R: Real, B: BacklashLaw, const L: usize>(
    c: &CoeffLanes<R, L>,
    x: &[[R; L]; 3],
    s: &[R; L],
    h: &[R; L],
    f: [R; 3],
    y: &mut [[R; L]; 3],
    stages: &mut [[[R; L]; 3]; 3],
) {
    let lane = SwitchLanes::<R, L>::lane;
    let mut k = [[[R::ZERO; L]; 3]; 4];
    for l in 0..L {
        let kl = model::field::<R, B>(&c.lane(l), lane(x, l), s[l], f[0]);
        for i in 0..3 {
            k[0][i][l] = kl[i];
        }
    }
    // Stages 2 to 4: from x + h/2 k1, x + h/2 k2 and x + h k3.
    for stage in 1..4 {
        for l in 0..L {
            let a = if stage == 3 { h[l] } else { h[l] * R::HALF };
            let p = stage_point(a, lane(&k[stage - 1], l), lane(x, l));
            let kl = model::field::<R, B>(&c.lane(l), p, s[l], f[stage.div_ceil(2)]);
            for i in 0..3 {
                k[stage][i][l] = kl[i];
            }
        }
    }
    for l in 0..L {
        let ks = [0, 1, 2, 3].map(|j| lane(&k[j], l));
        let (yl, d) = rk4_end(lane(x, l), h[l], ks);
        for i in 0..3 {
            y[i][l] = yl[i];
            stages[0][i][l] = d.k1[i];
            stages[1][i][l] = d.k23[i];
            stages[2][i][l] = d.k4[i];
        }
    }
}

/// RK4 over the part [u, u + du] of step k (fractions of the step h).
#[inline(always)]
pub(crate) fn rk4_partial<R: Real, B: BacklashLaw>(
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
pub(crate) const RK4_EVALS: u32 = 4;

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
    /// Per component, the coefficients of 1, tau, tau^2 and tau^3.
    #[inline(always)]
    pub(crate) fn coefficients(&self) -> [[R; 4]; 3] {
        // Without closures, so that lane loops over it vectorise.
        let third2 = R::from_f64(2.0 / 3.0);
        let component = |i: usize| {
            let (k1, k23, k4) = (self.k1[i], self.k23[i], self.k4[i]);
            [
                self.x[i],
                self.dt * k1,
                self.dt * (-R::HALF).mul_add(k4, R::from_f64(-1.5).mul_add(k1, k23)),
                self.dt * third2 * (k1 - k23 + k4),
            ]
        };
        [component(0), component(1), component(2)]
    }

    /// The state at `tau` and its velocity (per unit time).
    #[inline(always)]
    pub fn state(&self, tau: R) -> ([R; 3], [R; 3]) {
        let a = self.coefficients();
        let mut p = [R::ZERO; 3];
        let mut v = [R::ZERO; 3];
        for i in 0..3 {
            let (value, rate) = horner(a[i], tau);
            p[i] = value;
            v[i] = rate / self.dt;
        }
        (p, v)
    }
}

/// Safeguarded Newton steps on the dense output that locate an event: the
/// same number for every event and every lane.
pub(crate) const DENSE_ITERATIONS: u32 = 4;

/// An event function in the form each of this model's takes on a sub-step,
/// w . x + wg g(x1) + d: Sigma is Rl x3 - v, a kink x1 -+ 1, and K1 or K2
/// in stick, where x3 stays where it is, k2 g(x1) + c3 x2 plus a constant.
/// Evaluating it needs no branch on the kind of event, so the lanes of a
/// warp that meet different kinds still run one instruction stream.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EventForm<R> {
    pub w: [R; 3],
    pub wg: R,
    pub d: R,
}

impl<R: Real> EventForm<R> {
    /// The form of `which` on a sub-step that starts at `x` (branch-free,
    /// so that lanes with different events vectorise).
    #[inline(always)]
    pub(crate) fn of(c: &Coeffs<R>, which: EventFn, x: [R; 3]) -> Self {
        let is = |w: EventFn| if which == w { R::ONE } else { R::ZERO };
        let (sigma, hi, lo) = (is(EventFn::Sigma), is(EventFn::KinkHi), is(EventFn::KinkLo));
        let (k1, k2) = (is(EventFn::K1), is(EventFn::K2));
        let k = k1 + k2;
        // In stick the load rate is k2 g(x1) + c3 x2 plus what x3 gives.
        let rest = model::load_rate(c, R::ZERO, R::ZERO, x[2]);
        Self {
            w: [hi + lo, k * c.c3, sigma * c.rl],
            wg: k * c.k2,
            d: lo - hi - sigma * c.v + k * rest + (k1 - k2) * c.fs,
        }
    }

    /// The event function at `x`.
    #[inline(always)]
    pub(crate) fn value<B: BacklashLaw>(&self, x: [R; 3]) -> R {
        self.w[0] * x[0] + self.w[1] * x[1] + self.w[2] * x[2] + self.wg * B::g(x[0]) + self.d
    }

    /// Its rate of change at `x` along the velocity `v`.
    #[inline(always)]
    pub(crate) fn slope<B: BacklashLaw>(&self, x: [R; 3], v: [R; 3]) -> R {
        self.w[0] * v[0] + self.w[1] * v[1] + self.w[2] * v[2] + self.wg * B::dg(x[0]) * v[0]
    }
}

/// A cubic's value and derivative at `t`, by Horner's rule.
#[inline(always)]
fn horner<R: Real>(a: [R; 4], t: R) -> (R, R) {
    let three = R::from_f64(3.0);
    (
        t.mul_add(t.mul_add(t.mul_add(a[3], a[2]), a[1]), a[0]),
        t.mul_add((three * t).mul_add(a[3], R::TWO * a[2]), a[1]),
    )
}

/// The root in [lo, 1] of the event function `form` on the dense output,
/// given its values `glo` and `g1` at the ends of the bracket: a secant
/// start, then [`DENSE_ITERATIONS`] Newton steps on the cubic, each kept
/// inside the shrinking bracket.
#[inline(always)]
pub(crate) fn dense_root<R: Real, B: BacklashLaw>(
    form: &EventForm<R>,
    dense: &Dense<R>,
    lo: R,
    glo: R,
    g1: R,
) -> R {
    let a = dense.coefficients();
    // The linear part of the event function is a cubic in tau itself.
    let mut q: [R; 4] =
        std::array::from_fn(|j| form.w[0] * a[0][j] + form.w[1] * a[1][j] + form.w[2] * a[2][j]);
    q[0] += form.d;
    let (mut lo, mut hi, mut glo) = (lo, R::ONE, glo);
    let span = g1 - glo;
    let mut tau = if span != R::ZERO {
        lo - glo * (R::ONE - lo) / span
    } else {
        R::HALF * (lo + R::ONE)
    };
    if !(tau >= lo && tau <= hi) {
        tau = R::HALF * (lo + hi);
    }
    for _ in 0..DENSE_ITERATIONS {
        let (lin, dlin) = horner(q, tau);
        let (x1, dx1) = horner(a[0], tau);
        let g = lin + form.wg * B::g(x1);
        let dg = dlin + form.wg * B::dg(x1) * dx1;
        if (g < R::ZERO) == (glo < R::ZERO) {
            lo = tau;
            glo = g;
        } else {
            hi = tau;
        }
        let newton = tau - g / dg;
        tau = if newton >= lo && newton <= hi {
            newton
        } else {
            R::HALF * (lo + hi)
        };
    }
    tau
}

/// Whether the state `y` still belongs to the mode with friction sign `s`:
/// on its side of Sigma (or on it), or inside the sliding region.
#[inline(always)]
pub(crate) fn mode_holds<R: Real, B: BacklashLaw>(c: &Coeffs<R>, y: [R; 3], s: R) -> bool {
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
/// generated from `EventFn::ALL`.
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
    pub(crate) const ALL: [(EventFn, &'static str); 5] = [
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
pub(crate) fn kink_crossed<R: Real, B: BacklashLaw>(x0: R, y0: R) -> Option<EventFn> {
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
pub(crate) fn kink_free<R: Real, B: BacklashLaw>(x0: R, y0: R) -> bool {
    !B::KINKS
        || ((x0 - R::ONE) * (y0 - R::ONE) >= R::ZERO && (x0 + R::ONE) * (y0 + R::ONE) >= R::ZERO)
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
    pub(crate) fn tally<const L: usize>(&self, t: &mut Tally<R, L>, l: usize) {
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
pub(crate) const DEPARTURE_PROBES: u32 = 12;

/// Where `switched_step` reports its events, for the 1-D diagrams, and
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
    /// The lane moved along one piece of its step in the mode with friction
    /// sign `s`: through `xs` (start, middle, end) over `dt`.
    #[inline(always)]
    fn piece<B: BacklashLaw>(&mut self, _c: &Coeffs<R>, _s: R, _xs: [[R; 3]; 3], _dt: R) {}
    /// The event `which` at `x` took the lane from mode `s` into `next`.
    #[inline(always)]
    fn jump<B: BacklashLaw>(
        &mut self,
        _c: &Coeffs<R>,
        _which: EventFn,
        _x: [R; 3],
        _s: R,
        _next: R,
    ) {
    }
}

/// An [`EventSink`] that records nothing.
#[derive(Debug, Clone, Copy)]
pub struct NoSink;

impl<R> EventSink<R> for NoSink {
    #[inline(always)]
    fn arrival(&mut self, _: R, _: [R; 3], _: R) {}
    #[inline(always)]
    fn stick_exit(&mut self, _: R) {}
}

impl<R, S: EventSink<R>> EventSink<R> for &mut S {
    #[inline(always)]
    fn arrival(&mut self, u: R, x: [R; 3], next: R) {
        (**self).arrival(u, x, next)
    }
    #[inline(always)]
    fn stick_exit(&mut self, u: R) {
        (**self).stick_exit(u)
    }
    #[inline(always)]
    fn field_evals(&mut self, n: u32) {
        (**self).field_evals(n)
    }
    #[inline(always)]
    fn event(&mut self) {
        (**self).event()
    }
    #[inline(always)]
    fn piece<B: BacklashLaw>(&mut self, c: &Coeffs<R>, s: R, xs: [[R; 3]; 3], dt: R) {
        (**self).piece::<B>(c, s, xs, dt)
    }
    #[inline(always)]
    fn jump<B: BacklashLaw>(&mut self, c: &Coeffs<R>, which: EventFn, x: [R; 3], s: R, next: R) {
        (**self).jump::<B>(c, which, x, s, next)
    }
}

/// A sink that may be absent (a lane with no record or no tangent basis).
impl<R, S: EventSink<R>> EventSink<R> for Option<S> {
    #[inline(always)]
    fn arrival(&mut self, u: R, x: [R; 3], next: R) {
        if let Some(s) = self {
            s.arrival(u, x, next)
        }
    }
    #[inline(always)]
    fn stick_exit(&mut self, u: R) {
        if let Some(s) = self {
            s.stick_exit(u)
        }
    }
    #[inline(always)]
    fn field_evals(&mut self, n: u32) {
        if let Some(s) = self {
            s.field_evals(n)
        }
    }
    #[inline(always)]
    fn event(&mut self) {
        if let Some(s) = self {
            s.event()
        }
    }
    #[inline(always)]
    fn piece<B: BacklashLaw>(&mut self, c: &Coeffs<R>, s: R, xs: [[R; 3]; 3], dt: R) {
        if let Some(k) = self {
            k.piece::<B>(c, s, xs, dt)
        }
    }
    #[inline(always)]
    fn jump<B: BacklashLaw>(&mut self, c: &Coeffs<R>, which: EventFn, x: [R; 3], s: R, next: R) {
        if let Some(k) = self {
            k.jump::<B>(c, which, x, s, next)
        }
    }
}

/// Two sinks that see the same step (a record and a tangent basis).
impl<R: Copy, S: EventSink<R>, T: EventSink<R>> EventSink<R> for (S, T) {
    #[inline(always)]
    fn arrival(&mut self, u: R, x: [R; 3], next: R) {
        self.0.arrival(u, x, next);
        self.1.arrival(u, x, next);
    }
    #[inline(always)]
    fn stick_exit(&mut self, u: R) {
        self.0.stick_exit(u);
        self.1.stick_exit(u);
    }
    #[inline(always)]
    fn field_evals(&mut self, n: u32) {
        self.0.field_evals(n);
        self.1.field_evals(n);
    }
    #[inline(always)]
    fn event(&mut self) {
        self.0.event();
        self.1.event();
    }
    #[inline(always)]
    fn piece<B: BacklashLaw>(&mut self, c: &Coeffs<R>, s: R, xs: [[R; 3]; 3], dt: R) {
        self.0.piece::<B>(c, s, xs, dt);
        self.1.piece::<B>(c, s, xs, dt);
    }
    #[inline(always)]
    fn jump<B: BacklashLaw>(&mut self, c: &Coeffs<R>, which: EventFn, x: [R; 3], s: R, next: R) {
        self.0.jump::<B>(c, which, x, s, next);
        self.1.jump::<B>(c, which, x, s, next);
    }
}

/// One switched step from state `x` in mode `s`, given `y` and `dense`, the
/// plain RK4 step from x over the whole step and its dense output (the
/// caller has both already): [`switched_lanes`] on one lane.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn switched_step<R: Real, B: BacklashLaw>(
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
    let mut lanes = SwitchLanes::<R, 1>::default();
    lanes.start(0, x, s, y, &dense);
    switched_lanes::<R, B, 1>(
        &CoeffLanes::new(&[*c]),
        phase,
        &[h],
        &mut lanes,
        event_cap,
        &mut [sink],
    );
    lanes.outcome(0)
}

/// The switched steps of `L` lanes as structure-of-arrays: each lane's
/// state, mode, end of its current sub-step with the sub-step's dense
/// output, where in the step it is, and what it has done so far.
#[derive(Debug, Clone, Copy)]
pub struct SwitchLanes<R, const L: usize> {
    pub x: [[R; L]; 3],
    pub s: [R; L],
    /// The end of the current sub-step, and its dense output's stages
    /// and length (the sub-step starts at x).
    pub y: [[R; L]; 3],
    pub k1: [[R; L]; 3],
    pub k23: [[R; L]; 3],
    pub k4: [[R; L]; 3],
    pub dt: [R; L],
    /// The fraction of the step done.
    pub u: [R; L],
    pub events: [u32; L],
    /// Lanes still inside their switched step.
    pub active: [bool; L],
    pub stick_fraction: [R; L],
    pub free: [bool; L],
    pub arrivals: [u32; L],
    pub stick_entries: [u32; L],
    pub crossings: [u32; L],
    pub cap_hit: [bool; L],
}

impl<R: Real, const L: usize> Default for SwitchLanes<R, L> {
    fn default() -> Self {
        let z = [R::ZERO; L];
        Self {
            x: [z; 3],
            s: z,
            y: [z; 3],
            k1: [z; 3],
            k23: [z; 3],
            k4: [z; 3],
            dt: z,
            u: z,
            events: [0; L],
            active: [false; L],
            stick_fraction: z,
            free: [false; L],
            arrivals: [0; L],
            stick_entries: [0; L],
            crossings: [0; L],
            cap_hit: [false; L],
        }
    }
}

impl<R: Real, const L: usize> SwitchLanes<R, L> {
    /// Starts lane `l`'s switched step from `x` in mode `s`, given the
    /// plain step's end `y` and dense output.
    #[inline(always)]
    pub fn start(&mut self, l: usize, x: [R; 3], s: R, y: [R; 3], dense: &Dense<R>) {
        for i in 0..3 {
            self.x[i][l] = x[i];
            self.y[i][l] = y[i];
            self.k1[i][l] = dense.k1[i];
            self.k23[i][l] = dense.k23[i];
            self.k4[i][l] = dense.k4[i];
        }
        self.s[l] = s;
        self.dt[l] = dense.dt;
        self.active[l] = true;
    }

    #[inline(always)]
    pub(crate) fn lane(a: &[[R; L]; 3], l: usize) -> [R; 3] {
        [a[0][l], a[1][l], a[2][l]]
    }

    /// Lane `l`'s current sub-step's dense output.
    #[inline(always)]
    fn dense(&self, l: usize) -> Dense<R> {
        Dense {
            x: Self::lane(&self.x, l),
            k1: Self::lane(&self.k1, l),
            k23: Self::lane(&self.k23, l),
            k4: Self::lane(&self.k4, l),
            dt: self.dt[l],
        }
    }

    /// What lane `l`'s step did.
    pub(crate) fn outcome(&self, l: usize) -> StepOutcome<R> {
        StepOutcome {
            x: Self::lane(&self.x, l),
            s: self.s[l],
            stick_fraction: self.stick_fraction[l],
            free: self.free[l],
            arrivals: self.arrivals[l],
            stick_entries: self.stick_entries[l],
            crossings: self.crossings[l],
            cap_hit: self.cap_hit[l],
        }
    }
}

/// The switched steps of the active lanes of `lanes`, all at once: each
/// stage is a loop over the lanes with branch-free arithmetic, masked, so
/// that a CPU block resolves its events in SIMD and a lane that meets no
/// event only waits.
///
/// Every event costs the same: it is located on the sub-step's dense
/// output by `dense_root`, the state there is taken from it, and one
/// partial RK4 step (4 field evaluations) goes on to the end of the step in
/// the new mode. Where the sub-step crosses a kink of the dead zone, the
/// state at the event comes from a partial RK4 step and a Newton correction
/// instead (5 more).
#[inline(always)]
pub fn switched_lanes<R: Real, B: BacklashLaw, const L: usize>(
    c: &CoeffLanes<R, L>,
    phase: &StepPhase<R>,
    h: &[R; L],
    st: &mut SwitchLanes<R, L>,
    event_cap: u32,
    sinks: &mut [impl EventSink<R>; L],
) {
    loop {
        let mut round = Round::<R, L>::end_calm_lanes::<B>(c, st, event_cap, sinks);
        if !round.meets.iter().any(|&m| m) {
            break;
        }
        round.locate::<B>(c, st);
        round.reach::<B>(c, phase, h, st, sinks);
        round.apply_rule::<B>(c, st, sinks);
        restart_lanes::<R, B, L>(c, phase, h, st, sinks);
    }
}

/// One round of [`switched_lanes`]: the event each lane meets in what is
/// left of its step, where, and the state there.
struct Round<R, const L: usize> {
    /// The lane meets an event in this round.
    meets: [bool; L],
    /// Its sub-step's end keeps its mode.
    holds: [bool; L],
    /// The kink of the dead zone its sub-step crosses.
    kink: [Option<EventFn>; L],
    /// The event it meets first, and that event's form.
    which: [EventFn; L],
    form: [EventForm<R>; L],
    /// Where the event is, on the sub-step's dense output (0 to 1).
    tau: [R; L],
    /// Where it is in the step (beyond the sub-step's start u), and the
    /// state there.
    theta: [R; L],
    z: [[R; L]; 3],
}

// Lanes are indexed explicitly: that is the structure-of-arrays layout.
#[allow(clippy::needless_range_loop)]
impl<R: Real, const L: usize> Round<R, L> {
    /// Ends the steps of the lanes whose sub-step holds its mode (or that
    /// hit the cap) with it; the others meet an event.
    #[inline(always)]
    fn end_calm_lanes<B: BacklashLaw>(
        c: &CoeffLanes<R, L>,
        st: &mut SwitchLanes<R, L>,
        event_cap: u32,
        sinks: &mut [impl EventSink<R>; L],
    ) -> Self {
        let lane = SwitchLanes::<R, L>::lane;
        let mut meets = [false; L];
        let mut ends = [false; L];
        let mut holds = [false; L];
        let mut kink = [None; L];
        // A snapshot, for plain stores (see `apply_rule`).
        let (cap_hit, stick_fraction, free) = snapshot((st.cap_hit, st.stick_fraction, st.free));
        for l in 0..L {
            let cl = c.lane(l);
            let (x, y, s) = (lane(&st.x, l), lane(&st.y, l), st.s[l]);
            holds[l] = mode_holds::<R, B>(&cl, y, s);
            kink[l] = kink_crossed::<R, B>(x[0], y[0]);
            let calm = holds[l] & kink[l].is_none();
            let done = st.active[l] & (calm | (st.events[l] >= event_cap));
            ends[l] = done;
            st.cap_hit[l] = cap_hit[l] | (done & !calm);
            let stuck = s == R::ZERO;
            st.stick_fraction[l] = stick_fraction[l]
                + if done & stuck {
                    R::ONE - st.u[l]
                } else {
                    R::ZERO
                };
            st.free[l] = free[l] | (done & !stuck);
            meets[l] = st.active[l] & !done;
        }
        st.active = meets;
        for l in (0..L).filter(|&l| ends[l]) {
            // The last piece of the step: the whole sub-step.
            let d = st.dense(l);
            let xs = [d.x, d.state(R::HALF).0, lane(&st.y, l)];
            sinks[l].piece::<B>(&c.lane(l), st.s[l], xs, d.dt);
        }
        for i in 0..3 {
            blend_lanes(&mut st.x[i], &ends, &st.y[i]);
        }
        let zero = EventForm {
            w: [R::ZERO; 3],
            wg: R::ZERO,
            d: R::ZERO,
        };
        Self {
            meets,
            holds,
            kink,
            which: [EventFn::Sigma; L],
            form: [zero; L],
            tau: [R::ONE; L],
            theta: [R::ZERO; L],
            z: [[R::ZERO; L]; 3],
        }
    }

    /// Whether a lane that meets an event crosses a kink of the dead zone.
    #[inline(always)]
    fn crosses_kink<B: BacklashLaw>(&self) -> bool {
        B::KINKS
            && self
                .kink
                .iter()
                .zip(&self.meets)
                .any(|(k, &m)| m && k.is_some())
    }

    /// The first event on each lane's dense output: its mode's, or a kink
    /// of the dead zone that comes before it.
    #[inline(always)]
    fn locate<B: BacklashLaw>(&mut self, c: &CoeffLanes<R, L>, st: &SwitchLanes<R, L>) {
        let lane = SwitchLanes::<R, L>::lane;
        let mut lo = [R::ZERO; L];
        let mut glo = [R::ZERO; L];
        let mut departs = [false; L];
        for l in 0..L {
            let cl = c.lane(l);
            let (x, y, s) = (lane(&st.x, l), lane(&st.y, l), st.s[l]);
            self.which[l] = if s != R::ZERO {
                EventFn::Sigma
            } else if model::k_rates::<R, B>(&cl, y).0 <= R::ZERO {
                EventFn::K1
            } else {
                EventFn::K2
            };
            self.form[l] = EventForm::of(&cl, self.which[l], x);
            glo[l] = self.form[l].value::<B>(x);
            // A sub-step that starts on Sigma (just crossed or left it) and
            // ends back across it: the zero at its start is the departure,
            // not the event.
            departs[l] = self.meets[l] && !self.holds[l] && s != R::ZERO && s * glo[l] >= R::ZERO;
        }
        if departs.iter().any(|&d| d) {
            // Find where the flow is on its own side first.
            let mut p = R::HALF;
            let mut found = [false; L];
            for _ in 0..DEPARTURE_PROBES {
                // A snapshot, for plain stores (see `apply_rule`).
                let (lo0, glo0, found0) = snapshot((lo, glo, found));
                for l in 0..L {
                    let gp = self.form[l].value::<B>(st.dense(l).state(p).0);
                    let here = departs[l] & !found0[l] & (st.s[l] * gp < R::ZERO);
                    lo[l] = if here { p } else { lo0[l] };
                    glo[l] = if here { gp } else { glo0[l] };
                    found[l] = found0[l] | here;
                }
                p = p * R::HALF;
            }
        }
        for l in 0..L {
            let g1 = self.form[l].value::<B>(lane(&st.y, l));
            let root = dense_root::<R, B>(&self.form[l], &st.dense(l), lo[l], glo[l], g1);
            self.tau[l] = if self.holds[l] { R::ONE } else { root };
        }
        if self.crosses_kink::<B>() {
            for l in 0..L {
                if let Some(k) = self.kink[l] {
                    let (x, y) = (lane(&st.x, l), lane(&st.y, l));
                    let kf = EventForm::of(&c.lane(l), k, x);
                    let (gk0, gk1) = (kf.value::<B>(x), kf.value::<B>(y));
                    let tk = dense_root::<R, B>(&kf, &st.dense(l), R::ZERO, gk0, gk1);
                    if self.holds[l] || tk < self.tau[l] {
                        self.which[l] = k;
                        self.form[l] = kf;
                        self.tau[l] = tk;
                    }
                }
            }
        }
    }

    /// The state at each lane's event, and the piece of its step up to it.
    #[inline(always)]
    fn reach<B: BacklashLaw>(
        &mut self,
        c: &CoeffLanes<R, L>,
        phase: &StepPhase<R>,
        h: &[R; L],
        st: &SwitchLanes<R, L>,
        sinks: &mut [impl EventSink<R>; L],
    ) {
        let lane = SwitchLanes::<R, L>::lane;
        for l in 0..L {
            let rem = R::ONE - st.u[l];
            self.theta[l] = self.tau[l] * rem;
            let p = st.dense(l).state(self.tau[l]).0;
            for i in 0..3 {
                self.z[i][l] = p[i];
            }
        }
        if self.crosses_kink::<B>() {
            // Across a kink of the dead zone the field is not smooth, and
            // the dense output is only second order: reach the event by a
            // partial RK4 step on its near side instead, then one Newton
            // step along the field there.
            for l in 0..L {
                if self.meets[l] && self.kink[l].is_some() {
                    let cl = c.lane(l);
                    let (x, s, u) = (lane(&st.x, l), st.s[l], st.u[l]);
                    let rem = R::ONE - u;
                    let theta = self.theta[l];
                    let mut zl = rk4_partial::<R, B>(&cl, phase, h[l], x, s, u, theta).0;
                    let fz = model::field::<R, B>(&cl, zl, s, phase.forcing_sin(u + theta));
                    sinks[l].field_evals(RK4_EVALS + 1);
                    let dt = -self.form[l].value::<B>(zl) / self.form[l].slope::<B>(zl, fz);
                    let moved = (theta + dt / h[l]).max(R::ZERO).min(rem);
                    if moved.abs() <= rem {
                        let dt = (moved - theta) * h[l];
                        for i in 0..3 {
                            zl[i] += dt * fz[i];
                        }
                        self.theta[l] = moved;
                    }
                    for i in 0..3 {
                        self.z[i][l] = zl[i];
                    }
                }
            }
        }
        for l in (0..L).filter(|&l| self.meets[l]) {
            // The piece up to the event.
            let d = st.dense(l);
            let part = self.theta[l] / (R::ONE - st.u[l]);
            let xs = [d.x, d.state(part * R::HALF).0, lane(&self.z, l)];
            sinks[l].piece::<B>(&c.lane(l), st.s[l], xs, self.theta[l] * h[l]);
        }
    }

    /// The Filippov rule at the event, branch-free over the lanes: the
    /// lanes that met no event keep what they have.
    #[inline(always)]
    fn apply_rule<B: BacklashLaw>(
        &self,
        c: &CoeffLanes<R, L>,
        st: &mut SwitchLanes<R, L>,
        sinks: &mut [impl EventSink<R>; L],
    ) {
        let lane = SwitchLanes::<R, L>::lane;
        let end = R::from_f64(4.0) * R::EPSILON;
        // The values lanes without an event keep, read as a snapshot: a
        // lane loop that writes back what it read makes masked stores (see
        // `core::lanes`).
        let (before, x0, u0, active) = snapshot((st.s, st.x, st.u, st.active));
        let (stick_fraction, free, events) = snapshot((st.stick_fraction, st.free, st.events));
        let (arrivals, stick_entries, crossings) =
            snapshot((st.arrivals, st.stick_entries, st.crossings));
        let mut arrives = [false; L];
        let mut on_kink = [false; L];
        for l in 0..L {
            let m = self.meets[l];
            let cl = c.lane(l);
            let s = before[l];
            let mut x = lane(&self.z, l);
            let u = u0[l] + self.theta[l];
            let stuck = s == R::ZERO;
            st.stick_fraction[l] =
                stick_fraction[l] + if m & stuck { self.theta[l] } else { R::ZERO };
            st.free[l] = free[l] | (m & !stuck);
            let which = self.which[l];
            let (hi, lo) = (which == EventFn::KinkHi, which == EventFn::KinkLo);
            on_kink[l] = hi || lo;
            x[0] = if hi {
                R::ONE
            } else if lo {
                -R::ONE
            } else {
                x[0]
            };
            x[2] = if on_kink[l] { x[2] } else { cl.v / cl.rl };
            let (mut k1, mut k2) = model::k_rates::<R, B>(&cl, x);
            // Arriving from Omega1 the flow rises (K1 > 0), from Omega2 it
            // falls (K2 < 0). The other sign is a tangency located to
            // rounding, or a departure too shallow to resolve that returns
            // at once: either way the flow arrives from side s.
            k1 = if s > R::ZERO { k1.max(R::EPSILON) } else { k1 };
            k2 = if s < R::ZERO { k2.min(-R::EPSILON) } else { k2 };
            let arrival_sign = model::sigma_rule(k1, k2).friction_sign::<R>();
            arrives[l] = which == EventFn::Sigma;
            let exit_sign = if which == EventFn::K1 {
                R::ONE
            } else {
                -R::ONE
            };
            let next = if arrives[l] {
                arrival_sign
            } else if on_kink[l] {
                s
            } else {
                exit_sign
            };
            let arrived = m & arrives[l];
            st.arrivals[l] = arrivals[l] + arrived as u32;
            st.stick_entries[l] = stick_entries[l] + (arrived & (next == R::ZERO)) as u32;
            st.crossings[l] = crossings[l] + (arrived & (next != R::ZERO) & (next != s)) as u32;
            for i in 0..3 {
                st.x[i][l] = if m { x[i] } else { x0[i][l] };
            }
            st.s[l] = if m { next } else { s };
            st.u[l] = if m { u } else { u0[l] };
            st.events[l] = events[l] + m as u32;
            st.active[l] = if m { R::ONE - u > end } else { active[l] };
        }
        for l in (0..L).filter(|&l| self.meets[l]) {
            sinks[l].event();
            let x = lane(&st.x, l);
            sinks[l].jump::<B>(&c.lane(l), self.which[l], x, before[l], st.s[l]);
            if arrives[l] {
                sinks[l].arrival(st.u[l], x, st.s[l]);
            } else if !on_kink[l] {
                sinks[l].stick_exit(st.u[l]);
            }
        }
    }
}

/// The rest of every lane's step from where its event left it, in its new
/// mode: one partial RK4 step, with its dense output.
// Lanes are indexed explicitly: that is the structure-of-arrays layout.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn restart_lanes<R: Real, B: BacklashLaw, const L: usize>(
    c: &CoeffLanes<R, L>,
    phase: &StepPhase<R>,
    h: &[R; L],
    st: &mut SwitchLanes<R, L>,
    sinks: &mut [impl EventSink<R>; L],
) {
    let lane = SwitchLanes::<R, L>::lane;
    for l in 0..L {
        let (x, s, u) = (lane(&st.x, l), st.s[l], st.u[l]);
        let (y, dense) = rk4_partial::<R, B>(&c.lane(l), phase, h[l], x, s, u, R::ONE - u);
        for i in 0..3 {
            st.y[i][l] = y[i];
            st.k1[i][l] = dense.k1[i];
            st.k23[i][l] = dense.k23[i];
            st.k4[i][l] = dense.k4[i];
        }
        st.dt[l] = dense.dt;
        if st.active[l] {
            sinks[l].field_evals(RK4_EVALS);
        }
    }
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
    let (y, dense) = rk4::<R, B>(c, x, s, h, phase.forcing);
    sink.field_evals(RK4_EVALS);
    if mode_holds::<R, B>(c, y, s) && kink_free::<R, B>(x[0], y[0]) {
        sink.piece::<B>(c, s, [x, dense.state(R::HALF).0, y], h);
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
pub(crate) fn runaway<R: Real>(x: [R; 3]) -> bool {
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
        let p = crate::core::model::Params::linear_ramp();
        (p.coeffs(), StepPhase::new(0.0, 1.0, 0.1))
    }

    #[test]
    fn switched_step_arrives_on_sigma_at_the_known_fraction() {
        use crate::core::model::Cubic;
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
        use crate::core::model::Cubic;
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
        use crate::core::model::Cubic;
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

    /// A step's coefficients, phase, length, state and mode, with the plain
    /// step's end and dense output.
    type EventStart<R> = (Coeffs<R>, StepPhase<R>, R, [R; 3], R, [R; 3], Dense<R>);

    /// Starts of steps that meet an event, one per instance along fs.
    fn event_starts<R: Real, B: BacklashLaw>(lanes: usize) -> Vec<EventStart<R>> {
        let n = 64;
        let phases = PhaseTable::<R>::new(n);
        (0..lanes)
            .map(|l| {
                // Along fs at f0 = 3, from slip through stick-slip: every
                // instance meets Sigma in every period.
                let p = crate::core::model::Params {
                    fs: 1.2 + 0.07 * l as f64,
                    f0: 3.0,
                    ..Default::default()
                };
                let c = p.coeffs::<R>();
                let h = R::from_f64(p.period() / n as f64);
                let mut x = [R::ZERO; 3];
                let mut s = initial_sign::<R, B>(&c, x);
                // The first event after some settling, skipping l of them.
                let mut skip = l;
                for k in 0..100 * n as usize {
                    let kp = k % n as usize;
                    let phase = phases.phase(kp);
                    let (y, dense) = rk4::<R, B>(&c, x, s, h, phase.forcing);
                    let calm = mode_holds::<R, B>(&c, y, s) && kink_free::<R, B>(x[0], y[0]);
                    if !calm && k > 640 {
                        if skip == 0 {
                            return (c, phase, h, x, s, y, dense);
                        }
                        skip -= 1;
                    }
                    let out = lane_step::<R, B>(&c, &phase, h, x, s, 8, &mut NoSink);
                    (x, s) = (out.x, out.s);
                }
                panic!("lane {l} met too few events")
            })
            .collect()
    }

    /// The block's switched step equals the one-lane step on every lane,
    /// to the bit, whatever the other lanes do (lanes with an odd index
    /// are left out of the block's step and must not change).
    fn block_matches_lanes<R: Real, B: BacklashLaw>() {
        const L: usize = 16;
        let starts = event_starts::<R, B>(L);
        for (l, st) in starts.iter().enumerate() {
            let (c, phase, h, x, s, y, dense) = *st;
            // Every lane of the block runs its own parameters, but a
            // block shares its step's phase: give all lanes lane l's.
            let mut sw = SwitchLanes::<R, L>::default();
            let mut coeffs = [c; L];
            let mut hs = [h; L];
            for (m, other) in starts.iter().enumerate() {
                coeffs[m] = other.0;
                hs[m] = other.2;
                sw.start(m, other.3, other.4, other.5, &other.6);
                sw.active[m] = m % 2 == 0 || m == l;
            }
            let before = sw;
            switched_lanes::<R, B, L>(
                &CoeffLanes::new(&coeffs),
                &phase,
                &hs,
                &mut sw,
                8,
                &mut [NoSink; L],
            );
            let one = switched_step::<R, B>(&c, &phase, h, x, s, y, dense, 8, &mut NoSink);
            assert_eq!(sw.outcome(l), one, "lane {l}");
            for m in (1..L).step_by(2).filter(|&m| m != l) {
                assert_eq!(sw.outcome(m), before.outcome(m), "idle lane {m}");
            }
        }
    }

    #[test]
    fn block_switched_step_matches_the_one_lane_step() {
        use crate::core::model::{Cubic, Deadzone};
        block_matches_lanes::<f64, Cubic>();
        block_matches_lanes::<f32, Cubic>();
        block_matches_lanes::<f64, Deadzone>();
        block_matches_lanes::<f32, Deadzone>();
    }

    #[test]
    fn partial_phase_matches_libm() {
        let n = 64;
        let k = 17;
        let phase = PhaseTable::<f64>::new(n).phase(k);
        let exact = |u: f64| (std::f64::consts::TAU * (k as f64 + u) / n as f64).sin();
        for u in [0.0, 0.25, 0.5, 0.9, 1.0] {
            assert!((phase.forcing_sin(u) - exact(u)).abs() < 1e-15);
        }
        for (f, u) in phase.forcing.iter().zip([0.0, 0.5, 1.0]) {
            assert!((f - exact(u)).abs() < 1e-15);
        }
    }

    /// The GPU's phase rows leave out the forcing at a step's start, which
    /// must be sin_k to the bit in either precision.
    #[test]
    fn start_forcing_is_sin_k() {
        fn check<R: Real>(n: u32) {
            for p in PhaseTable::<R>::new(n).phases() {
                assert!(p.forcing[0] == p.sin_k, "N = {n}");
            }
        }
        for n in [4, 7, 64, 1000] {
            check::<f32>(n);
            check::<f64>(n);
        }
    }
}
