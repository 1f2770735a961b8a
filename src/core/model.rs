//! The relative rotation system with backlash and dry friction (the paper's
//! eq. 7): its 15 parameters, the fields F1, F2 and the sliding field Fs,
//! the rates K1 and K2 across Sigma, and the Filippov rules (eqs. 13–20).
//! Everything here is generic over [`Real`], so the reference integrator and
//! the ensemble backends share one definition (the WGSL port of the fields
//! sits in `shaders/sweep.wgsl`).

use crate::core::real::Real;
use serde::Serialize;
use std::fmt;

/// An error in the model's input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A name that is not one of [`PARAM_NAMES`].
    #[error("unknown parameter '{0}' (expected one of: {names})", names = PARAM_NAMES.join(", "))]
    UnknownParameter(String),
    /// A parameter value that is NaN or infinite.
    #[error("parameter {name} = {value} is not a finite number")]
    NotFinite { name: String, value: f64 },
    /// A parameter outside the range where the model is defined.
    #[error("parameter {name} = {value} is out of range: {why}")]
    OutOfRange {
        name: String,
        value: f64,
        why: &'static str,
    },
}

/// Declares the parameters once: the struct, its defaults, the names in
/// storage order and the conversions to and from an array.
macro_rules! parameters {
    ($( $(#[$m:meta])* $name:ident = $default:expr ),* $(,)?) => {
        /// The 15 parameters of eq. (7), with the paper's defaults (eq. 21,
        /// and fs = 1.5 from eq. 22).
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
        pub struct Params {
            $( $(#[$m])* pub $name: f64, )*
        }

        impl Default for Params {
            fn default() -> Self {
                Self { $( $name: $default, )* }
            }
        }

        /// The parameter names, in the paper's vocabulary and in storage order.
        pub const PARAM_NAMES: [&str; PARAM_COUNT] = [$( stringify!($name), )*];

        impl Params {
            /// The parameters in [`PARAM_NAMES`] order.
            pub fn to_array(&self) -> [f64; PARAM_COUNT] {
                [$( self.$name, )*]
            }

            /// The inverse of [`Params::to_array`].
            pub fn from_array(a: [f64; PARAM_COUNT]) -> Self {
                let [$( $name, )*] = a;
                Self { $( $name, )* }
            }
        }
    };
}

/// How many parameters the model has.
pub(crate) const PARAM_COUNT: usize = 15;

parameters! {
    alpha = 10.0,
    k1 = 10.0,
    k2 = 10.0,
    c1 = 0.2,
    c2 = 0.1,
    c3 = 0.2,
    c4 = 0.2,
    mu1 = 0.1,
    mu2 = 0.0005,
    rl = 1.0,
    v = 10.0,
    f0 = 3.0,
    f1 = 1.5,
    omega = 10.0,
    fs = 1.5,
}

impl Params {
    /// The storage index of a parameter name.
    pub(crate) fn index_of(name: &str) -> Result<usize, ModelError> {
        PARAM_NAMES
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| ModelError::UnknownParameter(name.to_string()))
    }

    pub(crate) fn get(&self, name: &str) -> Result<f64, ModelError> {
        Ok(self.to_array()[Self::index_of(name)?])
    }

    /// Sets one parameter by name; the value is checked by [`Params::validate`].
    pub(crate) fn set(&mut self, name: &str, value: f64) -> Result<(), ModelError> {
        let mut a = self.to_array();
        a[Self::index_of(name)?] = value;
        let candidate = Self::from_array(a);
        candidate.validate()?;
        *self = candidate;
        Ok(())
    }

    /// Checks that every parameter is finite and that fs >= 0, omega > 0 and
    /// rl > 0 (a negative fs would make the sliding region repelling).
    pub(crate) fn validate(&self) -> Result<(), ModelError> {
        for (name, value) in PARAM_NAMES.iter().zip(self.to_array()) {
            if !value.is_finite() {
                return Err(ModelError::NotFinite {
                    name: name.to_string(),
                    value,
                });
            }
        }
        let check = |name: &str, value: f64, ok: bool, why| {
            if ok {
                Ok(())
            } else {
                Err(ModelError::OutOfRange {
                    name: name.to_string(),
                    value,
                    why,
                })
            }
        };
        check("fs", self.fs, self.fs >= 0.0, "must be >= 0")?;
        check("omega", self.omega, self.omega > 0.0, "must be > 0")?;
        check("rl", self.rl, self.rl > 0.0, "must be > 0")?;
        Ok(())
    }

    /// A special case whose solution is linear in time, for tests with an
    /// exact answer: every coefficient is zero but c3 = 1 and c4 = -1 (so
    /// the load rate is x2 alone), rl = 1, v = 10, f0 = 0.5, f1 = 0,
    /// omega = 10 and fs = 1. Then x2 grows at f0, off Sigma x3 grows at
    /// x2 + s fs, and on Sigma K1 = x2 + fs and K2 = x2 - fs.
    pub fn linear_ramp() -> Self {
        Self::from_array(std::array::from_fn(|i| match PARAM_NAMES[i] {
            "c3" => 1.0,
            "c4" => -1.0,
            "rl" => 1.0,
            "v" => 10.0,
            "f0" => 0.5,
            "omega" => 10.0,
            "fs" => 1.0,
            _ => 0.0,
        }))
    }

    /// The forcing period T = 2 pi / omega.
    pub fn period(&self) -> f64 {
        std::f64::consts::TAU / self.omega
    }

    /// The load speed on Sigma, v / Rl.
    pub(crate) fn sigma_speed(&self) -> f64 {
        self.v / self.rl
    }

    /// The coefficients in the working precision.
    pub fn coeffs<R: Real>(&self) -> Coeffs<R> {
        Coeffs::new(self)
    }
}

/// The backlash law g(x1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, serde::Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Backlash {
    /// The paper's cubic fit, g = 0.1538 x1^3 - 0.0566 x1.
    #[default]
    Cubic,
    /// The exact dead zone of eq. (5), with kinks at |x1| = 1.
    Deadzone,
}

impl Backlash {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Backlash::Cubic => "cubic",
            Backlash::Deadzone => "deadzone",
        }
    }
}

