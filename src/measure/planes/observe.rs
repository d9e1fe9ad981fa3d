//! What probe touches on planes cannot see, found from the Jacobian of the joint model, and said
//! in words a technician can act on.
//!
//! A touch only tells how far the probe is from its plane. Three kinds of motion of the whole
//! problem leave every such distance unchanged, and each makes some robot parameter unidentifiable:
//!
//! - **Global length scale.** Scaling every length of the robot and every plane offset by one
//!   factor scales every residual `n . p - offset` by the same factor: a perfect fit stays perfect,
//!   and a least-squares fit can even improve by shrinking the robot (with noise, the sum of
//!   squares goes to zero with the robot's size). Known non-zero offsets and distances between
//!   parallel planes are lengths that do not scale, and break this. The model is homogeneous of
//!   degree one in lengths, so the scale is a gauge exactly when the fixed lengths (lengths not
//!   being identified, known offsets, distances) act on the residuals like some combination of the
//!   free parameters; that is a least-squares test on the Jacobian at the start, independent of
//!   how far the start is from the answer. One free length is then held at nominal: every
//!   identified length is relative to it.
//! - **Translation along a plane normal** whose offset is unknown: moving the base along it moves
//!   the plane's offset with it (for base-aligned planes, `d1` against the z plane's offset).
//! - **Rotation** when orientations are unknown: turning the base turns the unknown normals with it
//!   (rotations about the base z axis, `theta1`).
//!
//! The last two are exact null directions of the Jacobian at any point; they are found by the
//! rank-revealing QR of [`crate::solve::identifiability::analyse`] with the plane parameters
//! first in priority, so the robot parameter is held and the plane parameter absorbs the motion.

use super::problem::{OffsetSpec, PlaneModel, PlaneProblem};
use super::{Planes, Touches};
use crate::kinematics::{Chain, Twist};
use crate::params::ParamSet;
use crate::solve::identifiability::{self, Analysis, Unidentifiable};
use crate::solve::{sample_blocks, stacked, unit_columns};
use crate::units::Quantity;
use nalgebra::{DMatrix, DVector, Vector3};
use serde::Serialize;

/// How one gauge of a plane problem shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum GaugeKind {
    /// All lengths and offsets together.
    Scale,
    /// A shift absorbed by unknown offsets.
    Translation,
    /// A rotation absorbed by unknown normals.
    Rotation,
    /// A dependency among the robot's own parameters.
    Other,
}

/// The global length scale as a direction of the free parameters, and the row that holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct ScaleGauge {
    /// Unit direction (per free robot parameter; zero for angles) along which the robot grows
    /// in proportion, fixed lengths included through the parameters that absorb them.
    pub direction: Vec<f64>,
    /// The gauge row for [`PlaneProblem::gauge`]: `direction` weighted like the touches
    /// (`sqrt(touches)`), so that `row . x = 0` keeps the robot's overall size nominal.
    pub row: Vec<f64>,
}

/// The name under which the scale gauge is listed in `unidentifiable`.
pub const SCALE_NAME: &str = "scale";

/// The result of [`analyse`].
#[derive(Debug, Clone)]
pub struct PlaneObservability {
    /// Positions (in the analysed [`ParamSet`]) of the parameters held at nominal.
    pub held: Vec<usize>,
    /// The held parameters with the reason and what would make them identifiable.
    pub unidentifiable: Vec<Unidentifiable>,
    /// The kind of each entry of `unidentifiable`.
    pub kinds: Vec<GaugeKind>,
    /// The global length scale, if the touches cannot see it.
    pub scale: Option<ScaleGauge>,
    /// The rank analysis of the remaining parameters (robot and plane), for condition numbers.
    pub analysis: Analysis,
}

/// Describe a direction in the base frame: "the base z axis" or "(0.6, 0.8, 0)".
fn axis_words(a: &Vector3<f64>) -> String {
    let a = a.normalize();
    for (k, name) in ["x", "y", "z"].iter().enumerate() {
        if a[k].abs() > 1.0 - 1e-9 {
            return format!("the base {name} axis");
        }
    }
    format!("the base direction ({:.3}, {:.3}, {:.3})", a.x, a.y, a.z)
}

