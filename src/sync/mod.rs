//! Synchronising a joint stream with a tracker stream and keeping the near-static samples
//! (Khanesar et al., section 4.1: a UR5 streaming joints at 125 Hz, a Leica AT960 streaming points
//! at 10 Hz on its own clock, and only samples with the tool slower than 2 mm/s used).
//!
//! The steps, each decided in `docs/sync.md`:
//!
//! 1. **Clock offset.** `offset` is what the tracker clock reads minus what the joint clock reads
//!    at the same instant, so tracker sample `k` was taken at joint time `t_k - offset`. Unless it
//!    is given, it is estimated by matching speed profiles: the tracker's speed from central
//!    differences of its points, against the same central difference of the nominal FK tool point
//!    interpolated in the joint stream at the shifted times. Speeds do not depend on the unknown
//!    robot-to-tracker transform, and using the same difference operator on both sides makes the
//!    match unbiased. A grid over `[-search, search]` finds the basin, a fine grid and a parabola
//!    refine it to a fraction of a millisecond.
//! 2. **Resampling.** Joint readings are interpolated linearly at each tracker sample's joint time.
//! 3. **Static samples.** The nominal tool speed is computed at every joint sample (central
//!    differences of nominal FK). A dwell is a run of consecutive joint samples below
//!    `max_speed`, lasting at least `min_dwell`; a tracker sample is kept when both joint samples
//!    around it belong to the same dwell.
//! 4. **Averaging** (optional): one point per dwell, the mean of its kept samples.
//!
//! Without a robot file ([`Motion::Joints`]) there is no nominal tool speed. Static then means
//! the joints still (their joint-space speed over +-20 ms below a threshold set by the stream
//! itself) and the tracker point slower than `max_speed`; the offset comes from
//! [`estimate_offset_by_motion`]: a correlation of the two speeds finds the basin, a match of
//! when each stream moves narrows it, and the edges of the moves, timed on both clocks by
//! `edge_offset`, give it to a fraction of a millisecond.

use crate::error::{Error, Location, Result};
use crate::io::{self, csvlog::joint_names, Input, LogFormat, TableSpec};
use crate::kinematics::{Chain, Compiled};
use crate::robot::Robot;
use crate::units::Units;
use nalgebra::Vector3;

/// A joint stream: time stamps (s, joint clock) and joint readings (file units).
#[derive(Debug, Clone, Default)]
pub struct JointStream {
    /// Name of the input, for messages.
    pub source: String,
    /// Time stamps, strictly increasing.
    pub t: Vec<f64>,
    /// Joints per sample.
    pub dof: usize,
    /// Joint readings in file units, `dof` per sample.
    pub q: Vec<f64>,
    /// File line of each sample.
    pub lines: Vec<u64>,
}

impl JointStream {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
    /// Joints of sample `i` (file units).
    pub fn joints(&self, i: usize) -> &[f64] {
        &self.q[i * self.dof..(i + 1) * self.dof]
    }
}

/// A tracker stream: time stamps (s, tracker clock) and points (file units).
#[derive(Debug, Clone, Default)]
pub struct TrackerStream {
    /// Name of the input, for messages.
    pub source: String,
    /// Time stamps, strictly increasing.
    pub t: Vec<f64>,
    /// Measured points in file units.
    pub p: Vec<Vector3<f64>>,
    /// File line of each sample.
    pub lines: Vec<u64>,
}

/// Settings of [`synchronise`]. Speeds are in mm/s, times in seconds.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncOptions {
    /// Highest nominal tool speed of a static sample (mm/s).
    pub max_speed: f64,
    /// Shortest run below `max_speed` that counts as a dwell (s).
    pub min_dwell: f64,
    /// Longest gap allowed between consecutive tracker samples inside the joint stream's time
    /// range (s); `None` means `min_dwell`.
    pub max_gap: Option<f64>,
    /// The clock offset (tracker minus joint clock, s) when known; estimated otherwise.
    pub offset: Option<f64>,
    /// Largest offset magnitude the estimate considers (s).
    pub search: f64,
    /// Write one averaged point per dwell instead of every static sample.
    pub average: bool,
}

impl Default for SyncOptions {
    fn default() -> Self {
        SyncOptions {
            max_speed: 2.0,
            min_dwell: 0.3,
            max_gap: None,
            offset: None,
            search: 10.0,
            average: false,
        }
    }
}

/// What tells [`synchronise`] when the robot moves.
#[derive(Debug, Clone, Copy)]
pub enum Motion<'a> {
    /// The nominal tool speed from the robot's forward kinematics (Khanesar et al.'s criterion):
    /// static means the nominal tool is slower than `max_speed`.
    Nominal(&'a Robot),
    /// Without a robot file: the joints' own speed. Static means the joints are still (the
    /// joint-space speed over +-20 ms below [`JOINT_STILL`] of the stream's typical moving speed,
    /// or above the readings' noise) and the tracker point slower than `max_speed`; the offset is
    /// found by matching when each stream moves.
    Joints,
}

/// Fraction of the joint stream's typical moving speed (its 95th percentile) below which the
/// joints count as still, when there is no robot file.
pub const JOINT_STILL: f64 = 0.002;

/// What the offset estimate matched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatchKind {
    /// Tracker speed against the nominal tool speed (mm/s).
    ToolSpeed,
    /// When the tracker moves against when the joints move: both speeds as a moving fraction in
    /// [0, 1] (saturating at `max_speed` and at the joints' stillness threshold).
    MotionProfile,
}

/// How the clock offset was found.
#[derive(Debug, Clone, PartialEq)]
pub struct OffsetEstimate {
    /// The offset (tracker minus joint clock, s).
    pub offset: f64,
    /// Tracker speed samples the match used.
    pub samples: usize,
    /// What was matched.
    pub kind: MatchKind,
    /// For [`MatchKind::MotionProfile`]: the number of move edges timed on both clocks whose
    /// median gave the offset (0 when the profile match alone did).
    pub edges: usize,
    /// RMS difference at the offset: of tracker and nominal speeds (mm/s) for
    /// [`MatchKind::ToolSpeed`], of the moving fractions for [`MatchKind::MotionProfile`].
    pub rms: f64,
    /// The best offset at least 0.5 s away from the estimate, and how many times worse it
    /// matches (the ratio of the basin-finding match's RMS there to its RMS at the estimate), if
    /// any: a second minimum nearly as good means the match is ambiguous.
    pub runner_up: Option<(f64, f64)>,
}

/// One output point.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncPoint {
    /// Joints at the tracker sample's time (file units).
    pub q: Vec<f64>,
    /// Tracker point (file units).
    pub p: Vector3<f64>,
    /// Tracker time stamp (tracker clock; mean over the dwell when averaged).
    pub t: f64,
    /// 1-based dwell number.
    pub dwell: usize,
    /// 1-based sample number within its dwell (0 for an averaged point).
    pub sample: usize,
    /// Samples averaged into this point (1 unless averaging).
    pub count: usize,
}

impl SyncPoint {
    /// The `id` written to the log: `d<dwell>-<sample>`, or `d<dwell>` for an averaged point.
    pub fn id(&self) -> String {
        if self.sample == 0 {
            format!("d{}", self.dwell)
        } else {
            format!("d{}-{}", self.dwell, self.sample)
        }
    }
}

