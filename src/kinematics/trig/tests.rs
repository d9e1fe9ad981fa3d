//! Accuracy against a double-double evaluation (about 100 bits), agreement with the C library,
//! the exact cases, the fallback, and the lanes' bits against the scalar function.

use super::*;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// A double-double number `hi + lo`, `|lo| <= ulp(hi) / 2`.
#[derive(Debug, Clone, Copy)]
struct Dd(f64, f64);

fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

fn quick_two_sum(a: f64, b: f64) -> Dd {
    let s = a + b;
    Dd(s, b - (s - a))
}

/// `a * b` exactly as `hi + lo` (the fused multiply-add rounds once).
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

impl Dd {
    fn add(self, o: Dd) -> Dd {
        let (s1, s2) = two_sum(self.0, o.0);
        let (t1, t2) = two_sum(self.1, o.1);
        let d = quick_two_sum(s1, s2 + t1);
        quick_two_sum(d.0, d.1 + t2)
    }
    fn neg(self) -> Dd {
        Dd(-self.0, -self.1)
    }
    fn mul(self, o: Dd) -> Dd {
        let (p, e) = two_prod(self.0, o.0);
        quick_two_sum(p, e + (self.0 * o.1 + self.1 * o.0))
    }
    fn div(self, b: f64) -> Dd {
        let q1 = self.0 / b;
        let (p, e) = two_prod(q1, b);
        let r = ((self.0 - p) - e) + self.1;
        quick_two_sum(q1, r / b)
    }
}

/// `pi/2` to about 160 bits: `A + B + C`.
const A: f64 = FRAC_PI_2; // 0x3FF921FB_54442D18
const B: f64 = 6.123233995736766e-17; // 0x3C91A626_33145C07
const C: f64 = -1.4973849048591698e-33; // 0xB91F1976_B7ED8FBC

/// sin and cos of `x` in double-double: `x - k pi/2` with the three-double `pi/2`, then Taylor
/// series to `y^29 / 29!` on `|y| <= pi/4`.
fn reference(x: f64) -> (Dd, Dd) {
    let k = (x / FRAC_PI_2).round();
    let (p1, e1) = two_prod(k, A);
    let (p2, e2) = two_prod(k, B);
    let y = Dd(x - p1, 0.0) // exact: x and k A are within a factor 2 when k != 0
        .add(Dd(-e1, 0.0))
        .add(Dd(-p2, 0.0))
        .add(Dd(-e2, 0.0))
        .add(Dd(-(k * C), 0.0));
    let y2 = y.mul(y);
    let (mut s, mut c) = (y, Dd(1.0, 0.0));
    let (mut ts, mut tc) = (y, Dd(1.0, 0.0));
    for n in 1..=14 {
        let n = n as f64;
        ts = ts.mul(y2).div(-(2.0 * n) * (2.0 * n + 1.0));
        tc = tc.mul(y2).div(-(2.0 * n - 1.0) * (2.0 * n));
        s = s.add(ts);
        c = c.add(tc);
    }
    match (k as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, s.neg()),
        2 => (s.neg(), c.neg()),
        _ => (c.neg(), s),
    }
}

/// The distance of `v` from the exact `r`, in units in the last place of `r`'s double.
fn ulps(v: f64, r: Dd) -> f64 {
    let h = r.0.abs();
    let ulp = if h < f64::MIN_POSITIVE {
        f64::from_bits(1)
    } else {
        f64::from_bits(h.to_bits() + 1) - h
    };
    ((v - r.0) - r.1).abs() / ulp
}

/// How many representable doubles lie between `a` and `b` (0 when equal).
fn steps(a: f64, b: f64) -> u64 {
    let key = |v: f64| {
        let b = v.to_bits() as i64;
        if b < 0 {
            i64::MIN - b
        } else {
            b
        }
    };
    key(a).abs_diff(key(b))
}

/// The worst error (ulp) of the kernels `sp`, `cp` on `xs`, and the worst `|s^2 + c^2 - 1|`
/// (ulp of 1); how many of the sines and cosines differ from glibc's and the largest difference.
struct Stats {
    worst: f64,
    worst_at: f64,
    pythagoras: f64,
    differ: usize,
    most: u64,
}

fn measure(xs: &[f64], sp: &[f64; 6], cp: &[f64; 6]) -> Stats {
    let mut st = Stats {
        worst: 0.0,
        worst_at: 0.0,
        pythagoras: 0.0,
        differ: 0,
        most: 0,
    };
    for &x in xs {
        let (s, c) = lanes(&[x], sp, cp);
        let (s, c) = (s[0], c[0]);
        let (rs, rc) = reference(x);
        for e in [ulps(s, rs), ulps(c, rc)] {
            if e > st.worst {
                st.worst = e;
                st.worst_at = x;
            }
        }
        let one = Dd(s, 0.0)
            .mul(Dd(s, 0.0))
            .add(Dd(c, 0.0).mul(Dd(c, 0.0)))
            .add(Dd(-1.0, 0.0));
        st.pythagoras = st.pythagoras.max((one.0 + one.1).abs() / f64::EPSILON);
        let (gs, gc) = x.sin_cos();
        for (a, b) in [(s, gs), (c, gc)] {
            let d = steps(a, b);
            st.differ += (d != 0) as usize;
            st.most = st.most.max(d);
        }
    }
    st
}

