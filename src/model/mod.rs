//! Non-geometric error-model terms: joint-angle error maps and gravity compliance (docs/models.md).
//!
//! Every term family maps the commanded joints `q` (mm, rad) to a joint correction that is LINEAR
//! in its coefficients, `dq_j(q) = sum_k c_k phi_k(q)`; the robot then sits at
//! `q_eff = q + dq(q)` and its tool at `chain.fk(q_eff)`. The derivative of the tool pose with
//! respect to a coefficient is therefore exact and cheap: the joint Jacobian column of joint `j`
//! at `q_eff` times `phi_k(q)` ([`apply`]). Families:
//!
//! - harmonics on joint `j`: `sin(k q_j)`, `cos(k q_j)` (names `q3.s1`, `q3.c1`);
//! - uniform cubic B-splines over the joint's fitted range ([`spline`], names `q2.spline.7`);
//! - gravity compliance: the gravity torque about joint `j` of lumped unit masses at the origins
//!   of the links it carries and at the tool point ([`compliance`], names `c2.m3`, `c2.tool`).
//! - link tilts: rotations about the two other axes of joint `j`'s frame, proportional to the
//!   gravity moments of the same masses about them (names `t2x.m3`, `t2y.tool`); they turn the
//!   chain instead of correcting a joint variable ([`apply`], [`ErrorModel::fk`]).
//!
//! Maps hold only over the joint ranges they were fitted on: outside them they contribute zero
//! (the geometry, compliance and tilts stay) and [`ErrorModel::outside`] names the joint.

pub mod compliance;
pub mod problem;
pub mod record;
/// The `--model` grammar, which a robot file's `[model] terms` is written in (it sits in `robot/`,
/// below `model/`, with the record of the `[model]` table).
pub use crate::robot::spec;
pub mod spline;
pub mod summary;

pub use problem::ModelProblem;
pub use spec::{ModelSpec, TermSpec};

use crate::error::{Error, Result};
use crate::kinematics::{Chain, Frame, Op, Twist};
use crate::robot::{JointType, Param, ParamGroup, Robot};
use crate::units::Quantity;
use compliance::{Anchor, GravityChain, Mass, Payload};
use nalgebra::Vector3;
use spline::Knots;

/// How one family's basis is computed.
#[derive(Debug, Clone, PartialEq)]
pub enum Basis {
    /// `sin(k q_j)`, `cos(k q_j)` for each order, interleaved `s1 c1 s2 c2 ...`.
    Harmonics {
        /// The orders.
        orders: Vec<u32>,
    },
    /// Uniform cubic B-splines.
    Spline {
        /// Their knots.
        knots: Knots,
    },
    /// Gravity torque of the masses of each coefficient.
    Compliance {
        /// For each coefficient, the masses whose torque it multiplies.
        masses: Vec<Vec<Mass>>,
    },
    /// A link tilt: the gravity torque of the masses about axis `axis` of the joint's frame
    /// (the frame before the joint's element), turning everything from that frame on about the
    /// same axis.
    Tilt {
        /// The axis of the joint's frame (0 = x, 1 = y, 2 = z), one the joint does not move about.
        axis: usize,
        /// For each coefficient, the masses whose torque it multiplies.
        masses: Vec<Vec<Mass>>,
    },
}

/// One term family acting on one joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Family {
    /// The 0-based joint whose variable it corrects.
    pub joint: usize,
    /// Its basis.
    pub basis: Basis,
    /// Index of its first coefficient in [`ErrorModel::terms`].
    pub first: usize,
    /// Number of coefficients.
    pub count: usize,
    /// The joint range (rad) a map was fitted on; `None` for compliance (valid everywhere).
    pub range: Option<[f64; 2]>,
}

/// One coefficient.
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    /// Its parameter name (`q3.s1`, `q2.spline.7`, `c2.tool`).
    pub name: String,
    /// The 0-based joint it corrects.
    pub joint: usize,
    /// Quantity of the joint correction: angle (rad) for revolute joints, length for prismatic.
    pub quantity: Quantity,
    /// True for joint-angle maps (harmonics, splines): regularised towards zero and valid only
    /// over the fitted range.
    pub map: bool,
    /// For a link tilt, the axis (0 = x, 1 = y, 2 = z) of the joint's frame it turns about; the
    /// coefficient then turns the link instead of correcting the joint variable.
    pub tilt: Option<usize>,
}

