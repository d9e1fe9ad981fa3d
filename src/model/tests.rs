//! Analytic Jacobians of every term family against central differences, and recovery of terms
//! from simulated measurements.

use super::*;
use crate::measure::Measurements;
use crate::measure::{Points, Poses};
use crate::params::ParamSet;
use crate::solve::{identifiability, lm, Problem};
use rand::{Rng, SeedableRng};

fn ur5() -> Robot {
    Robot::from_file(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/robots/ur5-gts3800.toml"
    )))
    .unwrap()
}

fn configs(n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| (0..6).map(|_| rng.gen_range(-2.5..2.5)).collect())
        .collect()
}

fn full_model(robot: &Robot, q: &[Vec<f64>]) -> ErrorModel {
    let spec =
        ModelSpec::parse("geometric+compliance+tilt+harmonics:1,3@1-6+spline:20@1-6").unwrap();
    let ranges = joint_ranges(6, q.len(), |i| q[i].clone());
    ErrorModel::build(robot, &spec, &ranges).unwrap()
}

/// The complete parameter set: every chain element and every coefficient.
fn everything(robot: &Robot, model: &ErrorModel) -> ParamSet {
    let (_, mut params) = robot.compile();
    params.extend(model.params());
    ParamSet { params }
}

fn check_jacobian(data: &Measurements, robot: &Robot, model: &ErrorModel) {
    let chain = robot.chain();
    let set = everything(robot, model);
    let p = ModelProblem::new(&chain, model, &set, data, 700.0, 50.0);
    let n = p.dim();
    // At the measured model (zero residual), where the rotation-vector residual's derivative is
    // the world-frame rotation rate exactly.
    let x = vec![0.0; n];
    let blocks = p.blocks();
    let (jac, _) = crate::solve::stacked(&p, &x, None);
    for k in 0..n {
        let h = 1e-6;
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[k] += h;
        xm[k] -= h;
        let (_, rp) = crate::solve::stacked(&p, &xp, None);
        let (_, rm) = crate::solve::stacked(&p, &xm, None);
        let fd = (rp - rm) / (2.0 * h);
        let col = jac.column(k);
        let scale = 1.0 + col.norm();
        assert!(
            (&fd - col).norm() <= 1e-6 * scale,
            "{}: analytic {} vs central {} ({blocks} blocks)",
            set.params[k].name,
            col.rows(0, 6).transpose(),
            fd.rows(0, 6).transpose()
        );
    }
}

#[test]
fn term_jacobians_match_central_differences() {
    let robot = ur5();
    let q = configs(40, 1);
    let mut model = full_model(&robot, &q);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    for c in model.coef.iter_mut() {
        *c = rng.gen_range(-1e-3..1e-3);
    }
    let kin = Kinematics {
        chain: robot.chain(),
        model: Some(model.clone()),
    };
    let mut pts = Points::new(6);
    let mut poses = Poses::new(6);
    for qi in &q {
        let f = kin.fk(qi);
        pts.push(qi, f.p);
        poses.push(qi, f.p, f.r);
    }
    check_jacobian(&Measurements::Points(pts), &robot, &model);
    check_jacobian(&Measurements::Poses(poses), &robot, &model);
}

#[test]
fn compliance_torque_matches_a_hand_computation() {
    // A horizontal two-link planar arm about vertical-plane axes: joint 2 at the end of a 400 mm
    // link carries a unit mass at the tool, 300 mm further out along x.
    let text = r#"
name = "planar"
[units]
length = "mm"
angle = "deg"
[[joint]]
convention = "dh"
alpha = 90.0
a = 400.0
d = 0.0
[[joint]]
convention = "dh"
a = 300.0
d = 0.0
alpha = 0.0
"#;
    let robot = Robot::from_toml_str(text, "planar.toml").unwrap();
    let spec = ModelSpec::parse("compliance").unwrap();
    let model = ErrorModel::build(&robot, &spec, &[[0.0, 0.0]; 2]).unwrap();
    let names: Vec<&str> = model.terms.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["c1.m1", "c1.m2", "c1.tool", "c2.m2", "c2.tool"]);
    let mut b = Vec::new();
    model.basis(&[0.0, 0.0], &mut b);
    // Joint 1 axis is z (vertical): no gravity torque about it.
    for &(i, v) in &b[..3] {
        assert!(v.abs() < 1e-12, "{}: {v}", model.terms[i].name);
    }
    // Joint 2 axis is horizontal (-y after alpha1 = 90 deg); the tool 0.3 m out along x:
    // |tau| = 0.3 m * 9.80665 N, sign from z2 . (r x F) with z2 = -y, r = 0.3 x, F = -g z.
    let (_, tool) = b[4];
    let expect = Vector3::new(0.0, -1.0, 0.0)
        .dot(&(Vector3::new(0.3, 0.0, 0.0).cross(&Vector3::new(0.0, 0.0, -compliance::G0))));
    assert!((tool - expect).abs() < 1e-9, "{tool} vs {expect}");
    assert!(expect.abs() > 2.9);
}

