//! Probe touches on constraint planes (Zhong and Lewis 1996): the plane file, the touch log, and
//! the checks both must pass before any identification.
//!
//! A plane file (TOML, SPEC.md "Plane definitions") has one `[[plane]]` table per label; what is
//! given is known, what is absent is identified:
//!
//! ```toml
//! [[plane]]
//! label = "x"
//! normal = [1.0, 0.0, 0.0]   # optional: known orientation (any length but zero; normalised)
//! offset = -550.0            # optional: known position, normal . p = offset (robot length unit)
//!
//! [[distance]]               # optional, kincal's extension: two parallel planes a known distance
//! planes = ["front", "back"] # apart, such as the faces of a gauge block. The two share one
//! value = 25.0               # normal; which side "back" lies on is taken from the touches.
//! ```
//!
//! A touch log has a `plane` column naming the label and the joints `q1..qN`; `x, y, z`, if
//! present, are the controller's reported TCP and only informational; `id`, `set` and `region`
//! are kept as for any log.

pub mod linear;
pub mod observe;
pub mod problem;
pub mod solvers;
pub mod synth;

use super::logs::{check_joints, meta, LogMeta};
use crate::error::{Error, Location, Result};
use crate::io::{csvlog::joint_names, read_table, Input, LogFormat, Table, TableSpec};
use crate::kinematics::Chain;
use crate::robot::{line_col, Robot};
use crate::units::Units;
use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;
use std::path::Path;
use toml::Spanned;

pub use problem::{PlaneModel, PlaneProblem};

/// One constraint plane `n . p = offset`, in internal units (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    /// The label touches refer to.
    pub label: String,
    /// The unit normal, if known.
    pub normal: Option<Vector3<f64>>,
    /// The offset along the normal (mm), if known. Only given together with `normal` or a
    /// `distance` makes it meaningful; an offset without a normal is still a known quantity of the
    /// plane (its distance from the base origin along its own, identified, normal).
    pub offset: Option<f64>,
    /// Line of its `[[plane]]` table in the file.
    pub line: u64,
}

impl Plane {
    /// Name of its offset parameter: `plane.LABEL.offset`.
    pub fn offset_name(&self) -> String {
        format!("plane.{}.offset", self.label)
    }
    /// Name of its normal parameters: `plane.LABEL.normal`.
    pub fn normal_name(&self) -> String {
        format!("plane.{}.normal", self.label)
    }
}

/// A known distance between two parallel planes (indices into [`Planes::planes`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Distance {
    /// The first plane.
    pub a: usize,
    /// The second plane, parallel to the first, `value` away from it.
    pub b: usize,
    /// The distance (mm, positive).
    pub value: f64,
    /// Line of its `[[distance]]` table.
    pub line: u64,
}

