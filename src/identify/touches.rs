//! `kincal identify --planes`: the pipeline from a touch log and a plane file to a calibrated
//! robot and the report of SPEC.md, with each plane's deviation before and after.
//!
//! 1. Split the touches into training and held-out sets (the `set` column, else `--train` with
//!    `--seed`), and check the training touches ([`crate::measure::planes::check_touches`]).
//! 2. Build the plane side of the model ([`PlaneModel`]) and find what the touches cannot see
//!    ([`observe::analyse`]): the global scale is held by a gauge row, the other gauges by holding
//!    their robot parameter at nominal.
//! 3. Solve: `lm` (default) on the joint model [`PlaneProblem`], or `linear`, Zhong and Lewis's
//!    iterated linear models ([`crate::measure::planes::linear`]), after which the unknown plane
//!    parameters are fitted to the calibrated robot's touches.
//! 4. Report every plane's deviation (mean, standard deviation, largest absolute, RMS) before (the
//!    nominal robot against the start planes: given values, else the best fit to the nominal
//!    touches) and after (the calibrated robot against the identified planes), on the training
//!    and the held-out touches.

use super::pipeline::{self, FrameStrategy, Identified};
use super::report::{Correlation, Fit, ParameterEstimate, Report, TestFit};
use crate::error::{Error, Location, Result};
use crate::kinematics::Chain;
use crate::measure::logs::{LogMeta, Split};
use crate::measure::planes::linear::{self as planes_linear, PlanesLinearOptions};
use crate::measure::planes::observe::{self, GaugeKind};
use crate::measure::planes::problem::{NormalSpec, OffsetSpec, PlaneModel, PlaneProblem};
use crate::measure::planes::solvers;
use crate::measure::planes::{check_touches, Planes, Touches};
use crate::measure::MeasureKind;
use crate::params::ParamSet;
use crate::robot::Robot;
use crate::solve::lm::inverse_normal;
use crate::solve::robust::{self, Loss};
use crate::solve::solver::SolverKind;
use crate::solve::{identifiability, normal_equations};
use serde::Serialize;

/// Deviations of touches from one plane (robot length units): signed mean, standard deviation,
/// largest absolute value, RMS.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Deviation {
    /// Touches on the plane.
    pub count: usize,
    /// Mean signed deviation along the normal.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// Largest absolute deviation.
    pub max: f64,
    /// Root mean square.
    pub rms: f64,
}

impl Deviation {
    /// Statistics of signed deviations (any unit).
    pub fn of(d: &[f64]) -> Deviation {
        let n = d.len().max(1) as f64;
        let mean = d.iter().sum::<f64>() / n;
        let var = d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        Deviation {
            count: d.len(),
            mean,
            std: var.sqrt(),
            max: d.iter().fold(0.0, |m, v| m.max(v.abs())),
            rms: (d.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
        }
    }
    fn scaled(self, f: impl Fn(f64) -> f64) -> Deviation {
        Deviation {
            count: self.count,
            mean: f(self.mean),
            std: f(self.std),
            max: f(self.max),
            rms: f(self.rms),
        }
    }
}

/// One plane in the report: what was known, what was identified, its deviations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlaneReport {
    /// The label.
    pub label: String,
    /// Whether the normal was given (else identified).
    pub normal_known: bool,
    /// Whether the offset was given, directly or through a distance (else identified).
    pub offset_known: bool,
    /// The unit normal: given, or identified.
    pub normal: [f64; 3],
    /// The offset `normal . p = offset` (robot length unit): given, or identified.
    pub offset: f64,
    /// Training touches: the nominal robot against the start plane.
    pub before: Deviation,
    /// Training touches: the calibrated robot against the identified plane.
    pub after: Deviation,
    /// Held-out touches before and after, when there are any on this plane.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub test_before: Option<Deviation>,
    /// Held-out touches after calibration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub test_after: Option<Deviation>,
}

/// The deviations of `touches` from their planes at `x` (kinematic part for `elements`, plane
/// part for `model`), grouped by plane.
fn per_plane(
    chain: &Chain,
    elements: &[usize],
    model: &PlaneModel,
    touches: &Touches,
    x: &[f64],
    planes: usize,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let prob = PlaneProblem {
        chain,
        elements: elements.to_vec(),
        model,
        data: touches,
        gauge: None,
    };
    let d = prob.deviations(x);
    let mut out = vec![Vec::new(); planes];
    for (i, v) in d.iter().enumerate() {
        out[touches.plane[i]].push(*v);
    }
    (out, d)
}

