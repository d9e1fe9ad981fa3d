//! Writing simulated logs in the robot file's units (SPEC.md "Logs"): `id`, joints `q1..qN`,
//! `x, y, z` and, for poses, `rx, ry, rz`; a `region` column when the rows carry a label.
//! Numbers are written as [`crate::io::fmt_num`] writes them (12 significant digits).

use crate::io::fmt_num;
use crate::kinematics::rpy_from_matrix;
use crate::measure::{Points, Poses};
use crate::robot::Robot;
use std::fmt::Write;

/// Quote a text field if CSV needs it.
pub fn text_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) || s.starts_with(' ') || s.ends_with(' ') {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn header(robot: &Robot, extra: &[&str], region: bool) -> String {
    let mut h = String::from("id");
    for q in crate::io::csvlog::joint_names(robot.dof()) {
        h.push(',');
        h.push_str(&q);
    }
    for e in extra {
        h.push(',');
        h.push_str(e);
    }
    if region {
        h.push_str(",region");
    }
    h.push('\n');
    h
}

/// Append `v` exactly as [`fmt_num`] writes it, without its intermediate allocations and
/// without Rust's general float formatting for the common fixed-point case.
///
/// `fmt_num` writes `x = |v|` with `10^-6 <= x < 10^15` rounded to `d = 11 - floor(log10 x)`
/// decimal places (at least 0), trailing zeros and a bare point trimmed. Rust's `{:.d}` rounds
/// the exact binary value correctly, and so does this function, in integers: `x = m 2^-s`
/// exactly (`m` the 53-bit significand; `s > 0` in this range), so `x 10^d = m 10^d / 2^s` with
/// `m 10^d < 2^110` exact in a `u128`, and the quotient rounded by its remainder against half of
/// `2^s`. An exact tie (the remainder exactly half), where the rounding rule of the formatter
/// would decide, goes through `fmt_num`, as does every other number (zero, non-finite, outside
/// the range). `floor(log10 x)` is found from a table of powers of ten; within a relative
/// `10^-9` of a power of ten it is `fmt_num`'s own `log10().floor()`, elsewhere the two agree,
/// since `log10` is then more than `4 10^-10` from an integer, far beyond its error of an ulp.
pub fn write_num(out: &mut String, v: f64) {
    let mut buf = [0u8; 40];
    match write_fixed(&mut buf, v) {
        Some(len) => out.push_str(std::str::from_utf8(&buf[..len]).expect("ASCII digits")),
        None => out.push_str(&fmt_num(v)),
    }
}

/// `10^k` for `k` in `0..=19`.
const POW10: [u64; 20] = {
    let mut p = [1u64; 20];
    let mut k = 1;
    while k < 20 {
        p[k] = p[k - 1] * 10;
        k += 1;
    }
    p
};

/// The nearest doubles to `10^k` for `k` in `-6..=15` (exact from `10^0` on).
const POW10_F64: [f64; 22] = [
    1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10,
    1e11, 1e12, 1e13, 1e14, 1e15,
];

/// `floor(log10 x)` for `x` in `[10^-6, 10^15)` as `fmt_num` computes it, or `None` outside;
/// `biased` is the biased binary exponent of `x`.
fn decimal_exponent(x: f64, biased: i32) -> Option<i32> {
    if !(POW10_F64[0] * (1.0 - 1e-9)..POW10_F64[21] * (1.0 + 1e-9)).contains(&x) {
        return None;
    }
    // floor(log10 2^e) (78913 / 2^18 is log10 2 to 6 digits, exact for |e| < 1650), then the
    // power of ten above it decides: 2^e <= x < 2^(e+1) leaves k or k + 1.
    let k = ((biased - 1023) * 78913) >> 18;
    let i = (k + 7).clamp(0, 21) as usize;
    let i = if x >= POW10_F64[i] { i + 1 } else { i };
    let near = |j: usize| j < POW10_F64.len() && (x - POW10_F64[j]).abs() <= POW10_F64[j] * 1e-9;
    let k = if i == 0 || near(i) || near(i - 1) {
        x.log10().floor() as i32
    } else {
        i as i32 - 7
    };
    (-6..15).contains(&k).then_some(k)
}

/// `v` as `fmt_num` writes it, into `buf`, for `10^-6 <= |v| < 10^15` without an exact rounding
/// tie; the length written, or `None` (see [`write_num`]).
fn write_fixed(buf: &mut [u8; 40], v: f64) -> Option<usize> {
    if v == 0.0 || !v.is_finite() {
        return None;
    }
    let x = v.abs();
    let bits = x.to_bits();
    let biased = (bits >> 52) as i32;
    if biased == 0 {
        return None;
    }
    let k = decimal_exponent(x, biased)?;
    let d = (crate::io::SIGNIFICANT_DIGITS - 1 - k).max(0) as usize;
    let m = (bits & ((1u64 << 52) - 1)) | (1u64 << 52);
    let s = 1075 - biased;
    if !(1..=120).contains(&s) {
        return None;
    }
    let n = m as u128 * POW10[d] as u128;
    let (mut q, r) = (n >> s, n & ((1u128 << s) - 1));
    let half = 1u128 << (s - 1);
    if r == half {
        return None;
    }
    if r > half {
        q += 1;
    }
    // The digits of q, the last d of them after the point (zeros before them when fewer).
    let mut digits = [0u8; 20];
    let len = write_int(&mut digits, u64::try_from(q).ok()?);
    let digits = &digits[..len];
    let mut w = 0;
    if v < 0.0 {
        buf[w] = b'-';
        w += 1;
    }
    let int = len.saturating_sub(d);
    if int == 0 {
        buf[w] = b'0';
        w += 1;
    } else {
        buf[w..w + int].copy_from_slice(&digits[..int]);
        w += int;
    }
    let frac = &digits[int..];
    let kept = frac.len() - frac.iter().rev().take_while(|&&c| c == b'0').count();
    if kept > 0 {
        buf[w] = b'.';
        w += 1;
        let zeros = d - frac.len();
        buf[w..w + zeros].fill(b'0');
        w += zeros;
        buf[w..w + kept].copy_from_slice(&frac[..kept]);
        w += kept;
    }
    Some(w)
}

/// The decimal digits of `n` at the start of `buf`; their count.
fn write_int(buf: &mut [u8; 20], mut n: u64) -> usize {
    const PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
        2021222324252627282930313233343536373839\
        4041424344454647484950515253545556575859\
        6061626364656667686970717273747576777879\
        8081828384858687888990919293949596979899";
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    while n >= 100 {
        let p = (n % 100) as usize * 2;
        n /= 100;
        i -= 2;
        tmp[i..i + 2].copy_from_slice(&PAIRS[p..p + 2]);
    }
    if n >= 10 {
        let p = n as usize * 2;
        i -= 2;
        tmp[i..i + 2].copy_from_slice(&PAIRS[p..p + 2]);
    } else {
        i -= 1;
        tmp[i] = b'0' + n as u8;
    }
    let len = tmp.len() - i;
    buf[..len].copy_from_slice(&tmp[i..]);
    len
}

fn push_num(out: &mut String, v: f64) {
    out.push(',');
    write_num(out, v);
}

/// Append the joints `q` in the file units of `robot` (as [`Robot::joints_out`]), `kinds`
/// being `robot.joint_quantities()`.
fn push_joints(out: &mut String, robot: &Robot, kinds: &[crate::units::Quantity], q: &[f64]) {
    for (k, v) in kinds.iter().zip(q) {
        push_num(out, robot.units.to_file(*k, *v));
    }
}

/// Row labels: `id` values (1-based row numbers from `first_id`) and an optional region label per
/// row.
#[derive(Debug, Clone, Default)]
pub struct Labels<'a> {
    /// The id of the first row.
    pub first_id: usize,
    /// A region label for every row, if any.
    pub regions: Option<&'a [String]>,
}

