use super::*;
use crate::kinematics::Frame;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn ur5() -> Robot {
    Robot::from_toml_str(include_str!("../../robots/ur5.toml"), "ur5.toml").unwrap()
}

/// A waypoint program: cosine-profile joint moves of `mv` s and dwells of `dw` s; joints at
/// 125 Hz on the joint clock, tracker at 10 Hz on a clock `offset` s ahead, tracker points of the
/// nominal robot seen from a tracker frame, with Gaussian noise `sigma` (mm).
fn campaign(
    waypoints: usize,
    mv: f64,
    dw: f64,
    offset: f64,
    sigma: f64,
    seed: u64,
) -> (JointStream, TrackerStream, Vec<(f64, f64)>) {
    let robot = ur5();
    let chain = robot.chain();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let wp: Vec<Vec<f64>> = (0..waypoints)
        .map(|_| (0..6).map(|_| rng.gen_range(-90.0..90.0)).collect())
        .collect();
    let mut dwells = Vec::new();
    let seg = mv + dw;
    let total = waypoints as f64 * seg;
    let at = |t: f64| -> Vec<f64> {
        let i = ((t / seg).floor() as usize).min(waypoints - 1);
        let local = t - i as f64 * seg;
        let (a, b) = (&wp[i], &wp[(i + 1) % waypoints]);
        if local < dw {
            a.clone()
        } else {
            let u = ((local - dw) / mv).min(1.0);
            let s = 0.5 - 0.5 * (std::f64::consts::PI * u).cos();
            a.iter().zip(b).map(|(x, y)| x + (y - x) * s).collect()
        }
    };
    for i in 0..waypoints {
        dwells.push((i as f64 * seg, i as f64 * seg + dw));
    }
    let mut js = JointStream {
        source: "j.csv".into(),
        dof: 6,
        ..Default::default()
    };
    let n = (total * 125.0) as usize;
    for i in 0..n {
        let t = i as f64 / 125.0;
        js.t.push(t);
        js.q.extend(at(t));
        js.lines.push(i as u64 + 2);
    }
    let place = Frame::from_pose([2800.0, 100.0, -300.0], [0.01, -0.02, 2.5]);
    let noise = Normal::new(0.0, sigma.max(1e-300)).unwrap();
    let mut ts = TrackerStream {
        source: "t.csv".into(),
        ..Default::default()
    };
    let m = (total * 10.0) as usize;
    for k in 0..m {
        let tj = k as f64 / 10.0 + 0.0371; // not aligned with the joint samples
        let p = place.transform_point(&chain.fk(&robot.joints_in(&at(tj))).p);
        let e = if sigma > 0.0 {
            Vector3::new(
                noise.sample(&mut rng),
                noise.sample(&mut rng),
                noise.sample(&mut rng),
            )
        } else {
            Vector3::zeros()
        };
        ts.t.push(tj + offset);
        ts.p.push(p + e);
        ts.lines.push(k as u64 + 2);
    }
    (js, ts, dwells)
}

#[test]
fn estimates_the_offset_to_a_millisecond() {
    for (offset, sigma) in [(0.35, 0.01), (-1.234, 0.01), (0.0, 0.0)] {
        let (js, ts, _) = campaign(8, 4.0, 1.0, offset, sigma, 3);
        let robot = ur5();
        let jp = nominal_points(&robot, &robot.chain(), &js);
        let e = estimate_offset(&js.t, &jp, &ts.t, &ts.p, 10.0, ("j", "t")).unwrap();
        assert!(
            (e.offset - offset).abs() < 1e-3,
            "true {offset}, found {} ({e:?})",
            e.offset
        );
        if let Some((_, ratio)) = e.runner_up {
            assert!(ratio > 5.0, "{e:?}");
        }
    }
}

