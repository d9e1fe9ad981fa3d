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
/// without Rust's exact fixed-precision formatting for the common fixed-point case.
///
/// `fmt_num` rounds the exact binary value `x` to `decimals` decimal places. Here the shortest
/// decimal `d` that reads back as `x` (Ryu: Adams, "Ryu: fast float-to-string conversion",
/// PLDI 2018, `ryu` crate) is rounded instead, which gives the same digits: `d` and `x` lie
/// within half a unit in the last place of each other, far below half a unit of the 12th
/// significant digit, so a rounding midpoint `m` (one digit more than is kept) strictly between
/// them would read back as `x` too, and would be shorter than `d` or as short and closer to `x`,
/// which Ryu's `d` is not. Only when `d` is itself such a midpoint (its last digit a 5 just past
/// the kept ones) does the side `x` lies on decide, and that case goes through `fmt_num`.
pub fn write_num(out: &mut String, v: f64) {
    if v == 0.0 || !v.is_finite() {
        out.push_str(&fmt_num(v));
        return;
    }
    let exp = v.abs().log10().floor() as i32;
    if !(-6..15).contains(&exp) {
        out.push_str(&fmt_num(v));
        return;
    }
    let decimals = (crate::io::SIGNIFICANT_DIGITS - 1 - exp).max(0);
    let mut buf = ryu::Buffer::new();
    if !write_rounded(out, buf.format_finite(v), decimals) {
        out.push_str(&fmt_num(v));
    }
}

/// Append the Ryu output `s` (`-1.25e-7`, `123.5`, `1e16` ...) rounded half up to `decimals`
/// decimal places in fixed notation, trailing zeros and a bare decimal point trimmed. Returns
/// false, appending nothing, when `s` is a midpoint of that rounding (see [`write_num`]).
fn write_rounded(out: &mut String, s: &str, decimals: i32) -> bool {
    let (neg, s) = match s.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, s),
    };
    let (mant, e10) = match s.split_once(['e', 'E']) {
        Some((m, e)) => match e.parse::<i32>() {
            Ok(e) => (m, e),
            Err(_) => return false,
        },
        None => (s, 0),
    };
    // Digits without the point; the value is 0.DIGITS x 10^point.
    let mut digits = [0u8; 40];
    let mut len = 0usize;
    let mut int_len = mant.len() as i32;
    for (i, b) in mant.bytes().enumerate() {
        if b == b'.' {
            int_len = i as i32;
        } else if b.is_ascii_digit() {
            if len == digits.len() {
                return false;
            }
            digits[len] = b - b'0';
            len += 1;
        } else {
            return false;
        }
    }
    let lead = digits[..len].iter().take_while(|d| **d == 0).count();
    let mut point = int_len + e10 - lead as i32;
    digits.copy_within(lead..len, 0);
    len -= lead;
    while len > 0 && digits[len - 1] == 0 {
        len -= 1;
    }
    if len == 0 {
        return false;
    }
    // Keep the digits down to `decimals` places.
    let keep = point + decimals;
    if (len as i32) > keep {
        if keep < 1 {
            return false;
        }
        let keep = keep as usize;
        let next = digits[keep];
        if next == 5 && len == keep + 1 {
            return false;
        }
        len = keep;
        if next >= 5 {
            let mut i = len;
            loop {
                if i == 0 {
                    digits.copy_within(0..len, 1);
                    digits[0] = 1;
                    len += 1;
                    point += 1;
                    break;
                }
                i -= 1;
                if digits[i] == 9 {
                    digits[i] = 0;
                } else {
                    digits[i] += 1;
                    break;
                }
            }
        }
        while len > 0 && digits[len - 1] == 0 {
            len -= 1;
        }
    }
    // The text is built on the stack and appended at once.
    let mut text = [0u8; 64];
    let mut w = 0;
    let mut put = |b: u8| {
        if w < text.len() {
            text[w] = b;
        }
        w += 1;
    };
    if neg {
        put(b'-');
    }
    if point <= 0 {
        put(b'0');
        put(b'.');
        for _ in 0..-point {
            put(b'0');
        }
        for d in &digits[..len] {
            put(b'0' + d);
        }
    } else {
        let p = point as usize;
        for (i, d) in digits.iter().enumerate().take(p.max(len)) {
            if i == p {
                put(b'.');
            }
            put(if i < len { b'0' + d } else { b'0' });
        }
    }
    match std::str::from_utf8(&text[..w.min(text.len())]) {
        Ok(t) if w <= text.len() => out.push_str(t),
        _ => return false,
    }
    true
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
        let mut s = String::with_capacity(r.len() * 128);
        for i in r {
            row(i, &mut s);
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
        let mut out = String::new();
        for h in handles {
            out.push_str(&h.join().expect("formatting thread"));
        }
        out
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
        for v in specials {
            let mut s = String::from("x");
            write_num(&mut s, v);
            assert_eq!(&s[1..], fmt_num(v), "{v:e}");
        }
    }
}
