//! Several campaigns in one identification: each campaign (a `campaign` column, or one of several
//! logs) is a measurement session of its own, typically with the tracker set up again, so each has
//! its own measurement frame.
//!
//! The frames are identified with the robot: every campaign's measurements are first registered
//! onto the nominal model (the rigid least-squares transform, Khanesar et al. eq. 8,
//! [`register::rigid`]); then one Levenberg-Marquardt problem holds the robot's parameters and,
//! for every campaign but the first, six parameters of a rigid transform `p -> R p + t` of its
//! measurements ([`Framed`]). The first campaign's frame stays where the registration put it,
//! which fixes the gauge (moving every frame together is what the base parameters do).

use super::run::{self, BaseMode, Config, Outcome};
use crate::error::{Error, Location, Result};
use crate::kinematics::{register, rotation_vector, Frame};
use crate::measure::logs::LogMeta;
use crate::measure::Measurements;
use crate::params::ParamSet;
use crate::robot::{ParamGroup, Robot};
use crate::solve::solver::{self, SolverKind};
use crate::solve::{BlockSink, Problem};
use nalgebra::Vector3;
use std::ops::Range;

/// Where each campaign's measurements were moved.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// All rows, each campaign's in the common frame.
    pub data: Measurements,
    /// Each campaign's label and the transform applied to its measurements.
    pub frames: Vec<(String, Frame)>,
    /// Iterations of the joint fit.
    pub iterations: usize,
    /// Whether the joint fit converged.
    pub converged: bool,
}

/// `data` with the rows `rows` moved by `t` (points and, for poses, orientations).
fn moved(data: &mut Measurements, rows: &[usize], t: &Frame) {
    match data {
        Measurements::Points(p) => {
            for &i in rows {
                p.p[i] = t.transform_point(&p.p[i]);
            }
        }
        Measurements::Poses(p) => {
            for &i in rows {
                p.p[i] = t.transform_point(&p.p[i]);
                p.r[i] = t.r * p.r[i];
            }
        }
    }
}

/// The rigid transform taking the measured points of `rows` onto `model`'s points there.
fn registration(
    data: &Measurements,
    rows: &[usize],
    model: impl Fn(&[f64]) -> Vector3<f64>,
    label: &str,
    meta: &LogMeta,
) -> Result<Frame> {
    let meas: Vec<Vector3<f64>> = rows.iter().map(|&i| data.position(i)).collect();
    let pred: Vec<Vector3<f64>> = rows.iter().map(|&i| model(data.joints(i))).collect();
    register::rigid(&meas, &pred).ok_or_else(|| {
        Error::input(
            Location::file(&meta.source),
            format!(
                "campaign '{label}' has fewer than three training points or they are collinear, so its measurement frame cannot be registered; measure it at more configurations spread in three dimensions"
            ),
        )
    })
}

/// Each frame's parameters: rotation angles `a, b, c` of `R = Rz(c) Ry(b) Rx(a)` and the
/// translation `t`, applied as `R p + t` to the (already registered) measurements.
const FRAME: usize = 6;

/// The rigid transform of frame parameters `x` (`a, b, c, tx, ty, tz`).
fn frame_of(x: &[f64]) -> Frame {
    Frame {
        r: crate::kinematics::rpy_matrix([x[0], x[1], x[2]]),
        p: Vector3::new(x[3], x[4], x[5]),
    }
}

/// A point or pose problem whose measurements of campaign `c >= 1` are moved by a rigid transform
/// of their own, with six more parameters per such campaign after the robot's.
pub struct Framed<'a> {
    /// The robot's problem (residual = model - measured).
    pub inner: &'a dyn Problem,
    /// The measurements, for the derivative of the moved points.
    pub data: &'a Measurements,
    /// Campaign index per block; 0 is not moved.
    pub campaign: Vec<usize>,
    /// Campaigns with frames (the campaign count minus one).
    pub frames: usize,
    /// Orientation weight of pose rows (mm per rad).
    pub weight: f64,
}

