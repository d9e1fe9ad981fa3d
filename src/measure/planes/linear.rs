//! Zhong and Lewis's linear identification models for probe touches on planes, iterated with the
//! model updated after each solve as their simulation does (Fig. 3).
//!
//! Rows, for each plane, from the touches on it in log order, with `p_l` the tool point and `J_l`
//! its Jacobian with respect to the free parameters under the current model:
//!
//! - **Unknown orientation (general model, eq. 8-13).** Every four consecutive touches give one
//!   row from the coplanarity of the difference vectors `d_i = p_i - p_{i-1}`, normalised by their
//!   lengths (eq. 7): `H_l dp + dX_l = 0` with `dX_l = det[u_{l-1} u_l u_{l+1}]` and
//!   `H_l = det(U_{l-1}, u_l, u_{l+1}) + det(u_{l-1}, U_l, u_{l+1}) + det(u_{l-1}, u_l, U_{l+1})`
//!   column by column (eq. 10-12), `u = d / |d|`, `U = (J_i - J_{i-1}) / |d|`. All such rows are
//!   multiplied by one constant, the mean geometric length of the difference triples, so that they
//!   are lengths (mm) like the rows below; the relative weights stay the paper's.
//! - **Known orientation, unknown offset (eq. 14-16, for any known normal `n`, not only base
//!   axes).** Differences of consecutive touches: `n . (J_l - J_{l-1}) dp + n . (p_l - p_{l-1}) = 0`.
//! - **Known orientation and offset** (kincal's addition; the paper never uses a known offset):
//!   `n . J_l dp + n . p_l - offset = 0` for every touch.
//! - **A distance `d` between two parallel planes of known orientation** (kincal's addition): the
//!   j-th touch of the first and the j-th of the second give
//!   `n . (J_b - J_a) dp + n . (p_b - p_a) - s d = 0`.
//!
//! Each solve minimises `|H dp + dX|^2 + alpha |D dp|^2` (eq. 17) where `D` holds the column norms
//! of `H`: with `D` rather than the identity, `alpha` (`--ridge`) does not depend on units and is
//! comparable between parameters; `alpha = 0` is plain least squares. The model is rebuilt at the
//! updated parameters and solved again until the discrepancy `|dX|^2` stops falling.

use crate::error::{Error, Result};
use crate::kinematics::{Chain, Twist};
use crate::measure::planes::problem::{NormalSpec, OffsetSpec, PlaneModel};
use crate::measure::planes::{Planes, Touches};
use crate::solve::solver::Stop;
use crate::solve::unit_columns;
use nalgebra::{DMatrix, DVector, Vector3};
use serde::Serialize;

/// Settings of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanesLinearOptions {
    /// The regularisation coefficient `alpha` of eq. 17 (relative to `diag(H^T H)`).
    pub ridge: f64,
    /// Most model updates.
    pub max_iterations: usize,
}

impl Default for PlanesLinearOptions {
    fn default() -> Self {
        PlanesLinearOptions {
            ridge: 0.0,
            max_iterations: 50,
        }
    }
}

/// The answer of [`solve`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanesLinearResult {
    /// Errors of the free parameters (internal units), added to the start chain.
    pub x: Vec<f64>,
    /// Model updates made.
    pub iterations: usize,
    /// The discrepancy `|dX|^2` (mm^2) at each model, from the start; the answer is the model
    /// with the smallest.
    pub discrepancy: Vec<f64>,
    /// Whether the discrepancy stopped falling before the iteration limit.
    pub converged: bool,
    /// Rows of the linear model.
    pub rows: usize,
}

impl PlanesLinearResult {
    /// Why the updates stopped: the discrepancy stopped falling, or the update limit.
    pub fn stop(&self) -> Stop {
        if self.converged {
            Stop::Cost
        } else {
            Stop::MaxIterations
        }
    }
}

/// The convergence criteria of the linear models under `opts`, in words, for the report (with the
/// number of equations, `rows`, once they are built).
pub fn criteria(rows: Option<usize>, opts: &PlanesLinearOptions) -> String {
    format!(
        "Zhong and Lewis's linear models ({}coplanarity of four consecutive touches, eq. 12, for planes of unknown orientation; differences of consecutive touches along the normal, eq. 14-16, for known orientation; absolute rows for known offsets and distances), regularised least squares (eq. 17, ridge {:e} on the column-scaled step), rebuilt at the updated model until the discrepancy |dX|^2 stops falling (at most {} updates); then the unknown plane parameters fitted to the calibrated touches",
        rows.map_or(String::new(), |r| format!("{r} equations: ")),
        opts.ridge,
        opts.max_iterations
    )
}

