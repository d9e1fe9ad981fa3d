//! The measurement kind as a value: [`MeasureKind`] names what a log measures, and
//! [`Measurements`] holds a point or pose log's data and gives its least-squares problem. The
//! identify, evaluate and plan runs, the error-model problem and the log readers all take the
//! kind from here.

use super::tool::ToolMeasurements;
use super::{PointProblem, Points, PoseProblem, Poses};
use crate::kinematics::{rotation_vector, Chain, Frame, Twist};
use crate::solve::Problem;
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

/// What a log measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MeasureKind {
    /// Tool points `x, y, z`.
    Points,
    /// Tool poses `x, y, z, rx, ry, rz`.
    Poses,
    /// Probe touches on constraint planes ([`crate::measure::planes`]).
    Planes,
}

impl MeasureKind {
    /// The kinds a point or pose log can be read as (`--measure` on the command line, in this
    /// order). A new kind of the tool frame is added here and in the arms below.
    pub const LOGS: [MeasureKind; 2] = [MeasureKind::Points, MeasureKind::Poses];

    /// The kind's value on the command line and in reports: `points`, `poses`, `planes`.
    pub fn value(self) -> &'static str {
        match self {
            MeasureKind::Points => "points",
            MeasureKind::Poses => "poses",
            MeasureKind::Planes => "planes",
        }
    }

    /// What a log of this kind holds, in words (the command line's help of the value).
    pub fn about(self) -> &'static str {
        match self {
            MeasureKind::Points => "Tool points x, y, z (orientation columns, if any, are ignored)",
            MeasureKind::Poses => "Tool poses x, y, z, rx, ry, rz",
            MeasureKind::Planes => "Probe touches on constraint planes (a plane column)",
        }
    }

    /// Every measured column of a point or pose log's kinds ([`MeasureKind::LOGS`]), each once:
    /// what a log reader reads before it knows the kind.
    pub fn log_columns() -> Vec<&'static str> {
        let mut all: Vec<&'static str> = Vec::new();
        for k in MeasureKind::LOGS {
            for c in k.columns() {
                if !all.contains(c) {
                    all.push(c);
                }
            }
        }
        all
    }

    /// The kind in the singular, as messages name a log of it ("a pose log").
    pub fn noun(self) -> &'static str {
        match self {
            MeasureKind::Points => "point",
            MeasureKind::Poses => "pose",
            MeasureKind::Planes => "touch",
        }
    }

    /// The measured columns a log of this kind has (besides the joints).
    pub fn columns(self) -> &'static [&'static str] {
        match self {
            MeasureKind::Points => &["x", "y", "z"],
            MeasureKind::Poses => &["x", "y", "z", "rx", "ry", "rz"],
            MeasureKind::Planes => &["plane"],
        }
    }

    /// Whether a log found to be of this kind can be read as `want` (it has every column `want`
    /// reads: a pose log can be read as points, a point log not as poses); else, in words, what
    /// it lacks ("columns rx, ry, rz besides x, y, z").
    pub fn read_as(self, want: MeasureKind) -> Result<(), String> {
        let have = self.columns();
        let (common, missing): (Vec<&str>, Vec<&str>) =
            want.columns().iter().partition(|c| have.contains(c));
        if missing.is_empty() {
            return Ok(());
        }
        Err(if common.is_empty() {
            format!("columns {}", missing.join(", "))
        } else {
            format!(
                "columns {} besides {}",
                missing.join(", "),
                common.join(", ")
            )
        })
    }

    /// The word for its measurements in summaries and evaluation reports: `points`, `poses`,
    /// `touches`.
    pub fn name(self) -> &'static str {
        match self {
            MeasureKind::Points => "points",
            MeasureKind::Poses => "poses",
            MeasureKind::Planes => "touches",
        }
    }
}

impl std::str::FromStr for MeasureKind {
    type Err = String;
    /// A kind by its [`MeasureKind::value`].
    fn from_str(s: &str) -> Result<Self, String> {
        [MeasureKind::Points, MeasureKind::Poses, MeasureKind::Planes]
            .into_iter()
            .find(|k| k.value() == s)
            .ok_or_else(|| format!("unknown measurement kind '{s}' (points, poses or planes)"))
    }
}

/// The measurements of one point or pose log, in internal units.
#[derive(Debug, Clone, PartialEq)]
pub enum Measurements {
    /// Measured tool points.
    Points(Points),
    /// Measured tool poses.
    Poses(Poses),
}