impl fmt::Display for Backlash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The cubic fit g = CUBIC_A x1^3 - CUBIC_B x1 (the shader gets these by name).
pub(crate) const CUBIC_A: f64 = 0.1538;
pub(crate) const CUBIC_B: f64 = 0.0566;

/// A backlash law as a type, so that hot loops are monomorphised on it.
pub trait BacklashLaw: Copy + Send + Sync + 'static {
    const KIND: Backlash;
    /// Whether g has kinks at |x1| = 1 that integrators must not step over.
    const KINKS: bool;
    fn g<R: Real>(x1: R) -> R;
    /// g'(x1) (at the dead zone's kinks, the outer side's slope).
    fn dg<R: Real>(x1: R) -> R;
}

/// The paper's cubic approximation of the dead zone.
#[derive(Clone, Copy)]
pub struct Cubic;
/// The exact dead zone, written without branches so that lanes vectorise.
#[derive(Clone, Copy)]
pub(crate) struct Deadzone;

impl BacklashLaw for Cubic {
    const KIND: Backlash = Backlash::Cubic;
    const KINKS: bool = false;
    #[inline(always)]
    fn g<R: Real>(x1: R) -> R {
        (R::from_f64(CUBIC_A) * x1).mul_add(x1, -R::from_f64(CUBIC_B)) * x1
    }
    #[inline(always)]
    fn dg<R: Real>(x1: R) -> R {
        (R::from_f64(3.0 * CUBIC_A) * x1).mul_add(x1, -R::from_f64(CUBIC_B))
    }
}

impl BacklashLaw for Deadzone {
    const KIND: Backlash = Backlash::Deadzone;
    const KINKS: bool = true;
    #[inline(always)]
    fn g<R: Real>(x1: R) -> R {
        (x1 - R::ONE).max(R::ZERO) + (x1 + R::ONE).min(R::ZERO)
    }
    #[inline(always)]
    fn dg<R: Real>(x1: R) -> R {
        if x1.abs() >= R::ONE {
            R::ONE
        } else {
            R::ZERO
        }
    }
}