/// Rows `0..n` formatted by `row` (which appends one line), in order; long logs are formatted
/// on all cores in contiguous chunks (the text does not depend on the number of cores).
fn rows(n: usize, row: impl Fn(usize, &mut String) + Sync) -> String {
    let threads = if n >= 20_000 {
        crate::solve::threads()
    } else {
        1
    };
    let ranges = crate::solve::chunks(n, threads);
    let format = |r: std::ops::Range<usize>| {
        // Room for the rows at the first one's length and a tenth more, so that the text is
        // not copied while it grows.
        let mut s = String::new();
        for (k, i) in r.clone().enumerate() {
            row(i, &mut s);
            if k == 0 {
                s.reserve((s.len() + s.len() / 10 + 8) * r.len());
            }
        }
        s
    };
    if ranges.len() <= 1 {
        return format(0..n);
    }
    let format = &format;
    std::thread::scope(|sc| {
        let handles: Vec<_> = ranges
            .into_iter()
            .map(|r| sc.spawn(move || format(r)))
            .collect();
        let parts: Vec<String> = handles
            .into_iter()
            .map(|h| h.join().expect("formatting thread"))
            .collect();
        parts.concat()
    })
}

/// The header of a point log: `id,q1..qN,x,y,z[,region]`.
pub fn points_header(robot: &Robot, region: bool) -> String {
    header(robot, &["x", "y", "z"], region)
}

