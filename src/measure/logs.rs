//! Reading point and pose logs (SPEC.md "Logs"): joints `q1..qN` plus `x, y, z` (and `rx, ry, rz`
//! for poses), with the optional `id`, `set` and `region` columns kept for reports.

use super::{MeasureKind, Points, Poses};
use crate::error::{Error, Location, Result};
use crate::io::{csvlog::joint_names, read_table, Input, LogFormat, Table, TableSpec, TextColumn};
use crate::kinematics::rpy_matrix;
use crate::robot::Robot;
use nalgebra::Vector3;

/// Which part of a train/test split a row belongs to (the log's `set` column).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Used for fitting.
    Train,
    /// Held out.
    Test,
}

/// What a log carries besides the measurements: where each row came from and its labels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogMeta {
    /// Name of the input for messages.
    pub source: String,
    /// File line of each row.
    pub lines: Vec<u64>,
    /// The `id` column, if present (one buffer for all rows: a million ids are read on the
    /// identify and evaluate paths).
    pub ids: Option<TextColumn>,
    /// The `set` column, if present.
    pub sets: Option<Vec<Split>>,
    /// The `region` column, if present.
    pub regions: Option<Vec<String>>,
    /// The campaign of each row: the `campaign` column, or the log's name when several logs are
    /// read together ([`LogMeta::concat`]); `None` for one log without the column.
    pub campaigns: Option<Vec<String>>,
    /// The input each row came from, when several logs are read together (else all rows are
    /// from `source`).
    pub sources: Option<Vec<String>>,
}