/// Row-wise contribution of the lengths the model holds fixed, to the degree-one homogeneity of
/// the residuals: fixed chain translations times their derivative, known offsets, distances.
fn fixed_lengths(
    chain: &Chain,
    free: &[usize],
    model: &PlaneModel,
    touches: &Touches,
    rows: &[usize],
    y: &[f64],
) -> DVector<f64> {
    let fixed: Vec<usize> = (0..chain.elements.len())
        .filter(|e| !chain.elements[*e].op.is_rotation() && !free.contains(e))
        .collect();
    let mut tw = vec![Twist::default(); fixed.len()];
    let mut g = DVector::zeros(rows.len());
    for (r, &i) in rows.iter().enumerate() {
        let k = touches.plane[i];
        let n = model.plane(k, y).0;
        chain.fk_jacobian(touches.joints(i), &fixed, &mut tw);
        let mut v = 0.0;
        for (t, &e) in tw.iter().zip(&fixed) {
            let val = chain.elements[e].value
                + chain.elements[e]
                    .joint
                    .map_or(0.0, |j| touches.joints(i)[j]);
            v += n.dot(&t.lin) * val;
        }
        v -= match model.offsets[k] {
            super::problem::OffsetSpec::Known(o) => o,
            super::problem::OffsetSpec::Free(_) => 0.0,
            super::problem::OffsetSpec::Linked { delta, .. } => delta,
        };
        g[r] = v;
    }
    g
}

/// Relative size below which a least-squares remainder counts as zero.
const SPAN_TOL: f64 = 1e-7;

/// Find the gauges of touches on `planes` for the free parameters `sel` of the robot whose
/// nominal chain is `chain` (see the module documentation), and say which parameters are held.
pub fn analyse(
    chain: &Chain,
    sel: &ParamSet,
    planes: &Planes,
    touches: &Touches,
    model: &PlaneModel,
) -> PlaneObservability {
    let elements = sel.elements();
    let prob = PlaneProblem {
        chain,
        elements: elements.clone(),
        model,
        data: touches,
        gauge: None,
    };
    let x0 = prob.start();
    let ne = elements.len();
    let rows = sample_blocks(touches.len(), identifiability::MAX_ANALYSIS_BLOCKS);
    let (jac, _) = stacked(&prob, &x0, Some(&rows));
    let (scaled, norms) = unit_columns(&jac);
    let mut held: Vec<usize> = Vec::new();
    let mut unident: Vec<Unidentifiable> = Vec::new();
    let mut kinds: Vec<GaugeKind> = Vec::new();

    // 1. The global scale.
    let g = fixed_lengths(chain, &elements, model, touches, &rows, &model.start);
    let mut scale = None;
    let w = scaled
        .clone()
        .svd(true, true)
        .solve(&g, 1e-12)
        .unwrap_or_else(|_| DVector::zeros(scaled.ncols()));
    let remainder = (&scaled * &w - &g).norm();
    let is_gauge = g.norm() == 0.0 || remainder <= SPAN_TOL * g.norm();
    if is_gauge {
        // Direction of the free parameters along which the fit is unchanged: their own lengths
        // (free chain translations) plus the part absorbing the fixed lengths.
        let mut dir: Vec<f64> = sel
            .params
            .iter()
            .enumerate()
            .map(|(c, p)| match p.quantity {
                Quantity::Length => chain.elements[p.element].value + w[c] / norms[c],
                Quantity::Angle => 0.0,
            })
            .collect();
        let len = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
        if len > 0.0 {
            dir.iter_mut().for_each(|v| *v /= len);
            let weight = (touches.len() as f64).sqrt();
            let known_offsets = model
                .offsets
                .iter()
                .any(|o| !matches!(o, OffsetSpec::Free(_)));
            let cause = if known_offsets {
                "every known plane offset lies along a direction in which a free parameter (a base translation, or d1) shifts the whole robot, so the offsets fix those shifts and nothing fixes the size: the robot and the planes scaled by any common factor about the shifted origin fit the touches equally well"
            } else {
                "no plane offset and no distance between planes is known, so the robot and the planes scaled by any common factor fit the touches equally well"
            };
            unident.push(Unidentifiable {
                index: usize::MAX,
                name: SCALE_NAME.into(),
                why: format!("global length scale: {cause} (and plain least squares would shrink the robot towards zero size); the robot's overall size is held at nominal (the identified length errors have no component along the direction in which all lengths grow in proportion), so every identified length is known only up to one common factor. Give the distance between two parallel planes (such as the faces of a gauge block), or the offset of a plane along whose normal no free parameter shifts the whole robot (an offset along such a shift fixes the shift instead, as the z plane's offset fixes d1; hold the base translations with --params to let known offsets fix the size), to identify it"),
            });
            kinds.push(GaugeKind::Scale);
            scale = Some(ScaleGauge {
                row: dir.iter().map(|v| v * weight).collect(),
                direction: dir,
            });
        }
    }

    // 2. Exact dependencies, plane parameters first.
    // With the scale held, its row takes part in the rank analysis.
    let jac = match &scale {
        None => jac,
        Some(s) => {
            let mut j = jac.clone().insert_row(jac.nrows(), 0.0);
            let last = j.nrows() - 1;
            for (c, v) in s.row.iter().enumerate() {
                j[(last, c)] = *v;
            }
            j
        }
    };
    let keep: Vec<usize> = (0..jac.ncols()).filter(|c| !held.contains(c)).collect();
    let sub = DMatrix::from_fn(jac.nrows(), keep.len(), |r, c| jac[(r, keep[c])]);
    let mut names: Vec<String> = sel.names();
    names.extend(model.names.iter().cloned());
    let sub_names: Vec<String> = keep.iter().map(|&c| names[c].clone()).collect();
    let groups: Vec<_> = sel.params.iter().map(|p| p.group).collect();
    let robot_order = identifiability::priority(&groups);
    let mut priority: Vec<usize> = Vec::new();
    for (k, &c) in keep.iter().enumerate() {
        if c >= ne {
            priority.push(k);
        }
    }
    for &c in &robot_order {
        if let Some(k) = keep.iter().position(|&x| x == c) {
            priority.push(k);
        }
    }
    let analysis = identifiability::analyse(
        &sub,
        &sub_names,
        &priority,
        rows.len(),
        identifiability::DEFAULT_TOLERANCE,
    );
    let kept_cols: Vec<usize> = analysis.identifiable.iter().map(|&k| keep[k]).collect();
    for u in &analysis.unidentifiable {
        let c = keep[u.index];
        if c >= ne {
            // A plane parameter the touches cannot fix (not expected after check_touches).
            held.push(c);
            kinds.push(GaugeKind::Other);
            unident.push(Unidentifiable {
                index: c,
                name: u.name.clone(),
                why: format!("{}: the touches do not determine it", u.why),
            });
            continue;
        }
        let (kind, why) = explain(
            &scaled, &kept_cols, c, ne, sel, chain, touches, model, planes, &u.why,
        );
        held.push(c);
        kinds.push(kind);
        unident.push(Unidentifiable {
            index: c,
            name: u.name.clone(),
            why,
        });
    }
    // The scale first, then the held parameters in parameter order.
    let mut order: Vec<usize> = (0..unident.len()).collect();
    order.sort_by_key(|&i| (unident[i].index != usize::MAX, unident[i].index));
    held.sort_unstable();
    PlaneObservability {
        held,
        unidentifiable: order.iter().map(|&i| unident[i].clone()).collect(),
        kinds: order.iter().map(|&i| kinds[i]).collect(),
        scale,
        analysis,
    }
}