/// Simulate points of `robot` with `truth` coefficients and refit them from zero.
fn recover(spec: &str, noise: f64) -> (Vec<f64>, Vec<f64>, Vec<String>, Vec<f64>) {
    let robot = ur5();
    let q = configs(600, 7);
    let ranges = joint_ranges(6, q.len(), |i| q[i].clone());
    let model0 = ErrorModel::build(&robot, &ModelSpec::parse(spec).unwrap(), &ranges).unwrap();
    let chain = robot.chain();
    // Which coefficients these configurations identify: the truth has only those (an
    // unidentifiable one is a combination of the others, so it cannot be told apart).
    let set = ParamSet {
        params: model0.params(),
    };
    let probe = Measurements::Points({
        let mut p = Points::new(6);
        for qi in &q {
            p.push(qi, chain.fk(qi).p);
        }
        p
    });
    let p = ModelProblem::new(&chain, &model0, &set, &probe, 1.0, 0.0);
    let a = identifiability::analyse_problem(&p, &vec![0.0; set.len()], &set.params, 1e-6);
    let keep = set.subset(&a.identifiable);
    let mut truth = model0.clone();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for p in &keep.params {
        truth.coef[p.element] = if truth.terms[p.element].map {
            rng.gen_range(-3e-4..3e-4)
        } else {
            rng.gen_range(-2e-5..2e-5)
        };
    }
    let kin = Kinematics {
        chain: chain.clone(),
        model: Some(truth.clone()),
    };
    let normal = rand_distr::Normal::new(0.0, noise.max(1e-300)).unwrap();
    let mut pts = Points::new(6);
    for qi in &q {
        let mut p = kin.fk(qi).p;
        if noise > 0.0 {
            for a in 0..3 {
                p[a] += rng.sample(normal);
            }
        }
        pts.push(qi, p);
    }
    let data = Measurements::Points(pts);
    let p = ModelProblem::new(&chain, &model0, &keep, &data, 1.0, 0.0);
    let sol = lm::solve(&p, &vec![0.0; keep.len()], &lm::LmOptions::default()).unwrap();
    let inv = lm::inverse_normal(&sol.normal).unwrap();
    let sigma2 = noise * noise;
    let std: Vec<f64> = (0..keep.len())
        .map(|k| (sigma2 * inv[(k, k)]).sqrt())
        .collect();
    let want: Vec<f64> = keep.params.iter().map(|p| truth.coef[p.element]).collect();
    (sol.x, want, keep.names(), std)
}

#[test]
fn noise_free_terms_are_recovered() {
    for spec in [
        "compliance",
        "harmonics:1,2,7@1-6",
        "spline:15@2-4",
        "compliance@2-3+harmonics:2@2+spline:30@1-5",
        "tilt@2-3",
        "compliance+tilt@2-4",
    ] {
        let (got, want, names, _) = recover(spec, 0.0);
        assert!(!names.is_empty());
        for ((g, w), n) in got.iter().zip(&want).zip(&names) {
            assert!(
                (g - w).abs() <= 1e-6 * (1.0 + w.abs()) && (g - w).abs() < 1e-9,
                "{spec} {n}: {g} vs {w}"
            );
        }
    }
}

#[test]
fn noisy_terms_are_recovered_within_a_few_std() {
    let (got, want, names, std) = recover("compliance@2-3+harmonics:1,3@2-3", 0.01);
    for k in 0..got.len() {
        let z = (got[k] - want[k]) / std[k];
        assert!(
            z.abs() < 5.0,
            "{}: {} vs {} (std {})",
            names[k],
            got[k],
            want[k],
            std[k]
        );
    }
}