/// Why tracker samples were not kept, counted.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Dropped {
    /// Outside the joint stream's time range (after the offset).
    pub outside: usize,
    /// Between two joint samples further apart than the joint gap limit.
    pub joint_gap: usize,
    /// The nominal tool was moving (speed at or above the threshold).
    pub moving: usize,
    /// Below the threshold, but in a run shorter than the minimum dwell.
    pub short_dwell: usize,
}

impl Dropped {
    /// Total dropped.
    pub fn total(&self) -> usize {
        self.outside + self.joint_gap + self.moving + self.short_dwell
    }
}

/// The outcome of [`synchronise`].
#[derive(Debug, Clone)]
pub struct SyncResult {
    /// The offset used (tracker minus joint clock, s).
    pub offset: f64,
    /// How it was estimated, when it was not given.
    pub estimate: Option<OffsetEstimate>,
    /// The points of the log, in time order.
    pub points: Vec<SyncPoint>,
    /// Tracker samples kept (before averaging).
    pub kept: usize,
    /// Dwells with at least one kept sample.
    pub dwells: usize,
    /// Why the other samples were dropped.
    pub dropped: Dropped,
    /// Tracker samples read.
    pub tracker_samples: usize,
    /// Joint samples read.
    pub joint_samples: usize,
    /// Largest speed of the tracker point (one-sided differences, the smaller of the two) over
    /// the kept samples (mm/s): far above the threshold means the offset or the data are wrong.
    pub max_tracker_speed: f64,
}

/// Most joint columns a stream read without a robot file may have.
const MAX_JOINTS: usize = 64;

/// Read a joint stream (`t`, `q1..qN` in the robot's units unless `format` says otherwise) and
/// check its time stamps. Without a robot file the joint count is what the header holds and unit
/// overrides convert to mm and deg.
pub fn read_joint_stream(
    input: &Input,
    robot: Option<&Robot>,
    format: &LogFormat,
) -> Result<JointStream> {
    let spec = match robot {
        Some(r) => {
            let mut cols = vec!["t".to_string()];
            cols.extend(joint_names(r.dof()));
            TableSpec::required(&cols).with_format(format, r)
        }
        None => TableSpec::required(&["t"])
            .optional(&joint_names(MAX_JOINTS))
            .with_format_units(format, Units::default(), MAX_JOINTS),
    };
    let table = io::read_table(input, &spec)?;
    let found = table.joint_columns();
    let dof = match robot {
        Some(r) if found != r.dof() => {
            return Err(Error::JointCount {
                file: table.source.clone(),
                robot: r.name.clone(),
                expected: r.dof(),
                found,
            })
        }
        Some(r) => r.dof(),
        None if found == 0 => {
            return Err(Error::input(
                Location::line(&table.source, 1),
                "the joint stream has no joint columns q1, q2, ...: name them so, or map them with --joints-format",
            ))
        }
        None => found,
    };
    let t = table.col("t").to_vec();
    check_times(&t, &table.lines, &table.source, "joint")?;
    let qcols: Vec<&[f64]> = joint_names(dof).iter().map(|c| table.col(c)).collect();
    let mut q = Vec::with_capacity(t.len() * dof);
    for i in 0..t.len() {
        q.extend(qcols.iter().map(|c| c[i]));
    }
    Ok(JointStream {
        source: table.source.clone(),
        t,
        dof,
        q,
        lines: table.lines.clone(),
    })
}

/// Read a tracker stream (`t`, `x`, `y`, `z`, in the robot file's length unit, or mm without
/// one, unless `format` says otherwise) and check its time stamps.
pub fn read_tracker_stream(
    input: &Input,
    robot: Option<&Robot>,
    format: &LogFormat,
) -> Result<TrackerStream> {
    let spec = TableSpec::required(&["t", "x", "y", "z"]);
    let spec = match robot {
        Some(r) => spec.with_format(format, r),
        None => spec.with_format_units(format, Units::default(), 0),
    };
    let table = io::read_table(input, &spec)?;
    let t = table.col("t").to_vec();
    check_times(&t, &table.lines, &table.source, "tracker")?;
    let (x, y, z) = (table.col("x"), table.col("y"), table.col("z"));
    Ok(TrackerStream {
        source: table.source.clone(),
        p: (0..t.len())
            .map(|i| Vector3::new(x[i], y[i], z[i]))
            .collect(),
        t,
        lines: table.lines.clone(),
    })
}

fn check_times(t: &[f64], lines: &[u64], source: &str, what: &str) -> Result<()> {
    if t.len() < 3 {
        return Err(Error::input(
            Location::file(source),
            format!(
                "the {what} stream has {} samples; at least 3 are needed",
                t.len()
            ),
        ));
    }
    for i in 1..t.len() {
        if t[i] <= t[i - 1] {
            let how = if t[i] < t[i - 1] {
                "goes backwards"
            } else {
                "repeats"
            };
            return Err(Error::input(
                Location::at(source, lines[i], "t"),
                format!(
                    "time {how}: t = {} after t = {} on line {}; a {what} stream must be in strictly increasing time order",
                    t[i],
                    t[i - 1],
                    lines[i - 1]
                ),
            ));
        }
    }
    Ok(())
}

/// Nominal FK tool points (mm) of every joint sample, on all cores in fixed chunks of samples,
/// each through a [`Compiled`] chain ([`Chain::fk`]'s numbers; the sign of an exact zero, where
/// they differ, is lost in the differences and norms that use these points).
pub fn nominal_points(robot: &Robot, chain: &Chain, joints: &JointStream) -> Vec<Vector3<f64>> {
    crate::parallel::map_chunks(joints.len(), |r| {
        let mut fk = Compiled::new(chain, &[]);
        r.map(|i| fk.fk(&robot.joints_in(joints.joints(i))).p)
            .collect::<Vec<_>>()
    })
    .concat()
}

/// Speed (units per second) at every sample by central differences (one-sided at the ends).
pub fn speeds(t: &[f64], p: &[Vector3<f64>]) -> Vec<f64> {
    let n = t.len();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (p[b] - p[a]).norm() / (t[b] - t[a])
        })
        .collect()
}

/// Speed (units per second) at every sample over a window: the displacement between the samples
/// nearest `t - h` and `t + h` (cut at the stream's ends) over their time apart, `h` the larger
/// of [`JOINT_WINDOW`] and the median step. Wider than adjacent samples, so that the joint
/// readings' noise (a UR encoder's 0.003 deg is over 1 mm/s of tool speed between 125 Hz samples)
/// does not hide the dwells.
pub fn window_speeds(t: &[f64], p: &[Vector3<f64>]) -> Vec<f64> {
    window_speeds_over(t, p, JOINT_WINDOW.max(median_step(t)))
}

/// [`window_speeds`] over the half-width `h` (s).
fn window_speeds_over(t: &[f64], p: &[Vector3<f64>], h: f64) -> Vec<f64> {
    let n = t.len();
    let (mut lo, mut hi) = (0usize, 0usize);
    (0..n)
        .map(|i| {
            while t[lo] < t[i] - h && lo < i {
                lo += 1;
            }
            hi = hi.max(i);
            while hi + 1 < n && t[hi + 1] <= t[i] + h {
                hi += 1;
            }
            let (a, b) = if lo == hi {
                (i.saturating_sub(1), (i + 1).min(n - 1))
            } else {
                (lo, hi)
            };
            (p[b] - p[a]).norm() / (t[b] - t[a])
        })
        .collect()
}

