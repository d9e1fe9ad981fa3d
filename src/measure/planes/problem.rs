//! The joint nonlinear model of probe touches: kinematic errors and the unknown plane parameters
//! estimated together from the residuals `n . p(q) - offset` (one row per touch).
//!
//! Zhong and Lewis eliminate the plane parameters (coplanarity of four touches, eq. 8-13, or
//! differences along a known normal, eq. 14-16); here they are estimated instead, which keeps each
//! touch's residual a distance in mm, lets known offsets and distances between parallel planes
//! enter directly, and makes the Jacobian exact rather than linearised.
//!
//! Plane unknowns, after the kinematic parameters in the parameter vector:
//! - an unknown normal: two parameters `(u, v)` with `n = (n0 + u t1 + v t2) / |n0 + u t1 + v t2|`,
//!   `n0` the best-fit normal of the nominal touches and `t1, t2` orthonormal to it (a chart that
//!   is smooth for any turn below 90 degrees). Two planes joined by a `distance` share one normal.
//! - an unknown offset: one parameter; the second plane of a `distance` has
//!   `offset = offset_first + s d`, with the side `s = +-1` taken from the nominal touches.

use super::{canonical_sign, spread, Planes, Touches};
use crate::kinematics::{Chain, Twist};
use crate::solve::{BlockSink, Problem};
use nalgebra::Vector3;
use std::ops::Range;

/// How one normal (shared by the planes of a `distance`) is known.
#[derive(Debug, Clone, PartialEq)]
pub enum NormalSpec {
    /// Given in the plane file.
    Known(Vector3<f64>),
    /// Identified: `n = normalise(n0 + u t1 + v t2)` with `(u, v)` at `slot, slot + 1` of the
    /// plane parameters.
    Free {
        /// The start normal.
        n0: Vector3<f64>,
        /// First tangent direction.
        t1: Vector3<f64>,
        /// Second tangent direction.
        t2: Vector3<f64>,
        /// Index of `u` among the plane parameters.
        slot: usize,
    },
}

/// How one plane's offset is known.
#[derive(Debug, Clone, PartialEq)]
pub enum OffsetSpec {
    /// Given (directly, or through a distance to a plane of given offset), mm.
    Known(f64),
    /// Identified, at this index among the plane parameters.
    Free(usize),
    /// `offset = plane parameter slot + delta` (second plane of a distance), mm.
    Linked {
        /// The first plane's free offset slot.
        slot: usize,
        /// Signed distance from the first plane along the shared normal.
        delta: f64,
    },
}

/// The plane side of the model: which plane quantities are known, which are parameters, their
/// names and start values.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneModel {
    /// For each plane, its normal group.
    pub group: Vec<usize>,
    /// The normal groups.
    pub normals: Vec<NormalSpec>,
    /// For each plane, its offset.
    pub offsets: Vec<OffsetSpec>,
    /// Names of the plane parameters: `plane.L.normal[1]`, `plane.L.normal[2]`, `plane.L.offset`.
    pub names: Vec<String>,
    /// For each plane parameter, the plane it belongs to (the first plane of a group or distance).
    pub owner: Vec<usize>,
    /// Start values of the plane parameters (zero for normals, best-fit offsets).
    pub start: Vec<f64>,
}

/// Two unit vectors orthogonal to `n` and each other, chosen deterministically.
fn tangents(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if n.x.abs() <= n.y.abs() && n.x.abs() <= n.z.abs() {
        Vector3::x()
    } else if n.y.abs() <= n.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let t1 = n.cross(&a).normalize();
    let t2 = n.cross(&t1);
    (t1, t2)
}

