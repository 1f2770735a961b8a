//! The Taylor-series stepper of the reference integrator. Within one mode
//! the model's field is a polynomial in the state (the cubic backlash law,
//! or one linear piece of the dead zone, and the cubic slip term) plus the
//! forcing f1 sin(omega t), so the Taylor coefficients of the solution
//! follow from those of the field by the recurrences of automatic
//! differentiation: Cauchy products for the powers, and the sine's own
//! two-term recurrence. At the reference's tolerance (rtol 1e-10) one step
//! costs about two Dormand–Prince steps and spans six to nine of them, and
//! its polynomial is the solution to that tolerance everywhere in the
//! step, so events are located on it directly.

use crate::core::model::{moves_outward, Backlash, Coeffs, Mode, CUBIC_A, CUBIC_B};

/// The order of the series: the error of a step of length h is about
/// |x_k| h^k for the last two coefficients, which the step size holds to
/// the tolerance. Measured at rtol 1e-10 on the paper's system with the
/// step cap at T/8: orders 12 and 14 run equally fast, 10 takes too many
/// steps and 16 too costly ones.
pub(crate) const ORDER: usize = 12;

/// The solution's Taylor coefficients about a point: x(t0 + tau) =
/// sum over k of `coef[k] tau^k`.
pub(crate) type Coefficients = [[f64; 3]; ORDER + 1];

/// The Taylor coefficients of one scalar along the solution.
pub(crate) type Scalar = [f64; ORDER + 1];

/// The series of one step: the state's, and those of the slip r = rl x3 -
/// v and of the load rate (K1 - fs = K2 + fs), which the recurrence forms
/// on the way and which are the model's event functions.
#[derive(Debug, Clone, Copy)]
pub struct Series {
    pub state: Coefficients,
    pub slip: Scalar,
    pub load: Scalar,
    /// The friction fs, which K1 and K2 add to the load rate.
    pub fs: f64,
}

/// The model's event functions, which a [`Series`] carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelEvent {
    /// rl x3 - v (Sigma).
    Slip,
    /// K1 and K2.
    K1,
    K2,
    /// x1 - 1 and x1 + 1 (the dead zone's kinks).
    KinkHi,
    KinkLo,
}

impl Series {
    /// The series of an event function along the step.
    pub(crate) fn of(&self, event: ModelEvent) -> Scalar {
        let shifted = |u: &Scalar, by: f64| {
            let mut out = *u;
            out[0] += by;
            out
        };
        let x1 = std::array::from_fn(|k| self.state[k][0]);
        match event {
            ModelEvent::Slip => self.slip,
            ModelEvent::K1 => shifted(&self.load, self.fs),
            ModelEvent::K2 => shifted(&self.load, -self.fs),
            ModelEvent::KinkHi => shifted(&x1, -1.0),
            ModelEvent::KinkLo => shifted(&x1, 1.0),
        }
    }
}

/// g(x1) within one piece: the cubic fit, or a + b x1 (a piece of the dead
/// zone: 0 inside, x1 -/+ 1 outside).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    Cubic,
    Linear { a: f64, b: f64 },
}

impl Piece {
    /// The piece the flow from x moves in: at a kink of the dead zone
    /// (|x1| = 1 exactly, where events land) the side x1 moves into.
    fn at(backlash: Backlash, c: &Coeffs<f64>, x: [f64; 3]) -> Self {
        match backlash {
            Backlash::Cubic => Piece::Cubic,
            Backlash::Deadzone => {
                let outer = x[0].abs() > 1.0 || (x[0].abs() == 1.0 && moves_outward(c.alpha, x));
                if outer {
                    Piece::Linear {
                        a: -x[0].signum(),
                        b: 1.0,
                    }
                } else {
                    Piece::Linear { a: 0.0, b: 0.0 }
                }
            }
        }
    }
}

