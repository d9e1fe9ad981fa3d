//! Robot descriptions: the TOML of SPEC.md, validated, compiled to a [`Chain`], and written back.
//!
//! A [`Robot`] keeps its numbers in the file's own units, so a calibrated robot written by kincal
//! reads back to exactly the same numbers. [`Robot::compile`] turns it into the internal chain
//! (mm, rad) and the list of named [`Param`]s, one per chain element.

pub mod ets;
mod logs;
pub mod model_record;
pub mod names;
mod schema;
pub mod spec;
pub mod ur_yaml;
pub mod urdf;

use crate::error::{Error, Location, Result};
use crate::kinematics::{Chain, Element, Op};
use crate::units::{AngleUnit, LengthUnit, Quantity, Units};
pub use ets::EtsElement;
use schema::*;
use std::path::Path;

/// How a joint row is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Convention {
    /// `Rz(theta + q) Tz(d) Tx(a) Rx(alpha) Ry(beta)`.
    Dh,
    /// Craig: `Rx(alpha) Tx(a) Rz(theta + q) Tz(d)`.
    Mdh,
    /// An explicit chain of elementary transforms.
    Ets,
}

impl Convention {
    /// Name as written in files.
    pub fn name(self) -> &'static str {
        match self {
            Convention::Dh => "dh",
            Convention::Mdh => "mdh",
            Convention::Ets => "ets",
        }
    }
}

/// Revolute or prismatic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointType {
    /// The joint variable is an angle added to `theta`.
    Revolute,
    /// The joint variable is a length added to `d`.
    Prismatic,
}

/// One joint row, in file units.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Convention of the row.
    pub convention: Convention,
    /// Revolute or prismatic.
    pub kind: JointType,
    /// Link length (dh, mdh).
    pub a: f64,
    /// Link offset (dh, mdh).
    pub d: f64,
    /// Link twist (dh, mdh).
    pub alpha: f64,
    /// Joint zero offset (dh, mdh).
    pub theta: f64,
    /// Hayati's rotation about y for (nearly) parallel axes (dh only).
    pub beta: f64,
    /// Explicit chain (ets only).
    pub chain: Vec<EtsElement>,
    /// Joint range `[min, max]` in file units.
    pub limits: Option<[f64; 2]>,
}

/// A named parameter of a compiled robot: one element of its chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Name as in SPEC.md: `a3`, `theta2`, `link3.e2`, `base.x`, `tool.rz`...
    pub name: String,
    /// Length or angle.
    pub quantity: Quantity,
    /// Index of its element in the chain.
    pub element: usize,
    /// Which part of the robot it belongs to.
    pub group: ParamGroup,
    /// The number of the robot file it is ([`Robot::value`], [`Robot::set_value`]).
    pub id: ParamId,
}

/// Which number of a robot description a parameter is: a typed handle, resolved once from the
/// parameter's name where a name enters ([`Robot::param_id`]: `--params`, the robot file, a
/// record) and carried by every [`Param`] from then on, so that no code parses names back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParamId {
    /// `Robot::base[i]`: `x y z rx ry rz`.
    Base(usize),
    /// `Robot::tool[i]`: `x y z rx ry rz`.
    Tool(usize),
    /// A field of dh or mdh joint row `j` (0-based).
    Row(usize, RowField),
    /// Element `k` (0-based) of the chain of ets joint `j` (0-based).
    Ets(usize, usize),
    /// Coefficient `i` of a non-geometric error model ([`ParamGroup::Term`]): not a number of the
    /// robot's joint rows, base or tool.
    Term(usize),
}

/// A field of a dh or mdh joint row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RowField {
    /// Link length `a`.
    A,
    /// Link offset `d`.
    D,
    /// Link twist `alpha`.
    Alpha,
    /// Joint zero offset `theta`.
    Theta,
    /// Hayati's `beta` (dh only).
    Beta,
}

/// Where a parameter sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamGroup {
    /// The base (measurement-frame) transform.
    Base,
    /// A joint row (0-based joint index).
    Joint(usize),
    /// The tool transform.
    Tool,
    /// A coefficient of a non-geometric term acting on a joint (0-based); the parameter's
    /// `element` is then the coefficient's index in the error model ([`crate::model`]).
    Term(usize),
}

