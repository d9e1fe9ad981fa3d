//! The record of a robot file's `[model]` table (docs/models.md): the term families a robot
//! carries (in the `--model` grammar, [`super::spec`]), its gravity, link masses and payload, and in
//! a calibrated file the joint ranges the terms were fitted on and their coefficients. The plain
//! record and its writing live here, with the robot; reading and checking it against the terms
//! it names is `model::record`'s (`model/` builds on `robot/`, never the other way).

use super::spec::ModelSpec;
use std::collections::BTreeMap;

/// What a robot file says about its non-geometric terms (file units).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelRecord {
    /// The term families.
    pub spec: ModelSpec,
    /// Gravity direction in the robot base frame, when not -z.
    pub gravity: Option<[f64; 3]>,
    /// The joint ranges the maps were fitted on (file units), in a calibrated file.
    pub ranges: Option<Vec<[f64; 2]>>,
    /// Fitted coefficients by name (file units), in a calibrated file.
    pub coefficients: BTreeMap<String, f64>,
    /// Per joint, the mass (kg) and centre of mass (file length unit, in the frame after the
    /// joint's row) of the link it moves: `mass`, `com` in its `[[joint]]` table.
    pub masses: Vec<Option<(f64, [f64; 3])>>,
    /// The payload: mass (kg) and centre in the tool frame (file length unit), `[model.payload]`.
    pub payload: Option<(f64, [f64; 3])>,
}

impl ModelRecord {
    /// The `[model]` table of this record, as written to a robot file.
    pub fn to_table(&self) -> toml::Table {
        let mut t = toml::Table::new();
        t.insert("terms".into(), self.spec.to_string().into());
        if let Some(g) = self.gravity {
            t.insert(
                "gravity".into(),
                toml::Value::Array(g.iter().map(|v| (*v).into()).collect()),
            );
        }
        if let Some((m, c)) = self.payload {
            let mut p = toml::Table::new();
            p.insert("mass".into(), m.into());
            p.insert(
                "com".into(),
                toml::Value::Array(c.iter().map(|v| (*v).into()).collect()),
            );
            t.insert("payload".into(), p.into());
        }
        if let Some(ranges) = &self.ranges {
            t.insert(
                "ranges".into(),
                toml::Value::Array(
                    ranges
                        .iter()
                        .map(|r| toml::Value::Array(vec![r[0].into(), r[1].into()]))
                        .collect(),
                ),
            );
            let c: toml::Table = self
                .coefficients
                .iter()
                .map(|(k, v)| (k.clone(), toml::Value::from(*v)))
                .collect();
            t.insert("coefficients".into(), c.into());
        }
        t
    }

    /// Whether link masses or a payload are given: compliance then has one coefficient per joint.
    pub fn has_masses(&self) -> bool {
        self.masses.iter().any(|m| m.is_some()) || self.payload.is_some()
    }
}