impl Problem for Framed<'_> {
    fn dim(&self) -> usize {
        self.inner.dim() + FRAME * self.frames
    }
    fn blocks(&self) -> usize {
        self.inner.blocks()
    }
    fn max_rows(&self) -> usize {
        self.inner.max_rows()
    }
    fn eval(&self, x: &[f64], range: Range<usize>, want_jac: bool, sink: &mut BlockSink) {
        let ni = self.inner.dim();
        let n = self.dim();
        let frames: Vec<Frame> = (0..self.frames)
            .map(|f| frame_of(&x[ni + FRAME * f..ni + FRAME * (f + 1)]))
            .collect();
        let mut r2 = [0.0; 6];
        let mut jac2 = vec![0.0; if want_jac { self.max_rows() * n } else { 0 }];
        self.inner
            .eval(&x[..ni], range, want_jac, &mut |i, r, jac| {
                let c = self.campaign[i];
                let rows = r.len();
                r2[..rows].copy_from_slice(r);
                if want_jac {
                    for k in 0..rows {
                        jac2[k * n..k * n + ni].copy_from_slice(&jac[k * ni..(k + 1) * ni]);
                        jac2[k * n + ni..(k + 1) * n].fill(0.0);
                    }
                }
                if c > 0 {
                    let f = &frames[c - 1];
                    let xs = &x[ni + FRAME * (c - 1)..ni + FRAME * c];
                    let p = self.data.position(i);
                    // residual = model - (R p + t) = r + p - (R p + t)
                    let moved = f.r * p + f.p;
                    for a in 0..3 {
                        r2[a] += p[a] - moved[a];
                    }
                    // Angular velocities of R = Rz(c) Ry(b) Rx(a) per angle, in the world frame.
                    let (rz, ry) = (
                        nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), xs[2]),
                        nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), xs[1]),
                    );
                    let omega = [rz * ry * Vector3::x(), rz * Vector3::y(), Vector3::z()];
                    let rel = moved - f.p;
                    if rows == 6 {
                        // Orientation: rotvec(R_model R_meas^T R^T) * w.
                        let dr = Vector3::new(r[3], r[4], r[5]) / self.weight;
                        let e = nalgebra::Rotation3::new(dr).into_inner() * f.r.transpose();
                        let v = rotation_vector(&e) * self.weight;
                        r2[3..6].copy_from_slice(v.as_slice());
                    }
                    if want_jac {
                        let col = ni + FRAME * (c - 1);
                        for (k, w) in omega.iter().enumerate() {
                            let d = w.cross(&rel);
                            for a in 0..3 {
                                jac2[a * n + col + k] = -d[a];
                                if rows == 6 {
                                    jac2[(3 + a) * n + col + k] = -w[a] * self.weight;
                                }
                            }
                        }
                        for a in 0..3 {
                            jac2[a * n + col + 3 + a] = -1.0;
                        }
                    }
                }
                sink(i, &r2[..rows], &jac2[..if want_jac { rows * n } else { 0 }]);
            });
    }
    fn magnitude(&self) -> f64 {
        // A moved point `R p + t` rounds like `p` and a translation of about its size.
        2.0 * self.inner.magnitude()
    }
}