/// Check that the linear models can use what the plane file says (see the module documentation):
/// a known offset or a distance needs a known normal.
pub fn check_supported(planes: &Planes, model: &PlaneModel) -> Result<()> {
    for (k, p) in planes.planes.iter().enumerate() {
        let known_normal = matches!(model.normals[model.group[k]], NormalSpec::Known(_));
        if known_normal {
            continue;
        }
        if p.offset.is_some() {
            return Err(Error::Usage(format!(
                "{}: plane '{}' has a known offset but no known normal; the linear models of Zhong and Lewis cannot use such an offset (the general model sees only coplanarity). Give its normal, or use --solver lm",
                planes.source, p.label
            )));
        }
        if planes.distance_of(k).is_some() {
            return Err(Error::Usage(format!(
                "{}: plane '{}' is in a distance but its normal is unknown; the linear models use a distance only between planes of known normal. Give the normal, or use --solver lm",
                planes.source, p.label
            )));
        }
    }
    Ok(())
}

/// One linear model: rows `H` (rows x free parameters) and `dX`.
fn build(
    chain: &Chain,
    elements: &[usize],
    model: &PlaneModel,
    touches: &Touches,
) -> (DMatrix<f64>, DVector<f64>) {
    let n = elements.len();
    let mut tw = vec![Twist::default(); n];
    let pj: Vec<(Vector3<f64>, DMatrix<f64>)> = (0..touches.len())
        .map(|i| {
            let p = chain.fk_jacobian(touches.joints(i), elements, &mut tw).p;
            let j = DMatrix::from_fn(3, n, |r, c| tw[c].lin[r]);
            (p, j)
        })
        .collect();
    let mut h_rows: Vec<Vec<f64>> = Vec::new();
    let mut dx: Vec<f64> = Vec::new();
    let row = |n3: &Vector3<f64>, j: &DMatrix<f64>| -> Vec<f64> {
        (0..j.ncols())
            .map(|c| n3.x * j[(0, c)] + n3.y * j[(1, c)] + n3.z * j[(2, c)])
            .collect()
    };
    let mut coplanar: Vec<(Vec<f64>, f64, f64)> = Vec::new();
    for k in 0..model.offsets.len() {
        let idx = touches.on_plane(k);
        match &model.normals[model.group[k]] {
            NormalSpec::Known(nk) => match model.offsets[k] {
                OffsetSpec::Known(o) => {
                    for &i in &idx {
                        h_rows.push(row(nk, &pj[i].1));
                        dx.push(nk.dot(&pj[i].0) - o);
                    }
                }
                OffsetSpec::Free(_) | OffsetSpec::Linked { .. } => {
                    for w in idx.windows(2) {
                        let (a, b) = (&pj[w[0]], &pj[w[1]]);
                        h_rows.push(row(nk, &(&b.1 - &a.1)));
                        dx.push(nk.dot(&(b.0 - a.0)));
                    }
                }
            },
            NormalSpec::Free { .. } => {
                for w in idx.windows(4) {
                    let d: Vec<(Vector3<f64>, DMatrix<f64>)> = (1..4)
                        .map(|s| (pj[w[s]].0 - pj[w[s - 1]].0, &pj[w[s]].1 - &pj[w[s - 1]].1))
                        .collect();
                    let len: Vec<f64> = d.iter().map(|(v, _)| v.norm().max(1e-12)).collect();
                    let u: Vec<Vector3<f64>> =
                        d.iter().zip(&len).map(|((v, _), l)| v / *l).collect();
                    let c1 = u[1].cross(&u[2]);
                    let c2 = u[2].cross(&u[0]);
                    let c3 = u[0].cross(&u[1]);
                    let hr: Vec<f64> = (0..n)
                        .map(|c| {
                            let col =
                                |m: &DMatrix<f64>| Vector3::new(m[(0, c)], m[(1, c)], m[(2, c)]);
                            col(&d[0].1).dot(&c1) / len[0]
                                + col(&d[1].1).dot(&c2) / len[1]
                                + col(&d[2].1).dot(&c3) / len[2]
                        })
                        .collect();
                    let geo = (len[0] * len[1] * len[2]).cbrt();
                    coplanar.push((hr, u[0].dot(&c1), geo));
                }
            }
        }
    }
    if !coplanar.is_empty() {
        let scale = coplanar.iter().map(|c| c.2).sum::<f64>() / coplanar.len() as f64;
        for (hr, v, _) in coplanar {
            h_rows.push(hr.iter().map(|a| a * scale).collect());
            dx.push(v * scale);
        }
    }
    // Distances between parallel planes of known normal.
    for (k, spec) in model.offsets.iter().enumerate() {
        if let OffsetSpec::Linked { slot, delta } = *spec {
            if let NormalSpec::Known(nk) = &model.normals[model.group[k]] {
                let a = (0..model.offsets.len())
                    .find(|&j| model.offsets[j] == OffsetSpec::Free(slot))
                    .expect("first plane of a distance");
                let (ia, ib) = (touches.on_plane(a), touches.on_plane(k));
                for (&i, &j) in ia.iter().zip(&ib) {
                    h_rows.push(row(nk, &(&pj[j].1 - &pj[i].1)));
                    dx.push(nk.dot(&(pj[j].0 - pj[i].0)) - delta);
                }
            }
        }
    }
    let m = dx.len();
    let h = DMatrix::from_fn(m, n, |r, c| h_rows[r][c]);
    (h, DVector::from_vec(dx))
}