/// A robot description in its file's units.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// Display name.
    pub name: String,
    /// Where the nominal values come from.
    pub source: Option<String>,
    /// Units of the file and its logs.
    pub units: Units,
    /// Base pose `x, y, z, rx, ry, rz` (file units).
    pub base: [f64; 6],
    /// Tool pose `x, y, z, rx, ry, rz` (file units).
    pub tool: [f64; 6],
    /// Joint rows, base to tip.
    pub joints: Vec<Joint>,
    /// The `[identify] params` entries, if given.
    pub identify: Option<Vec<String>>,
    /// Free-form `[calibration]` table of a calibrated file.
    pub calibration: Option<toml::Table>,
    /// The `[urdf]` table of a robot imported from URDF: the original joint and link names.
    pub urdf: Option<urdf::UrdfNames>,
    /// The `[model]` table: non-geometric terms and, when calibrated, their coefficients
    /// ([`crate::model::record`]).
    pub model: Option<model_record::ModelRecord>,
    /// The file this robot was read from (for messages).
    pub path: String,
}

pub(crate) use crate::error::line_col;

/// The field of a dh or mdh row a [`RowField`] names; `None` for an ets row and for `beta` of an
/// mdh row.
fn row_field(row: &mut Joint, f: RowField) -> Option<&mut f64> {
    match (row.convention, f) {
        (Convention::Ets, _) | (Convention::Mdh, RowField::Beta) => None,
        (_, RowField::A) => Some(&mut row.a),
        (_, RowField::D) => Some(&mut row.d),
        (_, RowField::Alpha) => Some(&mut row.alpha),
        (_, RowField::Theta) => Some(&mut row.theta),
        (Convention::Dh, RowField::Beta) => Some(&mut row.beta),
    }
}

/// Largest magnitude of any number in a robot file (its units): beyond it a value is not a
/// robot's (1e9 mm is 1000 km), and products of such values overflow to infinity.
const MAX_VALUE: f64 = 1e9;

/// The message for a value beyond [`MAX_VALUE`].
fn implausible(what: &str, x: f64) -> String {
    format!("{what}: {x:e} is not a plausible value for a robot (every number must be within +-1e9 in the file's units); correct it")
}

/// A robot file's TOML text parsed once: each table's reader (the geometry, the
/// `[calibration.nominal]` check, the `[model]` table in `model::record`) deserialises its own
/// struct from a copy of the one parsed document instead of parsing the text again (the same
/// values, spans and messages as `toml::from_str` on the text, which does exactly this parse
/// and then deserialises).
#[derive(Clone)]
pub struct TomlDoc<'a> {
    doc: toml_edit::ImDocument<&'a str>,
}

impl<'a> TomlDoc<'a> {
    /// Parse `text`; a syntax error is returned with its span.
    pub fn parse(text: &'a str) -> std::result::Result<Self, toml_edit::de::Error> {
        Ok(TomlDoc {
            doc: toml_edit::ImDocument::parse(text)?,
        })
    }

    /// Deserialise `T` from the document (`Spanned` values keep their spans in the text).
    pub fn get<T: serde::de::DeserializeOwned>(
        &self,
    ) -> std::result::Result<T, toml_edit::de::Error> {
        T::deserialize(toml_edit::de::Deserializer::from(self.doc.clone()))
    }
}

struct Ctx<'a> {
    path: &'a str,
    text: &'a str,
    doc: &'a TomlDoc<'a>,
}

/// A TOML syntax or type error of robot file `path` (text `text`) at its line and column, its
/// message after `prefix`.
pub fn toml_error(e: &toml_edit::de::Error, text: &str, path: &str, prefix: &str) -> Error {
    let (l, c) = e.span().map_or((1, 1), |s| line_col(text, s.start));
    Error::input(
        Location::at(path, l, c.to_string()),
        format!("{prefix}{}", e.message().trim()),
    )
}

impl Ctx<'_> {
    fn at(&self, span: std::ops::Range<usize>, message: impl Into<String>) -> Error {
        let (l, c) = line_col(self.text, span.start);
        Error::input(Location::at(self.path, l, c.to_string()), message)
    }
    fn finite(&self, v: &toml::Spanned<f64>, what: &str) -> Result<f64> {
        let x = *v.get_ref();
        if x.is_finite() && x.abs() > MAX_VALUE {
            Err(self.at(v.span(), implausible(what, x)))
        } else if x.is_finite() {
            Ok(x)
        } else {
            Err(self.at(
                v.span(),
                format!("{what} must be a finite number, found {x}"),
            ))
        }
    }
    fn finite_arr<const N: usize>(
        &self,
        v: &toml::Spanned<[f64; N]>,
        what: &str,
    ) -> Result<[f64; N]> {
        let x = *v.get_ref();
        if let Some(big) = x.iter().find(|a| a.is_finite() && a.abs() > MAX_VALUE) {
            Err(self.at(v.span(), implausible(what, *big)))
        } else if x.iter().all(|a| a.is_finite()) {
            Ok(x)
        } else {
            Err(self.at(
                v.span(),
                format!("{what} must hold finite numbers, found {x:?}"),
            ))
        }
    }
}

