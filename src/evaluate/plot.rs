//! `evaluate --plot FILE.svg|FILE.png`: the error of every row before and after calibration (the
//! papers' per-point figures: Khanesar et al. Figs. 13-15, Zhong and Lewis Fig. 4, Motta et al.
//! Fig. 10) and a histogram of the error lengths per model, drawn with plotters.
//!
//! The figure opens with a header naming the robot and the log, and one line per model with its
//! colour, mean and largest error (and the id of the worst row): this is the legend, kept outside
//! every plot area so that it never hides a point. The x axis of the per-row charts is the log's
//! `id` column where every id is a number and they increase, else the row number (from 1). PNG
//! text is drawn with the DejaVu Sans font embedded in the binary (`assets/fonts/`, with its
//! licence).

use super::{Evaluation, PointReport};
use crate::error::{Error, Result};
use crate::evaluate::touches::TouchReport;
use crate::measure::logs::LogMeta;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The font PNG text is drawn with (DejaVu Sans 2.37, Bitstream Vera licence:
/// `assets/fonts/LICENSE`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Register [`FONT`] as plotters' `sans-serif` once: plotters measures (and for bitmaps draws)
/// all text with it.
fn register_font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::Failed(
            "internal: the embedded plot font does not load".into(),
        ))
    }
}

/// The file formats `--plot` writes, chosen by the file's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `.svg`: scalable vector graphics (text stays text).
    Svg,
    /// `.png`: a bitmap.
    Png,
}

impl Format {
    /// The format of `path` from its extension (case-insensitive); anything but `.svg` or
    /// `.png` is a usage error (exit 2) naming the file and the accepted extensions. `-`
    /// (standard output) is SVG.
    pub fn of(path: &Path) -> Result<Format> {
        if path.as_os_str() == "-" {
            return Ok(Format::Svg);
        }
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("svg") => Ok(Format::Svg),
            Some("png") => Ok(Format::Png),
            _ => Err(Error::Usage(format!(
                "--plot {}: the format follows the extension, and only .svg and .png are \
                 written; name the file FILE.svg or FILE.png",
                path.display()
            ))),
        }
    }
}

/// Series colours: the nominal model (before) in red, the calibrated one (after) in blue.
const COLOURS: [RGBColor; 2] = [RGBColor(200, 40, 30), RGBColor(20, 90, 200)];

/// The legend text of a model's series.
pub fn legend_label(label: &str) -> String {
    match label {
        "nominal" => "nominal (before calibration)".into(),
        "calibrated" => "calibrated (after calibration)".into(),
        l => l.into(),
    }
}

type Area<DB> = DrawingArea<DB, Shift>;

fn plot_err<E: std::fmt::Debug>(e: E) -> Error {
    Error::Failed(format!("drawing the plot: {e:?}"))
}

/// Refuse values no axis can span (an error that overflowed to infinity, or near it): the
/// axis-tick computation would not finish.
fn drawable<'a>(vals: impl IntoIterator<Item = &'a f64>, title: &str) -> Result<()> {
    match vals.into_iter().find(|v| v.is_nan() || v.abs() > 1e300) {
        Some(v) => Err(Error::BadData(format!(
            "--plot: '{title}' has the value {v}, which no axis can show (an input value so large that the error overflowed); check the log for such a row"
        ))),
        None => Ok(()),
    }
}

/// A range that always has some extent.
fn span(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = (lo.min(0.0), hi.max(0.0));
    let pad = (hi - lo) * 0.05;
    if pad > 0.0 {
        (lo - if lo < 0.0 { pad } else { 0.0 }, hi + pad)
    } else {
        (-1.0, 1.0)
    }
}

/// Most vertices a per-row series gets; longer logs are drawn as their envelope.
pub const MAX_VERTICES: usize = 4000;

