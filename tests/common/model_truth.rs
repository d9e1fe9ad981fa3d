//! The simulated robots of the error-model tests (tests/models.rs, tests/model_terms.rs): seeded
//! UR5 configurations, a truth robot with geometric errors and error-model terms, and the CSV
//! helpers that compare what `kincal fk` writes.

use kincal::measure::Measurements;
use kincal::measure::Points;
use kincal::model::{record, ErrorModel, ModelSpec};
use kincal::robot::Robot;
use rand::{Rng, SeedableRng};
use std::path::Path;

/// `n` seeded configurations (deg) of a UR5 away from its singularities.
pub fn configs(n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            vec![
                rng.gen_range(-120.0..120.0),
                rng.gen_range(-150.0..-30.0),
                rng.gen_range(30.0..140.0),
                rng.gen_range(-150.0..-30.0),
                rng.gen_range(30.0..150.0),
                rng.gen_range(-90.0..90.0),
            ]
        })
        .collect()
}

/// The configurations of `candidates` inside the joint ranges `fitted` spans (every joint).
pub fn inside_ranges(candidates: Vec<Vec<f64>>, fitted: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = fitted.first().map_or(0, |c| c.len());
    let lo_hi: Vec<(f64, f64)> = (0..n)
        .map(|j| {
            let lo = fitted.iter().map(|c| c[j]).fold(f64::INFINITY, f64::min);
            let hi = fitted
                .iter()
                .map(|c| c[j])
                .fold(f64::NEG_INFINITY, f64::max);
            (lo, hi)
        })
        .collect();
    candidates
        .into_iter()
        .filter(|r| {
            lo_hi
                .iter()
                .enumerate()
                .all(|(j, &(lo, hi))| r[j] >= lo && r[j] <= hi)
        })
        .collect()
}

pub fn joints_csv(q: &[Vec<f64>]) -> String {
    let mut s = String::from("q1,q2,q3,q4,q5,q6\n");
    for r in q {
        let v: Vec<String> = r.iter().map(|x| format!("{x}")).collect();
        s.push_str(&v.join(","));
        s.push('\n');
    }
    s
}

/// A UR5 with geometric errors and the terms of `spec` over the ranges of `q` (every
/// coefficient seeded: maps to 2e-4 rad, compliances and tilts to 1e-5 rad per N m), as a robot
/// file that records its nominal values.
pub fn truth(q: &[Vec<f64>], spec: &str) -> Robot {
    let nominal = super::library_robot("ur5-gts3800.toml");
    let mut t = nominal.clone();
    for (name, e) in [
        ("a2", 0.3),
        ("d4", -0.2),
        ("theta3", 0.02),
        ("alpha4", -0.01),
    ] {
        let v = t.get_param(name).unwrap();
        t.set_param(name, v + e).unwrap();
    }
    let mut pts = Points::new(6);
    for r in q {
        pts.push(&nominal.joints_in(r), Default::default());
    }
    let spec = ModelSpec::parse(spec).unwrap();
    let mut model = ErrorModel::for_data(&nominal, &spec, &Measurements::Points(pts)).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for (c, term) in model.coef.iter_mut().zip(&model.terms) {
        *c = if term.map {
            rng.gen_range(-2e-4..2e-4)
        } else {
            rng.gen_range(-1e-5..1e-5)
        };
    }
    let mut cal = toml::Table::new();
    cal.insert("nominal".into(), Robot::nominal_record(&nominal, &t).into());
    t.calibration = Some(cal);
    t.model = Some(record::record_of(&nominal, &model));
    t
}

/// The named columns of a CSV written by kincal.
pub fn columns(text: &str, names: &[&str]) -> Vec<Vec<f64>> {
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let cols: Vec<usize> = names
        .iter()
        .map(|n| head.iter().position(|h| h == n).unwrap())
        .collect();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            cols.iter()
                .map(|&c| f[c].parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

pub fn xyz(text: &str) -> Vec<Vec<f64>> {
    columns(text, &["x", "y", "z"])
}

pub fn max_distance(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

pub fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}
