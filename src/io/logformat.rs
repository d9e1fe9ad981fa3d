//! Logs as devices write them: a column map from kincal's column names to the log's own (with
//! derived columns such as `x = x_t + x_dif`), `;` or tab separators, decimal commas and per-log
//! unit overrides. A [`LogFormat`] is applied inside [`crate::io::read_table`] through
//! [`crate::io::TableSpec::with_format`], so every command that reads logs accepts the same
//! formats. See `docs/logs.md`.

use crate::error::{Error, Location, Result};
use crate::units::{AngleUnit, LengthUnit, Quantity, Units};
use std::collections::HashMap;
use std::path::Path;

/// The column names of SPEC.md "Logs" that a column map may define, besides `q1`, `q2`, ...
pub const NUMERIC_COLUMNS: [&str; 11] = [
    "x",
    "y",
    "z",
    "rx",
    "ry",
    "rz",
    "t",
    "payload",
    "payload_x",
    "payload_y",
    "payload_z",
];
/// The text columns a column map may define (only as a plain column, never an expression).
pub const TEXT_COLUMNS: [&str; 5] = ["id", "set", "region", "plane", "campaign"];

/// How numbers in a log write their decimal mark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Decimal {
    /// Decimal point in comma-separated logs; in `;`- or tab-separated logs whichever mark the
    /// log uses, as long as it uses only one.
    #[default]
    Auto,
    /// `1.5`.
    Point,
    /// `1,5` (needs a `;` or tab separator).
    Comma,
}

impl Decimal {
    /// Parse `auto`, `point` or `comma`.
    pub fn parse(s: &str) -> Option<Decimal> {
        match s {
            "auto" => Some(Decimal::Auto),
            "point" => Some(Decimal::Point),
            "comma" => Some(Decimal::Comma),
            _ => None,
        }
    }
}

/// How a log writes an orientation in its `rx, ry, rz` columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Orientation {
    /// Fixed-axis roll-pitch-yaw, `R = Rz(rz) Ry(ry) Rx(rx)` (SPEC.md, kincal's own).
    #[default]
    Rpy,
    /// A rotation vector: axis times angle, as Universal Robots controllers report a TCP pose
    /// (`p[x, y, z, rx, ry, rz]`).
    RotVec,
}

impl Orientation {
    /// Parse `rpy` or `rotvec`.
    pub fn parse(s: &str) -> Option<Orientation> {
        match s {
            "rpy" => Some(Orientation::Rpy),
            "rotvec" => Some(Orientation::RotVec),
            _ => None,
        }
    }
}

/// The unit of a log's time column `t` (streams for `sync`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeUnit {
    /// Seconds (kincal's unit).
    S,
    /// Milliseconds.
    Ms,
    /// Microseconds.
    Us,
    /// Nanoseconds (ROS time stamps).
    Ns,
}

impl TimeUnit {
    /// Parse `s`, `ms`, `us` or `ns`.
    pub fn parse(s: &str) -> Option<TimeUnit> {
        match s {
            "s" => Some(TimeUnit::S),
            "ms" => Some(TimeUnit::Ms),
            "us" => Some(TimeUnit::Us),
            "ns" => Some(TimeUnit::Ns),
            _ => None,
        }
    }
    /// Seconds per unit.
    pub fn seconds(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e-3,
            TimeUnit::Us => 1e-6,
            TimeUnit::Ns => 1e-9,
        }
    }
}

/// Parse a delimiter name: `auto` (detect from the header line), `comma` or `,`, `semicolon` or
/// `;`, `tab` or a literal tab, `space` or a literal space, or any other single ASCII character.
/// `Ok(None)` means auto.
pub fn parse_delimiter(s: &str) -> std::result::Result<Option<u8>, String> {
    match s {
        "auto" => Ok(None),
        "comma" | "," => Ok(Some(b',')),
        "semicolon" | ";" => Ok(Some(b';')),
        "tab" | "\\t" | "\t" => Ok(Some(b'\t')),
        "space" | " " => Ok(Some(b' ')),
        s if s.len() == 1 && s.is_ascii() && !s.as_bytes()[0].is_ascii_alphanumeric() => {
            Ok(Some(s.as_bytes()[0]))
        }
        _ => Err(format!(
            "unknown delimiter '{s}': expected auto, comma, semicolon, tab, space or one punctuation character"
        )),
    }
}

