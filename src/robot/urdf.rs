//! URDF in and out: a serial chain of a ROS Unified Robot Description Format file as a kincal
//! robot, and a (calibrated) kincal robot as URDF.
//!
//! URDF (ROS wiki "urdf/XML/joint"): a joint places its child link at
//! `Trans(origin.xyz) Rz(yaw) Ry(pitch) Rx(roll)` in the parent link's frame (fixed-axis XYZ, the
//! same convention as kincal's `rpy`), then moves it by a rotation of `q` about `axis` (revolute,
//! continuous) or a translation of `q` along it (prismatic). Lengths are metres and angles
//! radians; the imported robot file keeps them (`[units] length = "m", angle = "rad"`), so its
//! numbers are the URDF's own, digit for digit.
//!
//! Each URDF joint on the chain becomes elements of an `ets` chain: the origin as
//! `tx ty tz rz ry rx` (all six for a moving joint, so each can be calibrated; only the non-zero
//! ones for a fixed joint), and the motion as `rz(q)` / `tz(q)` about the joint's own axis, or for
//! any other axis a constant rotation `C` bringing z onto it: `C rz(q) C^-1` (negative unit axes
//! use a half turn). Fixed joints fold into the chain of the next moving joint (after the last
//! one, into the last). The `[urdf]` table records which URDF joint owns how many elements, so
//! [`to_urdf`] writes the calibrated chain back with the original joint and link names.

use super::schema::{UrdfJointToml, UrdfToml};
use super::{Convention, EtsElement, Joint, JointType, Robot};
use crate::error::{Error, Location, Result};
use crate::kinematics::{rpy_matrix, Frame, Op};
use crate::units::{AngleUnit, LengthUnit, Units};
use nalgebra::{Matrix3, Vector3};
use std::collections::{BTreeMap, BTreeSet};
use std::f64::consts::PI;
use std::fmt::Write;
use std::path::Path;

/// The kind of a URDF joint kept on a kincal chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UrdfJointKind {
    /// No motion: constant elements.
    Fixed,
    /// Rotation with limits.
    Revolute,
    /// Rotation without limits.
    Continuous,
    /// Translation along the axis.
    Prismatic,
}

impl UrdfJointKind {
    /// The URDF `type` attribute.
    pub fn name(self) -> &'static str {
        match self {
            UrdfJointKind::Fixed => "fixed",
            UrdfJointKind::Revolute => "revolute",
            UrdfJointKind::Continuous => "continuous",
            UrdfJointKind::Prismatic => "prismatic",
        }
    }

    /// Parse a URDF `type` attribute kincal can put on a serial chain.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "fixed" => UrdfJointKind::Fixed,
            "revolute" => UrdfJointKind::Revolute,
            "continuous" => UrdfJointKind::Continuous,
            "prismatic" => UrdfJointKind::Prismatic,
            _ => return None,
        })
    }

    fn moves(self) -> bool {
        self != UrdfJointKind::Fixed
    }
}

/// One URDF joint of the chain, as the `[[urdf.joint]]` table of a robot file records it.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfJoint {
    /// The URDF joint name.
    pub name: String,
    /// Its type.
    pub kind: UrdfJointKind,
    /// Parent link name.
    pub parent: String,
    /// Child link name.
    pub child: String,
    /// How many `ets` elements of the robot's joint chains (counted across all joints, base to
    /// tip) this URDF joint owns.
    pub elements: usize,
    /// `<limit effort>` of the original, if any (N or N m).
    pub effort: Option<f64>,
    /// `<limit velocity>` of the original, if any (m/s or rad/s).
    pub velocity: Option<f64>,
}

/// The `[urdf]` table of a robot file: what [`to_urdf`] needs to restore the original names.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfNames {
    /// The URDF `<robot name>`.
    pub robot: String,
    /// The link the chain starts at (the robot's base frame).
    pub base_link: String,
    /// The link the chain ends at (the robot's tool frame before `[tool]`).
    pub tip_link: String,
    /// The URDF joints from base link to tip link.
    pub joints: Vec<UrdfJoint>,
}

impl UrdfNames {
    /// From the file's table; `at` makes an error at the table's position.
    pub(crate) fn from_toml(t: &UrdfToml, at: &dyn Fn(String) -> Error) -> Result<UrdfNames> {
        let mut joints = Vec::new();
        for j in &t.joint {
            let kind = UrdfJointKind::parse(&j.kind).ok_or_else(|| {
                at(format!(
                    "[[urdf.joint]] '{}': type '{}' is not one of fixed, revolute, continuous, prismatic",
                    j.name, j.kind
                ))
            })?;
            joints.push(UrdfJoint {
                name: j.name.clone(),
                kind,
                parent: j.parent.clone(),
                child: j.child.clone(),
                elements: j.elements,
                effort: j.effort,
                velocity: j.velocity,
            });
        }
        Ok(UrdfNames {
            robot: t.robot.clone(),
            base_link: t.base_link.clone(),
            tip_link: t.tip_link.clone(),
            joints,
        })
    }

