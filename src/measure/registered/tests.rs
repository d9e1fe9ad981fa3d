use super::*;
use crate::kinematics::Chain;
use crate::robot::Robot;
use crate::solve::metaheuristic::{run_in_unit_cube, Bounds, MeanBlockNorm, Minimizer, Objective};
use crate::solve::{abc::Abc, de::De, gsa::Gsa, pso::Pso};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn ur5() -> Robot {
    Robot::from_toml_str(include_str!("../../../robots/ur5.toml"), "ur5.toml").unwrap()
}

const SIX: [&str; 6] = ["d1", "a2", "a3", "d4", "d5", "d6"];

fn elements(robot: &Robot, names: &[&str]) -> Vec<usize> {
    let (_, params) = robot.compile();
    names
        .iter()
        .map(|n| params.iter().find(|p| p.name == *n).unwrap().element)
        .collect()
}

/// Points of `truth` seen from a tracker 2.8 m away, with noise `sigma` (mm).
fn measure(truth: &Chain, robot: &Robot, n: usize, sigma: f64, seed: u64) -> Points {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let place = Frame::from_pose([2800.0, -200.0, 400.0], [0.02, -0.01, 2.9]);
    let noise = Normal::new(0.0, sigma.max(1e-300)).unwrap();
    let mut pts = Points::new(6);
    for q in crate::simulate::random_configurations(robot, n, &mut rng) {
        let mut p = place.transform_point(&truth.fk(&q).p);
        if sigma > 0.0 {
            p += Vector3::new(
                noise.sample(&mut rng),
                noise.sample(&mut rng),
                noise.sample(&mut rng),
            );
        }
        pts.push(&q, p);
    }
    pts
}

#[test]
fn fast_points_match_forward_kinematics() {
    let robot = ur5();
    let chain = robot.chain();
    let pts = measure(&chain, &robot, 20, 0.0, 1);
    // Translations, rotations and joint-carrying elements, in a scrambled order.
    let names = [
        "tool.z", "theta2", "d1", "alpha3", "base.rx", "a2", "beta2", "theta6", "base.y",
    ];
    let which = elements(&robot, &names);
    let fast = FastPoints::new(&chain, &which, &pts);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..5 {
        let x: Vec<f64> = (0..which.len()).map(|_| rng.gen_range(-0.3..0.3)).collect();
        let c = chain.perturbed(&which, &x);
        for (i, p) in fast.points(&x).iter().enumerate() {
            let want = c.fk(pts.joints(i)).p;
            assert!((p - want).norm() < 1e-9, "{p} vs {want}");
        }
    }
}

#[test]
fn registered_residuals_and_gradient() {
    let robot = ur5();
    let chain = robot.chain();
    let which = elements(&robot, &["a2", "alpha2", "d4", "theta3"]);
    let errs = [0.3, 0.002, -0.2, 0.001];
    let truth = chain.perturbed(&which, &errs);
    let pts = measure(&truth, &robot, 30, 0.0, 3);
    let prob = RegisteredPoints::new(&chain, which.clone(), &pts);
    let cost = MeanBlockNorm { problem: &prob };
    assert!(cost.cost(&errs) < 1e-9, "{}", cost.cost(&errs));
    assert!(cost.cost(&[0.0; 4]) > 1e-2);
    // Fast and chain paths agree.
    let x = [0.1, -0.001, 0.05, 0.0005];
    let slow = RegisteredPoints {
        inner: PointProblem {
            chain: &chain,
            params: which.clone(),
            data: &pts,
            weight: 0.0,
        },
        fast: None,
    };
    assert!((MeanBlockNorm { problem: &slow }.cost(&x) - cost.cost(&x)).abs() < 1e-10);
    // The gradient of the sum of squares, J^T r, matches central differences.
    let n = crate::solve::normal_equations(&prob, &x);
    let ssr = |x: &[f64]| crate::solve::sum_of_squares(&prob, x);
    for k in 0..4 {
        let h = 1e-6;
        let (mut a, mut b) = (x, x);
        a[k] += h;
        b[k] -= h;
        let fd = (ssr(&a) - ssr(&b)) / (2.0 * h);
        let an = 2.0 * n.jtr[k];
        assert!(
            (fd - an).abs() < 1e-5 * an.abs().max(1.0),
            "param {k}: {fd} vs {an}"
        );
    }
}

fn solvers() -> Vec<Box<dyn Minimizer>> {
    vec![
        Box::new(De::default()),
        Box::new(Pso::default()),
        Box::new(Abc::default()),
        Box::new(Gsa::default()),
    ]
}

/// The paper's six-parameter UR5 problem: 146 points, 10 um noise, errors on d1..d6, the
/// tracker frame unknown (eq. 8). Each solver with the paper's settings reaches within 1% of the
/// cost at the true parameters (which is at least the optimum's).
#[test]
fn paper_problem_within_one_percent_of_truth() {
    let robot = ur5();
    let chain = robot.chain();
    let which = elements(&robot, &SIX);
    let errs = [0.2, 0.35, -0.25, 0.15, -0.3, 0.1];
    let truth = chain.perturbed(&which, &errs);
    let pts = measure(&truth, &robot, 146, 0.010, 5);
    let prob = RegisteredPoints::new(&chain, which, &pts);
    let cost = MeanBlockNorm { problem: &prob };
    let at_truth = cost.cost(&errs);
    let b = Bounds::around(&[0.0; 6], &[1.0; 6], &[]).unwrap();
    for s in solvers() {
        let o = run_in_unit_cube(s.as_ref(), &cost, &b, 1, &mut |_, _| {});
        assert!(
            o.cost <= 1.01 * at_truth,
            "{}: cost {} vs {} at the truth (nominal {})",
            s.name(),
            o.cost,
            at_truth,
            cost.cost(&[0.0; 6])
        );
        eprintln!(
            "{}: {} evaluations, cost {:.6} mm, {:.4}% above the truth's {:.6} mm",
            s.name(),
            o.evaluations,
            o.cost,
            100.0 * (o.cost / at_truth - 1.0),
            at_truth
        );
    }
}
