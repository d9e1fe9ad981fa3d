//! The target stream of `kincal compensate`: a CSV log read row by row, compensated, and written
//! row by row, so that a pipe of any length runs in constant memory.
//!
//! Columns (SPEC.md "Logs"): a complete pose `x, y, z, rx, ry, rz` in the calibrated model's
//! world frame, optionally with joints `q1..qN` as start guesses; or joints alone (a nominal
//! program). `id` is kept. Numbers are in the robot file's units. Output columns: `id` (when the
//! input has one), then `q1..qN` ([`Method::Joint`]) or `x, y, z, rx, ry, rz, method, q1..qN`
//! ([`Method::Pose`]: the command, which form of redefinition, and the joints the nominal
//! controller is predicted to choose for it, so that its configuration can be set), then
//! `residual` (length unit), `residual_angle` (angle unit) and `status`.

use super::{Compensator, Goal, Method, Outcome, Status};
use crate::error::{Error, Location, Result};
use crate::io::csvlog::{csv_error, joint_names};
use crate::kinematics::{rpy_from_matrix, Frame};
use crate::measure::payload::{check_header, RowCheck, PAYLOAD_COLUMNS};
use crate::robot::Robot;
use crate::units::{AngleUnit, Units};
use std::io::{Read, Write};
use std::sync::Arc;

const POSE: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

/// What the target file holds, from its header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Poses, with joints as start guesses when `with_joints`.
    Poses {
        /// Whether `q1..qN` are present.
        with_joints: bool,
    },
    /// Joints alone: a nominal joint program.
    Program,
}

/// A target file opened and its header checked.
pub struct TargetReader<R: Read> {
    rdr: csv::Reader<R>,
    source: String,
    kind: Kind,
    pose: [usize; 6],
    joints: Vec<usize>,
    id: Option<usize>,
    units: Units,
    joint_scale: Vec<f64>,
    joint_cols: Vec<String>,
    /// The `payload` column and, if present, `payload_x..z` (header indices).
    payload: Option<(usize, Option<[usize; 3]>)>,
    payload_check: RowCheck,
}

/// What happened to a stream, for the summary on standard error.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// The method used.
    pub method: Method,
    /// Rows processed.
    pub rows: usize,
    /// Rows per status: ok, beyond limits, unreachable.
    pub ok: usize,
    /// Rows beyond the joint limits.
    pub beyond_limits: usize,
    /// Rows not reached.
    pub unreachable: usize,
    /// Rows whose answer needed a fresh search (configuration may differ from the start's).
    pub searched: usize,
    /// Largest position residual of the rows that are ok (mm).
    pub max_residual: f64,
    /// The first few rows that are not ok: line, id, status, residual (mm).
    pub problems: Vec<(u64, Option<String>, Status, f64)>,
    /// The length unit, for the message.
    pub units: Units,
    /// Smallest position residual of the unreachable rows (mm).
    pub min_unreachable: f64,
    /// The calibrated robot's base (file units), named when no target is within reach.
    pub base: [f64; 6],
}

/// Millimetres by which every target must miss before the summary asks whether the targets are
/// in the wrong frame.
const FRAME_HINT_MISS: f64 = 10.0;

/// How many problem rows the summary lists.
const LISTED: usize = 10;

impl Summary {
    /// Whether any row is not ok.
    pub fn any_problem(&self) -> bool {
        self.beyond_limits + self.unreachable > 0
    }