fn rms(d: &[f64]) -> f64 {
    (d.iter().map(|v| v * v).sum::<f64>() / d.len().max(1) as f64).sqrt()
}

/// Identify `robot`'s parameters `params` from probe touches on `planes`: the `pipeline::flow`
/// of a touch log.
pub fn identify_planes(
    robot: &Robot,
    params: &ParamSet,
    planes: &Planes,
    touches: &Touches,
    cfg: &pipeline::Config,
) -> Result<Identified> {
    pipeline::flow(robot, params, &TouchInput { planes, touches }, cfg)
}

/// A touch log and its plane file as a [`pipeline::Front`] of the [`pipeline::flow`].
pub(crate) struct TouchInput<'a> {
    /// The planes.
    pub(crate) planes: &'a Planes,
    /// The touches.
    pub(crate) touches: &'a Touches,
}

/// The training touches and the held-out ones.
pub(crate) struct TouchRows {
    train: Touches,
    test: Option<Touches>,
}

/// The frame strategy of touches: the plane unknowns ([`PlaneModel`]), what the touches cannot
/// see ([`observe::analyse`]), the parameters left free and the scale gauge row over them.
pub(crate) struct TouchFrame {
    model: PlaneModel,
    obs: observe::PlaneObservability,
    free: ParamSet,
    gauge: Option<Vec<f64>>,
}

/// The settings of Zhong and Lewis's plane models in `cfg`: `--ridge` as eq. 17's alpha, and the
/// update limit.
fn linear_options(cfg: &pipeline::Config) -> PlanesLinearOptions {
    PlanesLinearOptions {
        ridge: cfg.options.linear.ridge.unwrap_or(0.0),
        max_iterations: cfg.plane_updates,
    }
}