/// The terms of a robot beyond its chain, with their coefficients (internal units: rad or mm per
/// basis unit; compliances per N m).
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorModel {
    /// The spec it was built from.
    pub spec: ModelSpec,
    /// Families in spec order, joint by joint.
    pub families: Vec<Family>,
    /// Every coefficient, family by family.
    pub terms: Vec<Term>,
    /// Coefficient values.
    pub coef: Vec<f64>,
    /// The nominal chain the compliance torques are computed on.
    pub gravity: GravityChain,
    /// Joint ranges the maps were fitted on (rad or mm), per joint.
    pub ranges: Vec<[f64; 2]>,
    /// The link tilts the model has: `(joint, axis of the joint's frame)`, in chain order.
    pub tilts: Vec<(usize, usize)>,
    /// Whether the compliance and tilt torques include a payload (the robot file gives link
    /// masses or a `[model.payload]`, so each joint has one coefficient on the torque of every
    /// mass it carries): a log row's payload then replaces [`ErrorModel::payload`] for that row.
    /// With lumped unit masses a payload has no coefficient of its own and is not used.
    pub carries_payload: bool,
    /// The payload of `[model.payload]` (internal units), used for rows without their own.
    pub payload: Option<Payload>,
}

/// How far (rad or mm) outside its fitted range a joint value still counts as inside: a range's
/// end written to a file and read back, or a log printed with fewer digits, must not switch a map
/// off at the configuration it was fitted on.
pub const RANGE_TOLERANCE: f64 = 1e-9;

fn inside([lo, hi]: [f64; 2], x: f64) -> bool {
    x >= lo - RANGE_TOLERANCE && x <= hi + RANGE_TOLERANCE
}

/// The default gravity direction: -z of the robot base frame.
pub fn default_gravity() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -1.0)
}

/// The nominal chain of `robot` without its base, for compliance torques.
pub fn gravity_chain(robot: &Robot, gravity: Vector3<f64>) -> GravityChain {
    let mut r = robot.clone();
    r.base = [0.0; 6];
    let (chain, params) = r.compile();
    let row_end = (0..robot.dof())
        .map(|j| {
            params
                .iter()
                .filter(|p| p.group == ParamGroup::Joint(j))
                .map(|p| p.element)
                .max()
                .unwrap_or(chain.joint_elements[j])
        })
        .collect();
    GravityChain {
        chain,
        row_end,
        gravity: gravity.normalize(),
        revolute: robot
            .joints
            .iter()
            .map(|j| j.kind == JointType::Revolute)
            .collect(),
    }
}

fn joints_of(spec_joints: &Option<Vec<usize>>, robot: &Robot, maps: bool) -> Result<Vec<usize>> {
    let n = robot.dof();
    match spec_joints {
        None => Ok((0..n)
            .filter(|&j| !maps || robot.joints[j].kind == JointType::Revolute)
            .collect()),
        Some(list) => {
            for &j in list {
                if j >= n {
                    return Err(Error::Usage(format!(
                        "--model names joint {} but {} has {n} joints",
                        j + 1,
                        robot.name
                    )));
                }
                if maps && robot.joints[j].kind != JointType::Revolute {
                    return Err(Error::Usage(format!(
                        "--model puts a joint-angle map on joint {}, which is prismatic; maps are for revolute joints",
                        j + 1
                    )));
                }
            }
            Ok(list.clone())
        }
    }
}

/// The masses each compliance or tilt coefficient of joint `j` multiplies, and the suffix of its
/// name: with known masses (`mass`, `com`, `[model.payload]`) ONE list of the link masses the
/// joint carries (links `j..`; the payload is added per row by [`ErrorModel::basis_with`]) and
/// no suffix; otherwise one lumped unit mass per link origin from `j` on (`.m3`) and one at the
/// tool point (`.tool`).
fn mass_lists(robot: &Robot, j: usize) -> (Vec<Vec<Mass>>, Vec<String>) {
    let n = robot.dof();
    if let Some(rec) = robot.model.as_ref().filter(|m| m.has_masses()) {
        let len = |c: [f64; 3]| {
            Vector3::new(
                robot.units.len_in(c[0]),
                robot.units.len_in(c[1]),
                robot.units.len_in(c[2]),
            )
        };
        let list: Vec<Mass> = (j..n)
            .filter_map(|k| {
                rec.masses.get(k).copied().flatten().map(|(m, c)| Mass {
                    anchor: Anchor::Link(k),
                    offset: len(c),
                    mass: m,
                })
            })
            .collect();
        return (vec![list], vec![String::new()]);
    }
    let mut masses = Vec::new();
    let mut names = Vec::new();
    for k in j..n {
        masses.push(vec![Mass {
            anchor: Anchor::Link(k),
            offset: Vector3::zeros(),
            mass: 1.0,
        }]);
        names.push(format!(".m{}", k + 1));
    }
    masses.push(vec![Mass {
        anchor: Anchor::Tool,
        offset: Vector3::zeros(),
        mass: 1.0,
    }]);
    names.push(".tool".to_string());
    (masses, names)
}