/// The rows of a point log (see [`points_csv`]), without the header; `labels.first_id` numbers
/// the first, so a long log can be written a block at a time.
pub fn points_rows(robot: &Robot, pts: &Points, labels: &Labels) -> String {
    let u = robot.units;
    let kinds = robot.joint_quantities();
    rows(pts.len(), |i, out| {
        let _ = write!(out, "{}", labels.first_id.max(1) + i);
        push_joints(out, robot, &kinds, pts.joints(i));
        for a in 0..3 {
            push_num(out, u.len_out(pts.p[i][a]));
        }
        if let Some(r) = labels.regions {
            out.push(',');
            out.push_str(&text_field(&r[i]));
        }
        out.push('\n');
    })
}

/// A point log: `id,q1..qN,x,y,z[,region]`.
pub fn points_csv(robot: &Robot, pts: &Points, labels: &Labels) -> String {
    let mut out = points_header(robot, labels.regions.is_some());
    out.push_str(&points_rows(robot, pts, labels));
    out
}

/// The header of a pose log: `id,q1..qN,x,y,z,rx,ry,rz[,region]`.
pub fn poses_header(robot: &Robot, region: bool) -> String {
    header(robot, &["x", "y", "z", "rx", "ry", "rz"], region)
}

/// The rows of a pose log (see [`poses_csv`]), without the header, numbered from
/// `labels.first_id`.
pub fn poses_rows(robot: &Robot, poses: &Poses, labels: &Labels) -> String {
    let u = robot.units;
    let kinds = robot.joint_quantities();
    rows(poses.len(), |i, out| {
        let _ = write!(out, "{}", labels.first_id.max(1) + i);
        push_joints(out, robot, &kinds, poses.joints(i));
        for a in 0..3 {
            push_num(out, u.len_out(poses.p[i][a]));
        }
        for a in rpy_from_matrix(&poses.r[i]) {
            push_num(out, u.ang_out(a));
        }
        if let Some(r) = labels.regions {
            out.push(',');
            out.push_str(&text_field(&r[i]));
        }
        out.push('\n');
    })
}

/// A pose log: `id,q1..qN,x,y,z,rx,ry,rz[,region]` (orientation as SPEC.md's fixed-axis XYZ
/// roll-pitch-yaw).
pub fn poses_csv(robot: &Robot, poses: &Poses, labels: &Labels) -> String {
    let mut out = poses_header(robot, labels.regions.is_some());
    out.push_str(&poses_rows(robot, poses, labels));
    out
}

