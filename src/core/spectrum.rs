//! The Lyapunov spectrum's pieces that every integrator shares (the
//! ensemble's backends and the reference): the saltation matrices of the
//! model, the tangent state with its once-per-period re-orthonormalisation
//! and the growth kept over the window, the spectrum an instance reports,
//! and the dynamics class drawn from it.
//!
//! With n = e3 the normal of Sigma, the saltation matrices of this model
//! are diagonal: the fields F1, F2 and Fs differ only in their x3-rate, so
//! S = I + (f_a - f_b) n^T / (n . f_b) = diag(1, 1, f_a3 / f_b3). A
//! crossing scales the Sigma-normal deviation by K2 / K1 (or K1 / K2),
//! which is in [0, 1); a stick entry (f_a3 = 0) removes it, so the basis
//! keeps rank 2 and lambda3 = -inf for an orbit that sticks; a stick exit
//! and a kink of the dead zone (where the field is continuous) have S = I.

use crate::core::model::{self, Backlash, BacklashLaw, Coeffs, Cubic, Deadzone};
use crate::core::real::Real;
use serde::Serialize;

/// Three deviation vectors, one per entry.
pub(crate) type Basis<R> = [[R; 3]; 3];

/// The unit basis.
pub fn identity<R: Real>() -> Basis<R> {
    std::array::from_fn(|j| std::array::from_fn(|i| if i == j { R::ONE } else { R::ZERO }))
}

/// The Sigma-normal entry f_a3 / f_b3 of the saltation matrix of an arrival
/// on Sigma at `x`, from the mode with friction sign `s` into `next` (0 for
/// a stick entry, which always gives 0), and whether a crossing grazes:
/// |f_b3| too small to divide by. A grazing crossing is taken as
/// continuous (S = I).
#[inline(always)]
pub(crate) fn sigma_saltation<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    x: [R; 3],
    s: R,
    next: R,
) -> (R, bool) {
    let rate = model::load_rate(c, B::g(x[0]), x[1], x[2]);
    let before = rate + s * c.fs;
    let after = if next == R::ZERO {
        R::ZERO
    } else {
        rate + next * c.fs
    };
    // A stick entry removes the normal deviation whatever n . f_b is
    // (S33 = 1 - f_b3 / f_b3); only a crossing divides by it.
    let sticks = next == R::ZERO;
    let grazes = !sticks && before.abs() <= grazing_rate::<R>() * (R::ONE + rate.abs() + c.fs);
    let ratio = if grazes { R::ONE } else { after / before };
    // A Filippov crossing contracts: the ratio is in [0, 1).
    let s33 = if sticks {
        R::ZERO
    } else {
        ratio.max(R::ZERO).min(R::ONE)
    };
    (s33, grazes)
}

/// [`sigma_saltation`] with the backlash law chosen at run time.
pub(crate) fn sigma_saltation_dyn(
    c: &Coeffs<f64>,
    backlash: Backlash,
    x: [f64; 3],
    s: f64,
    next: f64,
) -> (f64, bool) {
    match backlash {
        Backlash::Cubic => sigma_saltation::<f64, Cubic>(c, x, s, next),
        Backlash::Deadzone => sigma_saltation::<f64, Deadzone>(c, x, s, next),
    }
}

/// Below this many machine epsilons (relative to the rates at the event)
/// n . f_b counts as zero.
pub(crate) const GRAZING_ULPS: f64 = 64.0;

#[inline(always)]
fn grazing_rate<R: Real>() -> R {
    R::from_f64(GRAZING_ULPS) * R::EPSILON
}

/// A third vector whose part outside the span of the first two is below
/// this many machine epsilons of its length has collapsed onto that plane:
/// rounding left after a stick entry, never a growth over one period.
pub(crate) const COLLAPSE_ULPS: f64 = 256.0;

#[inline(always)]
fn collapse<R: Real>() -> R {
    R::from_f64(COLLAPSE_ULPS) * R::EPSILON
}