impl PlaneModel {
    /// Build the model from the plane file and the nominal tool points of the touches (used for
    /// start values of unknown normals and offsets, and the side of each distance).
    pub fn new(planes: &Planes, touches: &Touches, nominal: &Chain) -> PlaneModel {
        let np = planes.len();
        let pts: Vec<Vec<Vector3<f64>>> = (0..np)
            .map(|k| {
                touches
                    .on_plane(k)
                    .iter()
                    .map(|&i| nominal.fk(touches.joints(i)).p)
                    .collect()
            })
            .collect();
        let mean = |k: usize| pts[k].iter().sum::<Vector3<f64>>() / (pts[k].len().max(1) as f64);
        // Normal groups: each plane alone, or the two planes of a distance.
        let mut group = vec![usize::MAX; np];
        let mut members: Vec<Vec<usize>> = Vec::new();
        for k in 0..np {
            if group[k] != usize::MAX {
                continue;
            }
            let mut m = vec![k];
            if let Some(d) = planes.distance_of(k) {
                m.push(if d.a == k { d.b } else { d.a });
            }
            for &j in &m {
                group[j] = members.len();
            }
            members.push(m);
        }
        let mut names = Vec::new();
        let mut owner = Vec::new();
        let mut start = Vec::new();
        let mut normals = Vec::new();
        // Orientation of each plane's given normal relative to its group's (+1 or -1).
        let mut flip = vec![1.0; np];
        for m in &members {
            let given = m.iter().find_map(|&k| planes.planes[k].normal);
            match given {
                Some(n) => {
                    for &k in m {
                        if let Some(nk) = planes.planes[k].normal {
                            flip[k] = nk.dot(&n).signum();
                        }
                    }
                    normals.push(NormalSpec::Known(n));
                }
                None => {
                    // Pooled scatter of the members' touches, each about its own centroid.
                    let pooled: Vec<Vector3<f64>> = m
                        .iter()
                        .flat_map(|&k| {
                            let c = mean(k);
                            pts[k].iter().map(move |p| p - c)
                        })
                        .collect();
                    let mut n0 = canonical_sign(spread(&pooled).1);
                    // A known offset fixes the sense of the normal: n . p = offset.
                    if let Some((k, o)) = m
                        .iter()
                        .find_map(|&k| planes.planes[k].offset.map(|o| (k, o)))
                    {
                        if o != 0.0 && n0.dot(&mean(k)).signum() != o.signum() {
                            n0 = -n0;
                        }
                    }
                    let (t1, t2) = tangents(&n0);
                    let label = &planes.planes[m[0]].label;
                    normals.push(NormalSpec::Free {
                        n0,
                        t1,
                        t2,
                        slot: names.len(),
                    });
                    names.push(format!("plane.{label}.normal[1]"));
                    names.push(format!("plane.{label}.normal[2]"));
                    owner.extend([m[0], m[0]]);
                    start.extend([0.0, 0.0]);
                }
            }
        }
        let normal_of = |g: usize| match &normals[g] {
            NormalSpec::Known(n) => *n,
            NormalSpec::Free { n0, .. } => *n0,
        };
        let mut offsets = vec![OffsetSpec::Known(0.0); np];
        for m in &members {
            let n = normal_of(group[m[0]]);
            let known = |k: usize| planes.planes[k].offset.map(|o| o * flip[k]);
            if m.len() == 1 {
                let k = m[0];
                offsets[k] = match known(k) {
                    Some(o) => OffsetSpec::Known(o),
                    None => {
                        let slot = names.len();
                        names.push(format!("plane.{}.offset", planes.planes[k].label));
                        owner.push(k);
                        start.push(n.dot(&mean(k)));
                        OffsetSpec::Free(slot)
                    }
                };
            } else {
                let (a, b) = (m[0], m[1]);
                let d = planes.distance_of(a).expect("pair").value;
                let side = (n.dot(&mean(b)) - n.dot(&mean(a))).signum();
                let delta = if side == 0.0 { d } else { side * d };
                match (known(a), known(b)) {
                    (Some(oa), _) => {
                        offsets[a] = OffsetSpec::Known(oa);
                        offsets[b] = OffsetSpec::Known(oa + delta);
                    }
                    (None, Some(ob)) => {
                        offsets[a] = OffsetSpec::Known(ob - delta);
                        offsets[b] = OffsetSpec::Known(ob);
                    }
                    (None, None) => {
                        let slot = names.len();
                        names.push(format!("plane.{}.offset", planes.planes[a].label));
                        owner.push(a);
                        // Best fit of o_a to both planes' touches.
                        let fa = pts[a].iter().map(|p| n.dot(p));
                        let fb = pts[b].iter().map(|p| n.dot(p) - delta);
                        let all: Vec<f64> = fa.chain(fb).collect();
                        start.push(all.iter().sum::<f64>() / all.len().max(1) as f64);
                        offsets[a] = OffsetSpec::Free(slot);
                        offsets[b] = OffsetSpec::Linked { slot, delta };
                    }
                }
            }
        }
        PlaneModel {
            group,
            normals,
            offsets,
            names,
            owner,
            start,
        }
    }

    /// Number of plane parameters.
    pub fn dim(&self) -> usize {
        self.names.len()
    }

