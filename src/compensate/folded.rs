//! A chain folded for speed, and damped least-squares inverse kinematics on it without
//! allocation.
//!
//! [`Folded`] multiplies every run of constant elements of a [`Chain`] into one rigid frame, so
//! forward kinematics costs one elementary transform and one frame product per joint, whatever
//! the convention of the robot file (a DH row with Hayati's `beta`, an `ets` link, base and tool
//! are all constant runs). [`IkSolver`] is the Levenberg-Marquardt iteration of
//! [`crate::kinematics::ik::solve`] (which is Zhong and Lewis's iterative inverse-Jacobian joint
//! compensation, Section 4 of their paper) on a folded chain, with its work space kept between
//! calls, so that a stream of targets costs no allocation per target.
//!
//! A solve that starts where an earlier solve on the same chain ended (a tracked row starts from
//! the previous row's answer, the closing loop of pose redefinition from the controller's joints
//! for the desired pose) takes that solve's last forward kinematics and Jacobian from a memo
//! instead of computing them again: the same numbers to the bit, one evaluation less.

use crate::kinematics::{rotation_vector, Chain, Frame, Op};
use nalgebra::Vector3;
use std::sync::atomic::{AtomicU64, Ordering};

/// Source of [`Folded::id`]: every folded chain built gets a number of its own.
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// One joint of a folded chain: its elementary transform, the constant value its variable adds
/// to, and the constant frame from after it to the next joint (or to the tool point).
#[derive(Debug, Clone, PartialEq)]
struct JointStep {
    op: Op,
    value: f64,
    after: Frame,
}

/// A chain with its constant runs multiplied out: `head * J1(q1) * after1 * ... * Jn(qn) * aftern`.
#[derive(Debug, Clone)]
pub struct Folded {
    head: Frame,
    steps: Vec<JointStep>,
    /// Which chain this is, for [`IkSolver`]'s memo: unique per [`Folded::new`], kept by clones
    /// (which hold the same frames; a folded chain is never changed once built).
    id: u64,
}

impl PartialEq for Folded {
    /// The same frames (the memo's number is not part of the chain).
    fn eq(&self, other: &Folded) -> bool {
        self.head == other.head && self.steps == other.steps
    }
}

impl Folded {
    /// Fold a chain. Joints must appear along the chain in their own order (as every chain
    /// compiled from a robot file does); returns `None` otherwise.
    pub fn new(chain: &Chain) -> Option<Folded> {
        let mut head = Frame::identity();
        let mut steps: Vec<JointStep> = Vec::with_capacity(chain.joints);
        for e in &chain.elements {
            match e.joint {
                Some(j) => {
                    if j != steps.len() {
                        return None;
                    }
                    steps.push(JointStep {
                        op: e.op,
                        value: e.value,
                        after: Frame::identity(),
                    });
                }
                None => match steps.last_mut() {
                    Some(s) => s.after.apply(e.op, e.value),
                    None => head.apply(e.op, e.value),
                },
            }
        }
        if steps.len() != chain.joints {
            return None;
        }
        Some(Folded {
            head,
            steps,
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        })
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.steps.len()
    }

    /// The tool frame at joints `q` (mm, rad).
    #[inline]
    pub fn fk(&self, q: &[f64]) -> Frame {
        let mut f = self.head;
        for (s, &qj) in self.steps.iter().zip(q) {
            f.apply(s.op, s.value + qj);
            f = f.compose(&s.after);
        }
        f
    }