    /// As the file's table.
    pub(crate) fn to_toml(&self) -> UrdfToml {
        UrdfToml {
            robot: self.robot.clone(),
            base_link: self.base_link.clone(),
            tip_link: self.tip_link.clone(),
            joint: self
                .joints
                .iter()
                .map(|j| UrdfJointToml {
                    name: j.name.clone(),
                    kind: j.kind.name().to_string(),
                    parent: j.parent.clone(),
                    child: j.child.clone(),
                    elements: j.elements,
                    effort: j.effort,
                    velocity: j.velocity,
                })
                .collect(),
        }
    }

    /// The element range (in the compiled chain, base elements first) of each URDF joint, or why
    /// the table does not fit the robot's joints: every joint `ets`, the counts summing to the
    /// joints' elements, each URDF joint inside one robot joint, moving ones holding its `q`.
    pub(crate) fn ranges(&self, robot: &Robot) -> std::result::Result<Vec<(usize, usize)>, String> {
        let mut owner = Vec::new(); // robot joint of each ets element, and whether it is q
        for (i, j) in robot.joints.iter().enumerate() {
            if j.convention != Convention::Ets {
                return Err(format!(
                    "joint {} is \"{}\": a robot with a [urdf] table has only ets joints",
                    i + 1,
                    j.convention.name()
                ));
            }
            owner.extend(j.chain.iter().map(|e| (i, e.joint)));
        }
        let total: usize = self.joints.iter().map(|j| j.elements).sum();
        if total != owner.len() {
            return Err(format!(
                "the [[urdf.joint]] element counts add up to {total}, but the joint chains hold {} elements",
                owner.len()
            ));
        }
        let moving = self.joints.iter().filter(|j| j.kind.moves()).count();
        if moving != robot.dof() {
            return Err(format!(
                "{moving} moving [[urdf.joint]] entries for a robot of {} joints",
                robot.dof()
            ));
        }
        let mut out = Vec::new();
        let mut at = 0;
        let mut next_joint = 0;
        for j in &self.joints {
            let span = &owner[at..at + j.elements];
            if span.windows(2).any(|w| w[0].0 != w[1].0) {
                return Err(format!(
                    "[[urdf.joint]] '{}' spans two robot joints' chains",
                    j.name
                ));
            }
            let qs = span.iter().filter(|o| o.1).count();
            if j.kind.moves() {
                if qs != 1 || span[0].0 != next_joint {
                    return Err(format!(
                        "[[urdf.joint]] '{}' ({}) must hold the q of joint {}",
                        j.name,
                        j.kind.name(),
                        next_joint + 1
                    ));
                }
                let prismatic = robot.joints[next_joint].kind == JointType::Prismatic;
                if prismatic != (j.kind == UrdfJointKind::Prismatic) {
                    return Err(format!(
                        "[[urdf.joint]] '{}' is {} but joint {} is {}",
                        j.name,
                        j.kind.name(),
                        next_joint + 1,
                        if prismatic { "prismatic" } else { "revolute" }
                    ));
                }
                next_joint += 1;
            } else if qs != 0 {
                return Err(format!(
                    "[[urdf.joint]] '{}' is fixed but holds the q of joint {}",
                    j.name,
                    span[0].0 + 1
                ));
            }
            out.push((6 + at, 6 + at + j.elements));
            at += j.elements;
        }
        Ok(out)
    }
}

// ---- reading URDF ---------------------------------------------------------------------------

/// A URDF joint as read, before the chain is chosen (metres, radians).
struct RawJoint {
    name: String,
    kind: String,
    parent: String,
    child: String,
    xyz: [f64; 3],
    rpy: [f64; 3],
    axis: [f64; 3],
    limit: Option<RawLimit>,
    mimic: bool,
    line: u64,
}

struct RawLimit {
    lower: f64,
    upper: f64,
    effort: Option<f64>,
    velocity: Option<f64>,
}

struct Reader<'a> {
    path: &'a str,
    doc: &'a roxmltree::Document<'a>,
}

