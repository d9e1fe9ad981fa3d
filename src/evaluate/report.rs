//! The outputs of `evaluate`: the text tables on stdout, the JSON report of SPEC.md and the CSV of
//! every row's error. All numbers are in the robot file's units.

use super::stats::AxisStats;
use super::touches::{Fitted, PlaneSummary, TouchReport};
use super::{Evaluation, GroupKey, PointReport, PointSummary, Registration};
use crate::error::{Error, Result};
use crate::io::fmt_num;
use crate::measure::logs::{LogMeta, Split};
use crate::units::{Quantity, Units};
use serde::ser::{Serialize, SerializeMap, Serializer};

/// A JSON object whose keys keep their insertion order.
struct Ordered<T>(Vec<(String, T)>);

impl<T: Serialize> Serialize for Ordered<T> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

#[derive(serde::Serialize)]
struct JsonRegistration {
    rows: usize,
    fitted_on: &'static str,
    xyz: [f64; 3],
    rpy: [f64; 3],
}

fn json_registration(r: &Registration, u: &Units) -> JsonRegistration {
    let p = r.frame.to_pose();
    JsonRegistration {
        rows: r.rows,
        fitted_on: if r.train_only { "train" } else { "all" },
        xyz: [u.len_out(p[0]), u.len_out(p[1]), u.len_out(p[2])],
        rpy: [u.ang_out(p[3]), u.ang_out(p[4]), u.ang_out(p[5])],
    }
}

#[derive(serde::Serialize)]
struct JsonPointBlock<'a> {
    model: &'a str,
    #[serde(flatten)]
    all: PointSummary,
    #[serde(skip_serializing_if = "Option::is_none")]
    registration: Option<JsonRegistration>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sets: Option<Ordered<PointSummary>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    regions: Option<Ordered<PointSummary>>,
}

#[derive(serde::Serialize)]
struct JsonPlane {
    #[serde(flatten)]
    summary: PlaneSummary,
    normal: [f64; 3],
    offset: f64,
    fitted: Fitted,
    #[serde(skip_serializing_if = "Option::is_none")]
    parallel_to: Option<String>,
}

#[derive(serde::Serialize)]
struct JsonTouchGroup {
    count: usize,
    planes: Ordered<PlaneSummary>,
}

#[derive(serde::Serialize)]
struct JsonTouchBlock<'a> {
    model: &'a str,
    count: usize,
    planes: Ordered<JsonPlane>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sets: Option<Ordered<JsonTouchGroup>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    regions: Option<Ordered<JsonTouchGroup>>,
}

#[derive(serde::Serialize)]
struct JsonReport<B> {
    robot: String,
    log: String,
    kind: &'static str,
    units: Units,
    #[serde(flatten)]
    models: Ordered<B>,
    #[serde(skip_serializing_if = "Option::is_none")]
    iso9283: Option<super::iso9283::Iso9283>,
}

fn set_name(s: Split) -> &'static str {
    match s {
        Split::Train => "train",
        Split::Test => "test",
    }
}

/// The JSON report of SPEC.md: one block per model (`nominal`, `calibrated`), each with `count`,
/// per axis `x y z` {`mae`, `rms`, `max`} and `3d` {`mean`, `rms`, `max`} (points and poses) or
/// `planes` per label {`mean`, `std`, `max`} (touches). Extra keys: see `docs/evaluate.md`.
pub fn json(e: &Evaluation) -> String {
    json_with_iso(e, None)
}

/// [`json`] with the ISO 9283 figures of `evaluate --iso9283` as the last key, `iso9283`.
pub fn json_with_iso(e: &Evaluation, iso: Option<&super::iso9283::Iso9283>) -> String {
    let text = match e {
        Evaluation::Points(r) => serde_json::to_string_pretty(&JsonReport {
            iso9283: iso.cloned(),
            ..point_json(r)
        }),
        Evaluation::Touches(r) => serde_json::to_string_pretty(&touch_json(r)),
    };
    let mut text = text.expect("JSON of plain data");
    text.push('\n');
    text
}