/// One term of a column expression: `coef * column`, or a constant when `column` is `None`.
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    /// The factor (with the term's sign).
    pub coef: f64,
    /// The log column, or `None` for a constant.
    pub column: Option<String>,
}

/// A column expression: a sum of terms such as `x_t + x_dif`, `x_t - x_dif`, `-y_raw`,
/// `0.5*a + 0.5*b` or `z_raw - 1000`. Column names are written bare, or in backticks when they
/// contain `+`, `-`, `*`, a backtick or surrounding spaces.
#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    /// The terms, summed.
    pub terms: Vec<Term>,
    /// The expression as written.
    pub text: String,
}

impl Expr {
    /// Parse an expression; the error says what is wrong and where.
    pub fn parse(text: &str) -> std::result::Result<Expr, String> {
        let chars: Vec<char> = text.chars().collect();
        let mut i = 0;
        let mut terms = Vec::new();
        let skip_ws = |i: &mut usize| {
            while *i < chars.len() && chars[*i].is_whitespace() {
                *i += 1;
            }
        };
        let mut first = true;
        loop {
            skip_ws(&mut i);
            if i >= chars.len() {
                if first {
                    return Err("empty expression: expected a column name".into());
                }
                break;
            }
            let mut sign = 1.0;
            if chars[i] == '+' || chars[i] == '-' {
                if chars[i] == '-' {
                    sign = -1.0;
                }
                i += 1;
            } else if !first {
                return Err(format!(
                    "expected '+' or '-' at character {}, found '{}'",
                    i + 1,
                    chars[i]
                ));
            }
            // A term: factor ('*' factor)*, at most one factor a column.
            let mut coef = sign;
            let mut column: Option<String> = None;
            loop {
                skip_ws(&mut i);
                let start = i;
                let f = factor(&chars, &mut i)?;
                match f {
                    Factor::Number(v) => coef *= v,
                    Factor::Column(c) => {
                        if let Some(prev) = &column {
                            return Err(format!(
                                "'{prev}' times '{c}': products of columns are not supported"
                            ));
                        }
                        column = Some(c);
                    }
                    Factor::Missing => {
                        return Err(format!(
                            "expected a column name or a number at character {}",
                            start + 1
                        ))
                    }
                }
                skip_ws(&mut i);
                if i < chars.len() && chars[i] == '*' {
                    i += 1;
                } else {
                    break;
                }
            }
            if !coef.is_finite() {
                return Err("a factor is not a finite number".into());
            }
            terms.push(Term { coef, column });
            first = false;
        }
        if terms.iter().all(|t| t.column.is_none()) {
            return Err("the expression names no column".into());
        }
        Ok(Expr {
            terms,
            text: text.trim().to_string(),
        })
    }

    /// A plain column: one term, factor 1.
    pub fn column(name: &str) -> Expr {
        Expr {
            terms: vec![Term {
                coef: 1.0,
                column: Some(name.to_string()),
            }],
            text: name.to_string(),
        }
    }

    /// The column name if the expression is a plain column.
    pub fn as_column(&self) -> Option<&str> {
        match self.terms.as_slice() {
            [Term {
                coef,
                column: Some(c),
            }] if *coef == 1.0 => Some(c),
            _ => None,
        }
    }

    /// The log columns the expression reads.
    pub fn columns(&self) -> impl Iterator<Item = &str> {
        self.terms.iter().filter_map(|t| t.column.as_deref())
    }
}

enum Factor {
    Number(f64),
    Column(String),
    Missing,
}