/// A joint stream: `t,q1..qN` (seconds, robot file units).
pub fn joint_stream_csv(robot: &Robot, t: &[f64], joints: &[f64]) -> String {
    let dof = robot.dof();
    let mut out = String::from("t");
    for q in crate::io::csvlog::joint_names(dof) {
        out.push(',');
        out.push_str(&q);
    }
    out.push('\n');
    let kinds = robot.joint_quantities();
    out.push_str(&rows(t.len(), |i, out| {
        write_num(out, t[i]);
        push_joints(out, robot, &kinds, &joints[i * dof..(i + 1) * dof]);
        out.push('\n');
    }));
    out
}

/// A tracker stream: `t,x,y,z` (seconds, robot file length unit).
pub fn tracker_stream_csv(robot: &Robot, t: &[f64], p: &[nalgebra::Vector3<f64>]) -> String {
    let u = robot.units;
    let mut out = String::from("t,x,y,z\n");
    out.push_str(&rows(t.len(), |i, out| {
        write_num(out, t[i]);
        for v in p[i].iter() {
            push_num(out, u.len_out(*v));
        }
        out.push('\n');
    }));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn write_num_is_fmt_num() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut specials = vec![
            0.0,
            -0.0,
            1.0,
            -5.54,
            0.1,
            1e-7,
            1e15,
            -1e-6,
            999999.9999995,
            0.5,
            2.5,
            0.125,
            1.0000000000005,
            1.00000000000049,
            9.9999999999995,
            99999999999.95,
            999999999999.5,
            0.0000012345678901235,
            0.000001,
            0.00000099999999999995,
            123456789012345.0,
            1e14,
            -1e14,
            1e-6,
        ];
        // Short decimals, midpoints of the rounding and their neighbours, powers of ten.
        for k in 0..2_000i64 {
            for e in -8..16 {
                let v = k as f64 * 10f64.powi(e) / 7.0;
                let m = (k * 10 + 5) as f64 * 10f64.powi(e - 13);
                specials.extend([v, -v, m, -m, f64::from_bits(m.to_bits() + 1)]);
                specials.push(f64::from_bits(m.to_bits().saturating_sub(1)));
            }
        }
        for e in -7..16 {
            let p = 10f64.powi(e);
            specials.extend([
                p,
                -p,
                f64::from_bits(p.to_bits() - 1),
                f64::from_bits(p.to_bits() + 1),
            ]);
        }
        specials.extend((0..200_000).map(|_| {
            let m: f64 = rng.gen_range(-1.0..1.0);
            m * 10f64.powi(rng.gen_range(-9..17))
        }));
        // Every binary exponent of the fixed-point range, with random significands and signs.
        specials.extend((0..200_000).map(|_| {
            let biased: u64 = rng.gen_range(1000..1080);
            let bits = (rng.gen::<u64>() & ((1 << 52) - 1)) | (biased << 52);
            let v = f64::from_bits(bits);
            if rng.gen() {
                -v
            } else {
                v
            }
        }));
        // Values around every power of ten of the range, a few ulps either side.
        for e in -7..17 {
            let p = 10f64.powi(e);
            for d in 1..40u64 {
                specials.push(f64::from_bits(p.to_bits() + d));
                specials.push(f64::from_bits(p.to_bits() - d));
            }
            for rel in [1e-9, 1.0000001e-9, 0.999999e-9, 1e-12, 3e-10] {
                specials.extend([p * (1.0 + rel), p * (1.0 - rel), -p * (1.0 + rel)]);
            }
        }
        for v in specials {
            let mut s = String::from("x");
            write_num(&mut s, v);
            assert_eq!(&s[1..], fmt_num(v), "{v:e}");
        }
    }
}