#[test]
fn keeps_the_samples_inside_dwells() {
    let (js, ts, dwells) = campaign(6, 3.0, 1.0, 0.35, 0.01, 5);
    let robot = ur5();
    let r = synchronise(Motion::Nominal(&robot), &js, &ts, &SyncOptions::default()).unwrap();
    assert!((r.offset - 0.35).abs() < 1e-3);
    // Every kept sample lies in a programmed dwell (joint clock).
    for p in &r.points {
        let tj = p.t - 0.35;
        assert!(
            dwells
                .iter()
                .any(|&(a, b)| tj >= a - 0.02 && tj <= b + 0.02),
            "{tj} not in a dwell"
        );
    }
    // And every tracker sample well inside a dwell is kept: dwells are 1 s, 10 Hz => ~10 each
    // (the last dwell ends the program; the joint stream ends before its last move ends).
    let expected: usize = ts
        .t
        .iter()
        .filter(|&&t| {
            let tj = t - 0.35;
            tj <= js.t[js.len() - 1] && dwells.iter().any(|&(a, b)| tj > a + 0.05 && tj < b - 0.05)
        })
        .count();
    assert!(r.kept >= expected, "kept {} expected {expected}", r.kept);
    assert!(r.kept <= expected + 2 * dwells.len());
    assert_eq!(r.kept + r.dropped.total(), ts.t.len());
    assert!(r.dwells >= 5, "{}", r.dwells);
    assert!(r.max_tracker_speed < 1.0, "{}", r.max_tracker_speed);
    // Interpolated joints of a kept sample equal the dwell's waypoint.
    let p0 = &r.points[3];
    let i = js.t.partition_point(|&t| t < p0.t - 0.35);
    for (a, b) in p0.q.iter().zip(js.joints(i)) {
        assert!((a - b).abs() < 1e-9);
    }
    // Averaging gives one point per dwell, the mean of its samples.
    let avg = synchronise(
        Motion::Nominal(&robot),
        &js,
        &ts,
        &SyncOptions {
            average: true,
            offset: Some(0.35),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(avg.points.len(), r.dwells);
    let first: Vec<&SyncPoint> = r.points.iter().filter(|p| p.dwell == 1).collect();
    let mx = first.iter().map(|p| p.p.x).sum::<f64>() / first.len() as f64;
    assert!((avg.points[0].p.x - mx).abs() < 1e-9);
    assert_eq!(avg.points[0].count, first.len());
    assert_eq!(avg.points[0].id(), "d1");
    let csv = log_csv(&r.points, 6);
    assert!(csv.starts_with("q1,q2,q3,q4,q5,q6,x,y,z,id,t,dwell\n"));
    assert_eq!(csv.lines().count(), r.points.len() + 1);
}

#[test]
fn bad_streams_are_reported() {
    let robot = ur5();
    let (js, ts, _) = campaign(4, 3.0, 1.0, 0.35, 0.0, 7);
    // No overlap with a given offset.
    let e = synchronise(
        Motion::Nominal(&robot),
        &js,
        &ts,
        &SyncOptions {
            offset: Some(1000.0),
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("do not overlap") && e.contains("j.csv"), "{e}");
    // No overlap for any offset in the search window.
    let mut far = ts.clone();
    far.t.iter_mut().for_each(|t| *t += 500.0);
    let e = synchronise(Motion::Nominal(&robot), &js, &far, &SyncOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("do not overlap") && e.contains("--offset"),
        "{e}"
    );
    // A gap longer than a dwell.
    let mut gap = ts.clone();
    gap.t.drain(20..30);
    gap.p.drain(20..30);
    gap.lines.drain(20..30);
    let e = synchronise(
        Motion::Nominal(&robot),
        &js,
        &gap,
        &SyncOptions {
            offset: Some(0.35),
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("gap of 1.100 s") && e.contains("line 21"), "{e}");
    // No static samples under an impossible threshold.
    let e = synchronise(
        Motion::Nominal(&robot),
        &js,
        &ts,
        &SyncOptions {
            offset: Some(0.35),
            min_dwell: 5.0,
            max_gap: Some(10.0),
            ..Default::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("no static samples") && e.contains("longest run"),
        "{e}"
    );
    // Time going backwards.
    let e = check_times(&[0.0, 0.1, 0.05], &[2, 3, 4], "t.csv", "tracker")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("t.csv:4") && e.contains("backwards") && e.contains("line 3"),
        "{e}"
    );
}

#[test]
fn without_a_robot_the_joints_and_the_tracker_decide() {
    // The same campaigns, with no robot model: the offset from the edges of the moves (within
    // 2 ms; the issue asks 10 ms of the robot-model method, and sub-millisecond is seen), and
    // only samples inside true dwells kept, also with noisy joint readings (0.005 deg, about a
    // UR encoder's resolution). The campaign is periodic (every move 4 s), which the match of
    // when each stream moves alone cannot tell from one period off.
    for (offset, joint_noise, seed) in [(0.35, 0.0, 3u64), (-1.234, 0.0, 4), (0.35, 0.005, 5)] {
        let (mut js, ts, dwells) = campaign(12, 4.0, 1.0, offset, 0.01, seed);
        if joint_noise > 0.0 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
            let n = Normal::new(0.0, joint_noise).unwrap();
            js.q.iter_mut().for_each(|v| *v += n.sample(&mut rng));
        }
        let r = synchronise(Motion::Joints, &js, &ts, &SyncOptions::default()).unwrap();
        let e = r.estimate.as_ref().unwrap();
        assert_eq!(e.kind, MatchKind::MotionProfile);
        assert!(
            (r.offset - offset).abs() < 0.002,
            "true {offset}, found {} ({e:?})",
            r.offset
        );
        assert!(e.edges >= 12, "{e:?}");
        assert_eq!(r.dwells, 12, "{r:?}");
        for p in &r.points {
            let t = p.t - offset;
            assert!(
                dwells.iter().any(|&(a, b)| t >= a - 0.01 && t <= b + 0.01),
                "kept a sample at joint time {t}, outside every dwell"
            );
        }
        // Most of each dwell is kept: 1 s dwells hold 10 tracker samples.
        assert!(r.kept >= 12 * 7, "kept {}", r.kept);
    }
}

#[test]
fn noisy_joint_readings_do_not_hide_the_dwells() {
    // 0.003 deg of joint reading noise (about a UR encoder's resolution) is over 1 mm/s of
    // nominal tool speed between 125 Hz samples; the speed is taken over a wider window then,
    // and every dwell is still found, with only samples inside dwells kept.
    let (clean, ts, _) = campaign(12, 4.0, 1.0, 0.35, 0.01, 6);
    let mut js = clean.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(60);
    let n = Normal::new(0.0, 0.003).unwrap();
    js.q.iter_mut().for_each(|v| *v += n.sample(&mut rng));
    let robot = ur5();
    let r = synchronise(Motion::Nominal(&robot), &js, &ts, &SyncOptions::default()).unwrap();
    assert!((r.offset - 0.35).abs() < 2e-3, "{}", r.offset);
    assert_eq!(r.dwells, 12, "{}", r.dwells);
    // The true (noise-free) nominal tool is slow at every kept sample: below the 2 mm/s
    // threshold but for the blur of the wider window.
    let truth = speeds(&clean.t, &nominal_points(&robot, &robot.chain(), &clean));
    for p in &r.points {
        let t = p.t - 0.35;
        let i = clean.t.partition_point(|&x| x < t).min(clean.len() - 1);
        assert!(
            truth[i] < 3.0,
            "kept t = {t} with the tool at {} mm/s",
            truth[i]
        );
    }
    assert!(r.kept >= 12 * 7, "kept {}", r.kept);
}

// The offset search as it was before the branch and bound (main 208364c): every grid point
// evaluated whole. The search must give the same estimate to the bit.

/// Mean squared difference between the tracker speeds and the nominal speeds at `offset`, and
/// the number of samples compared (those whose shifted neighbours lie in the joint stream).
fn reference_match_cost(
    offset: f64,
    tt: &[f64],
    ts: &[(usize, f64)],
    jt: &[f64],
    jp: &[Vector3<f64>],
) -> (f64, usize) {
    let (lo, hi) = (jt[0], jt[jt.len() - 1]);
    // The nominal point at every tracker time that falls inside the joint stream, interpolated
    // once (a sample's neighbours are also its neighbours' neighbours); the value at a time
    // does not depend on the queries before it.
    let mut cursor = Cursor::new(jt, jp);
    let shifted: Vec<Option<Vector3<f64>>> = tt
        .iter()
        .map(|&t| {
            let x = t - offset;
            (x >= lo && x <= hi).then(|| cursor.at(x))
        })
        .collect();
    let mut sum = 0.0;
    let mut n = 0;
    for &(k, s) in ts {
        let (a, b) = (tt[k - 1] - offset, tt[k + 1] - offset);
        if a < lo || b > hi {
            continue;
        }
        let (Some(pa), Some(pb)) = (shifted[k - 1], shifted[k + 1]) else {
            continue;
        };
        let m = (pb - pa).norm() / (tt[k + 1] - tt[k - 1]);
        sum += (s - m) * (s - m);
        n += 1;
    }
    if n == 0 {
        (f64::INFINITY, 0)
    } else {
        (sum / n as f64, n)
    }
}

fn reference_grid<T>(n: i64, f: impl Fn(usize) -> T) -> Vec<T> {
    (0..n.max(0) as usize).map(f).collect()
}

/// of the joint stream's span), finds the basin; a 0.5 ms grid of `cost` within 0.1 s of it and
/// a parabola through the best three refine it; the best basin grid point at least 0.5 s away is
/// the runner-up.
#[allow(clippy::too_many_arguments)]
fn reference_minimise_offset(
    basin: &(dyn Fn(f64) -> (f64, usize) + Sync),
    cost: &(dyn Fn(f64) -> (f64, usize) + Sync),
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
    let grid: Vec<(f64, f64)> = reference_grid(2 * steps + 1, |i| {
        let o = (i as i64 - steps) as f64 * coarse;
        let (c, n) = basin(o);
        (o, c, n)
    })
    .into_iter()
    .filter(|g| g.2 >= need)
    .map(|(o, c, _)| (o, c))
    .collect();
    if grid.is_empty() {
        return Err(Error::BadData(format!(
            "the streams do not overlap in time: joints {} span t = {} ({} samples), tracker {} spans t = {} ({} samples); no clock offset within +-{search} s makes at least {need} tracker samples fall inside the joint stream (give --offset, or a larger --search)",
            names.0,
            range_text(jt),
            jt.len(),
            names.1,
            range_text(tt),
            tt.len()
        )));
    }
    let (best, _) = grid
        .iter()
        .cloned()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("non-empty");
    // Fine grid around the coarse minimum, then a parabola through the best three.
    let fine = 0.0005;
    let k = (0.1 / fine) as i64;
    let fine_grid: Vec<(f64, f64)> = reference_grid(2 * k + 1, |i| {
        let o = best + (i as i64 - k) as f64 * fine;
        (o, cost(o).0)
    });
    let (bi, _) = fine_grid
        .iter()
        .enumerate()
        .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
        .expect("non-empty");
    let mut offset = fine_grid[bi].0;
    if bi > 0 && bi + 1 < fine_grid.len() {
        let (c0, c1, c2) = (fine_grid[bi - 1].1, fine_grid[bi].1, fine_grid[bi + 1].1);
        let den = c0 - 2.0 * c1 + c2;
        if den > 0.0 && den.is_finite() {
            offset += 0.5 * fine * (c0 - c2) / den;
        }
    }
    let (c, samples) = cost(offset);
    let at_best = basin(offset).0.sqrt().max(1e-12);
    let runner_up = grid
        .iter()
        .filter(|g| (g.0 - offset).abs() >= 0.5)
        .cloned()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(o, c)| (o, c.sqrt() / at_best));
    Ok(OffsetEstimate {
        offset,
        samples,
        kind,
        edges: 0,
        rms: c.sqrt(),
        runner_up,
    })
}

fn reference_estimate(
    jt: &[f64],
    jp: &[Vector3<f64>],
    tt: &[f64],
    tp: &[Vector3<f64>],
    search: f64,
) -> OffsetEstimate {
    let ts = tracker_speed_samples(tt, tp);
    let cost = |o: f64| reference_match_cost(o, tt, &ts, jt, jp);
    reference_minimise_offset(
        &cost,
        &cost,
        jt,
        tt,
        &ts,
        search,
        ("j", "t"),
        MatchKind::ToolSpeed,
    )
    .unwrap()
}

fn same_bits(a: &OffsetEstimate, b: &OffsetEstimate) -> bool {
    let bits = |e: &OffsetEstimate| {
        (
            e.offset.to_bits(),
            e.samples,
            e.rms.to_bits(),
            e.runner_up.map(|(o, r)| (o.to_bits(), r.to_bits())),
        )
    };
    bits(a) == bits(b) && a.kind == b.kind && a.edges == b.edges
}

#[test]
fn the_bounded_offset_search_gives_the_exhaustive_search_bits() {
    let robot = ur5();
    let cases = [
        (8, 4.0, 1.0, 0.35, 0.01, 3, 10.0),
        (8, 4.0, 1.0, -1.234, 0.01, 3, 10.0),
        (8, 4.0, 1.0, 0.0, 0.0, 3, 10.0),
        (6, 3.0, 1.0, 2.5, 0.05, 7, 4.0),
        (12, 2.0, 0.5, -0.61, 0.02, 11, 1.0),
        (5, 1.0, 1.0, 0.2, 0.5, 13, 10.0),
    ];
    for (waypoints, mv, dw, offset, sigma, seed, search) in cases {
        let (js, ts, _) = campaign(waypoints, mv, dw, offset, sigma, seed);
        let jp = nominal_points(&robot, &robot.chain(), &js);
        let want = reference_estimate(&js.t, &jp, &ts.t, &ts.p, search);
        let got = estimate_offset(&js.t, &jp, &ts.t, &ts.p, search, ("j", "t")).unwrap();
        assert!(same_bits(&got, &want), "{got:?} != {want:?}");
    }
}

#[test]
fn the_bounded_offset_search_gives_the_exhaustive_search_bits_on_the_ur5_dataset() {
    let robot = ur5();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/ur5-tracker/");
    let format = LogFormat::default();
    let input = |f: &str| Input::Path(format!("{dir}{f}").into());
    let js = read_joint_stream(&input("stream-joints.csv"), Some(&robot), &format).unwrap();
    let ts = read_tracker_stream(&input("stream-tracker.csv"), Some(&robot), &format).unwrap();
    let jp = nominal_points(&robot, &robot.chain(), &js);
    let tp: Vec<Vector3<f64>> =
        ts.p.iter()
            .map(|p| p.map(|v| robot.units.len_in(v)))
            .collect();
    let want = reference_estimate(&js.t, &jp, &ts.t, &tp, 10.0);
    let got = estimate_offset(&js.t, &jp, &ts.t, &tp, 10.0, ("j", "t")).unwrap();
    assert!(same_bits(&got, &want), "{got:?} != {want:?}");
}