    /// The summary as lines of text for standard error.
    pub fn render(&self) -> String {
        let mut s = format!(
            "compensate ({}): {} targets: {} ok, {} beyond joint limits, {} unreachable",
            self.method.name(),
            self.rows,
            self.ok,
            self.beyond_limits,
            self.unreachable
        );
        if self.ok > 0 {
            s.push_str(&format!(
                "; largest residual of the ok rows {} {}",
                crate::io::fmt_num(self.units.len_out(self.max_residual)),
                self.units.length.name()
            ));
        }
        s.push('\n');
        if self.searched > 0 {
            s.push_str(&format!(
                "  {} rows could not be tracked from their start and were found by a fresh search: their configuration may differ from the previous row's\n",
                self.searched
            ));
        }
        for (line, id, st, res) in &self.problems {
            s.push_str(&format!(
                "  line {line}{}: {} (residual {} {})\n",
                id.as_ref().map_or(String::new(), |i| format!(" (id {i})")),
                st.name(),
                crate::io::fmt_num(self.units.len_out(*res)),
                self.units.length.name()
            ));
        }
        let more = self.beyond_limits + self.unreachable;
        if more > self.problems.len() {
            s.push_str(&format!(
                "  ... and {} more rows not ok\n",
                more - self.problems.len()
            ));
        }
        if self.rows > 0 && self.unreachable == self.rows && self.min_unreachable > FRAME_HINT_MISS
        {
            let u = &self.units;
            let b = &self.base;
            s.push_str(&format!(
                "  every target is at least {} {} out of the arm's reach: targets are poses in the calibrated robot's world frame, the measurement frame its [base] places the robot in (xyz {}, {}, {} {}, rpy {}, {}, {} {}); targets written in the robot's own base frame must be moved into it first\n",
                crate::io::fmt_num(u.len_out(self.min_unreachable)),
                u.length.name(),
                crate::io::fmt_num(b[0]),
                crate::io::fmt_num(b[1]),
                crate::io::fmt_num(b[2]),
                u.length.name(),
                crate::io::fmt_num(b[3]),
                crate::io::fmt_num(b[4]),
                crate::io::fmt_num(b[5]),
                u.angle.name(),
            ));
        }
        s
    }
}

/// What a target file holds, from which kincal columns it has (`has`), with the checks of
/// docs/compensate.md; `header` is the header as written, for messages.
fn classify(has: &dyn Fn(&str) -> bool, header: &str, source: &str, robot: &Robot) -> Result<Kind> {
    let n = robot.dof();
    let present: Vec<bool> = POSE.iter().map(|c| has(c)).collect();
    let found_joints = (1..).take_while(|k| has(&format!("q{k}"))).count();
    let has_pose = present.iter().all(|p| *p);
    let some_pose = present.iter().any(|p| *p);
    let need = |why: &str| {
        Error::input(
            Location::line(source, 1),
            format!(
                "{why}: a target file needs a complete pose (x,y,z,rx,ry,rz, optionally with q1..q{n} as start guesses) or joints q1..q{n} alone (a nominal program); the header has {header}"
            ),
        )
    };
    if some_pose && !has_pose {
        let missing: Vec<&str> = POSE
            .iter()
            .zip(&present)
            .filter(|(_, p)| !**p)
            .map(|(c, _)| *c)
            .collect();
        return Err(need(&format!(
            "incomplete pose, missing column{} {}",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(",")
        )));
    }
    if found_joints != 0 && found_joints != n || has(&format!("q{}", n + 1)) {
        return Err(Error::JointCount {
            file: source.to_string(),
            robot: robot.name.clone(),
            expected: n,
            found: found_joints.max(
                (n + 1..)
                    .take_while(|k| has(&format!("q{k}")))
                    .last()
                    .unwrap_or(found_joints),
            ),
        });
    }
    match (has_pose, found_joints == n) {
        (true, w) => Ok(Kind::Poses { with_joints: w }),
        (false, true) => Ok(Kind::Program),
        (false, false) => Err(need("no pose and no joint columns")),
    }
}

/// Check one orientation value (internal units) and convert nothing: `k` is 3, 4 or 5 for rx,
/// ry, rz; `v` is the value as written.
fn check_orientation(
    units: &Units,
    k: usize,
    a: f64,
    v: f64,
    at: impl FnOnce() -> Location,
) -> Result<()> {
    let limit = if k == 4 {
        std::f64::consts::FRAC_PI_2
    } else {
        std::f64::consts::PI
    };
    if a.abs() <= limit * (1.0 + 1e-12) {
        return Ok(());
    }
    let u = units.angle.name();
    let half = crate::io::fmt_num(units.ang_out(std::f64::consts::FRAC_PI_2));
    let full = crate::io::fmt_num(units.ang_out(std::f64::consts::PI));
    Err(Error::input(
        at(),
        format!(
            "orientation {} = {v} {u} is out of range: ry must lie in [-{half}, {half}] {u}, rx and rz in [-{full}, {full}] {u} (fixed-axis roll-pitch-yaw, SPEC.md); are the angles in another unit than the robot file's ({u})?",
            POSE[k]
        ),
    ))
}