    /// The tool frame and, for each joint, the world axis of its transform and whether it
    /// rotates; `lin` and `ang` receive the geometric Jacobian columns (tool point velocity and
    /// world angular velocity per unit joint rate).
    #[inline]
    pub fn fk_jacobian(
        &self,
        q: &[f64],
        lin: &mut [Vector3<f64>],
        ang: &mut [Vector3<f64>],
    ) -> Frame {
        let mut f = self.head;
        for (k, (s, &qj)) in self.steps.iter().zip(q).enumerate() {
            let axis: Vector3<f64> = f.r.column(s.op.axis()).into_owned();
            if s.op.is_rotation() {
                // Origin stored in `lin` for now; turned into the column once the tip is known.
                lin[k] = f.p;
                ang[k] = axis;
            } else {
                lin[k] = axis;
                ang[k] = Vector3::zeros();
            }
            f.apply(s.op, s.value + qj);
            f = f.compose(&s.after);
        }
        for (k, s) in self.steps.iter().enumerate() {
            if s.op.is_rotation() {
                lin[k] = ang[k].cross(&(f.p - lin[k]));
            }
        }
        f
    }
}

/// Settings of [`IkSolver::solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Most iterations.
    pub max_iterations: usize,
    /// Stop once the position error is at most this (mm)...
    pub tol_position: f64,
    /// ... and the orientation error at most this (rad).
    pub tol_rotation: f64,
    /// Millimetres per radian when weighing orientation against position.
    pub weight: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_iterations: 100,
            tol_position: 1e-9,
            tol_rotation: 1e-12,
            weight: 500.0,
        }
    }
}

/// What [`IkSolver::solve`] reached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reached {
    /// Remaining position error (mm).
    pub position: f64,
    /// Remaining orientation error (rad).
    pub rotation: f64,
    /// Iterations used.
    pub iterations: usize,
    /// For an arm of fewer than six joints: the orientation error is the least the arm allows
    /// at this position (no joint motion that keeps the position lowers it), so a nonzero
    /// `rotation` is the arm's, not the solver's. Always false for six joints or more.
    pub orientation_limited: bool,
}

/// Damped least-squares inverse kinematics with a reusable work space.
#[derive(Debug, Clone)]
pub struct IkSolver {
    n: usize,
    lin: Vec<Vector3<f64>>,
    ang: Vec<Vector3<f64>>,
    /// The angular columns times the orientation weight, once per iteration.
    wang: Vec<Vector3<f64>>,
    jtj: Vec<f64>,
    a: Vec<f64>,
    g: Vec<f64>,
    step: Vec<f64>,
    trial: Vec<f64>,
    tlin: Vec<Vector3<f64>>,
    tang: Vec<Vector3<f64>>,
    /// Where the last solves on the last two chains ended ([`Memo`]).
    memo: [Memo; 2],
    /// Which of `memo` was written last.
    recent: usize,
}

/// The forward kinematics and Jacobian [`IkSolver::solve`] ended with on one chain: a solve on
/// that chain starting at exactly these joints (bit for bit) takes them instead of computing
/// them again. The values are [`Folded::fk_jacobian`]'s at `q`, so nothing changes but the time.
#[derive(Debug, Clone)]
struct Memo {
    /// [`Folded::id`] of the chain; 0 for none.
    chain: u64,
    q: Vec<u64>,
    f: Frame,
    lin: Vec<Vector3<f64>>,
    ang: Vec<Vector3<f64>>,
}

impl Memo {
    fn new(n: usize) -> Memo {
        Memo {
            chain: 0,
            q: vec![0; n],
            f: Frame::identity(),
            lin: vec![Vector3::zeros(); n],
            ang: vec![Vector3::zeros(); n],
        }
    }

    fn holds(&self, chain: u64, q: &[f64]) -> bool {
        self.chain == chain && self.q.iter().zip(q).all(|(a, b)| *a == b.to_bits())
    }
}

/// Pose error `target - f`: position difference and world rotation vector.
#[inline]
pub fn pose_error(f: &Frame, target: &Frame) -> (Vector3<f64>, Vector3<f64>) {
    (
        target.p - f.p,
        rotation_vector(&(target.r * f.r.transpose())),
    )
}