fn point_json(r: &PointReport) -> JsonReport<JsonPointBlock<'_>> {
    let u = &r.units;
    let models = r
        .models
        .iter()
        .map(|m| {
            let mut sets = Vec::new();
            let mut regions = Vec::new();
            let mut all = None;
            for g in &r.groups {
                let s = m.summary(&g.rows, u);
                match &g.key {
                    GroupKey::All => all = Some(s),
                    GroupKey::Set(k) => sets.push((set_name(*k).to_string(), s)),
                    GroupKey::Region(l) => regions.push((l.clone(), s)),
                }
            }
            (
                m.label.clone(),
                JsonPointBlock {
                    model: &m.file,
                    all: all.expect("the all-rows group"),
                    registration: m.registration.as_ref().map(|g| json_registration(g, u)),
                    sets: r.meta.sets.as_ref().map(|_| Ordered(sets)),
                    regions: r.meta.regions.as_ref().map(|_| Ordered(regions)),
                },
            )
        })
        .collect();
    JsonReport {
        robot: r.robot.clone(),
        log: r.log.clone(),
        kind: r.kind.name(),
        units: r.units,
        models: Ordered(models),
        iso9283: None,
    }
}

fn touch_json(r: &TouchReport) -> JsonReport<JsonTouchBlock<'_>> {
    let u = &r.units;
    let lab = |p: usize| r.planes.planes[p].label.clone();
    let group = |m: &super::touches::TouchErrors, rows: &[usize]| JsonTouchGroup {
        count: rows.len(),
        planes: Ordered(
            m.summary(rows, &r.plane_of, u)
                .into_iter()
                .map(|(p, s)| (lab(p), s))
                .collect(),
        ),
    };
    let models = r
        .models
        .iter()
        .map(|m| {
            let mut sets = Vec::new();
            let mut regions = Vec::new();
            let mut planes = Vec::new();
            for g in &r.groups {
                match &g.key {
                    GroupKey::All => {
                        for (p, s) in m.summary(&g.rows, &r.plane_of, u) {
                            let pu = m.planes[p].as_ref().expect("plane with touches");
                            planes.push((
                                lab(p),
                                JsonPlane {
                                    summary: s,
                                    normal: [pu.normal.x, pu.normal.y, pu.normal.z],
                                    offset: u.len_out(pu.offset),
                                    fitted: pu.fitted,
                                    parallel_to: pu.distance_to.map(lab),
                                },
                            ));
                        }
                    }
                    GroupKey::Set(k) => sets.push((set_name(*k).to_string(), group(m, &g.rows))),
                    GroupKey::Region(l) => regions.push((l.clone(), group(m, &g.rows))),
                }
            }
            (
                m.label.clone(),
                JsonTouchBlock {
                    model: &m.file,
                    count: r.plane_of.len(),
                    planes: Ordered(planes),
                    sets: r.meta.sets.as_ref().map(|_| Ordered(sets)),
                    regions: r.meta.regions.as_ref().map(|_| Ordered(regions)),
                },
            )
        })
        .collect();
    JsonReport {
        robot: r.robot.clone(),
        log: r.log.clone(),
        kind: "touches",
        units: r.units,
        models: Ordered(models),
        iso9283: None,
    }
}

// ---------------------------------------------------------------------------------------------
// Text

/// Decimals for a table cell: 4 in mm and deg (the papers' precision), more for m and rad.
pub(crate) fn decimals(len: bool, u: &Units) -> usize {
    let q = if len {
        Quantity::Length
    } else {
        Quantity::Angle
    };
    u.decimals(q, 4)
}

/// A number for a text table: fixed decimals, or scientific where fixed would show only zeros.
pub(crate) fn cell(v: f64, dec: usize) -> String {
    if v != 0.0 && v.abs() < 10f64.powi(-(dec as i32 - 1)) {
        format!("{v:.2e}")
    } else {
        fixed(v, dec)
    }
}