/// Writes the output rows and keeps the summary.
struct RowWriter {
    method: Method,
    units: Units,
    /// Write the command's orientation as a rotation vector in this angle unit instead of
    /// roll-pitch-yaw in the robot's (targets read with `--orientation rotvec`).
    rotvec: Option<AngleUnit>,
    joint_scale: Vec<f64>,
    with_id: bool,
    line: String,
    summary: Summary,
}

impl RowWriter {
    fn new(method: Method, robot: &Robot, with_id: bool) -> RowWriter {
        let units = robot.units;
        RowWriter {
            method,
            units,
            rotvec: None,
            joint_scale: robot
                .joint_quantities()
                .iter()
                .map(|q| units.to_internal(*q, 1.0))
                .collect(),
            with_id,
            line: String::with_capacity(256),
            summary: Summary {
                method,
                rows: 0,
                ok: 0,
                beyond_limits: 0,
                unreachable: 0,
                searched: 0,
                max_residual: 0.0,
                problems: Vec::new(),
                units,
                min_unreachable: f64::INFINITY,
                base: robot.base,
            },
        }
    }

    fn header(&mut self, out: &mut dyn Write) -> std::io::Result<()> {
        let n = self.joint_scale.len();
        let line = &mut self.line;
        line.clear();
        if self.with_id {
            line.push_str("id,");
        }
        if let Method::Pose(_) = self.method {
            line.push_str("x,y,z,rx,ry,rz,method,");
        }
        for k in 1..=n {
            line.push_str(&format!("q{k},"));
        }
        line.push_str("residual,residual_angle,status\n");
        out.write_all(line.as_bytes())
    }

    fn row(
        &mut self,
        out: &mut dyn Write,
        lno: u64,
        id: Option<&str>,
        o: &Outcome,
        joints: &[f64],
    ) -> std::io::Result<()> {
        let summary = &mut self.summary;
        summary.rows += 1;
        summary.searched += o.searched as usize;
        match o.status {
            Status::Ok => {
                summary.ok += 1;
                summary.max_residual = summary.max_residual.max(o.residual);
            }
            Status::BeyondLimits => summary.beyond_limits += 1,
            Status::Unreachable => {
                summary.unreachable += 1;
                summary.min_unreachable = summary.min_unreachable.min(o.residual);
            }
        }
        if o.status != Status::Ok && summary.problems.len() < LISTED {
            summary
                .problems
                .push((lno, id.map(|s| s.to_string()), o.status, o.residual));
        }
        let units = self.units;
        let line = &mut self.line;
        line.clear();
        if let Some(id) = id {
            push_field(line, id);
            line.push(',');
        }
        if let Method::Pose(_) = self.method {
            for k in 0..3 {
                push_num(line, units.len_out(o.command.p[k]));
                line.push(',');
            }
            let angles: [f64; 3] = match self.rotvec {
                None => rpy_from_matrix(&o.command.r).map(|a| units.ang_out(a)),
                Some(unit) => {
                    let out = Units {
                        angle: unit,
                        ..units
                    };
                    let v = crate::kinematics::rotation_vector(&o.command.r);
                    [v.x, v.y, v.z].map(|a| out.ang_out(a))
                }
            };
            for a in angles {
                push_num(line, a);
                line.push(',');
            }
            line.push_str(self.method.name());
            line.push(',');
        }
        for (v, s) in joints.iter().zip(&self.joint_scale) {
            push_num(line, v / s);
            line.push(',');
        }
        push_num(line, units.len_out(o.residual));
        line.push(',');
        push_num(line, units.ang_out(o.residual_angle));
        line.push(',');
        line.push_str(o.status.name());
        line.push('\n');
        out.write_all(line.as_bytes())
    }
}