impl Reader<'_> {
    fn line(&self, n: roxmltree::Node) -> u64 {
        u64::from(self.doc.text_pos_at(n.range().start).row)
    }
    fn err(&self, n: roxmltree::Node, message: impl Into<String>) -> Error {
        let p = self.doc.text_pos_at(n.range().start);
        Error::input(
            Location::at(self.path, u64::from(p.row), p.col.to_string()),
            message,
        )
    }
    fn attr<'n>(&self, n: roxmltree::Node<'n, '_>, name: &str) -> Result<&'n str> {
        n.attribute(name).ok_or_else(|| {
            self.err(
                n,
                format!("<{}> needs the attribute '{name}'", n.tag_name().name()),
            )
        })
    }
    fn numbers<const N: usize>(
        &self,
        n: roxmltree::Node,
        name: &str,
        default: [f64; N],
    ) -> Result<[f64; N]> {
        let Some(s) = n.attribute(name) else {
            return Ok(default);
        };
        let parts: Vec<&str> = s.split_whitespace().collect();
        let bad = || {
            let xacro = if s.contains("${") || s.contains("$(") {
                "; this looks like an unexpanded xacro file: run `xacro FILE.urdf.xacro > FILE.urdf` first"
            } else {
                ""
            };
            self.err(
                n,
                format!(
                    "<{} {name}=\"{s}\">: expected {N} finite numbers separated by spaces{xacro}",
                    n.tag_name().name()
                ),
            )
        };
        if parts.len() != N {
            return Err(bad());
        }
        let mut out = [0.0; N];
        for (o, p) in out.iter_mut().zip(parts) {
            *o = p
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(bad)?;
        }
        Ok(out)
    }
    fn number(&self, n: roxmltree::Node, name: &str) -> Result<Option<f64>> {
        n.attribute(name)
            .map(|_| self.numbers::<1>(n, name, [0.0]).map(|v| v[0]))
            .transpose()
    }
}