impl IkSolver {
    /// A solver for chains of `n` joints.
    pub fn new(n: usize) -> IkSolver {
        IkSolver {
            n,
            lin: vec![Vector3::zeros(); n],
            ang: vec![Vector3::zeros(); n],
            wang: vec![Vector3::zeros(); n],
            jtj: vec![0.0; n * n],
            a: vec![0.0; n * n],
            g: vec![0.0; n],
            step: vec![0.0; n],
            trial: vec![0.0; n],
            tlin: vec![Vector3::zeros(); n],
            tang: vec![Vector3::zeros(); n],
            memo: [Memo::new(n), Memo::new(n)],
            recent: 0,
        }
    }

    /// `chain.fk_jacobian(q)` into `lin` and `ang`, from the memo when a solve on `chain` ended
    /// at exactly `q`.
    fn start_at(&mut self, chain: &Folded, q: &[f64]) -> Frame {
        for m in &self.memo {
            if m.holds(chain.id, q) {
                self.lin.copy_from_slice(&m.lin);
                self.ang.copy_from_slice(&m.ang);
                return m.f;
            }
        }
        chain.fk_jacobian(q, &mut self.lin, &mut self.ang)
    }

    /// Remember that a solve on `chain` ended at `q` with `f`, `lin` and `ang`: in the slot of
    /// the same chain, else in the one written less recently.
    fn remember(&mut self, chain: &Folded, q: &[f64], f: &Frame) {
        let slot = match self.memo.iter().position(|m| m.chain == chain.id) {
            Some(k) => k,
            None => 1 - self.recent,
        };
        self.recent = slot;
        let m = &mut self.memo[slot];
        m.chain = chain.id;
        for (a, b) in m.q.iter_mut().zip(q) {
            *a = b.to_bits();
        }
        m.f = *f;
        m.lin.copy_from_slice(&self.lin);
        m.ang.copy_from_slice(&self.ang);
    }

    /// Move `q` (mm, rad; the start on entry) towards `chain.fk(q) = target` (position and
    /// orientation) by Levenberg-Marquardt: Gauss-Newton steps `(J^T J + lambda D) dq = J^T e`
    /// on the weighted pose error `e`, with `lambda` raised until a step lowers the error and
    /// lowered after each success. With `lambda -> 0` this is the iterative inverse-Jacobian joint
    /// compensation of Zhong and Lewis (Section 4, "Autonomous robot calibration using a trigger
    /// probe"). Joint limits are not applied. Returns the remaining error.
    ///
    /// An arm of fewer than six joints cannot have every orientation: after this iteration
    /// brings it near, [`IkSolver::solve_position_first`] reaches the position exactly and the
    /// orientation as near as the arm allows.
    pub fn solve(
        &mut self,
        chain: &Folded,
        target: &Frame,
        q: &mut [f64],
        s: &Settings,
    ) -> Reached {
        let r = self.solve_weighted(chain, target, q, s);
        if self.n >= 6 || (r.position <= s.tol_position && r.rotation <= s.tol_rotation) {
            return r;
        }
        let rp = self.solve_position_first(chain, target, q, s);
        Reached {
            iterations: r.iterations + rp.iterations,
            ..rp
        }
    }