#[test]
fn known_masses_give_one_compliance_per_joint_the_weighted_sum_of_the_lumped_ones() {
    let lumped = ur5();
    let mut text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/robots/ur5-gts3800.toml"
    ))
    .unwrap();
    // Masses at the link origins (com zero) and a payload at the tool point.
    let kg = [3.7, 8.4, 2.3, 1.2, 1.2, 0.2];
    let mut out = String::new();
    let mut k = 0;
    for line in text.lines() {
        out.push_str(line);
        out.push('\n');
        if line.starts_with("[[joint]]") {
            out.push_str(&format!("mass = {}\ncom = [0.0, 0.0, 0.0]\n", kg[k]));
            k += 1;
        }
    }
    out.push_str("\n[model]\nterms = \"compliance\"\n[model.payload]\nmass = 1.5\n");
    text = out;
    let massed = Robot::from_toml_str(&text, "massed.toml").unwrap();
    // The masses survive a write and a read.
    let again = Robot::from_toml_str(&massed.to_toml_string(), "again.toml").unwrap();
    assert_eq!(again.model, massed.model);
    let spec = ModelSpec::parse("compliance").unwrap();
    let ranges = [[0.0, 0.0]; 6];
    let a = ErrorModel::build(&massed, &spec, &ranges).unwrap();
    let b = ErrorModel::build(&lumped, &spec, &ranges).unwrap();
    let names: Vec<&str> = a.terms.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["c1", "c2", "c3", "c4", "c5", "c6"]);
    let (mut ba, mut bb) = (Vec::new(), Vec::new());
    for q in configs(20, 4) {
        a.basis(&q, &mut ba);
        b.basis(&q, &mut bb);
        for (j, &(_, tau)) in ba.iter().enumerate() {
            let want: f64 = bb
                .iter()
                .filter(|(i, _)| b.terms[*i].joint == j)
                .map(|&(i, v)| {
                    let name = &b.terms[i].name;
                    let m = match name.rsplit('.').next().unwrap() {
                        "tool" => 1.5,
                        mk => kg[mk[1..].parse::<usize>().unwrap() - 1],
                    };
                    m * v
                })
                .sum();
            assert!(
                (tau - want).abs() < 1e-9 * (1.0 + want.abs()),
                "c{}: {tau} vs {want}",
                j + 1
            );
        }
    } // Tilts likewise: one coefficient per joint and axis, the weighted sum of the lumped ones.
    let spec = ModelSpec::parse("tilt").unwrap();
    let a = ErrorModel::build(&massed, &spec, &ranges).unwrap();
    let b = ErrorModel::build(&lumped, &spec, &ranges).unwrap();
    let names: Vec<&str> = a.terms.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names[..4], ["t1x", "t1y", "t2x", "t2y"]);
    assert_eq!(names.len(), 12);
    for q in configs(10, 5) {
        a.basis(&q, &mut ba);
        b.basis(&q, &mut bb);
        for &(i, tau) in &ba {
            let head = &a.terms[i].name;
            let want: f64 = bb
                .iter()
                .filter(|(k, _)| b.terms[*k].name.starts_with(&format!("{head}.")))
                .map(|&(k, v)| {
                    let m = match b.terms[k].name.rsplit('.').next().unwrap() {
                        "tool" => 1.5,
                        mk => kg[mk[1..].parse::<usize>().unwrap() - 1],
                    };
                    m * v
                })
                .sum();
            assert!(
                (tau - want).abs() < 1e-9 * (1.0 + want.abs()),
                "{head}: {tau} vs {want}"
            );
        }
    }
}

#[test]
fn noisy_tilts_are_recovered_within_a_few_std() {
    let (got, want, names, std) = recover("compliance@2-3+tilt@2-3", 0.01);
    assert!(names.iter().any(|n| n.starts_with("t2x")));
    for k in 0..got.len() {
        let z = (got[k] - want[k]) / std[k];
        assert!(
            z.abs() < 5.0,
            "{}: {} vs {} (std {})",
            names[k],
            got[k],
            want[k],
            std[k]
        );
    }
}