impl Measurements {
    /// The kind.
    pub fn kind(&self) -> MeasureKind {
        match self {
            Measurements::Points(_) => MeasureKind::Points,
            Measurements::Poses(_) => MeasureKind::Poses,
        }
    }
    /// Number of measurements.
    pub fn len(&self) -> usize {
        match self {
            Measurements::Points(p) => p.len(),
            Measurements::Poses(p) => p.len(),
        }
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Joints of measurement `i` (internal units).
    pub fn joints(&self, i: usize) -> &[f64] {
        match self {
            Measurements::Points(p) => p.joints(i),
            Measurements::Poses(p) => p.joints(i),
        }
    }
    /// Measured position `i` (mm).
    pub fn position(&self, i: usize) -> Vector3<f64> {
        match self {
            Measurements::Points(p) => p.p[i],
            Measurements::Poses(p) => p.p[i],
        }
    }
    /// The measured positions (mm), as held.
    pub fn positions(&self) -> &[Vector3<f64>] {
        match self {
            Measurements::Points(p) => &p.p,
            Measurements::Poses(p) => &p.p,
        }
    }
    /// The measured orientations, as held (pose logs; `None` for points).
    pub fn orientations(&self) -> Option<&[Matrix3<f64>]> {
        match self {
            Measurements::Points(_) => None,
            Measurements::Poses(p) => Some(&p.r),
        }
    }
    /// Move the measurements of `rows` by `t` (points and, for poses, orientations).
    pub fn moved(&mut self, rows: &[usize], t: &Frame) {
        match self {
            Measurements::Points(p) => {
                for &i in rows {
                    p.p[i] = t.transform_point(&p.p[i]);
                }
            }
            Measurements::Poses(p) => {
                for &i in rows {
                    p.p[i] = t.transform_point(&p.p[i]);
                    p.r[i] = t.r * p.r[i];
                }
            }
        }
    }
    /// The measurements of several logs, one after the other; `None` when they mix points and poses.
    pub fn concat(parts: &[Measurements]) -> Option<Measurements> {
        let first = parts.first()?;
        match first {
            Measurements::Points(p0) => {
                let mut out = Points::new(p0.dof);
                for p in parts {
                    let Measurements::Points(p) = p else {
                        return None;
                    };
                    out.q.extend_from_slice(&p.q);
                    out.p.extend_from_slice(&p.p);
                }
                out.payload = super::points::concat_payload(parts.iter().map(|m| match m {
                    Measurements::Points(p) => (p.len(), p.payload.as_slice()),
                    Measurements::Poses(p) => (p.len(), p.payload.as_slice()),
                }));
                Some(Measurements::Points(out))
            }
            Measurements::Poses(p0) => {
                let mut out = Poses::new(p0.dof);
                for p in parts {
                    let Measurements::Poses(p) = p else {
                        return None;
                    };
                    out.q.extend_from_slice(&p.q);
                    out.p.extend_from_slice(&p.p);
                    out.r.extend_from_slice(&p.r);
                }
                out.payload = super::points::concat_payload(parts.iter().map(|m| match m {
                    Measurements::Points(p) => (p.len(), p.payload.as_slice()),
                    Measurements::Poses(p) => (p.len(), p.payload.as_slice()),
                }));
                Some(Measurements::Poses(out))
            }
        }
    }
    /// The payload of measurement `i` (a log's `payload` columns), or `None` for the robot
    /// file's.
    pub fn payload(&self, i: usize) -> Option<&crate::measure::payload::Payload> {
        match self {
            Measurements::Points(p) => p.payload(i),
            Measurements::Poses(p) => p.payload(i),
        }
    }
    /// Whether any measurement carries its own payload.
    pub fn has_payload(&self) -> bool {
        match self {
            Measurements::Points(p) => !p.payload.is_empty(),
            Measurements::Poses(p) => !p.payload.is_empty(),
        }
    }
    /// Residual rows per measurement.
    pub fn rows_per_measurement(&self) -> usize {
        match self {
            Measurements::Points(_) => 3,
            Measurements::Poses(_) => 6,
        }
    }
    /// The measurements at `idx`.
    pub fn subset(&self, idx: &[usize]) -> Measurements {
        match self {
            Measurements::Points(p) => Measurements::Points(p.subset(idx)),
            Measurements::Poses(p) => Measurements::Poses(p.subset(idx)),
        }
    }
    /// The measurements of kind `kind` (a kind of [`MeasureKind::LOGS`]) from a log's columns:
    /// `n` rows of joint values `q` (`dof` per row, internal units) and their `payload`, the
    /// measured values from the kind's own columns, each taken from the table by `take` and
    /// converted from the log's `units` by the kind's reader (`Points::from_columns`,
    /// `Poses::from_columns`). A kind that is not a tool-frame log reads as points.
    pub fn from_columns(
        kind: MeasureKind,
        n: usize,
        dof: usize,
        q: Vec<f64>,
        payload: Vec<Option<crate::measure::payload::Payload>>,
        take: &mut dyn FnMut(&str) -> Vec<f64>,
        units: crate::units::Units,
    ) -> Measurements {
        match kind {
            MeasureKind::Poses => {
                Measurements::Poses(Poses::from_columns(n, dof, q, payload, take, units))
            }
            _ => Measurements::Points(Points::from_columns(n, dof, q, payload, take, units)),
        }
    }
    /// Measurements at the joint values `configs` of a robot with `dof` joints, with placeholder
    /// readings (a Jacobian does not depend on them; `kincal plan`): tool points for a kind that
    /// is not a tool-frame log.
    pub fn placeholder(kind: MeasureKind, dof: usize, configs: &[Vec<f64>]) -> Measurements {
        match kind {
            MeasureKind::Poses => {
                let mut p = Poses::new(dof);
                for q in configs {
                    p.push(q, Vector3::zeros(), Matrix3::identity());
                }
                Measurements::Poses(p)
            }
            _ => {
                let mut p = Points::new(dof);
                for q in configs {
                    p.push(q, Vector3::zeros());
                }
                Measurements::Points(p)
            }
        }
    }
    /// Whether the measurements have orientation (the report's orientation errors and weight).
    pub fn has_orientation(&self) -> bool {
        match self {
            Measurements::Points(_) => false,
            Measurements::Poses(_) => true,
        }
    }
    /// The squared position error (mm^2) and orientation error (rad^2; 0 without orientation) of
    /// measurement `i` against the modelled tool frame `f`.
    pub fn squared_errors(&self, i: usize, f: &Frame) -> (f64, f64) {
        let sp = (f.p - self.position(i)).norm_squared();
        match self {
            Measurements::Points(_) => (sp, 0.0),
            Measurements::Poses(p) => (
                sp,
                rotation_vector(&(f.r * p.r[i].transpose())).norm_squared(),
            ),
        }
    }
    /// The residual rows of measurement `i` whose modelled tool frame is `f`
    /// ([`ToolMeasurements::residual`]; `weight` in mm per rad), into `out`
    /// ([`Self::rows_per_measurement`] values).
    pub fn residual(&self, i: usize, f: &Frame, weight: f64, out: &mut [f64]) {
        match self {
            Measurements::Points(p) => p.residual(i, f, weight, out),
            Measurements::Poses(p) => p.residual(i, f, weight, out),
        }
    }
    /// Their Jacobian rows from the tool twist of every free parameter
    /// ([`ToolMeasurements::jacobian`]), row-major.
    pub fn jacobian(&self, tw: &[Twist], weight: f64, jac: &mut [f64]) {
        match self {
            Measurements::Points(_) => Points::jacobian(tw, weight, jac),
            Measurements::Poses(_) => Poses::jacobian(tw, weight, jac),
        }
    }
    /// Column `k` of those rows (`n` columns) from the tool twist `t` of one free parameter
    /// ([`ToolMeasurements::jacobian_column`]), for a Jacobian that is set column by column.
    pub fn jacobian_column(&self, t: &Twist, k: usize, n: usize, weight: f64, jac: &mut [f64]) {
        match self {
            Measurements::Points(_) => Points::jacobian_column(t, k, n, weight, jac),
            Measurements::Poses(_) => Poses::jacobian_column(t, k, n, weight, jac),
        }
    }
    /// The largest residual coordinate to expect ([`ToolMeasurements::magnitude`]).
    pub fn magnitude(&self, weight: f64) -> f64 {
        match self {
            Measurements::Points(p) => p.magnitude(weight),
            Measurements::Poses(p) => p.magnitude(weight),
        }
    }
    /// The tool points of a point log, which a derivative-free search registers onto the model at
    /// every evaluation (Khanesar et al. eq. 8, [`super::RegisteredPoints`]); `None` for other
    /// kinds.
    pub fn registrable_points(&self) -> Option<&Points> {
        match self {
            Measurements::Points(p) => Some(p),
            Measurements::Poses(_) => None,
        }
    }
    /// The least-squares problem of these measurements for the free chain elements `params`;
    /// `weight` is mm per rad for orientation rows.
    pub fn problem<'a>(
        &'a self,
        chain: &'a Chain,
        params: Vec<usize>,
        weight: f64,
    ) -> Box<dyn Problem + 'a> {
        match self {
            Measurements::Points(data) => Box::new(PointProblem {
                chain,
                params,
                data,
                weight: 0.0,
            }),
            Measurements::Poses(data) => Box::new(PoseProblem {
                chain,
                params,
                data,
                weight,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    //! What `Measurements` answers for each kind agrees with that kind's own `Problem`: a new
    //! tool-frame kind's arm is checked by adding its data to `kinds`.
    use super::*;
    use crate::kinematics::{rpy_matrix, Compiled};
    use crate::robot::Robot;
    use rand::SeedableRng;

    #[test]
    fn kinds_parse_by_value_and_say_what_a_log_lacks() {
        for k in [MeasureKind::Points, MeasureKind::Poses, MeasureKind::Planes] {
            assert_eq!(k.value().parse::<MeasureKind>(), Ok(k));
            assert_eq!(k.read_as(k), Ok(()));
        }
        assert!("touches".parse::<MeasureKind>().is_err());
        assert_eq!(MeasureKind::Poses.read_as(MeasureKind::Points), Ok(()));
        assert_eq!(
            MeasureKind::Points.read_as(MeasureKind::Poses),
            Err("columns rx, ry, rz besides x, y, z".to_string())
        );
        assert_eq!(
            MeasureKind::Planes.read_as(MeasureKind::Points),
            Err("columns x, y, z".to_string())
        );
    }

    fn kinds(robot: &Robot) -> Vec<Measurements> {
        let chain = robot.chain();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let qs = crate::simulate::random_configurations(robot, 4, &mut rng);
        let (mut points, mut poses) = (Points::new(robot.dof()), Poses::new(robot.dof()));
        for (k, q) in qs.iter().enumerate() {
            let f = chain.fk(q);
            let off = Vector3::new(0.3, -0.2, 0.1) * (k as f64 + 1.0);
            points.push(q, f.p + off);
            poses.push(
                q,
                f.p + off,
                rpy_matrix([0.01, -0.02, 0.005 * k as f64]) * f.r,
            );
        }
        vec![Measurements::Points(points), Measurements::Poses(poses)]
    }

    #[test]
    fn every_kind_answers_as_its_problem_does() {
        let robot = Robot::from_file(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/robots/ur5.toml"
        )))
        .unwrap();
        let chain = robot.chain();
        let (elements, w) = (vec![2, 5, 9, 14], 400.0);
        for data in kinds(&robot) {
            let kind = data.kind();
            let problem = data.problem(&chain, elements.clone(), w);
            let rows = data.rows_per_measurement();
            assert_eq!(problem.max_rows(), rows, "{kind:?}");
            assert_eq!(problem.blocks(), data.len());
            assert_eq!(problem.magnitude(), data.magnitude(w));
            assert_eq!(
                Measurements::placeholder(kind, 6, &[vec![0.0; 6]]).kind(),
                kind
            );
            assert_eq!(
                data.registrable_points().is_some(),
                kind == MeasureKind::Points
            );
            let mut compiled = Compiled::new(&chain, &elements);
            let mut tw = vec![Twist::default(); elements.len()];
            let x = vec![0.0; elements.len()];
            let mut seen = 0;
            problem.eval(&x, 0..data.len(), true, &mut |i, r, j| {
                let f = compiled.fk_jacobian(data.joints(i), &mut tw);
                let (mut mr, mut mj) = (vec![0.0; rows], vec![0.0; rows * elements.len()]);
                data.residual(i, &f, w, &mut mr);
                data.jacobian(&tw, w, &mut mj);
                assert_eq!(r, &mr[..], "{kind:?} residual {i}");
                assert_eq!(j, &mj[..], "{kind:?} Jacobian {i}");
                // The squared errors are the residual's position rows and its orientation rows
                // over the weight.
                let (sp, sr) = data.squared_errors(i, &f);
                let pos: f64 = r[..3].iter().map(|v| v * v).sum();
                let ori: f64 = r[3..].iter().map(|v| v * v).sum::<f64>() / (w * w);
                assert!(
                    (sp - pos).abs() <= 1e-12 * pos.max(1.0),
                    "{kind:?} {sp} {pos}"
                );
                assert!(
                    (sr - ori).abs() <= 1e-12 * ori.max(1e-6),
                    "{kind:?} {sr} {ori}"
                );
                assert_eq!(data.has_orientation(), sr > 0.0, "{kind:?}");
                seen += 1;
            });
            assert_eq!(seen, data.len());
        }
    }
}
