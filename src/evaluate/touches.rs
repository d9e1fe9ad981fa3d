//! Touch logs: the deviation of each probe touch from its constraint plane (Zhong and Lewis,
//! Tables 3, 5 and 7).
//!
//! The deviation of a touch is `n . p - offset`, where `p` is the model's tool point at the touch's
//! joints and `(n, offset)` the plane with unit normal `n`. What the plane file gives is used as
//! known; what it leaves out is fitted to the model's touch points by least squares (each model
//! gets its own fit): a missing offset is the mean of `n . p`; a missing normal with a known offset
//! is the unit `n` minimising `sum (n . p_i - offset)^2`; a plane with neither is the total least
//! squares plane through the centroid.

use super::stats::AxisStats;
use super::{groups, FitRows, Group, ModelSpec, Placement};
use crate::error::{Error, Result};
use crate::measure::planes::{canonical_sign, scatter, Planes, Touches};
use crate::robot::Robot;
use crate::units::Units;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// What was fitted of a plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Fitted {
    /// Nothing: normal and offset are from the plane file.
    None,
    /// The offset, along the known normal.
    Offset,
    /// The normal, for the known offset.
    Normal,
    /// Both (total least squares plane).
    Both,
}

/// The plane a model's touches are compared with.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneUsed {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Offset (mm).
    pub offset: f64,
    /// What was fitted.
    pub fitted: Fitted,
    /// Touches it was fitted on (0 when nothing was fitted).
    pub fit_rows: usize,
    /// The other plane of a `[[distance]]` this plane is in: its normal is shared and its
    /// offset follows from the other's where that is known.
    pub distance_to: Option<usize>,
}

fn collinear(points: &[Vector3<f64>]) -> bool {
    if points.len() < 3 {
        return true;
    }
    let (m, _) = scatter(points);
    let mut ev: Vec<f64> = SymmetricEigen::new(m).eigenvalues.iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    ev[1] <= 1e-12 * ev[0].max(1e-300)
}

/// The total least squares plane through `points`: the centroid and the eigenvector of the
/// smallest eigenvalue of the scatter matrix. `None` for fewer than 3 or collinear points.
pub fn fit_plane(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, f64)> {
    if collinear(points) {
        return None;
    }
    let (m, c) = scatter(points);
    let e = SymmetricEigen::new(m);
    let k = e.eigenvalues.imin();
    let n = canonical_sign(e.eigenvectors.column(k).into_owned());
    Some((n, n.dot(&c)))
}

/// The unit normal `n` minimising `sum (n . p_i - offset)^2` for a known offset: the
/// trust-region subproblem `min n^T A n - 2 offset b^T n` on the unit sphere, `A = sum p p^T`,
/// `b = sum p`, solved in the eigenbasis of `A` by bisection on the secular equation
/// `sum g_k^2 / (mu_k - lambda)^2 = 1`, `lambda < mu_min` (the hard case handled explicitly).
/// `None` for fewer than 3 or collinear points.
pub fn fit_normal(points: &[Vector3<f64>], offset: f64) -> Option<Vector3<f64>> {
    if collinear(points) {
        return None;
    }
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for p in points {
        a += p * p.transpose();
        b += p;
    }
    let e = SymmetricEigen::new(a);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| e.eigenvalues[i].total_cmp(&e.eigenvalues[j]));
    let mu: Vec<f64> = order.iter().map(|&k| e.eigenvalues[k]).collect();
    let v: Vec<Vector3<f64>> = order
        .iter()
        .map(|&k| e.eigenvectors.column(k).into_owned())
        .collect();
    let g: Vec<f64> = v.iter().map(|vk| vk.dot(&b) * offset).collect();
    let norm2 = |lambda: f64| -> f64 {
        (0..3)
            .map(|k| {
                let den = mu[k] - lambda;
                if den <= 0.0 {
                    f64::INFINITY
                } else {
                    (g[k] / den).powi(2)
                }
            })
            .sum()
    };
    let scale = mu[2].abs().max(1e-300);
    let gnorm = (g.iter().map(|x| x * x).sum::<f64>()).sqrt();
    // Hard case: the component along the smallest eigenvector vanishes and the remaining
    // components reach less than unit length at lambda = mu_min.
    let tail: f64 = (1..3)
        .map(|k| {
            let den = mu[k] - mu[0];
            if den <= 1e-14 * scale {
                if g[k].abs() <= 1e-14 * gnorm.max(1e-300) {
                    0.0
                } else {
                    f64::INFINITY
                }
            } else {
                (g[k] / den).powi(2)
            }
        })
        .sum();
    if g[0].abs() <= 1e-12 * gnorm.max(1e-300) * scale.sqrt() && tail < 1.0 {
        let mut n = v[0] * (1.0 - tail).sqrt();
        for k in 1..3 {
            let den = mu[k] - mu[0];
            if den > 1e-14 * scale {
                n += v[k] * (g[k] / den);
            }
        }
        return Some(canonical_sign(n));
    }
    let (mut lo, mut hi) = (mu[0] - gnorm - scale * 1e-12 - 1.0, mu[0]);
    for _ in 0..300 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if norm2(mid) > 1.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let lambda = lo;
    let mut n = Vector3::zeros();
    for k in 0..3 {
        n += v[k] * (g[k] / (mu[k] - lambda));
    }
    Some(n / n.norm())
}