    /// The normal of group `g` at plane parameters `y`, and its derivatives with respect to
    /// `(u, v)` (zero for a known normal).
    pub fn normal(&self, g: usize, y: &[f64]) -> (Vector3<f64>, [Vector3<f64>; 2]) {
        match &self.normals[g] {
            NormalSpec::Known(n) => (*n, [Vector3::zeros(); 2]),
            NormalSpec::Free { n0, t1, t2, slot } => {
                let w = n0 + t1 * y[*slot] + t2 * y[slot + 1];
                let l = w.norm();
                let n = w / l;
                let d = |t: &Vector3<f64>| (t - n * n.dot(t)) / l;
                (n, [d(t1), d(t2)])
            }
        }
    }

    /// The offset of plane `k` at plane parameters `y` (mm).
    pub fn offset(&self, k: usize, y: &[f64]) -> f64 {
        match self.offsets[k] {
            OffsetSpec::Known(o) => o,
            OffsetSpec::Free(s) => y[s],
            OffsetSpec::Linked { slot, delta } => y[slot] + delta,
        }
    }

    /// Plane `k` as `(unit normal, offset)` at plane parameters `y`.
    pub fn plane(&self, k: usize, y: &[f64]) -> (Vector3<f64>, f64) {
        (self.normal(self.group[k], y).0, self.offset(k, y))
    }
}

/// Touch residuals `n_k . p(q) - offset_k` for the chain elements `elements` offset by the first
/// `elements.len()` entries of the parameter vector, followed by the plane parameters of `model`.
pub struct PlaneProblem<'a> {
    /// Nominal chain.
    pub chain: &'a Chain,
    /// Chain elements that are free.
    pub elements: Vec<usize>,
    /// The plane side.
    pub model: &'a PlaneModel,
    /// The touches.
    pub data: &'a Touches,
    /// A gauge row on the kinematic parameters (one extra residual `row . x`, after the touches),
    /// which holds the global length scale when the touches cannot see it
    /// ([`super::observe::ScaleGauge`]).
    pub gauge: Option<Vec<f64>>,
}

impl PlaneProblem<'_> {
    /// Split a parameter vector into kinematic and plane parts.
    pub fn split<'x>(&self, x: &'x [f64]) -> (&'x [f64], &'x [f64]) {
        x.split_at(self.elements.len())
    }
    /// The start vector: zero kinematic errors, the model's plane start values.
    pub fn start(&self) -> Vec<f64> {
        let mut x = vec![0.0; self.elements.len()];
        x.extend_from_slice(&self.model.start);
        x
    }
    /// The signed deviation of every touch from its plane at `x` (the residuals), in log order.
    pub fn deviations(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.data.len()];
        self.eval(x, 0..self.data.len(), false, &mut |i, r, _| {
            if i < out.len() {
                out[i] = r[0]
            }
        });
        out
    }
}