crate::real_fields! {
    /// The model's coefficients in the working precision, with the sums the
    /// fields use precomputed; the shader's `Coeffs` is generated from it.
    pub(crate) struct Coeffs from p: Params, lanes CoeffLanes {
        alpha = p.alpha,
        k1 = p.k1,
        k2 = p.k2,
        c1 = p.c1,
        /// c1 + c2
        c12 = p.c1 + p.c2,
        c3 = p.c3,
        /// c3 + c4
        c34 = p.c3 + p.c4,
        mu1 = p.mu1,
        mu2 = p.mu2,
        rl = p.rl,
        v = p.v,
        f0 = p.f0,
        f1 = p.f1,
        fs = p.fs,
    }
}

/// Which of the three Filippov pieces an instance is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Rl x3 < v: field F1, friction +fs.
    Omega1,
    /// Rl x3 > v: field F2, friction -fs.
    Omega2,
    /// On Sigma, sliding (stick) with the field Fs of eq. (14).
    Stick,
}

impl Mode {
    /// The friction sign the field uses: +1 in Omega1, -1 in Omega2 and 0 in
    /// stick. The switched scheme stores the mode as this number, so that
    /// the field is branch-free arithmetic: x3' = s^2 h + s fs.
    #[inline(always)]
    pub(crate) fn friction_sign<R: Real>(self) -> R {
        match self {
            Mode::Omega1 => R::ONE,
            Mode::Omega2 => -R::ONE,
            Mode::Stick => R::ZERO,
        }
    }

    /// The inverse of [`Mode::friction_sign`] (the tests read modes back).
    #[cfg(test)]
    pub(crate) fn from_friction_sign<R: Real>(s: R) -> Self {
        if s > R::HALF {
            Mode::Omega1
        } else if s < -R::HALF {
            Mode::Omega2
        } else {
            Mode::Stick
        }
    }

    /// The mode of a point off Sigma.
    pub(crate) fn of_side(rl: f64, v: f64, x3: f64) -> Self {
        if rl * x3 < v {
            Mode::Omega1
        } else {
            Mode::Omega2
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Mode::Omega1 => "omega1",
            Mode::Omega2 => "omega2",
            Mode::Stick => "stick",
        }
    }
}

/// The relative speed r = Rl x3 - v across the friction contact; Sigma is r = 0.
#[inline(always)]
pub(crate) fn slip<R: Real>(c: &Coeffs<R>, x3: R) -> R {
    c.rl * x3 - c.v
}

/// The x3-rate without the Coulomb term: k2 g + c3 x2 - (c3+c4) x3 + mu1 r - mu2 r^3.
/// K1 = this + fs and K2 = this - fs.
#[inline(always)]
pub(crate) fn load_rate<R: Real>(c: &Coeffs<R>, gx: R, x2: R, x3: R) -> R {
    let r = slip(c, x3);
    c.k2 * gx + c.c3 * x2 - c.c34 * x3 + (c.mu1 - c.mu2 * r * r) * r
}

/// K1 = n.F1 and K2 = n.F2, the x3-rates of the two fields (they are the
/// paper's K-functions on Sigma; off Sigma they are still well defined).
#[inline(always)]
pub(crate) fn k_rates<R: Real, B: BacklashLaw>(c: &Coeffs<R>, x: [R; 3]) -> (R, R) {
    let h = load_rate(c, B::g(x[0]), x[1], x[2]);
    (h + c.fs, h - c.fs)
}

/// The gradient of the load rate (so of K1 and K2) in x: how fast the
/// K-rates change along a velocity, for events located on K1 or K2 = 0.
#[inline(always)]
pub(crate) fn load_rate_gradient<R: Real, B: BacklashLaw>(c: &Coeffs<R>, x: [R; 3]) -> [R; 3] {
    load_rate_gradient_at(c, x, B::dg(x[0]))
}

/// [`load_rate_gradient`] given g'(x1) = `dg`.
#[inline(always)]
pub(crate) fn load_rate_gradient_at<R: Real>(c: &Coeffs<R>, x: [R; 3], dg: R) -> [R; 3] {
    let r = slip(c, x[2]);
    [
        c.k2 * dg,
        c.c3,
        c.rl * (c.mu1 - R::from_f64(3.0) * c.mu2 * r * r) - c.c34,
    ]
}