/// Compensate a target log already read by [`crate::io::read_table`] (the path used when the log
/// needs a log format: column map, separator, decimal comma or unit overrides; numbers are then
/// in the robot file's units). The table must hold the optional numeric columns
/// `x..rz, q1..qN` (and `q{N+1}`) and the text column `id` where present. Same checks and output
/// as [`TargetReader::run`], but every row is in memory.
pub fn run_table(
    table: &crate::io::Table,
    robot: &Robot,
    comp: &mut Compensator,
    rotvec: Option<AngleUnit>,
    out: &mut dyn Write,
    out_name: &str,
) -> Result<Summary> {
    let io_err = |e: std::io::Error| Error::Io {
        path: out_name.to_string(),
        source: e,
    };
    let kind = table_kind(table, robot)?;
    let n = robot.dof();
    let u = robot.units;
    let ids = table.text_col("id");
    let mut w = RowWriter::new(comp.method(), robot, ids.is_some());
    w.rotvec = rotvec;
    w.header(out).map_err(io_err)?;
    let qcols: Vec<&[f64]> = if kind == (Kind::Poses { with_joints: false }) {
        Vec::new()
    } else {
        joint_names(n).iter().map(|c| table.col(c)).collect()
    };
    let pcols: Vec<&[f64]> = if kind == Kind::Program {
        Vec::new()
    } else {
        POSE.iter().map(|c| table.col(c)).collect()
    };
    let mut q = vec![0.0; n];
    let payload = crate::measure::payload::payload_column(table, robot)?;
    for i in 0..table.len() {
        let lno = table.lines[i];
        if !payload.is_empty() {
            comp.set_payload(payload[i]);
        }
        for (k, c) in qcols.iter().enumerate() {
            q[k] = c[i] * w.joint_scale[k];
        }
        let goal = if kind == Kind::Program {
            Goal::Program(&q)
        } else {
            let mut pose = [0.0; 6];
            for k in 0..6 {
                let v = pcols[k][i];
                pose[k] = if k < 3 { u.len_in(v) } else { u.ang_in(v) };
                if k >= 3 {
                    check_orientation(&u, k, pose[k], v, || table.at(i, POSE[k]))?;
                }
            }
            Goal::Pose {
                target: Frame::from_pose([pose[0], pose[1], pose[2]], [pose[3], pose[4], pose[5]]),
                start: (!qcols.is_empty()).then_some(&q[..]),
            }
        };
        let o = comp.compensate(goal);
        w.row(out, lno, ids.map(|v| &v[i]), &o, comp.joints())
            .map_err(io_err)?;
    }
    Ok(w.summary)
}

/// What a target log read by [`crate::io::read_table`] holds (see [`run_table`]), with the checks
/// of docs/compensate.md.
pub fn table_kind(table: &crate::io::Table, robot: &Robot) -> Result<Kind> {
    classify(
        &|c| table.get(c).is_some(),
        &table.headers.join(","),
        &table.source,
        robot,
    )
}

/// The numeric and text columns [`run_table`] needs read.
pub fn table_spec(robot: &Robot) -> crate::io::TableSpec {
    let mut cols: Vec<String> = POSE.iter().map(|c| c.to_string()).collect();
    cols.extend(joint_names(robot.dof() + 1));
    cols.extend(PAYLOAD_COLUMNS.map(String::from));
    crate::io::TableSpec::default()
        .optional(&cols)
        .text(&["id"])
}

/// The error for a joint program without a nominal model.
pub fn program_needs_nominal(source: &str) -> Error {
    Error::input(
        Location::line(source, 1),
        "joints alone are a nominal joint program, and the calibrated robot file has no [calibration.nominal] record (it was not written by `kincal identify`): give --nominal R.toml, the model the program was written for",
    )
}