/// The errors of one model on every touch.
#[derive(Debug, Clone, PartialEq)]
pub struct TouchErrors {
    /// `nominal` or `calibrated`.
    pub label: String,
    /// The robot file.
    pub file: String,
    /// The plane each touch was compared with, per plane of the plane file (`None` for planes
    /// without touches).
    pub planes: Vec<Option<PlaneUsed>>,
    /// Signed deviation `n . p - offset` per touch (mm).
    pub dev: Vec<f64>,
    /// The model's tool point per touch (mm).
    pub points: Vec<Vector3<f64>>,
}

/// The rows of plane `k` to fit on: its fit rows, or all its rows if it has none among them.
fn fit_rows_of(data: &Touches, k: usize, fit: &FitRows) -> Vec<usize> {
    let all = data.on_plane(k);
    let rows: Vec<usize> = all
        .iter()
        .copied()
        .filter(|i| fit.rows.binary_search(i).is_ok())
        .collect();
    if rows.is_empty() {
        all
    } else {
        rows
    }
}

/// Two parallel planes a known distance apart (a `[[distance]]` of the plane file), fitted
/// together: one normal `n` (known from either plane, or the smallest-eigenvalue direction of
/// the summed within-plane scatter, the least-squares normal of two parallel planes with free
/// offsets), and offsets `c_a`, `c_b = c_a + s * value` along it, `s` the side of `b` seen in
/// the touches; a known offset fixes the other, otherwise `c_a` is the least-squares mean.
fn fit_pair(
    planes: &Planes,
    a: usize,
    b: usize,
    value: f64,
    pa: &[Vector3<f64>],
    pb: &[Vector3<f64>],
) -> Option<(PlaneUsed, PlaneUsed)> {
    let (da, db) = (&planes.planes[a], &planes.planes[b]);
    let known = da.normal.or(db.normal);
    let n = match known {
        Some(n) => n,
        None => {
            let all: Vec<Vector3<f64>> = pa.iter().chain(pb).copied().collect();
            if collinear(pa) && collinear(pb) || collinear(&all) {
                return None;
            }
            let e = SymmetricEigen::new(scatter(pa).0 + scatter(pb).0);
            canonical_sign(e.eigenvectors.column(e.eigenvalues.imin()).into_owned())
        }
    };
    // Each plane's own normal is +-n; a known offset refers to the plane's own normal.
    let sigma = |d: &crate::measure::planes::Plane| match d.normal {
        Some(m) if m.dot(&n) < 0.0 => -1.0,
        _ => 1.0,
    };
    let (sa, sb) = (sigma(da), sigma(db));
    let mean = |pts: &[Vector3<f64>]| pts.iter().map(|p| n.dot(p)).sum::<f64>() / pts.len() as f64;
    let s = if mean(pb) >= mean(pa) { 1.0 } else { -1.0 };
    let (ca, cb) = match (da.offset, db.offset) {
        (Some(oa), Some(ob)) => (sa * oa, sb * ob),
        (Some(oa), None) => (sa * oa, sa * oa + s * value),
        (None, Some(ob)) => (sb * ob - s * value, sb * ob),
        (None, None) => {
            let sum: f64 = pa.iter().map(|p| n.dot(p)).sum::<f64>()
                + pb.iter().map(|p| n.dot(p) - s * value).sum::<f64>();
            let ca = sum / (pa.len() + pb.len()) as f64;
            (ca, ca + s * value)
        }
    };
    let fitted = |d: &crate::measure::planes::Plane| match (known.is_some(), d.offset.is_some()) {
        (true, true) => Fitted::None,
        (true, false) => Fitted::Offset,
        (false, true) => Fitted::Normal,
        (false, false) => Fitted::Both,
    };
    let rows = pa.len() + pb.len();
    let used = |d, sg: f64, c: f64, other| {
        let f = fitted(d);
        PlaneUsed {
            normal: n * sg,
            offset: c * sg,
            fitted: f,
            fit_rows: if f == Fitted::None { 0 } else { rows },
            distance_to: Some(other),
        }
    };
    Some((used(da, sa, ca, b), used(db, sb, cb, a)))
}