impl pipeline::Front for TouchInput<'_> {
    type Rows<'s>
        = TouchRows
    where
        Self: 's;
    type Placed = TouchFrame;
    fn rows(&self) -> usize {
        self.touches.len()
    }
    fn meta(&self) -> &LogMeta {
        &self.touches.meta
    }
    fn planes_source(&self) -> Option<&str> {
        Some(&self.planes.source)
    }
    fn read_warnings(&self) -> Vec<String> {
        let mut warnings = self.planes.warnings.clone();
        warnings.extend(self.touches.payload_warning());
        warnings
    }
    fn take(&self, train: &[usize], test: &[usize]) -> TouchRows {
        TouchRows {
            train: self.touches.subset(train),
            test: (!test.is_empty()).then(|| self.touches.subset(test)),
        }
    }
    fn check(&self, rows: &TouchRows, robot: &Robot, _: &[usize], _: &[usize]) -> Result<()> {
        let what = if rows.test.is_some() {
            "the training touches"
        } else {
            "the log"
        };
        check_touches(&rows.train, self.planes, &robot.chain(), what)
    }
    fn frame(
        &self,
        rows: &TouchRows,
        robot: &Robot,
        params: &ParamSet,
        cfg: &pipeline::Config,
        _: &[usize],
        warnings: &mut Vec<String>,
    ) -> Result<TouchFrame> {
        let (planes, train) = (self.planes, &rows.train);
        let chain0 = robot.chain();
        if params.is_empty() {
            return Err(Error::Usage("no free parameters to identify".into()));
        }
        let model = PlaneModel::new(planes, train, &chain0);
        if cfg.solver == SolverKind::Linear {
            planes_linear::check_supported(planes, &model)?;
        }
        let obs = observe::analyse(&chain0, params, planes, train, &model);
        if obs.kinds.contains(&GaugeKind::Other) {
            warnings.push(
                "some parameters depend on others in ways planes alone cannot separate; see unidentifiable".into(),
            );
        }
        let keep: Vec<usize> = (0..params.len())
            .filter(|i| !obs.held.contains(i))
            .collect();
        let free = params.subset(&keep);
        if free.is_empty() {
            return Err(Error::input(
                Location::file(&self.touches.meta.source),
                "the touches identify none of the chosen parameters",
            ));
        }
        let gauge: Option<Vec<f64>> = obs
            .scale
            .as_ref()
            .map(|s| keep.iter().map(|&i| s.row[i]).collect());
        Ok(TouchFrame {
            model,
            obs,
            free,
            gauge,
        })
    }
    fn refit(
        &self,
        robot: &Robot,
        params: &ParamSet,
        keep: &[usize],
        sets: Vec<Split>,
        cfg: &pipeline::Config,
    ) -> Result<Identified> {
        let mut fewer = self.touches.subset(keep);
        fewer.meta.sets = Some(sets);
        identify_planes(robot, params, self.planes, &fewer, cfg)
    }
    fn fit(
        &self,
        rows: &TouchRows,
        placed: TouchFrame,
        robot: &Robot,
        _: &ParamSet,
        cfg: &pipeline::Config,
        _: &[usize],
        mut warnings: Vec<String>,
        back: pipeline::Back<'_>,
    ) -> Result<Identified> {
        let (planes, train, test) = (self.planes, &rows.train, &rows.test);
        let meta = &self.touches.meta;
        let u = robot.units;
        let chain0 = robot.chain();
        let TouchFrame {
            model,
            obs,
            free,
            gauge,
        } = placed;
        let elements = free.elements();
        let ne = elements.len();
        let unknowns = ne + model.dim();
        if train.len() < unknowns {
            return Err(Error::input(
            Location::file(&meta.source),
            format!(
                "{} training touches for {unknowns} unknowns ({ne} robot and {} plane parameters); touch the planes more often",
                train.len(),
                model.dim()
            ),
        ));
        }
        let x0 = {
            let mut x = vec![0.0; ne];
            x.extend_from_slice(&model.start);
            x
        };
        // Solve.
        if cfg.robust.loss != Loss::LeastSquares && cfg.solver != SolverKind::Lm {
            return Err(Error::Usage(format!(
            "--loss {} applies to --solver lm with --planes (the linear plane models have no per-touch residuals to weight)",
            cfg.robust.loss.name()
        )));
        }
        if let Some((a, b)) = duplicate_touch(train) {
            let at = |i: usize| {
                train
                    .meta
                    .lines
                    .get(i)
                    .map_or(format!("touch {}", i + 1), |l| format!("line {l}"))
            };
            let msg = format!(
                "{} repeats {} (same plane, same joints): a repeated touch adds no information{}",
                at(b),
                at(a),
                if cfg.solver == SolverKind::Linear {
                    ", and the linear plane models difference consecutive touches, so repeats give empty equations that make any answer fit; remove the repeated rows, or use --solver lm"
                } else {
                    " (it counts twice in the fit); remove the repeated rows if they are copies"
                }
            );
            if cfg.solver == SolverKind::Linear {
                return Err(Error::input(
                    crate::error::Location::file(&meta.source),
                    msg,
                ));
            }
            warnings.push(msg);
        }
        let solver = solvers::solver_for(
            cfg.solver,
            cfg.options.lm,
            linear_options(cfg),
            cfg.robust,
            planes,
        )?;
        let start = PlaneProblem {
            chain: &chain0,
            elements: elements.clone(),
            model: &model,
            data: train,
            gauge: gauge.clone(),
        };
        let solved = solver.solve(&start, &x0)?;
        let convergence = solver.convergence(&solved);
        let (stop, iterations) = (solved.solution.stop, solved.solution.iterations);
        let (x, final_model, robust_fit) = (solved.solution.x, solved.model, solved.robust);
        let (xk, y) = x.split_at(ne);
        let chain = chain0.perturbed(&elements, xk);
        // Normal equations at the answer (gauge row included, so the held scale does not make them
        // singular), for standard deviations and the condition number.
        let prob = PlaneProblem {
            chain: &chain0,
            elements: elements.clone(),
            model: &final_model,
            data: train,
            gauge: gauge.clone(),
        };
        let normal = normal_equations(&prob, &x);
        let (dev_after, all_after) =
            per_plane(&chain0, &elements, &final_model, train, &x, planes.len());
        let (dev_before, all_before) =
            per_plane(&chain0, &elements, &model, train, &x0, planes.len());
        let ssr: f64 = all_after.iter().map(|v| v * v).sum();
        let m = train.len();
        let sigma2 = if m > unknowns {
            ssr / (m - unknowns) as f64
        } else {
            f64::NAN
        };
        let inv = inverse_normal(&normal);
        let calibrated_vals = robot.with_chain_values(&chain);
        let parameters =
            ParameterEstimate::list(robot, &calibrated_vals, &free, inv.as_ref(), sigma2);
        let mut names = free.names();
        names.extend(final_model.names.iter().cloned());
        let correlated: Vec<Correlation> = match &inv {
            Some(c) => identifiability::correlated_pairs(c, &names, cfg.correlation_threshold)
                .into_iter()
                .filter(|(a, b, _)| !a.starts_with("plane.") && !b.starts_with("plane."))
                .map(|(a, b, r)| Correlation { a, b, r })
                .collect(),
            None => Vec::new(),
        };
        for c in &correlated {
            warnings.push(format!(
            "{} and {} are correlated ({:.4}): their estimates trade off against each other; touch the planes from more varied configurations or hold one with --params",
            c.a, c.b, c.r
        ));
        }
        let abs = |v: &[f64]| v.iter().map(|d| d.abs()).collect::<Vec<f64>>();
        let (norms_start, norms) = (abs(&all_before), abs(&all_after));
        let outlier_list = robust::find_outliers(&prob, &x, train.len(), &norms, cfg.robust.loss);
        let joints: Vec<&[f64]> = (0..train.len()).map(|i| train.joints(i)).collect();
        let names = free.names();
        let ending = pipeline::Ending {
            stop,
            norms_start: &norms_start,
            norms: &norms,
            robust_fit,
            rms: (rms(&all_before), rms(&all_after)),
            start: &chain0,
            chain: &chain,
            elements: &elements,
            names: &names,
            joints: &joints,
            outliers: &outlier_list,
            lines: &train.meta.lines,
            ids: train.meta.ids.as_ref(),
        };
        let (cond, observability) = pipeline::diagnostics(&normal, m);
        // Held-out touches.
        let test_dev = test.as_ref().map(|t| {
            let b = per_plane(&chain0, &elements, &model, t, &x0, planes.len());
            let a = per_plane(&chain0, &elements, &final_model, t, &x, planes.len());
            (b, a)
        });
        let lo = |v: f64| u.len_out(v);
        let plane_reports: Vec<PlaneReport> = planes
            .planes
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let (n, o) = final_model.plane(k, y);
                let td = test_dev.as_ref().filter(|(b, _)| !b.0[k].is_empty());
                PlaneReport {
                    label: p.label.clone(),
                    normal_known: matches!(
                        final_model.normals[final_model.group[k]],
                        NormalSpec::Known(_)
                    ),
                    offset_known: matches!(final_model.offsets[k], OffsetSpec::Known(_)),
                    normal: [n.x, n.y, n.z],
                    offset: lo(o),
                    before: Deviation::of(&dev_before[k]).scaled(lo),
                    after: Deviation::of(&dev_after[k]).scaled(lo),
                    test_before: td.map(|(b, _)| Deviation::of(&b.0[k]).scaled(lo)),
                    test_after: td.map(|(_, a)| Deviation::of(&a.0[k]).scaled(lo)),
                }
            })
            .collect();
        let fitted = pipeline::Fitted {
            measure: MeasureKind::Planes,
            solver: cfg.solver,
            frame: FrameStrategy::Planes,
            ending,
            iterations,
            parameters,
            unidentifiable: obs.unidentifiable.clone(),
            fit: Fit {
                count: m,
                rms_before: lo(rms(&all_before)),
                rms_after: lo(rms(&all_after)),
                condition_number: cond,
                rms_rotation_before: None,
                rms_rotation_after: None,
                equations: m,
                unknowns,
            },
            test: test_dev.as_ref().map(|(b, a)| TestFit {
                count: b.1.len(),
                rms_before: lo(rms(&b.1)),
                rms_after: lo(rms(&a.1)),
                rms_rotation_before: None,
                rms_rotation_after: None,
            }),
            orientation_weight: None,
            convergence,
            observability,
            correlated,
            warnings,
            late_warnings: Vec::new(),
            comparison: None,
            planes: Some(plane_reports),
            search: None,
            cv: None,
            ladder: None,
            calibrated: calibrated_vals,
            chain: chain.clone(),
            model: None,
        };
        back(fitted, &outlier_list, cfg)
    }
}