impl<R: Read> TargetReader<R> {
    /// Read and check the header of a target file for `robot` (whose units every number uses).
    pub fn new(input: R, source: &str, robot: &Robot) -> Result<TargetReader<R>> {
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .buffer_capacity(1 << 16)
            .from_reader(input);
        let headers: Vec<String> = rdr
            .headers()
            .map_err(|e| csv_error(&e, source))?
            .iter()
            .map(|h| h.trim_start_matches('\u{feff}').to_string())
            .collect();
        if headers.is_empty() || headers.iter().all(|h| h.is_empty()) {
            return Err(Error::input(
                Location::line(source, 1),
                "empty file: expected a header row naming the columns",
            ));
        }
        let n = robot.dof();
        let joint_cols = joint_names(n);
        crate::io::csvlog::check_unique_headers(
            &headers,
            |h| {
                h == "id"
                    || POSE.contains(&h)
                    || PAYLOAD_COLUMNS.contains(&h)
                    || joint_cols.iter().any(|j| j == h)
            },
            source,
            1,
        )?;
        let find = |c: &str| headers.iter().position(|h| h == c);
        let kind = classify(&|c| find(c).is_some(), &headers.join(","), source, robot)?;
        let present: Vec<Option<usize>> = POSE.iter().map(|c| find(c)).collect();
        let has_pose = matches!(kind, Kind::Poses { .. });
        let found_joints = if kind == (Kind::Poses { with_joints: false }) {
            0
        } else {
            n
        };
        let mut pose = [0; 6];
        if has_pose {
            for (k, p) in present.iter().enumerate() {
                pose[k] = p.expect("checked");
            }
        }
        let joints = if found_joints == n {
            joint_names(n)
                .iter()
                .map(|c| find(c).expect("checked"))
                .collect()
        } else {
            Vec::new()
        };
        let payload = check_header(|c| find(c).is_some(), Location::line(source, 1))?.then(|| {
            let at = |c: &str| find(c).expect("checked");
            (
                at("payload"),
                find("payload_x").map(|_| [at("payload_x"), at("payload_y"), at("payload_z")]),
            )
        });
        let units = robot.units;
        let joint_scale = robot
            .joint_quantities()
            .iter()
            .map(|q| units.to_internal(*q, 1.0))
            .collect();
        Ok(TargetReader {
            rdr,
            source: source.to_string(),
            kind,
            pose,
            joints,
            id: find("id"),
            units,
            joint_scale,
            joint_cols: joint_names(n),
            payload,
            payload_check: RowCheck::new(robot),
        })
    }

    /// Whether the target file has a `payload` column.
    pub fn has_payload(&self) -> bool {
        self.payload.is_some()
    }

    /// The payload of a row, when the file has the column.
    fn row_payload(
        &self,
        rec: &csv::ByteRecord,
        line: u64,
    ) -> Result<Option<crate::model::compliance::Payload>> {
        let Some((m, centre)) = self.payload else {
            return Ok(None);
        };
        let mass = self.number(rec, m, "payload", line)?;
        let centre = match centre {
            Some(c) => Some([
                self.number(rec, c[0], "payload_x", line)?,
                self.number(rec, c[1], "payload_y", line)?,
                self.number(rec, c[2], "payload_z", line)?,
            ]),
            None => None,
        };
        self.payload_check
            .row(mass, centre, |col| Location::at(&self.source, line, col))
            .map(Some)
    }

    /// What the file holds.
    pub fn kind(&self) -> Kind {
        self.kind
    }