/// The planes of one plane file.
#[derive(Debug, Clone, PartialEq)]
pub struct Planes {
    /// The planes in file order.
    pub planes: Vec<Plane>,
    /// Known distances between parallel planes.
    pub distances: Vec<Distance>,
    /// The file's name, for messages.
    pub source: String,
    /// The units lengths were given in (the robot's).
    pub units: Units,
    /// What reading the file assumed (a normal that is not of unit length), for the summary.
    pub warnings: Vec<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanesToml {
    #[serde(default)]
    plane: Vec<Spanned<PlaneToml>>,
    #[serde(default)]
    distance: Vec<Spanned<DistanceToml>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlaneToml {
    label: Spanned<String>,
    #[serde(default)]
    normal: Option<Spanned<Vec<f64>>>,
    #[serde(default)]
    offset: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DistanceToml {
    planes: Spanned<Vec<String>>,
    value: Spanned<f64>,
}

/// Whether two unit vectors are parallel or antiparallel (within 1e-9 rad).
fn parallel(a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    a.cross(b).norm() < 1e-9
}

impl Planes {
    /// Read and validate a plane file; lengths are in `units` (the robot file's).
    pub fn from_file(path: &Path, units: Units) -> Result<Planes> {
        let text = crate::io::csvlog::read_text_file(path)?;
        Planes::from_toml_str(&text, &path.display().to_string(), units)
    }

    /// Parse and validate plane-file text; `path` names it in messages.
    pub fn from_toml_str(text: &str, path: &str, units: Units) -> Result<Planes> {
        let at = |span: std::ops::Range<usize>, msg: String| {
            let (l, c) = line_col(text, span.start);
            Error::input(Location::at(path, l, c.to_string()), msg)
        };
        let line_of = |span: std::ops::Range<usize>| line_col(text, span.start).0;
        let raw: PlanesToml = toml::from_str(text).map_err(|e| {
            let (l, c) = e.span().map_or((1, 1), |s| line_col(text, s.start));
            Error::input(
                Location::at(path, l, c.to_string()),
                e.message().trim().to_string(),
            )
        })?;
        if raw.plane.is_empty() {
            return Err(Error::input(
                Location::file(path),
                "no [[plane]] tables: a plane file needs at least one plane with a label",
            ));
        }
        let mut planes: Vec<Plane> = Vec::new();
        let mut warnings: Vec<String> = Vec::new();
        for sp in &raw.plane {
            let p = sp.get_ref();
            let label = p.label.get_ref().trim().to_string();
            if label.is_empty()
                || !label
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            {
                return Err(at(
                    p.label.span(),
                    format!("plane label '{label}': use letters, digits, '_' or '-' only (it becomes part of parameter names such as plane.{label}.offset)"),
                ));
            }
            if let Some(prev) = planes.iter().find(|q| q.label == label) {
                return Err(at(
                    p.label.span(),
                    format!(
                        "plane label '{label}' is defined twice (first on line {})",
                        prev.line
                    ),
                ));
            }
            let normal = match &p.normal {
                None => None,
                Some(n) => {
                    let v = n.get_ref();
                    if v.len() != 3 {
                        return Err(at(
                            n.span(),
                            format!(
                                "plane '{label}': normal must have 3 components [nx, ny, nz], found {}",
                                v.len()
                            ),
                        ));
                    }
                    if !v.iter().all(|a| a.is_finite()) {
                        return Err(at(
                            n.span(),
                            format!("plane '{label}': normal must hold finite numbers"),
                        ));
                    }
                    let n3 = Vector3::new(v[0], v[1], v[2]);
                    let len = n3.norm();
                    if len < 1e-9 {
                        return Err(at(
                            n.span(),
                            format!("plane '{label}': normal {v:?} has zero length; give a direction such as [0.0, 0.0, 1.0], or leave it out to identify it"),
                        ));
                    }
                    Some((n3 / len, len))
                }
            };
            let offset = match &p.offset {
                None => None,
                Some(o) => {
                    let v = *o.get_ref();
                    if !v.is_finite() {
                        return Err(at(
                            o.span(),
                            format!("plane '{label}': offset must be a finite number"),
                        ));
                    }
                    // normal . p = offset with a non-unit normal: divide both by its length.
                    let len = normal.map_or(1.0, |(_, l)| l);
                    if (len - 1.0).abs() > 1e-6 {
                        let (l, _) = line_col(text, o.span().start);
                        warnings.push(format!(
                            "{path}:{l}: plane '{label}': the normal has length {len} (not 1), so normal . p = {v} is the plane at {} {} along the unit normal; if {v} is meant as the distance along the normal, write a unit normal",
                            v / len,
                            units.length.name()
                        ));
                    }
                    Some(units.len_in(v) / len)
                }
            };
            planes.push(Plane {
                label,
                normal: normal.map(|(n, _)| n),
                offset,
                line: line_of(sp.span()),
            });
        }
        let mut distances: Vec<Distance> = Vec::new();
        for sd in &raw.distance {
            let d = sd.get_ref();
            let names = d.planes.get_ref();
            if names.len() != 2 {
                return Err(at(
                    d.planes.span(),
                    format!(
                        "distance: planes must name exactly two plane labels, found {}",
                        names.len()
                    ),
                ));
            }
            let mut idx = [0usize; 2];
            for (k, n) in names.iter().enumerate() {
                idx[k] = planes.iter().position(|p| &p.label == n).ok_or_else(|| {
                    at(
                        d.planes.span(),
                        format!(
                            "distance: no plane labelled '{n}'; the planes are {}",
                            planes
                                .iter()
                                .map(|p| p.label.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    )
                })?;
            }
            if idx[0] == idx[1] {
                return Err(at(
                    d.planes.span(),
                    format!(
                        "distance: '{}' is named twice; name two different planes",
                        names[0]
                    ),
                ));
            }
            let v = *d.value.get_ref();
            if !(v.is_finite() && v > 0.0) {
                return Err(at(
                    d.value.span(),
                    format!("distance: value must be a positive number, found {v}"),
                ));
            }
            for &k in &idx {
                if let Some(prev) = distances.iter().find(|x| x.a == k || x.b == k) {
                    return Err(at(
                        d.planes.span(),
                        format!(
                            "distance: plane '{}' is already in the distance on line {}; each plane may be in one distance",
                            planes[k].label, prev.line
                        ),
                    ));
                }
            }
            let (pa, pb) = (&planes[idx[0]], &planes[idx[1]]);
            if let (Some(na), Some(nb)) = (pa.normal, pb.normal) {
                if !parallel(&na, &nb) {
                    return Err(at(
                        d.planes.span(),
                        format!(
                            "distance: planes '{}' and '{}' have normals that are not parallel; a distance is only defined between parallel planes",
                            pa.label, pb.label
                        ),
                    ));
                }
            }
            if pa.offset.is_some() && pb.offset.is_some() {
                return Err(at(
                    d.planes.span(),
                    format!(
                        "distance: planes '{}' and '{}' both have known offsets, which already fix their distance; remove the distance or one offset",
                        pa.label, pb.label
                    ),
                ));
            }
            distances.push(Distance {
                a: idx[0],
                b: idx[1],
                value: units.len_in(v),
                line: line_of(sd.span()),
            });
        }
        Ok(Planes {
            planes,
            distances,
            source: path.to_string(),
            units,
            warnings,
        })
    }

    /// Index of the plane with this label.
    pub fn index(&self, label: &str) -> Option<usize> {
        self.planes.iter().position(|p| p.label == label)
    }

    /// Number of planes.
    pub fn len(&self) -> usize {
        self.planes.len()
    }

    /// True when there are no planes (never for a parsed file).
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty()
    }

    /// The labels, comma-separated, for messages.
    pub fn labels(&self) -> String {
        self.planes
            .iter()
            .map(|p| p.label.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The distance that plane `k` is in, if any.
    pub fn distance_of(&self, k: usize) -> Option<&Distance> {
        self.distances.iter().find(|d| d.a == k || d.b == k)
    }
}

/// Joint readings at probe touches, each labelled with the plane it touched (internal units).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Touches {
    /// Joints per touch.
    pub dof: usize,
    /// Joint values, `dof` per touch.
    pub q: Vec<f64>,
    /// The plane of each touch (index into [`Planes::planes`]).
    pub plane: Vec<usize>,
    /// The controller's reported TCP (`x, y, z`), when the log has it; informational only.
    pub reported: Option<Vec<Vector3<f64>>>,
    /// Lines, `id`, `set`, `region` of each touch.
    pub meta: LogMeta,
    /// Whether the log has payload columns ([`crate::measure::payload::PAYLOAD_COLUMNS`]), which
    /// touches do not read ([`Touches::payload_warning`]).
    pub payload_columns: bool,
}

impl Touches {
    /// An empty set for a robot with `dof` joints.
    pub fn new(dof: usize) -> Self {
        Touches {
            dof,
            ..Default::default()
        }
    }
    /// Number of touches.
    pub fn len(&self) -> usize {
        self.plane.len()
    }
    /// The warning for a touch log with payload columns: touches are fitted and evaluated with
    /// the geometric chain alone (the terms a payload acts through are fitted from point and
    /// pose logs), so the columns change nothing; `None` without them.
    pub fn payload_warning(&self) -> Option<String> {
        self.payload_columns.then(|| {
            format!(
                "{}: the payload column has no effect: touch logs (--planes) are fitted and evaluated with the geometric model, and the compliance and tilt terms a payload acts through are fitted from point and pose logs",
                self.meta.source
            )
        })
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.plane.is_empty()
    }
    /// Joints of touch `i`.
    pub fn joints(&self, i: usize) -> &[f64] {
        &self.q[i * self.dof..(i + 1) * self.dof]
    }
    /// Add one touch (no metadata; used by simulations).
    pub fn push(&mut self, q: &[f64], plane: usize) {
        debug_assert_eq!(q.len(), self.dof);
        self.q.extend_from_slice(q);
        self.plane.push(plane);
    }
    /// The touches at the given indices, in that order.
    pub fn subset(&self, idx: &[usize]) -> Touches {
        let mut out = Touches::new(self.dof);
        for &i in idx {
            out.push(self.joints(i), self.plane[i]);
        }
        out.reported = self
            .reported
            .as_ref()
            .map(|r| idx.iter().map(|&i| r[i]).collect());
        out.meta = if self.meta.lines.len() == self.len() {
            self.meta.subset(idx)
        } else {
            LogMeta {
                source: self.meta.source.clone(),
                ..Default::default()
            }
        };
        out
    }
    /// Indices of the touches on plane `k`, in log order.
    pub fn on_plane(&self, k: usize) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.plane[i] == k).collect()
    }
    /// A message prefix naming the touch's line when known.
    fn where_(&self, i: usize) -> String {
        match self.meta.lines.get(i) {
            Some(l) => format!("{}:{l}", self.meta.source),
            None => format!("{} touch {}", self.meta.source, i + 1),
        }
    }
}

/// Read a touch log: `plane` and `q1..qN` required; `x, y, z`, `id`, `set`, `region` optional.
/// Every label must be one of the plane file's.
pub fn read_touches(input: &Input, robot: &Robot, planes: &Planes) -> Result<Touches> {
    read_touches_with(input, robot, planes, &LogFormat::default())
}

/// [`read_touches`] for a log in another format (column names, separator, units; see
/// `docs/logs.md`).
pub fn read_touches_with(
    input: &Input,
    robot: &Robot,
    planes: &Planes,
    format: &LogFormat,
) -> Result<Touches> {
    let spec = TableSpec::required(&joint_names(robot.dof()))
        .optional(&["x", "y", "z"])
        .optional(&crate::measure::payload::PAYLOAD_COLUMNS)
        .text(&["plane", "id", "set", "region"])
        .with_format(format, robot);
    let table = read_table(input, &spec).map_err(|e| match e {
        Error::Input { location, message } if message.starts_with("missing column 'q") => {
            Error::input(
                location,
                format!(
                    "{message}; the robot '{}' has {} joints",
                    robot.name,
                    robot.dof()
                ),
            )
        }
        e => e,
    })?;
    touches_from_table(&table, robot, planes)
}

/// The touches of a table read with the columns of [`read_touches`].
pub fn touches_from_table(table: &Table, robot: &Robot, planes: &Planes) -> Result<Touches> {
    check_joints(table, robot)?;
    let labels = table.text_col("plane").ok_or_else(|| {
        Error::input(
            Location::line(&table.source, 1),
            format!(
                "missing column 'plane' (the label of the plane each touch is on, one of {} from {}): the header has {}",
                planes.labels(),
                planes.source,
                table.headers.join(",")
            ),
        )
    })?;
    if table.is_empty() {
        return Err(Error::input(
            Location::file(&table.source),
            "the log has a header but no rows",
        ));
    }
    let xyz: Vec<Option<&[f64]>> = ["x", "y", "z"].iter().map(|c| table.get(c)).collect();
    let present = xyz.iter().filter(|c| c.is_some()).count();
    if present != 0 && present != 3 {
        return Err(Error::input(
            Location::line(&table.source, 1),
            "the reported TCP needs all of x, y, z; the header has only some of them",
        ));
    }
    let qn = joint_names(robot.dof());
    let qc: Vec<&[f64]> = qn.iter().map(|n| table.col(n)).collect();
    let u = robot.units;
    let mut t = Touches::new(robot.dof());
    t.payload_columns = crate::measure::payload::PAYLOAD_COLUMNS
        .iter()
        .any(|c| table.get(c).is_some());
    let mut q = vec![0.0; robot.dof()];
    for i in 0..table.len() {
        let label = labels[i].trim();
        let k = planes.index(label).ok_or_else(|| {
            Error::input(
                table.at(i, "plane"),
                if label.is_empty() {
                    format!(
                        "empty plane label: expected one of {} (from {})",
                        planes.labels(),
                        planes.source
                    )
                } else {
                    format!(
                        "touch on plane '{label}', which is not in the plane file {} (its planes are {})",
                        planes.source,
                        planes.labels()
                    )
                },
            )
        })?;
        for (j, c) in qc.iter().enumerate() {
            q[j] = c[i];
        }
        t.push(&robot.joints_in(&q), k);
    }
    if present == 3 {
        let (x, y, z) = (xyz[0].unwrap(), xyz[1].unwrap(), xyz[2].unwrap());
        t.reported = Some(
            (0..table.len())
                .map(|i| Vector3::new(u.len_in(x[i]), u.len_in(y[i]), u.len_in(z[i])))
                .collect(),
        );
    }
    t.meta = meta(table)?;
    Ok(t)
}

/// A touch log (CSV) of `touches`: `id` (`t1`, `t2`, ... unless the touches carry ids), `plane`,
/// `q1..qN` in the robot file's units, `set` if the touches carry one, and, with `reported`, the
/// `x, y, z` that chain (the controller's model) reports. Numbers are written with
/// [`crate::io::fmt_num`] (12 significant digits).
pub fn write_touch_log(
    robot: &Robot,
    planes: &Planes,
    touches: &Touches,
    reported: Option<&Chain>,
) -> String {
    use crate::io::fmt_num;
    let mut head = vec!["id".to_string(), "plane".to_string()];
    head.extend(joint_names(robot.dof()));
    if touches.meta.sets.is_some() {
        head.push("set".into());
    }
    if reported.is_some() {
        head.extend(["x", "y", "z"].map(String::from));
    }
    let mut out = head.join(",");
    out.push('\n');
    let u = robot.units;
    for i in 0..touches.len() {
        let mut row = vec![
            touches
                .meta
                .ids
                .as_ref()
                .map_or(format!("t{}", i + 1), |v| v[i].to_string()),
            planes.planes[touches.plane[i]].label.clone(),
        ];
        row.extend(robot.joints_out(touches.joints(i)).into_iter().map(fmt_num));
        if let Some(s) = &touches.meta.sets {
            row.push(
                match s[i] {
                    super::logs::Split::Train => "train",
                    super::logs::Split::Test => "test",
                }
                .into(),
            );
        }
        if let Some(c) = reported {
            let p = c.fk(touches.joints(i)).p;
            row.extend([p.x, p.y, p.z].map(|v| fmt_num(u.len_out(v))));
        }
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// Fewest touches on one plane: the general linear model needs four consecutive touches for one
/// equation (Zhong and Lewis eq. 12), and a plane of unknown orientation needs three to be defined.
pub const MIN_TOUCHES: usize = 4;

/// The centroid `c` of `points` (the origin for none) and their scatter matrix about it,
/// `sum (p - c)(p - c)^T`: the one place a plane is fitted from (the total least squares normal is
/// its eigenvector of the smallest eigenvalue), used by [`spread`], the start normals of
/// [`problem::PlaneModel`] and `evaluate`'s plane fits.
pub fn scatter(points: &[Vector3<f64>]) -> (Matrix3<f64>, Vector3<f64>) {
    let c = points.iter().sum::<Vector3<f64>>() / points.len().max(1) as f64;
    let mut m = Matrix3::zeros();
    for p in points {
        let d = p - c;
        m += d * d.transpose();
    }
    (m, c)
}

/// A plane normal's sign made deterministic: its largest component is positive.
pub fn canonical_sign(n: Vector3<f64>) -> Vector3<f64> {
    let k = n.iamax();
    if n[k] < 0.0 {
        -n
    } else {
        n
    }
}

/// The spread of points: square roots of the eigenvalues of their covariance, largest first, and
/// the eigenvector of the smallest (the best-fit plane normal).
pub fn spread(points: &[Vector3<f64>]) -> ([f64; 3], Vector3<f64>, Vector3<f64>) {
    let (mut m, c) = scatter(points);
    m /= points.len().max(1) as f64;
    let e = m.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    let s = idx.map(|i| e.eigenvalues[i].max(0.0).sqrt());
    (s, e.eigenvectors.column(idx[2]).into_owned(), c)
}

/// Check touches against the plane file before identification: every plane has at least
/// [`MIN_TOUCHES`] touches, every plane in the file is touched, and the touches of each plane,
/// placed by `chain` (the nominal robot), are not (nearly) collinear: the spread across their
/// best-fit line must be at least 1% of the spread along it. `what` names the data in messages
/// ("the training touches").
pub fn check_touches(touches: &Touches, planes: &Planes, chain: &Chain, what: &str) -> Result<()> {
    let src = &touches.meta.source;
    for (k, p) in planes.planes.iter().enumerate() {
        let idx = touches.on_plane(k);
        if idx.is_empty() {
            return Err(Error::BadData(format!(
                "{src}: plane '{}' (defined in {} line {}) has no touches in {what}; touch it at least {MIN_TOUCHES} times or remove it from the plane file",
                p.label, planes.source, p.line
            )));
        }
        if idx.len() < MIN_TOUCHES {
            return Err(Error::BadData(format!(
                "{src}: plane '{}' has {} touches in {what}; at least {MIN_TOUCHES} are needed (first at {})",
                p.label,
                idx.len(),
                touches.where_(idx[0])
            )));
        }
        let pts: Vec<Vector3<f64>> = idx.iter().map(|&i| chain.fk(touches.joints(i)).p).collect();
        let (s, _, _) = spread(&pts);
        if s[1] < 0.01 * s[0] || s[0] < 1e-6 {
            return Err(Error::BadData(format!(
                "{src}: the {} touches on plane '{}' in {what} are nearly collinear (spread {:.3} mm along their line, {:.3} mm across it); touch the plane at points spread over an area",
                idx.len(),
                p.label,
                s[0],
                s[1]
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests;