/// Fixed decimals without a minus sign on a value that rounds to zero.
fn fixed(v: f64, dec: usize) -> String {
    let s = format!("{v:.dec$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// Render rows of cells: the first column left-aligned, the rest right-aligned, each model's
/// columns under a spanning title.
struct TextTable {
    title: String,
    spans: Vec<(String, usize)>,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl TextTable {
    fn render(&self, out: &mut String) {
        let ncol = self.header.len();
        let mut w = vec![0usize; ncol];
        for r in std::iter::once(&self.header).chain(&self.rows) {
            for (k, c) in r.iter().enumerate() {
                w[k] = w[k].max(c.chars().count());
            }
        }
        for wk in w.iter_mut().skip(1) {
            *wk = (*wk).max(8);
        }
        // Widen the last column of a span if its title does not fit.
        let mut col = 1;
        for (t, n) in &self.spans {
            let width: usize = w[col..col + n].iter().sum::<usize>() + 2 * (n - 1);
            let need = t.chars().count();
            if need > width {
                w[col + n - 1] += need - width;
            }
            col += n;
        }
        out.push_str(&self.title);
        out.push('\n');
        let mut line = " ".repeat(w[0]);
        let mut col = 1;
        for (t, n) in &self.spans {
            let width: usize = w[col..col + n].iter().sum::<usize>() + 2 * (n - 1);
            line.push_str("    ");
            line.push_str(&format!("{t:^width$}"));
            col += n;
        }
        out.push_str(line.trim_end());
        out.push('\n');
        for r in std::iter::once(&self.header).chain(&self.rows) {
            let mut line = String::new();
            let mut col = 0;
            let mut span_start = vec![1usize];
            for (_, n) in &self.spans {
                span_start.push(span_start.last().unwrap() + n);
            }
            for (k, c) in r.iter().enumerate() {
                if k == 0 {
                    line.push_str(&format!("{c:<width$}", width = w[0]));
                } else {
                    line.push_str(if span_start.contains(&k) {
                        "    "
                    } else {
                        "  "
                    });
                    line.push_str(&format!("{c:>width$}", width = w[k]));
                }
                col += 1;
            }
            let _ = col;
            out.push_str(line.trim_end());
            out.push('\n');
        }
        out.push('\n');
    }
}

fn registration_text(r: &Option<Registration>, u: &Units, fit_desc: &str) -> String {
    match r {
        None => "base as in the file".into(),
        Some(g) => {
            let p = g.frame.to_pose();
            let l = |v: f64| fixed(u.len_out(v), decimals(true, u));
            let a = |v: f64| fixed(u.ang_out(v), decimals(false, u));
            format!(
                "base registered by least squares on {fit_desc}: correction xyz ({}, {}, {}) {}, \
                 rpy ({}, {}, {}) {}",
                l(p[0]),
                l(p[1]),
                l(p[2]),
                u.length.name(),
                a(p[3]),
                a(p[4]),
                a(p[5]),
                u.angle.name()
            )
        }
    }
}

fn group_title(key: &GroupKey, n: usize, what: &str) -> String {
    match key {
        GroupKey::All => format!("All {n} {what}"),
        GroupKey::Set(s) => format!("{} set: {n} {what}", set_name(*s)),
        GroupKey::Region(l) => format!("Region {l}: {n} {what}"),
    }
}

/// The text report: a header naming robot, log, units and what was fitted, then one table per
/// breakdown laid out like the papers' tables.
pub fn text(e: &Evaluation) -> String {
    match e {
        Evaluation::Points(r) => point_text(r),
        Evaluation::Touches(r) => touch_text(r),
    }
}

fn point_text(r: &PointReport) -> String {
    let u = &r.units;
    let (dl, da) = (decimals(true, u), decimals(false, u));
    let what = r.kind.name();
    let mut out = format!(
        "kincal evaluate: robot '{}', log {} ({} {what}); lengths in {}, angles in {}; \
         error = model - measured\n",
        r.robot,
        r.log,
        r.meta.lines.len(),
        u.length.name(),
        u.angle.name()
    );
    let fit_desc = r.fit.describe();
    for m in &r.models {
        out.push_str(&format!(
            "  {:<11} {}: {}\n",
            m.label,
            m.file,
            registration_text(&m.registration, u, &fit_desc)
        ));
    }
    out.push('\n');
    let per = 4;
    let mut header = vec![format!("({})", u.length.name())];
    for _ in &r.models {
        header.extend(["mean|e|", "rms", "max", "std"].map(String::from));
    }
    let spans: Vec<(String, usize)> = r.models.iter().map(|m| (m.label.clone(), per)).collect();
    let regions: Vec<&super::Group> = r
        .groups
        .iter()
        .filter(|g| matches!(g.key, GroupKey::Region(_)))
        .collect();
    for g in r
        .groups
        .iter()
        .filter(|g| !matches!(g.key, GroupKey::Region(_)))
    {
        let sums: Vec<PointSummary> = r.models.iter().map(|m| m.summary(&g.rows, u)).collect();
        let mut rows = Vec::new();
        let axis = |name: &str, f: &dyn Fn(&PointSummary) -> AxisStats| {
            let mut row = vec![name.to_string()];
            for s in &sums {
                let a = f(s);
                row.extend([a.mae, a.rms, a.max, a.std].map(|v| cell(v, dl)));
            }
            row
        };
        rows.push(axis("x", &|s| s.x));
        rows.push(axis("y", &|s| s.y));
        rows.push(axis("z", &|s| s.z));
        let mut row = vec!["3D length".to_string()];
        for s in &sums {
            row.extend([s.d3.mean, s.d3.rms, s.d3.max, s.d3.std].map(|v| cell(v, dl)));
        }
        rows.push(row);
        let mut row = vec!["xyz pooled".to_string()];
        for s in &sums {
            row.extend([
                cell(s.pooled.mae, dl),
                cell(s.pooled.rms, dl),
                String::new(),
                String::new(),
            ]);
        }
        rows.push(row);
        if sums[0].orientation.is_some() {
            let mut row = vec![format!("angle ({})", u.angle.name())];
            for s in &sums {
                let o = s.orientation.expect("pose log");
                row.extend([o.mean, o.rms, o.max, o.std].map(|v| cell(v, da)));
            }
            rows.push(row);
        }
        TextTable {
            title: group_title(&g.key, g.rows.len(), what),
            spans: spans.clone(),
            header: header.clone(),
            rows,
        }
        .render(&mut out);
    }
    if !regions.is_empty() {
        // Motta et al. Fig. 10: mean and sigma of the error length per calibration region.
        let mut header = vec!["region".to_string(), "count".to_string()];
        for _ in &r.models {
            header.extend(["mean", "std", "max"].map(String::from));
        }
        let mut spans = vec![(String::new(), 1)];
        spans.extend(r.models.iter().map(|m| (m.label.clone(), 3)));
        let rows = regions
            .iter()
            .map(|g| {
                let GroupKey::Region(l) = &g.key else {
                    unreachable!()
                };
                let mut row = vec![l.clone(), g.rows.len().to_string()];
                for m in &r.models {
                    let s = m.summary(&g.rows, u).d3;
                    row.extend([s.mean, s.std, s.max].map(|v| cell(v, dl)));
                }
                row
            })
            .collect();
        TextTable {
            title: format!(
                "3D error length by region ({}; Motta et al. eq. 8)",
                u.length.name()
            ),
            spans,
            header,
            rows,
        }
        .render(&mut out);
    }
    out.push_str(
        "mean|e| is the mean absolute error (for the 3D length, its mean), rms the root mean \
         square, max the largest absolute value, std the standard deviation about the mean; \
         xyz pooled averages the three axes as Khanesar et al. Table 4's \"3D\" rows.\n",
    );
    out
}

fn fitted_text(f: Fitted) -> &'static str {
    match f {
        Fitted::None => "from the plane file",
        Fitted::Offset => "offset fitted",
        Fitted::Normal => "normal fitted",
        Fitted::Both => "plane fitted",
    }
}

fn touch_text(r: &TouchReport) -> String {
    let u = &r.units;
    let dl = decimals(true, u);
    let mut out = format!(
        "kincal evaluate: robot '{}', log {} ({} touches), planes {}; lengths in {}; \
         deviation = n . p - offset\n",
        r.robot,
        r.log,
        r.plane_of.len(),
        r.planes.source,
        u.length.name()
    );
    for m in &r.models {
        out.push_str(&format!("  {:<11} {}\n", m.label, m.file));
        for (p, pu) in m.planes.iter().enumerate() {
            let Some(pu) = pu else { continue };
            out.push_str(&format!(
                "    plane {}: n = ({:.6}, {:.6}, {:.6}), offset {} {} ({}{}{})\n",
                r.planes.planes[p].label,
                pu.normal.x,
                pu.normal.y,
                pu.normal.z,
                cell(u.len_out(pu.offset), dl),
                u.length.name(),
                fitted_text(pu.fitted),
                if pu.fitted == Fitted::None {
                    String::new()
                } else {
                    format!(
                        " on {} {}touches",
                        pu.fit_rows,
                        if r.fit.train_only { "train " } else { "" }
                    )
                },
                match pu.distance_to {
                    Some(o) => format!(
                        "; parallel to plane {} at the plane file's distance",
                        r.planes.planes[o].label
                    ),
                    None => String::new(),
                }
            ));
        }
    }
    out.push('\n');
    // Zhong and Lewis Tables 3, 5, 7: rows avg./stdev./max., a column per plane, per model.
    let planes_with_rows: Vec<usize> = (0..r.planes.len())
        .filter(|&p| r.plane_of.contains(&p))
        .collect();
    for g in &r.groups {
        let sums: Vec<Vec<(usize, PlaneSummary)>> = r
            .models
            .iter()
            .map(|m| m.summary(&g.rows, &r.plane_of, u))
            .collect();
        let present: Vec<usize> = planes_with_rows
            .iter()
            .copied()
            .filter(|p| sums[0].iter().any(|(q, _)| q == p))
            .collect();
        let mut header = vec![format!("({})", u.length.name())];
        for _ in &r.models {
            header.extend(
                present
                    .iter()
                    .map(|&p| format!("d{}", r.planes.planes[p].label)),
            );
        }
        let spans = r
            .models
            .iter()
            .map(|m| (m.label.clone(), present.len()))
            .collect();
        let stat_row = |name: &str, f: &dyn Fn(&PlaneSummary) -> String| {
            let mut row = vec![name.to_string()];
            for s in &sums {
                for p in &present {
                    let ps = &s.iter().find(|(q, _)| q == p).expect("present").1;
                    row.push(f(ps));
                }
            }
            row
        };
        let rows = vec![
            stat_row("count", &|s| s.count.to_string()),
            stat_row("avg.", &|s| cell(s.stats.mean, dl)),
            stat_row("stdev.", &|s| cell(s.stats.std, dl)),
            stat_row("max.", &|s| cell(s.stats.max, dl)),
            stat_row("avg. |d|", &|s| cell(s.stats.mae, dl)),
            stat_row("rms", &|s| cell(s.stats.rms, dl)),
        ];
        TextTable {
            title: group_title(&g.key, g.rows.len(), "touches"),
            spans,
            header,
            rows,
        }
        .render(&mut out);
    }
    out.push_str(
        "avg. and stdev. are the mean and standard deviation of the signed deviation from the \
         plane, max. its largest absolute value (Zhong and Lewis Tables 3, 5, 7).\n",
    );
    out
}

// ---------------------------------------------------------------------------------------------
// Residuals CSV

fn meta_header(meta: &LogMeta) -> Vec<String> {
    let mut h = vec!["row".to_string(), "line".to_string()];
    if meta.ids.is_some() {
        h.push("id".into());
    }
    if meta.sets.is_some() {
        h.push("set".into());
    }
    if meta.regions.is_some() {
        h.push("region".into());
    }
    h
}

fn meta_fields(meta: &LogMeta, i: usize) -> Vec<String> {
    let mut f = vec![(i + 1).to_string(), meta.lines[i].to_string()];
    if let Some(v) = &meta.ids {
        f.push(v[i].to_string());
    }
    if let Some(v) = &meta.sets {
        f.push(set_name(v[i]).into());
    }
    if let Some(v) = &meta.regions {
        f.push(v[i].clone());
    }
    f
}

/// The error of every row as CSV: `row, line` (and `id, set, region` where the log has them),
/// then per model `<model>_ex, _ey, _ez, _e` (position error components and length) and for
/// poses `_angle`; for touch logs `plane` and per model `<model>_dev`. File units.
pub fn residuals_csv(e: &Evaluation) -> Result<String> {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    let err = |e: csv::Error| Error::Failed(format!("writing CSV: {e}"));
    match e {
        Evaluation::Points(r) => {
            let u = &r.units;
            let mut h = meta_header(&r.meta);
            for m in &r.models {
                for s in ["ex", "ey", "ez", "e"] {
                    h.push(format!("{}_{s}", m.label));
                }
                if m.angle.is_some() {
                    h.push(format!("{}_angle", m.label));
                }
            }
            w.write_record(&h).map_err(err)?;
            for i in 0..r.meta.lines.len() {
                let mut f = meta_fields(&r.meta, i);
                for m in &r.models {
                    let d = m.dp[i];
                    for v in [d.x, d.y, d.z, d.norm()] {
                        f.push(fmt_num(u.len_out(v)));
                    }
                    if let Some(a) = &m.angle {
                        f.push(fmt_num(u.ang_out(a[i])));
                    }
                }
                w.write_record(&f).map_err(err)?;
            }
        }
        Evaluation::Touches(r) => {
            let u = &r.units;
            let mut h = meta_header(&r.meta);
            h.push("plane".into());
            for m in &r.models {
                h.push(format!("{}_dev", m.label));
            }
            w.write_record(&h).map_err(err)?;
            for i in 0..r.meta.lines.len() {
                let mut f = meta_fields(&r.meta, i);
                f.push(r.planes.planes[r.plane_of[i]].label.clone());
                for m in &r.models {
                    f.push(fmt_num(u.len_out(m.dev[i])));
                }
                w.write_record(&f).map_err(err)?;
            }
        }
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::Failed(format!("writing CSV: {e}")))?;
    Ok(String::from_utf8(bytes).expect("utf-8"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_keep_small_values_visible() {
        assert_eq!(cell(1.23456, 4), "1.2346");
        assert_eq!(cell(0.0, 4), "0.0000");
        assert_eq!(cell(0.00001234, 4), "1.23e-5");
        assert_eq!(cell(0.0012, 4), "0.0012");
        assert_eq!(fixed(-0.00001, 4), "0.0000");
        assert_eq!(fixed(-0.5, 4), "-0.5000");
    }
}