/// The `(row, value)` vertices of a per-row series (rows 1-based). Up to [`MAX_VERTICES`] rows
/// every row is a vertex; beyond, the rows are cut into `MAX_VERTICES / 2` equal runs and each
/// run contributes its smallest and its largest value, in row order, so that every peak stays
/// visible while the file stays small.
pub fn envelope(vals: &[f64]) -> Vec<(f64, f64)> {
    let n = vals.len();
    if n <= MAX_VERTICES {
        return vals
            .iter()
            .enumerate()
            .map(|(i, &v)| ((i + 1) as f64, v))
            .collect();
    }
    let runs = MAX_VERTICES / 2;
    let mut out = Vec::with_capacity(MAX_VERTICES);
    for r in 0..runs {
        let (a, b) = (r * n / runs, (r + 1) * n / runs);
        let (mut lo, mut hi) = (a, a);
        for i in a..b {
            if vals[i] < vals[lo] {
                lo = i;
            }
            if vals[i] > vals[hi] {
                hi = i;
            }
        }
        for i in if lo <= hi { [lo, hi] } else { [hi, lo] } {
            out.push(((i + 1) as f64, vals[i]));
        }
    }
    out
}

/// Tick labels for an axis spanning `span`: fixed decimals fine enough that ticks about a tenth
/// of the span apart read differently (plotters' default cuts at five decimals, so millimetre
/// errors in metres all read 0.00001), no minus sign on zero.
fn tick_label(span: f64) -> impl Fn(&f64) -> String {
    let step = (span / 10.0).abs().max(1e-300);
    let dec = (-step.log10().floor()).clamp(0.0, 15.0) as usize + 1;
    move |v: &f64| {
        let s = format!("{v:.dec$}");
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }
}

/// A titled chart with f64 axes over `x` and `y`, room for tick labels on both.
fn xy_chart<'a, DB: DrawingBackend>(
    area: &'a Area<DB>,
    title: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
) -> Result<
    ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
> {
    ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .margin_right(24)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(plot_err)
}