/// The nominal tool speed that decides which joint samples are static: [`window_speeds`], with
/// the window doubled while the slowest 1% of the samples (the dwells, where the speed is the
/// joint readings' noise) are still faster than a tenth of `max_speed`, up to a third of the
/// minimum dwell. Noise-free streams keep the narrow window.
fn static_speeds(t: &[f64], p: &[Vector3<f64>], opts: &SyncOptions) -> Vec<f64> {
    let mut h = JOINT_WINDOW.max(median_step(t));
    loop {
        let v = window_speeds_over(t, p, h);
        let mut sorted = v.clone();
        sorted.sort_by(|a, b| a.total_cmp(b));
        let floor = sorted[sorted.len() / 100];
        if floor < 0.1 * opts.max_speed || 2.0 * h > opts.min_dwell / 3.0 {
            return v;
        }
        h *= 2.0;
    }
}

/// The median of the positive differences of `t`.
fn median_step(t: &[f64]) -> f64 {
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    d.sort_by(|a, b| a.total_cmp(b));
    d[d.len() / 2]
}

/// Piecewise-linear interpolation of points `p` sampled at increasing `t`, queried at increasing
/// times through a moving cursor.
struct Cursor<'a> {
    t: &'a [f64],
    p: &'a [Vector3<f64>],
    i: usize,
    per_step: f64,
}

/// The segment `i` of increasing times `t` (at least two) that a forward walk from sample 0
/// stops at for query `x` (the last `i <= len - 2` with `t[i] <= x`, or 0), found from `prev`, a
/// segment at or before it (that of an earlier, smaller query): the walk starts at where a
/// uniform stream would have `x`, not below `prev`, steps back while past `x` and forward as the
/// plain walk does. A uniform stream takes a step or two per query instead of a walk over every
/// sample in between (the offset search makes about 20 million queries).
/// `per_step` is the number of samples per unit of time, [`samples_per_time`] (the guess only
/// decides where the walk starts, not where it stops).
fn locate(t: &[f64], x: f64, prev: usize, per_step: f64) -> usize {
    let n = t.len();
    let last = n.saturating_sub(2);
    let guess = (x - t[0]) * per_step;
    let mut i = if guess.is_finite() && guess > 0.0 {
        (guess as usize).min(last)
    } else {
        0
    };
    i = i.max(prev.min(last));
    while i > prev && t[i] > x {
        i -= 1;
    }
    while i + 2 < n && t[i + 1] <= x {
        i += 1;
    }
    i
}

/// Samples per unit of time of a uniform stream with the span and length of `t`.
fn samples_per_time(t: &[f64]) -> f64 {
    let n = t.len();
    (n.saturating_sub(1)) as f64 / (t[n - 1] - t[0])
}

impl<'a> Cursor<'a> {
    fn new(t: &'a [f64], p: &'a [Vector3<f64>]) -> Self {
        Cursor {
            t,
            p,
            i: 0,
            per_step: samples_per_time(t),
        }
    }
    /// Value at `x`, which must be within `[t[0], t[last]]` and not below the previous query.
    fn at(&mut self, x: f64) -> Vector3<f64> {
        self.i = locate(self.t, x, self.i, self.per_step);
        let (t0, t1) = (self.t[self.i], self.t[self.i + 1]);
        let u = ((x - t0) / (t1 - t0)).clamp(0.0, 1.0);
        self.p[self.i] * (1.0 - u) + self.p[self.i + 1] * u
    }
}

/// The tracker speed samples used in the offset match: index `k` of an interior sample whose
/// neighbours are no further apart than three median steps, and its speed (mm/s).
fn tracker_speed_samples(t: &[f64], p: &[Vector3<f64>]) -> Vec<(usize, f64)> {
    let h = median_step(t);
    (1..t.len() - 1)
        .filter(|&k| t[k + 1] - t[k - 1] <= 3.0 * h)
        .map(|k| (k, (p[k + 1] - p[k - 1]).norm() / (t[k + 1] - t[k - 1])))
        .collect()
}

/// The offset match of [`estimate_offset`]: the mean squared difference between the tracker
/// speeds `ts` (at tracker times `tt`) and the nominal speeds over the same shifted intervals
/// (the nominal points `jp` at joint times `jt`), over the samples whose shifted neighbours lie
/// in the joint stream.
struct SpeedMatch<'a> {
    tt: &'a [f64],
    ts: &'a [(usize, f64)],
    jt: &'a [f64],
    jp: &'a [Vector3<f64>],
}

/// Samples between two checks of the bound in [`SpeedMatch::within`].
const BOUND_EVERY: usize = 16;

impl SpeedMatch<'_> {
    /// The samples of `ts` compared at offset `o`: a range of `ts`, since shifting increasing
    /// times by one offset keeps them in order (`t - o` is monotone in `t`), so the samples whose
    /// shifted neighbours lie in the joint stream are consecutive.
    fn range(&self, o: f64) -> std::ops::Range<usize> {
        let (tt, ts) = (self.tt, self.ts);
        let (lo, hi) = (self.jt[0], self.jt[self.jt.len() - 1]);
        let start = ts.partition_point(|&(k, _)| tt[k - 1] - o < lo);
        let end = ts.partition_point(|&(k, _)| tt[k + 1] - o <= hi);
        start..end.max(start)
    }

    /// The sum of squared speed differences over the samples `ts[range]`, in order, and the
    /// samples compared; `None` as soon as the mean is proven larger than `bound`. Terms are not
    /// negative and rounding is monotone, so a partial sum never exceeds the whole sum.
    fn sum(&self, o: f64, range: std::ops::Range<usize>, step: usize, bound: f64) -> Option<f64> {
        let (tt, ts) = (self.tt, self.ts);
        let n = (range.len().div_ceil(step)) as f64;
        let mut cursor = Cursor::new(self.jt, self.jp);
        // The nominal point at each tracker time from the first sample's left neighbour on, in
        // order (the value at a time does not depend on the queries before it); a sample reads
        // its two neighbours, at most two behind the last one interpolated.
        let mut ring = [Vector3::zeros(); 4];
        let mut next = ts.get(range.start).map_or(0, |s| s.0 - 1);
        let mut sum = 0.0;
        for (i, &(k, s)) in ts[range].iter().step_by(step).enumerate() {
            next = next.max(k - 1);
            while next <= k + 1 {
                ring[next & 3] = cursor.at(tt[next] - o);
                next += 1;
            }
            let (pa, pb) = (ring[(k - 1) & 3], ring[(k + 1) & 3]);
            let m = (pb - pa).norm() / (tt[k + 1] - tt[k - 1]);
            sum += (s - m) * (s - m);
            if i % BOUND_EVERY == BOUND_EVERY - 1 && sum / n > bound {
                return None;
            }
        }
        Some(sum)
    }
}

impl OffsetMatch for SpeedMatch<'_> {
    fn within(&self, o: f64, bound: f64, need: usize) -> (Option<f64>, usize) {
        let range = self.range(o);
        let n = range.len();
        if n < need {
            return (None, n);
        }
        if n == 0 {
            return (Some(f64::INFINITY), 0);
        }
        (self.sum(o, range, 1, bound).map(|sum| sum / n as f64), n)
    }

    fn rough(&self, o: f64) -> f64 {
        let range = self.range(o);
        if range.is_empty() {
            return f64::INFINITY;
        }
        let n = range.len().div_ceil(ROUGH_STEP) as f64;
        self.sum(o, range, ROUGH_STEP, f64::INFINITY)
            .map_or(f64::INFINITY, |sum| sum / n)
    }
}

