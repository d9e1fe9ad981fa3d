//! Analytic Jacobians against central finite differences, over random chains and configurations.

use super::*;
use proptest::prelude::*;

fn op_strategy() -> impl Strategy<Value = Op> {
    prop_oneof![
        Just(Op::Tx),
        Just(Op::Ty),
        Just(Op::Tz),
        Just(Op::Rx),
        Just(Op::Ry),
        Just(Op::Rz)
    ]
}

/// A random chain of 3-20 elements, each possibly carrying a joint variable.
fn chain_strategy() -> impl Strategy<Value = (Chain, Vec<f64>)> {
    prop::collection::vec((op_strategy(), -1.0f64..1.0, any::<bool>()), 3..20).prop_flat_map(
        |els| {
            let mut elements = Vec::new();
            let mut joints = 0;
            for (op, v, j) in els {
                let value = if op.is_rotation() { v * 3.0 } else { v * 800.0 };
                let joint = if j {
                    joints += 1;
                    Some(joints - 1)
                } else {
                    None
                };
                elements.push(Element { op, value, joint });
            }
            let chain = Chain::new(elements);
            let n = chain.joints;
            (Just(chain), prop::collection::vec(-3.0f64..3.0, n))
        },
    )
}

/// Rotation vector of `a * b^T` for nearby rotations.
fn rot_diff(a: &nalgebra::Matrix3<f64>, b: &nalgebra::Matrix3<f64>) -> Vector3<f64> {
    rotation_vector(&(a * b.transpose()))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn parameter_jacobian_matches_central_differences((chain, q) in chain_strategy()) {
        let which: Vec<usize> = (0..chain.elements.len()).collect();
        let mut tw = vec![Twist::default(); which.len()];
        let f0 = chain.fk_jacobian(&q, &which, &mut tw);
        prop_assert!((f0.p - chain.fk(&q).p).norm() < 1e-9);
        for (k, &e) in which.iter().enumerate() {
            let h = if chain.elements[e].op.is_rotation() { 1e-6 } else { 1e-4 };
            let fp = chain.perturbed(&[e], &[h]).fk(&q);
            let fm = chain.perturbed(&[e], &[-h]).fk(&q);
            let dp = (fp.p - fm.p) / (2.0 * h);
            let dr = rot_diff(&fp.r, &fm.r) / (2.0 * h);
            let scale = 1.0 + tw[k].lin.norm();
            prop_assert!((dp - tw[k].lin).norm() <= 1e-6 * scale, "position, element {}: fd {:?} analytic {:?}", e, dp, tw[k].lin);
            prop_assert!((dr - tw[k].ang).norm() <= 1e-6, "orientation, element {}: fd {:?} analytic {:?}", e, dr, tw[k].ang);
        }
    }

    #[test]
    fn joint_jacobian_matches_central_differences((chain, q) in chain_strategy()) {
        let n = chain.joints;
        let mut tw = vec![Twist::default(); n];
        chain.joint_jacobian(&q, &mut tw);
        for j in 0..n {
            let h = if chain.elements[chain.joint_elements[j]].op.is_rotation() { 1e-6 } else { 1e-4 };
            let mut qp = q.clone();
            qp[j] += h;
            let mut qm = q.clone();
            qm[j] -= h;
            let (fp, fm) = (chain.fk(&qp), chain.fk(&qm));
            let dp = (fp.p - fm.p) / (2.0 * h);
            let dr = rot_diff(&fp.r, &fm.r) / (2.0 * h);
            prop_assert!((dp - tw[j].lin).norm() <= 1e-6 * (1.0 + tw[j].lin.norm()));
            prop_assert!((dr - tw[j].ang).norm() <= 1e-6);
        }
    }

    #[test]
    fn compiled_chain_is_the_chain_to_the_bit((chain, q) in chain_strategy(), pick in prop::collection::vec(any::<prop::sample::Index>(), 0..12), zeros in prop::collection::vec(any::<bool>(), 20)) {
        // Some constant elements exactly zero (the compiled chain drops them), any list of
        // elements (repeats and joint elements included) in any order.
        let mut chain = chain;
        for (e, z) in chain.elements.iter_mut().zip(&zeros) {
            if *z && e.joint.is_none() {
                e.value = if e.op.is_rotation() { -0.0 } else { 0.0 };
            }
        }
        let which: Vec<usize> = pick.iter().map(|i| i.index(chain.elements.len())).collect();
        let mut comp = Compiled::new(&chain, &which);
        prop_assert_eq!(comp.len(), which.len());
        let n = which.len();
        let mut a = vec![Twist::default(); n];
        let mut b = vec![Twist::default(); n];
        let fa = chain.fk_jacobian(&q, &which, &mut a);
        let fb = comp.fk_jacobian(&q, &mut b);
        let mut jac = vec![0.0; 3 * n];
        let p = comp.point_jacobian(&q, &mut jac);
        let fk = Compiled::new(&chain, &[]).fk(&q);
        // `==` on f64: the same numbers (a zero may differ in sign, see the module docs).
        prop_assert!(fa == fb && fa == fk && fa == chain.fk(&q) && p == fa.p);
        for k in 0..n {
            prop_assert!(a[k] == b[k], "element {}: {:?} {:?}", which[k], a[k], b[k]);
            prop_assert!(jac[k] == a[k].lin.x && jac[n + k] == a[k].lin.y && jac[2 * n + k] == a[k].lin.z);
        }
        // Four points at once: lane by lane the numbers of one point (to the bit, signs of zeros
        // included), whatever the other lanes hold.
        let qs: Vec<Vec<f64>> = (0..4)
            .map(|l| q.iter().map(|v| v * (1.0 + 0.3 * l as f64) - 0.2 * l as f64).collect())
            .collect();
        let mut tw4: Vec<Vec<Twist>> = vec![vec![Twist::default(); n]; 4];
        let [t0, t1, t2, t3] = &mut tw4[..] else { unreachable!() };
        let f4 = comp.fk_jacobian4([&qs[0], &qs[1], &qs[2], &qs[3]], [t0, t1, t2, t3]);
        let fk4 = Compiled::new(&chain, &[]).fk4([&qs[0], &qs[1], &qs[2], &qs[3]]);
        let bits = |f: &Frame| f.r.iter().chain(f.p.iter()).map(|v| v.to_bits()).collect::<Vec<u64>>();
        for l in 0..4 {
            let fl = comp.fk_jacobian(&qs[l], &mut b);
            prop_assert_eq!(bits(&f4[l]), bits(&fl));
            prop_assert_eq!(bits(&fk4[l]), bits(&fl));
            for k in 0..n {
                let tb = |t: &Twist| t.lin.iter().chain(t.ang.iter()).map(|v| v.to_bits()).collect::<Vec<u64>>();
                prop_assert_eq!(tb(&tw4[l][k]), tb(&b[k]), "lane {}, element {}", l, which[k]);
            }
        }
        // Any number of points four a walk: each one's frame, in order, to the bit.
        let mut fk = Compiled::new(&chain, &[]);
        for m in 0..10 {
            let many: Vec<Vec<f64>> = (0..m)
                .map(|l| q.iter().map(|v| v * (1.0 - 0.07 * l as f64) + 0.1 * l as f64).collect())
                .collect();
            let mut got = Vec::new();
            fk.fk_each(many.iter().map(|v| v.as_slice()), |f| got.push(bits(&f)));
            let mut one = Compiled::new(&chain, &[]);
            let want: Vec<Vec<u64>> = many.iter().map(|v| bits(&one.fk(v))).collect();
            prop_assert_eq!(got, want, "{} points", m);
        }
    }

    #[test]
    fn rpy_round_trips(rx in -3.1f64..3.1, ry in -1.5f64..1.5, rz in -3.1f64..3.1) {
        let r = rpy_matrix([rx, ry, rz]);
        let back = rpy_from_matrix(&r);
        prop_assert!((rpy_matrix(back) - r).norm() < 1e-12);
        prop_assert!((back[0] - rx).abs() < 1e-9 && (back[1] - ry).abs() < 1e-9 && (back[2] - rz).abs() < 1e-9);
    }
}