/// The x value of every row: the log's ids where all are numbers and increase (with the axis
/// title `id`), else the row numbers from 1 (`row of the log`).
pub fn x_values(meta: &LogMeta) -> (Vec<f64>, &'static str) {
    let n = meta.lines.len();
    if let Some(ids) = &meta.ids {
        let v: Option<Vec<f64>> = ids
            .iter()
            .map(|s| s.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect();
        if let Some(v) = v {
            if v.windows(2).all(|w| w[0] < w[1]) {
                return (v, "id");
            }
        }
    }
    ((1..=n).map(|i| i as f64).collect(), "row of the log")
}

/// One line chart of per-row values for every model, at `xs` (one per row).
fn per_row<DB: DrawingBackend>(
    area: &Area<DB>,
    title: &str,
    (xs, x_desc): (&[f64], &str),
    y_desc: &str,
    series: &[(String, Vec<f64>)],
) -> Result<()> {
    drawable(series.iter().flat_map(|s| s.1.iter()), title)?;
    let n = series[0].1.len();
    let lo = series
        .iter()
        .flat_map(|s| s.1.iter())
        .fold(f64::INFINITY, |a, &b| a.min(b));
    let hi = series
        .iter()
        .flat_map(|s| s.1.iter())
        .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
    let (y0, y1) = span(lo, hi);
    let (x0, x1) = (xs[0], xs[n - 1]);
    let pad = ((x1 - x0) * 0.02).max(if n == 1 { 1.0 } else { 0.0 });
    let (x0, x1) = (x0 - pad, x1 + pad);
    let mut chart = xy_chart(area, title, x0..x1, y0..y1)?;
    let x_label = tick_label(x1 - x0);
    let integral = xs.iter().all(|v| v.fract() == 0.0);
    chart
        .configure_mesh()
        .x_label_formatter(&|v| {
            if integral {
                format!("{v:.0}")
            } else {
                x_label(v)
            }
        })
        .y_label_formatter(&tick_label(y1 - y0))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(plot_err)?;
    for (k, (_, vals)) in series.iter().enumerate() {
        let c = COLOURS[k % 2];
        let at = envelope(vals)
            .into_iter()
            .map(|(row, v)| (xs[row as usize - 1], v));
        chart
            .draw_series(LineSeries::new(at, c.stroke_width(1)))
            .map_err(plot_err)?;
        if n <= 200 {
            // Few rows: mark each one.
            chart
                .draw_series(
                    vals.iter()
                        .zip(xs)
                        .map(|(&v, &x)| Circle::new((x, v), 3, c.filled())),
                )
                .map_err(plot_err)?;
        }
    }
    Ok(())
}

/// A histogram of one model's error lengths, 30 bins from 0 to its largest value.
fn histogram<DB: DrawingBackend>(
    area: &Area<DB>,
    title: &str,
    x_desc: &str,
    k: usize,
    label: &str,
    vals: &[f64],
) -> Result<()> {
    drawable(vals, title)?;
    const BINS: usize = 30;
    let max = vals.iter().fold(0.0f64, |a, &b| a.max(b));
    let width = if max > 0.0 {
        max / BINS as f64
    } else {
        1.0 / BINS as f64
    };
    let mut counts = [0usize; BINS];
    for &v in vals {
        let b = ((v / width) as usize).min(BINS - 1);
        counts[b] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(1).max(1) as f64 * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(8)
        .margin_right(24)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..width * BINS as f64, 0f64..top)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .y_label_formatter(&|v| {
            if v.fract() == 0.0 {
                format!("{v:.0}")
            } else {
                String::new()
            }
        })
        .x_label_formatter(&tick_label(width * BINS as f64))
        .x_desc(x_desc)
        .y_desc("rows")
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(plot_err)?;
    let c = COLOURS[k % 2];
    let _ = label;
    chart
        .draw_series(counts.iter().enumerate().map(|(b, &n)| {
            Rectangle::new(
                [(b as f64 * width, 0.0), ((b + 1) as f64 * width, n as f64)],
                c.mix(0.6).filled(),
            )
        }))
        .map_err(plot_err)?;
    Ok(())
}

/// One model's line of the figure's key: its colour, name and summary.
pub struct KeyLine {
    /// Which colour (0 nominal, 1 calibrated).
    pub colour: usize,
    /// The text after the colour sample.
    pub text: String,
}

/// The key: one line per model series, its legend label and [`summary_text`].
fn key_lines(
    series: &[(String, Vec<f64>)],
    unit: (&str, usize),
    meta: &LogMeta,
    what: &str,
) -> Vec<KeyLine> {
    series
        .iter()
        .enumerate()
        .map(|(k, (label, v))| KeyLine {
            colour: k,
            text: format!(
                "{}: {}",
                legend_label(label),
                summary_text(v, unit, meta, what)
            ),
        })
        .collect()
}

/// Height of the header: a title line and one key line per model.
fn header_height(lines: usize) -> u32 {
    40 + 24 * lines as u32
}

/// The figure's header: `title`, then the key, outside every plot area.
fn draw_header<DB: DrawingBackend>(area: &Area<DB>, title: &str, key: &[KeyLine]) -> Result<()> {
    area.draw(&Text::new(
        title.to_string(),
        (16, 12),
        ("sans-serif", 20).into_font().color(&BLACK),
    ))
    .map_err(plot_err)?;
    for (i, k) in key.iter().enumerate() {
        let y = 44 + 24 * i as i32;
        let c = COLOURS[k.colour % 2];
        area.draw(&PathElement::new(
            vec![(20, y + 8), (50, y + 8)],
            c.stroke_width(3),
        ))
        .map_err(plot_err)?;
        area.draw(&Circle::new((35, y + 8), 4, c.filled()))
            .map_err(plot_err)?;
        area.draw(&Text::new(
            k.text.clone(),
            (60, y),
            ("sans-serif", 16).into_font().color(&BLACK),
        ))
        .map_err(plot_err)?;
    }
    Ok(())
}

/// "3D error mean 2.5621 mm, max 3.3808 mm (id 18)" for a model's values (absolute values for
/// max), with the text report's decimals `dec`.
fn summary_text(vals: &[f64], (unit, dec): (&str, usize), meta: &LogMeta, what: &str) -> String {
    let n = vals.len().max(1) as f64;
    let mean = vals.iter().sum::<f64>() / n;
    let (mut worst, mut max) = (0, 0.0f64);
    for (i, v) in vals.iter().enumerate() {
        if v.abs() > max {
            (worst, max) = (i, v.abs());
        }
    }
    let at = match &meta.ids {
        Some(ids) => format!("id {}", &ids[worst]),
        None => format!("row {}", worst + 1),
    };
    format!(
        "{what} mean {} {unit}, max {} {unit} ({at})",
        super::report::cell(mean, dec),
        super::report::cell(max, dec)
    )
}

/// The header title of a figure: robot, log (its file name) and row count.
fn figure_title(robot: &str, log: &str, rows: usize, what: &str) -> String {
    let name = Path::new(log)
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or(log);
    format!("Robot '{robot}', log {name}: {rows} {what}")
}

/// Per model its label and the 3D error length of every row, file units.
fn error_lengths(r: &PointReport) -> Vec<(String, Vec<f64>)> {
    r.models
        .iter()
        .map(|m| {
            (
                m.label.clone(),
                m.dp.iter().map(|d| r.units.len_out(d.norm())).collect(),
            )
        })
        .collect()
}

fn draw_points<DB: DrawingBackend>(root: &Area<DB>, r: &PointReport) -> Result<()> {
    let u = &r.units;
    let l = u.length.name();
    let dec = u.decimals(crate::units::Quantity::Length, 4);
    let (head, root) = root.split_vertically(header_height(r.models.len()));
    let (top, rest) = root.split_vertically(330);
    let (mid, bottom) = rest.split_vertically(300);
    let lengths = error_lengths(r);
    let key = key_lines(&lengths, (l, dec), &r.meta, "3D error");
    draw_header(
        &head,
        &figure_title(&r.robot, &r.log, r.meta.lines.len(), r.kind.name()),
        &key,
    )?;
    let (xs, x_desc) = x_values(&r.meta);
    per_row(
        &top,
        &format!(
            "Position error per row ({} {})",
            r.meta.lines.len(),
            r.kind.name()
        ),
        (&xs, x_desc),
        &format!("3D error ({l})"),
        &lengths,
    )?;
    let axes = mid.split_evenly((1, 3));
    for (a, area) in axes.iter().enumerate() {
        let name = ["x", "y", "z"][a];
        let series: Vec<(String, Vec<f64>)> = r
            .models
            .iter()
            .map(|m| {
                (
                    m.label.clone(),
                    m.dp.iter().map(|d| u.len_out(d[a])).collect(),
                )
            })
            .collect();
        per_row(
            area,
            &format!("{name} error (model - measured)"),
            (&xs, x_desc),
            &format!("{name} error ({l})"),
            &series,
        )?;
    }
    let hists = bottom.split_evenly((1, r.models.len()));
    for (k, (m, area)) in r.models.iter().zip(&hists).enumerate() {
        histogram(
            area,
            &format!("Histogram of 3D error, {}", m.label),
            &format!("3D error ({l})"),
            k,
            &m.label,
            &lengths[k].1,
        )?;
    }
    Ok(())
}

fn draw_touches<DB: DrawingBackend>(root: &Area<DB>, r: &TouchReport) -> Result<()> {
    let l = r.units.length.name();
    let dec = r.units.decimals(crate::units::Quantity::Length, 4);
    let (head, root) = root.split_vertically(header_height(r.models.len()));
    let (top, bottom) = root.split_vertically(480);
    let series: Vec<(String, Vec<f64>)> = r
        .models
        .iter()
        .map(|m| {
            (
                m.label.clone(),
                m.dev.iter().map(|&d| r.units.len_out(d)).collect(),
            )
        })
        .collect();
    let key = key_lines(&series, (l, dec), &r.meta, "deviation");
    draw_header(
        &head,
        &figure_title(&r.robot, &r.log, r.plane_of.len(), "touches"),
        &key,
    )?;
    let (xs, x_desc) = x_values(&r.meta);
    per_row(
        &top,
        &format!(
            "Deviation from the plane per touch ({} touches on {})",
            r.plane_of.len(),
            r.planes
                .planes
                .iter()
                .enumerate()
                .filter(|(p, _)| r.plane_of.contains(p))
                .map(|(_, d)| d.label.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        (&xs, x_desc),
        &format!("deviation ({l})"),
        &series,
    )?;
    let hists = bottom.split_evenly((1, r.models.len()));
    for (k, (s, area)) in series.iter().zip(&hists).enumerate() {
        let abs: Vec<f64> = s.1.iter().map(|v| v.abs()).collect();
        histogram(
            area,
            &format!("Histogram of |deviation|, {}", s.0),
            &format!("|deviation| ({l})"),
            k,
            &s.0,
            &abs,
        )?;
    }
    Ok(())
}

/// A scatter chart of every model's per-row values against `xs`.
fn scatter<DB: DrawingBackend>(
    area: &Area<DB>,
    title: &str,
    (xs, x_desc): (&[f64], &str),
    y_desc: &str,
    series: &[(String, Vec<f64>)],
) -> Result<()> {
    let fold = |v: &mut dyn Iterator<Item = f64>| {
        v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        })
    };
    let (x0, x1) = fold(&mut xs.iter().copied());
    let pad = ((x1 - x0) * 0.05).max(1e-9);
    let (x0, x1) = (x0 - pad, x1 + pad);
    let (lo, hi) = fold(&mut series.iter().flat_map(|s| s.1.iter().copied()));
    let (y0, y1) = span(lo, hi);
    let mut chart = xy_chart(area, title, x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_label_formatter(&tick_label(x1 - x0))
        .y_label_formatter(&tick_label(y1 - y0))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(plot_err)?;
    for (k, (_, vals)) in series.iter().enumerate() {
        let c = COLOURS[k % 2];
        chart
            .draw_series(
                xs.iter()
                    .zip(vals)
                    .map(|(&x, &v)| Circle::new((x, v), 3, c.filled())),
            )
            .map_err(plot_err)?;
    }
    Ok(())
}

/// The rows a scatter plot draws: all up to [`MAX_VERTICES`], else that many evenly spaced rows
/// plus each series' largest value, in row order, so the file stays small and the worst point
/// stays visible.
pub fn scatter_rows(series: &[(String, Vec<f64>)]) -> Vec<usize> {
    let n = series.first().map_or(0, |s| s.1.len());
    if n <= MAX_VERTICES {
        return (0..n).collect();
    }
    let mut rows: Vec<usize> = (0..MAX_VERTICES).map(|k| k * n / MAX_VERTICES).collect();
    for (_, v) in series {
        let worst = (0..n).fold(0, |b, i| if v[i] > v[b] { i } else { b });
        rows.push(worst);
    }
    rows.sort_unstable();
    rows.dedup();
    rows
}

/// The 3D error of every row against the reach (distance of the measured point from the robot's
/// base origin) and against the height (its z in the base frame): where in the workspace a model
/// is off. `base_points` are the measured points in the robot's base frame (mm), one per row.
/// Logs longer than [`MAX_VERTICES`] rows are drawn with [`scatter_rows`].
/// Colours as in [`svg`]; the key is the caller's (the HTML report prints it beside).
pub fn reach_height_svg(r: &PointReport, base_points: &[nalgebra::Vector3<f64>]) -> Result<String> {
    register_font()?;
    let u = &r.units;
    let l = u.length.name();
    let all = error_lengths(r);
    let rows = scatter_rows(&all);
    let series: Vec<(String, Vec<f64>)> = all
        .iter()
        .map(|(l, v)| (l.clone(), rows.iter().map(|&i| v[i]).collect()))
        .collect();
    let reach: Vec<f64> = rows
        .iter()
        .map(|&i| u.len_out(base_points[i].norm()))
        .collect();
    let height: Vec<f64> = rows.iter().map(|&i| u.len_out(base_points[i].z)).collect();
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (1200, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let halves = root.split_evenly((1, 2));
        let x_reach = format!("reach: distance from the base origin ({l})");
        let x_height = format!("height: z in the base frame ({l})");
        scatter(
            &halves[0],
            "3D error against reach",
            (&reach, &x_reach),
            &format!("3D error ({l})"),
            &series,
        )?;
        scatter(
            &halves[1],
            "3D error against height",
            (&height, &x_height),
            &format!("3D error ({l})"),
            &series,
        )?;
        root.present().map_err(plot_err)?;
    }
    Ok(text)
}

/// Width and height of the figure.
fn size(e: &Evaluation) -> (u32, u32) {
    match e {
        Evaluation::Points(r) => (1200, 960 + header_height(r.models.len())),
        Evaluation::Touches(r) => (1200, 820 + header_height(r.models.len())),
    }
}

fn draw<DB: DrawingBackend>(root: &Area<DB>, e: &Evaluation) -> Result<()> {
    root.fill(&WHITE).map_err(plot_err)?;
    match e {
        Evaluation::Points(r) => draw_points(root, r)?,
        Evaluation::Touches(r) => draw_touches(root, r)?,
    }
    root.present().map_err(plot_err)
}

/// The SVG text of the plot.
pub fn svg(e: &Evaluation) -> Result<String> {
    register_font()?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size(e)).into_drawing_area();
        draw(&root, e)?;
    }
    Ok(text)
}