/// Every how many samples [`SpeedMatch`]'s rough value (which only orders the evaluations)
/// compares.
const ROUGH_STEP: usize = 32;

fn range_text(t: &[f64]) -> String {
    format!("{}..{} s", t[0], t[t.len() - 1])
}

/// Estimate the clock offset (tracker minus joint clock) by matching speed profiles; see the
/// module documentation. `jp` are the nominal FK points of the joint samples and `tp` the tracker
/// points, both in mm.
pub fn estimate_offset(
    jt: &[f64],
    jp: &[Vector3<f64>],
    tt: &[f64],
    tp: &[Vector3<f64>],
    search: f64,
    names: (&str, &str),
) -> Result<OffsetEstimate> {
    let ts = tracker_speed_samples(tt, tp);
    let max_speed = ts.iter().map(|s| s.1).fold(0.0, f64::max);
    let spread = {
        let mean = ts.iter().map(|s| s.1).sum::<f64>() / ts.len().max(1) as f64;
        (ts.iter().map(|s| (s.1 - mean).powi(2)).sum::<f64>() / ts.len().max(1) as f64).sqrt()
    };
    if ts.len() < 10 || spread < 1e-3 {
        return Err(Error::BadData(format!(
            "{}: the tracker's speed barely changes (largest {max_speed:.3} mm/s over {} samples), so there is no motion to match the joint stream {} against; give the clock offset with --offset",
            names.1,
            tt.len(),
            names.0
        )));
    }
    let cost = SpeedMatch {
        tt,
        ts: &ts,
        jt,
        jp,
    };
    minimise_offset(
        &cost,
        &cost,
        jt,
        tt,
        &ts,
        search,
        names,
        MatchKind::ToolSpeed,
    )
}

/// A match of the two streams at a clock offset, as the offset search evaluates it: a value
/// (smaller is better) and the number of samples it compared.
trait OffsetMatch: Sync {
    /// The samples compared at offset `o`, and the value there, which may be left out (`None`)
    /// only when it is proven larger than `bound` or when fewer than `need` samples are
    /// compared. A value given is the exact value: the same bits whatever `bound` is.
    fn within(&self, o: f64, bound: f64, need: usize) -> (Option<f64>, usize);
    /// A cheap estimate of the value at `o`. It only orders the evaluations (the smallest first,
    /// so that the bound soon prunes); any estimate gives the same result.
    fn rough(&self, o: f64) -> f64;
    /// The exact value at `o` and the samples compared.
    fn at(&self, o: f64) -> (f64, usize) {
        let (v, n) = self.within(o, f64::INFINITY, 0);
        (v.expect("no bound, no need"), n)
    }
}

/// A match computed whole at every offset (`(value, samples compared)`), with no bound and no
/// estimate: evaluated in offset order.
struct Exhaustive<F>(F);

impl<F: Fn(f64) -> (f64, usize) + Sync> OffsetMatch for Exhaustive<F> {
    fn within(&self, o: f64, _bound: f64, _need: usize) -> (Option<f64>, usize) {
        let (v, n) = (self.0)(o);
        (Some(v), n)
    }
    fn rough(&self, _o: f64) -> f64 {
        0.0
    }
}

/// The value of an offset-grid point: exact, or only known to be larger than the smallest
/// exact value among the points compared with enough samples.
#[derive(Debug, Clone, Copy)]
struct GridValue {
    value: Option<f64>,
    samples: usize,
}

/// A value the bound may be lowered to: not negative (so that its bits order as the numbers
/// do) and not NaN.
fn bound_bits(v: f64) -> Option<u64> {
    (v >= 0.0).then(|| v.to_bits())
}

/// Evaluate `m` at `offsets[i]` for every `i` of `todo`, from the smallest rough value up, on
/// all cores, into `out[i]`; each thread takes every `threads`-th point of that order. A point
/// is pruned (`value: None`) only when its value is proven larger than `start` or than an exact
/// value found at a point comparing at least `need` samples, so every point whose value is the
/// smallest among those (and every tie of it) is exact: the result's minimum and its position do
/// not depend on the number of cores or their timing.
fn evaluate_grid(
    m: &dyn OffsetMatch,
    offsets: &[f64],
    todo: &[usize],
    rough: &[f64],
    need: usize,
    start: f64,
    out: &mut [GridValue],
) {
    use std::sync::atomic::{AtomicU64, Ordering};
    let mut order = todo.to_vec();
    order.sort_by(|&a, &b| rough[a].total_cmp(&rough[b]));
    let bound = AtomicU64::new(bound_bits(start).unwrap_or(f64::INFINITY.to_bits()));
    let run = |part: usize, parts: usize| -> Vec<(usize, GridValue)> {
        order
            .iter()
            .skip(part)
            .step_by(parts)
            .map(|&i| {
                let b = f64::from_bits(bound.load(Ordering::Relaxed));
                let (value, samples) = m.within(offsets[i], b, need);
                if let Some(bits) = value.filter(|_| samples >= need).and_then(bound_bits) {
                    bound.fetch_min(bits, Ordering::Relaxed);
                }
                (i, GridValue { value, samples })
            })
            .collect()
    };
    let threads = crate::solve::threads().min(order.len()).max(1);
    let results: Vec<Vec<(usize, GridValue)>> = if threads <= 1 || order.len() < 16 {
        vec![run(0, 1)]
    } else {
        std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    let run = &run;
                    s.spawn(move || run(t, threads))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("offset search thread"))
                .collect()
        })
    };
    for (i, v) in results.into_iter().flatten() {
        out[i] = v;
    }
}