#[test]
fn tilt_moments_match_a_hand_computation_and_turn_the_link() {
    // The planar arm of the compliance test with joint 2's link offset 200 mm along its axis:
    // joint 2's frame before its rotation has x along the first link, y up and z = -y of the
    // base (after alpha1 = 90 deg); a unit mass at the tool, 0.3 m out along x and 0.2 m along
    // -y of the base from joint 2, pulls down (-z of the base).
    let text = r#"
name = "planar"
[units]
length = "mm"
angle = "deg"
[[joint]]
convention = "dh"
alpha = 90.0
a = 400.0
d = 0.0
[[joint]]
convention = "dh"
a = 300.0
d = 200.0
alpha = 0.0
"#;
    let robot = Robot::from_toml_str(text, "planar.toml").unwrap();
    let spec = ModelSpec::parse("tilt@2").unwrap();
    let mut model = ErrorModel::build(&robot, &spec, &[[0.0, 0.0]; 2]).unwrap();
    let names: Vec<&str> = model.terms.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["t2x.m2", "t2x.tool", "t2y.m2", "t2y.tool"]);
    let q = [0.0, 0.0];
    let mut b = Vec::new();
    model.basis(&q, &mut b);
    let gravity = model.gravity.clone();
    let frames = gravity.chain.frames(&q);
    let k = gravity.chain.joint_elements[1];
    let f = frames[k - 1];
    // Moment of the unit mass at the tool about joint 2's frame origin, N m.
    let r = (frames.last().unwrap().p - f.p) / 1000.0;
    let m = r.cross(&Vector3::new(0.0, 0.0, -compliance::G0));
    let by_name = |n: &str| {
        b.iter()
            .find(|(i, _)| model.terms[*i].name == n)
            .map(|&(_, v)| v)
            .unwrap()
    };
    let (mx, my) = (f.r.column(0).dot(&m), f.r.column(1).dot(&m));
    assert!((by_name("t2x.tool") - mx).abs() < 1e-12);
    assert!((by_name("t2y.tool") - my).abs() < 1e-12);
    // The 0.2 m offset twists the first link: a moment of 0.2 m * g about the frame's x (along
    // the link); about its y (vertical) none (the 0.3 m reach loads joint 2's own axis).
    assert!((mx - 0.2 * compliance::G0).abs() < 1e-9, "{mx}");
    assert!(my.abs() < 1e-12, "{my}");
    // A tilt turns the tool about that axis through joint 2's origin by c * moment.
    let c = 1e-4;
    let i = model
        .terms
        .iter()
        .position(|t| t.name == "t2x.tool")
        .unwrap();
    model.coef[i] = c;
    let chain = robot.chain();
    let tool = model.fk(&chain, &q);
    let plain = chain.fk(&q);
    let angle = c * mx;
    let axis = f.r.column(0).into_owned();
    let turned = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
    let want = f.p + turned * (plain.p - f.p);
    assert!((tool.p - want).norm() < 1e-9, "{} vs {}", tool.p, want);
    // Tilts do not touch the joint variables.
    assert_eq!(model.effective(&q), q.to_vec());
}

#[test]
fn tilt_jacobians_on_ets_mdh_and_prismatic_joints_match_central_differences() {
    // A joint about y (ets), an MDH joint, a prismatic joint: tilts about the two axes each
    // joint does not move about (x and z for the ry joint), and on the prismatic joint too.
    let text = r#"
name = "mixed"
[units]
length = "mm"
angle = "deg"
[[joint]]
convention = "ets"
chain = "tz(300) ry(q) tx(250)"
[[joint]]
convention = "mdh"
a = 200.0
d = 40.0
alpha = 90.0
theta = 10.0
[[joint]]
type = "prismatic"
a = 30.0
d = 100.0
alpha = -90.0
[tool]
xyz = [20.0, 10.0, 80.0]
"#;
    let robot = Robot::from_toml_str(text, "mixed.toml").unwrap();
    let spec = ModelSpec::parse("compliance+tilt").unwrap();
    let mut model = ErrorModel::build(&robot, &spec, &[[0.0, 0.0]; 3]).unwrap();
    let names: Vec<&str> = model.terms.iter().map(|t| t.name.as_str()).collect();
    assert!(
        names.contains(&"t1x.tool") && names.contains(&"t1z.tool"),
        "{names:?}"
    );
    assert!(!names.iter().any(|n| n.starts_with("t1y")), "{names:?}");
    assert!(names.contains(&"t3y.m3"), "{names:?}");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for c in model.coef.iter_mut() {
        *c = rng.gen_range(-1e-3..1e-3);
    }
    let kin = Kinematics {
        chain: robot.chain(),
        model: Some(model.clone()),
    };
    let mut poses = Poses::new(3);
    for _ in 0..20 {
        let q = [
            rng.gen_range(-1.5..1.5),
            rng.gen_range(-1.5..1.5),
            rng.gen_range(-50.0..50.0),
        ];
        let f = kin.fk(&q);
        poses.push(&q, f.p, f.r);
    }
    check_jacobian(&Measurements::Poses(poses), &robot, &model);
}