/// A factor of each kept growth is 2^OCTAVE; growths are kept in
/// [2^-OCTAVE, 2^OCTAVE] by exact power-of-two rescaling.
pub(crate) const OCTAVE: i32 = 32;
/// Rescalings tried per period (enough for any factor f32 or f64 can hold).
pub(crate) const RESCALES: u32 = 4;

/// One instance's tangent state: the basis, and per direction the product
/// of its per-period growths over the window as a mantissa and a count of
/// octaves (so the logarithm is taken once, on the host, and needs no
/// `log` in the kernel: WGSL has none for f64). Each period adds one
/// rounding of the mantissa, so the sum of logs is as exact as a
/// compensated sum in the same precision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Tangent<R> {
    pub basis: Basis<R>,
    pub growth: [R; 3],
    pub octaves: [R; 3],
    /// Times the Sigma-normal direction was removed in the window (stick
    /// entries, and a window that starts in stick).
    pub collapses: u32,
    /// Arrivals whose saltation was guarded as grazing, in the window.
    pub grazings: u32,
}

impl<R: Real> Default for Tangent<R> {
    fn default() -> Self {
        Self {
            basis: identity(),
            growth: [R::ONE; 3],
            octaves: [R::ZERO; 3],
            collapses: 0,
            grazings: 0,
        }
    }
}

impl<R: Real> crate::core::fields::Fields<R> for Tangent<R> {
    fn visit(&mut self, _: usize, v: &mut impl crate::core::fields::Visit<R>) {
        let [a, b, c] = &mut self.basis;
        v.vec3("tangent_a", a);
        v.vec3("tangent_b", b);
        v.vec3("tangent_c", c);
        v.vec3("growth", &mut self.growth);
        v.vec3("octaves", &mut self.octaves);
        v.count("collapses", &mut self.collapses);
        v.count("grazings", &mut self.grazings);
    }
}

#[inline(always)]
fn dot<R: Real>(a: [R; 3], b: [R; 3]) -> R {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl<R: Real> Tangent<R> {
    /// The tangent state at the start: the unit basis, without its
    /// Sigma-normal vector for a start in stick (which, where the window
    /// starts at once, counts as a collapse in the window).
    pub(crate) fn start(in_stick: bool, window_starts: bool) -> Self {
        let mut t = Self::default();
        if in_stick {
            t.basis[2] = [R::ZERO; 3];
            t.collapses = window_starts as u32;
        }
        t
    }

    /// The end of a forcing period: modified Gram–Schmidt on the basis, and
    /// (in the window) each direction's growth over the period kept. A
    /// third direction that has collapsed onto the plane of the other two
    /// (after a stick entry) is set to zero, so that no rounding is ever
    /// normalised into a direction, and stays zero; with `reseed` (at the
    /// start of a window that does not start in stick, so that a stick in
    /// the transient does not decide lambda3) it is set to the normal of
    /// the other two instead.
    #[inline(always)]
    pub(crate) fn reorthonormalise(&mut self, in_window: bool, reseed: bool) {
        let [mut a, mut b, mut c] = self.basis;
        let na = dot(a, a).sqrt();
        a = a.map(|v| v / na);
        let ab = dot(a, b);
        b = std::array::from_fn(|i| b[i] - ab * a[i]);
        let nb = dot(b, b).sqrt();
        b = b.map(|v| v / nb);
        let before = dot(c, c).sqrt();
        let ac = dot(a, c);
        c = std::array::from_fn(|i| c[i] - ac * a[i]);
        let bc = dot(b, c);
        c = std::array::from_fn(|i| c[i] - bc * b[i]);
        let nc = dot(c, c).sqrt();
        let collapsed = nc <= collapse::<R>() * before;
        let normal = [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ];
        c = if !collapsed {
            c.map(|v| v / nc)
        } else if reseed {
            normal
        } else {
            [R::ZERO; 3]
        };
        self.basis = [a, b, c];
        if in_window {
            let norms = [na, nb, if collapsed { collapse::<R>() } else { nc }];
            let (up, down) = (
                R::from_f64(2f64.powi(OCTAVE)),
                R::from_f64(2f64.powi(-OCTAVE)),
            );
            for (k, n) in norms.into_iter().enumerate() {
                let mut g = self.growth[k] * n;
                let mut o = self.octaves[k];
                for _ in 0..RESCALES {
                    let (high, low) = (g > up, g < down);
                    g = if high {
                        g * down
                    } else if low {
                        g * up
                    } else {
                        g
                    };
                    o += if high {
                        R::ONE
                    } else if low {
                        -R::ONE
                    } else {
                        R::ZERO
                    };
                }
                self.growth[k] = g;
                self.octaves[k] = o;
            }
        }
    }

    /// The exponents over a window of `window_time`: lambda_k is the log
    /// of direction k's growth per unit time; lambda3 = -inf where the
    /// Sigma-normal direction collapsed in the window.
    pub(crate) fn exponents(&self, window_time: f64) -> [f64; 3] {
        let ln2 = std::f64::consts::LN_2;
        let mut l: [f64; 3] = std::array::from_fn(|k| {
            (self.growth[k].to_f64().ln() + self.octaves[k].to_f64() * OCTAVE as f64 * ln2)
                / window_time
        });
        if self.collapses > 0 {
            l[2] = f64::NEG_INFINITY;
        }
        l
    }
}

/// The Lyapunov spectrum of one instance over the window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Lyapunov {
    /// lambda1 >= lambda2 >= lambda3, per unit time; lambda3 is -inf for
    /// an orbit that sticks in the window (the saltation matrix of a stick
    /// entry has rank 2).
    pub exponents: [f64; 3],
    /// How often the Sigma-normal deviation was removed in the window:
    /// stick entries, and one for a window that starts in stick.
    pub stuck_direction: u32,
    /// Arrivals on Sigma whose saltation was guarded as grazing.
    pub grazings: u32,
}