/// The Jacobian of `field` in x, in the mode with friction sign `s` and
/// given g'(x1) = `dg` (so that a caller on a kink of the dead zone picks
/// the side it moves on), by the entries that vary: its rows are
/// (0, alpha, -alpha), (-k1 g', -(c1 + c2), c1) and s^2 times the
/// load-rate gradient (k2 g', c3, j33). In stick (s = 0) the last row is
/// zero: the sliding field keeps x3 on Sigma, and its Jacobian's extra
/// term (F2 - F1) grad(lambda) only touches that row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jacobian<R> {
    pub dg: R,
    pub s2: R,
    /// d(load rate)/dx3 = Rl (mu1 - 3 mu2 r^2) - (c3 + c4).
    pub j33: R,
}

impl<R: Real> Jacobian<R> {
    #[inline(always)]
    pub fn at(c: &Coeffs<R>, x: [R; 3], s: R, dg: R) -> Self {
        Self {
            dg,
            s2: s * s,
            j33: load_rate_gradient_at(c, x, dg)[2],
        }
    }

    /// J w.
    #[inline(always)]
    pub(crate) fn apply(&self, c: &Coeffs<R>, w: [R; 3]) -> [R; 3] {
        [
            c.alpha * (w[1] - w[2]),
            -c.k1 * self.dg * w[0] - c.c12 * w[1] + c.c1 * w[2],
            self.s2 * (c.k2 * self.dg * w[0] + c.c3 * w[1] + self.j33 * w[2]),
        ]
    }

    /// Its trace, -(c1 + c2) + s^2 j33.
    pub fn trace(&self, c: &Coeffs<R>) -> R {
        -c.c12 + self.s2 * self.j33
    }
}

/// The field of the mode whose friction sign is `s` (see
/// [`Mode::friction_sign`]): F1 for s = 1, F2 for s = -1 and the sliding
/// field Fs of eq. (14) for s = 0. `forcing_sin` is sin(omega t).
#[inline(always)]
pub(crate) fn field<R: Real, B: BacklashLaw>(
    c: &Coeffs<R>,
    x: [R; 3],
    s: R,
    forcing_sin: R,
) -> [R; 3] {
    let gx = B::g(x[0]);
    let dx1 = c.alpha * (x[1] - x[2]);
    let dx2 = c.f1.mul_add(
        forcing_sin,
        c.c1.mul_add(x[2], (-c.k1).mul_add(gx, c.f0) - c.c12 * x[1]),
    );
    let dx3 = (s * s).mul_add(load_rate(c, gx, x[1], x[2]), s * c.fs);
    [dx1, dx2, dx3]
}

/// [`field`] with the backlash law chosen at run time (for the reference).
pub(crate) fn field_dyn(
    c: &Coeffs<f64>,
    backlash: Backlash,
    x: [f64; 3],
    mode: Mode,
    t_sin: f64,
) -> [f64; 3] {
    let s = mode.friction_sign::<f64>();
    match backlash {
        Backlash::Cubic => field::<f64, Cubic>(c, x, s, t_sin),
        Backlash::Deadzone => field::<f64, Deadzone>(c, x, s, t_sin),
    }
}

/// Whether the flow at x moves x1 away from 0 (x1 x1' > 0): at a kink of
/// the dead zone, whether it moves onto the outer piece.
pub(crate) fn moves_outward(alpha: f64, x: [f64; 3]) -> bool {
    x[0] * alpha * (x[1] - x[2]) > 0.0
}

/// g'(x1) with the backlash law chosen at run time.
pub fn dg_dyn(backlash: Backlash, x1: f64) -> f64 {
    match backlash {
        Backlash::Cubic => Cubic::dg(x1),
        Backlash::Deadzone => Deadzone::dg(x1),
    }
}

/// K1 and K2 with the backlash law chosen at run time.
pub(crate) fn k_rates_dyn(c: &Coeffs<f64>, backlash: Backlash, x: [f64; 3]) -> (f64, f64) {
    match backlash {
        Backlash::Cubic => k_rates::<f64, Cubic>(c, x),
        Backlash::Deadzone => k_rates::<f64, Deadzone>(c, x),
    }
}

