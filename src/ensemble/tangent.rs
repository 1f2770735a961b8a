//! The tangent dynamics of the switched scheme, for Lyapunov exponents
//! through sliding: each instance's basis of three deviation vectors is
//! moved by the variational equation along every piece of every step
//! (with the RK4 stages of a linear equation, on the states the scheme's
//! dense output gives), and jumped by the saltation matrix at every event
//! ([`crate::core::spectrum`] has the matrices, the per-period
//! re-orthonormalisation and the growth kept over the window).
//! `shaders/sweep.wgsl` ports it name for name.

use super::scheme::{EventFn, EventSink};
use crate::core::model::{self, BacklashLaw, CoeffLanes, Coeffs};
use crate::core::real::Real;
use crate::core::spectrum::{sigma_saltation, Basis, Tangent};

/// Three vectors of `L` lanes each, as structure-of-arrays: vector j,
/// component i, lane l.
pub(crate) type BasisLanes<R, const L: usize> = [[[R; L]; 3]; 3];

/// Moves the bases of `L` lanes along one piece of each lane's step, in
/// the mode with friction sign `s[l]`: through `xs` (start, middle from the
/// dense output, end; point, component, lane) over `dt[l]`, by the RK4
/// step of the variational equation d(dx)/dt = J(t) dx (the stages of a
/// linear equation need J at the start, middle and end only). Only lanes
/// with `keep[l]` change. Each stage is a short loop over the lanes, so a
/// block's lanes move together in SIMD; one instance is the case L = 1.
///
/// A piece never crosses a kink of the dead zone (kinks are events), so
/// there g' is the one of the middle, whichever side of a kink the ends
/// sit on.
// Lanes are indexed explicitly: that is the structure-of-arrays layout.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
pub(crate) fn segment_lanes<R: Real, B: BacklashLaw, const L: usize>(
    c: &CoeffLanes<R, L>,
    s: &[R; L],
    xs: &[[[R; L]; 3]; 3],
    dt: &[R; L],
    basis: &mut BasisLanes<R, L>,
    keep: &[bool; L],
) {
    // The Jacobians at the three points, by their varying entries.
    let mut jac = [[model::Jacobian {
        dg: R::ZERO,
        s2: R::ZERO,
        j33: R::ZERO,
    }; L]; 3];
    for p in 0..3 {
        for l in 0..L {
            let x = [xs[p][0][l], xs[p][1][l], xs[p][2][l]];
            let dg = B::dg(if B::KINKS { xs[1][0][l] } else { x[0] });
            jac[p][l] = model::Jacobian::at(&c.lane(l), x, s[l], dg);
        }
    }
    // One stage: k = J_p (v + a k_prev), lane by lane.
    let stage = |p: usize, v: &[[R; L]; 3], a: &[R; L], prev: &[[R; L]; 3]| {
        let mut k = [[R::ZERO; L]; 3];
        for l in 0..L {
            let w = [
                v[0][l] + a[l] * prev[0][l],
                v[1][l] + a[l] * prev[1][l],
                v[2][l] + a[l] * prev[2][l],
            ];
            let kl = jac[p][l].apply(&c.lane(l), w);
            for r in 0..3 {
                k[r][l] = kl[r];
            }
        }
        k
    };
    let zero = [R::ZERO; L];
    let none = [[R::ZERO; L]; 3];
    let hh = dt.map(|d| d * R::HALF);
    for v in basis.iter_mut() {
        let k1 = stage(0, v, &zero, &none);
        let k2 = stage(1, v, &hh, &k1);
        let k3 = stage(1, v, &hh, &k2);
        let k4 = stage(2, v, dt, &k3);
        for i in 0..3 {
            for l in 0..L {
                let step = dt[l] / R::from_f64(6.0)
                    * (k1[i][l] + R::TWO * (k2[i][l] + k3[i][l]) + k4[i][l]);
                v[i][l] += if keep[l] { step } else { R::ZERO };
            }
        }
    }
}

/// Lane `l`'s vectors of a block's bases.
#[inline(always)]
pub(crate) fn lane_basis<R: Real, const L: usize>(b: &BasisLanes<R, L>, l: usize) -> Basis<R> {
    std::array::from_fn(|j| std::array::from_fn(|i| b[j][i][l]))
}

/// Sets lane `l`'s vectors of a block's bases.
#[inline(always)]
pub(crate) fn set_lane_basis<R: Real, const L: usize>(
    b: &mut BasisLanes<R, L>,
    l: usize,
    v: &Basis<R>,
) {
    for j in 0..3 {
        for i in 0..3 {
            b[j][i][l] = v[j][i];
        }
    }
}

/// [`segment_lanes`] for one instance.
#[inline(always)]
pub(crate) fn segment<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    s: R,
    xs: [[R; 3]; 3],
    dt: R,
    basis: &mut Basis<R>,
) {
    let mut lanes: BasisLanes<R, 1> = basis.map(|v| v.map(|x| [x]));
    let xs = xs.map(|x| x.map(|v| [v]));
    segment_lanes::<R, B, 1>(
        &CoeffLanes::new(&[*c]),
        &[s],
        &xs,
        &[dt],
        &mut lanes,
        &[true],
    );
    *basis = lanes.map(|v| v.map(|x| x[0]));
}

/// An [`EventSink`] that moves one lane's tangent basis along the pieces
/// of a switched step and applies the saltation matrix at its events.
#[derive(Debug, Clone, Copy)]
pub struct TangentSink<R> {
    pub basis: Basis<R>,
    pub collapses: u32,
    pub grazings: u32,
    pub in_window: bool,
}

impl<R: Real> TangentSink<R> {
    pub fn new(basis: Basis<R>, in_window: bool) -> Self {
        Self {
            basis,
            collapses: 0,
            grazings: 0,
            in_window,
        }
    }

    /// Writes what the step did back into the lane's tangent state.
    pub(crate) fn finish(&self, t: &mut Tangent<R>) {
        t.basis = self.basis;
        t.collapses += self.collapses;
        t.grazings += self.grazings;
    }
}

impl<R: Real> EventSink<R> for TangentSink<R> {
    #[inline(always)]
    fn arrival(&mut self, _: R, _: [R; 3], _: R) {}
    #[inline(always)]
    fn stick_exit(&mut self, _: R) {}

    #[inline(always)]
    fn piece<B: BacklashLaw>(&mut self, c: &Coeffs<R>, s: R, xs: [[R; 3]; 3], dt: R) {
        segment::<R, B>(c, s, xs, dt, &mut self.basis);
    }

    #[inline(always)]
    fn jump<B: BacklashLaw>(&mut self, c: &Coeffs<R>, which: EventFn, x: [R; 3], s: R, next: R) {
        if which == EventFn::Sigma {
            let (s33, grazes) = sigma_saltation::<R, B>(c, x, s, next);
            for v in self.basis.iter_mut() {
                v[2] = v[2] * s33;
            }
            let counted = self.in_window as u32;
            self.collapses += counted * (next == R::ZERO) as u32;
            self.grazings += counted * grazes as u32;
        }
    }
}
