//! The `--model` grammar: which non-geometric term families an identification fits.
//!
//! ```text
//! model   = term ("+" term)*
//! term    = "geometric"
//!         | "compliance" [ "@" joints ]
//!         | "tilt" [ "@" joints ]
//!         | "harmonics:" order ("," order)* [ "@" joints ]
//!         | "spline:" spacing [ "@" joints ]
//! joints  = range ("," range)*          range = N | N "-" M   (1-based)
//! ```
//!
//! `spacing` is the knot spacing in the robot file's angle unit. Without `@`, compliance and tilts
//! apply to every joint and maps to every revolute joint. `geometric` alone (the default) adds nothing.

use crate::error::{Error, Result};
use std::fmt;

/// One term family of a model, before it is built on a robot.
#[derive(Debug, Clone, PartialEq)]
pub enum TermSpec {
    /// Gravity-torque joint compliance (docs/models.md).
    Compliance {
        /// 0-based joints, `None` for all.
        joints: Option<Vec<usize>>,
    },
    /// Link tilts about the two axes of each joint's frame its own axis is not, proportional to
    /// the gravity moments about them (docs/models.md).
    Tilt {
        /// 0-based joints, `None` for all.
        joints: Option<Vec<usize>>,
    },
    /// Joint-angle harmonics `sin(k q)`, `cos(k q)` of the given orders.
    Harmonics {
        /// Orders `k`, ascending, distinct.
        orders: Vec<u32>,
        /// 0-based joints, `None` for every revolute joint.
        joints: Option<Vec<usize>>,
    },
    /// Uniform cubic B-splines of the joint angle.
    Spline {
        /// Knot spacing in the robot file's angle unit.
        spacing: f64,
        /// 0-based joints, `None` for every revolute joint.
        joints: Option<Vec<usize>>,
    },
}

/// A model: the geometric chain plus zero or more term families.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelSpec {
    /// The term families, in the order given.
    pub terms: Vec<TermSpec>,
}

/// Largest harmonic order accepted (gear orders on the robots measured reach about 120).
pub const MAX_ORDER: u32 = 1000;

fn usage(spec: &str, what: impl fmt::Display) -> Error {
    Error::Usage(format!(
        "--model '{spec}': {what}; write terms joined by '+', e.g. geometric+compliance+harmonics:1,2@1-3+spline:5@1-5 (docs/models.md)"
    ))
}

fn parse_joints(spec: &str, text: &str) -> Result<Vec<usize>> {
    let mut out = Vec::new();
    for part in text.split(',') {
        let part = part.trim();
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let num = |s: &str| -> Result<usize> {
            s.parse::<usize>().ok().filter(|&n| n >= 1).ok_or_else(|| {
                usage(
                    spec,
                    format!("'{part}' is not a joint number or range such as 2 or 1-5"),
                )
            })
        };
        let (a, b) = (num(a)?, num(b)?);
        if a > b {
            return Err(usage(spec, format!("joint range '{part}' runs backwards")));
        }
        for j in a..=b {
            if !out.contains(&(j - 1)) {
                out.push(j - 1);
            }
        }
    }
    out.sort_unstable();
    Ok(out)
}

impl ModelSpec {
    /// The geometric model (no terms).
    pub fn geometric() -> Self {
        ModelSpec::default()
    }

    /// True when no term family is selected.
    pub fn is_geometric(&self) -> bool {
        self.terms.is_empty()
    }