/// The sliding coefficient lambda = K1 / (K1 - K2) of eq. (13); Fs = lambda
/// F2 + (1 - lambda) F1. With fs = 0 the two fields coincide and lambda is
/// taken as 0.
pub(crate) fn lambda(k1: f64, k2: f64) -> f64 {
    let d = k1 - k2;
    if d == 0.0 {
        0.0
    } else {
        k1 / d
    }
}

/// What the Filippov rules say at a point on Sigma, from the K-rates there.
///
/// - eq. (16), K1 > 0 > K2: stick (slide on Sigma);
/// - eqs. (15) and (19), K1 <= 0 (so K2 < 0 too): into (or stay in) Omega1;
/// - eqs. (15) and (20), K2 >= 0 (so K1 > 0 too): into (or stay in) Omega2.
///
/// `K1 < 0 < K2` cannot occur because K1 - K2 = 2 fs >= 0; with fs = 0 the
/// system is smooth and the rule reduces to crossing by the sign of K1 = K2.
#[inline(always)]
pub(crate) fn sigma_rule<R: Real>(k1: R, k2: R) -> Mode {
    if k1 > R::ZERO && k2 < R::ZERO {
        Mode::Stick
    } else if k1 <= R::ZERO {
        Mode::Omega1
    } else {
        Mode::Omega2
    }
}

/// dK/dt along the field of `mode` (Fs for [`Mode::Stick`]). K1 and K2
/// differ by a constant, so one derivative serves both; where K1 = 0 or
/// K2 = 0 the sliding field equals F1 or F2, so along Fs this is also the
/// derivative at a tangency.
pub(crate) fn k_rate_derivative(
    p: &Params,
    backlash: Backlash,
    x: [f64; 3],
    t_sin: f64,
    mode: Mode,
) -> f64 {
    let c = p.coeffs::<f64>();
    let f1 = field_dyn(&c, backlash, x, Mode::Omega1, t_sin);
    let f2 = field_dyn(&c, backlash, x, Mode::Omega2, t_sin);
    let l = match mode {
        Mode::Omega1 => 0.0,
        Mode::Omega2 => 1.0,
        Mode::Stick => {
            let (k1, k2) = k_rates_dyn(&c, backlash, x);
            lambda(k1, k2)
        }
    };
    let f: [f64; 3] = std::array::from_fn(|i| l * f2[i] + (1.0 - l) * f1[i]);
    let grad = match backlash {
        Backlash::Cubic => load_rate_gradient::<f64, Cubic>(&c, x),
        Backlash::Deadzone => load_rate_gradient::<f64, Deadzone>(&c, x),
    };
    grad[0] * f[0] + grad[1] * f[1] + grad[2] * f[2]
}

