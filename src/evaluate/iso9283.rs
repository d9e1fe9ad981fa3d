//! ISO 9283:1998 pose and distance characteristics of a measured test program (`evaluate
//! --iso9283`).
//!
//! A test program visits a few poses (the standard's P1..P5 of section 6.2, written by `kincal
//! simulate --iso-cube`) for `n` cycles. A log of it names each row's pose in its `id` column and
//! its cycle in a `cycle` column, or repeats the ids (the k-th row of a pose is its k-th cycle).
//! Per pose the standard compares the *attained* positions (the measurements) with the *command*
//! position: here the model's forward kinematics of the joint reading in the measurement frame
//! (the nominal model after its base registration, the calibrated one as identified), so the
//! figures say how well each model predicts where the robot goes. Where the joint readings of a
//! pose differ between cycles the command is the mean of the cycles' commands.
//!
//! - Pose accuracy (section 7.2.1, eqs. 1-3): the barycentre `x-bar` of the attained positions,
//!   `AP_x = x-bar - x_c` (and y, z), `AP_P = sqrt(AP_x^2 + AP_y^2 + AP_z^2)`; for pose logs the
//!   orientation accuracy `AP_a = a-bar - a_c` (and b, c), with `a, b, c` the rotations about x, y,
//!   z (the log's `rx, ry, rz`).
//! - Pose repeatability (section 7.2.2, eqs. 4-7): `l_j` the distance of cycle `j` from the
//!   barycentre, `l-bar` their mean, `S_l = sqrt(sum (l_j - l-bar)^2 / (n - 1))`, `RP_l = l-bar +
//!   3 S_l`; orientation `RP_a = 3 S_a` with `S_a` the sample standard deviation of `a_j` (and b,
//!   c). Repeatability depends only on the attained poses, not on the model. It needs at least two
//!   cycles; with one it is not computable (`None`), never zero.
//! - Distance accuracy and repeatability (section 7.4, eqs. 18-21), between consecutive poses in
//!   order of first appearance, over the cycles both have: `D_j = |P_1j - P_2j|` attained, `D_c` the
//!   command distance, `AD_P = D-bar - D_c`, `RD = 3 S_D` with `S_D` the sample standard deviation
//!   of `D_j` (two cycles or more).

use super::{Measured, ModelSpec, Placement, PointErrors};
use crate::error::{Error, Result};
use crate::kinematics::{rpy_from_matrix, Frame};
use crate::units::Units;
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::PI;

/// The rows of one pose of the test program, in cycle order.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseRows {
    /// The pose's `id`.
    pub id: String,
    /// Its rows, one per cycle.
    pub rows: Vec<usize>,
    /// The cycle label of each row (the `cycle` column, else 1, 2, ...).
    pub cycles: Vec<String>,
}

/// Group a log's rows into poses by their `id` (in order of first appearance); `cycle` is the
/// log's `cycle` column if it has one. Errors: no `id` column (usage), a pose with the same cycle
/// twice (input, at the second row).
pub fn pose_rows(
    meta: &crate::measure::logs::LogMeta,
    cycle: Option<&crate::io::TextColumn>,
) -> Result<Vec<PoseRows>> {
    let Some(ids) = &meta.ids else {
        return Err(Error::Usage(format!(
            "--iso9283 needs to know which pose each row measures: {} has no 'id' column (give \
             the pose in 'id' and the cycle in 'cycle', or repeat the ids, as `kincal simulate \
             --iso-cube` writes)",
            meta.source
        )));
    };
    let mut out: Vec<PoseRows> = Vec::new();
    let mut index = std::collections::HashMap::new();
    for (i, id) in ids.iter().enumerate() {
        let k = *index.entry(id).or_insert_with(|| {
            out.push(PoseRows {
                id: id.to_string(),
                rows: Vec::new(),
                cycles: Vec::new(),
            });
            out.len() - 1
        });
        let p = &mut out[k];
        let label = match cycle {
            Some(c) => c[i].to_string(),
            None => (p.rows.len() + 1).to_string(),
        };
        if let Some(j) = p.cycles.iter().position(|c| *c == label) {
            return Err(Error::input(
                meta.at(i),
                format!(
                    "pose '{id}' has cycle '{label}' twice (first on line {}): each pose is \
                     measured once per cycle; fix the 'cycle' column",
                    meta.lines[p.rows[j]]
                ),
            ));
        }
        p.rows.push(i);
        p.cycles.push(label);
    }
    Ok(out)
}