/// The plot as PNG bytes (8-bit RGB).
pub fn png(e: &Evaluation) -> Result<Vec<u8>> {
    register_font()?;
    let (w, h) = size(e);
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw(&root, e)?;
    }
    encode_png(&rgb, w, h)
}

/// PNG bytes of an 8-bit RGB image.
pub fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Best);
        let mut wr = enc.write_header().map_err(plot_err)?;
        wr.write_image_data(rgb).map_err(plot_err)?;
    }
    Ok(out)
}

/// The plot in `format`.
pub fn render(e: &Evaluation, format: Format) -> Result<Vec<u8>> {
    match format {
        Format::Svg => svg(e).map(String::into_bytes),
        Format::Png => png(e),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn tick_labels_tell_neighbouring_ticks_apart() {
        for (span, step) in [(3.3e-5, 5e-6), (1.2e-3, 2e-4), (0.03, 0.005), (250.0, 50.0)] {
            let f = super::tick_label(span);
            let labels: Vec<String> = (0..6).map(|k| f(&(k as f64 * step))).collect();
            for w in labels.windows(2) {
                assert_ne!(w[0], w[1], "span {span}: {labels:?}");
            }
        }
        assert!(!super::tick_label(1e-3)(&-1e-12).starts_with('-'));
    }

    use super::*;

    #[test]
    fn x_axis_is_the_id_where_ids_are_increasing_numbers() {
        let mut m = LogMeta {
            source: "t".into(),
            lines: vec![2, 3, 4],
            ids: Some(["0", "1", "5"].iter().collect()),
            ..Default::default()
        };
        assert_eq!(x_values(&m), (vec![0.0, 1.0, 5.0], "id"));
        m.ids = Some(["0", "2", "1"].iter().collect());
        assert_eq!(x_values(&m), (vec![1.0, 2.0, 3.0], "row of the log"));
        m.ids = Some(["a", "b", "c"].iter().collect());
        assert_eq!(x_values(&m).1, "row of the log");
        m.ids = None;
        assert_eq!(x_values(&m).0, vec![1.0, 2.0, 3.0]);
        assert_eq!(Format::of(Path::new("a/b.SVG")).unwrap(), Format::Svg);
        assert_eq!(Format::of(Path::new("b.png")).unwrap(), Format::Png);
        assert!(matches!(
            Format::of(Path::new("b.jpg")),
            Err(Error::Usage(_))
        ));
    }

    #[test]
    fn envelope_keeps_every_row_or_every_peak() {
        let short: Vec<f64> = (0..10).map(|i| i as f64).collect();
        assert_eq!(envelope(&short).len(), 10);
        assert_eq!(envelope(&short)[3], (4.0, 3.0));
        let n = 100_000;
        let mut long: Vec<f64> = (0..n).map(|i| ((i as f64) * 0.01).sin()).collect();
        long[54_321] = 7.0;
        long[99_999] = -3.0;
        let e = envelope(&long);
        assert!(e.len() <= MAX_VERTICES);
        assert!(e.contains(&(54_322.0, 7.0)) && e.contains(&(100_000.0, -3.0)));
        assert!(e.windows(2).all(|w| w[0].0 <= w[1].0));
        let mut big: Vec<f64> = vec![0.0; 10_000];
        big[7_777] = 1.0;
        let rows = scatter_rows(&[("a".into(), big)]);
        assert!(rows.len() <= MAX_VERTICES + 1 && rows.contains(&7_777));
        assert!(rows.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(
            scatter_rows(&[("a".into(), vec![1.0; 5])]),
            vec![0, 1, 2, 3, 4]
        );
    }
}
