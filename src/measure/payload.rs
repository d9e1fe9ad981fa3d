//! A payload per log row (issue 18, docs/models.md "Gravity compliance"): the `payload` column
//! (mass, kg) and optionally `payload_x`, `payload_y`, `payload_z` (its centre in the tool frame,
//! the robot file's length unit). A row's payload replaces `[model.payload]` for that row; a log
//! without the column uses the robot file's payload (or none).

use crate::error::{Error, Location, Result};
use crate::io::Table;
use crate::robot::Robot;
use nalgebra::Vector3;

/// A payload: a mass (kg) at a centre (mm) in the tool frame, from `[model.payload]` or a log
/// row's `payload`, `payload_x`, `payload_y`, `payload_z` columns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// Its mass (kg).
    pub mass: f64,
    /// Its centre in the tool frame (mm).
    pub centre: Vector3<f64>,
}

/// The largest mass (kg) a payload or link may have: 100 t, more than any robot carries or
/// weighs; a larger value is a unit or column mistake.
pub const MAX_MASS: f64 = 1e5;

/// Whether `mass` (kg) is a mass kincal accepts, from 0 to [`MAX_MASS`]: the one rule of a log
/// row's payload ([`RowCheck`]) and of the robot file's `[model.payload]` and link masses.
pub fn mass_within(mass: f64) -> bool {
    (0.0..=MAX_MASS).contains(&mass)
}

/// Whether a centre of mass `centre` (mm, in its link's or the tool's frame) lies within
/// `MAX_REACHES` reaches of a robot of reach `reach` (mm): the one rule of a log row's payload
/// centre and of the robot file's `com` entries, both compared in millimetres.
pub fn centre_within(centre: &Vector3<f64>, reach: f64) -> bool {
    let n = centre.norm();
    !n.is_nan() && n <= crate::measure::plausibility::MAX_REACHES * reach.max(1.0)
}

/// The payload columns a log may have: the mass, then the centre.
pub const PAYLOAD_COLUMNS: [&str; 4] = ["payload", "payload_x", "payload_y", "payload_z"];

/// Each row's payload from the payload columns of `table` (read with [`PAYLOAD_COLUMNS`] among
/// its optional columns), in internal units; empty when the log has no `payload` column. The
/// centre defaults to the `[model.payload]` centre of `robot`, else the tool point. Errors
/// (naming the line and column): a centre column without the mass column, only some of the
/// three centre columns, a mass that is negative or above [`MAX_MASS`] kg, a centre farther than
/// `MAX_REACHES` robot reaches from the tool.
pub fn payload_column(table: &Table, robot: &Robot) -> Result<Vec<Option<Payload>>> {
    let header = Location::line(&table.source, 1);
    if !check_header(|c| table.get(c).is_some(), header)? {
        return Ok(Vec::new());
    }
    let mass = table.col("payload");
    let centre = table.get("payload_x").is_some();
    let check = RowCheck::new(robot);
    let mut out = Vec::with_capacity(table.len());
    for (i, &m) in mass.iter().enumerate() {
        let c = centre.then(|| {
            [
                table.col("payload_x")[i],
                table.col("payload_y")[i],
                table.col("payload_z")[i],
            ]
        });
        out.push(Some(check.row(m, c, |col| table.at(i, col))?));
    }
    Ok(out)
}

/// Check a header's payload columns (`has` says whether a column is present): `Ok(true)` when
/// it has the `payload` column (with all three centre columns or none), `Ok(false)` when it has
/// none of them; errors at `header` for a centre column without the mass column or only some of
/// the centre columns.
pub fn check_header(has: impl Fn(&str) -> bool, header: Location) -> Result<bool> {
    let centre_cols: Vec<&str> = PAYLOAD_COLUMNS[1..]
        .iter()
        .copied()
        .filter(|c| has(c))
        .collect();
    if !has("payload") {
        if let Some(c) = centre_cols.first() {
            return Err(Error::input(
                header,
                format!(
                    "column '{c}' gives a payload centre but the log has no 'payload' column (its mass in kg): add the 'payload' column, or drop the centre columns"
                ),
            ));
        }
        return Ok(false);
    }
    if !centre_cols.is_empty() && centre_cols.len() != 3 {
        let missing: Vec<&str> = PAYLOAD_COLUMNS[1..]
            .iter()
            .copied()
            .filter(|c| !centre_cols.contains(c))
            .collect();
        return Err(Error::input(
            header,
            format!(
                "the payload centre needs payload_x, payload_y and payload_z together; the header lacks {}",
                missing.join(", ")
            ),
        ));
    }
    Ok(true)
}

/// The checks of one row's payload for a robot.
pub struct RowCheck {
    units: crate::units::Units,
    default_centre: [f64; 3],
    reach: f64,
}

impl RowCheck {
    /// The checks for `robot`: the centre defaults to its `[model.payload]` centre, else the tool
    /// point, and may lie at most `MAX_REACHES` robot reaches from the tool.
    pub fn new(robot: &Robot) -> RowCheck {
        RowCheck {
            units: robot.units,
            default_centre: robot
                .model
                .as_ref()
                .and_then(|m| m.payload)
                .map_or([0.0; 3], |(_, c)| c),
            reach: robot.reach(),
        }
    }

    /// The payload of mass `mass` (kg) and centre `centre` (file length unit, tool frame; `None`
    /// for the default) in internal units; `at` locates a column of the row for messages.
    pub fn row(
        &self,
        mass: f64,
        centre: Option<[f64; 3]>,
        at: impl Fn(&str) -> Location,
    ) -> Result<Payload> {
        if !mass_within(mass) {
            return Err(Error::input(
                at("payload"),
                format!(
                    "a payload mass must be in kg, from 0 to {MAX_MASS}; found {}: correct the row (0 for no payload)",
                    crate::io::fmt_num(mass)
                ),
            ));
        }
        let c = centre.unwrap_or(self.default_centre);
        let u = self.units;
        let centre = Vector3::new(u.len_in(c[0]), u.len_in(c[1]), u.len_in(c[2]));
        if !centre_within(&centre, self.reach) {
            return Err(Error::input(
                at("payload_x"),
                format!(
                    "the payload centre is {} {} from the tool, more than {} robot reaches: correct the row (the centre is in the tool frame, in the robot file's length unit)",
                    crate::io::fmt_num(u.len_out(centre.norm())),
                    u.length.name(),
                    crate::measure::plausibility::MAX_REACHES
                ),
            ));
        }
        Ok(Payload { mass, centre })
    }
}