/// The k-th coefficient of the product of two series, from their first
/// k + 1 coefficients. The term with w's k-th, which is usually the one
/// just computed, is added last, so that the rest need not wait for it.
#[inline(always)]
fn cauchy(u: &[f64; ORDER + 1], w: &[f64; ORDER + 1], k: usize) -> f64 {
    dot(&u[1..k + 1], &w[..k]) + u[0] * w[k]
}

/// The k-th coefficient of the square of a series (each pair once).
#[inline(always)]
fn square(u: &[f64; ORDER + 1], k: usize) -> f64 {
    let half = k.div_ceil(2);
    let middle = if k.is_multiple_of(2) {
        u[k / 2] * u[k / 2]
    } else {
        0.0
    };
    // As in `cauchy`, the term with u[k] last.
    let rest = if half > 0 {
        dot(&u[1..half], &u[k + 1 - half..k]) + u[0] * u[k]
    } else {
        0.0
    };
    2.0 * rest + middle
}

/// The sum of a\[j\] b\[n - 1 - j\] (b read backwards).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b.iter().rev()).map(|(x, y)| x * y).sum()
}

/// The Taylor coefficients of the solution from `x` in `mode` under
/// `backlash`, with the forcing's phase sin and cos of omega t0 at the
/// expansion point.
pub(crate) fn series(
    c: &Coeffs<f64>,
    backlash: Backlash,
    mode: Mode,
    x: [f64; 3],
    sin0: f64,
    cos0: f64,
    omega: f64,
) -> Series {
    let s = mode.friction_sign::<f64>();
    let piece = Piece::at(backlash, c, x);
    let mut x1 = [0.0; ORDER + 1];
    let mut x2 = [0.0; ORDER + 1];
    let mut x3 = [0.0; ORDER + 1];
    // x1^2, g(x1), the slip r = rl x3 - v, r^2 and r^3.
    let mut sq = [0.0; ORDER + 1];
    let mut r = [0.0; ORDER + 1];
    let mut r2 = [0.0; ORDER + 1];
    let mut load = [0.0; ORDER + 1];
    // sin and cos of omega (t0 + tau).
    let (mut sn, mut cs) = (sin0, cos0);
    (x1[0], x2[0], x3[0]) = (x[0], x[1], x[2]);
    // In stick x3 stays where it is, and so do the slip's powers.
    let still = s == 0.0;
    // The last turn only completes the slip and the load rate.
    for k in 0..=ORDER {
        r[k] = c.rl * x3[k] - if k == 0 { c.v } else { 0.0 };
        let g = match piece {
            Piece::Cubic => {
                sq[k] = square(&x1, k);
                CUBIC_A * cauchy(&x1, &sq, k) - CUBIC_B * x1[k]
            }
            Piece::Linear { a, b } => b * x1[k] + if k == 0 { b * a } else { 0.0 },
        };
        let r3 = if still {
            r2[k] = if k == 0 { r[0] * r[0] } else { 0.0 };
            if k == 0 {
                r[0] * r2[0]
            } else {
                0.0
            }
        } else {
            r2[k] = square(&r, k);
            cauchy(&r, &r2, k)
        };
        let constant = |v: f64| if k == 0 { v } else { 0.0 };
        let f1 = c.alpha * (x2[k] - x3[k]);
        let f2 = -c.k1 * g - c.c12 * x2[k] + c.c1 * x3[k] + constant(c.f0) + c.f1 * sn;
        load[k] = c.k2 * g + c.c3 * x2[k] - c.c34 * x3[k] + c.mu1 * r[k] - c.mu2 * r3;
        if k == ORDER {
            break;
        }
        let f3 = s * s * load[k] + constant(s * c.fs);
        let inv = 1.0 / (k + 1) as f64;
        x1[k + 1] = f1 * inv;
        x2[k + 1] = f2 * inv;
        x3[k + 1] = f3 * inv;
        (sn, cs) = (omega * cs * inv, -omega * sn * inv);
    }
    Series {
        state: std::array::from_fn(|k| [x1[k], x2[k], x3[k]]),
        slip: r,
        load,
        fs: c.fs,
    }
}