impl ErrorModel {
    /// Build the terms of `spec` on `robot` (its nominal geometry gives the compliance torques),
    /// with maps covering the joint `ranges` (internal units, one per joint) and coefficients zero.
    /// Spline spacings are in the robot file's angle unit.
    pub fn build(robot: &Robot, spec: &ModelSpec, ranges: &[[f64; 2]]) -> Result<ErrorModel> {
        let g = robot
            .model
            .as_ref()
            .and_then(|m| m.gravity)
            .map_or_else(default_gravity, Vector3::from);
        let gravity = gravity_chain(robot, g);
        let known = robot.model.as_ref().filter(|m| m.has_masses());
        let carries_payload = known.is_some();
        let payload = known.and_then(|m| m.payload).map(|(m, c)| Payload {
            mass: m,
            centre: Vector3::new(
                robot.units.len_in(c[0]),
                robot.units.len_in(c[1]),
                robot.units.len_in(c[2]),
            ),
        });
        let mut families = Vec::new();
        let mut terms: Vec<Term> = Vec::new();
        let quantity = |j: usize| match robot.joints[j].kind {
            JointType::Revolute => Quantity::Angle,
            JointType::Prismatic => Quantity::Length,
        };
        let mut push =
            |joint: usize, basis: Basis, names: Vec<String>, families: &mut Vec<Family>| {
                let first = terms.len();
                let count = names.len();
                let map = matches!(basis, Basis::Harmonics { .. } | Basis::Spline { .. });
                let tilt = match basis {
                    Basis::Tilt { axis, .. } => Some(axis),
                    _ => None,
                };
                for name in names {
                    terms.push(Term {
                        name,
                        joint,
                        // A tilt turns a link: an angle per N m whatever the joint.
                        quantity: if tilt.is_some() {
                            Quantity::Angle
                        } else {
                            quantity(joint)
                        },
                        map,
                        tilt,
                    });
                }
                families.push(Family {
                    joint,
                    basis,
                    first,
                    count,
                    range: map.then(|| ranges[joint]),
                });
            };
        for t in &spec.terms {
            match t {
                TermSpec::Compliance { joints } => {
                    for j in joints_of(joints, robot, false)? {
                        let (masses, suffixes) = mass_lists(robot, j);
                        let names = suffixes.iter().map(|s| format!("c{}{s}", j + 1)).collect();
                        push(j, Basis::Compliance { masses }, names, &mut families);
                    }
                }
                TermSpec::Tilt { joints } => {
                    for j in joints_of(joints, robot, false)? {
                        let own = gravity.chain.elements[gravity.chain.joint_elements[j]]
                            .op
                            .axis();
                        for axis in (0..3).filter(|&a| a != own) {
                            let (masses, suffixes) = mass_lists(robot, j);
                            let letter = ["x", "y", "z"][axis];
                            let names = suffixes
                                .iter()
                                .map(|s| format!("t{}{letter}{s}", j + 1))
                                .collect();
                            let basis = Basis::Tilt { axis, masses };
                            push(j, basis, names, &mut families);
                        }
                    }
                }
                TermSpec::Harmonics { orders, joints } => {
                    for j in joints_of(joints, robot, true)? {
                        let names = orders
                            .iter()
                            .flat_map(|k| [format!("q{}.s{k}", j + 1), format!("q{}.c{k}", j + 1)])
                            .collect();
                        let basis = Basis::Harmonics {
                            orders: orders.clone(),
                        };
                        push(j, basis, names, &mut families);
                    }
                }
                TermSpec::Spline { spacing, joints } => {
                    let h = robot.units.ang_in(*spacing);
                    for j in joints_of(joints, robot, true)? {
                        let [lo, hi] = ranges[j];
                        let turn = std::f64::consts::TAU;
                        let span = if hi - lo >= turn * (1.0 - 1e-9) {
                            turn
                        } else {
                            hi - lo
                        };
                        let intervals = span / h;
                        if intervals.is_nan()
                            || intervals > spline::MAX_INTERVALS as f64 * (1.0 + 1e-9)
                        {
                            let unit = robot.units.angle.name();
                            return Err(Error::Usage(format!(
                                "--model spline:{} puts {} knot intervals on joint {} (its range spans {} {unit}); at most {}: give a knot spacing of at least {} {unit}",
                                crate::io::fmt_num(*spacing),
                                crate::io::fmt_num((span / h).ceil()),
                                j + 1,
                                crate::io::fmt_num(robot.units.ang_out(span)),
                                spline::MAX_INTERVALS,
                                crate::io::fmt_num(
                                    robot.units.ang_out(span / spline::MAX_INTERVALS as f64)
                                ),
                            )));
                        }
                        let knots = Knots::cover(lo, hi, h);
                        let names = (0..knots.count())
                            .map(|i| format!("q{}.spline.{i}", j + 1))
                            .collect();
                        push(j, Basis::Spline { knots }, names, &mut families);
                    }
                }
            }
        }
        let n = terms.len();
        let mut seen = std::collections::BTreeSet::new();
        for t in &terms {
            if !seen.insert(t.name.as_str()) {
                return Err(Error::Usage(format!(
                    "--model '{spec}' gives coefficient {} twice (two terms of one family on the same joint); name each joint once",
                    t.name
                )));
            }
        }
        let mut tilts: Vec<(usize, usize)> = terms
            .iter()
            .filter_map(|t| t.tilt.map(|a| (t.joint, a)))
            .collect();
        tilts.sort_unstable();
        tilts.dedup();
        Ok(ErrorModel {
            spec: spec.clone(),
            families,
            terms,
            coef: vec![0.0; n],
            gravity,
            ranges: ranges.to_vec(),
            tilts,
            carries_payload,
            payload,
        })
    }