/// The deviations of one model's touch points from their planes, fitting what the plane file
/// leaves unknown on the fit rows of each plane (all rows of the plane if it has no train rows).
pub fn touch_errors(
    model: &ModelSpec,
    data: &Touches,
    planes: &Planes,
    fit: &FitRows,
) -> Result<TouchErrors> {
    debug_assert_eq!(model.base, Placement::AsGiven);
    let kin = crate::model::record::kinematics(model.robot);
    let points: Vec<Vector3<f64>> = (0..data.len()).map(|i| kin.fk(data.joints(i)).p).collect();
    let bad = |label: &str, what: &str, n: usize| {
        Error::BadData(format!(
            "{}: plane '{label}': cannot fit its {what} for the {} model to {n} touches: they are \
             fewer than 3 or lie on one line; give the {what} in the plane file {} or touch the \
             plane at more spread-out points",
            data.meta.source, model.label, planes.source
        ))
    };
    let mut used: Vec<Option<PlaneUsed>> = vec![None; planes.len()];
    for d in &planes.distances {
        let (ra, rb) = (fit_rows_of(data, d.a, fit), fit_rows_of(data, d.b, fit));
        if ra.is_empty() || rb.is_empty() {
            continue; // handled as single planes below
        }
        let pa: Vec<Vector3<f64>> = ra.iter().map(|&i| points[i]).collect();
        let pb: Vec<Vector3<f64>> = rb.iter().map(|&i| points[i]).collect();
        let (ua, ub) = fit_pair(planes, d.a, d.b, d.value, &pa, &pb).ok_or_else(|| {
            bad(
                &format!(
                    "{}' and '{}",
                    planes.planes[d.a].label, planes.planes[d.b].label
                ),
                "common normal",
                pa.len() + pb.len(),
            )
        })?;
        used[d.a] = Some(ua);
        used[d.b] = Some(ub);
    }
    for (k, pd) in planes.planes.iter().enumerate() {
        if used[k].is_some() {
            continue;
        }
        let rows = fit_rows_of(data, k, fit);
        if rows.is_empty() {
            continue;
        }
        let pts: Vec<Vector3<f64>> = rows.iter().map(|&i| points[i]).collect();
        let pu = match (pd.normal, pd.offset) {
            (Some(n), Some(d)) => PlaneUsed {
                normal: n,
                offset: d,
                fitted: Fitted::None,
                fit_rows: 0,
                distance_to: None,
            },
            (Some(n), None) => PlaneUsed {
                normal: n,
                offset: pts.iter().map(|p| n.dot(p)).sum::<f64>() / pts.len() as f64,
                fitted: Fitted::Offset,
                fit_rows: pts.len(),
                distance_to: None,
            },
            (None, Some(d)) => PlaneUsed {
                normal: fit_normal(&pts, d).ok_or_else(|| bad(&pd.label, "normal", pts.len()))?,
                offset: d,
                fitted: Fitted::Normal,
                fit_rows: pts.len(),
                distance_to: None,
            },
            (None, None) => {
                let (n, d) = fit_plane(&pts).ok_or_else(|| bad(&pd.label, "plane", pts.len()))?;
                PlaneUsed {
                    normal: n,
                    offset: d,
                    fitted: Fitted::Both,
                    fit_rows: pts.len(),
                    distance_to: None,
                }
            }
        };
        used[k] = Some(pu);
    }
    let dev = points
        .iter()
        .zip(&data.plane)
        .map(|(p, &k)| {
            let pu = used[k].as_ref().expect("plane with touches");
            pu.normal.dot(p) - pu.offset
        })
        .collect();
    Ok(TouchErrors {
        label: model.label.to_string(),
        file: model.robot.path.clone(),
        planes: used,
        dev,
        points,
    })
}

