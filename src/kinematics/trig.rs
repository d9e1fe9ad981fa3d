//! Sine and cosine, kincal's own: the same bits on every machine, for one angle or for several
//! at once.
//!
//! `f64::sin_cos` is the C library's: its last bit depends on the user's libm (glibc's version,
//! its run-time choice of an FMA kernel on the processor at hand), and a vectorised evaluation
//! of several angles would not give its bits. [`sin_cos`] uses only IEEE 754 `+`, `-`, `*` (no
//! fused multiply-add, no library call) on the fast path, so its result is the same on every
//! machine, and [`sin_cos_lanes`], the same operations lane by lane, gives the same bits for
//! every lane that [`sin_cos`] gives for that angle alone (a SIMD version of the same
//! operations rounds the same way).
//!
//! The method is Sun Microsystems' fdlibm 5.3 (1993; Developed at SunPro, a Sun Microsystems,
//! Inc. business), as revised in FreeBSD's msun by Bruce D. Evans:
//!
//! - **Reduction** (fdlibm `e_rem_pio2.c`, its medium-size case, after Cody and Waite 1980,
//!   "Software Manual for the Elementary Functions", ch. 8): `k = round(x 2/pi)` and
//!   `y = x - k pi/2` as a head and a tail, with `pi/2` split into parts whose leading ones end
//!   in at least 21 zero bits, so `k * part` is exact for `|k| < 2^21`. A first pass
//!   (`pi/2 = PIO2_1 + PIO2_1T`, 85 bits) is enough unless `y` lost more than 16 bits to
//!   cancellation; then a second (`PIO2_1T = PIO2_2 + PIO2_2T`, 118 bits), and past 49 lost bits
//!   a third (`PIO2_2T = PIO2_3 + PIO2_3T`, 151 bits), as fdlibm decides.
//! - **Kernels** on `[-pi/4, pi/4]` (fdlibm `k_sin.c`, `k_cos.c`, FreeBSD's evaluation order):
//!   the published minimax polynomials, `|sin(x)/x - s(x)| < 2^-58` and
//!   `|cos(x) - c(x)| < 2^-58`, with the tail of the reduced argument as a first-order
//!   correction.
//! - **Quadrant** `k mod 4` picks `+-sin` or `+-cos` of `y`.
//!
//! Accuracy (`tests`): within 1 ulp of the exact value (measured against a double-double
//! evaluation on random and hard arguments, and within 1 ulp of glibc's), `sin^2 + cos^2` within
//! 2 ulp of 1, `sin(+-0) = +-0` and `cos(0) = 1` exactly.
//!
//! Outside `|x| <= 2^19 pi/2` (about 823,550 rad) and for infinities and NaN, both functions
//! return `f64::sin_cos` (the C library's reduction of huge arguments, Payne and Hanek's, is not
//! reproduced here; no joint angle or model term comes near).

// The constants are written as fdlibm publishes them (21 significant digits, each the decimal
// of one double; `tests` checks their bits against the published hexadecimal).
#![allow(clippy::excessive_precision)]

/// `1.5 * 2^52`: adding and subtracting it rounds a double below `2^51` to an integer (ties to
/// even), and leaves that integer in the low bits of the sum's mantissa.
const TOINT: f64 = 6_755_399_441_055_744.0;
/// `2/pi` (0x3FE45F30_6DC9C883).
const INVPIO2: f64 = std::f64::consts::FRAC_2_PI;
/// The first 33 bits of `pi/2` (0x3FF921FB_54400000; 22 trailing zero bits).
const PIO2_1: f64 = 1.57079632673412561417e+00;
/// `pi/2 - PIO2_1` (0x3DD0B461_1A626331).
const PIO2_1T: f64 = 6.07710050650619224932e-11;
/// The next 33 bits of `pi/2` (0x3DD0B461_1A600000; 21 trailing zero bits).
const PIO2_2: f64 = 6.07710050630396597660e-11;
/// `pi/2 - PIO2_1 - PIO2_2` (0x3BA3198A_2E037073).
const PIO2_2T: f64 = 2.02226624879595063154e-21;
/// The next 33 bits of `pi/2` (0x3BA3198A_2E000000; 25 trailing zero bits).
const PIO2_3: f64 = 2.02226624871116645580e-21;
/// `pi/2 - PIO2_1 - PIO2_2 - PIO2_3` (0x397B839A_252049C1).
const PIO2_3T: f64 = 8.47842766036889956997e-32;