    /// Number of coefficients.
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// True when there are no coefficients.
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Whether any family needs the nominal frames (compliance).
    fn needs_pose(&self) -> bool {
        self.families
            .iter()
            .any(|f| matches!(f.basis, Basis::Compliance { .. } | Basis::Tilt { .. }))
    }

    /// Whether a log row's payload changes this model's basis (it has compliance or tilt terms
    /// whose torques include the payload).
    pub fn uses_payload(&self) -> bool {
        self.carries_payload && self.needs_pose()
    }

    /// The non-zero basis values at commanded joints `q`: `(coefficient index, phi)`, appended
    /// to `out` (cleared first). Maps outside their fitted range contribute nothing. The
    /// torques include the robot file's payload, if any ([`ErrorModel::basis_with`]).
    pub fn basis(&self, q: &[f64], out: &mut Vec<(usize, f64)>) {
        self.basis_with(q, None, out);
    }

    /// [`ErrorModel::basis`] for a row carrying its own payload `payload` (`None`: the robot
    /// file's `[model.payload]`, or none). With known masses the compliance and tilt torques are
    /// those of the links a joint carries plus the payload's at the tool (Judd and Knasinski
    /// 1990, eq. 9, with the payload among the masses); with lumped unit masses the payload is
    /// not used.
    pub fn basis_with(&self, q: &[f64], payload: Option<&Payload>, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let pose = self.needs_pose().then(|| self.gravity.pose(q));
        let load = if self.carries_payload {
            payload.or(self.payload.as_ref()).map(|p| [p.as_mass()])
        } else {
            None
        };
        for f in &self.families {
            let x = q[f.joint];
            if let Some(r) = f.range {
                if !inside(r, x) {
                    continue;
                }
            }
            match &f.basis {
                Basis::Harmonics { orders } => {
                    for (i, &k) in orders.iter().enumerate() {
                        let (s, c) = crate::kinematics::trig::sin_cos(k as f64 * x);
                        out.push((f.first + 2 * i, s));
                        out.push((f.first + 2 * i + 1, c));
                    }
                }
                Basis::Spline { knots } => {
                    if let Some(b) = knots.basis(x) {
                        for (i, v) in b {
                            out.push((f.first + i, v));
                        }
                    }
                }
                Basis::Compliance { masses } => {
                    let pose = pose.as_ref().expect("pose computed for compliance");
                    for (i, m) in masses.iter().enumerate() {
                        let mut tau = self.gravity.torque(pose, f.joint, m);
                        if let Some(p) = &load {
                            tau += self.gravity.torque(pose, f.joint, p);
                        }
                        out.push((f.first + i, tau));
                    }
                }
                Basis::Tilt { axis, masses } => {
                    let pose = pose.as_ref().expect("pose computed for tilts");
                    for (i, m) in masses.iter().enumerate() {
                        let mut tau = self.gravity.moment(pose, f.joint, m, *axis);
                        if let Some(p) = &load {
                            tau += self.gravity.moment(pose, f.joint, p, *axis);
                        }
                        out.push((f.first + i, tau));
                    }
                }
            }
        }
    }

