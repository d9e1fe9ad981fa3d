//! Compensation against a known true robot: the simulated robot moved with the output arrives.

use super::*;
use crate::kinematics::ik;
use crate::robot::Robot;
use rand::Rng;

fn load(name: &str) -> Robot {
    Robot::from_file(std::path::Path::new(&format!(
        "{}/robots/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    )))
    .unwrap()
}

/// The robot with seeded errors on its identification set (0.5 mm, 0.05 deg scale), base
/// included, tool orientation left alone.
fn with_errors(robot: &Robot, seed: u64) -> Robot {
    with_errors_scaled(robot, seed, 1.0)
}

fn with_errors_scaled(robot: &Robot, seed: u64, scale: f64) -> Robot {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let set = crate::params::select(robot, None, "test").unwrap();
    let errs: Vec<(String, f64)> = set
        .params
        .iter()
        .filter(|p| !matches!(p.name.as_str(), "tool.rx" | "tool.ry" | "tool.rz"))
        .map(|p| {
            let s = match p.quantity {
                crate::units::Quantity::Length => 0.5,
                crate::units::Quantity::Angle => 0.05,
            };
            (p.name.clone(), scale * rng.gen_range(-s..s))
        })
        .collect();
    robot
        .with_errors(errs.iter().map(|(n, e)| (n.as_str(), *e)))
        .unwrap()
}

/// Reachable targets: the true robot's poses at configurations well inside the limits.
fn targets(truth: &Robot, count: usize, seed: u64) -> Vec<(Frame, Vec<f64>)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let chain = truth.chain();
    let limits = truth.limits_internal();
    let folded = Folded::new(&chain).unwrap();
    let mut out = Vec::new();
    while out.len() < count {
        let q: Vec<f64> = limits
            .iter()
            .map(|l| {
                let [lo, hi] = l.unwrap();
                let m = 0.5 * (lo + hi);
                let h = 0.35 * (hi - lo).min(4.0);
                rng.gen_range(m - h..m + h)
            })
            .collect();
        // Away from singularities and the workspace boundary, where a robot with errors may
        // genuinely not reach what the nominal one does.
        if conditioning(&folded, &q) > 30.0 {
            out.push((chain.fk(&q), q));
        }
    }
    out
}

/// Smallest singular value of the joint Jacobian, orientation rows in mm (500 mm per rad).
fn conditioning(chain: &Folded, q: &[f64]) -> f64 {
    let n = q.len();
    let mut lin = vec![nalgebra::Vector3::zeros(); n];
    let mut ang = vec![nalgebra::Vector3::zeros(); n];
    chain.fk_jacobian(q, &mut lin, &mut ang);
    let mut j = nalgebra::DMatrix::zeros(6, n);
    for k in 0..n {
        for a in 0..3 {
            j[(a, k)] = lin[k][a];
            j[(3 + a, k)] = ang[k][a] * 500.0;
        }
    }
    j.singular_values().min()
}

fn dist(a: &Frame, b: &Frame) -> (f64, f64) {
    let (dp, dr) = folded::pose_error(a, b);
    (dp.norm(), dr.norm())
}

#[test]
fn fast_number_format_is_fmt_num() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let mut s = String::new();
    for _ in 0..20000 {
        let e: i32 = rng.gen_range(-12..18);
        let v: f64 = rng.gen_range(-1.0..1.0) * 10f64.powi(e);
        for v in [
            v,
            v.round(),
            (v * 1000.0).round() / 1000.0,
            -0.0,
            1e-7,
            999.99999999999999,
        ] {
            s.clear();
            stream::push_num(&mut s, v);
            assert_eq!(s, crate::io::fmt_num(v), "{v}");
        }
    }
}

#[test]
fn joint_compensation_brings_the_true_robot_to_the_target() {
    for name in ["irb2000", "puma560", "ur5"] {
        let nominal = load(name);
        let truth = with_errors(&nominal, 11);
        let tc = truth.chain();
        let nc = nominal.chain();
        let mut comp = Compensator::new(&truth, &nominal, Method::Joint, None);
        let mut before = 0.0f64;
        let mut worst = 0.0f64;
        let mut prev: Option<Vec<f64>> = None;
        for (target, q_true) in targets(&truth, 40, 5) {
            // Start from the nominal inverse kinematics, as a controller would.
            let qn = ik::solve(&nc, &target, &q_true, ik::Target::Pose, &Default::default()).q;
            before = before.max((nc.fk(&qn).p - tc.fk(&qn).p).norm());
            let o = comp.compensate(Goal::Pose {
                target,
                start: Some(&qn),
            });
            assert_eq!(o.status, Status::Ok, "{name}");
            let (p, r) = dist(&tc.fk(comp.joints()), &target);
            assert!(p < 1e-8 && r < 1e-10, "{name}: {p} {r}");
            assert!(o.residual < 1e-8 && (o.residual - p).abs() < 1e-8);
            worst = worst.max(p);
            prev = Some(comp.joints().to_vec());
        }
        assert!(prev.is_some());
        assert!(
            before > 0.5,
            "{name}: errors of {before} mm are too small to test"
        );
    }
}

/// Point `i` of `n` on a smooth six-joint path through the IRB2000's workspace (rad).
fn smooth_path(i: usize, n: usize) -> [f64; 6] {
    let t = i as f64 / (n - 1) as f64;
    [
        -0.8 + 1.6 * t,
        0.2 + 0.3 * (3.0 * t).sin(),
        -0.3 + 0.4 * t,
        0.5 * (2.0 * t).cos(),
        0.6 + 0.2 * t,
        -1.0 + 2.0 * t,
    ]
}

#[test]
fn rows_without_joints_keep_the_configuration_along_a_path() {
    let nominal = load("irb2000");
    let truth = with_errors(&nominal, 12);
    let tc = truth.chain();
    // A smooth joint path; its true poses are the targets, given without joints.
    let path: Vec<Vec<f64>> = (0..200).map(|i| smooth_path(i, 200).to_vec()).collect();
    let mut comp = Compensator::new(&truth, &nominal, Method::Joint, Some(path[0].clone()));
    for q in &path {
        let o = comp.compensate(Goal::Pose {
            target: tc.fk(q),
            start: None,
        });
        assert_eq!(o.status, Status::Ok);
        // The same configuration: the joints found are the path's own.
        for (a, b) in comp.joints().iter().zip(q) {
            assert!((a - b).abs() < 1e-8, "{a} vs {b}");
        }
    }
}

/// Exact pose redefinition with and without [`Compensator::near_solve`] (the calibrated solve
/// straight from the start instead of from the nominal solve's answer) on `goals`: the same
/// statuses and configurations, joints within 1e-9 rad and commands within 1e-6 mm; returns
/// the joints of each row with the near solves.
fn exact_both_ways(cal: &Robot, nom: &Robot, goals: &[(Frame, Option<Vec<f64>>)]) -> Vec<Vec<f64>> {
    let method = Method::Pose(Redefinition::Exact);
    let mut fast = Compensator::new(cal, nom, method, None);
    let mut long = Compensator::new(cal, nom, method, None);
    long.near_solves = false;
    let mut joints = Vec::new();
    for (k, (target, start)) in goals.iter().enumerate() {
        let goal = Goal::Pose {
            target: *target,
            start: start.as_deref(),
        };
        let (a, b) = (fast.compensate(goal), long.compensate(goal));
        assert_eq!(a.status, b.status, "row {k}");
        for (x, y) in fast.joints().iter().zip(long.joints()) {
            assert!(
                (x - y).abs() < 1e-9,
                "row {k}: {:?} vs {:?}",
                fast.joints(),
                long.joints()
            );
        }
        assert!((a.command.p - b.command.p).norm() < 1e-6, "row {k}");
        assert!((a.command.r - b.command.r).norm() < 1e-9, "row {k}");
        assert!(a.residual <= REACHED_POSITION && a.residual_angle <= REACHED_ROTATION);
        joints.push(fast.joints().to_vec());
    }
    joints
}

#[test]
fn exact_pose_redefinition_straight_from_the_start_keeps_the_long_way_answer() {
    let nominal = load("irb2000");
    let truth = with_errors(&nominal, 14);
    let tc = truth.chain();
    // A smooth path without joints: every row but the first is solved straight from the row
    // before, and its joints are the joint compensation's to the bit (the same solve).
    let path: Vec<(Frame, Option<Vec<f64>>)> = (0..200)
        .map(|i| (tc.fk(&smooth_path(i, 200)), None))
        .collect();
    let exact = exact_both_ways(&truth, &nominal, &path);
    let mut joint = Compensator::new(&truth, &nominal, Method::Joint, None);
    joint.compensate(Goal::Pose {
        target: path[0].0,
        start: Some(&exact[0]),
    });
    for (k, ((target, _), q)) in path.iter().zip(&exact).enumerate().skip(1) {
        joint.compensate(Goal::Pose {
            target: *target,
            start: None,
        });
        assert_eq!(joint.joints(), &q[..], "row {k}");
    }
    // Far jumps between random targets (the long way's configuration choice), and rows with
    // start joints a few degrees off, on three arms.
    for (name, seed) in [("irb2000", 15), ("puma560", 16), ("ur5", 17)] {
        let nominal = load(name);
        let truth = with_errors(&nominal, seed);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let goals: Vec<(Frame, Option<Vec<f64>>)> = targets(&truth, 40, seed)
            .into_iter()
            .map(|(target, q)| {
                let start = rng.gen_bool(0.5).then(|| {
                    q.iter()
                        .map(|v| v + rng.gen_range(-0.05..0.05))
                        .collect::<Vec<f64>>()
                });
                (target, start)
            })
            .collect();
        exact_both_ways(&truth, &nominal, &goals);
    }
}

#[test]
fn first_row_search_finds_the_solution_nearest_zero_and_far_rows_are_tracked() {
    let nominal = load("irb2000");
    let truth = with_errors(&nominal, 13);
    let tc = truth.chain();
    let q = vec![0.1, 0.2, -0.1, 0.3, 0.5, 0.2];
    let mut comp = Compensator::new(&truth, &nominal, Method::Joint, None);
    let o = comp.compensate(Goal::Pose {
        target: tc.fk(&q),
        start: None,
    });
    assert_eq!(o.status, Status::Ok);
    for (a, b) in comp.joints().iter().zip(&q) {
        assert!((a - b).abs() < 1e-6, "{:?}", comp.joints());
    }
    // A far jump in the same configuration is followed by continuation.
    let q2 = vec![1.2, -0.5, 0.6, -1.0, 1.1, 2.0];
    let o = comp.compensate(Goal::Pose {
        target: tc.fk(&q2),
        start: None,
    });
    assert_eq!(o.status, Status::Ok);
    for (a, b) in comp.joints().iter().zip(&q2) {
        assert!((a - b).abs() < 1e-6, "{:?}", comp.joints());
    }
}

#[test]
fn unreachable_and_beyond_limits_are_reported_not_clamped() {
    let nominal = load("irb2000");
    let mut comp = Compensator::new(&nominal, &nominal, Method::Joint, None);
    let far = Frame::from_pose([5000.0, 0.0, 1000.0], [0.0, 0.0, 0.0]);
    let o = comp.compensate(Goal::Pose {
        target: far,
        start: None,
    });
    assert_eq!(o.status, Status::Unreachable);
    assert!(o.residual > 1000.0);
    // Joint 3 beyond its limit (65 deg): reachable, reported beyond limits, not clamped.
    let q = vec![0.1, 0.2, 80f64.to_radians(), 0.3, 0.5, 0.2];
    let o = comp.compensate(Goal::Pose {
        target: nominal.chain().fk(&q),
        start: Some(&q),
    });
    assert_eq!(o.status, Status::BeyondLimits);
    assert!((comp.joints()[2] - q[2]).abs() < 1e-9);
    // A revolute joint a whole turn out of range is the same pose within range.
    let mut q6 = vec![0.1, 0.2, -0.1, 0.3, 0.5, 0.2];
    q6[0] += std::f64::consts::TAU;
    let o = comp.compensate(Goal::Pose {
        target: nominal.chain().fk(&q6),
        start: Some(&q6),
    });
    assert_eq!(o.status, Status::Ok);
    assert!((comp.joints()[0] - 0.1).abs() < 1e-9);
}

#[test]
fn joint_programs_are_placed_at_the_calibrated_base() {
    let mut nominal = load("puma560");
    nominal.base = [100.0, -50.0, 20.0, 0.0, 0.0, 30.0];
    let truth = with_errors(&nominal, 14);
    let tc = truth.chain();
    let nc = nominal.chain();
    let bn = nominal.base_frame();
    let bt = truth.base_frame();
    let mut comp = Compensator::new(&truth, &nominal, Method::Joint, None);
    for (_, q) in targets(&nominal, 20, 6) {
        let o = comp.compensate(Goal::Program(&q));
        assert_eq!(o.status, Status::Ok);
        // Relative to its own base, the true robot is where the nominal one believed it was.
        let want = bn.inverse().compose(&nc.fk(&q));
        let got = bt.inverse().compose(&tc.fk(comp.joints()));
        let (p, r) = dist(&got, &want);
        assert!(p < 1e-8 && r < 1e-10, "{p} {r}");
    }
}

/// The controller: its nominal inverse kinematics of the command (foundation solver, started
/// from its joints for the uncompensated target), then where the true robot goes.
fn controller_arrives(nominal: &Robot, truth: &Robot, command: &Frame, start: &[f64]) -> Frame {
    let r = ik::solve(
        &nominal.chain(),
        command,
        start,
        ik::Target::Pose,
        &Default::default(),
    );
    assert!(r.position_error < 1e-8, "{r:?}");
    truth.chain().fk(&r.q)
}

/// Largest arrival error of the true robot over held-out targets, for pose redefinition of the
/// given form: the controller's own inverse kinematics of each command, then the true robot.
fn pose_loop(name: &str, form: Redefinition, scale: f64) -> (f64, f64) {
    let mut nominal = load(name);
    nominal.base = [10.0, 20.0, -5.0, 0.0, 0.0, 0.0];
    let truth = with_errors_scaled(&nominal, 21, scale);
    let to_nom = nominal.base_frame().compose(&truth.base_frame().inverse());
    let mut worst = 0.0f64;
    let mut naive = 0.0f64;
    let mut comp = Compensator::new(&truth, &nominal, Method::Pose(form), None);
    for (target, q_true) in targets(&truth, 30, 7) {
        let o = comp.compensate(Goal::Pose {
            target,
            start: Some(&q_true),
        });
        assert_eq!(o.status, Status::Ok);
        let t_nom = to_nom.compose(&target);
        let qn = ik::solve(
            &nominal.chain(),
            &t_nom,
            &q_true,
            ik::Target::Pose,
            &Default::default(),
        )
        .q;
        let arrived = controller_arrives(&nominal, &truth, &o.command, &qn);
        let (p, _) = dist(&arrived, &target);
        assert!((p - o.residual).abs() < 1e-7, "{p} vs {}", o.residual);
        worst = worst.max(p);
        naive = naive.max(dist(&truth.chain().fk(&qn), &target).0);
    }
    (worst, naive)
}

#[test]
fn pose_redefinition_closes_the_loop_through_the_nominal_controller() {
    for name in ["irb2000", "puma560"] {
        let (exact, naive) = pose_loop(name, Redefinition::Exact, 1.0);
        let (linear, _) = pose_loop(name, Redefinition::Linear, 1.0);
        let (linear_half, naive_half) = pose_loop(name, Redefinition::Linear, 0.5);
        eprintln!("{name}: exact {exact:e} mm, linear {linear:e} mm (half errors {linear_half:e}), uncompensated {naive} mm ({naive_half})");
        assert!(exact < 1e-8, "{name} exact: {exact}");
        assert!(naive > 0.5, "{name}: {naive}");
        // The paper's one step leaves a second-order residual: small, and a quarter of it when the
        // errors are halved.
        assert!(linear < 0.05 && linear > exact, "{name} linear: {linear}");
        let ratio = linear_half / linear;
        assert!((0.15..0.35).contains(&ratio), "{name}: ratio {ratio}");
    }
}

/// The Panda (7 joints, metres and radians) with errors of up to 0.5 mm and 0.06 deg on every
/// parameter of its default set, tool orientation left alone.
fn panda_with_errors(seed: u64) -> (Robot, Robot) {
    let nominal = load("franka_panda");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let set = crate::params::select(&nominal, None, "test").unwrap();
    let errs: Vec<(String, f64)> = set
        .params
        .iter()
        .filter(|p| !p.name.starts_with("tool.r"))
        .map(|p| {
            let s = match p.quantity {
                crate::units::Quantity::Length => 0.0005,
                crate::units::Quantity::Angle => 0.001,
            };
            (p.name.clone(), rng.gen_range(-s..s))
        })
        .collect();
    let truth = nominal
        .with_errors(errs.iter().map(|(n, e)| (n.as_str(), *e)))
        .unwrap();
    (nominal, truth)
}

#[test]
fn a_redundant_arm_moves_along_its_self_motion_into_the_limits() {
    let (nominal, truth) = panda_with_errors(31);
    let tc = truth.chain();
    let folded = Folded::new(&tc).unwrap();
    let limits = truth.limits_internal();
    let revolute = vec![true; 7];
    let mut solver = folded::IkSolver::new(7);
    let mut comp = Compensator::new(&truth, &nominal, Method::Joint, None);
    let (mut tested, mut repaired) = (0, 0);
    for (i, (target, q_true)) in targets(&truth, 70, 8).into_iter().enumerate() {
        // A start 0.6 rad beyond a joint limit from which the plain solver reaches the target
        // outside the limits: the case self-motion must repair.
        let mut start = q_true.clone();
        let j = i % 7;
        let [lo, hi] = limits[j].unwrap();
        start[j] = if q_true[j] - lo < hi - q_true[j] {
            lo - 0.6
        } else {
            hi + 0.6
        };
        let mut plain = start.clone();
        let r = solver.solve(&folded, &target, &mut plain, &folded::Settings::default());
        if !reached(&r) || wrap_into(&limits, &revolute, &mut plain) {
            continue;
        }
        tested += 1;
        let o = comp.compensate(Goal::Pose {
            target,
            start: Some(&start),
        });
        assert_eq!(o.status, Status::Ok, "joint {j}: {:?}", comp.joints());
        // Self-motion from the start where that suffices, else a fresh search.
        let mut alone = plain.clone();
        let rc = solver.centre(
            &folded,
            &target,
            &mut alone,
            &folded::Settings::default(),
            &limits,
            |v| wrap_into(&limits, &revolute, v),
        );
        assert!(rc.position < 1e-6 && rc.rotation < 1e-9, "{rc:?}");
        repaired += usize::from(wrap_into(&limits, &revolute, &mut alone));
        let q = comp.joints().to_vec();
        for (k, v) in q.iter().enumerate() {
            let [lo, hi] = limits[k].unwrap();
            assert!(*v >= lo && *v <= hi, "joint {k} = {v} outside [{lo}, {hi}]");
        }
        let (p, r) = dist(&tc.fk(&q), &target);
        assert!(p < 1e-8 && r < 1e-10, "{p} {r}");
    }
    assert!(tested >= 10, "only {tested} starts left the limits");
    // Self-motion stays in one branch of the solutions; a start whose plain solution lies in
    // another branch (several joints far out) needs the fresh search, which the Compensator
    // falls back on. Both kinds occur here (6 of 24 repaired by self-motion alone).
    assert!(
        repaired >= 3 && repaired < tested,
        "self-motion alone brought {repaired} of {tested} into the limits"
    );
}

#[test]
fn pose_redefinition_closes_the_loop_on_a_redundant_arm() {
    // For a 7-axis arm the controller's inverse kinematics of FK_nominal(q*) need not return q*:
    // the exact form iterates the fixed point through it.
    let (nominal, truth) = panda_with_errors(32);
    let (tc, nc) = (truth.chain(), nominal.chain());
    let mut comp = Compensator::new(&truth, &nominal, Method::Pose(Redefinition::Exact), None);
    let mut naive = 0.0f64;
    for (target, q_true) in targets(&truth, 30, 9) {
        let o = comp.compensate(Goal::Pose {
            target,
            start: Some(&q_true),
        });
        assert_eq!(o.status, Status::Ok);
        assert!(o.residual < 1e-6, "{}", o.residual);
        // The controller's joints reach the command under the nominal model, and the true robot
        // at those joints reaches the target.
        let q = comp.joints();
        let (pc, rc) = dist(&nc.fk(q), &o.command);
        assert!(pc < 1e-6 && rc < 1e-9, "{pc} {rc}");
        let (p, r) = dist(&tc.fk(q), &target);
        assert!(p < 1e-6 && r < 1e-9, "{p} {r}");
        naive = naive.max(dist(&tc.fk(&q_true), &nc.fk(&q_true)).0);
    }
    assert!(naive > 0.5, "errors of {naive} mm are too small to test");
}

/// A 4-axis SCARA (two parallel revolute joints, a prismatic quill, a wrist roll).
const SCARA: &str = r#"
name = "SCARA"
[units]
length = "mm"
angle = "deg"
[tool]
xyz = [0.0, 0.0, 50.0]
[[joint]]
a = 350.0
d = 400.0
alpha = 0.0
limits = [-160, 160]
[[joint]]
a = 300.0
d = 0.0
alpha = 180.0
limits = [-150, 150]
[[joint]]
type = "prismatic"
a = 0.0
d = 0.0
alpha = 0.0
limits = [0, 300]
[[joint]]
a = 0.0
d = 0.0
alpha = 0.0
limits = [-360, 360]
"#;

#[test]
fn an_arm_of_four_joints_reaches_the_position_and_the_nearest_orientation() {
    // The true SCARA's axes are tilted by its errors, so it cannot hold the tool vertical as the
    // targets (from the nominal model) ask: the position is reached exactly, the rotation about
    // the tool axis too, and only the tilt the arm cannot remove is left.
    let nominal = Robot::from_toml_str(SCARA, "scara.toml").unwrap();
    let truth = nominal
        .with_errors([
            ("alpha1", 0.05),
            ("alpha2", -0.04),
            ("a1", 0.3),
            ("theta2", 0.1),
            ("d1", -0.2),
        ])
        .unwrap();
    let (tc, nc) = (truth.chain(), nominal.chain());
    for method in [Method::Joint, Method::Pose(Redefinition::Exact)] {
        let mut comp = Compensator::new(&truth, &nominal, method, None);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(40);
        for _ in 0..40 {
            let q: Vec<f64> = [(-2.5, 2.5), (-2.3, 2.3), (20.0, 280.0), (-3.0, 3.0)]
                .iter()
                .map(|(lo, hi)| rng.gen_range(*lo..*hi))
                .collect();
            let target = nc.fk(&q);
            let o = comp.compensate(Goal::Pose {
                target,
                start: None,
            });
            assert_eq!(o.status, Status::Ok, "{method:?} {o:?}");
            assert!(o.residual < 1e-6, "{}", o.residual);
            let got = tc.fk(comp.joints());
            assert!((got.p - target.p).norm() < 1e-6);
            // What is left is tilt: no rotation about the tool axis, and about the size of the
            // axis errors (0.05 deg = 8.7e-4 rad).
            let (_, dr) = folded::pose_error(&got, &target);
            let about_axis = dr.dot(&got.r.column(2).into_owned());
            assert!(about_axis.abs() < 1e-9, "{about_axis}");
            assert!(
                o.residual_angle > 1e-5 && o.residual_angle < 3e-3,
                "{}",
                o.residual_angle
            );
        }
    }
}

#[test]
fn a_redundant_arm_without_start_joints_stays_within_its_limits() {
    // Poses from anywhere in the Panda's joint ranges, given without joints: every row is found
    // within the limits (self-motion from the solutions a fresh search lands outside them).
    let (nominal, truth) = panda_with_errors(33);
    let tc = truth.chain();
    let limits = truth.limits_internal();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(34);
    let qs = crate::simulate::random_configurations(&truth, 150, &mut rng);
    let mut comp = Compensator::new(&truth, &nominal, Method::Joint, None);
    let mut ok = 0;
    for q in &qs {
        let o = comp.compensate(Goal::Pose {
            target: tc.fk(q),
            start: None,
        });
        if o.status == Status::Ok {
            ok += 1;
            for (k, v) in comp.joints().iter().enumerate() {
                let [lo, hi] = limits[k].unwrap();
                assert!(*v >= lo && *v <= hi, "joint {k} = {v}");
            }
        }
    }
    assert_eq!(ok, qs.len());
}

/// The IRB 2000 of tests/data and its nominal robot; a 1,300-row path of poses (three blocks of
/// the stream), with start joints when `joints` (then each block is split between threads; without
/// them every row is tracked from the one before), and row `bad` (1-based data row) broken when
/// given.
fn block_case(joints: bool, bad: Option<usize>) -> (Robot, Robot, String) {
    let dir = env!("CARGO_MANIFEST_DIR");
    let cal = Robot::from_file(std::path::Path::new(&format!(
        "{dir}/tests/data/compensate_irb2000_calibrated.toml"
    )))
    .unwrap();
    let nom = load("irb2000");
    let chain = cal.chain();
    let mut s = String::from("id,x,y,z,rx,ry,rz");
    s.push_str(if joints { ",q1,q2,q3,q4,q5,q6\n" } else { "\n" });
    for i in 0..1300 {
        let t = i as f64 / 1300.0 * std::f64::consts::TAU * 3.0;
        let q = [
            0.6 * t.sin(),
            0.3 + 0.2 * (1.3 * t).cos(),
            -0.2 + 0.3 * (0.7 * t).sin(),
            0.5 * (0.9 * t).cos(),
            0.7 + 0.3 * (1.1 * t).sin(),
            0.8 * (0.5 * t).cos(),
        ];
        let p = chain.fk(&q).to_pose();
        s.push_str(&format!("p{i}"));
        for (k, v) in p.iter().enumerate() {
            let v = if k < 3 {
                cal.units.len_out(*v)
            } else {
                cal.units.ang_out(*v)
            };
            s.push(',');
            s.push_str(&crate::io::fmt_num(v));
        }
        for v in cal.joints_out(&q).into_iter().filter(|_| joints) {
            s.push(',');
            s.push_str(&crate::io::fmt_num((v * 10.0).round() / 10.0));
        }
        if bad == Some(i + 1) {
            s.push('x');
        }
        s.push('\n');
    }
    (cal, nom, s)
}

#[test]
fn the_stream_in_blocks_on_two_threads_writes_what_row_by_row_compensation_writes() {
    for (joints, method) in [
        (true, Method::Joint),
        (false, Method::Joint),
        (true, Method::Pose(Redefinition::Exact)),
        (false, Method::Pose(Redefinition::Exact)),
    ] {
        let (cal, nom, text) = block_case(joints, None);
        let mut comp = Compensator::new(&cal, &nom, method, None);
        let mut reader = stream::TargetReader::new(text.as_bytes(), "t.csv", &cal).unwrap();
        let mut blocks = Vec::new();
        let summary = reader.run(&cal, &mut comp, &mut blocks, "out").unwrap();
        // The reference: one row at a time on this thread (the table path).
        let table =
            crate::io::csvlog::parse_table(&text, "t.csv", &stream::table_spec(&cal)).unwrap();
        let mut one = Compensator::new(&cal, &nom, method, None);
        let mut rows = Vec::new();
        let expected = stream::run_table(&table, &cal, &mut one, None, &mut rows, "out").unwrap();
        assert_eq!(summary.rows, 1300);
        assert_eq!(summary, expected, "{method:?}");
        assert_eq!(
            String::from_utf8(blocks).unwrap(),
            String::from_utf8(rows).unwrap(),
            "{method:?}"
        );
        assert_eq!(comp.joints(), one.joints());
    }
}

#[test]
fn a_bad_row_in_a_later_block_stops_the_stream_after_the_rows_before_it() {
    let (cal, nom, text) = block_case(true, Some(1100));
    let mut comp = Compensator::new(&cal, &nom, Method::Joint, None);
    let mut reader = stream::TargetReader::new(text.as_bytes(), "t.csv", &cal).unwrap();
    let mut out = Vec::new();
    let err = reader.run(&cal, &mut comp, &mut out, "out").unwrap_err();
    assert!(err.to_string().contains("t.csv:1101"), "{err}");
    assert!(err.to_string().contains("q6"), "{err}");
    // The rows before the bad one, as a stream of those rows alone writes them.
    let good: String = text.lines().take(1100).map(|l| format!("{l}\n")).collect();
    let mut comp = Compensator::new(&cal, &nom, Method::Joint, None);
    let mut reader = stream::TargetReader::new(good.as_bytes(), "t.csv", &cal).unwrap();
    let mut expected = Vec::new();
    reader.run(&cal, &mut comp, &mut expected, "out").unwrap();
    assert_eq!(out, expected);
}