fn child_element<'a, 'i>(n: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

/// Read a URDF file as a kincal robot: the chain from `base_link` (default: the root link) to
/// `tip_link` (default: the only leaf below the base). `source` names the file in messages and in
/// the robot's `source` line.
pub fn import_str(
    text: &str,
    source: &str,
    base_link: Option<&str>,
    tip_link: Option<&str>,
) -> Result<Robot> {
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let p = e.pos();
        Error::input(
            Location::at(source, u64::from(p.row), p.col.to_string()),
            format!("not well-formed XML: {e}"),
        )
    })?;
    let rd = Reader {
        path: source,
        doc: &doc,
    };
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(rd.err(
            root,
            format!(
                "expected a URDF file whose top element is <robot>, found <{}>",
                root.tag_name().name()
            ),
        ));
    }
    let robot_name = root.attribute("name").unwrap_or("robot").to_string();
    let mut links: BTreeSet<String> = BTreeSet::new();
    let mut joints: Vec<RawJoint> = Vec::new();
    for n in root.children().filter(|c| c.is_element()) {
        match n.tag_name().name() {
            "link" => {
                let name = rd.attr(n, "name")?.to_string();
                if !links.insert(name.clone()) {
                    return Err(rd.err(n, format!("link '{name}' is defined twice")));
                }
            }
            "joint" => {
                let name = rd.attr(n, "name")?.to_string();
                let kind = rd.attr(n, "type")?.to_string();
                let link_of = |tag: &str| -> Result<String> {
                    let c = child_element(n, tag).ok_or_else(|| {
                        rd.err(n, format!("joint '{name}' has no <{tag} link=\"...\"/>"))
                    })?;
                    Ok(rd.attr(c, "link")?.to_string())
                };
                let parent = link_of("parent")?;
                let child = link_of("child")?;
                let (xyz, rpy) = match child_element(n, "origin") {
                    Some(o) => (
                        rd.numbers(o, "xyz", [0.0; 3])?,
                        rd.numbers(o, "rpy", [0.0; 3])?,
                    ),
                    None => ([0.0; 3], [0.0; 3]),
                };
                let axis = match child_element(n, "axis") {
                    Some(a) => rd.numbers(a, "xyz", [1.0, 0.0, 0.0])?,
                    None => [1.0, 0.0, 0.0],
                };
                let limit = match child_element(n, "limit") {
                    Some(l) => Some(RawLimit {
                        lower: rd.number(l, "lower")?.unwrap_or(0.0),
                        upper: rd.number(l, "upper")?.unwrap_or(0.0),
                        effort: rd.number(l, "effort")?,
                        velocity: rd.number(l, "velocity")?,
                    }),
                    None => None,
                };
                if joints.iter().any(|j| j.name == name) {
                    return Err(rd.err(n, format!("joint '{name}' is defined twice")));
                }
                joints.push(RawJoint {
                    name,
                    kind,
                    parent,
                    child,
                    xyz,
                    rpy,
                    axis,
                    limit,
                    mimic: child_element(n, "mimic").is_some(),
                    line: rd.line(n),
                });
            }
            _ => {}
        }
    }
    let at_line = |j: &RawJoint, m: String| Error::input(Location::line(source, j.line), m);
    // The tree: each link is the child of at most one joint.
    let mut parent_joint: BTreeMap<&str, usize> = BTreeMap::new();
    for (i, j) in joints.iter().enumerate() {
        for l in [&j.parent, &j.child] {
            if !links.contains(l) {
                return Err(at_line(
                    j,
                    format!("joint '{}' names link '{l}', which is not defined", j.name),
                ));
            }
        }
        if let Some(&other) = parent_joint.get(j.child.as_str()) {
            return Err(at_line(
                j,
                format!(
                    "closed loop: link '{}' is the child of both '{}' and '{}'; kincal calibrates serial chains",
                    j.child, joints[other].name, j.name
                ),
            ));
        }
        parent_joint.insert(&j.child, i);
    }
    let roots: Vec<&String> = links
        .iter()
        .filter(|l| !parent_joint.contains_key(l.as_str()))
        .collect();
    if roots.is_empty() && !links.is_empty() {
        return Err(Error::input(
            Location::file(source),
            "closed loop: every link is the child of a joint, so there is no root link",
        ));
    }
    let base = match base_link {
        Some(b) => {
            if !links.contains(b) {
                return Err(Error::input(
                    Location::file(source),
                    format!(
                        "--base-link '{b}' is not a link of this URDF; its links are: {}",
                        links.iter().cloned().collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
            b.to_string()
        }
        None => match roots.as_slice() {
            [r] => (*r).clone(),
            _ => {
                return Err(Error::input(
                    Location::file(source),
                    format!(
                        "the URDF has {} root links ({}); it must be one tree",
                        roots.len(),
                        roots
                            .iter()
                            .map(|s| s.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ))
            }
        },
    };
    // Leaves below the base.
    let mut below = vec![base.clone()];
    let mut leaves = Vec::new();
    while let Some(l) = below.pop() {
        let kids: Vec<&RawJoint> = joints.iter().filter(|j| j.parent == l).collect();
        if kids.is_empty() {
            leaves.push(l);
        }
        below.extend(kids.iter().rev().map(|j| j.child.clone()));
    }
    let tip = match tip_link {
        Some(t) => {
            if !links.contains(t) {
                return Err(Error::input(
                    Location::file(source),
                    format!(
                        "tip link '{t}' is not a link of this URDF; the leaves below '{base}' are: {}",
                        leaves.join(", ")
                    ),
                ));
            }
            t.to_string()
        }
        None => match leaves.as_slice() {
            [l] => l.clone(),
            _ => {
                return Err(Error::input(
                    Location::file(source),
                    format!(
                        "the URDF has {} leaf links below '{base}': {}; choose the tip with --tip-link LINK \
                         (robot import) or as {source}#LINK (any --robot)",
                        leaves.len(),
                        leaves.join(", ")
                    ),
                ))
            }
        },
    };
    // The path from tip up to base.
    let mut path = Vec::new();
    let mut l = tip.as_str();
    while l != base {
        let Some(&i) = parent_joint.get(l) else {
            return Err(Error::input(
                Location::file(source),
                format!("tip link '{tip}' is not below base link '{base}'"),
            ));
        };
        path.push(i);
        l = joints[i].parent.as_str();
    }
    path.reverse();
    build_robot(
        &robot_name,
        source,
        &base,
        &tip,
        path.iter().map(|&i| &joints[i]),
    )
}

/// Read a URDF file; see [`import_str`].
pub fn import_file(path: &Path, base_link: Option<&str>, tip_link: Option<&str>) -> Result<Robot> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        source: e,
    })?;
    import_str(&text, &path.display().to_string(), base_link, tip_link)
}

fn el(op: Op, value: f64, joint: bool) -> EtsElement {
    EtsElement { op, value, joint }
}

/// The elements of one URDF joint: origin, then the motion about (along) `axis`.
fn joint_elements(j: &RawJoint, moves: bool, revolute: bool) -> Vec<EtsElement> {
    let origin = [
        (Op::Tx, j.xyz[0]),
        (Op::Ty, j.xyz[1]),
        (Op::Tz, j.xyz[2]),
        (Op::Rz, j.rpy[2]),
        (Op::Ry, j.rpy[1]),
        (Op::Rx, j.rpy[0]),
    ];
    let mut out: Vec<EtsElement> = origin
        .iter()
        .filter(|(_, v)| moves || *v != 0.0)
        .map(|&(op, v)| el(op, v, false))
        .collect();
    if !moves {
        return out;
    }
    let n = Vector3::from(j.axis).normalize();
    let (x, y, z) = if revolute {
        (Op::Rx, Op::Ry, Op::Rz)
    } else {
        (Op::Tx, Op::Ty, Op::Tz)
    };
    let motion = match (n.x, n.y, n.z) {
        (a, b, c) if (a, b, c) == (1.0, 0.0, 0.0) => vec![el(x, 0.0, true)],
        (a, b, c) if (a, b, c) == (0.0, 1.0, 0.0) => vec![el(y, 0.0, true)],
        (a, b, c) if (a, b, c) == (0.0, 0.0, 1.0) => vec![el(z, 0.0, true)],
        (a, b, c) if (a, b, c) == (-1.0, 0.0, 0.0) => {
            vec![
                el(Op::Rz, PI, false),
                el(x, 0.0, true),
                el(Op::Rz, -PI, false),
            ]
        }
        (a, b, c) if (a, b, c) == (0.0, -1.0, 0.0) => {
            vec![
                el(Op::Rz, PI, false),
                el(y, 0.0, true),
                el(Op::Rz, -PI, false),
            ]
        }
        (a, b, c) if (a, b, c) == (0.0, 0.0, -1.0) => {
            vec![
                el(Op::Rx, PI, false),
                el(z, 0.0, true),
                el(Op::Rx, -PI, false),
            ]
        }
        _ => {
            // Rz(phi) Ry(theta) carries z onto n.
            let theta = n.z.clamp(-1.0, 1.0).acos();
            let phi = n.y.atan2(n.x);
            vec![
                el(Op::Rz, phi, false),
                el(Op::Ry, theta, false),
                el(z, 0.0, true),
                el(Op::Ry, -theta, false),
                el(Op::Rz, -phi, false),
            ]
        }
    };
    out.extend(motion);
    out
}

fn build_robot<'a>(
    robot_name: &str,
    source: &str,
    base: &str,
    tip: &str,
    path: impl Iterator<Item = &'a RawJoint>,
) -> Result<Robot> {
    let mut names = Vec::new();
    let mut robot_joints: Vec<Joint> = Vec::new();
    let mut pending: Vec<EtsElement> = Vec::new();
    let mut fixed = 0;
    for j in path {
        let kind = match j.kind.as_str() {
            "floating" | "planar" => {
                return Err(Error::input(
                    Location::line(source, j.line),
                    format!(
                        "joint '{}' is {}: kincal calibrates chains of revolute, continuous, prismatic and fixed joints; \
                         choose a --base-link below it",
                        j.name, j.kind
                    ),
                ))
            }
            k => UrdfJointKind::parse(k).ok_or_else(|| {
                Error::input(
                    Location::line(source, j.line),
                    format!(
                        "joint '{}' has type '{k}': expected revolute, continuous, prismatic or fixed",
                        j.name
                    ),
                )
            })?,
        };
        if j.mimic && kind.moves() {
            return Err(Error::input(
                Location::line(source, j.line),
                format!(
                    "joint '{}' is a mimic joint: its motion follows another joint, which a kincal chain cannot express; \
                     choose a tip link before it",
                    j.name
                ),
            ));
        }
        if kind.moves() && j.axis.iter().all(|a| *a == 0.0) {
            return Err(Error::input(
                Location::line(source, j.line),
                format!("joint '{}': <axis xyz=\"0 0 0\"> has no direction", j.name),
            ));
        }
        let revolute = kind != UrdfJointKind::Prismatic;
        let elements = joint_elements(j, kind.moves(), revolute);
        names.push(UrdfJoint {
            name: j.name.clone(),
            kind,
            parent: j.parent.clone(),
            child: j.child.clone(),
            elements: elements.len(),
            effort: j.limit.as_ref().and_then(|l| l.effort),
            velocity: j.limit.as_ref().and_then(|l| l.velocity),
        });
        pending.extend(elements);
        if !kind.moves() {
            fixed += 1;
            continue;
        }
        let limits = match (kind, &j.limit) {
            (UrdfJointKind::Continuous, _) => None,
            (_, Some(l)) if l.lower < l.upper => Some([l.lower, l.upper]),
            _ => None,
        };
        robot_joints.push(Joint {
            convention: Convention::Ets,
            kind: if revolute {
                JointType::Revolute
            } else {
                JointType::Prismatic
            },
            a: 0.0,
            d: 0.0,
            alpha: 0.0,
            theta: 0.0,
            beta: 0.0,
            chain: std::mem::take(&mut pending),
            limits,
        });
    }
    let Some(last) = robot_joints.last_mut() else {
        return Err(Error::input(
            Location::file(source),
            format!("the chain from '{base}' to '{tip}' has no moving joint"),
        ));
    };
    last.chain.extend(pending);
    let dof = robot_joints.len();
    Ok(Robot {
        name: robot_name.to_string(),
        source: Some(format!(
            "URDF {source}, robot '{robot_name}': the chain from link '{base}' to link '{tip}' \
             ({dof} moving joints; {fixed} fixed joints folded into constant elements), imported by kincal; \
             metres and radians as in the URDF; the [urdf] table maps the chain back to the URDF joints"
        )),
        units: Units {
            length: LengthUnit::M,
            angle: AngleUnit::Rad,
        },
        base: [0.0; 6],
        tool: [0.0; 6],
        joints: robot_joints,
        identify: None,
        calibration: None,
        model: None,
        urdf: Some(UrdfNames {
            robot: robot_name.to_string(),
            base_link: base.to_string(),
            tip_link: tip.to_string(),
            joints: names,
        }),
        path: source.to_string(),
    })
}

// ---- writing URDF ---------------------------------------------------------------------------

/// A URDF written by [`to_urdf`], and what the user must know about it.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfExport {
    /// The XML text.
    pub xml: String,
    /// Warnings for stderr (each also an XML comment in the file).
    pub warnings: Vec<String>,
}