fn factor(chars: &[char], i: &mut usize) -> std::result::Result<Factor, String> {
    if *i >= chars.len() {
        return Ok(Factor::Missing);
    }
    if chars[*i] == '`' {
        let start = *i + 1;
        let end = chars[start..]
            .iter()
            .position(|&c| c == '`')
            .ok_or_else(|| format!("unclosed '`' at character {}", *i + 1))?;
        *i = start + end + 1;
        let name: String = chars[start..start + end].iter().collect();
        if name.is_empty() {
            return Err("empty column name in backticks".into());
        }
        return Ok(Factor::Column(name));
    }
    let start = *i;
    while *i < chars.len() {
        let c = chars[*i];
        if c == '*' || c == '`' {
            break;
        }
        if c == '+' || c == '-' {
            // The sign of an exponent belongs to the number: 1e-3, 2.5E+2.
            let so_far: String = chars[start..*i].iter().collect();
            let so_far = so_far.trim();
            let is_exp = so_far.len() > 1
                && (so_far.ends_with('e') || so_far.ends_with('E'))
                && so_far[..so_far.len() - 1].parse::<f64>().is_ok();
            if !is_exp {
                break;
            }
        }
        *i += 1;
    }
    let tok: String = chars[start..*i].iter().collect();
    let tok = tok.trim();
    if tok.is_empty() {
        return Ok(Factor::Missing);
    }
    if let Ok(v) = tok.parse::<f64>() {
        if tok
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_digit() || c == '.')
        {
            return Ok(Factor::Number(v));
        }
    }
    Ok(Factor::Column(tok.to_string()))
}

/// Which of kincal's columns a log spells differently, in the order given.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ColumnMap {
    entries: Vec<(String, Expr)>,
}

/// Check that `name` is one of kincal's log columns.
fn check_key(name: &str) -> std::result::Result<(), String> {
    let joint = name
        .strip_prefix('q')
        .is_some_and(|n| n.parse::<usize>().is_ok_and(|k| k >= 1) && !n.starts_with('0'));
    if joint || NUMERIC_COLUMNS.contains(&name) || TEXT_COLUMNS.contains(&name) {
        Ok(())
    } else {
        Err(format!(
            "'{name}' is not one of kincal's log columns: expected q1..qN, {}, {}",
            NUMERIC_COLUMNS.join(", "),
            TEXT_COLUMNS.join(", ")
        ))
    }
}

impl ColumnMap {
    /// Add an entry `name = expression`; errors on an unknown name, a repeated name, or an
    /// expression for a text column.
    pub fn insert(&mut self, name: &str, expr: Expr) -> std::result::Result<(), String> {
        check_key(name)?;
        if self.get(name).is_some() {
            return Err(format!("'{name}' is mapped twice"));
        }
        if TEXT_COLUMNS.contains(&name) && expr.as_column().is_none() {
            return Err(format!(
                "'{name}' is a text column: map it to one column, not to '{}'",
                expr.text
            ));
        }
        self.entries.push((name.to_string(), expr));
        Ok(())
    }

    /// Parse the command-line form `q1=shoulder_pan_joint,q2=...,x=x_t+x_dif`.
    pub fn parse(s: &str) -> std::result::Result<ColumnMap, String> {
        let mut map = ColumnMap::default();
        for item in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (k, v) = item
                .split_once('=')
                .ok_or_else(|| format!("'{item}': expected NAME=COLUMN or NAME=EXPRESSION"))?;
            let expr = Expr::parse(v).map_err(|e| format!("'{item}': {e}"))?;
            map.insert(k.trim(), expr)
                .map_err(|e| format!("'{item}': {e}"))?;
        }
        if map.entries.is_empty() {
            return Err("empty column map: expected NAME=COLUMN entries".into());
        }
        Ok(map)
    }

    /// The expression for one of kincal's columns, if mapped.
    pub fn get(&self, name: &str) -> Option<&Expr> {
        self.entries.iter().find(|(k, _)| k == name).map(|(_, e)| e)
    }

    /// The entries in the order given.
    pub fn entries(&self) -> &[(String, Expr)] {
        &self.entries
    }

    /// True when nothing is mapped.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Later entries replace earlier ones of the same name.
    fn merge(&mut self, other: &ColumnMap) {
        for (k, e) in &other.entries {
            match self.entries.iter_mut().find(|(n, _)| n == k) {
                Some(slot) => slot.1 = e.clone(),
                None => self.entries.push((k.clone(), e.clone())),
            }
        }
    }
}