/// The first pair of touches (earlier, later) on the same plane with the same joints, if any.
fn duplicate_touch(t: &Touches) -> Option<(usize, usize)> {
    let mut seen: std::collections::HashMap<(usize, Vec<u64>), usize> =
        std::collections::HashMap::new();
    for i in 0..t.len() {
        let key = (
            t.plane[i],
            t.joints(i).iter().map(|v| v.to_bits()).collect(),
        );
        if let Some(&a) = seen.get(&key) {
            return Some((a, i));
        }
        seen.insert(key, i);
    }
    None
}

/// Per-plane lines of the summary.
/// The per-plane lines of a touch run's summary ([`pipeline::summary`] appends them).
pub(crate) fn plane_summary(r: &Report, robot: &Robot) -> String {
    let lu = robot.units.length.name();
    let dl = robot.units.decimals(crate::units::Quantity::Length, 6);
    let mut s =
        format!("deviation from each plane ({lu}; mean / std / max |d|), before -> after:\n");
    for p in r.planes.iter().flatten() {
        let what = match (p.normal_known, p.offset_known) {
            (true, true) => "given".to_string(),
            (true, false) => format!("normal given, offset identified {:.dl$}", p.offset),
            (false, true) => format!(
                "offset given, normal identified [{:.6}, {:.6}, {:.6}]",
                p.normal[0], p.normal[1], p.normal[2]
            ),
            (false, false) => format!(
                "identified: normal [{:.6}, {:.6}, {:.6}], offset {:.dl$}",
                p.normal[0], p.normal[1], p.normal[2], p.offset
            ),
        };
        s.push_str(&format!(
            "  {} ({} touches; {what}): {:.dl$} / {:.dl$} / {:.dl$} -> {:.dl$} / {:.dl$} / {:.dl$}",
            p.label,
            p.before.count,
            p.before.mean,
            p.before.std,
            p.before.max,
            p.after.mean,
            p.after.std,
            p.after.max
        ));
        if let (Some(b), Some(a)) = (&p.test_before, &p.test_after) {
            s.push_str(&format!(
                "; held out ({}): max {:.dl$} -> {:.dl$}",
                b.count, b.max, a.max
            ));
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::pipeline::Config;
    use crate::measure::planes::tests::{
        assert_scaled, paper_touches, puma, table4_robot, GENERAL, KNOWN, ORIENTED, TABLE4,
    };
    use crate::params;
    use crate::solve::lm::{self, LmOptions};
    use crate::units::Units;

    fn run_fit(text: &str, truth: &Robot, noise: f64, cfg: &Config) -> Identified {
        run_n(text, truth, 60, noise, cfg)
    }

    fn run_n(text: &str, truth: &Robot, n: usize, noise: f64, cfg: &Config) -> Identified {
        let r = puma();
        let sel = params::select(&r, None, "test").unwrap();
        let planes = Planes::from_toml_str(text, "p.toml", Units::default()).unwrap();
        let t = paper_touches(truth, n, noise, 5);
        identify_planes(&r, &sel, &planes, &t, cfg).unwrap()
    }

    fn held(o: &Identified) -> Vec<&str> {
        o.report
            .unidentifiable
            .iter()
            .map(|u| u.name.as_str())
            .collect()
    }

    #[test]
    fn lm_with_known_planes_recovers_all_23_parameters() {
        let truth = table4_robot();
        let o = run_fit(KNOWN, &truth, 0.0, &Config::default());
        assert!(o.report.converged);
        assert!(held(&o).is_empty(), "{:?}", held(&o));
        assert_eq!(o.report.parameters.len(), 23);
        for (name, _) in TABLE4 {
            let (a, b) = (
                o.calibrated.get_param(name).unwrap(),
                truth.get_param(name).unwrap(),
            );
            let angle =
                name.starts_with("alpha") || name.starts_with("theta") || name.starts_with("beta");
            let tol = if angle { 1e-6_f64.to_degrees() } else { 1e-6 };
            assert!((a - b).abs() < tol, "{name}: {a} vs {b}");
        }
        assert!(o.report.fit.rms_after < 1e-8, "{}", o.report.fit.rms_after);
        assert!(o.report.fit.rms_before > 1.0);
    }

    #[test]
    fn lm_with_unknown_offsets_holds_scale_and_d1_and_does_not_drift() {
        let truth = table4_robot();
        let o = run_fit(ORIENTED, &truth, 0.0, &Config::default());
        assert!(o.report.converged, "{}", o.summary);
        assert_eq!(held(&o), ["scale", "d1"]);
        let k = o.calibrated.get_param("d4").unwrap() / truth.get_param("d4").unwrap();
        // The overall size is held: the common factor is within the lengths' relative errors.
        assert!((k - 1.0).abs() < 5e-3, "{k}");
        let c = o.calibrated.get_param("d1").unwrap() - k * truth.get_param("d1").unwrap();
        assert_scaled(&o.calibrated, &truth, k, c, 1e-6, &[]);
        // The z plane's identified offset absorbs d1 and the scale.
        let z = &o.report.planes.as_ref().unwrap()[2];
        assert!((z.offset - (k * -450.0 + c)).abs() < 1e-6, "{}", z.offset);
    }

    #[test]
    fn lm_general_model_holds_theta1_too() {
        let truth = table4_robot();
        let o = run_fit(GENERAL, &truth, 0.0, &Config::default());
        assert!(o.report.converged, "{}", o.summary);
        assert_eq!(held(&o), ["scale", "theta1", "d1"]);
        let k = o.calibrated.get_param("d4").unwrap() / truth.get_param("d4").unwrap();
        let c = o.calibrated.get_param("d1").unwrap() - k * truth.get_param("d1").unwrap();
        let dt = truth.get_param("theta1").unwrap() - o.calibrated.get_param("theta1").unwrap();
        let turned = truth.with_errors([("theta1", -dt)]).unwrap();
        assert_scaled(&o.calibrated, &turned, k, c, 1e-6, &[]);
    }

    #[test]
    fn plain_lm_without_the_gauge_shrinks_the_robot() {
        // The mechanism the scale gauge prevents: with probe noise and no length known, least
        // squares lowers the sum of squares by making the robot smaller.
        let r = puma();
        let truth = table4_robot();
        let sel = params::select(&r, None, "test").unwrap();
        let planes = Planes::from_toml_str(ORIENTED, "p.toml", Units::default()).unwrap();
        let t = paper_touches(&truth, 60, 0.05, 5);
        let chain = r.chain();
        let model = PlaneModel::new(&planes, &t, &chain);
        let obs = observe::analyse(&chain, &sel, &planes, &t, &model);
        let keep: Vec<usize> = (0..sel.len()).filter(|i| !obs.held.contains(i)).collect();
        let free = sel.subset(&keep);
        let mk = |gauge: Option<Vec<f64>>| {
            let prob = PlaneProblem {
                chain: &chain,
                elements: free.elements(),
                model: &model,
                data: &t,
                gauge,
            };
            let sol = lm::solve(&prob, &prob.start(), &LmOptions::default()).unwrap();
            let cal = r.with_chain_values(&chain.perturbed(&free.elements(), &sol.x[..free.len()]));
            cal.get_param("d4").unwrap() / truth.get_param("d4").unwrap()
        };
        let held_scale = mk(obs
            .scale
            .as_ref()
            .map(|s| keep.iter().map(|&i| s.row[i]).collect()));
        let plain = mk(None);
        assert!((held_scale - 1.0).abs() < 5e-3, "{held_scale}");
        assert!(plain < 0.9, "plain LM kept the size: factor {plain}");
    }

    #[test]
    fn held_out_touches_deviate_by_the_probe_noise() {
        let truth = table4_robot();
        let noise = 0.01;
        for text in [KNOWN, ORIENTED] {
            let cfg = Config {
                train: Some(2.0 / 3.0),
                seed: 4,
                ..Config::default()
            };
            // 60 training touches per plane as in the paper, 30 held out.
            let o = run_n(text, &truth, 90, noise, &cfg);
            assert!(o.report.converged);
            let t = o.report.test.as_ref().unwrap();
            assert!(t.rms_before > 1.0, "{}", t.rms_before);
            assert!(t.rms_after < 1.3 * noise, "{} (noise {noise})", t.rms_after);
            for p in o.report.planes.as_ref().unwrap() {
                let a = p.test_after.unwrap();
                assert!(a.max < 4.5 * noise, "{}: {}", p.label, a.max);
            }
        }
    }

    #[test]
    fn linear_solver_through_the_pipeline() {
        let truth = table4_robot();
        let cfg = Config {
            solver: SolverKind::Linear,
            ..Config::default()
        };
        let o = run_fit(KNOWN, &truth, 0.0, &cfg);
        assert!(o.report.converged);
        assert!(o.report.fit.rms_after < 1e-8, "{}", o.report.fit.rms_after);
        let o = run_fit(GENERAL, &truth, 0.0, &cfg);
        assert!(o.report.fit.rms_after < 1e-8, "{}", o.report.fit.rms_after);
        // Identified planes: x stays perpendicular to base x up to theta1's held turn.
        let x = &o.report.planes.as_ref().unwrap()[0];
        assert!(x.normal[0].abs() > 0.999, "{:?}", x.normal);
    }
}