/// One model's pose accuracy at one pose (section 7.2.1), file units.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PoseAccuracy {
    /// `AP_P`: distance from the barycentre of the attained positions to the command position.
    pub ap_p: f64,
    /// `AP_x = x-bar - x_c`.
    pub ap_x: f64,
    /// `AP_y`.
    pub ap_y: f64,
    /// `AP_z`.
    pub ap_z: f64,
    /// `AP_a = a-bar - a_c` (rotation about x), pose logs only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ap_a: Option<f64>,
    /// `AP_b` (about y).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ap_b: Option<f64>,
    /// `AP_c` (about z).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ap_c: Option<f64>,
}

/// The pose repeatability at one pose (section 7.2.2), file units; `None` fields are not
/// computable (fewer than two cycles).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PoseRepeatability {
    /// `l-bar`: mean distance of the attained positions from their barycentre.
    pub l_bar: f64,
    /// `S_l`: sample standard deviation (n - 1) of those distances.
    pub s_l: Option<f64>,
    /// `RP_l = l-bar + 3 S_l`.
    pub rp_l: Option<f64>,
    /// `RP_a = 3 S_a` (pose logs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rp_a: Option<f64>,
    /// `RP_b`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rp_b: Option<f64>,
    /// `RP_c`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rp_c: Option<f64>,
}

/// The characteristics of one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseFigures {
    /// The pose's id.
    pub id: String,
    /// Cycles measured.
    pub cycles: usize,
    /// Per model (`nominal`, `calibrated`) its accuracy.
    pub accuracy: Vec<(String, PoseAccuracy)>,
    /// Repeatability (model independent).
    pub repeatability: PoseRepeatability,
}

/// Distance accuracy and repeatability between two poses (section 7.4), file units.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceFigures {
    /// The first pose.
    pub from: String,
    /// The second pose.
    pub to: String,
    /// Cycles both were measured in.
    pub cycles: usize,
    /// `D-bar`: mean attained distance.
    pub d_mean: f64,
    /// Per model its command distance `D_c` and `AD_P = D-bar - D_c`.
    pub accuracy: Vec<(String, DistanceAccuracy)>,
    /// `RD = 3 S_D`; `None` with fewer than two cycles.
    pub rd: Option<f64>,
}

/// One model's distance accuracy.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DistanceAccuracy {
    /// `D_c`: the command distance.
    pub d_c: f64,
    /// `AD_P = D-bar - D_c`.
    pub ad_p: f64,
}

/// All ISO 9283 figures of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct Iso9283 {
    /// Units of the figures.
    pub units: Units,
    /// Whether orientation figures are present (pose logs).
    pub orientation: bool,
    /// The model labels, in order.
    pub models: Vec<String>,
    /// Per pose.
    pub poses: Vec<PoseFigures>,
    /// Between consecutive poses.
    pub distances: Vec<DistanceFigures>,
}

impl Iso9283 {
    /// The most cycles of any pose.
    pub fn max_cycles(&self) -> usize {
        self.poses.iter().map(|p| p.cycles).max().unwrap_or(0)
    }
    /// Whether repeatability could be computed for at least one pose.
    pub fn repeatable(&self) -> bool {
        self.poses.iter().any(|p| p.repeatability.rp_l.is_some())
    }
}

/// Sample standard deviation (divisor n - 1); `None` below two values.
fn sample_std(v: &[f64]) -> Option<f64> {
    if v.len() < 2 {
        return None;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    Some((v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt())
}

fn mean(v: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = v.len() as f64;
    v.sum::<f64>() / n
}

fn mean3(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len() as f64
}

/// An angle in (-pi, pi].
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w - 2.0 * PI
    } else {
        w
    }
}

/// The command frames of one model in the measurement frame: its forward kinematics of each
/// row's joints, after the base registration `evaluate` applied to it.
fn command_frames(model: &ModelSpec, errs: &PointErrors, data: &Measured) -> Vec<Frame> {
    let chain = model.robot.chain();
    let t = match (model.base, &errs.registration) {
        (Placement::Register, Some(r)) => r.frame,
        _ => Frame::identity(),
    };
    data.rows().map(|q| t.compose(&chain.fk(q))).collect()
}

/// Orientation angles `a, b, c` of the attained rows of a pose, each unwrapped to within pi of
/// the first cycle's.
fn attained_angles(rs: &[Matrix3<f64>], rows: &[usize]) -> [Vec<f64>; 3] {
    let first = rpy_from_matrix(&rs[rows[0]]);
    let mut out: [Vec<f64>; 3] = Default::default();
    for &i in rows {
        let a = rpy_from_matrix(&rs[i]);
        for k in 0..3 {
            out[k].push(first[k] + wrap(a[k] - first[k]));
        }
    }
    out
}