/// How a log is written: its column map, separator, decimal mark and units. The default is the
/// plain format of SPEC.md: commas, decimal points, kincal's column names, robot file units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogFormat {
    /// kincal column -> log column or expression.
    pub columns: ColumnMap,
    /// Field separator; `None` detects `,`, `;` or tab from the header line.
    pub delimiter: Option<u8>,
    /// Decimal mark.
    pub decimal: Decimal,
    /// Unit of the revolute joint columns, when it differs from the robot file's.
    pub joint_unit: Option<AngleUnit>,
    /// Unit of the length columns (`x y z` and prismatic joints), when it differs from the robot
    /// file's.
    pub length_unit: Option<LengthUnit>,
    /// Unit of the orientation columns `rx ry rz`, when it differs from the robot file's.
    pub angle_unit: Option<AngleUnit>,
    /// Unit of the time column `t`, when it is not seconds.
    pub time_unit: Option<TimeUnit>,
    /// How `rx, ry, rz` write an orientation; converted to roll-pitch-yaw on reading.
    pub orientation: Orientation,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FormatToml {
    delimiter: Option<toml::Spanned<String>>,
    decimal: Option<toml::Spanned<String>>,
    joint_unit: Option<toml::Spanned<String>>,
    length_unit: Option<toml::Spanned<String>>,
    angle_unit: Option<toml::Spanned<String>>,
    time_unit: Option<toml::Spanned<String>>,
    orientation: Option<toml::Spanned<String>>,
    columns: Option<toml::Spanned<toml::Table>>,
}

impl LogFormat {
    /// True when the format converts units (and so needs the robot to resolve).
    pub fn has_units(&self) -> bool {
        self.joint_unit.is_some()
            || self.length_unit.is_some()
            || self.angle_unit.is_some()
            || self.time_unit.is_some()
            || self.orientation != Orientation::Rpy
    }

