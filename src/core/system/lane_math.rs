//! The arithmetic of the model language that is more than one machine
//! operation (sign, integer powers, sin and cos on lanes), and the field
//! of a lane's side, in plain Rust
//! with nothing outside `std`: the tapes' interpreter uses it, and the
//! compiled path (`native`) puts this very text into the code it compiles,
//! so that both compute each value with the same operations.

/// The sign function of the model language: -1, 0 or 1 (0 at 0, unlike
/// Rust's `signum`).
pub fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// sin x and cos x without branches on the lanes: x = k π/2 + r with π/2
/// in three parts (Cody and Waite), then the Taylor series of sin r and
/// cos r on |r| ≤ π/4 (the terms the WGSL prelude also takes), and the
/// quadrant of k.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // Round to nearest by the 1.5 * 2^52 shift: no call to libm's round.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let shifted = x * std::f64::consts::FRAC_2_PI + SHIFT;
    let k = shifted - SHIFT;
    let r = ((x - k * 1.570_796_326_734_125_6) - k * 6.077_100_506_303_966e-11)
        - k * 2.022_266_248_795_950_6e-21;
    let z = r * r;
    let s = r + r
        * z
        * (-1.0 / 6.0
            + z * (1.0 / 120.0
                + z * (-1.0 / 5040.0
                    + z * (1.0 / 362_880.0
                        + z * (-1.0 / 39_916_800.0
                            + z * (1.0 / 6_227_020_800.0 - z / 1_307_674_368_000.0))))));
    let c = 1.0
        + z * (-0.5
            + z * (1.0 / 24.0
                + z * (-1.0 / 720.0
                    + z * (1.0 / 40_320.0
                        + z * (-1.0 / 3_628_800.0
                            + z * (1.0 / 479_001_600.0
                                + z * (-1.0 / 87_178_291_200.0 + z / 20_922_789_888_000.0)))))));
    // The quadrant, k mod 4, from the shifted sum's last mantissa bits
    // (2^51 + k there, for |k| < 2^51): no float-to-integer conversion,
    // which does not vectorise. Beyond |x| ≈ 3.5e15 the argument has no
    // fraction left, and no value of sin means anything.
    let q = shifted.to_bits() & 3;
    let (sin, cos) = if q & 1 == 1 { (c, -s) } else { (s, c) };
    if q & 2 == 2 {
        (-sin, -cos)
    } else {
        (sin, cos)
    }
}

/// x^n by squaring, inline (a call to the runtime's powi per lane costs
/// more than the multiplications): the multiplications in one order, the
/// same on a lane and on a block of lanes.
#[inline(always)]
pub fn powi<T: Copy + std::ops::Mul<Output = T> + std::ops::Div<Output = T>>(
    x: T,
    n: i32,
    one: T,
) -> T {
    let (mut acc, mut base, mut m) = (one, x, n.unsigned_abs());
    while m > 0 {
        if m & 1 == 1 {
            acc = acc * base;
        }
        base = base * base;
        m >>= 1;
    }
    if n < 0 {
        one / acc
    } else {
        acc
    }
}

/// One component of the field of side `side` (0: minus, 1: plus, 2:
/// sliding, as `Side` is numbered) from f₋'s and f₊'s and K₋, K₊: f₋, f₊,
/// or the sliding field f₋ + λ (f₊ − f₋) with λ = K₋ / (K₋ − K₊), the
/// Filippov convex combination (λ is the same for every component, and a
/// compiler takes its one division once). A side's field is
/// taken as it is, not weighted: the other side's, evaluated beside it,
/// may be infinite where that side's expression has a pole beyond Σ.
/// Selects, not a match, so that a loop over a block's lanes vectorises.
#[inline(always)]
pub fn side_field<T>(minus: T, plus: T, km: T, kp: T, side: u8) -> T
where
    T: Copy
        + std::ops::Add<Output = T>
        + std::ops::Mul<Output = T>
        + std::ops::Sub<Output = T>
        + std::ops::Div<Output = T>,
{
    let lambda = km / (km - kp);
    let sliding = minus + lambda * (plus - minus);
    let off = off_field(minus, plus, side);
    if side == 2 {
        sliding
    } else {
        off
    }
}