/// [`sigma_rule`] made explicit at tangencies: where |K1| or |K2| is below
/// `tangency` (a grazing point, or the end of a stick located to rounding),
/// its sign is taken from dK/dt, i.e. from where the flow goes next.
pub(crate) fn sigma_rule_tangent(
    p: &Params,
    backlash: Backlash,
    x: [f64; 3],
    t_sin: f64,
    tangency: f64,
) -> Mode {
    let c = p.coeffs::<f64>();
    let (mut k1, mut k2) = k_rates_dyn(&c, backlash, x);
    if k1.abs() <= tangency || k2.abs() <= tangency {
        let dk = k_rate_derivative(p, backlash, x, t_sin, Mode::Stick);
        if k1.abs() <= tangency {
            k1 = if dk > 0.0 {
                tangency.max(f64::MIN_POSITIVE)
            } else {
                0.0
            };
        }
        if k2.abs() <= tangency {
            k2 = if dk < 0.0 {
                -tangency.max(f64::MIN_POSITIVE)
            } else {
                0.0
            };
        }
    }
    sigma_rule(k1, k2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_roundtrip_by_name() {
        let mut p = Params::default();
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            p.set(name, 1.0 + i as f64).unwrap();
        }
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            assert_eq!(p.get(name).unwrap(), 1.0 + i as f64);
        }
        assert!(matches!(
            p.set("zeta", 1.0),
            Err(ModelError::UnknownParameter(_))
        ));
        assert!(p.set("fs", -0.1).is_err());
        assert!(p.set("f0", f64::NAN).is_err());
    }

    #[test]
    fn k_rates_differ_by_twice_fs() {
        let p = Params::default();
        let c = p.coeffs::<f64>();
        let (k1, k2) = k_rates::<f64, Cubic>(&c, [0.3, 9.0, 10.0]);
        assert!((k1 - k2 - 2.0 * p.fs).abs() < 1e-12);
    }

    #[test]
    fn sliding_field_is_the_convex_combination() {
        let p = Params::default();
        let c = p.coeffs::<f64>();
        let x = [0.7, 10.5, p.sigma_speed()];
        let (k1, k2) = k_rates::<f64, Cubic>(&c, x);
        let l = lambda(k1, k2);
        let f1 = field::<f64, Cubic>(&c, x, 1.0, 0.3);
        let f2 = field::<f64, Cubic>(&c, x, -1.0, 0.3);
        let fs = field::<f64, Cubic>(&c, x, 0.0, 0.3);
        for i in 0..3 {
            assert!((fs[i] - (l * f2[i] + (1.0 - l) * f1[i])).abs() < 1e-12);
        }
        assert_eq!(fs[2], 0.0);
    }

    #[test]
    fn filippov_rules() {
        assert_eq!(sigma_rule(1.0, -1.0), Mode::Stick);
        assert_eq!(sigma_rule(-0.5, -3.5), Mode::Omega1);
        assert_eq!(sigma_rule(3.5, 0.5), Mode::Omega2);
        assert_eq!(sigma_rule(0.0, -3.0), Mode::Omega1);
        assert_eq!(sigma_rule(3.0, 0.0), Mode::Omega2);
        // fs = 0: smooth crossing by the sign of the common rate.
        assert_eq!(sigma_rule(0.2, 0.2), Mode::Omega2);
        assert_eq!(sigma_rule(-0.2, -0.2), Mode::Omega1);
    }

    /// At a grazing point (K1 = 0 exactly) the rule cannot read the sign of
    /// K1; the tangent rule takes it from dK/dt, i.e. from where the flow goes.
    #[test]
    fn tangency_is_decided_by_the_k_rate_derivative() {
        let p = Params::default();
        let sigma = p.sigma_speed();
        let mut seen = Vec::new();
        for (x1, t_sin) in [
            (0.2, 1.0),
            (0.2, -1.0),
            (0.6, 0.5),
            (-0.6, -1.0),
            (1.4, -0.8),
        ] {
            // Choose x2 so that K1 = 0 on Sigma: k2 g + c3 x2 - (c3 + c4) v + fs = 0.
            let g = Cubic::g(x1);
            let x2 = ((p.c3 + p.c4) * sigma - p.fs - p.k2 * g) / p.c3;
            let x = [x1, x2, sigma];
            let (k1, _) = k_rates_dyn(&p.coeffs(), Backlash::Cubic, x);
            assert!(k1.abs() < 1e-12);
            let dk = k_rate_derivative(&p, Backlash::Cubic, x, t_sin, Mode::Stick);
            let expected = if dk > 0.0 { Mode::Stick } else { Mode::Omega1 };
            assert_eq!(
                sigma_rule_tangent(&p, Backlash::Cubic, x, t_sin, 1e-9),
                expected,
                "dK/dt = {dk}"
            );
            seen.push(expected);
        }
        assert!(
            seen.contains(&Mode::Stick) && seen.contains(&Mode::Omega1),
            "{seen:?}"
        );
    }

    #[test]
    fn deadzone_matches_eq5() {
        for &(x, g) in &[
            (2.5, 1.5),
            (1.0, 0.0),
            (0.3, 0.0),
            (-1.0, 0.0),
            (-3.0, -2.0),
        ] {
            assert_eq!(Deadzone::g::<f64>(x), g);
        }
    }

    #[test]
    fn mode_sign_roundtrip() {
        for m in [Mode::Omega1, Mode::Omega2, Mode::Stick] {
            assert_eq!(Mode::from_friction_sign(m.friction_sign::<f32>()), m);
        }
    }
}