    /// [`IkSolver::solve`]'s Levenberg-Marquardt iteration on the weighted pose error.
    fn solve_weighted(
        &mut self,
        chain: &Folded,
        target: &Frame,
        q: &mut [f64],
        s: &Settings,
    ) -> Reached {
        let n = self.n;
        debug_assert_eq!(chain.joints(), n);
        debug_assert_eq!(q.len(), n);
        let w = s.weight;
        let mut f = self.start_at(chain, q);
        let (mut dp, mut dr) = pose_error(&f, target);
        let cost =
            |dp: &Vector3<f64>, dr: &Vector3<f64>| dp.norm_squared() + w * w * dr.norm_squared();
        let mut c = cost(&dp, &dr);
        let mut lambda = 1e-9;
        let mut it = 0;
        let done = |dp: &Vector3<f64>, dr: &Vector3<f64>| {
            dp.norm() <= s.tol_position && dr.norm() <= s.tol_rotation
        };
        'outer: while it < s.max_iterations && !done(&dp, &dr) {
            it += 1;
            // Normal equations of the weighted 6 x n system.
            for (wa, a) in self.wang.iter_mut().zip(&self.ang) {
                *wa = a * w;
            }
            let wdr = dr * w;
            for i in 0..n {
                let (li, ai) = (self.lin[i], self.wang[i]);
                self.g[i] = li.dot(&dp) + ai.dot(&wdr);
                for k in i..n {
                    let v = li.dot(&self.lin[k]) + ai.dot(&self.wang[k]);
                    self.jtj[i * n + k] = v;
                    self.jtj[k * n + i] = v;
                }
            }
            let mut dmax: f64 = 0.0;
            for i in 0..n {
                dmax = dmax.max(self.jtj[i * n + i]);
            }
            let floor = 1e-12 * dmax.max(1e-300);
            loop {
                self.a.copy_from_slice(&self.jtj);
                for i in 0..n {
                    self.a[i * n + i] += lambda * (self.jtj[i * n + i] + floor);
                }
                if cholesky_solve(&mut self.a, &self.g, &mut self.step, n) {
                    for ((t, a), b) in self.trial.iter_mut().zip(q.iter()).zip(&self.step) {
                        *t = a + b;
                    }
                    let ft = chain.fk_jacobian(&self.trial, &mut self.tlin, &mut self.tang);
                    let (tp, tr) = pose_error(&ft, target);
                    let ct = cost(&tp, &tr);
                    if ct < c {
                        q.copy_from_slice(&self.trial);
                        std::mem::swap(&mut self.lin, &mut self.tlin);
                        std::mem::swap(&mut self.ang, &mut self.tang);
                        f = ft;
                        dp = tp;
                        dr = tr;
                        c = ct;
                        lambda = (lambda * 0.1).max(1e-12);
                        break;
                    }
                }
                lambda *= 10.0;
                if lambda > 1e12 {
                    break 'outer;
                }
            }
        }
        self.remember(chain, q, &f);
        Reached {
            position: dp.norm(),
            rotation: dr.norm(),
            iterations: it,
            orientation_limited: false,
        }
    }

    /// For an arm of fewer than six joints (a 4-axis SCARA or palletiser, a 5-axis arm), which
    /// cannot reach an arbitrary orientation: the position first, exactly, and the orientation as
    /// near as the remaining freedom allows (task-priority inverse kinematics, Nakamura, Hanafusa
    /// and Yoshikawa, "Task-priority based redundancy control of robot manipulators", IJRR 6(2),
    /// 1987): `dq = Jp^+ ep + N (Jr N)^+ (er - Jr Jp^+ ep)` with `N = I - Jp^+ Jp`, pseudo-inverses
    /// by SVD. A weighted least-squares solve would give up position for orientation that the arm
    /// cannot have. `q` starts the iteration (it should come from [`IkSolver::solve`], which brings
    /// it near); stops when the position is within tolerance and the orientation gradient in the
    /// position's null space vanishes, or after `s.max_iterations`.
    pub fn solve_position_first(
        &mut self,
        chain: &Folded,
        target: &Frame,
        q: &mut [f64],
        s: &Settings,
    ) -> Reached {
        use nalgebra::{DMatrix, DVector};
        let n = self.n;
        let pinv = |m: &DMatrix<f64>| -> DMatrix<f64> {
            let svd = m.clone().svd(true, true);
            let tol = 1e-10 * svd.singular_values.max().max(1e-300);
            svd.pseudo_inverse(tol)
                .unwrap_or_else(|_| DMatrix::zeros(m.ncols(), m.nrows()))
        };
        let mut jp = DMatrix::<f64>::zeros(3, n);
        let mut jr = DMatrix::<f64>::zeros(3, n);
        let mut it = 0;
        loop {
            // The pose error, the Jacobians, and the orientation gradient left once the
            // position is held.
            let f = chain.fk_jacobian(q, &mut self.lin, &mut self.ang);
            let (dp, dr) = pose_error(&f, target);
            for k in 0..n {
                for a in 0..3 {
                    jp[(a, k)] = self.lin[k][a];
                    jr[(a, k)] = self.ang[k][a];
                }
            }
            let er = DVector::from_column_slice(dr.as_slice());
            let jp_pinv = pinv(&jp);
            let null = DMatrix::identity(n, n) - &jp_pinv * &jp;
            let jrn = &jr * &null;
            let stationary = (jrn.transpose() * &er).norm() <= 1e-12 * (1.0 + jr.norm());
            let position_ok = dp.norm() <= s.tol_position;
            if (position_ok && (dr.norm() <= s.tol_rotation || stationary))
                || it >= s.max_iterations
            {
                return Reached {
                    position: dp.norm(),
                    rotation: dr.norm(),
                    iterations: it,
                    orientation_limited: position_ok && stationary && dr.norm() > s.tol_rotation,
                };
            }
            it += 1;
            let dq1 = &jp_pinv * DVector::from_column_slice(dp.as_slice());
            let dq = &dq1 + &null * (pinv(&jrn) * (&er - &jr * &dq1));
            // Halve the step until the position does not get worse (and, once it is within
            // tolerance, the orientation does not either).
            let mut t = 1.0;
            let mut taken = false;
            for _ in 0..30 {
                for (k, v) in self.trial.iter_mut().enumerate() {
                    *v = q[k] + t * dq[k];
                }
                let (tp, tr) = pose_error(&chain.fk(&self.trial), target);
                let better_position = tp.norm() < dp.norm();
                let held = tp.norm() <= s.tol_position.max(dp.norm()) && tr.norm() < dr.norm();
                if better_position || held {
                    q.copy_from_slice(&self.trial);
                    taken = true;
                    break;
                }
                t *= 0.5;
            }
            if !taken {
                // No step improves: report where it stands.
                it = s.max_iterations;
            }
        }
    }
}