    /// Compensate every row in order and write the results to `out` in order. Stops at the
    /// first bad row with an error naming its line and column, after writing the rows before
    /// it. `robot` is the one the reader was opened for.
    ///
    /// Rows go through in blocks of [`BLOCK`]: on two or more cores one thread reads and parses
    /// the next block and formats the previous one while another compensates the current one
    /// (rows without start joints start from the previous row's answer, so their inverse
    /// kinematics stays in row order); a block whose every row gives its start joints is
    /// independent of the rows before it and is compensated in two halves on two threads
    /// ([`Compensator::fork`]). Each row's computation is the same on any number of cores, so
    /// the output bytes are too.
    pub fn run(
        &mut self,
        robot: &Robot,
        comp: &mut Compensator,
        out: &mut dyn Write,
        out_name: &str,
    ) -> Result<Summary> {
        let io_err = |e: std::io::Error| Error::Io {
            path: out_name.to_string(),
            source: e,
        };
        let mut w = RowWriter::new(comp.method(), robot, self.id.is_some());
        w.header(out).map_err(io_err)?;
        let (kind, n) = (self.kind, self.joint_scale.len());
        let threads = crate::solve::threads();
        let mut rec = csv::ByteRecord::new();
        let mut write = |w: &mut RowWriter, b: &Block, d: &Done| -> Result<()> {
            for i in 0..b.lno.len() {
                let q = &d.joints[i * n..(i + 1) * n];
                w.row(out, b.lno[i], b.id(i), &d.outcomes[i], q)
                    .map_err(io_err)?;
            }
            Ok(())
        };
        if threads < 2 {
            loop {
                let mut b = self.read_block(&mut rec);
                let d = compensate_block(comp, &b, kind, n);
                write(&mut w, &b, &d)?;
                if let Some(e) = b.end.take() {
                    return Err(e);
                }
                if b.last {
                    return Ok(w.summary);
                }
            }
        }
        std::thread::scope(|s| {
            let (to_worker, blocks) = std::sync::mpsc::sync_channel::<Block>(1);
            let (to_main, done) = std::sync::mpsc::sync_channel::<(Block, Done)>(1);
            s.spawn(move || {
                // Blocks whose every row gives its start joints are done in two halves: the
                // second by a helper thread that lives as long as the stream, on a copy of the
                // engine made once and brought up to date per block.
                std::thread::scope(|hs| {
                    let (to_helper, halves) =
                        std::sync::mpsc::sync_channel::<(Arc<Block>, Compensator, usize)>(1);
                    let (to_worker, helped) =
                        std::sync::mpsc::sync_channel::<(Compensator, Done)>(1);
                    hs.spawn(move || {
                        for (b, mut later, mid) in halves {
                            let d = compensate_rows(&mut later, &b, kind, n, mid..b.lno.len());
                            drop(b);
                            if to_worker.send((later, d)).is_err() {
                                break;
                            }
                        }
                    });
                    let mut spare: Option<Compensator> = None;
                    for b in blocks {
                        let len = b.lno.len();
                        let d = if splits(&b) {
                            let mid = len / 2;
                            let mut later = spare.take().unwrap_or_else(|| comp.clone());
                            comp.fork_into(&mut later, mid);
                            let b = Arc::new(b);
                            if to_helper.send((Arc::clone(&b), later, mid)).is_err() {
                                unreachable!("the helper runs until this thread stops sending");
                            }
                            let mut first = compensate_rows(comp, &b, kind, n, 0..mid);
                            let Ok((mut later, second)) = helped.recv() else {
                                unreachable!("the helper answers every half it receives");
                            };
                            comp.join_from(&mut later);
                            spare = Some(later);
                            first.outcomes.extend(second.outcomes);
                            first.joints.extend(second.joints);
                            let Ok(b) = Arc::try_unwrap(b) else {
                                unreachable!("the helper dropped its handle before answering");
                            };
                            if to_main.send((b, first)).is_err() {
                                break;
                            }
                            continue;
                        } else {
                            compensate_rows(comp, &b, kind, n, 0..len)
                        };
                        if to_main.send((b, d)).is_err() {
                            break;
                        }
                    }
                    drop(to_helper);
                });
            });
            // Two blocks in flight: the worker compensates one while this thread reads the
            // next and then writes the one before.
            let mut in_flight = 0;
            let mut read_all = false;
            loop {
                while in_flight < 2 && !read_all {
                    let b = self.read_block(&mut rec);
                    read_all = b.last;
                    if to_worker.send(b).is_err() {
                        unreachable!("the worker runs until this thread stops sending");
                    }
                    in_flight += 1;
                }
                if in_flight == 0 {
                    return Ok(w.summary);
                }
                let Ok((mut b, d)) = done.recv() else {
                    unreachable!("the worker answers every block it receives");
                };
                in_flight -= 1;
                write(&mut w, &b, &d)?;
                if let Some(e) = b.end.take() {
                    return Err(e);
                }
            }
        })
    }