/// The terms of `robot` that URDF cannot express (each named for the warning and the XML
/// comment of [`to_urdf`]). This is the one place to list them: the geometric terms (base, joint
/// rows, tool) are rigid transforms URDF expresses; the non-geometric terms of a `[model]` table
/// (joint-angle maps, gravity compliance: [`crate::model`]) are not, and each fitted family is
/// named with its coefficient count.
pub fn terms_urdf_cannot_express(robot: &Robot) -> Vec<String> {
    let Some(m) = &robot.model else {
        return Vec::new();
    };
    if m.spec.is_geometric() {
        return Vec::new();
    }
    let fitted = m.coefficients.values().filter(|c| **c != 0.0).count();
    vec![format!(
        "the non-geometric error model '{}' ([model] table, {} non-zero coefficients: joint-angle maps, gravity compliance and link tilts are functions of the joint angles, not fixed transforms)",
        m.spec, fitted
    )]
}

/// One URDF joint to write: names, and the element range of the compiled chain it stands for.
struct Segment {
    name: String,
    kind: UrdfJointKind,
    parent: String,
    child: String,
    range: (usize, usize),
    effort: Option<f64>,
    velocity: Option<f64>,
    joint: Option<usize>,
}

/// Whether the robot file's nominal `[tool]` (before calibration, from `[calibration.nominal]`) is
/// a tool of its own (a probe, a reflector) rather than the identity: then the URDF gets a
/// `kincal_tcp` link for it. An identity nominal tool means the tip link itself was measured, so
/// whatever calibration found in `tool.*` belongs to the tip link.
fn has_own_tool(robot: &Robot) -> bool {
    let nominal = robot.nominal_from_record().map_or(robot.tool, |n| n.tool);
    nominal.iter().any(|v| *v != 0.0)
}