impl IkSolver {
    /// Self-motion of a redundant chain (more joints than the 6 of a pose) back into its joint
    /// limits while it keeps reaching `target`: the gradient-projection method (Liegeois,
    /// "Automatic supervisory control of the configuration and behavior of multibody
    /// mechanisms", IEEE Trans. SMC 7(12), 1977), `dq = -k (I - J^+ J) grad H` with `H` the sum of
    /// squares of how far each joint is beyond its limits (each range shrunk by 1% at either
    /// end, so that the answer lands inside), each step followed by
    /// [`IkSolver::solve`] to remove the second-order drift off the target. `q` must reach the
    /// target on entry; `in_limits` moves revolute joints by whole turns into range and says
    /// whether every joint is inside. Stops once inside, when `H` stops falling, or after 200
    /// steps. Returns the remaining error of the last solve.
    pub fn centre(
        &mut self,
        chain: &Folded,
        target: &Frame,
        q: &mut [f64],
        s: &Settings,
        limits: &[Option<[f64; 2]>],
        in_limits: impl Fn(&mut [f64]) -> bool,
    ) -> Reached {
        let n = self.n;
        let w = s.weight;
        let mut r = self.solve(chain, target, q, s);
        // How far each joint is beyond its limits, shrunk by 1% of the range at either end so
        // that the answer lands inside, not on the boundary.
        let excess = |v: f64, l: &Option<[f64; 2]>| -> f64 {
            match l {
                Some([lo, hi]) => {
                    let m = 0.01 * (hi - lo);
                    (lo + m - v).max(0.0) - (v - hi + m).max(0.0)
                }
                None => 0.0,
            }
        };
        let h = |q: &[f64]| -> f64 {
            q.iter()
                .zip(limits)
                .map(|(v, l)| excess(*v, l).powi(2))
                .sum()
        };
        in_limits(q);
        let mut hq = h(q);
        let mut jac = nalgebra::DMatrix::<f64>::zeros(6, n);
        let mut backup = q.to_vec();
        for _ in 0..200 {
            if in_limits(q) {
                break;
            }
            chain.fk_jacobian(q, &mut self.lin, &mut self.ang);
            for k in 0..n {
                for a in 0..3 {
                    jac[(a, k)] = self.lin[k][a];
                    jac[(3 + a, k)] = self.ang[k][a] * w;
                }
            }
            let grad = nalgebra::DVector::from_iterator(
                n,
                q.iter().zip(limits).map(|(v, l)| -2.0 * excess(*v, l)),
            );
            let jjt = &jac * jac.transpose() + nalgebra::DMatrix::identity(6, 6) * 1e-9;
            let Some(chol) = jjt.cholesky() else { break };
            let projected = &grad - jac.transpose() * chol.solve(&(&jac * &grad));
            let largest = projected.amax();
            if largest < 1e-12 {
                break;
            }
            // At most 0.05 rad (or 5 mm of a prismatic joint) per step.
            let step = 0.05 / largest;
            backup.copy_from_slice(q);
            for (v, d) in q.iter_mut().zip(projected.iter()) {
                *v -= step * d;
            }
            let rs = self.solve(chain, target, q, s);
            in_limits(q);
            let hn = h(q);
            if rs.position > s.tol_position.max(1e-6) || hn >= hq {
                q.copy_from_slice(&backup);
                break;
            }
            r = rs;
            hq = hn;
        }
        r
    }
}