/// Deviation statistics of one plane over some rows, in file units: `mean` and `std` of the
/// signed deviation and `max` of its absolute value (Zhong and Lewis's avg., stdev., max.),
/// plus `mae` and `rms`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PlaneSummary {
    /// Touches.
    pub count: usize,
    /// Statistics of the signed deviation.
    #[serde(flatten)]
    pub stats: AxisStats,
}

impl TouchErrors {
    /// Per plane (in plane-list order, planes without rows in `rows` left out) the statistics over
    /// `rows`, converted to file units.
    pub fn summary(
        &self,
        rows: &[usize],
        plane_of: &[usize],
        u: &Units,
    ) -> Vec<(usize, PlaneSummary)> {
        let k = u.len_out(1.0);
        let mut out = Vec::new();
        for p in 0..self.planes.len() {
            let vals: Vec<f64> = rows
                .iter()
                .filter(|&&i| plane_of[i] == p)
                .map(|&i| self.dev[i])
                .collect();
            if let Some(s) = AxisStats::of(vals.iter().copied()) {
                out.push((
                    p,
                    PlaneSummary {
                        count: vals.len(),
                        stats: s.scaled(k),
                    },
                ));
            }
        }
        out
    }
}

/// Everything `evaluate` found on a touch log.
#[derive(Debug, Clone, PartialEq)]
pub struct TouchReport {
    /// The nominal robot's name.
    pub robot: String,
    /// The log's name.
    pub log: String,
    /// Units of the report.
    pub units: Units,
    /// The plane file.
    pub planes: Planes,
    /// Plane index per row.
    pub plane_of: Vec<usize>,
    /// Row metadata.
    pub meta: crate::measure::logs::LogMeta,
    /// The rows fitted on.
    pub fit: FitRows,
    /// Nominal first, then calibrated.
    pub models: Vec<TouchErrors>,
    /// The breakdowns.
    pub groups: Vec<Group>,
}