/// The first point of `idx` (in that order) with the smallest exact value; pruned points count
/// as larger than every exact one (they are proven so, [`evaluate_grid`]).
fn first_min(grid: &[GridValue], idx: impl Iterator<Item = usize>) -> Option<usize> {
    idx.filter_map(|i| grid[i].value.map(|v| (i, v)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// The clock offset in `[-search, search]`: a 20 ms grid of `basin` (its value and the samples
/// it compares), over the offsets that compare at least half of the usable tracker samples `ts`
/// (or of the joint stream's span), finds the basin; a 0.5 ms grid of `cost` within 0.1 s of it
/// and a parabola through the best three refine it; the best basin grid point at least 0.5 s
/// away is the runner-up.
///
/// The grids are searched by branch and bound ([`evaluate_grid`]): the result is that of
/// evaluating every grid point whole, and the points proven worse than the best found are left
/// unfinished. The minimum of each grid and its position, the fine grid's neighbours of it and
/// the runner-up are always exact values.
#[allow(clippy::too_many_arguments)]
fn minimise_offset(
    basin: &dyn OffsetMatch,
    cost: &dyn OffsetMatch,
    jt: &[f64],
    tt: &[f64],
    ts: &[(usize, f64)],
    search: f64,
    names: (&str, &str),
    kind: MatchKind,
) -> Result<OffsetEstimate> {
    // Enough overlap: at least half of the usable tracker samples, or of the joint stream's span.
    let joint_span_samples = ts
        .iter()
        .filter(|&&(k, _)| tt[k] >= tt[0] && tt[k] - tt[0] <= jt[jt.len() - 1] - jt[0])
        .count();
    let need = (joint_span_samples.min(ts.len()) / 2).max(10);
    let coarse = 0.02;
    // Offsets beyond the streams' combined reach compare no sample: the grid stops there, so its
    // length follows the data and not an enormous --search.
    let reach = (tt[tt.len() - 1] - jt[0])
        .abs()
        .max((tt[0] - jt[jt.len() - 1]).abs());
    let steps = (search.min(reach + coarse) / coarse).ceil() as i64;
    let offsets: Vec<f64> = (0..(2 * steps + 1).max(0))
        .map(|i| (i - steps) as f64 * coarse)
        .collect();
    let all: Vec<usize> = (0..offsets.len()).collect();
    let rough: Vec<f64> = par_map(&all, |&i| basin.rough(offsets[i]));
    let mut grid = vec![
        GridValue {
            value: None,
            samples: 0,
        };
        offsets.len()
    ];
    evaluate_grid(
        basin,
        &offsets,
        &all,
        &rough,
        need,
        f64::INFINITY,
        &mut grid,
    );
    let eligible: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| grid[i].samples >= need)
        .collect();
    let Some(best) = first_min(&grid, eligible.iter().copied()) else {
        return Err(Error::BadData(format!(
            "the streams do not overlap in time: joints {} span t = {} ({} samples), tracker {} spans t = {} ({} samples); no clock offset within +-{search} s makes at least {need} tracker samples fall inside the joint stream (give --offset, or a larger --search)",
            names.0,
            range_text(jt),
            jt.len(),
            names.1,
            range_text(tt),
            tt.len()
        )));
    };
    // Where the fine grid's minimum should be, to evaluate it first: the vertex of the parabola
    // through the coarse minimum and its neighbours (any guess gives the same result).
    let coarse_at = |i: usize| grid[i].value.unwrap_or_else(|| basin.at(offsets[i]).0);
    let guess = if best > 0 && best + 1 < offsets.len() {
        let (c0, c1, c2) = (coarse_at(best - 1), coarse_at(best), coarse_at(best + 1));
        let den = c0 - 2.0 * c1 + c2;
        let shift = 0.5 * coarse * (c0 - c2) / den;
        offsets[best] + if shift.abs() <= coarse { shift } else { 0.0 }
    } else {
        offsets[best]
    };
    let best = offsets[best];
    // Fine grid around the coarse minimum, from the guess out, then a parabola through the best
    // three.
    let fine = 0.0005;
    let k = (0.1 / fine) as i64;
    let fine_offsets: Vec<f64> = (0..2 * k + 1)
        .map(|i| best + (i - k) as f64 * fine)
        .collect();
    let fine_all: Vec<usize> = (0..fine_offsets.len()).collect();
    let from_guess: Vec<f64> = fine_offsets.iter().map(|o| (o - guess).abs()).collect();
    let mut fine_grid = vec![
        GridValue {
            value: None,
            samples: 0,
        };
        fine_offsets.len()
    ];
    evaluate_grid(
        cost,
        &fine_offsets,
        &fine_all,
        &from_guess,
        0,
        f64::INFINITY,
        &mut fine_grid,
    );
    let bi = first_min(&fine_grid, fine_all.iter().copied())
        .expect("the first point evaluated is exact");
    let exact = |i: usize| {
        fine_grid[i]
            .value
            .unwrap_or_else(|| cost.at(fine_offsets[i]).0)
    };
    let mut offset = fine_offsets[bi];
    if bi > 0 && bi + 1 < fine_offsets.len() {
        let (c0, c1, c2) = (exact(bi - 1), exact(bi), exact(bi + 1));
        let den = c0 - 2.0 * c1 + c2;
        if den > 0.0 && den.is_finite() {
            offset += 0.5 * fine * (c0 - c2) / den;
        }
    }
    let (c, samples) = cost.at(offset);
    let at_best = basin.at(offset).0.sqrt().max(1e-12);
    // The runner-up: the best coarse point at least 0.5 s away. The points left unfinished above
    // were proven worse than the coarse minimum only, so those of them in that range are
    // searched again, bounded by the best exact value already there.
    let away: Vec<usize> = eligible
        .iter()
        .copied()
        .filter(|&i| (offsets[i] - offset).abs() >= 0.5)
        .collect();
    let start = first_min(&grid, away.iter().copied())
        .and_then(|i| grid[i].value)
        .unwrap_or(f64::INFINITY);
    let unfinished: Vec<usize> = away
        .iter()
        .copied()
        .filter(|&i| grid[i].value.is_none())
        .collect();
    evaluate_grid(basin, &offsets, &unfinished, &rough, need, start, &mut grid);
    let runner_up = first_min(&grid, away.iter().copied()).map(|i| {
        let c = grid[i].value.expect("the minimum is exact");
        (offsets[i], c.sqrt() / at_best)
    });
    Ok(OffsetEstimate {
        offset,
        samples,
        kind,
        edges: 0,
        rms: c.sqrt(),
        runner_up,
    })
}

/// `f` of every item of `items`, in order, on all cores in contiguous chunks.
fn par_map<T: Sync, U: Send>(items: &[T], f: impl Fn(&T) -> U + Sync) -> Vec<U> {
    let threads = crate::solve::threads();
    if threads <= 1 || items.len() < 16 {
        return items.iter().map(f).collect();
    }
    let f = &f;
    std::thread::scope(|s| {
        let handles: Vec<_> = crate::solve::chunks(items.len(), threads)
            .into_iter()
            .map(|r| s.spawn(move || items[r].iter().map(f).collect::<Vec<U>>()))
            .collect();
        let mut out = Vec::with_capacity(items.len());
        for h in handles {
            out.extend(h.join().expect("offset search thread"));
        }
        out
    })
}

/// Half-width (s) of the window over which the joint-space speed is taken without a robot file:
/// wide enough to average the readings' noise, narrow beside a dwell.
pub const JOINT_WINDOW: f64 = 0.02;

/// Joint-space speed (file units per second, all joints together) at every joint sample: the
/// displacement between `t - h` and `t + h` over `2h`, `h` the larger of [`JOINT_WINDOW`] and
/// the stream's median step (the window is cut at the stream's ends).
fn joint_speeds(joints: &JointStream) -> Vec<f64> {
    let t = &joints.t;
    let h = JOINT_WINDOW.max(median_step(t));
    let (lo, hi) = (t[0], t[t.len() - 1]);
    let (mut sa, mut sb) = (0usize, 0usize);
    let (mut qa, mut qb) = (vec![0.0; joints.dof], vec![0.0; joints.dof]);
    t.iter()
        .map(|&x| {
            let (a, b) = ((x - h).max(lo), (x + h).min(hi));
            joints_at(joints, a, &mut sa, &mut qa);
            joints_at(joints, b, &mut sb, &mut qb);
            let d: f64 = qa.iter().zip(&qb).map(|(p, q)| (q - p) * (q - p)).sum();
            d.sqrt() / (b - a)
        })
        .collect()
}

/// The joint-space speed below which the joints count as still, from the speeds of every
/// sample: [`JOINT_STILL`] of the typical moving speed (95th percentile), raised to 8 times the
/// 1st percentile where the readings' noise is larger (the slowest samples are in dwells, and
/// their speed is the noise).
fn joint_still_threshold(speeds: &[f64]) -> f64 {
    let mut sorted = speeds.to_vec();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let at = |f: f64| sorted[((sorted.len() as f64 * f) as usize).min(sorted.len() - 1)];
    (JOINT_STILL * at(0.95)).max(8.0 * at(0.01))
}

/// The joints of `joints` interpolated linearly at joint time `x` (within the stream), into
/// `out`; `seg` is a search hint kept between increasing queries.
fn joints_at(joints: &JointStream, x: f64, seg: &mut usize, out: &mut [f64]) {
    let t = &joints.t;
    if *seg + 1 >= t.len() || t[*seg] > x {
        *seg = 0;
    }
    *seg = locate(t, x, *seg, samples_per_time(t));
    let (a, b) = (*seg, *seg + 1);
    let w = ((x - t[a]) / (t[b] - t[a])).clamp(0.0, 1.0);
    for (o, (qa, qb)) in out
        .iter_mut()
        .zip(joints.joints(a).iter().zip(joints.joints(b)))
    {
        *o = qa * (1.0 - w) + qb * w;
    }
}

/// The clock offset without a robot model: when the tracker moves against when the joints move.
/// Each tracker speed sample (central difference over its neighbours) becomes a moving fraction
/// `min(speed / (max_speed / 4), 1)`; the joints' displacement over the same shifted interval, divided
/// by its length, becomes `min(speed / still, 1)`; the offset minimises the mean squared
/// difference. Both are differences over the same interval, and the edges of a move (speeding
/// up, slowing down) pull in opposite directions, so the match is not biased by the two
/// thresholds being different.
pub fn estimate_offset_by_motion(
    joints: &JointStream,
    still: f64,
    tt: &[f64],
    tp: &[Vector3<f64>],
    max_speed: f64,
    search: f64,
    names: (&str, &str),
) -> Result<OffsetEstimate> {
    let jt = &joints.t;
    let ts = tracker_speed_samples(tt, tp);
    let moving = ts.iter().filter(|s| s.1 >= max_speed).count();
    if ts.len() < 10 || moving == 0 || moving == ts.len() {
        return Err(Error::BadData(format!(
            "{}: the tracker point {} over its {} samples, so there is no motion to match the joint stream {} against; give the clock offset with --offset",
            names.1,
            if moving == 0 { "never moves faster than --max-speed" } else { "never stands still" },
            tt.len(),
            names.0
        )));
    }
    // Sharper edges match more precisely: the tracker's moving fraction saturates at a quarter of
    // `max_speed` (2 mm/s by default, twenty times the speed noise of a 10 um, 10 Hz tracker).
    let moving_speed = 0.25 * max_speed;
    let cost = |o: f64| {
        let pairs = speed_pairs(joints, tt, &ts, o);
        let n = pairs.len();
        if n == 0 {
            return (f64::INFINITY, 0);
        }
        let sum: f64 = pairs
            .iter()
            .map(|(st, sj)| ((st / moving_speed).min(1.0) - (sj / still).min(1.0)).powi(2))
            .sum();
        (sum / n as f64, n)
    };
    // The basin: one minus the correlation of the two speeds themselves. A program whose moves
    // all last as long is periodic in when it moves, so the moving fractions match as well one
    // period off; how fast each move goes (more joint motion, more tool motion) tells the
    // periods apart.
    let basin = |o: f64| {
        let pairs = speed_pairs(joints, tt, &ts, o);
        let n = pairs.len();
        if n < 3 {
            return (f64::INFINITY, n);
        }
        let (mx, my) = pairs
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
        let (mx, my) = (mx / n as f64, my / n as f64);
        let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
        for (x, y) in &pairs {
            sxy += (x - mx) * (y - my);
            sxx += (x - mx) * (x - mx);
            syy += (y - my) * (y - my);
        }
        let r = if sxx > 0.0 && syy > 0.0 {
            sxy / (sxx * syy).sqrt()
        } else {
            0.0
        };
        (1.0 - r, n)
    };
    let mut e = minimise_offset(
        &Exhaustive(basin),
        &Exhaustive(cost),
        jt,
        tt,
        &ts,
        search,
        names,
        MatchKind::MotionProfile,
    )?;
    // Refine from the edges of the moves, where both streams can be timed without a model.
    if let Some((o, edges)) = edge_offset(joints, still, tt, tp, e.offset) {
        e.offset = o;
        e.edges = edges;
        let (c, n) = cost(o);
        e.rms = c.sqrt();
        e.samples = n;
    }
    Ok(e)
}

/// For every tracker speed sample `(k, speed)` of `ts` whose neighbours, shifted by the offset
/// `o` onto the joint clock, lie inside the joint stream: the tracker speed and the joint-space
/// speed over the same interval (the joints' displacement from `t[k-1] - o` to `t[k+1] - o`
/// over its length).
fn speed_pairs(joints: &JointStream, tt: &[f64], ts: &[(usize, f64)], o: f64) -> Vec<(f64, f64)> {
    let jt = &joints.t;
    let (lo, hi) = (jt[0], jt[jt.len() - 1]);
    // The joints at every tracker time inside the joint stream, interpolated once (a sample's
    // neighbours are also its neighbours' neighbours).
    let dof = joints.dof;
    let mut seg = 0usize;
    let mut q = vec![0.0; tt.len() * dof];
    for (j, &t) in tt.iter().enumerate() {
        let x = t - o;
        if x >= lo && x <= hi {
            joints_at(joints, x, &mut seg, &mut q[j * dof..(j + 1) * dof]);
        }
    }
    let mut pairs = Vec::with_capacity(ts.len());
    for &(k, s) in ts {
        let (a, b) = (tt[k - 1] - o, tt[k + 1] - o);
        if a < lo || b > hi {
            continue;
        }
        let (qa, qb) = (&q[(k - 1) * dof..k * dof], &q[(k + 1) * dof..(k + 2) * dof]);
        let d: f64 = qa.iter().zip(qb).map(|(x, y)| (y - x) * (y - x)).sum();
        pairs.push((s, d.sqrt() / (b - a)));
    }
    pairs
}

/// Least-squares line `y = m t + c` through `(t, y)`; `None` when the times do not spread.
fn fit_line(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = pts.len() as f64;
    let (mt, my) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mt, my) = (mt / n, my / n);
    let (mut stt, mut sty) = (0.0, 0.0);
    for (t, y) in pts {
        stt += (t - mt) * (t - mt);
        sty += (t - mt) * (y - my);
    }
    (stt > 0.0).then(|| {
        let m = sty / stt;
        (m, my - m * mt)
    })
}

/// When a move leaves (`leaving`) or reaches a rest position: `dist` gives each sample's
/// distance from it, at increasing times `t`, in the order away from the rest (forward in time
/// for leaving, backward for reaching). Near the rest every smooth motion profile (cosine,
/// trapezoidal) moves as the square of the time from the edge, so the square root of the
/// distance is a line in time whose zero is the edge. Uses the samples beyond `noise` and within
/// the first `fraction` of `total` (the move's whole distance); `None` with fewer than three.
fn edge_time(samples: &[(f64, f64)], noise: f64, total: f64, fraction: f64) -> Option<f64> {
    let pts: Vec<(f64, f64)> = samples
        .iter()
        .take_while(|s| s.1 <= fraction * total)
        .filter(|s| s.1 > noise)
        .map(|&(t, d)| (t, d.sqrt()))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let (m, c) = fit_line(&pts)?;
    (m != 0.0).then(|| -c / m)
}

/// The clock offset from the edges of the moves: for every dwell of the joint stream (a run of
/// still joints) and the move that leaves it and the one that reaches it, the edge's time on each
/// clock from [`edge_time`] (joint displacement from the dwell's joints; tracker distance from
/// the dwell's mean tracker point, found with the rough offset `rough`), and the median of the
/// differences. Both streams see the same motion profile near an edge (the tool moves as the
/// joints do, to first order), so the profile's shape cancels in each difference. `None` with
/// fewer than three edges timed on both clocks.
fn edge_offset(
    joints: &JointStream,
    still: f64,
    tt: &[f64],
    tp: &[Vector3<f64>],
    rough: f64,
) -> Option<(f64, usize)> {
    const FRACTION: f64 = 0.05;
    let jt = &joints.t;
    let js = joint_speeds(joints);
    // Runs of still joints (joint sample index ranges).
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for (i, v) in js.iter().enumerate() {
        if *v < still {
            match runs.last_mut() {
                Some(r) if r.1 + 1 == i => r.1 = i,
                _ => runs.push((i, i)),
            }
        }
    }
    runs.retain(|&(a, b)| jt[b] - jt[a] >= 0.1);
    if runs.len() < 2 {
        return None;
    }
    let jdist = |i: usize, rest: &[f64]| -> f64 {
        joints
            .joints(i)
            .iter()
            .zip(rest)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt()
    };
    // Tracker samples by joint time.
    let tj: Vec<f64> = tt.iter().map(|t| t - rough).collect();
    let mut diffs: Vec<f64> = Vec::new();
    for (r, &(a, b)) in runs.iter().enumerate() {
        let mid = (a + b) / 2;
        let rest: Vec<f64> = joints.joints(mid).to_vec();
        // The tracker's rest point: the mean of its samples well inside the run.
        let inside: Vec<usize> = (0..tt.len())
            .filter(|&k| tj[k] > jt[a] + 0.05 && tj[k] < jt[b] - 0.05)
            .collect();
        if inside.is_empty() {
            continue;
        }
        let p0 = inside.iter().map(|&k| tp[k]).sum::<Vector3<f64>>() / inside.len() as f64;
        let noise = 3.0
            * (inside
                .iter()
                .map(|&k| (tp[k] - p0).norm_squared())
                .sum::<f64>()
                / inside.len() as f64)
                .sqrt()
                .max(1e-6);
        // Leaving: from the run's end to the next run's start; reaching: from the previous
        // run's end to this run's start, walked backwards.
        let spans = [
            (b, runs.get(r + 1).map(|n| n.0), true),
            (a, r.checked_sub(1).map(|p| runs[p].1), false),
        ];
        for (edge, other, leaving) in spans {
            let Some(other) = other else { continue };
            let (lo, hi) = if leaving {
                (edge, other)
            } else {
                (other, edge)
            };
            let mut jsamp: Vec<(f64, f64)> = (lo..=hi).map(|i| (jt[i], jdist(i, &rest))).collect();
            let mut tsamp: Vec<(f64, f64)> = (0..tt.len())
                .filter(|&k| tj[k] >= jt[lo] && tj[k] <= jt[hi])
                .map(|k| (tt[k], (tp[k] - p0).norm()))
                .collect();
            if !leaving {
                jsamp.reverse();
                tsamp.reverse();
            }
            let jtotal = jsamp.iter().map(|s| s.1).fold(0.0, f64::max);
            let ttotal = tsamp.iter().map(|s| s.1).fold(0.0, f64::max);
            // The joints' own scatter at rest: readings within three times it are the rest.
            let jrest =
                ((a..=b).map(|i| jdist(i, &rest).powi(2)).sum::<f64>() / (b - a + 1) as f64).sqrt();
            let jnoise = (3.0 * jrest).max(1e-9 * jtotal);
            if let (Some(t_j), Some(t_t)) = (
                edge_time(&jsamp, jnoise, jtotal, FRACTION),
                edge_time(&tsamp, noise, ttotal, FRACTION),
            ) {
                diffs.push(t_t - t_j);
            }
        }
    }
    if diffs.len() < 3 {
        return None;
    }
    diffs.sort_by(|a, b| a.total_cmp(b));
    let median = diffs[diffs.len() / 2];
    // A median far from the rough estimate means the edges were not what they seemed.
    ((median - rough).abs() < 0.1).then_some((median, diffs.len()))
}

/// Synchronise the streams and keep the near-static samples (module documentation).
pub fn synchronise(
    motion: Motion,
    joints: &JointStream,
    tracker: &TrackerStream,
    opts: &SyncOptions,
) -> Result<SyncResult> {
    let u = match motion {
        Motion::Nominal(robot) => robot.units,
        Motion::Joints => Units::default(),
    };
    let tp: Vec<Vector3<f64>> = tracker.p.iter().map(|p| p.map(|v| u.len_in(v))).collect();
    let (jt, tt) = (&joints.t, &tracker.t);
    let names = (joints.source.as_str(), tracker.source.as_str());

    // The speed of every joint sample on the scale of `max_speed`: the nominal tool speed, or
    // without a robot the joint-space speed scaled so that the stillness threshold maps to
    // `max_speed`.
    let (speed, estimate) = match motion {
        Motion::Nominal(robot) => {
            let jp = nominal_points(robot, &robot.chain(), joints);
            crate::measure::plausibility::check_tracker_scale(
                &jp,
                &tp,
                robot.units,
                &tracker.source,
            )?;
            let estimate = match opts.offset {
                Some(_) => None,
                None => Some(estimate_offset(jt, &jp, tt, &tp, opts.search, names)?),
            };
            (static_speeds(jt, &jp, opts), estimate)
        }
        Motion::Joints => {
            let js = joint_speeds(joints);
            let still = joint_still_threshold(&js);
            if still <= 0.0 {
                return Err(Error::BadData(format!(
                    "{}: the joints never move over its {} samples, so without --robot there is nothing to tell dwells from moves; give --robot R.toml, whose nominal tool speed decides",
                    names.0,
                    jt.len()
                )));
            }
            let estimate = match opts.offset {
                Some(_) => None,
                None => Some(estimate_offset_by_motion(
                    joints,
                    still,
                    tt,
                    &tp,
                    opts.max_speed,
                    opts.search,
                    names,
                )?),
            };
            let scale = opts.max_speed / still;
            (js.iter().map(|v| v * scale).collect(), estimate)
        }
    };
    let offset = opts
        .offset
        .or(estimate.as_ref().map(|e| e.offset))
        .expect("given or estimated");
    let (jlo, jhi) = (jt[0], jt[jt.len() - 1]);
    let inside: Vec<usize> = (0..tt.len())
        .filter(|&k| tt[k] - offset >= jlo && tt[k] - offset <= jhi)
        .collect();
    if inside.is_empty() {
        return Err(Error::BadData(format!(
            "the streams do not overlap in time: joints {} span t = {} ({} samples), tracker {} spans t = {} ({} samples), which is t = {}..{} s on the joint clock with the offset {offset} s",
            names.0,
            range_text(jt),
            jt.len(),
            names.1,
            range_text(tt),
            tt.len(),
            tt[0] - offset,
            tt[tt.len() - 1] - offset
        )));
    }
    // Gaps in the tracker stream within the overlap.
    let max_gap = opts.max_gap.unwrap_or(opts.min_dwell);
    for w in inside.windows(2) {
        let (a, b) = (w[0], w[1]);
        if tt[b] - tt[a] > max_gap {
            return Err(Error::BadData(format!(
                "{}: the tracker stream has a gap of {:.3} s between t = {} (line {}) and t = {} (line {}), longer than {} s (the minimum dwell unless --max-gap is given), so whole dwells may be missing; {} of its {} samples fall inside the joint stream's t = {} (with the offset {offset} s)",
                names.1,
                tt[b] - tt[a],
                tt[a],
                tracker.lines[a],
                tt[b],
                tracker.lines[b],
                max_gap,
                inside.len(),
                tt.len(),
                range_text(jt)
            )));
        }
    }

    // Dwells in the joint stream.
    let joint_gap = (10.0 * median_step(jt)).max(0.05);
    let mut run_id = vec![usize::MAX; jt.len()]; // run index for static samples
    let mut runs: Vec<(usize, usize)> = Vec::new(); // first, last sample
                                                    // A noise blip shorter than this (two speed windows) inside a dwell does not end it: the
                                                    // samples in the blip are dropped, the dwell goes on. Real moves last far longer.
    let bridge = 2.0 * JOINT_WINDOW;
    for i in 0..jt.len() {
        let contiguous = i > 0 && jt[i] - jt[i - 1] <= joint_gap;
        if speed[i] < opts.max_speed {
            let resumes = runs
                .last()
                .is_some_and(|&(_, end)| run_id[i - 1] == usize::MAX && jt[i] - jt[end] <= bridge);
            if (contiguous && run_id[i - 1] != usize::MAX) || resumes {
                run_id[i] = runs.len() - 1;
                runs.last_mut().expect("open run").1 = i;
            } else {
                run_id[i] = runs.len();
                runs.push((i, i));
            }
        }
    }
    let long: Vec<bool> = runs
        .iter()
        .map(|&(a, b)| jt[b] - jt[a] >= opts.min_dwell)
        .collect();

    let mut dropped = Dropped {
        outside: tt.len() - inside.len(),
        ..Default::default()
    };
    // Tracker speed at a sample: the smaller one-sided difference.
    let tracker_speed = |k: usize| {
        let back = (k > 0).then(|| (tp[k] - tp[k - 1]).norm() / (tt[k] - tt[k - 1]));
        let fwd = (k + 1 < tt.len()).then(|| (tp[k + 1] - tp[k]).norm() / (tt[k + 1] - tt[k]));
        match (back, fwd) {
            (Some(a), Some(b)) => a.min(b),
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => 0.0,
        }
    };
    let mut kept: Vec<(usize, usize, Vec<f64>)> = Vec::new(); // tracker index, run, joints
    let mut seg = 0usize;
    let dof = joints.dof;
    for &k in &inside {
        let x = tt[k] - offset;
        while seg + 2 < jt.len() && jt[seg + 1] <= x {
            seg += 1;
        }
        let (a, b) = (seg, seg + 1);
        if jt[b] - jt[a] > joint_gap {
            dropped.joint_gap += 1;
            continue;
        }
        let (ra, rb) = (run_id[a], run_id[b]);
        if ra == usize::MAX || ra != rb {
            dropped.moving += 1;
            continue;
        }
        if !long[ra] {
            dropped.short_dwell += 1;
            continue;
        }
        if matches!(motion, Motion::Joints) && tracker_speed(k) >= opts.max_speed {
            // Without a nominal model the tracker must see the tool still too.
            dropped.moving += 1;
            continue;
        }
        let w = ((x - jt[a]) / (jt[b] - jt[a])).clamp(0.0, 1.0);
        let q: Vec<f64> = (0..dof)
            .map(|j| joints.q[a * dof + j] * (1.0 - w) + joints.q[b * dof + j] * w)
            .collect();
        kept.push((k, ra, q));
    }
    if kept.is_empty() {
        let slowest = inside
            .iter()
            .map(|&k| {
                let x = tt[k] - offset;
                let i = jt.partition_point(|&v| v < x).min(jt.len() - 1);
                speed[i]
            })
            .fold(f64::INFINITY, f64::min);
        let longest = runs.iter().map(|&(a, b)| jt[b] - jt[a]).fold(0.0, f64::max);
        let moving = match motion {
            Motion::Nominal(_) => format!(
                "have the nominal tool moving at {} mm/s or faster (slowest {slowest:.3} mm/s)",
                opts.max_speed
            ),
            Motion::Joints => format!(
                "have the joints moving or the tracker point at {} mm/s or faster",
                opts.max_speed
            ),
        };
        return Err(Error::BadData(format!(
            "no static samples: of the {} tracker samples inside the joint stream, {} {moving}, {} are in runs below it shorter than the minimum dwell of {} s (longest run {longest:.3} s), {} fall in gaps of the joint stream; raise --max-speed or lower --min-dwell if the robot does stop",
            inside.len(),
            dropped.moving,
            dropped.short_dwell,
            opts.min_dwell,
            dropped.joint_gap
        )));
    }
    let max_tracker_speed = kept
        .iter()
        .map(|&(k, _, _)| tracker_speed(k))
        .fold(0.0, f64::max);

    // Number the dwells that kept samples, 1-based, in time order.
    let mut points = Vec::new();
    let mut dwell = 0usize;
    let mut last_run = usize::MAX;
    let mut sample = 0usize;
    for (k, run, q) in &kept {
        if *run != last_run {
            dwell += 1;
            sample = 0;
            last_run = *run;
        }
        sample += 1;
        points.push(SyncPoint {
            q: q.clone(),
            p: tracker.p[*k],
            t: tt[*k],
            dwell,
            sample,
            count: 1,
        });
    }
    let kept_count = points.len();
    if opts.average {
        points = average_dwells(&points, dof);
    }
    Ok(SyncResult {
        offset,
        estimate,
        points,
        kept: kept_count,
        dwells: dwell,
        dropped,
        tracker_samples: tt.len(),
        joint_samples: jt.len(),
        max_tracker_speed,
    })
}

/// One point per dwell: the mean of its samples' joints, points and times.
fn average_dwells(points: &[SyncPoint], dof: usize) -> Vec<SyncPoint> {
    let mut out: Vec<SyncPoint> = Vec::new();
    for p in points {
        match out.last_mut() {
            Some(o) if o.dwell == p.dwell => {
                for j in 0..dof {
                    o.q[j] += p.q[j];
                }
                o.p += p.p;
                o.t += p.t;
                o.count += 1;
            }
            _ => out.push(SyncPoint {
                sample: 0,
                count: 1,
                ..p.clone()
            }),
        }
    }
    for o in &mut out {
        let n = o.count as f64;
        o.q.iter_mut().for_each(|v| *v /= n);
        o.p /= n;
        o.t /= n;
    }
    out
}

/// The point log as CSV: `q1..qN, x, y, z, id, t, dwell` (file units; `t` on the tracker clock).
pub fn log_csv(points: &[SyncPoint], dof: usize) -> String {
    let mut s = joint_names(dof).join(",");
    s.push_str(",x,y,z,id,t,dwell\n");
    for p in points {
        for v in &p.q {
            s.push_str(&io::fmt_num(*v));
            s.push(',');
        }
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            io::fmt_num(p.p.x),
            io::fmt_num(p.p.y),
            io::fmt_num(p.p.z),
            p.id(),
            io::fmt_num(p.t),
            p.dwell
        ));
    }
    s
}

#[cfg(test)]
mod tests;
