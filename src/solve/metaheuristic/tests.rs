use super::*;
use crate::solve::{abc::Abc, de::De, gsa::Gsa, pso::Pso};

#[test]
fn bounds_and_settings_are_checked() {
    let names = vec!["a2".to_string(), "d4".to_string()];
    let e = Bounds::around(&[0.0, 0.0], &[1.0, 0.0], &names)
        .unwrap_err()
        .to_string();
    assert!(e.contains("d4") && e.contains("width 0"), "{e}");
    let b = Bounds::around(&[1.0, 2.0], &[0.5, 1.0], &names).unwrap();
    assert_eq!(b.lo, vec![0.5, 1.0]);
    assert_eq!(b.to_unit(&b.from_unit(&[0.25, 0.75])), vec![0.25, 0.75]);
    assert!(Pso::default().check().is_ok());
    let e = Pso {
        w: 0.729,
        c1: 1.49,
        c2: 1.49,
        ..Default::default()
    }
    .check()
    .unwrap_err()
    .to_string();
    assert!(e.contains("eq. 18") && e.contains("0.1699"), "{e}");
}

/// A shifted, badly scaled quadratic with its minimum inside the box.
struct Bowl;
impl Objective for Bowl {
    fn dim(&self) -> usize {
        4
    }
    fn cost(&self, x: &[f64]) -> f64 {
        let c = [0.3, -0.2, 0.7, 0.05];
        let w = [1.0, 10.0, 0.1, 3.0];
        x.iter()
            .zip(c.iter().zip(&w))
            .map(|(x, (c, w))| w * (x - c) * (x - c))
            .sum()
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

#[test]
fn every_solver_finds_a_bowl_minimum_deterministically() {
    let b = Bounds::around(&[0.0; 4], &[1.0; 4], &[]).unwrap();
    for s in solvers() {
        let mut calls = 0;
        let o = run_in_unit_cube(s.as_ref(), &Bowl, &b, 7, &mut |_, _| calls += 1);
        assert!(o.cost < 1e-6, "{}: {o:?}", s.name());
        assert_eq!(calls, o.iterations);
        assert_eq!(o.history.len(), o.iterations + 1);
        assert!(o.history.windows(2).all(|w| w[1] <= w[0]), "{}", s.name());
        assert_eq!(o.history[o.iterations], o.cost);
        let again = run_in_unit_cube(s.as_ref(), &Bowl, &b, 7, &mut |_, _| {});
        assert_eq!(o, again, "{} is not deterministic", s.name());
        let other = run_in_unit_cube(s.as_ref(), &Bowl, &b, 8, &mut |_, _| {});
        assert_ne!(o.history, other.history, "{} ignores the seed", s.name());
    }
}