    /// The joint correction `dq(q)` with coefficients `coef`, added to `q` in place.
    /// Link tilts (entries with [`Term::tilt`]) are not joint corrections and are skipped.
    pub fn add_correction(&self, q: &mut [f64], basis: &[(usize, f64)], coef: &[f64]) {
        for &(i, phi) in basis {
            if self.terms[i].tilt.is_none() {
                q[self.terms[i].joint] += coef[i] * phi;
            }
        }
    }

    /// The tilt angles (rad) of [`ErrorModel::tilts`] for the basis values `basis` and
    /// coefficients `coef`, as `(element of chain the tilt acts before, axis, angle)`.
    pub fn tilt_angles(
        &self,
        chain: &Chain,
        basis: &[(usize, f64)],
        coef: &[f64],
    ) -> Vec<(usize, usize, f64)> {
        let mut out: Vec<(usize, usize, f64)> = self
            .tilts
            .iter()
            .map(|&(j, a)| (chain.joint_elements[j], a, 0.0))
            .collect();
        for &(i, phi) in basis {
            let t = &self.terms[i];
            if let Some(a) = t.tilt {
                let s = self
                    .tilts
                    .iter()
                    .position(|&x| x == (t.joint, a))
                    .expect("tilt listed at build");
                out[s].2 += coef[i] * phi;
            }
        }
        out
    }

    /// The tool frame of `chain` with this model at commanded joints `q`: the chain at
    /// `q + dq(q)` with the link tilts turned in.
    pub fn fk(&self, chain: &Chain, q: &[f64]) -> Frame {
        self.fk_with(chain, q, None)
    }

    /// [`ErrorModel::fk`] for a row with its own payload (`None`: the robot file's).
    pub fn fk_with(&self, chain: &Chain, q: &[f64], payload: Option<&Payload>) -> Frame {
        let mut b = Vec::new();
        self.basis_with(q, payload, &mut b);
        let mut qe = q.to_vec();
        self.add_correction(&mut qe, &b, &self.coef);
        if self.tilts.is_empty() {
            return chain.fk(&qe);
        }
        let tilts = self.tilt_angles(chain, &b, &self.coef);
        tilted_fk(chain, &qe, &tilts)
    }

    /// The chain with the link tilts at commanded joints `q` turned in as fixed elements (an
    /// `Rx`/`Ry`/`Rz` before each tilted joint's element), for inverse kinematics; the chain
    /// itself when the model has no tilts.
    pub fn tilted_chain(&self, chain: &Chain, q: &[f64]) -> Chain {
        self.tilted_chain_with(chain, q, None)
    }

    /// [`ErrorModel::tilted_chain`] for a row with its own payload (`None`: the robot file's).
    pub fn tilted_chain_with(&self, chain: &Chain, q: &[f64], payload: Option<&Payload>) -> Chain {
        if self.tilts.is_empty() {
            return chain.clone();
        }
        let mut b = Vec::new();
        self.basis_with(q, payload, &mut b);
        let tilts = self.tilt_angles(chain, &b, &self.coef);
        let mut elements = Vec::with_capacity(chain.elements.len() + tilts.len());
        for (k, e) in chain.elements.iter().enumerate() {
            for &(at, axis, v) in &tilts {
                if at == k {
                    elements.push(crate::kinematics::Element {
                        op: [Op::Rx, Op::Ry, Op::Rz][axis],
                        value: v,
                        joint: None,
                    });
                }
            }
            elements.push(e.clone());
        }
        Chain::new(elements)
    }