    /// Read a log format file (see `docs/logs.md`): optional `delimiter`, `decimal`,
    /// `joint_unit`, `length_unit`, `angle_unit`, `time_unit`, `orientation`, and a `[columns]`
    /// table of `name = "column or expression"`.
    pub fn from_file(path: &Path) -> Result<LogFormat> {
        let text = crate::io::csvlog::read_text_file(path)?;
        LogFormat::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse a log format file's text; `name` names it in messages.
    pub fn from_toml_str(text: &str, name: &str) -> Result<LogFormat> {
        let at = |span: std::ops::Range<usize>, msg: String| {
            let (l, c) = crate::error::line_col(text, span.start);
            Error::input(Location::at(name, l, c.to_string()), msg)
        };
        let raw: FormatToml = toml::from_str(text)
            .map_err(|e| at(e.span().unwrap_or(0..0), e.message().trim().to_string()))?;
        let mut f = LogFormat::default();
        if let Some(d) = &raw.delimiter {
            f.delimiter = parse_delimiter(d.get_ref()).map_err(|m| at(d.span(), m))?;
        }
        if let Some(d) = &raw.decimal {
            f.decimal = Decimal::parse(d.get_ref()).ok_or_else(|| {
                at(
                    d.span(),
                    format!(
                        "unknown decimal mark '{}': expected \"auto\", \"point\" or \"comma\"",
                        d.get_ref()
                    ),
                )
            })?;
        }
        let angle = |v: &toml::Spanned<String>| {
            AngleUnit::parse(v.get_ref()).ok_or_else(|| {
                at(
                    v.span(),
                    format!(
                        "unknown angle unit '{}': expected \"deg\" or \"rad\"",
                        v.get_ref()
                    ),
                )
            })
        };
        if let Some(v) = &raw.joint_unit {
            f.joint_unit = Some(angle(v)?);
        }
        if let Some(v) = &raw.angle_unit {
            f.angle_unit = Some(angle(v)?);
        }
        if let Some(v) = &raw.length_unit {
            f.length_unit = Some(LengthUnit::parse(v.get_ref()).ok_or_else(|| {
                at(
                    v.span(),
                    format!(
                        "unknown length unit '{}': expected \"mm\" or \"m\"",
                        v.get_ref()
                    ),
                )
            })?);
        }
        if let Some(v) = &raw.time_unit {
            f.time_unit = Some(TimeUnit::parse(v.get_ref()).ok_or_else(|| {
                at(
                    v.span(),
                    format!(
                        "unknown time unit '{}': expected \"s\", \"ms\", \"us\" or \"ns\"",
                        v.get_ref()
                    ),
                )
            })?);
        }
        if let Some(v) = &raw.orientation {
            f.orientation = Orientation::parse(v.get_ref()).ok_or_else(|| {
                at(
                    v.span(),
                    format!(
                        "unknown orientation '{}': expected \"rpy\" or \"rotvec\"",
                        v.get_ref()
                    ),
                )
            })?;
        }
        if let Some(cols) = &raw.columns {
            // Spans of the individual values are not kept by toml::Table; find each key's line.
            for (k, v) in cols.get_ref() {
                let span = key_span(text, cols.span(), k);
                let s = v.as_str().ok_or_else(|| {
                    at(
                        span.clone(),
                        format!("columns.{k}: expected a string naming a column or an expression"),
                    )
                })?;
                let expr =
                    Expr::parse(s).map_err(|e| at(span.clone(), format!("columns.{k}: {e}")))?;
                f.columns
                    .insert(k, expr)
                    .map_err(|e| at(span.clone(), format!("columns.{k}: {e}")))?;
            }
        }
        Ok(f)
    }

    /// `self` with every setting that `over` gives replacing this one's (command-line flags over
    /// a format file).
    pub fn overridden_by(mut self, over: &LogFormat) -> LogFormat {
        self.columns.merge(&over.columns);
        if over.delimiter.is_some() {
            self.delimiter = over.delimiter;
        }
        if over.decimal != Decimal::Auto {
            self.decimal = over.decimal;
        }
        if over.joint_unit.is_some() {
            self.joint_unit = over.joint_unit;
        }
        if over.length_unit.is_some() {
            self.length_unit = over.length_unit;
        }
        if over.angle_unit.is_some() {
            self.angle_unit = over.angle_unit;
        }
        if over.time_unit.is_some() {
            self.time_unit = over.time_unit;
        }
        if over.orientation != Orientation::Rpy {
            self.orientation = over.orientation;
        }
        self
    }

    /// Factors taking each converted column from the log's unit to file units `file`, for joint
    /// columns `q1..qN` of these quantities (angles for revolute joints; a robot's:
    /// `Robot::joint_quantities`).
    pub fn scales_for(&self, file: Units, joints: &[Quantity]) -> HashMap<String, f64> {
        let factor = |log: Units, q: Quantity| file.to_file(q, log.to_internal(q, 1.0));
        let mut out = HashMap::new();
        let mut log = file;
        if let Some(l) = self.length_unit {
            log.length = l;
            for c in ["x", "y", "z", "payload_x", "payload_y", "payload_z"] {
                out.insert(c.to_string(), factor(log, Quantity::Length));
            }
        }
        let mut jlog = file;
        if let Some(a) = self.joint_unit {
            jlog.angle = a;
        }
        for (k, kind) in joints.iter().enumerate() {
            let name = format!("q{}", k + 1);
            match kind {
                Quantity::Angle if self.joint_unit.is_some() => {
                    out.insert(name, factor(jlog, Quantity::Angle));
                }
                Quantity::Length if self.length_unit.is_some() => {
                    out.insert(name, factor(log, Quantity::Length));
                }
                _ => {}
            }
        }
        if let Some(a) = self.angle_unit {
            let mut alog = file;
            alog.angle = a;
            for c in ["rx", "ry", "rz"] {
                out.insert(c.to_string(), factor(alog, Quantity::Angle));
            }
        }
        if let Some(t) = self.time_unit {
            out.insert("t".to_string(), t.seconds());
        }
        out.retain(|_, v| *v != 1.0);
        out
    }
}

/// The span of `key = ...` inside a table's span (best effort: the first line that starts with
/// the key), for messages about `[columns]` entries.
fn key_span(text: &str, table: std::ops::Range<usize>, key: &str) -> std::ops::Range<usize> {
    let end = table.end.min(text.len());
    let start = table.start.min(end);
    let mut off = start;
    for line in text[start..end].split_inclusive('\n') {
        let t = line.trim_start();
        let k = t.trim_start_matches(['"', '\'']);
        if k.starts_with(key)
            && k[key.len()..]
                .trim_start_matches(['"', '\''])
                .trim_start()
                .starts_with('=')
        {
            let pos = off + (line.len() - t.len());
            return pos..pos + key.len();
        }
        off += line.len();
    }
    start..start
}

/// Detect the separator from the header line: the most frequent of tab, `;` and `,` (ties and
/// none go to `,`). Comment lines (`#`) and blank lines before the header are skipped.
pub fn detect_delimiter(text: &str) -> u8 {
    let header = text
        .lines()
        .map(|l| l.trim_start_matches('\u{feff}'))
        .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .unwrap_or("");
    let count = |c: char| header.chars().filter(|&h| h == c).count();
    let (tab, semi, comma) = (count('\t'), count(';'), count(','));
    if tab > semi && tab > comma {
        b'\t'
    } else if semi > comma {
        b';'
    } else {
        b','
    }
}

/// Reads numbers with one decimal mark per log, remembering where the mark was first seen so a
/// log that mixes `1,5` and `1.5` is reported with both places.
#[derive(Debug)]
pub(crate) struct NumberReader {
    mode: Decimal,
    comma_allowed: bool,
    first: Option<(char, Location, String)>,
}

impl NumberReader {
    pub(crate) fn new(mode: Decimal, delimiter: u8) -> NumberReader {
        NumberReader {
            mode,
            comma_allowed: delimiter != b',',
            first: None,
        }
    }