    /// Up to [`BLOCK`] rows parsed; stops early at the end of the input or at the first bad
    /// row, whose error it keeps.
    fn read_block(&mut self, rec: &mut csv::ByteRecord) -> Block {
        let n = self.joint_scale.len();
        let mut b = Block::default();
        let width = self.rdr.byte_headers().map(|h| h.len()).unwrap_or(0);
        let mut pose = [0.0; 6];
        let mut q = vec![0.0; n];
        while b.lno.len() < BLOCK {
            match self.rdr.read_byte_record(rec) {
                Ok(false) => {
                    b.last = true;
                    return b;
                }
                Ok(true) => {}
                Err(e) => return b.stop(csv_error(&e, &self.source)),
            }
            let lno = rec.position().map_or(0, |p| p.line());
            if rec.len() == 1 && rec.get(0) == Some(b"") {
                continue;
            }
            if rec.len() != width {
                return b.stop(Error::FieldCount {
                    location: Location::line(&self.source, lno),
                    expected: width,
                    found: rec.len(),
                });
            }
            if self.payload.is_some() {
                match self.row_payload(rec, lno) {
                    Ok(p) => b.payload.push(p),
                    Err(e) => return b.stop(e),
                }
            }
            let (target, has_q) = match self.parse_row(rec, lno, &mut pose, &mut q) {
                Ok(Goal::Pose { target, start }) => (target, start.is_some()),
                Ok(Goal::Program(_)) => (Frame::identity(), true),
                Err(e) => return b.stop(e),
            };
            b.lno.push(lno);
            b.target.push(target);
            b.has_q.push(has_q);
            b.q.extend_from_slice(&q);
            if let Some(i) = self.id {
                b.ids.push_str(&String::from_utf8_lossy(&rec[i]));
                b.id_end.push(b.ids.len());
            }
        }
        b
    }

    fn number(&self, rec: &csv::ByteRecord, i: usize, col: &str, line: u64) -> Result<f64> {
        let s = std::str::from_utf8(&rec[i]).map_err(|_| {
            Error::input(
                Location::at(&self.source, line, col),
                "not UTF-8 text: expected a number",
            )
        })?;
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(Error::input(
                Location::at(&self.source, line, col),
                format!("expected a finite number, found '{s}'"),
            )),
            Err(_) => Err(Error::input(
                Location::at(&self.source, line, col),
                if s.is_empty() {
                    "empty field: expected a number".to_string()
                } else {
                    format!("expected a number, found '{s}'")
                },
            )),
        }
    }

    /// One row to a goal in internal units, with the checks of docs/compensate.md.
    fn parse_row<'q>(
        &self,
        rec: &csv::ByteRecord,
        line: u64,
        pose: &mut [f64; 6],
        q: &'q mut [f64],
    ) -> Result<Goal<'q>> {
        let n = self.joint_scale.len();
        let has_q = match self.kind {
            Kind::Program => true,
            Kind::Poses { with_joints: false } => false,
            Kind::Poses { with_joints: true } => {
                // Start guesses may be left out of a row altogether, not in part.
                let empty = self.joints.iter().filter(|&&i| rec[i].is_empty()).count();
                if empty == n {
                    false
                } else if empty == 0 {
                    true
                } else {
                    let k = self
                        .joints
                        .iter()
                        .position(|&i| rec[i].is_empty())
                        .expect("one is empty");
                    return Err(Error::input(
                        Location::at(&self.source, line, format!("q{}", k + 1)),
                        "empty field: give every joint of the start guess or none",
                    ));
                }
            }
        };
        if has_q {
            for (k, v) in q.iter_mut().enumerate() {
                *v = self.number(rec, self.joints[k], &self.joint_cols[k], line)?
                    * self.joint_scale[k];
            }
        }
        if self.kind == Kind::Program {
            return Ok(Goal::Program(q));
        }
        for k in 0..6 {
            let v = self.number(rec, self.pose[k], POSE[k], line)?;
            pose[k] = if k < 3 {
                self.units.len_in(v)
            } else {
                let a = self.units.ang_in(v);
                check_orientation(&self.units, k, a, v, || {
                    Location::at(&self.source, line, POSE[k])
                })?;
                a
            };
        }
        let target = Frame::from_pose([pose[0], pose[1], pose[2]], [pose[3], pose[4], pose[5]]);
        Ok(Goal::Pose {
            target,
            start: if has_q { Some(q) } else { None },
        })
    }
}