    /// The effective joints `q + dq(q)` of commanded joints `q`.
    pub fn effective(&self, q: &[f64]) -> Vec<f64> {
        self.effective_with(q, None)
    }

    /// [`ErrorModel::effective`] for a row with its own payload (`None`: the robot file's).
    pub fn effective_with(&self, q: &[f64], payload: Option<&Payload>) -> Vec<f64> {
        let mut b = Vec::new();
        self.basis_with(q, payload, &mut b);
        let mut qe = q.to_vec();
        self.add_correction(&mut qe, &b, &self.coef);
        qe
    }

    /// Turn effective joints into commanded ones in place: the `q_cmd` with
    /// `q_cmd + dq(q_cmd) = q_eff`, by the fixed point `q_cmd <- q_eff - dq(q_cmd)` (a contraction
    /// while `|d dq / dq| < 1`, which joint errors of arcseconds to milliradians satisfy by far).
    /// Returns whether it converged to 1e-13.
    pub fn commanded(&self, q: &mut [f64]) -> bool {
        self.commanded_with(q, None)
    }

    /// [`ErrorModel::commanded`] for a row with its own payload (`None`: the robot file's).
    pub fn commanded_with(&self, q: &mut [f64], payload: Option<&Payload>) -> bool {
        let target = q.to_vec();
        let mut b = Vec::new();
        for _ in 0..100 {
            self.basis_with(q, payload, &mut b);
            let mut next = target.clone();
            for &(i, phi) in &b {
                if self.terms[i].tilt.is_none() {
                    next[self.terms[i].joint] -= self.coef[i] * phi;
                }
            }
            let step = next
                .iter()
                .zip(q.iter())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            q.copy_from_slice(&next);
            if step <= 1e-13 {
                return true;
            }
        }
        false
    }

    /// The joints (0-based) and fitted ranges of the maps that `q` lies outside of.
    pub fn outside(&self, q: &[f64]) -> Vec<(usize, [f64; 2])> {
        let mut out: Vec<(usize, [f64; 2])> = Vec::new();
        for f in &self.families {
            if let Some(r) = f.range {
                if !inside(r, q[f.joint]) && !out.iter().any(|o| o.0 == f.joint) {
                    out.push((f.joint, r));
                }
            }
        }
        out
    }

    /// The coefficients as named parameters (group [`ParamGroup::Term`], `element` = coefficient
    /// index), for selection, identifiability and reports.
    pub fn params(&self) -> Vec<Param> {
        self.terms
            .iter()
            .enumerate()
            .map(|(i, t)| Param {
                name: t.name.clone(),
                quantity: t.quantity,
                element: i,
                group: ParamGroup::Term(t.joint),
                id: crate::robot::ParamId::Term(i),
            })
            .collect()
    }
}

/// Default ridge strength on the map and compliance coefficients (`identify --ridge-maps`; for a
/// compliance at the largest torque it sees, [`problem::torque_scales`]): each coefficient is
/// pulled towards zero as strongly as by this many extra measurements with the robot's reach as
/// lever (docs/models.md).
pub const DEFAULT_RIDGE_MAPS: f64 = 0.1;

/// The prior-row weight (mm per coefficient unit) of ridge strength `lambda` on a robot of reach
/// `reach` (mm): `sqrt(lambda) * reach`.
pub fn ridge_weight(lambda: f64, reach: f64) -> f64 {
    lambda.max(0.0).sqrt() * reach
}

impl ErrorModel {
    /// The terms of `spec` with maps over the joint ranges of `train` (rounded through the robot
    /// file's units, so that the calibrated file reads back to the same model).
    pub fn for_data(
        robot: &Robot,
        spec: &ModelSpec,
        train: &crate::measure::Measurements,
    ) -> Result<ErrorModel> {
        let ranges = joint_ranges(robot.dof(), train.len(), |i| train.joints(i).to_vec());
        let ranges = record::internal_ranges(robot, &record::file_ranges(robot, &ranges));
        ErrorModel::build(robot, spec, &ranges)
    }
}