#[test]
fn frames_end_at_the_tool() {
    let chain = Chain::new(vec![
        Element {
            op: Op::Tz,
            value: 100.0,
            joint: None,
        },
        Element {
            op: Op::Rz,
            value: 0.0,
            joint: Some(0),
        },
        Element {
            op: Op::Tx,
            value: 200.0,
            joint: None,
        },
    ]);
    let q = [std::f64::consts::FRAC_PI_2];
    let f = chain.fk(&q);
    assert!((f.p - Vector3::new(0.0, 200.0, 100.0)).norm() < 1e-12);
    assert_eq!(chain.frames(&q).last().unwrap().p, f.p);
    let inv = f.inverse().compose(&f);
    assert!((inv.r - nalgebra::Matrix3::identity()).norm() < 1e-12 && inv.p.norm() < 1e-12);
}

#[test]
fn ik_reaches_a_reachable_pose() {
    // A 6-joint chain resembling an anthropomorphic arm.
    let e = |op, value, joint| Element { op, value, joint };
    let chain = Chain::new(vec![
        e(Op::Rz, 0.0, Some(0)),
        e(Op::Tz, 400.0, None),
        e(Op::Rx, -std::f64::consts::FRAC_PI_2, None),
        e(Op::Rz, 0.0, Some(1)),
        e(Op::Tx, 450.0, None),
        e(Op::Rz, 0.0, Some(2)),
        e(Op::Tx, 50.0, None),
        e(Op::Rx, std::f64::consts::FRAC_PI_2, None),
        e(Op::Rz, 0.0, Some(3)),
        e(Op::Tz, 400.0, None),
        e(Op::Rx, -std::f64::consts::FRAC_PI_2, None),
        e(Op::Rz, 0.0, Some(4)),
        e(Op::Rx, std::f64::consts::FRAC_PI_2, None),
        e(Op::Rz, 0.0, Some(5)),
        e(Op::Tz, 100.0, None),
    ]);
    let q_true = [0.3, -0.4, 0.9, 0.2, 0.7, -0.5];
    let target = chain.fk(&q_true);
    let q0: Vec<f64> = q_true.iter().map(|v| v + 0.05).collect();
    let r = ik::solve(
        &chain,
        &target,
        &q0,
        ik::Target::Pose,
        &ik::IkOptions::default(),
    );
    assert!(r.converged, "{r:?}");
    assert!(r.position_error < 1e-9 && r.rotation_error < 1e-11);
}

proptest! {
    #[test]
    fn rotation_vector_round_trips(ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0, angle in 0.0f64..(std::f64::consts::PI - 1e-6)) {
        let axis = Vector3::new(ax, ay, az);
        prop_assume!(axis.norm() > 1e-3);
        let v = axis.normalize() * angle;
        let r = nalgebra::Rotation3::from_scaled_axis(v).into_inner();
        let back = rotation_vector(&r);
        prop_assert!((back - v).norm() < 1e-9 * (1.0 + angle), "{:?} vs {:?}", back, v);
        let tiny = axis.normalize() * 1e-9;
        let r = nalgebra::Rotation3::from_scaled_axis(tiny).into_inner();
        prop_assert!((rotation_vector(&r) - tiny).norm() < 1e-18);
    }
}
