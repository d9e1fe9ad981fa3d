//! Parameter selection: which chain values are free in an identification.
//!
//! A selection comes from `--params` (names and glob patterns such as `alpha*`, `base.*`, with a
//! leading `-` to remove, and `default` for the complete default), from the robot's `[identify]`
//! table, or from the complete default set of [`default_names`].

use crate::error::{Error, Location, Result};
pub use crate::robot::names::{expand_pattern, glob, naming_hint};
use crate::robot::{Convention, Param, ParamGroup, ParamId, Robot, RowField};
use crate::units::Quantity;

/// The free parameters of one identification, in the robot's chain order.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSet {
    /// The chosen parameters.
    pub params: Vec<Param>,
}

impl ParamSet {
    /// Number of free parameters.
    pub fn len(&self) -> usize {
        self.params.len()
    }
    /// True when nothing is free.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }
    /// Chain element index of each parameter.
    pub fn elements(&self) -> Vec<usize> {
        self.params.iter().map(|p| p.element).collect()
    }
    /// Names in order.
    pub fn names(&self) -> Vec<String> {
        self.params.iter().map(|p| p.name.clone()).collect()
    }
    /// Keep only the parameters at the given positions.
    pub fn subset(&self, keep: &[usize]) -> ParamSet {
        ParamSet {
            params: keep.iter().map(|&i| self.params[i].clone()).collect(),
        }
    }
    /// Position of a parameter by name.
    pub fn position(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }
    /// Whether any base parameter is free.
    pub fn has_base(&self) -> bool {
        self.params.iter().any(|p| p.group == ParamGroup::Base)
    }
    /// Scale of each parameter: 1 for lengths, `length_scale` (mm per rad) for angles, so that a
    /// scaled step is a displacement in mm.
    pub fn scales(&self, length_scale: f64) -> Vec<f64> {
        self.params
            .iter()
            .map(|p| match p.quantity {
                Quantity::Length => 1.0,
                Quantity::Angle => length_scale,
            })
            .collect()
    }
}

/// The complete default parameter set: every base and tool parameter and every joint element,
/// except that Hayati's `beta` is used only where two consecutive joint axes are nominally parallel
/// (and there replaces `d` of that row, as Zhong and Lewis and Motta et al. do), and is left out
/// elsewhere.
pub fn default_names(robot: &Robot) -> Vec<String> {
    let (chain, params) = robot.compile();
    let parallel = parallel_rows(robot, &chain);
    params
        .iter()
        .filter(|p| match p.group {
            ParamGroup::Joint(j) if robot.joints[j].convention == Convention::Dh => match p.id {
                ParamId::Row(_, RowField::Beta) => parallel[j],
                // A prismatic joint's d carries the joint variable: keep its offset.
                ParamId::Row(_, RowField::D) => {
                    !parallel[j] || robot.joints[j].kind == crate::robot::JointType::Prismatic
                }
                _ => true,
            },
            _ => true,
        })
        .map(|p| p.name.clone())
        .collect()
}

/// For each joint, whether its axis is nominally parallel to the next joint's axis (at zero joints).
pub fn parallel_rows(robot: &Robot, chain: &crate::kinematics::Chain) -> Vec<bool> {
    let frames = chain.frames(&vec![0.0; chain.joints]);
    let axis = |j: usize| {
        let k = chain.joint_elements[j];
        let e = &chain.elements[k];
        let before = if k == 0 {
            crate::kinematics::Frame::identity()
        } else {
            frames[k - 1]
        };
        before.r.column(e.op.axis()).into_owned()
    };
    (0..robot.dof())
        .map(|j| {
            j + 1 < robot.dof()
                && robot.joints[j].kind == crate::robot::JointType::Revolute
                && robot.joints[j + 1].kind == crate::robot::JointType::Revolute
                && axis(j).cross(&axis(j + 1)).norm() < 1e-6
        })
        .collect()
}

/// Resolve a selection into a [`ParamSet`].
///
/// `list` is `--params` split at commas (patterns allowed, `-pattern` removes, `default` adds the
/// complete default); when `None`, the robot's `[identify]` table is used, and failing that the
/// complete default. `origin` names where the list came from, for messages.
pub fn select(robot: &Robot, list: Option<&[String]>, origin: &str) -> Result<ParamSet> {
    select_with_terms(robot, &[], list, origin)
}

/// [`select`] over the chain's parameters and the coefficients `terms` of an error model
/// ([`crate::model::ErrorModel::params`]): patterns match both (`q3.*`, `*.spline.*`, `c*`),
/// the default and `default` include every coefficient, and without `list` every coefficient is
/// added to the robot's `[identify]` set. The chosen chain parameters come first in chain order,
/// then the coefficients in model order.
pub fn select_with_terms(
    robot: &Robot,
    terms: &[Param],
    list: Option<&[String]>,
    origin: &str,
) -> Result<ParamSet> {
    let (_, mut params) = robot.compile();
    params.extend(terms.iter().cloned());
    let names: Vec<String> = params.iter().map(|p| p.name.clone()).collect();
    let mut defaults = default_names(robot);
    defaults.extend(terms.iter().map(|t| t.name.clone()));
    let entries: Vec<String> = match list {
        Some(l) => l.to_vec(),
        None => match &robot.identify {
            Some(l) => l
                .iter()
                .cloned()
                .chain(terms.iter().map(|t| t.name.clone()))
                .collect(),
            None => vec!["default".to_string()],
        },
    };
    // A set: a wide model (thousands of spline coefficients) must not make this quadratic. The
    // order given does not matter (chain order below).
    let mut chosen: std::collections::HashSet<String> = std::collections::HashSet::new();
    let known: std::collections::HashSet<&str> = names.iter().map(String::as_str).collect();
    for raw in &entries {
        let e = raw.trim();
        if e.is_empty() {
            continue;
        }
        let (remove, pat) = match e.strip_prefix('-') {
            Some(p) => (true, p),
            None => (false, e),
        };
        let hits = if pat == "default" {
            defaults.clone()
        } else if !pat.contains(['*', '?']) && pat != "all" {
            if known.contains(pat) {
                vec![pat.to_string()]
            } else {
                Vec::new()
            }
        } else {
            expand_pattern(pat, &names)
        };
        if hits.is_empty() {
            return Err(Error::input(
                Location::file(origin),
                format!("parameter '{pat}' does not exist; {}", naming_hint(robot)),
            ));
        }
        for h in hits {
            if remove {
                chosen.remove(&h);
            } else {
                chosen.insert(h);
            }
        }
    }
    // Chain order, whatever order they were given in.
    Ok(ParamSet {
        params: params
            .into_iter()
            .filter(|p| chosen.contains(&p.name))
            .collect(),
    })
}