/// Identify the errors of the chain elements `elements` from touches (see the module
/// documentation). `model` says which plane quantities are known; build it with
/// [`PlaneModel::new`] and check it with [`check_supported`] first. `gauge`, a row over
/// `elements` ([`crate::measure::planes::observe::ScaleGauge::row`]), adds the equation
/// `gauge . x = 0` that holds the global length scale.
pub fn solve(
    chain: &Chain,
    elements: &[usize],
    gauge: Option<&[f64]>,
    model: &PlaneModel,
    touches: &Touches,
    opts: &PlanesLinearOptions,
) -> Result<PlanesLinearResult> {
    let n = elements.len();
    let mut x = vec![0.0; n];
    let mut best = (f64::INFINITY, x.clone());
    let mut history = Vec::new();
    let mut converged = false;
    let mut rows = 0;
    for _ in 0..=opts.max_iterations {
        let current = chain.perturbed(elements, &x);
        let (mut h, mut dx) = build(&current, elements, model, touches);
        rows = dx.len();
        if let Some(g) = gauge {
            h = h.insert_row(rows, 0.0);
            for (c, v) in g.iter().enumerate() {
                h[(rows, c)] = *v;
            }
            let now: f64 = g.iter().zip(&x).map(|(a, b)| a * b).sum();
            dx = dx.insert_row(rows, now);
        }
        if rows < n {
            return Err(Error::BadData(format!(
                "the linear model has {rows} equations for {n} parameters; touch the planes more often"
            )));
        }
        let disc = dx.norm_squared();
        history.push(disc);
        if disc >= best.0 * (1.0 - 1e-9) && history.len() > 1 {
            converged = true;
            break;
        }
        if disc < best.0 {
            best = (disc, x.clone());
        }
        if disc == 0.0 {
            converged = true;
            break;
        }
        // Column-scaled normal equations with the ridge of eq. 17.
        let (hs, norms) = unit_columns(&h);
        let mut a = hs.transpose() * &hs;
        for c in 0..n {
            a[(c, c)] += opts.ridge;
        }
        let b = -(hs.transpose() * &dx);
        let step = match a.clone().cholesky() {
            Some(ch) => ch.solve(&b),
            None => a
                .svd(true, true)
                .solve(&b, 1e-14)
                .map_err(|e| Error::Failed(format!("linear model: {e}")))?,
        };
        for c in 0..n {
            x[c] += step[c] / norms[c];
        }
    }
    Ok(PlanesLinearResult {
        x: best.1,
        iterations: history.len().saturating_sub(1),
        discrepancy: history,
        converged,
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::planes::observe;
    use crate::measure::planes::tests::{
        assert_scaled, paper_touches, puma, table4_robot, GENERAL, KNOWN, ORIENTED, TABLE4,
    };
    use crate::params;
    use crate::robot::Robot;
    use crate::units::Units;

    /// Identify with the linear models, holding what the observability analysis says; returns
    /// the calibrated robot, the held names and the result.
    fn run(text: &str, truth: &Robot, ridge: f64) -> (Robot, Vec<String>, PlanesLinearResult) {
        let r = puma();
        let chain = r.chain();
        let sel = params::select(&r, None, "test").unwrap();
        let planes = Planes::from_toml_str(text, "p.toml", Units::default()).unwrap();
        let t = paper_touches(truth, 60, 0.0, 11);
        let model = PlaneModel::new(&planes, &t, &chain);
        check_supported(&planes, &model).unwrap();
        let obs = observe::analyse(&chain, &sel, &planes, &t, &model);
        let keep: Vec<usize> = (0..sel.len()).filter(|i| !obs.held.contains(i)).collect();
        let free = sel.subset(&keep);
        let opts = PlanesLinearOptions {
            ridge,
            ..Default::default()
        };
        let gauge: Option<Vec<f64>> = obs
            .scale
            .as_ref()
            .map(|s| keep.iter().map(|&i| s.row[i]).collect());
        let res = solve(
            &chain,
            &free.elements(),
            gauge.as_deref(),
            &model,
            &t,
            &opts,
        )
        .unwrap();
        let cal = r.with_chain_values(&chain.perturbed(&free.elements(), &res.x));
        let held = obs.unidentifiable.iter().map(|u| u.name.clone()).collect();
        (cal, held, res)
    }

    /// The common factor of the identified robot's lengths against the truth's, from d4 (which
    /// no fixed length moves with; a2 absorbs part of d2 through beta2).
    fn scale_factor(cal: &Robot, truth: &Robot) -> f64 {
        cal.get_param("d4").unwrap() / truth.get_param("d4").unwrap()
    }

    #[test]
    fn known_planes_recover_all_23_parameters() {
        let truth = table4_robot();
        let (cal, held, res) = run(KNOWN, &truth, 0.0);
        assert!(held.is_empty(), "{held:?}");
        assert!(res.converged, "{res:?}");
        let r = puma();
        for (name, _) in TABLE4 {
            let (a, b) = (cal.get_param(name).unwrap(), truth.get_param(name).unwrap());
            let tol =
                if name.starts_with('a') && !name.starts_with("alpha") || name.starts_with('d') {
                    1e-6
                } else {
                    1e-6_f64.to_degrees()
                };
            assert!(
                (a - b).abs() < tol,
                "{name}: {a} vs {b} (nominal {})",
                r.get_param(name).unwrap()
            );
        }
    }

    #[test]
    fn known_orientation_recovers_the_robot_up_to_scale_and_d1() {
        let truth = table4_robot();
        let (cal, held, res) = run(ORIENTED, &truth, 0.0);
        assert!(res.converged, "{res:?}");
        assert_eq!(held, ["scale", "d1"]);
        let k = scale_factor(&cal, &truth);
        let c = cal.get_param("d1").unwrap() - k * truth.get_param("d1").unwrap();
        assert_scaled(&cal, &truth, k, c, 1e-6, &[]);
    }

    #[test]
    fn general_model_recovers_the_robot_up_to_scale_d1_theta1() {
        // The general model is linearised about the nominal robot; Table 4's large errors are
        // reached by the iteration.
        let truth = table4_robot();
        let (cal, held, res) = run(GENERAL, &truth, 0.0);
        assert!(res.converged, "{res:?}");
        assert_eq!(held, ["scale", "theta1", "d1"]);
        let k = scale_factor(&cal, &truth);
        let c = cal.get_param("d1").unwrap() - k * truth.get_param("d1").unwrap();
        // theta1 is held: compare with the truth turned back by its theta1 error.
        let turned = truth
            .with_errors([(
                "theta1",
                -(truth.get_param("theta1").unwrap() - cal.get_param("theta1").unwrap()),
            )])
            .unwrap();
        assert_scaled(&cal, &turned, k, c, 1e-6, &[]);
    }
}