/// fdlibm `k_sin.c`'s `S1 .. S6`: `sin(x) ~ x + S1 x^3 + ... + S6 x^13` on `[-pi/4, pi/4]`.
const SIN: [f64; 6] = [
    -1.66666666666666324348e-01, // 0xBFC55555_55555549
    8.33333333332248946124e-03,  // 0x3F811111_1110F8A6
    -1.98412698298579493134e-04, // 0xBF2A01A0_19C161D5
    2.75573137070700676789e-06,  // 0x3EC71DE3_57B1FE7D
    -2.50507602534068634195e-08, // 0xBE5AE5E6_8A2B9CEB
    1.58969099521155010221e-10,  // 0x3DE5D93A_5ACFD57C
];

/// fdlibm `k_cos.c`'s `C1 .. C6`: `cos(x) ~ 1 - x^2/2 + C1 x^4 + ... + C6 x^14`.
const COS: [f64; 6] = [
    4.16666666666666019037e-02,  // 0x3FA55555_5555554C
    -1.38888888888741095749e-03, // 0xBF56C16C_16C15177
    2.48015872894767294178e-05,  // 0x3EFA01A0_19CB1590
    -2.75573143513906633035e-07, // 0xBE927E4F_809C52AD
    2.08757232129817482790e-09,  // 0x3E21EE9E_BDB4B1C4
    -1.13596475577881948265e-11, // 0xBDA8FAE9_BE8838D4
];

/// The largest `|x|` of the fast path, `2^19 pi/2`: below it `|k| <= 2^19`, so every `k * part`
/// of the reduction is exact.
pub const LIMIT: f64 = 524_288.0 * std::f64::consts::FRAC_PI_2;

/// `(sin x, cos x)`, the same bits on every machine (module docs); `f64::sin_cos` outside
/// `|x| <= LIMIT` and for infinities and NaN.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let (s, c) = lanes(&[x], &SIN, &COS);
    (s[0], c[0])
}

/// `(sin x_i, cos x_i)` for every lane of `x`: lane by lane the bits of [`sin_cos`] (the same
/// operations in the same order), written so that the compiler evaluates the lanes with SIMD
/// instructions.
#[inline(always)]
pub fn sin_cos_lanes<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    lanes(x, &SIN, &COS)
}