impl LogMeta {
    /// Location of row `i` for messages.
    pub fn at(&self, i: usize) -> Location {
        match &self.sources {
            Some(s) => Location::line(&s[i], self.lines[i]),
            None => Location::line(&self.source, self.lines[i]),
        }
    }
    /// The metadata of the rows at `idx`.
    pub fn subset(&self, idx: &[usize]) -> LogMeta {
        LogMeta {
            source: self.source.clone(),
            lines: idx.iter().map(|&i| self.lines[i]).collect(),
            ids: self
                .ids
                .as_ref()
                .map(|v| idx.iter().map(|&i| &v[i]).collect()),
            sets: self
                .sets
                .as_ref()
                .map(|v| idx.iter().map(|&i| v[i]).collect()),
            regions: self
                .regions
                .as_ref()
                .map(|v| idx.iter().map(|&i| v[i].clone()).collect()),
            campaigns: self
                .campaigns
                .as_ref()
                .map(|v| idx.iter().map(|&i| v[i].clone()).collect()),
            sources: self
                .sources
                .as_ref()
                .map(|v| idx.iter().map(|&i| v[i].clone()).collect()),
        }
    }
    /// The rows of several logs, one after the other. Each log is a campaign unless the logs
    /// carry a `campaign` column (a log without one is then labelled by its name); `id` and
    /// `region` are kept where any log has them (empty for the others); a `set` column must be in
    /// every log or in none.
    pub fn concat(parts: &[LogMeta]) -> Result<LogMeta> {
        if parts.len() == 1 {
            return Ok(parts[0].clone());
        }
        let with_sets = parts.iter().filter(|p| p.sets.is_some()).count();
        if with_sets != 0 && with_sets != parts.len() {
            let (has, lacks): (Vec<&LogMeta>, Vec<&LogMeta>) =
                parts.iter().partition(|p| p.sets.is_some());
            return Err(Error::input(
                Location::file(&lacks[0].source),
                format!(
                    "this log has no 'set' column but {} has one: give every log a 'set' column or none",
                    has[0].source
                ),
            ));
        }
        let text = |f: fn(&LogMeta) -> &Option<Vec<String>>, fill: fn(&LogMeta) -> String| {
            parts.iter().any(|p| f(p).is_some()).then(|| {
                parts
                    .iter()
                    .flat_map(|p| match f(p) {
                        Some(v) => v.clone(),
                        None => vec![fill(p); p.lines.len()],
                    })
                    .collect::<Vec<String>>()
            })
        };
        let campaigns = text(|p| &p.campaigns, |p| p.source.clone()).or_else(|| {
            Some(
                parts
                    .iter()
                    .flat_map(|p| vec![p.source.clone(); p.lines.len()])
                    .collect(),
            )
        });
        let ids = parts.iter().any(|p| p.ids.is_some()).then(|| {
            let mut all = TextColumn::new();
            for p in parts {
                match &p.ids {
                    Some(v) => all.extend(v),
                    None => all.extend(std::iter::repeat("").take(p.lines.len())),
                }
            }
            all
        });
        Ok(LogMeta {
            source: parts
                .iter()
                .map(|p| p.source.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            lines: parts.iter().flat_map(|p| p.lines.clone()).collect(),
            ids,
            sets: (with_sets > 0).then(|| {
                parts
                    .iter()
                    .flat_map(|p| p.sets.clone().unwrap_or_default())
                    .collect()
            }),
            regions: text(|p| &p.regions, |_| String::new()),
            campaigns,
            sources: Some(
                parts
                    .iter()
                    .flat_map(|p| vec![p.source.clone(); p.lines.len()])
                    .collect(),
            ),
        })
    }
}

fn spec(robot: &Robot, pose: bool) -> TableSpec {
    let mut req = joint_names(robot.dof());
    req.extend(["x", "y", "z"].map(String::from));
    if pose {
        req.extend(["rx", "ry", "rz"].map(String::from));
    }
    TableSpec::required(&req)
        .optional(&super::payload::PAYLOAD_COLUMNS)
        .text(&["id", "set", "region", "campaign"])
}

/// Check that the log's joint columns match the robot.
pub fn check_joints(table: &Table, robot: &Robot) -> Result<()> {
    let found = table.joint_columns();
    if found != robot.dof() {
        return Err(Error::JointCount {
            file: table.source.clone(),
            robot: robot.name.clone(),
            expected: robot.dof(),
            found,
        });
    }
    Ok(())
}

/// The `id`, `set` and `region` columns of a table read with them as text columns.
pub fn meta(table: &Table) -> Result<LogMeta> {
    let sets = match table.text_col("set") {
        None => None,
        Some(col) => Some(
            col.iter()
                .enumerate()
                .map(|(i, s)| match s.to_ascii_lowercase().as_str() {
                    "train" => Ok(Split::Train),
                    "test" => Ok(Split::Test),
                    _ => Err(Error::input(
                        table.at(i, "set"),
                        format!("expected 'train' or 'test', found '{s}'"),
                    )),
                })
                .collect::<Result<Vec<_>>>()?,
        ),
    };
    Ok(LogMeta {
        source: table.source.clone(),
        lines: table.lines.clone(),
        ids: table.text_col("id").cloned(),
        sets,
        regions: table.text_col("region").map(|v| v.to_vec()),
        campaigns: table.text_col("campaign").map(|v| v.to_vec()),
        sources: None,
    })
}

/// Read a whole log as a table with the columns a point or pose log may have.
pub fn read_log_table(input: &Input, robot: &Robot) -> Result<(Table, MeasureKind)> {
    read_log_table_with(input, robot, &LogFormat::default())
}

/// [`read_log_table`] for a log written in `format` (column map, separator, decimal mark, units).
pub fn read_log_table_with(
    input: &Input,
    robot: &Robot,
    format: &LogFormat,
) -> Result<(Table, MeasureKind)> {
    // Read with the optional columns of the richer kinds (orientations), then decide.
    let mut s = spec(robot, false).with_format(format, robot);
    let points = MeasureKind::LOGS[0].columns();
    s.optional.extend(
        (MeasureKind::log_columns().into_iter())
            .filter(|c| !points.contains(c))
            .map(String::from),
    );
    let table = read_table(input, &s).map_err(|e| match e {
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
    check_joints(&table, robot)?;
    let kind = log_kind(&table)?;
    if table.is_empty() {
        return Err(Error::input(
            Location::file(&table.source),
            "the log has a header but no rows",
        ));
    }
    Ok((table, kind))
}

/// Which kind of tool-frame log a table with the columns of the first of
/// [`MeasureKind::LOGS`] (x, y, z) is: the last kind of that list whose columns
/// ([`MeasureKind::columns`]) the table has all of (a pose log when it has rx, ry, rz as well,
/// else a point log); a kind whose own columns, beyond those of the kinds before it, are there
/// only in part is an error at the header. The one rule of [`read_log_table_with`] and
/// `evaluate::read_log`.
pub fn log_kind(table: &Table) -> Result<MeasureKind> {
    let mut kind = MeasureKind::LOGS[0];
    for (i, k) in MeasureKind::LOGS.iter().enumerate().skip(1) {
        let before: Vec<&str> = (MeasureKind::LOGS[..i].iter())
            .flat_map(|b| b.columns().iter().copied())
            .collect();
        let own: Vec<&str> = (k.columns().iter().copied())
            .filter(|c| !before.contains(c))
            .collect();
        match own.iter().filter(|c| table.has(c)).count() {
            0 => {}
            m if m == own.len() => kind = *k,
            _ => {
                return Err(Error::input(
                    Location::line(&table.source, 1),
                    format!(
                        "a {} log needs all of {}; the header has only some of them",
                        k.noun(),
                        own.join(", ")
                    ),
                ))
            }
        }
    }
    Ok(kind)
}

/// The points of a table read by [`read_log_table`] (orientation columns, if any, are ignored).
pub fn points_from_table(table: &Table, robot: &Robot) -> Result<(Points, LogMeta)> {
    let qn = joint_names(robot.dof());
    let qc: Vec<&[f64]> = qn.iter().map(|n| table.col(n)).collect();
    let (x, y, z) = (table.col("x"), table.col("y"), table.col("z"));
    let u = robot.units;
    let mut pts = Points::new(robot.dof());
    let mut q = vec![0.0; robot.dof()];
    for i in 0..table.len() {
        for (k, c) in qc.iter().enumerate() {
            q[k] = c[i];
        }
        pts.push(
            &robot.joints_in(&q),
            Vector3::new(u.len_in(x[i]), u.len_in(y[i]), u.len_in(z[i])),
        );
    }
    pts.payload = super::payload::payload_column(table, robot)?;
    Ok((pts, meta(table)?))
}

/// [`points_from_table`] for a table whose `id`, `region` and `campaign` columns are not needed
/// afterwards: they are moved into the [`LogMeta`] instead of copied (a million ids are about
/// 50 MB), and are gone from `table`.
pub fn points_taking_text(table: &mut Table, robot: &Robot) -> Result<(Points, LogMeta)> {
    let moved = take_plain_text(table);
    let (pts, mut meta) = points_from_table(table, robot)?;
    give_plain_text(&mut meta, moved);
    Ok((pts, meta))
}

/// The measurements of a table read as `kind` (points, or poses for [`MeasureKind::Poses`];
/// touches are read by [`super::planes::read_touches_with`], so any other kind reads points),
/// consuming the table: the text columns move into the [`LogMeta`] and each numeric column a
/// measurement needs is taken out of `table` and freed as soon as it is converted, so a million
/// rows are never held both as columns and as measurements. `check` sees the whole table after
/// the payload and `set` columns are read and before any column is taken (the same order of
/// errors as [`points_from_table`] followed by a check of the table); what it returns is
/// handed back. The values are those of [`points_taking_text`] / [`poses_taking_text`], bit for
/// bit (the same conversions, one column at a time). Any numeric column left (the orientations
/// of a pose log read as points) is dropped too.
pub fn measurements_consuming<T>(
    table: &mut Table,
    robot: &Robot,
    kind: MeasureKind,
    check: impl FnOnce(&Table) -> Result<T>,
) -> Result<(super::Measurements, LogMeta, T)> {
    let moved = take_plain_text(table);
    let payload = super::payload::payload_column(table, robot)?;
    let mut meta = meta(table)?;
    give_plain_text(&mut meta, moved);
    let checked = check(table)?;
    let n = table.len();
    let u = robot.units;
    let mut take = |name: &str| -> Vec<f64> {
        let v = table
            .numeric
            .remove(name)
            .unwrap_or_else(|| panic!("column {name} not read"));
        assert_eq!(v.len(), n, "column {name} has {} of {n} rows", v.len());
        v
    };
    // The joints, then the kind's own columns (`Measurements::from_columns`): each column is
    // dropped once converted.
    let dof = robot.dof();
    let mut q = vec![0.0; n * dof];
    for (k, (name, quantity)) in joint_names(dof)
        .iter()
        .zip(robot.joint_quantities())
        .enumerate()
    {
        let c = take(name);
        for (i, &v) in c.iter().enumerate() {
            q[i * dof + k] = u.to_internal(quantity, v);
        }
    }
    let data = super::Measurements::from_columns(kind, n, dof, q, payload, &mut take, u);
    // Columns not converted (orientations of a pose log read as points) go too.
    table.numeric.clear();
    Ok((data, meta, checked))
}

/// [`poses_from_table`], moving the text columns as [`points_taking_text`] does.
pub fn poses_taking_text(table: &mut Table, robot: &Robot) -> Result<(Poses, LogMeta)> {
    let moved = take_plain_text(table);
    let (poses, mut meta) = poses_from_table(table, robot)?;
    give_plain_text(&mut meta, moved);
    Ok((poses, meta))
}

/// The text columns [`meta`] copies as they are (the `set` column is parsed, so it stays).
fn take_plain_text(table: &mut Table) -> Vec<(String, TextColumn)> {
    ["id", "region", "campaign"]
        .iter()
        .filter_map(|c| table.text.remove_entry(*c))
        .collect()
}

/// Put the columns of [`take_plain_text`] where [`meta`] would have copied them.
fn give_plain_text(meta: &mut LogMeta, moved: Vec<(String, TextColumn)>) {
    for (c, v) in moved {
        match c.as_str() {
            "id" => meta.ids = Some(v),
            "region" => meta.regions = Some(v.to_vec()),
            _ => meta.campaigns = Some(v.to_vec()),
        }
    }
}

/// The poses of a table read by [`read_log_table`].
pub fn poses_from_table(table: &Table, robot: &Robot) -> Result<(Poses, LogMeta)> {
    let (pts, meta) = points_from_table(table, robot)?;
    let (rx, ry, rz) = (table.col("rx"), table.col("ry"), table.col("rz"));
    let u = robot.units;
    let r = (0..table.len())
        .map(|i| rpy_matrix([u.ang_in(rx[i]), u.ang_in(ry[i]), u.ang_in(rz[i])]))
        .collect();
    Ok((
        Poses {
            dof: pts.dof,
            q: pts.q,
            p: pts.p,
            r,
            payload: pts.payload,
        },
        meta,
    ))
}

/// Read a point log (any pose columns are ignored).
pub fn read_points(input: &Input, robot: &Robot) -> Result<(Points, LogMeta)> {
    read_points_with(input, robot, &LogFormat::default())
}

/// [`read_points`] for a log written in `format`.
pub fn read_points_with(
    input: &Input,
    robot: &Robot,
    format: &LogFormat,
) -> Result<(Points, LogMeta)> {
    let (table, _) = read_log_table_with(input, robot, format)?;
    points_from_table(&table, robot)
}

/// Read a pose log; errors if the orientation columns are missing.
pub fn read_poses(input: &Input, robot: &Robot) -> Result<(Poses, LogMeta)> {
    read_poses_with(input, robot, &LogFormat::default())
}

/// [`read_poses`] for a log written in `format`.
pub fn read_poses_with(
    input: &Input,
    robot: &Robot,
    format: &LogFormat,
) -> Result<(Poses, LogMeta)> {
    let (table, kind) = read_log_table_with(input, robot, format)?;
    if kind != MeasureKind::Poses {
        return Err(Error::input(
            Location::line(&table.source, 1),
            "expected a pose log with columns rx, ry, rz besides x, y, z",
        ));
    }
    poses_from_table(&table, robot)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> Robot {
        Robot::from_toml_str(
            "name = \"two\"\n[units]\nlength = \"m\"\n[[joint]]\na = 0.3\nd = 0.0\nalpha = 0.0\n[[joint]]\na = 0.2\nd = 0.0\nalpha = 0.0\n",
            "two.toml",
        )
        .unwrap()
    }

    fn write(text: &str) -> (tempfile::NamedTempFile, Input) {
        use std::io::Write;
        let mut f = tempfile::NamedTempFile::new().unwrap();
        f.write_all(text.as_bytes()).unwrap();
        let i = Input::Path(f.path().to_path_buf());
        (f, i)
    }

    #[test]
    fn reads_points_in_file_units() {
        let (_f, i) = write("id,q1,q2,x,y,z,set\na,90,0,0.5,0,0,train\nb,0,90,0.3,0.2,0,TEST\n");
        let (p, m) = read_points(&i, &robot()).unwrap();
        assert_eq!(p.len(), 2);
        assert!((p.joints(0)[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert_eq!(p.p[1], Vector3::new(300.0, 200.0, 0.0));
        assert_eq!(m.sets.unwrap(), vec![Split::Train, Split::Test]);
        assert_eq!(m.ids.unwrap(), vec!["a", "b"]);
        assert_eq!(m.lines, vec![2, 3]);
    }

    #[test]
    fn reads_device_logs_through_a_format() {
        // Robot in m and deg; the log has its own names, ';', decimal commas, joints in rad,
        // lengths in mm, and the measurement as target plus deviation.
        let (_f, i) = write("step;j1;j2;xt;dx;yt;dy;z\n7;1,5707963267948966;0;500;1,5;0;-2;0\n");
        let mut fmt = LogFormat {
            columns: crate::io::ColumnMap::parse("q1=j1,q2=j2,x=xt+dx,y=yt-dy,id=step").unwrap(),
            joint_unit: Some(crate::units::AngleUnit::Rad),
            length_unit: Some(crate::units::LengthUnit::Mm),
            ..Default::default()
        };
        let (p, m) = read_points_with(&i, &robot(), &fmt).unwrap();
        assert!((p.joints(0)[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((p.p[0] - Vector3::new(501.5, 2.0, 0.0)).norm() < 1e-9);
        assert_eq!(m.ids.unwrap(), vec!["7"]);
        fmt.columns = crate::io::ColumnMap::parse("q1=j1,q2=j2,x=xt+missing").unwrap();
        let e = read_points_with(&i, &robot(), &fmt)
            .unwrap_err()
            .to_string();
        assert!(e.contains(":1") && e.contains("'missing'"), "{e}");
    }

    #[test]
    fn rejects_wrong_joints_and_sets() {
        let (_f, i) = write("q1,q2,q3,x,y,z\n0,0,0,1,2,3\n");
        let e = read_points(&i, &robot()).unwrap_err().to_string();
        assert!(
            e.contains("has 2 joints") && e.contains("3 joint columns"),
            "{e}"
        );
        let (_f, i) = write("q1,x,y,z\n0,1,2,3\n");
        let e = read_points(&i, &robot()).unwrap_err().to_string();
        assert!(e.contains("missing column 'q2'"), "{e}");
        let (_f, i) = write("q1,q2,x,y,z,set\n0,0,1,2,3,validation\n");
        let e = read_points(&i, &robot()).unwrap_err().to_string();
        assert!(e.contains(":2") && e.contains("'validation'"), "{e}");
        let (_f, i) = write("q1,q2,x,y,z,rx\n0,0,1,2,3,4\n");
        assert!(read_points(&i, &robot())
            .unwrap_err()
            .to_string()
            .contains("rx, ry, rz"));
        let (_f, i) = write("q1,q2,x,y,z\n");
        assert!(read_points(&i, &robot())
            .unwrap_err()
            .to_string()
            .contains("no rows"));
    }
}

/// [`measurements_consuming`] against the copying conversion.
#[cfg(test)]
mod consuming {
    use super::*;

    fn ur5() -> Robot {
        Robot::from_file(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/robots/ur5.toml"
        )))
        .unwrap()
    }

    fn table(robot: &Robot, text: &str) -> Table {
        let mut s = spec(robot, false);
        s.optional.extend(["rx", "ry", "rz"].map(String::from));
        crate::io::csvlog::parse_table(text, "t.csv", &s).unwrap()
    }

    const LOG: &str = "id,set,q1,q2,q3,q4,q5,q6,x,y,z,rx,ry,rz,region\n\
        a,train,10,-20.5,30,40,50,60,100.25,-200,300,1,2,3,r1\n\
        b,test,-11,22,-33.125,44,-55,66,-101,201.5,-301,-4,5,-6,r2\n\
        c,Train,0.5,1,2,3,4,5,1e2,2e-3,3,7,8,9,r1\n";

    /// The consuming conversion gives the values, metadata and errors of the copying one, bit
    /// for bit, sees the whole table in its check, and leaves no numeric column behind.
    #[test]
    fn consuming_matches_the_copying_conversion() {
        let robot = ur5();
        for kind in [MeasureKind::Poses, MeasureKind::Points] {
            let mut t = table(&robot, LOG);
            let mut copy = t.clone();
            let (want, want_meta) = match kind {
                MeasureKind::Poses => {
                    let (p, m) = poses_taking_text(&mut copy, &robot).unwrap();
                    (super::super::Measurements::Poses(p), m)
                }
                _ => {
                    let (p, m) = points_taking_text(&mut copy, &robot).unwrap();
                    (super::super::Measurements::Points(p), m)
                }
            };
            let (got, meta, seen) =
                measurements_consuming(&mut t, &robot, kind, |t| Ok(t.numeric.len())).unwrap();
            assert_eq!(seen, 12, "the check sees every numeric column");
            assert_eq!(got, want);
            assert_eq!(meta, want_meta);
            assert_eq!(&meta.ids.as_ref().unwrap()[1], "b");
            assert!(t.numeric.is_empty() && !t.text.contains_key("id"));
        }
        let bad = LOG.replace("b,test", "b,tset");
        let want = points_taking_text(&mut table(&robot, &bad), &robot).unwrap_err();
        let got = measurements_consuming(
            &mut table(&robot, &bad),
            &robot,
            MeasureKind::Points,
            |_| Ok(()),
        )
        .unwrap_err();
        assert_eq!(got.to_string(), want.to_string());
    }
}