    /// Parse one field (`loc` names file, line and column).
    pub(crate) fn parse(&mut self, s: &str, loc: impl Fn() -> Location) -> Result<f64> {
        let has_comma = s.contains(',');
        let has_point = s.contains('.');
        let bad = |msg: String| Err(Error::input(loc(), msg));
        if s.is_empty() {
            return bad("empty field: expected a number".into());
        }
        if has_comma && has_point {
            return bad(format!(
                "'{s}' has both a decimal point and a comma: thousands separators are not supported"
            ));
        }
        let text = if has_comma {
            if self.mode == Decimal::Point || !self.comma_allowed {
                return bad(format!(
                    "expected a number with a decimal point, found '{s}' (a log with decimal commas needs a ';' or tab separator and --decimal comma or auto)"
                ));
            }
            if s.matches(',').count() > 1 {
                return bad(format!("expected a number, found '{s}'"));
            }
            None
        } else {
            if has_point && self.mode == Decimal::Comma {
                return bad(format!(
                    "expected a number with a decimal comma (--decimal comma), found '{s}'"
                ));
            }
            Some(s)
        };
        // A decimal comma becomes a point in a buffer on the stack (a longer field, which is
        // not a number a log writes, on the heap), so that no field allocates.
        let mut buf = [0u8; 64];
        let owned;
        let text = match text {
            Some(t) => t,
            None if s.len() <= buf.len() => {
                for (o, b) in buf.iter_mut().zip(s.bytes()) {
                    *o = if b == b',' { b'.' } else { b };
                }
                std::str::from_utf8(&buf[..s.len()]).unwrap_or(s)
            }
            None => {
                owned = s.replace(',', ".");
                owned.as_str()
            }
        };
        let v: f64 = text
            .parse()
            .or_else(|_| bad(format!("expected a number, found '{s}'")))?;
        if !v.is_finite() {
            return bad(format!("expected a finite number, found '{s}'"));
        }
        if self.mode == Decimal::Auto && (has_comma || has_point) {
            let mark = if has_comma { ',' } else { '.' };
            match &self.first {
                None => self.first = Some((mark, loc(), s.to_string())),
                Some((m, at, was)) if *m != mark => {
                    let name = |m: char| if m == ',' { "comma" } else { "point" };
                    return bad(format!(
                        "'{s}' uses a decimal {} but {at} used a decimal {} ('{was}'): a log must use one decimal mark (say which with --decimal)",
                        name(mark),
                        name(*m)
                    ));
                }
                _ => {}
            }
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expressions_parse_sums_signs_factors_and_exponents() {
        let e = Expr::parse("x_t + x_dif").unwrap();
        assert_eq!(e.terms.len(), 2);
        assert_eq!(e.terms[1].coef, 1.0);
        let e = Expr::parse(" x_t-x_dif ").unwrap();
        assert_eq!(e.terms[1].coef, -1.0);
        assert_eq!(e.terms[1].column.as_deref(), Some("x_dif"));
        let e = Expr::parse("-y").unwrap();
        assert_eq!(
            e.terms,
            vec![Term {
                coef: -1.0,
                column: Some("y".into())
            }]
        );
        let e = Expr::parse("1e-3*`x (mm)` + 2.5E+2 - 2*b").unwrap();
        assert_eq!(e.terms[0].coef, 1e-3);
        assert_eq!(e.terms[0].column.as_deref(), Some("x (mm)"));
        assert_eq!(
            e.terms[1],
            Term {
                coef: 250.0,
                column: None
            }
        );
        assert_eq!(
            e.terms[2],
            Term {
                coef: -2.0,
                column: Some("b".into())
            }
        );
        assert_eq!(Expr::parse("Joint 1").unwrap().as_column(), Some("Joint 1"));
        for bad in ["", "x_t +", "a * b", "3", "a b + * c", "`open", "a + + b"] {
            assert!(Expr::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn column_maps_check_names() {
        let m = ColumnMap::parse("q1=shoulder_pan_joint, x=x_t+x_dif,id=step").unwrap();
        assert_eq!(m.get("q1").unwrap().as_column(), Some("shoulder_pan_joint"));
        assert!(m.get("x").unwrap().as_column().is_none());
        assert!(ColumnMap::parse("q0=a").is_err());
        assert!(ColumnMap::parse("qq1=a").is_err());
        assert!(ColumnMap::parse("x=a,x=b").is_err());
        assert!(ColumnMap::parse("id=a+b").is_err());
        assert!(ColumnMap::parse("x").is_err());
        assert!(ColumnMap::parse("").is_err());
    }

    #[test]
    fn format_files_parse_and_report_lines() {
        let f = LogFormat::from_toml_str(
            "delimiter = \";\"\ndecimal = \"comma\"\njoint_unit = \"rad\"\n[columns]\nq1 = \"j1\"\nx = \"x_t - x_dif\"\n",
            "f.toml",
        )
        .unwrap();
        assert_eq!(f.delimiter, Some(b';'));
        assert_eq!(f.decimal, Decimal::Comma);
        assert_eq!(f.joint_unit, Some(AngleUnit::Rad));
        assert_eq!(f.columns.get("x").unwrap().terms[1].coef, -1.0);
        let e = LogFormat::from_toml_str("[columns]\nq1 = \"j1\"\nx = \"x_t +\"\n", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("f.toml:3:1") && e.contains("columns.x"),
            "{e}"
        );
        let e = LogFormat::from_toml_str("decimal = \"dot\"\n", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f.toml:1:11") && e.contains("'dot'"), "{e}");
        let e = LogFormat::from_toml_str("delimeter = \";\"\n", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("f.toml:1:") && e.contains("delimeter"), "{e}");
    }

    #[test]
    fn delimiter_detection_reads_the_header() {
        assert_eq!(
            detect_delimiter("# note, with commas\nq1;q2;x\n1,5;2;3\n"),
            b';'
        );
        assert_eq!(detect_delimiter("q1\tq2\tx\n"), b'\t');
        assert_eq!(detect_delimiter("q1,q2\n"), b',');
        assert_eq!(detect_delimiter("q1\n"), b',');
    }

    #[test]
    fn numbers_keep_one_decimal_mark() {
        let loc = |l: u64| move || Location::at("t.csv", l, "x");
        let mut r = NumberReader::new(Decimal::Auto, b';');
        assert_eq!(r.parse("1,5", loc(2)).unwrap(), 1.5);
        assert_eq!(r.parse("-2", loc(2)).unwrap(), -2.0);
        assert_eq!(r.parse("-0,25e1", loc(3)).unwrap(), -2.5);
        let e = r.parse("1.5", loc(4)).unwrap_err().to_string();
        assert!(e.starts_with("t.csv:4") && e.contains("t.csv:2"), "{e}");
        let mut r = NumberReader::new(Decimal::Auto, b',');
        assert!(r.parse("1,5", loc(2)).is_err());
        let mut r = NumberReader::new(Decimal::Comma, b';');
        assert!(r.parse("1.5", loc(2)).is_err());
        assert!(r.parse("1.000,5", loc(2)).is_err());
        assert!(r.parse("inf", loc(2)).is_err());
    }
}
