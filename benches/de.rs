//! Differential evolution with Khanesar et al.'s settings (Table 3: 150 individuals, 300
//! generations, F = 0.55) on their problem: the UR5's six parameters d1, a2, a3, d4, d5, d6 from
//! 146 tracker points (10 um noise), cost eq. 11 after the registration of eq. 8. That is 45,150
//! cost evaluations; target under 1 s on the 2-core machine.
//!
//! `cargo bench --bench de` prints the median wall and CPU time of one run over 11 samples and
//! the wall time's ratio to the 1 s target.

mod common;

use kincal::kinematics::Frame;
use kincal::measure::Points;
use kincal::measure::RegisteredPoints;
use kincal::robot::Robot;
use kincal::solve::de::De;
use kincal::solve::metaheuristic::{run_in_unit_cube, Bounds, MeanBlockNorm};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn main() {
    let robot = Robot::from_file(std::path::Path::new("robots/ur5.toml")).unwrap();
    let (chain, params) = robot.compile();
    let which: Vec<usize> = ["d1", "a2", "a3", "d4", "d5", "d6"]
        .iter()
        .map(|n| params.iter().find(|p| p.name == *n).unwrap().element)
        .collect();
    let truth = chain.perturbed(&which, &[0.2, 0.35, -0.25, 0.15, -0.3, 0.1]);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let place = Frame::from_pose([2800.0, -200.0, 400.0], [0.02, -0.01, 2.9]);
    let noise = Normal::new(0.0, 0.010).unwrap();
    let mut pts = Points::new(6);
    for q in kincal::simulate::random_configurations(&robot, 146, &mut rng) {
        let p = place.transform_point(&truth.fk(&q).p)
            + Vector3::new(
                noise.sample(&mut rng),
                noise.sample(&mut rng),
                noise.sample(&mut rng),
            );
        pts.push(&q, p);
    }
    let prob = RegisteredPoints::new(&chain, which, &pts);
    let cost = MeanBlockNorm { problem: &prob };
    let bounds = Bounds::around(&[0.0; 6], &[1.0; 6], &[]).unwrap();
    let de = De::default();
    let (wall, cpu) = common::median(11, || {
        std::hint::black_box(run_in_unit_cube(&de, &cost, &bounds, 1, &mut |_, _| {}));
    });
    println!(
        "khanesar_146_points_45k_evaluations: {wall:.3} s wall, {cpu:.3} s CPU, {:.2} of the 1 s target",
        wall / 1.0
    );
}