/// Compute every figure of the standard for the models evaluated on `data` (the `errs` that
/// [`super::point_errors`] found for them, in the same order). `cycle` is the log's `cycle`
/// column.
pub fn analyse(
    models: &[ModelSpec],
    errs: &[PointErrors],
    data: &Measured,
    cycle: Option<&crate::io::TextColumn>,
    units: Units,
) -> Result<Iso9283> {
    let groups = pose_rows(&data.meta, cycle)?;
    let commands: Vec<Vec<Frame>> = models
        .iter()
        .zip(errs)
        .map(|(m, e)| command_frames(m, e, data))
        .collect();
    let len = |v: f64| units.len_out(v);
    let ang = |v: f64| units.ang_out(v);
    let mut poses = Vec::new();
    for g in &groups {
        let attained: Vec<Vector3<f64>> = g.rows.iter().map(|&i| data.positions()[i]).collect();
        let bary = mean3(&attained);
        let angles = data.orientations().map(|rs| attained_angles(rs, &g.rows));
        let mut accuracy = Vec::new();
        for (m, cmd) in models.iter().zip(&commands) {
            let c: Vec<Vector3<f64>> = g.rows.iter().map(|&i| cmd[i].p).collect();
            let ap = bary - mean3(&c);
            let abc = angles.as_ref().map(|att| {
                let mut out = [0.0; 3];
                for (k, o) in out.iter_mut().enumerate() {
                    // Mean over cycles of (attained - command), each wrapped: the standard's
                    // a-bar - a_c where the command is the same in every cycle.
                    *o = mean(
                        g.rows
                            .iter()
                            .enumerate()
                            .map(|(j, &i)| wrap(att[k][j] - rpy_from_matrix(&cmd[i].r)[k])),
                    );
                }
                out
            });
            accuracy.push((
                m.label.to_string(),
                PoseAccuracy {
                    ap_p: len(ap.norm()),
                    ap_x: len(ap.x),
                    ap_y: len(ap.y),
                    ap_z: len(ap.z),
                    ap_a: abc.map(|a| ang(a[0])),
                    ap_b: abc.map(|a| ang(a[1])),
                    ap_c: abc.map(|a| ang(a[2])),
                },
            ));
        }
        let l: Vec<f64> = attained.iter().map(|p| (p - bary).norm()).collect();
        let l_bar = mean(l.iter().copied());
        let s_l = sample_std(&l);
        let rp_ang = |k: usize| {
            angles
                .as_ref()
                .and_then(|a| sample_std(&a[k]))
                .map(|s| ang(3.0 * s))
        };
        poses.push(PoseFigures {
            id: g.id.clone(),
            cycles: g.rows.len(),
            accuracy,
            repeatability: PoseRepeatability {
                l_bar: len(l_bar),
                s_l: s_l.map(len),
                rp_l: s_l.map(|s| len(l_bar + 3.0 * s)),
                rp_a: rp_ang(0),
                rp_b: rp_ang(1),
                rp_c: rp_ang(2),
            },
        });
    }
    let mut distances = Vec::new();
    for w in groups.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        // Rows of the cycles both poses have, in the first pose's cycle order.
        let pairs: Vec<(usize, usize)> = a
            .cycles
            .iter()
            .zip(&a.rows)
            .filter_map(|(c, &i)| b.cycles.iter().position(|d| d == c).map(|k| (i, b.rows[k])))
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let d: Vec<f64> = pairs
            .iter()
            .map(|&(i, j)| (data.positions()[i] - data.positions()[j]).norm())
            .collect();
        let d_mean = mean(d.iter().copied());
        let accuracy = models
            .iter()
            .zip(&commands)
            .map(|(m, cmd)| {
                let d_c = mean(pairs.iter().map(|&(i, j)| (cmd[i].p - cmd[j].p).norm()));
                (
                    m.label.to_string(),
                    DistanceAccuracy {
                        d_c: len(d_c),
                        ad_p: len(d_mean - d_c),
                    },
                )
            })
            .collect();
        distances.push(DistanceFigures {
            from: a.id.clone(),
            to: b.id.clone(),
            cycles: pairs.len(),
            d_mean: len(d_mean),
            accuracy,
            rd: sample_std(&d).map(|s| len(3.0 * s)),
        });
    }
    Ok(Iso9283 {
        units,
        orientation: data.orientations().is_some(),
        models: models.iter().map(|m| m.label.to_string()).collect(),
        poses,
        distances,
    })
}

// ---------------------------------------------------------------------------------------------
// Outputs