/// The segments of a robot with a `[urdf]` table: its own joints, the base folded into the first
/// (the first URDF joint places the chain in the world), the tool folded into the last, or, for a
/// tool of its own ([`has_own_tool`]), a `kincal_tcp` link after the tip.
fn named_segments(robot: &Robot, names: &UrdfNames, elements: usize) -> Result<Vec<Segment>> {
    let ranges = names
        .ranges(robot)
        .map_err(|m| Error::input(Location::file(&robot.path), format!("[urdf] table: {m}")))?;
    let mut joint = 0;
    let mut segs: Vec<Segment> = names
        .joints
        .iter()
        .zip(ranges)
        .map(|(j, range)| {
            let s = Segment {
                name: j.name.clone(),
                kind: j.kind,
                parent: j.parent.clone(),
                child: j.child.clone(),
                range,
                effort: j.effort,
                velocity: j.velocity,
                joint: j.kind.moves().then_some(joint),
            };
            joint += usize::from(j.kind.moves());
            s
        })
        .collect();
    if let Some(first) = segs.first_mut() {
        first.range.0 = 0;
    }
    let tool_start = elements - 6;
    if !has_own_tool(robot) {
        if let Some(last) = segs.last_mut() {
            last.range.1 = elements;
        }
    } else {
        segs.push(Segment {
            name: format!("{}-kincal_tcp", names.tip_link),
            kind: UrdfJointKind::Fixed,
            parent: names.tip_link.clone(),
            child: "kincal_tcp".into(),
            range: (tool_start, elements),
            effort: None,
            velocity: None,
            joint: None,
        });
    }
    Ok(segs)
}

/// The segments of a robot without a `[urdf]` table: `world -> base_link` (the base), one joint
/// `joint_i` per robot joint ending at its variable (link `link_i`), `link_n -> tool0` (the
/// rest of the chain and the tool).
fn generic_segments(robot: &Robot, joint_elements: &[usize], elements: usize) -> Vec<Segment> {
    let mut segs = vec![Segment {
        name: "base_joint".into(),
        kind: UrdfJointKind::Fixed,
        parent: "world".into(),
        child: "base_link".into(),
        range: (0, 6),
        effort: None,
        velocity: None,
        joint: None,
    }];
    let mut start = 6;
    for (i, &e) in joint_elements.iter().enumerate() {
        let j = &robot.joints[i];
        segs.push(Segment {
            name: format!("joint_{}", i + 1),
            kind: match (j.kind, j.limits) {
                (JointType::Prismatic, _) => UrdfJointKind::Prismatic,
                (JointType::Revolute, Some(_)) => UrdfJointKind::Revolute,
                (JointType::Revolute, None) => UrdfJointKind::Continuous,
            },
            parent: if i == 0 {
                "base_link".into()
            } else {
                format!("link_{i}")
            },
            child: format!("link_{}", i + 1),
            range: (start, e + 1),
            effort: None,
            velocity: None,
            joint: Some(i),
        });
        start = e + 1;
    }
    segs.push(Segment {
        name: "tool_joint".into(),
        kind: UrdfJointKind::Fixed,
        parent: format!("link_{}", robot.dof()),
        child: "tool0".into(),
        range: (start, elements),
        effort: None,
        velocity: None,
        joint: None,
    });
    segs
}