    /// Parse the `--model` grammar (module docs). Errors are usage errors naming the fault.
    pub fn parse(spec: &str) -> Result<ModelSpec> {
        let mut terms = Vec::new();
        if spec.trim().is_empty() {
            return Err(usage(spec, "empty model"));
        }
        for raw in spec.split('+') {
            let t = raw.trim();
            let (head, joints) = match t.split_once('@') {
                Some((h, j)) => (h.trim(), Some(parse_joints(spec, j)?)),
                None => (t, None),
            };
            let (name, args) = match head.split_once(':') {
                Some((n, a)) => (n.trim(), Some(a.trim())),
                None => (head, None),
            };
            let term = match (name, args) {
                ("geometric", None) => {
                    if joints.is_some() {
                        return Err(usage(spec, "'geometric' takes no joints"));
                    }
                    continue;
                }
                ("compliance", None) => TermSpec::Compliance { joints },
                ("tilt", None) => TermSpec::Tilt { joints },
                ("harmonics", Some(a)) => {
                    let mut orders = Vec::new();
                    for o in a.split(',') {
                        let k = o
                            .trim()
                            .parse::<u32>()
                            .ok()
                            .filter(|k| (1..=MAX_ORDER).contains(k))
                            .ok_or_else(|| {
                                usage(
                                    spec,
                                    format!("harmonic order '{}' is not a whole number from 1 to {MAX_ORDER}", o.trim()),
                                )
                            })?;
                        if !orders.contains(&k) {
                            orders.push(k);
                        }
                    }
                    orders.sort_unstable();
                    TermSpec::Harmonics { orders, joints }
                }
                ("spline", Some(a)) => {
                    let spacing: f64 = a.parse().ok().filter(|s: &f64| s.is_finite() && *s > 0.0).ok_or_else(|| {
                        usage(spec, format!("spline knot spacing '{a}' is not a positive number (in the robot's angle unit)"))
                    })?;
                    TermSpec::Spline { spacing, joints }
                }
                ("harmonics", None) => {
                    return Err(usage(spec, "harmonics need their orders, e.g. harmonics:1,2"))
                }
                ("spline", None) => {
                    return Err(usage(spec, "spline needs its knot spacing, e.g. spline:5"))
                }
                ("geometric" | "compliance" | "tilt", Some(_)) => {
                    return Err(usage(spec, format!("'{name}' takes no ':' arguments")))
                }
                _ => {
                    return Err(usage(
                        spec,
                        format!("unknown term '{head}' (known: geometric, compliance, tilt, harmonics:ORDERS, spline:SPACING)"),
                    ))
                }
            };
            if terms.contains(&term) {
                return Err(usage(spec, format!("term '{t}' is given twice")));
            }
            terms.push(term);
        }
        Ok(ModelSpec { terms })
    }

    /// Whether compliance is among the terms.
    pub fn has_compliance(&self) -> bool {
        self.terms
            .iter()
            .any(|t| matches!(t, TermSpec::Compliance { .. }))
    }
}

fn fmt_joints(j: &Option<Vec<usize>>, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    let Some(list) = j else { return Ok(()) };
    write!(f, "@")?;
    // Runs of consecutive joints as ranges.
    let mut i = 0;
    let mut first = true;
    while i < list.len() {
        let mut k = i;
        while k + 1 < list.len() && list[k + 1] == list[k] + 1 {
            k += 1;
        }
        if !first {
            write!(f, ",")?;
        }
        first = false;
        if k == i {
            write!(f, "{}", list[i] + 1)?;
        } else {
            write!(f, "{}-{}", list[i] + 1, list[k] + 1)?;
        }
        i = k + 1;
    }
    Ok(())
}

impl fmt::Display for ModelSpec {
    /// The canonical spelling, which [`ModelSpec::parse`] reads back to the same spec.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "geometric")?;
        for t in &self.terms {
            write!(f, "+")?;
            match t {
                TermSpec::Compliance { joints } => {
                    write!(f, "compliance")?;
                    fmt_joints(joints, f)?;
                }
                TermSpec::Tilt { joints } => {
                    write!(f, "tilt")?;
                    fmt_joints(joints, f)?;
                }
                TermSpec::Harmonics { orders, joints } => {
                    let o: Vec<String> = orders.iter().map(|k| k.to_string()).collect();
                    write!(f, "harmonics:{}", o.join(","))?;
                    fmt_joints(joints, f)?;
                }
                TermSpec::Spline { spacing, joints } => {
                    write!(f, "spline:{spacing}")?;
                    fmt_joints(joints, f)?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints_back() {
        for s in [
            "geometric",
            "geometric+compliance",
            "geometric+compliance@2-3+harmonics:1,2,101@1-3,5+spline:2.5@1-5",
            "geometric+compliance+tilt@2-3",
        ] {
            let m = ModelSpec::parse(s).unwrap();
            assert_eq!(m.to_string(), s);
            assert_eq!(ModelSpec::parse(&m.to_string()).unwrap(), m);
        }
        let m = ModelSpec::parse("spline:5+harmonics:2,1@3").unwrap();
        assert_eq!(
            m.terms,
            vec![
                TermSpec::Spline {
                    spacing: 5.0,
                    joints: None
                },
                TermSpec::Harmonics {
                    orders: vec![1, 2],
                    joints: Some(vec![2])
                }
            ]
        );
        assert!(ModelSpec::parse("geometric").unwrap().is_geometric());
    }

    #[test]
    fn rejects_with_the_fault_named() {
        for (s, what) in [
            ("spline", "knot spacing"),
            ("spline:-1", "positive"),
            ("harmonics:0", "whole number"),
            ("harmonics:1@3-2", "backwards"),
            ("harmonics:1@x", "joint number"),
            ("gravity", "unknown term"),
            ("compliance+compliance", "twice"),
            ("tilt@2+tilt@2", "twice"),
            ("tilt:1", "no ':'"),
            ("", "empty"),
        ] {
            let e = ModelSpec::parse(s).unwrap_err().to_string();
            assert!(e.contains(what), "{s}: {e}");
        }
    }
}