/// A JSON object whose keys keep their order.
struct Obj<T>(Vec<(String, T)>);

impl<T: serde::Serialize> serde::Serialize for Obj<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

#[derive(serde::Serialize)]
struct JsonPose<'a> {
    id: &'a str,
    cycles: usize,
    #[serde(flatten)]
    models: Obj<&'a PoseAccuracy>,
    #[serde(flatten)]
    repeatability: &'a PoseRepeatability,
}

#[derive(serde::Serialize)]
struct JsonDistance<'a> {
    from: &'a str,
    to: &'a str,
    cycles: usize,
    d_mean: f64,
    #[serde(flatten)]
    models: Obj<DistanceAccuracy>,
    rd: Option<f64>,
}

#[derive(serde::Serialize)]
struct JsonIso<'a> {
    standard: &'static str,
    poses: usize,
    cycles: usize,
    repeatability_computable: bool,
    pose: Vec<JsonPose<'a>>,
    distance: Vec<JsonDistance<'a>>,
}

/// The JSON block `iso9283` of `evaluate --json`: `standard`, `poses`, `cycles` (the most of any
/// pose), `repeatability_computable`, `pose` (per pose: `id`, `cycles`, one object per model
/// with `ap_p ap_x ap_y ap_z` (and `ap_a ap_b ap_c`), then `l_bar s_l rp_l` (and `rp_a rp_b
/// rp_c`), null where not computable) and `distance` (per consecutive pair: `from to cycles
/// d_mean`, per model `d_c ad_p`, then `rd`).
impl serde::Serialize for Iso9283 {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        JsonIso {
            standard: "ISO 9283:1998",
            poses: self.poses.len(),
            cycles: self.max_cycles(),
            repeatability_computable: self.repeatable(),
            pose: self
                .poses
                .iter()
                .map(|p| JsonPose {
                    id: &p.id,
                    cycles: p.cycles,
                    models: Obj(p.accuracy.iter().map(|(m, a)| (m.clone(), a)).collect()),
                    repeatability: &p.repeatability,
                })
                .collect(),
            distance: self
                .distances
                .iter()
                .map(|d| JsonDistance {
                    from: &d.from,
                    to: &d.to,
                    cycles: d.cycles,
                    d_mean: d.d_mean,
                    models: Obj(d.accuracy.clone()),
                    rd: d.rd,
                })
                .collect(),
        }
        .serialize(s)
    }
}

/// A table cell: 4 decimals (more in m and rad), `n/c` for not computable.
fn cell(v: Option<f64>, dec: usize) -> String {
    match v {
        Some(v) => {
            let s = format!("{v:.dec$}");
            if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
                s[1..].to_string()
            } else {
                s
            }
        }
        None => "n/c".into(),
    }
}

/// Rows of cells for the text and HTML tables: the header and one row per pose. Columns: pose,
/// cycles, per model `AP_P AP_x AP_y AP_z` (and `AP_a AP_b AP_c`), then `RP_l` (and `RP_a RP_b
/// RP_c`).
pub fn pose_table(iso: &Iso9283) -> (Vec<String>, Vec<Vec<String>>) {
    let u = &iso.units;
    let dl = u.decimals(crate::units::Quantity::Length, 4);
    let da = u.decimals(crate::units::Quantity::Angle, 4);
    let mut header = vec!["pose".to_string(), "cycles".to_string()];
    for m in &iso.models {
        for k in ["AP_P", "AP_x", "AP_y", "AP_z"] {
            header.push(format!("{m} {k}"));
        }
        if iso.orientation {
            for k in ["AP_a", "AP_b", "AP_c"] {
                header.push(format!("{m} {k}"));
            }
        }
    }
    header.push("RP_l".into());
    if iso.orientation {
        header.extend(["RP_a", "RP_b", "RP_c"].map(String::from));
    }
    let rows = iso
        .poses
        .iter()
        .map(|p| {
            let mut r = vec![p.id.clone(), p.cycles.to_string()];
            for (_, a) in &p.accuracy {
                for v in [a.ap_p, a.ap_x, a.ap_y, a.ap_z] {
                    r.push(cell(Some(v), dl));
                }
                if iso.orientation {
                    for v in [a.ap_a, a.ap_b, a.ap_c] {
                        r.push(cell(v, da));
                    }
                }
            }
            let rp = &p.repeatability;
            r.push(cell(rp.rp_l, dl));
            if iso.orientation {
                for v in [rp.rp_a, rp.rp_b, rp.rp_c] {
                    r.push(cell(v, da));
                }
            }
            r
        })
        .collect();
    (header, rows)
}