/// The joint ranges of a set of configurations (internal units), per joint.
pub fn joint_ranges(
    dof: usize,
    configs: usize,
    joints: impl Fn(usize) -> Vec<f64>,
) -> Vec<[f64; 2]> {
    let mut r = vec![[f64::INFINITY, f64::NEG_INFINITY]; dof];
    for i in 0..configs {
        for (j, v) in joints(i).into_iter().enumerate() {
            r[j][0] = r[j][0].min(v);
            r[j][1] = r[j][1].max(v);
        }
    }
    for x in r.iter_mut() {
        if x[0] > x[1] || x[0].is_nan() || x[1].is_nan() {
            *x = [0.0, 0.0];
        }
    }
    r
}

/// A chain and its error model: what every command evaluates.
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    /// The (calibrated) chain.
    pub chain: Chain,
    /// Its non-geometric terms, if any.
    pub model: Option<ErrorModel>,
}

impl Kinematics {
    /// A purely geometric model.
    pub fn geometric(chain: Chain) -> Self {
        Kinematics { chain, model: None }
    }

    /// The tool frame at commanded joints `q`: `chain.fk(q + dq(q))`.
    pub fn fk(&self, q: &[f64]) -> Frame {
        self.fk_with(q, None)
    }

    /// [`Kinematics::fk`] for a row with its own payload (`None`: the robot file's).
    pub fn fk_with(&self, q: &[f64], payload: Option<&Payload>) -> Frame {
        match &self.model {
            None => self.chain.fk(q),
            Some(m) => m.fk_with(&self.chain, q, payload),
        }
    }

    /// The effective joints the chain sees at commanded `q`.
    pub fn effective(&self, q: &[f64]) -> Vec<f64> {
        match &self.model {
            None => q.to_vec(),
            Some(m) => m.effective(q),
        }
    }

    /// Whether a log row's payload changes what this model computes.
    pub fn uses_payload(&self) -> bool {
        self.model.as_ref().is_some_and(ErrorModel::uses_payload)
    }
}

/// The tool frame at commanded joints `q` (with the row's payload, `None` for the robot file's)
/// of `chain` with `model` (coefficients `coef`), and the
/// derivatives of the tool pose: first with respect to the chain elements `elements` (their
/// values), then with respect to the coefficients `free` (indices into the model's terms), written
/// to `out` in that order. `basis` and `joint_tw` are scratch buffers.
///
/// With `q_eff = q + sum_k c_k phi_k(q)`, `d tool / d c_k = J_joint(j_k)(q_eff) phi_k(q)`: the
/// basis depends only on the commanded joints (and the nominal chain), so this is exact. A link
/// tilt `t = sum_k c_k phi_k(q)` is a rotation `R_a(t)` about axis `a` of joint `j`'s frame,
/// inserted before the joint's element; its column is that rotation's (the axis `u` in the world
/// and `u x (p_tool - o)`, the closed form of [`Chain::fk_jacobian`]) times `phi_k(q)`.
#[allow(clippy::too_many_arguments)]
pub fn apply(
    chain: &Chain,
    model: &ErrorModel,
    coef: &[f64],
    q: &[f64],
    payload: Option<&Payload>,
    elements: &[usize],
    free: &[Option<usize>],
    which: &mut Vec<usize>,
    basis: &mut Vec<(usize, f64)>,
    tw: &mut Vec<Twist>,
    out: &mut [Twist],
) -> Frame {
    model.basis_with(q, payload, basis);
    if out.is_empty() {
        return apply_basis(chain, model, coef, q, basis, None);
    }
    let f = apply_basis(chain, model, coef, q, basis, Some((elements, which, tw)));
    let ne = elements.len();
    out[..ne].copy_from_slice(&tw[..ne]);
    for o in out[ne..].iter_mut() {
        *o = Twist::default();
    }
    for &(i, phi) in basis.iter() {
        if let Some(col) = free[i] {
            let jt = term_twist(model, chain, tw, ne, i);
            out[ne + col] = Twist {
                lin: jt.lin * phi,
                ang: jt.ang * phi,
            };
        }
    }
    f
}