/// `[rx, ry, rz]` with `R = Rz(rz) Ry(ry) Rx(rx)`, each angle taken from what the previous ones
/// leave, so that `rpy_matrix` of the result reproduces `r` to rounding everywhere, gimbal lock
/// included (where `rz` and `rx` are not unique, any split that reproduces `r` is).
pub(crate) fn rpy_reproducing(r: &Matrix3<f64>) -> [f64; 3] {
    let rz = if r[(1, 0)].abs() < 1e-15 && r[(0, 0)].abs() < 1e-15 {
        0.0
    } else {
        r[(1, 0)].atan2(r[(0, 0)])
    };
    let m1 = rpy_matrix([0.0, 0.0, -rz]) * r; // Ry(ry) Rx(rx)
    let ry = (-m1[(2, 0)]).atan2(m1[(0, 0)]);
    let m2 = rpy_matrix([0.0, -ry, 0.0]) * m1; // Rx(rx)
    let rx = m2[(2, 1)].atan2(m2[(1, 1)]);
    [rx, ry, rz]
}

/// The URDF origin (`xyz` in metres, `rpy`) of a segment's elements (mm, rad), the constant
/// frame after its joint variable, and the joint's elementary transform. A segment as import
/// writes it (`tx ty tz rz ry rx`, or some of them in that order, then a motion that is the
/// identity at the joint's zero) keeps its own numbers; any other is composed and decomposed.
fn segment_origin(els: &[crate::kinematics::Element]) -> ([f64; 3], [f64; 3], Frame, Option<Op>) {
    let order = [Op::Tx, Op::Ty, Op::Tz, Op::Rz, Op::Ry, Op::Rx];
    let mut prefix = 0;
    let mut slot = 0;
    let mut own = [0.0; 6]; // x y z rz ry rx
    while prefix < els.len() && els[prefix].joint.is_none() {
        match order[slot..].iter().position(|&o| o == els[prefix].op) {
            Some(k) => {
                slot += k;
                own[slot] = els[prefix].value;
                slot += 1;
                prefix += 1;
            }
            None => break,
        }
        if slot == order.len() {
            break;
        }
    }
    let mut head = Frame::identity(); // the prefix
    let mut rest = Frame::identity(); // the rest up to the joint, with its constant
    let mut post = Frame::identity();
    let mut axis_op = None;
    for (i, e) in els.iter().enumerate() {
        if i < prefix {
            head.apply(e.op, e.value);
        } else if e.joint.is_some() {
            rest.apply(e.op, e.value);
            axis_op = Some(e.op);
        } else if axis_op.is_some() {
            post.apply(e.op, e.value);
        } else {
            rest.apply(e.op, e.value);
        }
    }
    let rest = rest.compose(&post);
    let identity = (rest.r - Matrix3::identity()).amax() < 1e-15 && rest.p.amax() < 1e-12;
    if identity {
        let xyz = [own[0] / 1000.0, own[1] / 1000.0, own[2] / 1000.0];
        return (xyz, [own[5], own[4], own[3]], post, axis_op);
    }
    let origin = head.compose(&rest);
    let xyz = [
        origin.p.x / 1000.0,
        origin.p.y / 1000.0,
        origin.p.z / 1000.0,
    ];
    (xyz, rpy_reproducing(&origin.r), post, axis_op)
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

fn triple(v: [f64; 3]) -> String {
    // Rounding noise below 1e-15 of a unit (a zero that a half turn left) is written as 0.
    let clean = |x: f64| if x.abs() < 1e-15 { 0.0 } else { x };
    format!("{} {} {}", clean(v[0]), clean(v[1]), clean(v[2]))
}

/// Write the robot's chain (nominal or calibrated) as URDF: one `<joint>` per URDF joint of the
/// `[urdf]` table with its original name, links and limits' effort and velocity (the calibrated
/// values in their origins and axes), or for a robot without one, `world -> base_link ->
/// link_1 .. link_n -> tool0`. The world frame of kincal (where the base pose is measured) is the
/// URDF's first link; the tool point is the last link's origin. Only kinematics are written (no
/// visual, collision or inertial elements).
pub fn to_urdf(robot: &Robot) -> Result<UrdfExport> {
    let (chain, _) = robot.compile();
    let n = chain.elements.len();
    let segs = match &robot.urdf {
        Some(names) => named_segments(robot, names, n)?,
        None => generic_segments(robot, &chain.joint_elements, n),
    };
    let mut warnings: Vec<String> = terms_urdf_cannot_express(robot)
        .into_iter()
        .map(|t| format!("URDF cannot express {t}; the exported URDF leaves it out"))
        .collect();
    let limits = robot.limits_internal();
    let mut body = String::new();
    let mut links = vec![segs[0].parent.clone()];
    for s in &segs {
        let els = &chain.elements[s.range.0..s.range.1];
        let (xyz, rpy, post, axis_op) = segment_origin(els);
        let moving = axis_op.zip(s.joint);
        // A continuous joint that the robot file gave limits is revolute.
        let kind = match moving {
            Some((_, j)) if s.kind == UrdfJointKind::Continuous && limits[j].is_some() => {
                UrdfJointKind::Revolute
            }
            _ => s.kind,
        };
        let _ = writeln!(
            body,
            "  <joint name=\"{}\" type=\"{}\">",
            xml_escape(&s.name),
            kind.name()
        );
        let _ = writeln!(body, "    <parent link=\"{}\"/>", xml_escape(&s.parent));
        let _ = writeln!(body, "    <child link=\"{}\"/>", xml_escape(&s.child));
        let _ = writeln!(
            body,
            "    <origin xyz=\"{}\" rpy=\"{}\"/>",
            triple(xyz),
            triple(rpy)
        );
        if let Some((op, j)) = moving {
            let mut u = Vector3::zeros();
            u[op.axis()] = 1.0;
            let a = post.r.transpose() * u;
            let _ = writeln!(body, "    <axis xyz=\"{}\"/>", triple([a.x, a.y, a.z]));
            if kind != UrdfJointKind::Continuous {
                let scale = if kind == UrdfJointKind::Prismatic {
                    1000.0
                } else {
                    1.0
                };
                let (lo, hi) = limits[j].map_or((0.0, 0.0), |l| (l[0] / scale, l[1] / scale));
                if limits[j].is_none() {
                    let w = format!(
                        "joint {} ('{}') is {} without limits; URDF requires them: written as [0, 0], edit them",
                        j + 1,
                        s.name,
                        kind.name()
                    );
                    let _ = writeln!(body, "    <!-- {} -->", xml_escape(&w));
                    warnings.push(w);
                }
                if s.effort.is_none() || s.velocity.is_none() {
                    let _ = writeln!(
                        body,
                        "    <!-- effort and velocity are not known to kincal: 0 written, fill in the robot's values -->"
                    );
                }
                let _ = writeln!(
                    body,
                    "    <limit lower=\"{lo}\" upper=\"{hi}\" effort=\"{}\" velocity=\"{}\"/>",
                    s.effort.unwrap_or(0.0),
                    s.velocity.unwrap_or(0.0)
                );
            }
        }
        let _ = writeln!(body, "  </joint>");
        links.push(s.child.clone());
    }
    let mut xml = String::from("<?xml version=\"1.0\"?>\n");
    let _ = writeln!(
        xml,
        "<!-- Written by kincal robot export from {}: the kinematic chain of '{}' (metres, radians), \
         link '{}' to link '{}'. -->",
        xml_escape(&robot.path),
        xml_escape(&robot.name),
        xml_escape(&segs[0].parent),
        xml_escape(&segs[segs.len() - 1].child)
    );
    if robot.urdf.is_some() && has_own_tool(robot) {
        let _ = writeln!(
            xml,
            "<!-- The robot file's [tool] is the fixed joint to link 'kincal_tcp' after the original tip link. -->"
        );
    }
    for w in &warnings {
        let _ = writeln!(xml, "<!-- warning: {} -->", xml_escape(w));
    }
    let name = robot
        .urdf
        .as_ref()
        .map_or(robot.name.as_str(), |u| u.robot.as_str());
    let _ = writeln!(xml, "<robot name=\"{}\">", xml_escape(name));
    for l in &links {
        let _ = writeln!(xml, "  <link name=\"{}\"/>", xml_escape(l));
    }
    xml.push_str(&body);
    xml.push_str("</robot>\n");
    Ok(UrdfExport { xml, warnings })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The decomposition reproduces the matrix everywhere, at and near gimbal lock included.
    #[test]
    fn rpy_reproducing_rebuilds_every_rotation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let half = std::f64::consts::FRAC_PI_2;
        for k in 0..2000 {
            let pitch = match k % 4 {
                0 => half,
                1 => -half,
                2 => half - 1e-9 * rng.gen::<f64>(),
                _ => rng.gen_range(-half..half),
            };
            let rpy = [rng.gen_range(-PI..PI), pitch, rng.gen_range(-PI..PI)];
            let r = rpy_matrix(rpy);
            let back = rpy_matrix(rpy_reproducing(&r));
            assert!((back - r).amax() < 1e-14, "{rpy:?}: {}", (back - r).amax());
        }
    }

    /// Every axis form (unit, negative unit, skew) turns the child about the URDF axis.
    #[test]
    fn joint_elements_turn_about_the_axis() {
        for axis in [
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, -1.0],
            [0.0, 0.6, 0.8],
            [-0.3, 0.2, -0.5],
        ] {
            let j = RawJoint {
                name: "j".into(),
                kind: "revolute".into(),
                parent: "a".into(),
                child: "b".into(),
                xyz: [0.0; 3],
                rpy: [0.0; 3],
                axis,
                limit: None,
                mimic: false,
                line: 1,
            };
            let q = 0.7;
            let mut f = Frame::identity();
            for e in joint_elements(&j, true, true) {
                f.apply(e.op, e.value + if e.joint { q } else { 0.0 });
            }
            let n = Vector3::from(axis).normalize();
            let want = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(n), q);
            assert!((f.r - want.matrix()).amax() < 1e-15, "{axis:?}");
        }
    }
}