fn check(name: &str, xs: &[f64]) {
    let st = measure(xs, &SIN, &COS);
    println!(
        "{name}: {} arguments, worst {:.3} ulp (at {:e}), |s^2 + c^2 - 1| <= {:.2} ulp, {} of {} values differ from glibc's (by at most {} ulp)",
        xs.len(),
        st.worst,
        st.worst_at,
        st.pythagoras,
        st.differ,
        2 * xs.len(),
        st.most
    );
    // The measured worst is 0.78 ulp (fdlibm's kernels, the three-part reduction): a bound of
    // 0.8 catches a regression that 1 ulp would let through.
    assert!(
        st.worst <= 0.8,
        "{name}: {:.3} ulp at {:e}",
        st.worst,
        st.worst_at
    );
    assert!(
        st.pythagoras <= 2.0,
        "{name}: s^2 + c^2 off by {} ulp",
        st.pythagoras
    );
    // Two results each within 1 ulp of the exact value are at most 2 ulp apart; glibc's are
    // within about 0.55 ulp, so against glibc the bound is 1 (other C libraries: 2).
    let apart = if cfg!(target_env = "gnu") { 1 } else { 2 };
    assert!(
        st.most <= apart,
        "{name}: {} ulp from the C library",
        st.most
    );
}

fn uniform(n: usize, lo: f64, hi: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.gen_range(lo..=hi)).collect()
}

/// Doubles near `k pi/2` for `1 <= |k| <= kmax`: the nearest double moved by a log-uniform
/// number of ulps (0 to 2^40), so every amount of cancellation, from none to 60 bits, occurs.
fn near_multiples(n: usize, kmax: i64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let mut k = rng.gen_range(1..=kmax);
            if rng.gen::<bool>() {
                k = -k;
            }
            let x = reference_multiple(k);
            let m = (rng.gen_range(0.0..40.0f64)).exp2() as i64 * if rng.gen() { 1 } else { -1 };
            f64::from_bits((x.to_bits() as i64 + m) as u64)
        })
        .collect()
}

/// The double nearest `k pi/2`.
fn reference_multiple(k: i64) -> f64 {
    let (p, e) = two_prod(k as f64, A);
    quick_two_sum(p, e + k as f64 * B).0
}

const COUNT: usize = 1_000_000;

#[test]
fn within_one_ulp_on_the_kernel_range() {
    check("[-pi/4, pi/4]", &uniform(COUNT, -FRAC_PI_4, FRAC_PI_4, 1));
}

#[test]
fn within_one_ulp_over_two_turns() {
    check("[-2 pi, 2 pi]", &uniform(COUNT, -2.0 * PI, 2.0 * PI, 2));
}

#[test]
fn within_one_ulp_to_a_hundred_radians() {
    check("[-100, 100]", &uniform(COUNT, -100.0, 100.0, 3));
}

#[test]
fn within_one_ulp_near_multiples_of_half_pi() {
    check("near k pi/2, |k| <= 64", &near_multiples(COUNT, 64, 4));
    check(
        "near k pi/2, |k| <= 2^19",
        &near_multiples(COUNT / 4, 1 << 19, 5),
    );
    // The doubles nearest k pi/2 themselves (the most cancellation for each k).
    let nearest: Vec<f64> = (-4096..=4096).map(reference_multiple).collect();
    check("nearest k pi/2, |k| <= 4096", &nearest);
}

#[test]
fn within_one_ulp_to_the_limit() {
    check("[-LIMIT, LIMIT]", &uniform(COUNT / 4, -LIMIT, LIMIT, 6));
}

#[test]
fn tiny_and_subnormal_arguments() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let xs: Vec<f64> = (0..COUNT / 4)
        .map(|_| {
            let e = rng.gen_range(-1074.0..-10.0f64);
            let x = e.exp2() * rng.gen_range(1.0..2.0);
            if rng.gen() {
                -x
            } else {
                x
            }
        })
        .collect();
    check("tiny, 2^-1074 to 2^-9", &xs);
    for &x in &xs {
        if x.abs() < 1e-9 {
            // sin x = x and cos x = 1 to the bit below 2^-27 (x^3/6 and x^2/2 under half an ulp).
            assert_eq!(sin_cos(x), (x, 1.0), "{x:e}");
        }
    }
    for x in [f64::from_bits(1), -f64::from_bits(1), f64::MIN_POSITIVE] {
        assert_eq!(sin_cos(x), (x, 1.0));
    }
}

#[test]
fn exact_at_zero_with_the_sign() {
    let (s, c) = sin_cos(0.0);
    assert_eq!((s.to_bits(), c), (0.0f64.to_bits(), 1.0));
    let (s, c) = sin_cos(-0.0);
    assert_eq!((s.to_bits(), c), ((-0.0f64).to_bits(), 1.0));
}

