//! The ISO 9283:1998 test program (`simulate --iso-cube`): the standard's five poses in a cube,
//! visited for a number of cycles, as a joint program for the real robot and, with `--noise`,
//! the measurement of a simulated one.
//!
//! ISO 9283 section 6.2: the cube lies in the most used part of the workspace, its edges along the
//! base axes here. The poses lie on the diagonal plane `C1-C2-C7-C8` (here the plane through two
//! opposite edges parallel to z, the corners `(-,-,-) (+,+,-) (+,+,+) (-,-,+)` in cube
//! coordinates): P1 at the cube's centre (the intersection of the plane's diagonals) and P2..P5 on
//! the diagonals at 10 % of the diagonal's length from the corners, so `centre + 0.8 (corner -
//! centre)`. P2 and P4 are at opposite ends of one diagonal (the standard's pair for distance
//! accuracy, section 7.4), P3 and P5 of the other. The orientation is that of the joints found
//! for P1, kept for all five poses (arms of fewer than six joints: position only).

use crate::error::{Error, Result};
use crate::kinematics::ik::{self, IkOptions, Target};
use crate::kinematics::{rpy_from_matrix, Frame};
use crate::robot::Robot;
use nalgebra::{Matrix3, Vector3};
use rand::Rng;

/// The pose names, in program order.
pub const POSE_IDS: [&str; 5] = ["P1", "P2", "P3", "P4", "P5"];

/// The five positions of ISO 9283 section 6.2 in a cube of edge `size` centred at `centre`
/// (axes along the frame the centre is given in).
pub fn cube_poses(centre: Vector3<f64>, size: f64) -> [Vector3<f64>; 5] {
    let h = 0.8 * size / 2.0;
    let c = |sx: f64, sy: f64, sz: f64| centre + Vector3::new(sx * h, sy * h, sz * h);
    [
        centre,
        c(1.0, 1.0, 1.0),
        c(-1.0, -1.0, 1.0),
        c(-1.0, -1.0, -1.0),
        c(1.0, 1.0, -1.0),
    ]
}

/// Joints (internal units, within the limits) that bring the nominal model to the five poses of
/// the cube with one orientation, found by damped least squares: P1 from random starting
/// configurations, P2..P5 from P1's joints. `None` if no P1 solution in `tries` led to all five.
pub fn cube_joints<R: Rng>(
    robot: &Robot,
    centre: Vector3<f64>,
    size: f64,
    tries: usize,
    rng: &mut R,
) -> Option<Vec<Vec<f64>>> {
    let chain = robot.chain();
    let targets = cube_poses(centre, size);
    let kind = if robot.dof() >= 6 {
        Target::Pose
    } else {
        Target::Point
    };
    let opt = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    'start: for _ in 0..tries {
        let Ok((q1, _)) = super::region::reach_point(robot, &chain, &targets[0], rng) else {
            return None;
        };
        let r = chain.fk(&q1).r;
        let mut out = vec![q1.clone()];
        for t in &targets[1..] {
            let goal = Frame { p: *t, r };
            let sol = ik::solve(&chain, &goal, &q1, kind, &opt);
            if sol.position_error > 1e-7 || sol.rotation_error > 1e-9 {
                continue 'start;
            }
            match super::region::within_limits(robot, &sol.q) {
                Some(q) => out.push(q),
                None => continue 'start,
            }
        }
        return Some(out);
    }
    None
}

/// A cube in the robot's workspace when none is given: edge a fifth of the chain's summed link
/// lengths, centre in front of the base (along base x, then -x, y, -y) at 40 %, 30 % or 50 % of
/// that length out and 20 %, 0 % or 40 % up, the first where all five poses are reachable with
/// one orientation. Returns the centre (world frame) and edge, internal units.
pub fn default_cube<R: Rng>(robot: &Robot, rng: &mut R) -> Result<(Vector3<f64>, f64)> {
    let reach = robot.chain().translation_sum();
    let size = 0.2 * reach;
    let base = robot.base_frame();
    for dir in [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]] {
        for out in [0.4, 0.3, 0.5] {
            for up in [0.2, 0.0, 0.4] {
                let local = Vector3::new(dir[0] * out * reach, dir[1] * out * reach, up * reach);
                let centre = base.transform_point(&local);
                if cube_joints(robot, centre, size, 8, rng).is_some() {
                    return Ok((centre, size));
                }
            }
        }
    }
    Err(Error::BadData(format!(
        "--iso-cube: found no cube of edge {} {} in front of '{}' whose five ISO 9283 poses it \
         reaches with one orientation; give the cube with --cube X,Y,Z,SIZE",
        crate::io::fmt_num(robot.units.len_out(size)),
        robot.units.length.name(),
        robot.name
    )))
}

/// What a row of the program log carries besides `id, cycle` and the joints.
#[derive(Debug, Clone)]
pub enum Measured<'a> {
    /// A joint program only.
    None,
    /// Measured points, one per row.
    Points(&'a [Vector3<f64>]),
    /// Measured poses (positions and orientations), one per row.
    Poses(&'a [Vector3<f64>], &'a [Matrix3<f64>]),
}

/// The program log: `id,cycle,q1..qN` and, when measured, `x,y,z` (and `rx,ry,rz`), file
/// units. `joints` and the measurements hold one row per pose per cycle, cycle after cycle.
pub fn program_csv(robot: &Robot, joints: &[Vec<f64>], measured: &Measured) -> String {
    use super::csv::write_num;
    let u = robot.units;
    let mut out = String::from("id,cycle");
    for q in crate::io::csvlog::joint_names(robot.dof()) {
        out.push(',');
        out.push_str(&q);
    }
    match measured {
        Measured::None => {}
        Measured::Points(_) => out.push_str(",x,y,z"),
        Measured::Poses(..) => out.push_str(",x,y,z,rx,ry,rz"),
    }
    out.push('\n');
    for (i, q) in joints.iter().enumerate() {
        out.push_str(POSE_IDS[i % 5]);
        out.push(',');
        out.push_str(&(i / 5 + 1).to_string());
        for v in robot.joints_out(q) {
            out.push(',');
            write_num(&mut out, v);
        }
        let mut push = |v: f64| {
            out.push(',');
            write_num(&mut out, v);
        };
        match measured {
            Measured::None => {}
            Measured::Points(p) => (0..3).for_each(|a| push(u.len_out(p[i][a]))),
            Measured::Poses(p, r) => {
                (0..3).for_each(|a| push(u.len_out(p[i][a])));
                rpy_from_matrix(&r[i])
                    .iter()
                    .for_each(|&a| push(u.ang_out(a)));
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_are_the_standards() {
        let c = Vector3::new(500.0, -100.0, 300.0);
        let p = cube_poses(c, 200.0);
        assert_eq!(p[0], c);
        // On the plane x - y = const through the centre, at 10 % of the 200 sqrt 3 diagonal from
        // the corners.
        let diag = 200.0 * 3f64.sqrt();
        for (k, corner) in [
            [1.0, 1.0, 1.0],
            [-1.0, -1.0, 1.0],
            [-1.0, -1.0, -1.0],
            [1.0, 1.0, -1.0],
        ]
        .iter()
        .enumerate()
        {
            let q = p[k + 1];
            assert!(((q.x - c.x) - (q.y - c.y)).abs() < 1e-12);
            let corner = c + Vector3::from(*corner) * 100.0;
            assert!(((q - corner).norm() - 0.1 * diag).abs() < 1e-9);
        }
        // P2 and P4 are the ends of one diagonal.
        assert!(((p[1] - p[3]).norm() - 0.8 * diag).abs() < 1e-9);
    }
}