/// Rows per block of [`TargetReader::run`]: enough that handing a block between threads costs
/// little next to compensating it, few enough that memory stays constant and a slow pipe's rows
/// come out soon.
pub const BLOCK: usize = 512;

/// A block of parsed rows (internal units).
#[derive(Default)]
struct Block {
    lno: Vec<u64>,
    /// Each row's target pose (unused for a joint program).
    target: Vec<Frame>,
    /// Whether the row gives its joints (start guesses, or the program's joints).
    has_q: Vec<bool>,
    /// The joints, `n` per row (left over from an earlier row where not given).
    q: Vec<f64>,
    /// The ids one after the other, and where each ends.
    ids: String,
    id_end: Vec<usize>,
    /// Each row's payload, when the file has `payload` columns (empty otherwise).
    payload: Vec<Option<crate::model::compliance::Payload>>,
    /// The error of the bad row that ended the block.
    end: Option<Error>,
    /// Whether the input ends with this block.
    last: bool,
}

impl Block {
    fn stop(mut self, e: Error) -> Block {
        self.end = Some(e);
        self.last = true;
        self
    }

    fn id(&self, i: usize) -> Option<&str> {
        if self.id_end.is_empty() {
            return None;
        }
        let from = if i == 0 { 0 } else { self.id_end[i - 1] };
        Some(&self.ids[from..self.id_end[i]])
    }
}

/// A block's results: the outcome and the joints ([`Compensator::joints`]) of every row.
struct Done {
    outcomes: Vec<Outcome>,
    joints: Vec<f64>,
}

/// Rows of a block with fewer than this many are not split between threads.
const SPLIT_MIN: usize = 64;

/// Compensate rows `range` of block `b` in order.
fn compensate_rows(
    comp: &mut Compensator,
    b: &Block,
    kind: Kind,
    n: usize,
    range: std::ops::Range<usize>,
) -> Done {
    let mut d = Done {
        outcomes: Vec::with_capacity(range.len()),
        joints: Vec::with_capacity(range.len() * n),
    };
    for i in range {
        if !b.payload.is_empty() {
            comp.set_payload(b.payload[i]);
        }
        let q = &b.q[i * n..(i + 1) * n];
        let goal = if kind == Kind::Program {
            Goal::Program(q)
        } else {
            Goal::Pose {
                target: b.target[i],
                start: b.has_q[i].then_some(q),
            }
        };
        d.outcomes.push(comp.compensate(goal));
        d.joints.extend_from_slice(comp.joints());
    }
    d
}

/// Whether block `b` is done in two halves on two threads: every row gives its start joints
/// (so no row depends on the rows before it) and there are enough of them.
fn splits(b: &Block) -> bool {
    b.lno.len() >= SPLIT_MIN && b.has_q.iter().all(|h| *h)
}

/// Compensate block `b` in order on this thread.
fn compensate_block(comp: &mut Compensator, b: &Block, kind: Kind, n: usize) -> Done {
    compensate_rows(comp, b, kind, n, 0..b.lno.len())
}

/// A text field for CSV, quoted when it must be.
fn push_field(out: &mut String, s: &str) {
    if s.contains([',', '"', '\n', '\r']) || s.starts_with(' ') || s.ends_with(' ') {
        out.push('"');
        out.push_str(&s.replace('"', "\"\""));
        out.push('"');
    } else {
        out.push_str(s);
    }
}

/// Append a number exactly as [`crate::io::fmt_num`] prints it, without allocating in the
/// common case ([`crate::simulate::csv::write_num`], which gives the proof).
pub fn push_num(out: &mut String, v: f64) {
    crate::simulate::csv::write_num(out, v);
}