/// Header and rows of the distance table: pair, cycles, `D-bar`, per model `D_c AD_P`, `RD`.
pub fn distance_table(iso: &Iso9283) -> (Vec<String>, Vec<Vec<String>>) {
    let dl = iso.units.decimals(crate::units::Quantity::Length, 4);
    let mut header = vec!["poses".to_string(), "cycles".into(), "D_mean".into()];
    for m in &iso.models {
        header.push(format!("{m} D_c"));
        header.push(format!("{m} AD_P"));
    }
    header.push("RD".into());
    let rows = iso
        .distances
        .iter()
        .map(|d| {
            let mut r = vec![
                format!("{}-{}", d.from, d.to),
                d.cycles.to_string(),
                cell(Some(d.d_mean), dl),
            ];
            for (_, a) in &d.accuracy {
                r.push(cell(Some(a.d_c), dl));
                r.push(cell(Some(a.ad_p), dl));
            }
            r.push(cell(d.rd, dl));
            r
        })
        .collect();
    (header, rows)
}

/// Plain text columns: first left-aligned, the rest right-aligned.
fn render(header: &[String], rows: &[Vec<String>], out: &mut String) {
    let mut w = vec![0usize; header.len()];
    for r in std::iter::once(header).chain(rows.iter().map(|r| r.as_slice())) {
        for (k, c) in r.iter().enumerate() {
            w[k] = w[k].max(c.chars().count());
        }
    }
    for r in std::iter::once(header).chain(rows.iter().map(|r| r.as_slice())) {
        let mut line = String::new();
        for (k, c) in r.iter().enumerate() {
            if k == 0 {
                line.push_str(&format!("{c:<width$}", width = w[0]));
            } else {
                line.push_str(&format!("  {c:>width$}", width = w[k]));
            }
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
}

/// The text section `evaluate --iso9283` appends to its report.
pub fn text(iso: &Iso9283) -> String {
    let u = &iso.units;
    let mut out = format!(
        "ISO 9283:1998 pose characteristics: {} poses, up to {} cycle{}; lengths in {}, angles \
         in {}; command = the model's forward kinematics of the joint reading, attained = \
         measured\n",
        iso.poses.len(),
        iso.max_cycles(),
        if iso.max_cycles() == 1 { "" } else { "s" },
        u.length.name(),
        u.angle.name()
    );
    if !iso.repeatable() {
        out.push_str(
            "  repeatability RP and RD not computable: no pose was measured in more than one \
             cycle (n/c below)\n",
        );
    }
    out.push('\n');
    let (h, r) = pose_table(iso);
    out.push_str("Pose accuracy AP (7.2.1) and repeatability RP (7.2.2)\n");
    render(&h, &r, &mut out);
    if !iso.distances.is_empty() {
        out.push('\n');
        out.push_str("Distance accuracy AD and repeatability RD (7.4), consecutive poses\n");
        let (h, r) = distance_table(iso);
        render(&h, &r, &mut out);
    }
    out.push('\n');
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::logs::LogMeta;

    fn meta(ids: &[&str]) -> LogMeta {
        LogMeta {
            source: "t.csv".into(),
            lines: (2..2 + ids.len() as u64).collect(),
            ids: Some(ids.iter().map(|s| s.to_string()).collect()),
            sets: None,
            regions: None,
            campaigns: None,
            sources: None,
        }
    }

    #[test]
    fn poses_group_by_id_and_cycle() {
        let g = pose_rows(&meta(&["P1", "P2", "P1", "P2", "P3"]), None).unwrap();
        assert_eq!(g.len(), 3);
        assert_eq!(g[0].rows, vec![0, 2]);
        assert_eq!(g[0].cycles, vec!["1", "2"]);
        assert_eq!(g[2].rows, vec![4]);
        let c: crate::io::TextColumn = ["1", "1", "2", "1"].iter().collect();
        let err = pose_rows(&meta(&["A", "B", "A", "A"]), Some(&c)).unwrap_err();
        assert!(err.to_string().contains("t.csv:5") && err.to_string().contains("twice"));
        let no_ids = LogMeta {
            ids: None,
            ..meta(&["a"])
        };
        assert!(matches!(pose_rows(&no_ids, None), Err(Error::Usage(_))));
    }

    #[test]
    fn std_and_wrap() {
        assert_eq!(sample_std(&[1.0]), None);
        assert!((sample_std(&[1.0, 3.0]).unwrap() - 2f64.sqrt()).abs() < 1e-15);
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-0.1) + 0.1).abs() < 1e-15);
        assert!((wrap(2.0 * PI - 0.1) + 0.1).abs() < 1e-12);
    }
}