/// The UR5 with link masses (kg) and centres (mm, link frames): compliance then has one
/// coefficient per joint, on the torque of the links and the payload it carries.
fn ur5_with_masses(payload: Option<(f64, [f64; 3])>) -> Robot {
    let mut robot = ur5();
    let masses = [3.7, 8.4, 2.3, 1.2, 1.2, 0.25]
        .iter()
        .zip([
            [0.0, -25.0, 0.0],
            [212.0, 0.0, 113.0],
            [150.0, 0.0, 26.0],
            [0.0, 10.0, 0.0],
            [0.0, -10.0, 0.0],
            [0.0, 0.0, -20.0],
        ])
        .map(|(&m, c)| Some((m, c)))
        .collect();
    robot.model = Some(record::ModelRecord {
        spec: ModelSpec::geometric(),
        gravity: None,
        ranges: None,
        coefficients: Default::default(),
        masses,
        payload,
    });
    robot
}

fn payload(mass: f64, centre: [f64; 3]) -> Option<compliance::Payload> {
    Some(compliance::Payload {
        mass,
        centre: Vector3::from(centre),
    })
}

#[test]
fn a_row_payload_replaces_the_robot_files_and_adds_its_torque() {
    let robot = ur5_with_masses(Some((2.0, [0.0, 0.0, 40.0])));
    let q = configs(20, 3);
    let ranges = joint_ranges(6, q.len(), |i| q[i].clone());
    let spec = ModelSpec::parse("compliance+tilt").unwrap();
    let model = ErrorModel::build(&robot, &spec, &ranges).unwrap();
    assert!(model.uses_payload());
    // The robot file's payload is a row's default.
    let file = payload(2.0, [0.0, 0.0, 40.0]);
    let none = payload(0.0, [0.0, 0.0, 0.0]);
    let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
    for qi in &q {
        model.basis(qi, &mut a);
        model.basis_with(qi, file.as_ref(), &mut b);
        assert_eq!(a, b);
        // Linear in the masses: basis(links + 5 kg) - basis(links) = 5/2 (basis(links + 2 kg)
        // - basis(links)), at the same centre.
        model.basis_with(qi, none.as_ref(), &mut c);
        let mut d = Vec::new();
        model.basis_with(qi, payload(5.0, [0.0, 0.0, 40.0]).as_ref(), &mut d);
        for k in 0..a.len() {
            let (with2, with5, links) = (a[k].1, d[k].1, c[k].1);
            assert!(
                ((with5 - links) - 2.5 * (with2 - links)).abs() < 1e-9 * (1.0 + with5.abs()),
                "{}: {links} {with2} {with5}",
                model.terms[a[k].0].name
            );
        }
    }
    // The payload moves the tool of a model with compliance.
    let mut m = model.clone();
    for (c, t) in m.coef.iter_mut().zip(&m.terms) {
        *c = if t.tilt.is_some() { 2e-6 } else { 1e-5 };
    }
    let chain = robot.chain();
    let light = m.fk_with(&chain, &q[0], none.as_ref());
    let heavy = m.fk_with(&chain, &q[0], payload(10.0, [0.0, 0.0, 40.0]).as_ref());
    assert!((light.p - heavy.p).norm() > 0.05);
    // Lumped unit masses have no payload coefficient: the payload is not used.
    let lumped = ErrorModel::build(&ur5(), &spec, &ranges).unwrap();
    assert!(!lumped.uses_payload());
    lumped.basis(&q[0], &mut a);
    lumped.basis_with(&q[0], payload(10.0, [0.0, 0.0, 40.0]).as_ref(), &mut b);
    assert_eq!(a, b);
}

#[test]
fn payload_jacobians_match_central_differences() {
    let robot = ur5_with_masses(None);
    let q = configs(30, 4);
    let ranges = joint_ranges(6, q.len(), |i| q[i].clone());
    let spec = ModelSpec::parse("geometric+compliance+tilt+spline:20@2-3").unwrap();
    let mut model = ErrorModel::build(&robot, &spec, &ranges).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
    for (c, t) in model.coef.iter_mut().zip(&model.terms) {
        *c = if t.map {
            rng.gen_range(-1e-3..1e-3)
        } else {
            rng.gen_range(-2e-5..2e-5)
        };
    }
    let kin = Kinematics {
        chain: robot.chain(),
        model: Some(model.clone()),
    };
    let mut pts = Points::new(6);
    let mut poses = Poses::new(6);
    let loads: Vec<_> = (0..q.len())
        .map(|i| payload([0.0, 2.0, 5.0][i % 3], [10.0, -5.0, 60.0]))
        .collect();
    for (qi, p) in q.iter().zip(&loads) {
        let f = kin.fk_with(qi, p.as_ref());
        pts.push(qi, f.p);
        poses.push(qi, f.p, f.r);
    }
    pts.payload = loads.clone();
    poses.payload = loads;
    check_jacobian(&Measurements::Points(pts), &robot, &model);
    check_jacobian(&Measurements::Poses(poses), &robot, &model);
}
