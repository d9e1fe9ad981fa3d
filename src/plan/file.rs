//! The plan file: `id,q1..qN,set` in the robot file's units, `set` being `train` or
//! `validation`; and reading joint configurations back (a plan, or a log of configurations
//! already measured for `--augment`).

use super::{Plan, PlanSet};
use crate::error::{Error, Result};
use crate::io::{csvlog::joint_names, read_table, Input, TableSpec};
use crate::robot::Robot;

/// The plan as CSV: `id,q1..qN,set` in the robot file's units.
pub fn csv(robot: &Robot, plan: &Plan) -> String {
    let mut out = String::from("id");
    for q in joint_names(robot.dof()) {
        out.push(',');
        out.push_str(&q);
    }
    out.push_str(",set\n");
    for (i, (q, s)) in plan.configs.iter().zip(&plan.sets).enumerate() {
        out.push_str(&(i + 1).to_string());
        for v in robot.joints_out(q) {
            out.push(',');
            crate::simulate::csv::write_num(&mut out, v);
        }
        out.push_str(match s {
            PlanSet::Train => ",train\n",
            PlanSet::Validation => ",validation\n",
        });
    }
    out
}

/// Joint configurations read from a CSV file with columns `q1..qN` (robot file's units), and the
/// `id` and `set` columns when present.
#[derive(Debug, Clone, Default)]
pub struct Configurations {
    /// The input's name.
    pub source: String,
    /// Configurations in internal units (mm, rad).
    pub configs: Vec<Vec<f64>>,
    /// File line of each.
    pub lines: Vec<u64>,
    /// The `id` column.
    pub ids: Option<Vec<String>>,
    /// The `set` column, as written.
    pub sets: Option<Vec<String>>,
    /// Each configuration's payload (the `payload` columns, internal units; empty without them).
    pub payload: Vec<Option<crate::model::compliance::Payload>>,
    /// The length unit the payload centres are written back in (the robot file's).
    pub units: crate::units::Units,
}

/// Read joint configurations; every joint within the robot's limits.
pub fn read_configurations(input: &Input, robot: &Robot) -> Result<Configurations> {
    let spec = TableSpec::default()
        .optional(&joint_names(robot.dof()))
        .optional(&crate::measure::payload::PAYLOAD_COLUMNS)
        .text(&["id", "set"]);
    let table = read_table(input, &spec)?;
    crate::measure::logs::check_joints(&table, robot)?;
    if table.is_empty() {
        return Err(Error::input(
            crate::error::Location::file(&table.source),
            "no configurations: the file has a header but no rows",
        ));
    }
    let names = joint_names(robot.dof());
    let cols: Vec<&[f64]> = names.iter().map(|n| table.col(n)).collect();
    let limits = robot.limits_internal();
    let mut configs = Vec::with_capacity(table.len());
    for i in 0..table.len() {
        let q = robot.joints_in(&cols.iter().map(|c| c[i]).collect::<Vec<_>>());
        for (j, (v, l)) in q.iter().zip(&limits).enumerate() {
            if let Some([lo, hi]) = l {
                if *v < lo - 1e-9 || *v > hi + 1e-9 {
                    return Err(Error::input(
                        table.at(i, &names[j]),
                        format!(
                            "{} is outside the joint limits of {} in the robot file; check the file's units or the robot's limits",
                            crate::io::fmt_num(cols[j][i]),
                            names[j]
                        ),
                    ));
                }
            }
        }
        configs.push(q);
    }
    Ok(Configurations {
        source: table.source.clone(),
        configs,
        lines: table.lines.clone(),
        ids: table.text_col("id").map(|v| v.to_vec()),
        sets: table.text_col("set").map(|v| v.to_vec()),
        payload: crate::measure::payload::payload_column(&table, robot)?,
        units: robot.units,
    })
}

/// A simulated log (`id,...` rows as [`crate::simulate::csv`] writes them) with the `id` column
/// of `plan` and its `set` column appended, `validation` written as `test`: the rows identify
/// holds out, and the payload columns of `plan` (`payload,payload_x,payload_y,payload_z`, file
/// units) where it has them.
pub fn label_log(log: &str, plan: &Configurations) -> String {
    let mut out = String::with_capacity(log.len() + 8 * plan.configs.len());
    for (k, line) in log.lines().enumerate() {
        if k == 0 {
            out.push_str(line);
            if plan.sets.is_some() {
                out.push_str(",set");
            }
            if !plan.payload.is_empty() {
                out.push_str(",payload,payload_x,payload_y,payload_z");
            }
            out.push('\n');
            continue;
        }
        let i = k - 1;
        let rest = line.split_once(',').map_or("", |(_, r)| r);
        match &plan.ids {
            Some(ids) => out.push_str(&crate::simulate::csv::text_field(&ids[i])),
            None => out.push_str(line.split(',').next().unwrap_or("")),
        }
        out.push(',');
        out.push_str(rest);
        if let Some(sets) = &plan.sets {
            out.push(',');
            let s = sets[i].trim();
            if s.eq_ignore_ascii_case("validation") {
                out.push_str("test");
            } else {
                out.push_str(&crate::simulate::csv::text_field(s));
            }
        }
        if let Some(Some(p)) = plan.payload.get(i) {
            let u = plan.units;
            for v in [
                p.mass,
                u.len_out(p.centre.x),
                u.len_out(p.centre.y),
                u.len_out(p.centre.z),
            ] {
                out.push(',');
                out.push_str(&crate::io::fmt_num(v));
            }
        }
        out.push('\n');
    }
    out
}
