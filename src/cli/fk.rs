//! `kincal fk`: forward kinematics of every row of a joint log.

use super::logargs::LogArgs;
use crate::error::{Error, Result};
use crate::io::{self, csvlog::joint_names, Input, Output, OutputTarget, TableSpec};
use crate::robot::Robot;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `kincal fk`.
#[derive(Debug, Args)]
pub struct FkArgs {
    /// The robot description (TOML).
    #[arg(long, value_parser = super::file_arg)]
    pub robot: PathBuf,
    /// Write the log here instead of standard output.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
    /// Joint log (CSV with columns q1..qN in the robot file's units); `-` reads standard input.
    pub log: String,
    /// How the log is written.
    #[command(flatten)]
    pub format: LogArgs,
}

const POSE_COLUMNS: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

pub fn run(a: FkArgs) -> Result<()> {
    use crate::io::output::{check_distinct, PathArg};
    let mut paths = vec![
        PathArg::Input("--robot", &a.robot),
        PathArg::Input("the log", a.log.as_ref()),
        PathArg::Output("-o", a.output.as_deref()),
    ];
    let columns = super::logargs::format_file(a.format.columns.as_deref());
    paths.extend(PathArg::given_input("--columns", columns));
    check_distinct(&paths)?;
    let robot = Robot::from_file(&a.robot)?;
    let format = a.format.format()?;
    let input = Input::from_arg(&a.log);
    let out = OutputTarget::from_option(a.output.as_deref());
    let table = io::read_table(
        &input,
        &TableSpec::default()
            .optional(&joint_names(robot.dof()))
            .optional(&crate::measure::payload::PAYLOAD_COLUMNS)
            .raw()
            .with_format(&format, &robot),
    )?;
    let found = table.joint_columns();
    if found != robot.dof() {
        return Err(Error::JointCount {
            file: table.source.clone(),
            robot: robot.name.clone(),
            expected: robot.dof(),
            found,
        });
    }
    let text = fk_csv(&robot, &table)?;
    Output::write_all(out, &text)
}

/// The log with the pose columns filled in (replaced where present, appended otherwise).
fn fk_csv(robot: &Robot, table: &io::Table) -> Result<String> {
    let kin = crate::model::record::kinematics(robot);
    let payload = crate::measure::payload::payload_column(table, robot)?;
    if let Some(w) = crate::model::compliance::unused_warning(
        !payload.is_empty(),
        kin.model.as_ref(),
        &table.source,
    ) {
        crate::io::diag::warn(&w);
    }
    let u = robot.units;
    let mut configs = Vec::new();
    let mut header = table.headers.clone();
    let mut slots = Vec::new();
    for c in POSE_COLUMNS {
        match header.iter().position(|h| h == c) {
            Some(i) => slots.push(i),
            None => {
                header.push(c.to_string());
                slots.push(header.len() - 1);
            }
        }
    }
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    let csv_err = |e: csv::Error| Error::Failed(format!("writing CSV: {e}"));
    w.write_record(&header).map_err(csv_err)?;
    let qcols: Vec<&[f64]> = joint_names(robot.dof())
        .iter()
        .map(|n| table.col(n))
        .collect::<Vec<_>>();
    let mut q = vec![0.0; robot.dof()];
    for (i, raw) in table.raw.iter().enumerate() {
        for (k, c) in qcols.iter().enumerate() {
            q[k] = c[i];
        }
        let qi = robot.joints_in(&q);
        let pose = kin
            .fk_with(&qi, payload.get(i).and_then(Option::as_ref))
            .to_pose();
        if kin.model.is_some() {
            configs.push(qi);
        }
        let mut rec: Vec<String> = raw.iter().map(|s| s.to_string()).collect();
        rec.resize(header.len(), String::new());
        for (k, &slot) in slots.iter().enumerate() {
            let v = if k < 3 {
                u.len_out(pose[k])
            } else {
                u.ang_out(pose[k])
            };
            rec[slot] = io::fmt_num(v);
        }
        w.write_record(&rec).map_err(csv_err)?;
    }
    for warning in crate::model::record::range_warnings(robot, &kin, &configs, &table.source) {
        crate::io::diag::warn(&warning);
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::Failed(format!("writing CSV: {e}")))?;
    Ok(String::from_utf8(bytes).expect("utf-8"))
}