/// The most joints a robot file may have: far above any serial arm, and low enough that the
/// work per row (quadratic in the joints for Jacobians) stays bounded.
pub const MAX_JOINTS: usize = 64;

impl Robot {
    /// A URDF given where a robot file is expected: `MODEL.urdf` (the chain from the root link to
    /// the only leaf), `MODEL.urdf#TIP` (to link TIP) or `MODEL.urdf#BASE:TIP`. `None` when the
    /// path does not name a `.urdf` file (so it is read as TOML).
    pub fn from_urdf_arg(path: &Path) -> Option<Result<Robot>> {
        let is_urdf = |p: &Path| {
            p.extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("urdf"))
        };
        if is_urdf(path) || path.exists() {
            return is_urdf(path).then(|| urdf::import_file(path, None, None));
        }
        let s = path.to_str()?;
        let (file, link) = s.rsplit_once('#')?;
        let file = Path::new(file);
        if !is_urdf(file) {
            return None;
        }
        let robot = (|| {
            let text = std::fs::read_to_string(file).map_err(|e| Error::Io {
                path: file.display().to_string(),
                source: e,
            })?;
            let name = file.display().to_string();
            // The whole fragment as the tip link first: link names may hold ':'.
            match urdf::import_str(&text, &name, None, Some(link)) {
                Err(e) if link.contains(':') => {
                    let (base, tip) = link.split_once(':').expect("has ':'");
                    urdf::import_str(&text, &name, Some(base), Some(tip)).map_err(|_| e)
                }
                r => r,
            }
        })();
        Some(robot.map(|mut r| {
            r.path = s.to_string();
            r
        }))
    }

    /// Parse and validate robot TOML text but for its `[model]` table (left `None`; the whole
    /// file is read by `Robot::from_toml_str`, in `model::record`); `path` names it in messages.
    pub fn geometry_from_toml_str(text: &str, path: &str) -> Result<Robot> {
        let doc = TomlDoc::parse(text).map_err(|e| toml_error(&e, text, path, ""))?;
        Robot::geometry_from_doc(&doc, text, path)
    }

    /// [`Robot::geometry_from_toml_str`] of the parsed `doc` of `text`.
    pub fn geometry_from_doc(doc: &TomlDoc, text: &str, path: &str) -> Result<Robot> {
        let ctx = Ctx { path, text, doc };
        let raw: RobotToml = doc.get().map_err(|e| toml_error(&e, text, path, ""))?;
        let mut units = Units::default();
        if let Some(u) = &raw.units {
            if let Some(l) = &u.length {
                units.length = LengthUnit::parse(l.get_ref()).ok_or_else(|| {
                    ctx.at(
                        l.span(),
                        format!(
                            "unknown length unit '{}': expected \"mm\" or \"m\"",
                            l.get_ref()
                        ),
                    )
                })?;
            }
            if let Some(a) = &u.angle {
                units.angle = AngleUnit::parse(a.get_ref()).ok_or_else(|| {
                    ctx.at(
                        a.span(),
                        format!(
                            "unknown angle unit '{}': expected \"deg\" or \"rad\"",
                            a.get_ref()
                        ),
                    )
                })?;
            }
        }
        let pose = |p: &Option<toml::Spanned<PoseToml>>, what: &str| -> Result<[f64; 6]> {
            let mut out = [0.0; 6];
            if let Some(p) = p {
                if let Some(xyz) = &p.get_ref().xyz {
                    out[..3].copy_from_slice(&ctx.finite_arr(xyz, &format!("{what}.xyz"))?);
                }
                if let Some(rpy) = &p.get_ref().rpy {
                    out[3..].copy_from_slice(&ctx.finite_arr(rpy, &format!("{what}.rpy"))?);
                }
            }
            Ok(out)
        };
        let base = pose(&raw.base, "base")?;
        let tool = pose(&raw.tool, "tool")?;
        if raw.joint.is_empty() {
            return Err(Error::input(
                Location::file(path),
                "no [[joint]] tables: a robot needs at least one joint",
            ));
        }
        if raw.joint.len() > MAX_JOINTS {
            return Err(Error::input(
                Location::file(path),
                format!(
                    "{} [[joint]] tables: kincal handles at most {MAX_JOINTS} joints (a serial arm has 5 to 7)",
                    raw.joint.len()
                ),
            ));
        }
        let mut joints = Vec::new();
        for (i, spanned) in raw.joint.iter().enumerate() {
            let j = spanned.get_ref();
            let n = i + 1;
            let convention = match j.convention.unwrap_or_default() {
                ConventionToml::Dh => Convention::Dh,
                ConventionToml::Mdh => Convention::Mdh,
                ConventionToml::Ets => Convention::Ets,
            };
            let kind = match j.kind.unwrap_or_default() {
                JointTypeToml::Revolute => JointType::Revolute,
                JointTypeToml::Prismatic => JointType::Prismatic,
            };
            let mut joint = Joint {
                convention,
                kind,
                a: 0.0,
                d: 0.0,
                alpha: 0.0,
                theta: 0.0,
                beta: 0.0,
                chain: Vec::new(),
                limits: None,
            };
            if let Some(l) = &j.limits {
                let lim = ctx.finite_arr(l, &format!("joint {n} limits"))?;
                if lim[0] >= lim[1] {
                    return Err(ctx.at(
                        l.span(),
                        format!(
                            "joint {n} limits must be [min, max] with min < max, found {lim:?}"
                        ),
                    ));
                }
                joint.limits = Some(lim);
            }
            match convention {
                Convention::Dh | Convention::Mdh => {
                    if let Some(c) = &j.chain {
                        return Err(ctx.at(
                            c.span(),
                            format!(
                                "joint {n}: 'chain' is only for convention = \"ets\" (this joint is \"{}\")",
                                convention.name()
                            ),
                        ));
                    }
                    let req = |v: &Option<toml::Spanned<f64>>, field: &str| -> Result<f64> {
                        match v {
                            Some(v) => ctx.finite(v, &format!("joint {n} {field}")),
                            None => Err(ctx.at(
                                spanned.span(),
                                format!(
                                    "joint {n} ({}): missing field '{field}' (a number in {})",
                                    convention.name(),
                                    if field == "alpha" {
                                        units.angle.name()
                                    } else {
                                        units.length.name()
                                    }
                                ),
                            )),
                        }
                    };
                    joint.a = req(&j.a, "a")?;
                    joint.d = req(&j.d, "d")?;
                    joint.alpha = req(&j.alpha, "alpha")?;
                    if let Some(t) = &j.theta {
                        joint.theta = ctx.finite(t, &format!("joint {n} theta"))?;
                    }
                    if let Some(b) = &j.beta {
                        if convention == Convention::Mdh {
                            return Err(ctx.at(
                                b.span(),
                                format!("joint {n}: 'beta' (Hayati) is only defined for convention = \"dh\""),
                            ));
                        }
                        joint.beta = ctx.finite(b, &format!("joint {n} beta"))?;
                    }
                }
                Convention::Ets => {
                    for (field, v) in [
                        ("a", &j.a),
                        ("d", &j.d),
                        ("alpha", &j.alpha),
                        ("theta", &j.theta),
                        ("beta", &j.beta),
                    ] {
                        if let Some(v) = v {
                            return Err(ctx.at(
                                v.span(),
                                format!("joint {n}: '{field}' is not used with convention = \"ets\"; write the link as a 'chain'"),
                            ));
                        }
                    }
                    let c = j.chain.as_ref().ok_or_else(|| {
                        ctx.at(
                            spanned.span(),
                            format!("joint {n} (ets): missing field 'chain', e.g. chain = \"tz(750) rx(-90) rz(q)\""),
                        )
                    })?;
                    // The span covers the quotes; the string starts one byte later.
                    let chain = ets::parse(c.get_ref()).map_err(|e| {
                        let start = c.span().start
                            + 1
                            + c.get_ref()
                                .char_indices()
                                .nth(e.offset)
                                .map_or(0, |(b, _)| b);
                        ctx.at(start..start, format!("joint {n} chain: {}", e.message))
                    })?;
                    let carriers: Vec<&EtsElement> = chain.iter().filter(|e| e.joint).collect();
                    if carriers.len() != 1 {
                        return Err(ctx.at(
                            c.span(),
                            format!("joint {n} chain: exactly one element must carry the joint variable q (e.g. rz(q))"),
                        ));
                    }
                    let rot = carriers[0].op.is_rotation();
                    if rot != (kind == JointType::Revolute) {
                        return Err(ctx.at(
                            c.span(),
                            format!(
                                "joint {n} chain: a {} joint needs q in a {} element",
                                if rot { "prismatic" } else { "revolute" },
                                if rot {
                                    "translation (tx, ty, tz)"
                                } else {
                                    "rotation (rx, ry, rz)"
                                }
                            ),
                        ));
                    }
                    joint.chain = chain;
                }
            }
            joints.push(joint);
        }
        let robot = Robot {
            name: raw.name,
            source: raw.source,
            units,
            base,
            tool,
            joints,
            identify: None,
            calibration: raw.calibration,
            urdf: None,
            model: None,
            path: path.to_string(),
        };
        let identify = match &raw.identify {
            None => None,
            Some(idt) => {
                let names = robot.param_names();
                let mut list = Vec::new();
                for p in &idt.get_ref().params {
                    let s = p.get_ref();
                    if !names::matches_any(s, &names) {
                        return Err(ctx.at(
                            p.span(),
                            format!(
                                "[identify] params: no parameter matches '{s}'; {}",
                                names::naming_hint(&robot)
                            ),
                        ));
                    }
                    list.push(s.clone());
                }
                Some(list)
            }
        };
        let urdf = match &raw.urdf {
            None => None,
            Some(t) => {
                let at = |m: String| ctx.at(t.span(), m);
                let names = urdf::UrdfNames::from_toml(t.get_ref(), &at)?;
                names
                    .ranges(&robot)
                    .map_err(|m| at(format!("[urdf] table: {m}")))?;
                Some(names)
            }
        };
        let robot = Robot {
            identify,
            urdf,
            ..robot
        };
        robot.check_nominal_record(&ctx)?;
        Ok(robot)
    }

    /// Validate `[calibration.nominal]`, if present: every key a parameter of this robot, every
    /// value a finite number.
    fn check_nominal_record(&self, ctx: &Ctx) -> Result<()> {
        let record: schema::CalibrationRecordToml = ctx
            .doc
            .get()
            .map_err(|e| toml_error(&e, ctx.text, ctx.path, "[calibration.nominal]: "))?;
        let Some(values) = record.calibration.and_then(|c| c.nominal) else {
            return Ok(());
        };
        let params = self.compile().1;
        for (name, v) in &values {
            let what = format!("[calibration.nominal] {name}");
            ctx.finite(v, &what)?;
            if !params.iter().any(|p| &p.name == name) {
                return Err(ctx.at(
                    v.span(),
                    format!(
                        "{what}: no such parameter in this robot; {}",
                        names::naming_hint(self)
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The `[calibration.nominal]` record a calibrated file carries: for every parameter whose
    /// value in `calibrated` differs from `nominal`, the nominal value (file units), so that
    /// [`Robot::nominal_from_record`] can rebuild the nominal robot without its file.
    pub fn nominal_record(nominal: &Robot, calibrated: &Robot) -> toml::Table {
        let mut t = toml::Table::new();
        for p in nominal.compile().1 {
            let (Some(n), Some(c)) = (nominal.value(p.id), calibrated.value(p.id)) else {
                continue;
            };
            if n != c {
                t.insert(p.name, n.into());
            }
        }
        t
    }

    /// The nominal robot this calibrated file was made from, rebuilt from its
    /// `[calibration.nominal]` record; `None` when the file has no such record (a nominal file,
    /// or one written by another tool). Validated when the file was read.
    pub fn nominal_from_record(&self) -> Option<Robot> {
        let record = self.calibration.as_ref()?.get("nominal")?.as_table()?;
        let params = self.compile().1;
        let mut r = self.clone();
        for (name, v) in record {
            let value = v.as_float().or_else(|| v.as_integer().map(|i| i as f64))?;
            let p = params.iter().find(|p| &p.name == name)?;
            if !r.set_value(p.id, value) {
                return None;
            }
        }
        r.calibration = None;
        // The nominal robot has no fitted terms.
        r.model = None;
        Some(r)
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The chain (mm, rad) and its named parameters, one per element, in chain order:
    /// base `x y z rz ry rx`, then each joint's elements, then tool `x y z rz ry rx`.
    pub fn compile(&self) -> (Chain, Vec<Param>) {
        self.compile_with(true)
    }

    /// [`Robot::compile`], the parameters named when `named` (else their names are empty: what
    /// [`Robot::chain`] and [`Robot::reach`] need costs no name formatting).
    fn compile_with(&self, named: bool) -> (Chain, Vec<Param>) {
        let name = |a: std::fmt::Arguments| {
            if named {
                a.to_string()
            } else {
                String::new()
            }
        };
        let u = &self.units;
        let mut el = Vec::new();
        let mut params = Vec::new();
        let mut push = |op: Op,
                        v_file: f64,
                        joint: Option<usize>,
                        name: String,
                        group: ParamGroup,
                        id: ParamId,
                        el: &mut Vec<Element>| {
            let q = op.quantity();
            params.push(Param {
                name,
                quantity: q,
                element: el.len(),
                group,
                id,
            });
            el.push(Element {
                op,
                value: u.to_internal(q, v_file),
                joint,
            });
        };
        // (op, index into the pose array, name), in chain order.
        const POSE: [(Op, usize, &str); 6] = [
            (Op::Tx, 0, "x"),
            (Op::Ty, 1, "y"),
            (Op::Tz, 2, "z"),
            (Op::Rz, 5, "rz"),
            (Op::Ry, 4, "ry"),
            (Op::Rx, 3, "rx"),
        ];
        for (op, i, n) in POSE {
            let (g, id) = (ParamGroup::Base, ParamId::Base(i));
            push(
                op,
                self.base[i],
                None,
                name(format_args!("base.{n}")),
                g,
                id,
                &mut el,
            );
        }
        for (i, j) in self.joints.iter().enumerate() {
            let n = i + 1;
            let g = ParamGroup::Joint(i);
            let rev = j.kind == JointType::Revolute;
            let (jr, jp) = if rev {
                (Some(i), None)
            } else {
                (None, Some(i))
            };
            let row = |f: RowField| ParamId::Row(i, f);
            match j.convention {
                Convention::Dh => {
                    let theta = row(RowField::Theta);
                    push(
                        Op::Rz,
                        j.theta,
                        jr,
                        name(format_args!("theta{n}")),
                        g,
                        theta,
                        &mut el,
                    );
                    push(
                        Op::Tz,
                        j.d,
                        jp,
                        name(format_args!("d{n}")),
                        g,
                        row(RowField::D),
                        &mut el,
                    );
                    push(
                        Op::Tx,
                        j.a,
                        None,
                        name(format_args!("a{n}")),
                        g,
                        row(RowField::A),
                        &mut el,
                    );
                    let alpha = row(RowField::Alpha);
                    push(
                        Op::Rx,
                        j.alpha,
                        None,
                        name(format_args!("alpha{n}")),
                        g,
                        alpha,
                        &mut el,
                    );
                    let beta = row(RowField::Beta);
                    push(
                        Op::Ry,
                        j.beta,
                        None,
                        name(format_args!("beta{n}")),
                        g,
                        beta,
                        &mut el,
                    );
                }
                Convention::Mdh => {
                    let alpha = row(RowField::Alpha);
                    push(
                        Op::Rx,
                        j.alpha,
                        None,
                        name(format_args!("alpha{n}")),
                        g,
                        alpha,
                        &mut el,
                    );
                    push(
                        Op::Tx,
                        j.a,
                        None,
                        name(format_args!("a{n}")),
                        g,
                        row(RowField::A),
                        &mut el,
                    );
                    let theta = row(RowField::Theta);
                    push(
                        Op::Rz,
                        j.theta,
                        jr,
                        name(format_args!("theta{n}")),
                        g,
                        theta,
                        &mut el,
                    );
                    push(
                        Op::Tz,
                        j.d,
                        jp,
                        name(format_args!("d{n}")),
                        g,
                        row(RowField::D),
                        &mut el,
                    );
                }
                Convention::Ets => {
                    for (k, e) in j.chain.iter().enumerate() {
                        push(
                            e.op,
                            e.value,
                            e.joint.then_some(i),
                            name(format_args!("link{n}.e{}", k + 1)),
                            g,
                            ParamId::Ets(i, k),
                            &mut el,
                        );
                    }
                }
            }
        }
        for (op, i, n) in POSE {
            let (g, id) = (ParamGroup::Tool, ParamId::Tool(i));
            push(
                op,
                self.tool[i],
                None,
                name(format_args!("tool.{n}")),
                g,
                id,
                &mut el,
            );
        }
        (Chain::new(el), params)
    }

    /// The arm's reach (mm): the sum of the constant translations of its joint rows and tool,
    /// without the base placement (which says where the arm stands, not how large it is), at
    /// least 1 mm. The scale of the robot: the default orientation weight of pose logs, the
    /// bound of a plausible measurement. (Not [`Chain::translation_sum`], which counts the base.)
    pub fn reach(&self) -> f64 {
        let (chain, params) = self.compile_with(false);
        params
            .iter()
            .filter(|p| p.group != ParamGroup::Base && p.quantity == Quantity::Length)
            .map(|p| chain.elements[p.element].value.abs())
            .sum::<f64>()
            .max(1.0)
    }

    /// The base transform (internal units): the measurement frame to the robot's base.
    pub fn base_frame(&self) -> crate::kinematics::Frame {
        let u = &self.units;
        let b = &self.base;
        crate::kinematics::Frame::from_pose(
            [u.len_in(b[0]), u.len_in(b[1]), u.len_in(b[2])],
            [u.ang_in(b[3]), u.ang_in(b[4]), u.ang_in(b[5])],
        )
    }

    /// Set the base transform from a frame (internal units), written in file units.
    pub fn set_base_frame(&mut self, frame: &crate::kinematics::Frame) {
        let u = self.units;
        let p = frame.to_pose();
        self.base = [
            u.len_out(p[0]),
            u.len_out(p[1]),
            u.len_out(p[2]),
            u.ang_out(p[3]),
            u.ang_out(p[4]),
            u.ang_out(p[5]),
        ];
    }

    /// The compiled chain alone.
    pub fn chain(&self) -> Chain {
        self.compile_with(false).0
    }

    /// All parameter names in chain order.
    pub fn param_names(&self) -> Vec<String> {
        self.compile().1.into_iter().map(|p| p.name).collect()
    }

    /// The typed handle of the parameter named `name` (as [`Robot::compile`] names it), `None`
    /// when this robot has no such parameter. For names that come from a user or a file; code
    /// holding a [`Param`] uses its `id`.
    pub fn param_id(&self, name: &str) -> Option<ParamId> {
        self.compile()
            .1
            .into_iter()
            .find(|p| p.name == name)
            .map(|p| p.id)
    }

    /// The error for a parameter name this robot does not have, with the naming hint.
    fn unknown_param(&self, name: &str) -> Error {
        Error::input(
            Location::file(&self.path),
            format!("unknown parameter '{name}'; {}", names::naming_hint(self)),
        )
    }

    /// A parameter's value in file units; `None` for an error-model coefficient
    /// ([`ParamId::Term`]) and for a handle of a differently built robot.
    pub fn value(&self, id: ParamId) -> Option<f64> {
        match id {
            // A dh or mdh row holds no chain: the copy allocates nothing.
            ParamId::Row(j, f) => row_field(&mut self.joints.get(j)?.clone(), f).copied(),
            ParamId::Ets(j, k) => {
                let row = self.joints.get(j)?;
                (row.convention == Convention::Ets)
                    .then(|| row.chain.get(k).map(|e| e.value))
                    .flatten()
            }
            ParamId::Base(i) => self.base.get(i).copied(),
            ParamId::Tool(i) => self.tool.get(i).copied(),
            ParamId::Term(_) => None,
        }
    }

    /// Mutable access to a parameter's value (file units); `None` as for [`Robot::value`].
    fn slot_mut(&mut self, id: ParamId) -> Option<&mut f64> {
        match id {
            ParamId::Row(j, f) => row_field(self.joints.get_mut(j)?, f),
            ParamId::Ets(j, k) => {
                let row = self.joints.get_mut(j)?;
                if row.convention != Convention::Ets {
                    return None;
                }
                row.chain.get_mut(k).map(|e| &mut e.value)
            }
            ParamId::Base(i) => self.base.get_mut(i),
            ParamId::Tool(i) => self.tool.get_mut(i),
            ParamId::Term(_) => None,
        }
    }

    /// Set a parameter's value in file units; `false` (nothing changed) where [`Robot::value`]
    /// is `None`.
    pub fn set_value(&mut self, id: ParamId, value: f64) -> bool {
        match self.slot_mut(id) {
            Some(s) => {
                *s = value;
                true
            }
            None => false,
        }
    }

    /// Read a parameter's value in file units by name (a name from a user or a file).
    pub fn get_param(&self, name: &str) -> Option<f64> {
        self.param_id(name).and_then(|id| self.value(id))
    }

    /// Set a parameter's value in file units by name (a name from a user or a file). Errors if
    /// the name does not exist.
    pub fn set_param(&mut self, name: &str, value: f64) -> Result<()> {
        match self.param_id(name) {
            Some(id) if self.set_value(id, value) => Ok(()),
            _ => Err(self.unknown_param(name)),
        }
    }

    /// A copy with additive errors applied: `actual = nominal + error`, errors in file units.
    pub fn with_errors<'a>(
        &self,
        errors: impl IntoIterator<Item = (&'a str, f64)>,
    ) -> Result<Robot> {
        let params = self.compile().1;
        let mut r = self.clone();
        for (name, e) in errors {
            let id = params
                .iter()
                .find(|p| p.name == name)
                .map(|p| p.id)
                .ok_or_else(|| self.unknown_param(name))?;
            let v = r.value(id).ok_or_else(|| self.unknown_param(name))?;
            r.set_value(id, v + e);
        }
        Ok(r)
    }

    /// A copy whose chain values are those of `chain` (mm, rad), written back in file units.
    /// `chain` must have been compiled from this robot (same structure).
    pub fn with_chain_values(&self, chain: &Chain) -> Robot {
        let (own, params) = self.compile();
        let mut r = self.clone();
        for p in &params {
            let new = chain.elements[p.element].value;
            if new != own.elements[p.element].value {
                r.set_value(p.id, self.units.to_file(p.quantity, new));
            }
        }
        r
    }

    /// Joint limits in internal units (mm or rad), `None` where the file gives none.
    pub fn limits_internal(&self) -> Vec<Option<[f64; 2]>> {
        self.joints
            .iter()
            .map(|j| {
                j.limits.map(|l| {
                    let q = if j.kind == JointType::Revolute {
                        Quantity::Angle
                    } else {
                        Quantity::Length
                    };
                    [
                        self.units.to_internal(q, l[0]),
                        self.units.to_internal(q, l[1]),
                    ]
                })
            })
            .collect()
    }

    /// The quantity of each joint variable.
    pub fn joint_quantities(&self) -> Vec<Quantity> {
        self.joints
            .iter()
            .map(|j| {
                if j.kind == JointType::Revolute {
                    Quantity::Angle
                } else {
                    Quantity::Length
                }
            })
            .collect()
    }

    /// Joint values from file units to internal units.
    pub fn joints_in(&self, q: &[f64]) -> Vec<f64> {
        self.joint_quantities()
            .iter()
            .zip(q)
            .map(|(k, v)| self.units.to_internal(*k, *v))
            .collect()
    }

    /// Joint values from internal to file units.
    pub fn joints_out(&self, q: &[f64]) -> Vec<f64> {
        self.joint_quantities()
            .iter()
            .zip(q)
            .map(|(k, v)| self.units.to_file(*k, *v))
            .collect()
    }

    /// The robot as TOML text, readable by every command.
    pub fn to_toml_string(&self) -> String {
        let out = RobotOut {
            name: self.name.clone(),
            source: self.source.clone(),
            units: UnitsOut {
                length: self.units.length.name(),
                angle: self.units.angle.name(),
            },
            base: PoseOut {
                xyz: [self.base[0], self.base[1], self.base[2]],
                rpy: [self.base[3], self.base[4], self.base[5]],
            },
            tool: PoseOut {
                xyz: [self.tool[0], self.tool[1], self.tool[2]],
                rpy: [self.tool[3], self.tool[4], self.tool[5]],
            },
            joint: self
                .joints
                .iter()
                .enumerate()
                .map(|(i, j)| {
                    let dhlike = j.convention != Convention::Ets;
                    let mass = self
                        .model
                        .as_ref()
                        .and_then(|m| m.masses.get(i).copied().flatten());
                    JointOut {
                        convention: match j.convention {
                            Convention::Dh => ConventionToml::Dh,
                            Convention::Mdh => ConventionToml::Mdh,
                            Convention::Ets => ConventionToml::Ets,
                        },
                        kind: match j.kind {
                            JointType::Revolute => JointTypeToml::Revolute,
                            JointType::Prismatic => JointTypeToml::Prismatic,
                        },
                        a: dhlike.then_some(j.a),
                        d: dhlike.then_some(j.d),
                        alpha: dhlike.then_some(j.alpha),
                        theta: dhlike.then_some(j.theta),
                        beta: (j.convention == Convention::Dh && j.beta != 0.0).then_some(j.beta),
                        limits: j.limits,
                        chain: (!dhlike).then(|| ets::format(&j.chain)),
                        mass: mass.map(|m| m.0),
                        com: mass.map(|m| m.1),
                    }
                })
                .collect(),
            identify: self
                .identify
                .as_ref()
                .map(|p| IdentifyOut { params: p.clone() }),
            calibration: self.calibration.clone(),
            urdf: self.urdf.as_ref().map(|u| u.to_toml()),
            model: self.model.as_ref().map(|m| m.to_table()),
        };
        toml::to_string(&out).expect("robot serialises")
    }
}

#[cfg(test)]
mod tests;