#[test]
fn the_library_beyond_the_limit_and_for_non_finite_arguments() {
    let beyond = f64::from_bits(LIMIT.to_bits() + 1);
    for x in [
        beyond,
        -beyond,
        1e6,
        -3e7,
        1e300,
        f64::MAX,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
    ] {
        let (s, c) = sin_cos(x);
        let (gs, gc) = x.sin_cos();
        assert_eq!(
            (s.to_bits(), c.to_bits()),
            (gs.to_bits(), gc.to_bits()),
            "{x:e}"
        );
    }
    // The limit itself is on the fast path, within an ulp.
    let (s, c) = sin_cos(LIMIT);
    let (rs, rc) = reference(LIMIT);
    assert!(ulps(s, rs) <= 1.0 && ulps(c, rc) <= 1.0);
}

#[test]
fn the_published_constants() {
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
    assert_eq!(
        bits(&SIN),
        [
            0xBFC5555555555549,
            0x3F8111111110F8A6,
            0xBF2A01A019C161D5,
            0x3EC71DE357B1FE7D,
            0xBE5AE5E68A2B9CEB,
            0x3DE5D93A5ACFD57C
        ]
    );
    assert_eq!(
        bits(&COS),
        [
            0x3FA555555555554C,
            0xBF56C16C16C15177,
            0x3EFA01A019CB1590,
            0xBE927E4F809C52AD,
            0x3E21EE9EBDB4B1C4,
            0xBDA8FAE9BE8838D4
        ]
    );
    assert_eq!(
        bits(&[INVPIO2, PIO2_1, PIO2_1T, PIO2_2, PIO2_2T, PIO2_3, PIO2_3T]),
        [
            0x3FE45F306DC9C883,
            0x3FF921FB54400000,
            0x3DD0B4611A626331,
            0x3DD0B4611A600000,
            0x3BA3198A2E037073,
            0x3BA3198A2E000000,
            0x397B839A252049C1
        ]
    );
    // The leading parts end in at least 21 zero bits: k times each is exact for |k| < 2^21.
    for p in [PIO2_1, PIO2_2, PIO2_3] {
        assert!((p.to_bits() & ((1 << 52) - 1)).trailing_zeros() >= 21);
    }
    // Each split is pi/2 (the reference's three doubles, to 2^-164) to its stated accuracy:
    // 85, 118 and 151 bits. The differences of the leading parts are exact (Sterbenz), so each
    // check is a double-double sum of numbers of one size.
    let dd = |terms: &[f64]| terms.iter().fold(Dd(0.0, 0.0), |a, &p| a.add(Dd(p, 0.0)));
    let one = dd(&[PIO2_1, PIO2_1T, -A, -B, -C]);
    assert!((one.0 + one.1).abs() < 4e-27, "{:e}", one.0 + one.1);
    let two = dd(&[PIO2_2, PIO2_2T, -(A - PIO2_1), -B, -C]);
    assert!((two.0 + two.1).abs() < 2e-37, "{:e}", two.0 + two.1);
    let three = dd(&[PIO2_3, PIO2_3T, -(((A - PIO2_1) - PIO2_2) + B), -C]);
    assert!((three.0 + three.1).abs() < 1e-48, "{:e}", three.0 + three.1);
}

#[test]
fn a_broken_coefficient_fails_the_accuracy_check() {
    let xs = uniform(20_000, -FRAC_PI_4, FRAC_PI_4, 8);
    assert!(measure(&xs, &SIN, &COS).worst <= 1.0);
    for i in 0..6 {
        for (which, base) in [("sin", SIN), ("cos", COS)] {
            let mut broken = base;
            broken[i] *= 1.0 + 1e-3;
            let st = if which == "sin" {
                measure(&xs, &broken, &COS)
            } else {
                measure(&xs, &SIN, &broken)
            };
            assert!(
                st.worst > 1.0,
                "{which} coefficient {i}: worst {} ulp",
                st.worst
            );
        }
    }
}

/// The lanes of `x` evaluated together and one by one: the same bits.
fn lanes_match<const N: usize>(x: [f64; N]) -> Result<(), TestCaseError> {
    let (s, c) = sin_cos_lanes(&x);
    for i in 0..N {
        let (si, ci) = sin_cos(x[i]);
        prop_assert_eq!(
            (s[i].to_bits(), c[i].to_bits()),
            (si.to_bits(), ci.to_bits()),
            "{:e}",
            x[i]
        );
    }
    Ok(())
}

/// An argument of any kind: ordinary, near a multiple of pi/2, huge, tiny or not finite.
fn argument() -> impl Strategy<Value = f64> {
    prop_oneof![
        -10.0f64..10.0,
        (-100i64..100, -1000i64..1000)
            .prop_map(|(k, m)| f64::from_bits((reference_multiple(k).to_bits() as i64 + m) as u64)),
        -LIMIT..LIMIT,
        any::<f64>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn four_lanes_are_the_scalar_bits(x in prop::array::uniform4(argument())) {
        lanes_match(x)?;
    }

    #[test]
    fn eight_lanes_are_the_scalar_bits(x in prop::array::uniform8(argument())) {
        lanes_match(x)?;
    }
}
