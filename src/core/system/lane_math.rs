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
/// or the sliding field (K₊ f₋ − K₋ f₊) / (K₊ − K₋). A side's field is
/// taken as it is, not weighted: the other side's, evaluated beside it,
/// may be infinite where that side's expression has a pole beyond Σ.
/// Selects, not a match, so that a loop over a block's lanes vectorises.
#[inline(always)]
pub fn side_field<T>(minus: T, plus: T, km: T, kp: T, side: u8) -> T
where
    T: Copy + std::ops::Mul<Output = T> + std::ops::Sub<Output = T> + std::ops::Div<Output = T>,
{
    let sliding = (kp * minus - km * plus) / (kp - km);
    let off = if side == 1 { plus } else { minus };
    if side == 2 {
        sliding
    } else {
        off
    }
}