impl Lyapunov {
    /// The spectrum from the three exponents as measured (sorted, largest first).
    pub fn new(mut exponents: [f64; 3], stuck_direction: u32, grazings: u32) -> Self {
        exponents.sort_by(|a, b| b.total_cmp(a));
        Self {
            exponents,
            stuck_direction,
            grazings,
        }
    }
}

/// |lambda1| at most this (per unit time) counts as zero: quasi-periodic
/// motion, neither contracting nor expanding. The ensemble's lambda1 of
/// periodic and quasi-periodic orbits converges to within it over the
/// default window (see the README's convergence table).
pub const LAMBDA_ZERO: f64 = 0.01;

/// The kind of motion over the window, from the period detector and lambda1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Dynamics {
    /// A period k <= `crate::core::observe::PERIOD_MAX` found.
    Periodic(u32),
    /// No period up to `crate::core::observe::PERIOD_MAX`, lambda1 < -[`LAMBDA_ZERO`]: an
    /// attracting orbit of a longer period (or not yet settled).
    LongPeriod,
    /// No period, |lambda1| <= [`LAMBDA_ZERO`].
    QuasiPeriodic,
    /// lambda1 > [`LAMBDA_ZERO`].
    Chaotic,
    /// The instance diverged.
    Diverged,
}

impl Dynamics {
    /// The categories of the dynamics map, in code order.
    pub(crate) const NAMES: [&'static str; 5] = [
        "periodic",
        "long_period",
        "quasi_periodic",
        "chaotic",
        "diverged",
    ];

    /// The one classification rule: a positive lambda1 is chaos whatever
    /// the detector says (a sampled chaotic orbit can look periodic only
    /// to within its tolerance); otherwise a period found is periodic.
    pub(crate) fn classify(period: u32, lambda1: f64, diverged: bool) -> Self {
        if diverged || !lambda1.is_finite() {
            Dynamics::Diverged
        } else if lambda1 > LAMBDA_ZERO {
            Dynamics::Chaotic
        } else if period > 0 {
            Dynamics::Periodic(period)
        } else if lambda1 < -LAMBDA_ZERO {
            Dynamics::LongPeriod
        } else {
            Dynamics::QuasiPeriodic
        }
    }