/// The natural step of a series: the largest h at which each of its last
/// two terms, |x_k| h^k, stays below `scale` in every component.
pub(crate) fn natural_step(coef: &Coefficients, scale: [f64; 3]) -> f64 {
    // The smaller of size_k^(-1/k), taken in logarithms (one exp).
    [ORDER - 1, ORDER]
        .iter()
        .map(|&k| {
            let size = (0..3).fold(0.0f64, |m, i| m.max(coef[k][i].abs() / scale[i]));
            -size.ln() / k as f64
        })
        .fold(f64::INFINITY, f64::min)
        .exp()
}

/// A scalar series at tau (Horner).
#[inline]
pub(crate) fn eval_scalar(coef: &Scalar, tau: f64) -> f64 {
    coef.iter().rev().fold(0.0, |acc, c| acc * tau + c)
}

/// A bound on |d/dtau| of a scalar series over tau in [0, h] (h >= 0): the
/// sum of k |c_k| h^(k-1).
pub(crate) fn slope_bound(coef: &Scalar, h: f64) -> f64 {
    let mut power = 1.0;
    let mut bound = 0.0;
    for (k, c) in coef.iter().enumerate().skip(1) {
        bound += k as f64 * c.abs() * power;
        power *= h;
    }
    bound
}

/// The state's series at tau (Horner).
#[inline]
pub(crate) fn eval(coef: &Coefficients, tau: f64) -> [f64; 3] {
    let mut out = coef[ORDER];
    for k in (0..ORDER).rev() {
        for i in 0..3 {
            out[i] = out[i] * tau + coef[k][i];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::model::{field_dyn, Params};

    /// The first coefficient is the state and the second the field there.
    #[test]
    fn first_coefficients_are_state_and_field() {
        let p = Params::default();
        let c = p.coeffs();
        for (bl, x) in [
            (Backlash::Cubic, [0.7, -1.3, 9.2]),
            (Backlash::Deadzone, [1.6, 0.4, 10.5]),
            (Backlash::Deadzone, [-0.3, 0.4, 9.5]),
        ] {
            for mode in [Mode::Omega1, Mode::Omega2, Mode::Stick] {
                let phase: f64 = 0.37;
                let coef = series(&c, bl, mode, x, phase.sin(), phase.cos(), p.omega).state;
                let f = field_dyn(&c, bl, x, mode, phase.sin());
                assert_eq!(coef[0], x);
                for i in 0..3 {
                    assert!((coef[1][i] - f[i]).abs() <= 1e-12 * (1.0 + f[i].abs()));
                }
            }
        }
    }

    /// The forcing's coefficients are those of sin: on x2' = f1 sin(omega t)
    /// alone (every other coefficient zero) x2 = -f1 cos(omega t) / omega
    /// + const, which the series must match over a whole step.
    #[test]
    fn forcing_series_matches_the_sine() {
        let mut p = Params::default();
        for name in [
            "alpha", "k1", "k2", "c1", "c2", "c3", "c4", "mu1", "mu2", "f0", "fs",
        ] {
            p.set(name, 0.0).unwrap();
        }
        let c = p.coeffs();
        let t0: f64 = 1.234;
        let w = p.omega;
        let coef = series(
            &c,
            Backlash::Cubic,
            Mode::Omega1,
            [0.0; 3],
            (w * t0).sin(),
            (w * t0).cos(),
            w,
        )
        .state;
        for tau in [0.01, 0.02, 0.04] {
            let exact = -p.f1 * ((w * (t0 + tau)).cos() - (w * t0).cos()) / w;
            let x = eval(&coef, tau);
            assert!(
                (x[1] - exact).abs() < 1e-13,
                "tau {tau}: {} vs {exact}",
                x[1]
            );
        }
    }
}