/// Why robot parameter column `c` depends on the kept columns, in the terms of the module
/// documentation.
#[allow(clippy::too_many_arguments)]
fn explain(
    scaled: &DMatrix<f64>,
    kept: &[usize],
    c: usize,
    ne: usize,
    sel: &ParamSet,
    chain: &Chain,
    touches: &Touches,
    model: &PlaneModel,
    planes: &Planes,
    generic: &str,
) -> (GaugeKind, String) {
    let a = DMatrix::from_fn(scaled.nrows(), kept.len(), |r, k| scaled[(r, kept[k])]);
    let b: DVector<f64> = scaled.column(c).into_owned();
    let coef = match a.svd(true, true).solve(&b, 1e-12) {
        Ok(x) => x,
        Err(_) => return (GaugeKind::Other, generic.to_string()),
    };
    let maxc = coef.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let mut robot_terms = false;
    let mut offset_planes: Vec<String> = Vec::new();
    let mut normal_planes: Vec<String> = Vec::new();
    for (k, &col) in kept.iter().enumerate() {
        if coef[k].abs() < 0.05 * maxc || coef[k].abs() < 1e-9 {
            continue;
        }
        if col < ne {
            robot_terms = true;
            continue;
        }
        let slot = col - ne;
        let label = planes.planes[model.owner[slot]].label.clone();
        let list = if model.names[slot].ends_with(".offset") {
            &mut offset_planes
        } else {
            &mut normal_planes
        };
        if !list.contains(&label) {
            list.push(label);
        }
    }
    let name = &sel.params[c].name;
    // The parameter's motion of the tool point at the first touch, as a base-frame axis.
    let el = sel.params[c].element;
    let mut tw = [Twist::default()];
    chain.fk_jacobian(touches.joints(0), &[el], &mut tw);
    let rot = chain.elements[el].op.is_rotation();
    let list = |v: &[String]| v.join(", ");
    if !robot_terms && !normal_planes.is_empty() {
        let axis = axis_words(&tw[0].ang);
        (
            GaugeKind::Rotation,
            format!(
                "turns the whole robot about {axis}, which the unknown orientation of plane{} {} absorbs (moves with {}); give the normal (normal = [...] in the plane file) of a plane whose normal is not along that axis to identify it",
                if normal_planes.len() > 1 { "s" } else { "" },
                list(&normal_planes),
                normal_planes.iter().map(|l| format!("plane.{l}.normal")).collect::<Vec<_>>().join(", ")
            ),
        )
    } else if !robot_terms && !offset_planes.is_empty() && !rot {
        let axis = axis_words(&tw[0].lin);
        (
            GaugeKind::Translation,
            format!(
                "shifts the whole robot along {axis}, which the unknown offset of plane{} {} absorbs (moves with {}); give {} offset in the plane file to identify it",
                if offset_planes.len() > 1 { "s" } else { "" },
                list(&offset_planes),
                offset_planes.iter().map(|l| format!("plane.{l}.offset")).collect::<Vec<_>>().join(", "),
                if offset_planes.len() > 1 { "one of these planes'" } else { "that plane's" }
            ),
        )
    } else {
        (
            GaugeKind::Other,
            format!("{generic}: the touches measure only the probe's distance from the planes, which does not separate {name} from them; add planes of other orientations or touches from more varied configurations"),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::synth::touch_planes;
    use super::super::tests::{puma, table4_robot, GENERAL, KNOWN, ORIENTED};
    use super::*;
    use crate::params;
    use crate::units::Units;
    use rand::SeedableRng;

    /// The paper's three planes with the given plane-file text, analysed for the PUMA's 23.
    pub(crate) fn observe(text: &str) -> PlaneObservability {
        let r = puma();
        let truth = table4_robot().chain();
        let chain = r.chain();
        let sel = params::select(&r, None, "test").unwrap();
        let pl = Planes::from_toml_str(text, "p.toml", Units::default()).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let actual = [
            (Vector3::new(1.0, 0.0, 0.0), -550.0),
            (Vector3::new(0.0, 1.0, 0.0), 300.0),
            (Vector3::new(0.0, 0.0, 1.0), -450.0),
        ];
        let t = touch_planes(&truth, &r.limits_internal(), &actual, 30, 0.0, &mut rng).unwrap();
        let model = PlaneModel::new(&pl, &t, &chain);
        analyse(&chain, &sel, &pl, &t, &model)
    }

    fn names(o: &PlaneObservability) -> Vec<&str> {
        o.unidentifiable.iter().map(|u| u.name.as_str()).collect()
    }

    #[test]
    fn known_planes_identify_everything() {
        let o = observe(KNOWN);
        assert!(o.unidentifiable.is_empty(), "{:?}", o.unidentifiable);
        assert!(o.scale.is_none());
    }

    #[test]
    fn unknown_offsets_leave_scale_and_d1() {
        let o = observe(ORIENTED);
        for u in &o.unidentifiable {
            eprintln!("{}: {}", u.name, u.why);
        }
        let n = names(&o);
        assert!(n.contains(&"d1"), "{n:?}");
        assert_eq!(n.len(), 2, "{n:?}");
        assert!(o.scale.is_some());
        let d1 = &o.unidentifiable[n.iter().position(|s| *s == "d1").unwrap()];
        assert!(
            d1.why.contains("plane.z.offset") && d1.why.contains("base z axis"),
            "{}",
            d1.why
        );
        let su = &o.unidentifiable[0];
        assert_eq!(su.name, SCALE_NAME);
        assert!(su.why.contains("global length scale"), "{}", su.why);
    }

    #[test]
    fn unknown_planes_also_leave_theta1() {
        let o = observe(GENERAL);
        for u in &o.unidentifiable {
            eprintln!("{}: {}", u.name, u.why);
        }
        let n = names(&o);
        assert!(n.contains(&"d1") && n.contains(&"theta1"), "{n:?}");
        assert_eq!(n.len(), 3, "{n:?}");
        let t1 = &o.unidentifiable[n.iter().position(|s| *s == "theta1").unwrap()];
        assert!(
            t1.why.contains("base z axis") && t1.why.contains("normal"),
            "{}",
            t1.why
        );
    }

    #[test]
    fn one_known_offset_or_a_distance_fixes_the_scale() {
        let o =
            observe(&ORIENTED.replace("normal = [1, 0, 0]", "normal = [1, 0, 0]\noffset = -550"));
        assert!(o.scale.is_none(), "{:?}", o.unidentifiable);
        // An offset of zero is not a length: the scale stays free.
        let o = observe(&ORIENTED.replace("normal = [1, 0, 0]", "normal = [1, 0, 0]\noffset = 0"));
        assert!(o.scale.is_some(), "{:?}", o.unidentifiable);
    }
}