/// [`apply`] from the basis values `basis` at `q` ([`ErrorModel::basis_with`], which depend only
/// on the commanded joints and the payload, so a problem computes them once per row): the tool
/// frame, and with `jac = Some((elements, which, tw))` the twists `tw` of the chain elements
/// `elements`, then of every joint element, then of every tilt ([`term_twist`] reads a
/// coefficient's from them); `which` is scratch.
pub fn apply_basis(
    chain: &Chain,
    model: &ErrorModel,
    coef: &[f64],
    q: &[f64],
    basis: &[(usize, f64)],
    jac: Option<(&[usize], &mut Vec<usize>, &mut Vec<Twist>)>,
) -> Frame {
    let mut qe = q.to_vec();
    model.add_correction(&mut qe, basis, coef);
    let tilts = if model.tilts.is_empty() {
        Vec::new()
    } else {
        model.tilt_angles(chain, basis, coef)
    };
    let Some((elements, which, tw)) = jac else {
        return if tilts.is_empty() {
            chain.fk(&qe)
        } else {
            tilted_fk(chain, &qe, &tilts)
        };
    };
    which.clear();
    which.extend_from_slice(elements);
    which.extend_from_slice(&chain.joint_elements);
    let nw = which.len();
    tw.resize(nw + tilts.len(), Twist::default());
    if tilts.is_empty() {
        chain.fk_jacobian(&qe, which, tw)
    } else {
        let (jw, tt) = tw.split_at_mut(nw);
        tilted_fk_jacobian(chain, &qe, &tilts, which, jw, tt)
    }
}

/// The derivative of the tool pose with respect to coefficient `i` per unit of its basis value,
/// from the twists `tw` of [`apply_basis`] (`ne` chain elements first): its joint's twist, or
/// for a link tilt the tilt's.
pub fn term_twist(model: &ErrorModel, chain: &Chain, tw: &[Twist], ne: usize, i: usize) -> Twist {
    let t = &model.terms[i];
    match t.tilt {
        None => tw[ne + t.joint],
        Some(a) => {
            let s = model
                .tilts
                .iter()
                .position(|&x| x == (t.joint, a))
                .expect("tilt listed at build");
            tw[ne + chain.joint_elements.len() + s]
        }
    }
}

/// Forward kinematics of `chain` at joints `q` with rotations `(element, axis, angle)` turned in
/// before the elements named (sorted by element, then axis).
pub fn tilted_fk(chain: &Chain, q: &[f64], tilts: &[(usize, usize, f64)]) -> Frame {
    let mut f = Frame::identity();
    let mut t = 0;
    for (k, e) in chain.elements.iter().enumerate() {
        while t < tilts.len() && tilts[t].0 == k {
            f.apply([Op::Rx, Op::Ry, Op::Rz][tilts[t].1], tilts[t].2);
            t += 1;
        }
        f.apply(e.op, e.value + e.joint.map_or(0.0, |j| q[j]));
    }
    f
}

/// [`tilted_fk`] and the derivatives of the tool pose with respect to the values of the chain
/// elements `which` (to `out`) and to each tilt angle (to `tilt_out`): the closed forms of
/// [`Chain::fk_jacobian`] on the tilted chain.
fn tilted_fk_jacobian(
    chain: &Chain,
    q: &[f64],
    tilts: &[(usize, usize, f64)],
    which: &[usize],
    out: &mut [Twist],
    tilt_out: &mut [Twist],
) -> Frame {
    let mut f = Frame::identity();
    let mut axes: Vec<(Vector3<f64>, Vector3<f64>, bool)> =
        Vec::with_capacity(chain.elements.len());
    let mut tilt_axes: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::with_capacity(tilts.len());
    let mut t = 0;
    for (k, e) in chain.elements.iter().enumerate() {
        while t < tilts.len() && tilts[t].0 == k {
            let a = tilts[t].1;
            tilt_axes.push((f.r.column(a).into_owned(), f.p));
            f.apply([Op::Rx, Op::Ry, Op::Rz][a], tilts[t].2);
            t += 1;
        }
        axes.push((
            f.r.column(e.op.axis()).into_owned(),
            f.p,
            e.op.is_rotation(),
        ));
        f.apply(e.op, e.value + e.joint.map_or(0.0, |j| q[j]));
    }
    let tip = f.p;
    for (o, &k) in out.iter_mut().zip(which) {
        let (axis, origin, rot) = axes[k];
        *o = Twist::of_element(rot, axis, origin, tip);
    }
    for (o, (axis, origin)) in tilt_out.iter_mut().zip(tilt_axes) {
        *o = Twist {
            lin: axis.cross(&(tip - origin)),
            ang: axis,
        };
    }
    f
}

#[cfg(test)]
mod tests;