/// Bring the campaigns of `data` (labels in `meta.campaigns`) into one frame: the robot `set`
/// (base included) and a frame per campaign fitted together on the rows `train` (module docs). A
/// campaign with no training rows (all held out) is registered onto the fitted model on its own
/// rows: its frame is refitted, as `evaluate --refit-base` does.
pub fn align(
    robot: &Robot,
    set: &ParamSet,
    data: &Measurements,
    meta: &LogMeta,
    train: &[usize],
    cfg: &Config,
    weight: f64,
) -> Result<Option<Alignment>> {
    let Some(labels) = &meta.campaigns else {
        return Ok(None);
    };
    let (names, of) = super::cv::campaign_assignment(labels);
    if names.len() < 2 {
        return Ok(None);
    }
    let all_rows: Vec<Vec<usize>> = (0..names.len())
        .map(|c| (0..data.len()).filter(|&i| of[i] == c).collect())
        .collect();
    let train_rows: Vec<Vec<usize>> = (0..names.len())
        .map(|c| train.iter().copied().filter(|&i| of[i] == c).collect())
        .collect();
    // Campaigns fitted with the model; the first of them fixes the gauge.
    let fitted: Vec<usize> = (0..names.len())
        .filter(|&c| !train_rows[c].is_empty())
        .collect();
    let nominal = robot.chain();
    let mut data = data.clone();
    let mut frames: Vec<Frame> = Vec::new();
    for c in 0..names.len() {
        let rows = if train_rows[c].is_empty() {
            &all_rows[c]
        } else {
            &train_rows[c]
        };
        let t = registration(&data, rows, |q| nominal.fk(q).p, &names[c], meta)?;
        moved(&mut data, &all_rows[c], &t);
        frames.push(t);
    }
    let tdata = data.subset(train);
    let tmeta = meta.subset(train);
    let rows: Vec<usize> = (0..tdata.len()).collect();
    let (start, _) = run::place_base(robot, &tdata, &tmeta, &rows, BaseMode::Identify)?;
    // The robot's identifiable parameters, from a fit with one frame.
    let lm = Config {
        solver: SolverKind::Lm,
        ..cfg.clone()
    };
    let first = run::fit(&start, set, &tdata, weight, &lm, &meta.source)?;
    let chain0 = start.chain();
    let elements = first.identified.elements();
    let inner = tdata.problem(&chain0, elements.clone(), weight);
    // Block campaign numbers: the gauge campaign is 0, the others 1, 2, ... in order.
    let slot = |c: usize| fitted.iter().position(|&f| f == c).unwrap_or(0);
    let framed = Framed {
        inner: inner.as_ref(),
        data: &tdata,
        campaign: train.iter().map(|&i| slot(of[i])).collect(),
        frames: fitted.len() - 1,
        weight,
    };
    let x0 = vec![0.0; framed.dim()];
    let sol = solver::solve(SolverKind::Lm, &framed, &x0, &lm.options)?;
    let ni = elements.len();
    for (k, &c) in fitted.iter().enumerate().skip(1) {
        let t = frame_of(&sol.x[ni + FRAME * (k - 1)..ni + FRAME * k]);
        moved(&mut data, &all_rows[c], &t);
        frames[c] = t.compose(&frames[c]);
    }
    let chain = chain0.perturbed(&elements, &sol.x[..ni]);
    for c in (0..names.len()).filter(|c| !fitted.contains(c)) {
        let t = registration(&data, &all_rows[c], |q| chain.fk(q).p, &names[c], meta)?;
        moved(&mut data, &all_rows[c], &t);
        frames[c] = t.compose(&frames[c]);
    }
    Ok(Some(Alignment {
        data,
        frames: names.into_iter().zip(frames).collect(),
        iterations: sol.iterations,
        converged: sol.converged(),
    }))
}

/// One campaign's measurement frame in the report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CampaignFrame {
    /// The campaign's label.
    pub campaign: String,
    /// Its measurements (training and held out).
    pub count: usize,
    /// Whether it had training rows (else its frame was refitted onto the calibrated model).
    pub trained: bool,
    /// The transform applied to its measurements, into the common frame: translation (robot
    /// file's length unit) and roll-pitch-yaw (its angle unit).
    pub xyz: [f64; 3],
    /// See `xyz`.
    pub rpy: [f64; 3],
}

/// The `campaigns` section of the identify report.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CampaignReport {
    /// Each campaign's frame.
    pub frames: Vec<CampaignFrame>,
    /// Iterations of the joint fit of the robot and the frames.
    pub iterations: usize,
    /// Whether that fit converged.
    pub converged: bool,
}

/// [`run::identify`] for logs with several campaigns: unless the base is fixed (every campaign
/// measured in the robot's base frame), each campaign gets its own measurement frame ([`align`])
/// before the identification. Logs with one campaign go straight to [`run::identify`].
pub fn identify(
    robot: &Robot,
    params: &ParamSet,
    data: &Measurements,
    meta: &LogMeta,
    cfg: &Config,
) -> Result<Outcome> {
    let several = meta
        .campaigns
        .as_ref()
        .is_some_and(|c| super::cv::campaign_assignment(c).0.len() >= 2);
    if !several || cfg.base == BaseMode::Fixed {
        return run::identify(robot, params, data, meta, cfg);
    }
    let mut ignored = Vec::new();
    let (train, _) = run::split(data.len(), meta, cfg, &mut ignored)?;
    // The frames are found with the base free, whatever the base mode does afterwards.
    let (_, all) = robot.compile();
    let names = params.names();
    let set = ParamSet {
        params: all
            .into_iter()
            .filter(|p| p.group == ParamGroup::Base || names.contains(&p.name))
            .collect(),
    };
    let weight = cfg.orientation_weight.unwrap_or_else(|| robot.reach());
    let Some(a) = align(robot, &set, data, meta, &train, cfg, weight)? else {
        return run::identify(robot, params, data, meta, cfg);
    };
    let mut out = run::identify(robot, params, &a.data, meta, cfg)?;
    let labels = meta.campaigns.as_deref().unwrap_or_default();
    let u = robot.units;
    let frames = a
        .frames
        .iter()
        .map(|(name, t)| {
            let p = t.to_pose();
            CampaignFrame {
                campaign: name.clone(),
                count: labels.iter().filter(|l| *l == name).count(),
                trained: train.iter().any(|&i| &labels[i] == name),
                xyz: [u.len_out(p[0]), u.len_out(p[1]), u.len_out(p[2])],
                rpy: [u.ang_out(p[3]), u.ang_out(p[4]), u.ang_out(p[5])],
            }
        })
        .collect();
    if !a.converged {
        out.report.warnings.push(format!(
            "the joint fit of the robot and the campaigns' measurement frames did not converge in {} iterations; the frames may be off",
            a.iterations
        ));
    }
    out.report.campaigns = Some(CampaignReport {
        frames,
        iterations: a.iterations,
        converged: a.converged,
    });
    out.summary = run::summary(&out.report, robot);
    Ok(out)
}