impl Problem for PlaneProblem<'_> {
    fn dim(&self) -> usize {
        self.elements.len() + self.model.dim()
    }
    fn blocks(&self) -> usize {
        self.data.len() + usize::from(self.gauge.is_some())
    }
    fn max_rows(&self) -> usize {
        1
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        let ne = self.elements.len();
        let (xk, y) = self.split(x);
        let chain = self.chain.perturbed(&self.elements, xk);
        let n = self.dim();
        let normals: Vec<_> = (0..self.model.normals.len())
            .map(|g| self.model.normal(g, y))
            .collect();
        let mut tw = vec![Twist::default(); if want_jac { ne } else { 0 }];
        let mut jac = vec![0.0; if want_jac { n } else { 0 }];
        for i in range {
            if i >= self.data.len() {
                let g = self.gauge.as_ref().expect("gauge block");
                let r: f64 = g.iter().zip(xk).map(|(a, b)| a * b).sum();
                if want_jac {
                    jac.iter_mut().for_each(|v| *v = 0.0);
                    jac[..ne].copy_from_slice(g);
                }
                sink(i, &[r], &jac);
                continue;
            }
            let q = self.data.joints(i);
            let k = self.data.plane[i];
            let g = self.model.group[k];
            let (nk, dn) = &normals[g];
            let p = if want_jac {
                chain.fk_jacobian(q, &self.elements, &mut tw).p
            } else {
                chain.fk(q).p
            };
            let r = nk.dot(&p) - self.model.offset(k, y);
            if want_jac {
                jac.iter_mut().for_each(|v| *v = 0.0);
                for (c, t) in tw.iter().enumerate() {
                    jac[c] = nk.dot(&t.lin);
                }
                if let NormalSpec::Free { slot, .. } = self.model.normals[g] {
                    jac[ne + slot] = dn[0].dot(&p);
                    jac[ne + slot + 1] = dn[1].dot(&p);
                }
                match self.model.offsets[k] {
                    OffsetSpec::Known(_) => {}
                    OffsetSpec::Free(s) | OffsetSpec::Linked { slot: s, .. } => jac[ne + s] = -1.0,
                }
            }
            sink(i, &[r], &jac);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::synth::touch_planes;
    use super::super::tests::{puma, table4_robot};
    use super::*;
    use crate::params;
    use crate::units::Units;
    use rand::SeedableRng;

    fn planes(text: &str) -> Planes {
        Planes::from_toml_str(text, "p.toml", Units::default()).unwrap()
    }

    /// Central differences of the residuals of every block against the analytic Jacobian.
    fn check_jacobian(p: &PlaneProblem, x: &[f64]) {
        let n = p.dim();
        let (jac, _) = crate::solve::stacked(p, x, None);
        for c in 0..n {
            let h = 1e-6;
            let mut xp = x.to_vec();
            let mut xm = x.to_vec();
            xp[c] += h;
            xm[c] -= h;
            let (rp, rm) = (
                crate::solve::stacked(p, &xp, None).1,
                crate::solve::stacked(p, &xm, None).1,
            );
            for i in 0..p.blocks() {
                let fd = (rp[i] - rm[i]) / (2.0 * h);
                let an = jac[(i, c)];
                assert!(
                    (fd - an).abs() <= 1e-5 * (1.0 + an.abs()),
                    "column {c} row {i}: analytic {an} vs central difference {fd}"
                );
            }
        }
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let r = puma();
        let truth = table4_robot().chain();
        let (chain, _) = r.compile();
        let sel = params::select(&r, None, "test").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let actual = [
            (Vector3::new(1.0, 0.0, 0.0), -550.0),
            (Vector3::new(0.0, 1.0, 0.0), 300.0),
            (Vector3::new(0.0, 0.0, 1.0), -450.0),
            (Vector3::new(0.0, 0.0, 1.0), -420.0),
        ];
        let t = touch_planes(&truth, &r.limits_internal(), &actual, 8, 0.0, &mut rng).unwrap();
        // Unknown normal with unknown offset, known normal with unknown offset, a distance pair
        // with unknown normal and offsets (a linked offset).
        let pl = planes(
            "[[plane]]\nlabel = \"x\"\n[[plane]]\nlabel = \"y\"\nnormal = [0.0, 1.0, 0.0]\n\
             [[plane]]\nlabel = \"z\"\n[[plane]]\nlabel = \"z2\"\n\
             [[distance]]\nplanes = [\"z\", \"z2\"]\nvalue = 30.0\n",
        );
        let model = PlaneModel::new(&pl, &t, &chain);
        assert_eq!(model.dim(), 2 + 1 + 1 + 2 + 1);
        assert!(matches!(model.offsets[3], OffsetSpec::Linked { delta, .. } if delta == 30.0));
        let prob = PlaneProblem {
            chain: &chain,
            elements: sel.elements(),
            model: &model,
            data: &t,
            gauge: Some((0..sel.len()).map(|i| 0.1 * i as f64).collect()),
        };
        let mut x = prob.start();
        // Away from the start so that every term is exercised.
        for (i, v) in x.iter_mut().enumerate() {
            *v += 1e-3 * ((i * 7 % 5) as f64 - 2.0);
        }
        check_jacobian(&prob, &x);
    }

    #[test]
    fn simulated_touches_lie_on_the_true_planes() {
        let r = puma();
        let truth = table4_robot().chain();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let actual = [(Vector3::new(0.0, 0.0, 1.0), -450.0)];
        let t = touch_planes(&truth, &r.limits_internal(), &actual, 20, 0.0, &mut rng).unwrap();
        assert_eq!(t.len(), 20);
        for i in 0..t.len() {
            let p = truth.fk(t.joints(i)).p;
            assert!((p.z + 450.0).abs() < 1e-8, "{}", p.z);
        }
        // The nominal robot sees them off the plane by millimetres (Table 4 errors are large).
        let nom = r.chain();
        let worst = (0..t.len())
            .map(|i| (nom.fk(t.joints(i)).p.z + 450.0).abs())
            .fold(0.0, f64::max);
        assert!(worst > 1.0, "{worst}");
    }
}