/// `a` where `mask` is all ones, `b` where it is zero.
#[inline(always)]
fn select(mask: u64, a: f64, b: f64) -> f64 {
    f64::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// The biased exponent of `v`.
#[inline(always)]
fn exponent(v: f64) -> i64 {
    ((v.to_bits() >> 52) & 0x7ff) as i64
}

/// Whether `x` is on the fast path: `|x| <= LIMIT` (false for NaN).
#[inline(always)]
fn fast(x: f64) -> bool {
    x.abs() <= LIMIT
}

/// All ones when `c`, else zero.
#[inline(always)]
fn mask(c: bool) -> u64 {
    (c as u64).wrapping_neg()
}

/// The reduction, kernels and quadrant selection of the module docs for every lane, with the
/// kernels' coefficients `sp` (sine) and `cp` (cosine) as arguments so the tests can break one.
#[inline(always)]
fn lanes<const N: usize>(x: &[f64; N], sp: &[f64; 6], cp: &[f64; 6]) -> ([f64; N], [f64; N]) {
    // Pass 1: k, and y = (x - k PIO2_1) - k PIO2_1T as r - w (k PIO2_1 exact, and so is the
    // difference: x and k PIO2_1 are within a factor 2 of each other when k != 0).
    let mut k = [0.0; N];
    let mut quadrant = [0u64; N];
    let mut r = [0.0; N];
    let mut w = [0.0; N];
    let mut y0 = [0.0; N];
    for i in 0..N {
        let t = x[i] * INVPIO2 + TOINT;
        quadrant[i] = t.to_bits() & 3;
        k[i] = t - TOINT;
        r[i] = x[i] - k[i] * PIO2_1;
        w[i] = k[i] * PIO2_1T;
        y0[i] = r[i] - w[i];
    }
    // Pass 2 for the lanes whose y lost more than 16 bits to cancellation.
    let mut need = [0u64; N];
    let mut any = 0u64;
    for i in 0..N {
        need[i] = mask(exponent(x[i]) - exponent(y0[i]) > 16);
        any |= need[i];
    }
    if any != 0 {
        refine(&k, &mut r, &mut w, &mut y0, &need, PIO2_2, PIO2_2T);
        let mut any = 0u64;
        for i in 0..N {
            need[i] &= mask(exponent(x[i]) - exponent(y0[i]) > 49);
            any |= need[i];
        }
        if any != 0 {
            refine(&k, &mut r, &mut w, &mut y0, &need, PIO2_3, PIO2_3T);
        }
    }
    let mut sin = [0.0; N];
    let mut cos = [0.0; N];
    for i in 0..N {
        let y = y0[i];
        let tail = (r[i] - y) - w[i];
        // fdlibm __kernel_sin(y, tail, 1) and __kernel_cos(y, tail).
        let z = y * y;
        let zz = z * z;
        let rs = sp[1] + z * (sp[2] + z * sp[3]) + z * zz * (sp[4] + z * sp[5]);
        let v = z * y;
        let s = y - ((z * (0.5 * tail - v * rs) - tail) - v * sp[0]);
        let rc =
            z * (cp[0] + z * (cp[1] + z * cp[2])) + zz * zz * (cp[3] + z * (cp[4] + z * cp[5]));
        let hz = 0.5 * z;
        let one_hz = 1.0 - hz;
        let c = one_hz + (((1.0 - one_hz) - hz) + (z * rc - y * tail));
        // Quadrant n: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s).
        let n = quadrant[i];
        let swap = mask(n & 1 != 0);
        let (a, b) = (select(swap, c, s), select(swap, s, c));
        sin[i] = f64::from_bits(a.to_bits() ^ ((n & 2) << 62));
        cos[i] = f64::from_bits(b.to_bits() ^ (((n + 1) & 2) << 62));
    }
    // Infinities, NaN and huge arguments: the library's.
    if !x.iter().all(|v| fast(*v)) {
        for i in 0..N {
            if !fast(x[i]) {
                (sin[i], cos[i]) = x[i].sin_cos();
            }
        }
    }
    (sin, cos)
}

/// One more reduction pass (fdlibm's second or third iteration) for the lanes of `need`:
/// `y = (r - k p) - (k pt - e)` with `k p` exact and `e` the rounding error of `r - k p`.
#[inline(always)]
fn refine<const N: usize>(
    k: &[f64; N],
    r: &mut [f64; N],
    w: &mut [f64; N],
    y0: &mut [f64; N],
    need: &[u64; N],
    p: f64,
    pt: f64,
) {
    for i in 0..N {
        let t = r[i];
        let kp = k[i] * p;
        let rn = t - kp;
        let wn = k[i] * pt - ((t - rn) - kp);
        let yn = rn - wn;
        r[i] = select(need[i], rn, t);
        w[i] = select(need[i], wn, w[i]);
        y0[i] = select(need[i], yn, y0[i]);
    }
}

#[cfg(test)]
mod tests;