/// Summary lines of the campaigns section.
pub fn summary_lines(r: &CampaignReport, robot: &Robot) -> String {
    let lu = robot.units.length.name();
    let au = robot.units.angle.name();
    let mut s = format!(
        "{} campaigns, each in its own measurement frame (fitted with the robot, {} iteration{}):\n",
        r.frames.len(),
        r.iterations,
        if r.iterations == 1 { "" } else { "s" }
    );
    for f in &r.frames {
        s.push_str(&format!(
            "  {}: {} points{}, moved by xyz ({:.4}, {:.4}, {:.4}) {lu}, rpy ({:.4}, {:.4}, {:.4}) {au}\n",
            f.campaign,
            f.count,
            if f.trained { "" } else { " (all held out: frame refitted on them)" },
            f.xyz[0], f.xyz[1], f.xyz[2], f.rpy[0], f.rpy[1], f.rpy[2]
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::Poses;
    use rand::SeedableRng;

    /// The framed problem's Jacobian against central differences, for points and poses, at a
    /// point away from zero.
    #[test]
    fn framed_jacobian_matches_central_differences() {
        let robot = Robot::from_file(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/robots/ur5.toml"
        )))
        .unwrap();
        let chain = robot.chain();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let qs = crate::simulate::random_configurations(&robot, 6, &mut rng);
        let mut poses = Poses::new(6);
        for q in &qs {
            let f = chain.fk(q);
            poses.push(q, f.p + Vector3::new(0.3, -0.2, 0.1), f.r);
        }
        let params: Vec<usize> = vec![3, 7, 12];
        for data in [
            Measurements::Points(crate::measure::Points {
                dof: 6,
                q: poses.q.clone(),
                p: poses.p.clone(),
                payload: Vec::new(),
            }),
            Measurements::Poses(poses.clone()),
        ] {
            let inner = data.problem(&chain, params.clone(), 500.0);
            let framed = Framed {
                inner: inner.as_ref(),
                data: &data,
                campaign: vec![0, 1, 2, 1, 2, 0],
                frames: 2,
                weight: 500.0,
            };
            let n = framed.dim();
            let x: Vec<f64> = (0..n)
                .map(|k| 2e-4 * ((k * 37 % 11) as f64 - 5.0))
                .collect();
            let mut jac = vec![Vec::new(); 6];
            let mut rows = [0; 6];
            framed.eval(&x, 0..6, true, &mut |i, r, j| {
                jac[i] = j.to_vec();
                rows[i] = r.len();
            });
            let h = 1e-6;
            for k in 0..n {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[k] += h;
                xm[k] -= h;
                let mut rp = vec![Vec::new(); 6];
                let mut rm = vec![Vec::new(); 6];
                framed.eval(&xp, 0..6, false, &mut |i, r, _| rp[i] = r.to_vec());
                framed.eval(&xm, 0..6, false, &mut |i, r, _| rm[i] = r.to_vec());
                for i in 0..6 {
                    for a in 0..rows[i] {
                        let fd = (rp[i][a] - rm[i][a]) / (2.0 * h);
                        let an = jac[i][a * n + k];
                        // Orientation rows use the small-residual derivative of the rotation
                        // vector (as the pose problem does), off by about half the residual
                        // angle (here at most 3 mrad) times the weight.
                        let tol = if a >= 3 {
                            2e-3 * 500.0
                        } else {
                            1e-5 * (1.0 + an.abs())
                        };
                        assert!(
                            (fd - an).abs() < tol,
                            "block {i} row {a} column {k}: {an} vs {fd}"
                        );
                    }
                }
            }
        }
    }
}