/// Solve `a x = b` for a symmetric positive definite `n x n` matrix `a` (row-major, destroyed)
/// by [`crate::solve::cholesky`]. Returns false when `a` is not numerically positive definite.
/// Six joints, the usual arm, get the factorisation inlined with `n = 6` and the slices' lengths
/// known (the same operations in the same order, so the same bits, without the loop bounds).
fn cholesky_solve(a: &mut [f64], b: &[f64], x: &mut [f64], n: usize) -> bool {
    use crate::solve::cholesky::{factor, solve_factored};
    if let (Ok(a), Ok(b), Ok(x)) = (
        <&mut [f64; 36]>::try_from(&mut *a),
        <&[f64; 6]>::try_from(b),
        <&mut [f64; 6]>::try_from(&mut *x),
    ) {
        // Both inlined with the sizes known: unrolled, without bounds checks.
        if !factor(&mut a[..], 6) {
            return false;
        }
        solve_factored(&a[..], &b[..], &mut x[..], 6);
        return true;
    }
    if !factor(a, n) {
        return false;
    }
    solve_factored(a, b, x, n);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Twist;
    use crate::robot::Robot;
    use rand::{Rng, SeedableRng};

    fn robots() -> Vec<Robot> {
        ["puma560", "irb2000", "ur5"]
            .iter()
            .map(|n| {
                Robot::from_file(std::path::Path::new(&format!(
                    "{}/robots/{n}.toml",
                    env!("CARGO_MANIFEST_DIR")
                )))
                .unwrap()
            })
            .collect()
    }

    #[test]
    fn folded_fk_and_jacobian_match_the_chain() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for robot in robots() {
            let chain = robot.chain();
            let folded = Folded::new(&chain).unwrap();
            let n = chain.joints;
            let mut lin = vec![Vector3::zeros(); n];
            let mut ang = vec![Vector3::zeros(); n];
            let mut tw = vec![Twist::default(); n];
            for _ in 0..20 {
                let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
                let a = chain.joint_jacobian(&q, &mut tw);
                let b = folded.fk_jacobian(&q, &mut lin, &mut ang);
                assert!((a.p - b.p).norm() < 1e-9, "{}", robot.name);
                assert!((a.r - b.r).norm() < 1e-12);
                assert!((folded.fk(&q).p - a.p).norm() < 1e-9);
                for k in 0..n {
                    assert!((tw[k].lin - lin[k]).norm() < 1e-9);
                    assert!((tw[k].ang - ang[k]).norm() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn folded_matches_random_chains_with_prismatic_joints() {
        use crate::kinematics::{Element, Op};
        let ops = [Op::Tx, Op::Ty, Op::Tz, Op::Rx, Op::Ry, Op::Rz];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for _ in 0..200 {
            let mut els = Vec::new();
            let mut joints = 0;
            for _ in 0..rng.gen_range(3..25) {
                let op = ops[rng.gen_range(0..6)];
                let joint = rng.gen_bool(0.3).then(|| {
                    joints += 1;
                    joints - 1
                });
                let value = if op.is_rotation() {
                    rng.gen_range(-3.0..3.0)
                } else {
                    rng.gen_range(-800.0..800.0)
                };
                els.push(Element { op, value, joint });
            }
            let chain = Chain::new(els);
            let folded = Folded::new(&chain).unwrap();
            let n = chain.joints;
            let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
            let mut tw = vec![Twist::default(); n];
            let (mut lin, mut ang) = (vec![Vector3::zeros(); n], vec![Vector3::zeros(); n]);
            let a = chain.joint_jacobian(&q, &mut tw);
            let b = folded.fk_jacobian(&q, &mut lin, &mut ang);
            assert!((a.p - b.p).norm() < 1e-8 && (a.r - b.r).norm() < 1e-12);
            for k in 0..n {
                assert!((tw[k].lin - lin[k]).norm() < 1e-8);
                assert!((tw[k].ang - ang[k]).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for robot in robots() {
            let folded = Folded::new(&robot.chain()).unwrap();
            let n = folded.joints();
            let mut lin = vec![Vector3::zeros(); n];
            let mut ang = vec![Vector3::zeros(); n];
            for _ in 0..10 {
                let q: Vec<f64> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
                folded.fk_jacobian(&q, &mut lin, &mut ang);
                for k in 0..n {
                    let h = 1e-6;
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    qp[k] += h;
                    qm[k] -= h;
                    let (fp, fm) = (folded.fk(&qp), folded.fk(&qm));
                    let dp = (fp.p - fm.p) / (2.0 * h);
                    let dr = rotation_vector(&(fp.r * fm.r.transpose())) / (2.0 * h);
                    assert!((dp - lin[k]).norm() < 1e-5 * (1.0 + lin[k].norm()));
                    assert!((dr - ang[k]).norm() < 1e-7);
                }
            }
        }
    }

    #[test]
    fn solves_reachable_targets_from_nearby_starts() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for robot in robots() {
            let folded = Folded::new(&robot.chain()).unwrap();
            let n = folded.joints();
            let mut solver = IkSolver::new(n);
            for _ in 0..50 {
                let truth: Vec<f64> = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
                let target = folded.fk(&truth);
                let mut q: Vec<f64> = truth.iter().map(|v| v + rng.gen_range(-0.2..0.2)).collect();
                let r = solver.solve(&folded, &target, &mut q, &Settings::default());
                assert!(
                    r.position < 1e-8 && r.rotation < 1e-11,
                    "{} {r:?}",
                    robot.name
                );
                let f = folded.fk(&q);
                assert!((f.p - target.p).norm() < 1e-8);
            }
        }
    }

    #[test]
    fn cholesky_solves_and_refuses_indefinite() {
        let mut a = vec![4.0, 2.0, 2.0, 3.0];
        let mut x = vec![0.0; 2];
        assert!(cholesky_solve(&mut a, &[2.0, 1.0], &mut x, 2));
        // [4 2; 2 3] x = [2 1] -> x = [0.5, 0]
        assert!((x[0] - 0.5).abs() < 1e-15 && x[1].abs() < 1e-15);
        let mut b = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_solve(&mut b, &[1.0, 1.0], &mut x, 2));
    }
}