    /// The index in [`Dynamics::NAMES`].
    pub(crate) fn code(self) -> u32 {
        match self {
            Dynamics::Periodic(_) => 0,
            Dynamics::LongPeriod => 1,
            Dynamics::QuasiPeriodic => 2,
            Dynamics::Chaotic => 3,
            Dynamics::Diverged => 4,
        }
    }

    pub fn name(self) -> &'static str {
        Self::NAMES[self.code() as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Iterating P = Q U Q^T, with U upper triangular and Q a rotation, the
    /// exponents are ln |U_ii| per iteration, whatever the mixing above the
    /// diagonal; e^(3 n) overflows both precisions long before n = 300, so
    /// this also checks the octaves.
    fn exponents_of_a_known_map<R: Real>() -> [f64; 3] {
        let u = [
            [3f64.exp(), 0.7, -0.4],
            [0.0, 1.0, 2.0],
            [0.0, 0.0, (-5f64).exp()],
        ];
        let (c, s) = (0.6f64, 0.8f64);
        let q = [
            [c, -s, 0.0],
            [s * 0.6, c * 0.6, -0.8],
            [s * 0.8, c * 0.8, 0.6],
        ];
        let mul = |a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]| -> [[f64; 3]; 3] {
            std::array::from_fn(|i| {
                std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum())
            })
        };
        let qt: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| q[j][i]));
        let p = mul(&mul(&q, &u), &qt);
        let mut t = Tangent::<R>::default();
        // A transient aligns the basis, then the growth is kept.
        let (transient, n) = (30, 300);
        for step in 0..transient + n {
            t.basis = t.basis.map(|v| {
                std::array::from_fn(|i| {
                    R::from_f64((0..3).map(|k| p[i][k] * v[k].to_f64()).sum::<f64>())
                })
            });
            t.reorthonormalise(step >= transient, false);
        }
        t.exponents(n as f64)
    }

    #[test]
    fn qr_recovers_the_exponents_of_a_known_linear_map() {
        let want = [3.0, 0.0, -5.0];
        for (got, bound) in [
            (exponents_of_a_known_map::<f64>(), 1e-12),
            (exponents_of_a_known_map::<f32>(), 1e-5),
        ] {
            for k in 0..3 {
                assert!((got[k] - want[k]).abs() <= bound, "{got:?}");
            }
        }
    }

    #[test]
    fn saltation_of_a_crossing_is_the_ratio_of_the_k_rates() {
        let p = crate::core::model::Params::default();
        let c = p.coeffs::<f64>();
        // On Sigma, x2 such that the load rate is 3 fs: K1 = 4 fs, K2 = 2 fs.
        let x1 = 0.4;
        let rate = |x2: f64| model::load_rate(&c, Cubic::g(x1), x2, p.sigma_speed());
        let x2 = (3.0 * p.fs - rate(0.0)) / p.c3;
        let x = [x1, x2, p.sigma_speed()];
        assert!((rate(x2) - 3.0 * p.fs).abs() < 1e-12);
        let (s33, grazes) = sigma_saltation::<f64, Cubic>(&c, x, 1.0, -1.0);
        assert!((s33 - 0.5).abs() < 1e-12 && !grazes, "{s33}");
        // Into stick the normal deviation is removed; staying, it is kept.
        assert_eq!(sigma_saltation::<f64, Cubic>(&c, x, 1.0, 0.0).0, 0.0);
        assert_eq!(sigma_saltation::<f64, Cubic>(&c, x, 1.0, 1.0).0, 1.0);
    }

    #[test]
    fn dynamics_classes() {
        assert_eq!(Dynamics::classify(2, -0.5, false), Dynamics::Periodic(2));
        assert_eq!(Dynamics::classify(0, -0.5, false), Dynamics::LongPeriod);
        assert_eq!(Dynamics::classify(0, 0.001, false), Dynamics::QuasiPeriodic);
        assert_eq!(Dynamics::classify(3, 0.2, false), Dynamics::Chaotic);
        assert_eq!(Dynamics::classify(1, -0.5, true), Dynamics::Diverged);
    }
}