/// Evaluate the models on a touch log.
pub fn evaluate_touches(
    nominal: &Robot,
    models: &[ModelSpec],
    data: &Touches,
    planes: &Planes,
    log: &str,
) -> Result<TouchReport> {
    let fit = FitRows::of(&data.meta);
    let errs = models
        .iter()
        .map(|m| touch_errors(m, data, planes, &fit))
        .collect::<Result<Vec<_>>>()?;
    Ok(TouchReport {
        robot: nominal.name.clone(),
        log: log.to_string(),
        units: nominal.units,
        planes: planes.clone(),
        plane_of: data.plane.clone(),
        groups: groups(&data.meta),
        meta: data.meta.clone(),
        fit,
        models: errs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spread(n: Vector3<f64>, d: f64) -> Vec<Vector3<f64>> {
        // Points on the plane n . p = d (unit n) plus a deterministic out-of-plane wobble.
        let u = n.cross(&Vector3::new(0.3, 0.5, 0.7)).normalize();
        let w = n.cross(&u);
        (0..12)
            .map(|i| {
                let f = i as f64;
                n * (d + 0.01 * (f * 1.7).sin()) + u * (100.0 * (f * 0.9).cos()) + w * (f * 15.0)
            })
            .collect()
    }

    #[test]
    fn tls_plane_recovers_an_exact_plane() {
        let n = Vector3::new(1.0, -2.0, 0.5).normalize();
        let mut pts = spread(n, -550.0);
        for (i, p) in pts.iter_mut().enumerate() {
            *p -= n * (0.01 * (i as f64 * 1.7).sin()); // exactly on the plane
        }
        let (nf, d) = fit_plane(&pts).unwrap();
        let s = nf.dot(&n).signum();
        assert!((nf * s - n).norm() < 1e-12);
        assert!((d * s + 550.0).abs() < 1e-9);
        assert!(fit_plane(&pts[..2]).is_none());
    }

    #[test]
    fn normal_for_known_offset_minimises_the_sum_of_squares() {
        let n = Vector3::new(0.2, 0.1, 1.0).normalize();
        let pts = spread(n, 300.0);
        let nf = fit_normal(&pts, 300.0).unwrap();
        assert!((nf.norm() - 1.0).abs() < 1e-12);
        let cost = |m: Vector3<f64>| pts.iter().map(|p| (m.dot(p) - 300.0).powi(2)).sum::<f64>();
        let c0 = cost(nf);
        // Every nearby unit vector does at least as well: a local minimum on the sphere.
        for k in 0..50 {
            let t = k as f64 * 0.7;
            let dir = Vector3::new(t.sin(), t.cos(), (2.0 * t).sin());
            let m = (nf + dir * 1e-4).normalize();
            assert!(cost(m) >= c0 - 1e-9, "{} < {}", cost(m), c0);
        }
        assert!((nf - n).norm() < 1e-3);
        // Offset zero through the origin: the smallest-eigenvalue direction (the hard case).
        let pts0: Vec<Vector3<f64>> = (0..5)
            .map(|i| Vector3::new(i as f64, (i * i) as f64, 0.0))
            .collect();
        let n0 = fit_normal(&pts0, 0.0).unwrap();
        assert!((n0 - Vector3::z()).norm() < 1e-12, "{n0}");
    }

    #[test]
    fn parallel_planes_share_a_normal_and_their_distance() {
        use crate::units::Units;
        // Faces x = 10 and x = 35 of a block; touches exactly on them.
        let face = |x: f64| -> Vec<Vector3<f64>> {
            (0..5)
                .map(|i| Vector3::new(x, 10.0 * i as f64, (i * i) as f64))
                .collect()
        };
        let (pa, pb) = (face(10.0), face(35.0));
        let text = "[[plane]]\nlabel = \"front\"\n[[plane]]\nlabel = \"back\"\n\
                    [[distance]]\nplanes = [\"front\", \"back\"]\nvalue = 25.0\n";
        let planes = Planes::from_toml_str(text, "p.toml", Units::default()).unwrap();
        let (ua, ub) = fit_pair(&planes, 0, 1, 25.0, &pa, &pb).unwrap();
        assert!((ua.normal - Vector3::x()).norm() < 1e-12, "{}", ua.normal);
        assert_eq!(ua.normal, ub.normal);
        assert!((ua.offset - 10.0).abs() < 1e-9 && (ub.offset - 35.0).abs() < 1e-9);
        assert_eq!((ua.fitted, ub.distance_to), (Fitted::Both, Some(0)));
        // With the back face 1 mm further than the distance allows, the least-squares offsets
        // split the difference: 10.5 and 35.5.
        let (ua, ub) = fit_pair(&planes, 0, 1, 25.0, &pa, &face(36.0)).unwrap();
        assert!((ua.offset - 10.5).abs() < 1e-9 && (ub.offset - 35.5).abs() < 1e-9);
        // A known offset on the front fixes the back: 10 + 25.
        let text = text.replace(
            "label = \"front\"",
            "label = \"front\"\nnormal = [-1.0, 0.0, 0.0]\noffset = -10.0",
        );
        let planes = Planes::from_toml_str(&text, "p.toml", Units::default()).unwrap();
        let (ua, ub) = fit_pair(&planes, 0, 1, 25.0, &pa, &face(36.0)).unwrap();
        assert!((ua.normal + Vector3::x()).norm() < 1e-12 && (ua.offset + 10.0).abs() < 1e-12);
        assert!((ub.normal - ua.normal).norm() < 1e-12);
        assert!((ub.offset + 35.0).abs() < 1e-9, "{}", ub.offset);
        assert_eq!((ua.fitted, ub.fitted), (Fitted::None, Fitted::Offset));
    }
}