/// One component of the field of side `side` where it is not sliding:
/// [`side_field`] for sides 0 and 1, without the sliding field's division
/// (a block none of whose lanes slides takes this one).
#[inline(always)]
pub fn off_field<T: Copy>(minus: T, plus: T, side: u8) -> T {
    if side == 1 {
        plus
    } else {
        minus
    }
}

/// What the location of an event needs of a lane's number: f32 or f64.
pub trait Lane:
    Copy
    + PartialOrd
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    /// The number nearest to v.
    fn of(v: f64) -> Self;
    /// The machine epsilon.
    fn epsilon() -> Self;
}

impl Lane for f32 {
    #[inline(always)]
    fn of(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn epsilon() -> Self {
        f32::EPSILON
    }
}

impl Lane for f64 {
    #[inline(always)]
    fn of(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn epsilon() -> Self {
        f64::EPSILON
    }
}

/// The state at u ∈ [0, 1] of a piece of `piece` from x (slopes k0) to y
/// (slopes k1) on its cubic Hermite output, into `out`.
#[inline(always)]
pub fn hermite<T: Lane>(u: T, piece: T, x: &[T], k0: &[T], y: &[T], k1: &[T], out: &mut [T]) {
    let (u2, u3) = (u * u, u * u * u);
    let (two, three) = (T::of(2.0), T::of(3.0));
    let h00 = two * u3 - three * u2 + T::of(1.0);
    let h10 = u3 - two * u2 + u;
    let h01 = three * u2 - two * u3;
    let h11 = u3 - u2;
    for i in 0..out.len() {
        out[i] = h00 * x[i] + h10 * piece * k0[i] + h01 * y[i] + h11 * piece * k1[i];
    }
}

/// How far past its rule a lane on side `side` (0: minus, 1: plus, 2:
/// sliding) is, from h, K₋ and K₊, as a function negative while the rule
/// holds: h on the minus side, −h on the plus side; while sliding −K₋
/// (`which` 0, the exit to the minus side) or K₊ (1, to the plus side).
#[inline(always)]
pub fn breach<T: Lane>(side: u8, which: u8, h: T, km: T, kp: T) -> T {
    match (side, which) {
        (0, _) => h,
        (1, _) => -h,
        (_, 0) => -km,
        _ => kp,
    }
}

/// The first u in (0, 1] where `g` (≤ 0 at 0, `g1` > 0 at 1) turns
/// positive, by the Illinois method: a bracket whose upper end is always
/// on the positive side, so that the event is never placed before its
/// breach.
#[inline(always)]
pub fn illinois<T: Lane>(mut g: impl FnMut(T) -> T, g0: T, g1: T) -> T {
    let least = |a: T, b: T| if b < a { b } else { a };
    let (mut lo, mut hi, mut glo, mut ghi) = (T::of(0.0), T::of(1.0), least(g0, T::of(0.0)), g1);
    let mut last = 0i8;
    for _ in 0..48 {
        let u = if ghi - glo > T::of(0.0) {
            lo - glo * (hi - lo) / (ghi - glo)
        } else {
            (lo + hi) * T::of(0.5)
        };
        let u = if u <= lo || u >= hi {
            (lo + hi) * T::of(0.5)
        } else {
            u
        };
        if u <= lo || u >= hi {
            break;
        }
        let gu = g(u);
        if gu > T::of(0.0) {
            hi = u;
            ghi = gu;
            if last == 1 {
                glo = glo * T::of(0.5);
            }
            last = 1;
        } else {
            lo = u;
            glo = gu;
            if last == -1 {
                ghi = ghi * T::of(0.5);
            }
            last = -1;
        }
        if hi - lo <= T::epsilon() * T::of(4.0) {
            break;
        }
    }
    hi
}
