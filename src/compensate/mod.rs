//! Compensation: turn target poses (or a nominal joint program) into commands that make the real
//! robot arrive, given its calibrated model and the nominal model its controller runs.
//!
//! Two methods (docs/compensate.md has the decisions in full):
//!
//! - [`Method::Joint`]: the joints that bring the *calibrated* model to the target, by damped
//!   least-squares inverse kinematics started in the configuration of the nearest previous row.
//!   This is Zhong and Lewis's joint compensation by the iterative inverse Jacobian (Section 4 of
//!   "Autonomous robot calibration using a trigger probe": start from the nominal joints, iterate
//!   `q <- q + J^+ (x_target - x_calibrated(q))`); Levenberg-Marquardt damping makes it robust
//!   near singularities.
//! - [`Method::Pose`]: pose redefinition (Motta et al., Eq. 7): the Cartesian target to send to a
//!   controller that runs the *nominal* model so that the real robot reaches the desired pose.
//!   [`Redefinition::Linear`] is the paper's form, `P_c = P_d Tx(-dx) Ty(-dy) Tz(-dz) Rx(-phx)
//!   Ry(-phy) Rz(-phz)` with the pose error `(d, ph)` the calibrated model predicts at the
//!   controller's joints for `P_d`; [`Redefinition::Exact`] iterates the calibrated model's
//!   inverse kinematics to the joints `q*` that reach `P_d` and sends `P_c = FK_nominal(q*)`, the
//!   fixed point of Eq. 7 (the controller's own inverse kinematics of `P_c` returns `q*`).
//!
//! Every result carries the residual the calibrated model predicts and a [`Status`]; nothing is
//! clamped to the joint limits.

pub mod folded;
pub mod stream;
pub mod urscript;

use crate::kinematics::{rpy_from_matrix, Frame, Op};
use crate::robot::{JointType, Robot};
use folded::{Folded, IkSolver, Reached, Settings};
use rand::SeedableRng;

/// How targets are compensated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Joints for the calibrated model (Zhong and Lewis).
    Joint,
    /// Cartesian targets for a nominal controller (Motta et al. Eq. 7).
    Pose(Redefinition),
}

/// Which form of pose redefinition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Redefinition {
    /// The paper's one-step linearised correction, Motta et al. Eq. (7).
    Linear,
    /// The exact fixed point of Eq. (7), by iterated inverse kinematics of the calibrated model.
    Exact,
}

impl Method {
    /// The name written in outputs: `joint`, `pose-linear` or `pose-exact`.
    pub fn name(self) -> &'static str {
        match self {
            Method::Joint => "joint",
            Method::Pose(Redefinition::Linear) => "pose-linear",
            Method::Pose(Redefinition::Exact) => "pose-exact",
        }
    }
}

/// The verdict on one target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Status {
    /// Reached within tolerance and within the joint limits.
    Ok,
    /// Reached within tolerance, but some joint is outside its limits (reported, not clamped).
    BeyondLimits,
    /// No joints reaching the target were found in the configuration of the previous row
    /// (outside the workspace, or only reachable in another configuration).
    Unreachable,
}

impl Status {
    /// The word written in the `status` column.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::BeyondLimits => "beyond-limits",
            Status::Unreachable => "unreachable",
        }
    }
}

/// One target to compensate (internal units: mm, rad).
#[derive(Debug, Clone, Copy)]
pub enum Goal<'a> {
    /// A pose in the calibrated model's world frame, with the row's joints as start guess if
    /// it gave them.
    Pose {
        /// The desired tool pose.
        target: Frame,
        /// Start guess for the inverse kinematics.
        start: Option<&'a [f64]>,
    },
    /// A row of a nominal joint program: the target is where the nominal model believed the tool
    /// was, placed at the calibrated base; the program's joints are the start guess.
    Program(&'a [f64]),
}

/// The result for one target. The joints (for [`Method::Joint`]) are in
/// [`Compensator::joints`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The verdict.
    pub status: Status,
    /// Distance between the target and where the calibrated model predicts the tool arrives (mm).
    pub residual: f64,
    /// Angle between the target orientation and the predicted one (rad).
    pub residual_angle: f64,
    /// For [`Method::Pose`]: the pose to send to the nominal controller, in its (the nominal
    /// model's) world frame. The identity for [`Method::Joint`].
    pub command: Frame,
    /// Whether the answer needed a fresh multi-start search because tracking from the start
    /// failed: its configuration may differ from the start's.
    pub searched: bool,
}

/// Position residual (mm) within which a target counts as reached.
pub const REACHED_POSITION: f64 = 1e-6;
/// Orientation residual (rad) within which a target counts as reached.
pub const REACHED_ROTATION: f64 = 1e-9;

/// Joint motion (rad or mm) of a direct solve beyond which the solve is repeated along a path
/// from the previous pose, so that the configuration is kept.
const JUMP: f64 = 1.0;

/// Millimetres of prismatic joint motion that count as one radian in [`JUMP`].
const JUMP_LENGTH: f64 = 100.0;

/// Most passes of the exact pose redefinition's fixed-point iteration through the controller's
/// inverse kinematics (a redundant arm needs a few; a 6-axis arm closes in the first).
const FIXED_POINT_PASSES: usize = 50;

/// Passes of the link-tilt loop of [`Compensator::solve_with_model`] at most.
const TILT_PASSES: usize = 20;

/// Number of deterministic starts of the first-row search.
const MULTI_STARTS: usize = 64;

/// Joint motion (rad, or [`JUMP_LENGTH`] mm per rad for a prismatic joint) within which the
/// exact pose redefinition of an arm of at most six joints takes the calibrated solve straight
/// from the row's start, without the nominal solve for the desired pose (see
/// [`Compensator::near_solve`]).
const NEAR: f64 = 0.1;

/// Most iterations of [`Compensator::near_solve`]'s solve; one that needs more is done the long
/// way.
const NEAR_ITERATIONS: usize = 10;

/// Reached: the position within [`REACHED_POSITION`], and the orientation within
/// [`REACHED_ROTATION`] or, for an arm of fewer than six joints, as near as the arm allows.
fn reached(r: &Reached) -> bool {
    r.position <= REACHED_POSITION && (r.rotation <= REACHED_ROTATION || r.orientation_limited)
}

/// The compensation engine: both models folded, the method, the configuration carried from row to
/// row, and the solver's work space. One per stream; rows are processed in order.
#[derive(Debug, Clone)]
pub struct Compensator {
    cal: Folded,
    nom: Folded,
    /// Calibrated world frame to the nominal (controller) world frame: `B_nom B_cal^-1`.
    to_nominal: Frame,
    from_nominal: Frame,
    limits: Vec<Option<[f64; 2]>>,
    revolute: Vec<bool>,
    method: Method,
    settings: Settings,
    solver: IkSolver,
    first: Option<Vec<f64>>,
    prev: Option<Vec<f64>>,
    starts: Vec<Vec<f64>>,
    q: Vec<f64>,
    q0: Vec<f64>,
    qd: Vec<f64>,
    qtmp: Vec<f64>,
    searched: bool,
    /// The calibrated robot's non-geometric terms: its chain is solved for the effective joints,
    /// which are then turned into commands ([`crate::model::ErrorModel::commanded`]).
    model: Option<crate::model::ErrorModel>,
    /// The calibrated chain, unfolded: where the error model's link tilts are turned in.
    cal_chain: crate::kinematics::Chain,
    /// Rows compensated so far, and per joint (0-based) how many commands lay outside the range
    /// its error maps were fitted on: (count, first row 0-based, range).
    rows: usize,
    outside: std::collections::BTreeMap<usize, (usize, usize, [f64; 2])>,
    /// The payload of the current target ([`Compensator::set_payload`]).
    payload: Option<crate::model::compliance::Payload>,
    /// Whether the exact pose redefinition may take [`Compensator::near_solve`] (always, but
    /// for the tests that compare it with the long way).
    near_solves: bool,
}

/// Whether joints `q` are within `limits`, after moving revolute joints by whole turns into
/// their range where that is possible (the same pose, not a clamp).
fn wrap_into(limits: &[Option<[f64; 2]>], revolute: &[bool], q: &mut [f64]) -> bool {
    let mut inside = true;
    for (j, v) in q.iter_mut().enumerate() {
        if let Some([lo, hi]) = limits[j] {
            if *v >= lo && *v <= hi {
                continue;
            }
            if revolute[j] {
                let tau = std::f64::consts::TAU;
                let k = ((lo - *v) / tau).ceil();
                let w = *v + k * tau;
                if w <= hi {
                    *v = w;
                    continue;
                }
            }
            inside = false;
        }
    }
    inside
}

/// The remaining error of `chain` at `q` against `target`.
fn reach_of(chain: &Folded, target: &Frame, q: &[f64]) -> Reached {
    let (dp, dr) = folded::pose_error(&chain.fk(q), target);
    Reached {
        position: dp.norm(),
        rotation: dr.norm(),
        iterations: 0,
        orientation_limited: false,
    }
}

/// Interpolate between two frames: straight line for the position, constant-rate rotation about
/// one axis for the orientation.
pub fn interpolate(a: &Frame, b: &Frame, t: f64) -> Frame {
    let v = crate::kinematics::rotation_vector(&(a.r.transpose() * b.r));
    let r = nalgebra::Rotation3::new(v * t).into_inner();
    Frame {
        r: a.r * r,
        p: a.p + (b.p - a.p) * t,
    }
}

impl Compensator {
    /// An engine for the calibrated robot `cal` and the nominal robot `nom` (the controller's
    /// model; pass the calibrated robot again when there is none, which only [`Method::Joint`] on
    /// pose targets allows). `first` is the start of the first row that gives no joints (internal
    /// units); without it the first row is found by a deterministic multi-start search (see
    /// [`Compensator::search`]). The joint counts must agree (the caller checks and reports).
    pub fn new(cal: &Robot, nom: &Robot, method: Method, first: Option<Vec<f64>>) -> Compensator {
        assert_eq!(cal.dof(), nom.dof(), "joint counts checked by the caller");
        let n = cal.dof();
        let folded = |r: &Robot| Folded::new(&r.chain()).expect("robot chains keep joint order");
        let to_nominal = nom.base_frame().compose(&cal.base_frame().inverse());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x6b696e63616c);
        let mut starts = vec![vec![0.0; n]];
        starts.extend(crate::simulate::random_configurations(
            cal,
            MULTI_STARTS - 1,
            &mut rng,
        ));
        Compensator {
            cal: folded(cal),
            nom: folded(nom),
            to_nominal,
            from_nominal: to_nominal.inverse(),
            limits: cal.limits_internal(),
            revolute: cal
                .joints
                .iter()
                .map(|j| j.kind == JointType::Revolute)
                .collect(),
            method,
            settings: Settings::default(),
            solver: IkSolver::new(n),
            first,
            prev: None,
            starts,
            q: vec![0.0; n],
            q0: vec![0.0; n],
            qd: vec![0.0; n],
            qtmp: vec![0.0; n],
            searched: false,
            model: crate::model::record::kinematics(cal).model,
            cal_chain: cal.chain(),
            rows: 0,
            outside: std::collections::BTreeMap::new(),
            payload: None,
            near_solves: true,
        }
    }

    /// The payload of the targets that follow (a target file's `payload` columns; `None`: the
    /// calibrated robot file's `[model.payload]`): the deflection the inverse takes out is the
    /// one under this load.
    pub fn set_payload(&mut self, payload: Option<crate::model::compliance::Payload>) {
        self.payload = payload;
    }

    /// Whether a target's payload changes what the calibrated model computes.
    pub fn uses_payload(&self) -> bool {
        self.model
            .as_ref()
            .is_some_and(crate::model::ErrorModel::uses_payload)
    }

    /// Where the calibrated robot's tool arrives at commanded joints `q`: its chain, with its
    /// error model (maps, compliance, link tilts) when it has one.
    fn cal_fk(&self, q: &[f64]) -> Frame {
        match &self.model {
            Some(m) => m.fk_with(&self.cal_chain, q, self.payload.as_ref()),
            None => self.cal.fk(q),
        }
    }

    /// The remaining error of the calibrated robot (with its error model) at commands `q`.
    fn cal_reach(&self, target: &Frame, q: &[f64]) -> Reached {
        let (dp, dr) = folded::pose_error(&self.cal_fk(q), target);
        Reached {
            position: dp.norm(),
            rotation: dr.norm(),
            iterations: 0,
            orientation_limited: false,
        }
    }

    /// The commands that bring the calibrated robot, error model included, to `target`, from
    /// the start in `q`: the calibrated chain's inverse kinematics gives the effective joints
    /// `q_eff`, and the commands are the fixed point `q_cmd = q_eff - dq(q_cmd)`
    /// ([`crate::model::ErrorModel::commanded`]). With link tilts, the tilts at `q_cmd` are turned
    /// into the chain and both solved again until `q_cmd` settles to 1e-12 (a contraction: the
    /// tilts change far less than the commands; at most [`TILT_PASSES`]). Returns the solve's
    /// remaining error, replaced by where the commands really arrive, and whether the inverse
    /// converged.
    fn solve_with_model(&mut self, target: &Frame, q: &mut [f64]) -> (Reached, bool) {
        let r = self.track(false, target, q);
        self.apply_model(r, target, q)
    }

    /// The error-model part of [`Compensator::solve_with_model`], after the calibrated chain's
    /// solve `r` left the effective joints in `q`.
    fn apply_model(&mut self, mut r: Reached, target: &Frame, q: &mut [f64]) -> (Reached, bool) {
        let Some(m) = self.model.take() else {
            return (r, true);
        };
        let load = self.payload;
        let load = load.as_ref();
        let mut converged = m.commanded_with(q, load);
        if !m.tilts.is_empty() && reached(&r) {
            let mut qe = vec![0.0; q.len()];
            converged = false;
            for _ in 0..TILT_PASSES {
                let tilted = m.tilted_chain_with(&self.cal_chain, q, load);
                let Some(folded) = Folded::new(&tilted) else {
                    break;
                };
                // Effective joints of the tilted chain, from those the commands stand for.
                qe.copy_from_slice(&m.effective_with(q, load));
                let rs = self.solver.solve(&folded, target, &mut qe, &self.settings);
                let before = q.to_vec();
                q.copy_from_slice(&qe);
                let ok = m.commanded_with(q, load) && reached(&rs);
                let step = q
                    .iter()
                    .zip(&before)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                if ok && step <= 1e-12 {
                    converged = true;
                    break;
                }
            }
        }
        self.model = Some(m);
        let arrived = self.cal_reach(target, q);
        r.position = arrived.position;
        r.rotation = arrived.rotation;
        (r, converged)
    }

    /// Largest joint motion between `a` and `b`, a prismatic joint counted in units of
    /// [`JUMP_LENGTH`].
    fn motion(&self, a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .zip(&self.revolute)
            .map(|((a, b), rev)| (a - b).abs() / if *rev { 1.0 } else { JUMP_LENGTH })
            .fold(0.0, f64::max)
    }

    /// The exact pose redefinition's calibrated solve straight from the row's start in `q`, for
    /// an arm of at most six joints, when that is what the long way (the nominal solve for the
    /// desired pose, then the calibrated solve from its answer) finds too: the direct solve must
    /// reach the target within [`NEAR_ITERATIONS`], move no joint by more than [`NEAR`] and end
    /// within the joint limits. The nominal and the calibrated model differ by calibration errors
    /// (millimetres, milliradians), so from a start this near both solves stay in the start's
    /// configuration and the calibrated answer is the same solution; the nominal solve only
    /// served to start the calibrated one (`--method joint` tracks the same way). Returns the
    /// solve's result as [`Compensator::solve_with_model`] gives it (its solve then is this one:
    /// no fallback of [`Compensator::track`] would have run), or `None` with `q` restored.
    fn near_solve(&mut self, target: &Frame, q: &mut [f64]) -> Option<(Reached, bool)> {
        self.qtmp.copy_from_slice(q);
        let attempt = Settings {
            max_iterations: NEAR_ITERATIONS,
            ..self.settings
        };
        let r = self.solver.solve(&self.cal, target, q, &attempt);
        // Ended before the cap: the iterates are those of the full solve.
        let mut ok =
            r.iterations < NEAR_ITERATIONS && reached(&r) && self.motion(q, &self.qtmp) <= NEAR;
        if ok {
            let mut probe = std::mem::take(&mut self.q0);
            probe.copy_from_slice(q);
            ok = self.wrap_into_limits(&mut probe);
            self.q0 = probe;
        }
        if !ok {
            q.copy_from_slice(&self.qtmp);
            return None;
        }
        Some(self.apply_model(r, target, q))
    }

    /// Count a row's commands `q` against the fitted ranges of the error maps.
    fn note_ranges(&mut self, q: &[f64]) {
        let row = self.rows;
        self.rows += 1;
        let Some(m) = &self.model else { return };
        for (j, r) in m.outside(q) {
            self.outside.entry(j).or_insert((0, row, r)).0 += 1;
        }
    }

    /// Warnings for the commands that lay outside the joint ranges the calibrated robot's error
    /// maps were fitted on (where the maps are left out: geometry, compliance and tilts stay),
    /// one per joint, naming the range, the count and the first row (1-based, of `source`).
    pub fn range_warnings(&self, robot: &Robot, source: &str) -> Vec<String> {
        crate::model::record::range_warning_lines(robot, &self.outside, source)
    }

    /// The method in use.
    pub fn method(&self) -> Method {
        self.method
    }

    /// Joints of the last outcome (internal units): for [`Method::Joint`] the compensated joints;
    /// for [`Method::Pose`] the joints the nominal controller is predicted to use for the command.
    pub fn joints(&self) -> &[f64] {
        &self.q
    }

    /// A copy of this engine for rows that come `skip` rows after the next one, where every row
    /// from the next on gives its start joints (so none depends on the rows before it): the two
    /// can compensate their rows at the same time, and [`Compensator::join`] then takes the
    /// copy's state back as if one engine had done every row in order.
    pub fn fork(&self, skip: usize) -> Compensator {
        let mut later = self.clone();
        later.rows += skip;
        later.prev = None;
        later.outside.clear();
        later
    }

    /// [`Compensator::fork`] into an existing copy `later` (made from this engine by `clone`
    /// or an earlier fork), without allocating: the same state as `fork(skip)` gives.
    pub fn fork_into(&self, later: &mut Compensator, skip: usize) {
        later.rows = self.rows + skip;
        later.prev = None;
        later.outside.clear();
        later.payload = self.payload;
        later.q.copy_from_slice(&self.q);
    }

    /// [`Compensator::join`] from a copy that is kept for the next [`Compensator::fork_into`].
    pub fn join_from(&mut self, later: &mut Compensator) {
        self.rows = later.rows;
        self.q.copy_from_slice(&later.q);
        if let Some(p) = &later.prev {
            match &mut self.prev {
                Some(s) => s.copy_from_slice(p),
                None => self.prev = Some(p.clone()),
            }
        }
        for (j, (count, first, range)) in std::mem::take(&mut later.outside) {
            self.outside
                .entry(j)
                .and_modify(|e| e.0 += count)
                .or_insert((count, first, range));
        }
    }

    /// Take back the state of a [`Compensator::fork`] copy once this engine has done the rows
    /// before the copy's: the row count, the last row's joints, the last reached configuration and the range
    /// counts.
    pub fn join(&mut self, later: Compensator) {
        self.rows = later.rows;
        self.q = later.q;
        if later.prev.is_some() {
            self.prev = later.prev;
        }
        for (j, (count, first, range)) in later.outside {
            self.outside
                .entry(j)
                .and_modify(|e| e.0 += count)
                .or_insert((count, first, range));
        }
    }

    /// Forget the configuration carried from previous rows.
    pub fn reset(&mut self) {
        self.prev = None;
    }

    /// Whether joints `q` are within the limits, after moving revolute joints by whole turns
    /// into their range where that is possible (the same pose, not a clamp).
    fn wrap_into_limits(&self, q: &mut [f64]) -> bool {
        wrap_into(&self.limits, &self.revolute, q)
    }

    /// Solve `model.fk(q) = target` from `q` (the start on entry) with
    /// [`Compensator::track_in_configuration`]; when the answer is beyond the joint limits, a
    /// solution within them, the nearest to the start, is preferred if a search finds one.
    /// Returns the remaining error.
    fn track(&mut self, nominal: bool, target: &Frame, q: &mut [f64]) -> Reached {
        let r = self.track_in_configuration(nominal, target, q);
        if !reached(&r) {
            return r;
        }
        self.qtmp.copy_from_slice(q);
        let mut probe = std::mem::take(&mut self.qtmp);
        let inside = self.wrap_into_limits(&mut probe);
        self.qtmp = probe;
        if inside {
            return r;
        }
        // Reached, but beyond the limits in this configuration. A redundant arm first moves
        // along its self-motion towards the middle of its limits (same configuration family).
        if self.centre(nominal, target, q) {
            return reach_of(self.chain(nominal), target, q);
        }
        // Otherwise prefer a solution within the limits, the nearest to the start.
        let near = self.q0.clone();
        let mut found = near.clone();
        if self.search_near(nominal, target, &near, &mut found) && self.wrap_into_limits(&mut found)
        {
            let chain = if nominal { &self.nom } else { &self.cal };
            let rs = self.solver.solve(chain, target, &mut found, &self.settings);
            if reached(&rs) && self.wrap_into_limits(&mut found) {
                q.copy_from_slice(&found);
                self.searched = true;
                return rs;
            }
        }
        r
    }

    fn chain(&self, nominal: bool) -> &Folded {
        if nominal {
            &self.nom
        } else {
            &self.cal
        }
    }

    /// For a redundant arm (more than six joints) whose `q` reaches `target` beyond the joint
    /// limits: self-motion towards the middle of the limits ([`IkSolver::centre`]). On success `q`
    /// is replaced (revolute joints moved by whole turns into range) and true returned.
    fn centre(&mut self, nominal: bool, target: &Frame, q: &mut [f64]) -> bool {
        if q.len() <= 6 {
            return false;
        }
        let mut trial = q.to_vec();
        let chain = if nominal { &self.nom } else { &self.cal };
        let (limits, revolute) = (&self.limits, &self.revolute);
        let inside = |v: &mut [f64]| wrap_into(limits, revolute, v);
        let r = self
            .solver
            .centre(chain, target, &mut trial, &self.settings, limits, inside);
        if reached(&r) && wrap_into(limits, revolute, &mut trial) {
            q.copy_from_slice(&trial);
            true
        } else {
            false
        }
    }

    /// Solve `model.fk(q) = target` from `q`, keeping the configuration: a direct solve first;
    /// when it fails or moves a joint by more than [`JUMP`] (1 rad, or 100 mm for a prismatic
    /// joint), the solve is repeated along a path
    /// of poses from where the start puts the tool to the target, and the path's answer is
    /// preferred when it arrives; when neither arrives, a fresh search nearest to the start.
    /// Returns the remaining error.
    fn track_in_configuration(&mut self, nominal: bool, target: &Frame, q: &mut [f64]) -> Reached {
        let chain = if nominal { &self.nom } else { &self.cal };
        self.q0.copy_from_slice(q);
        let r = self.solver.solve(chain, target, q, &self.settings);
        // A prismatic joint counts in units of JUMP_LENGTH.
        let jump = q
            .iter()
            .zip(&self.q0)
            .zip(&self.revolute)
            .map(|((a, b), rev)| (a - b).abs() / if *rev { 1.0 } else { JUMP_LENGTH })
            .fold(0.0, f64::max);
        if reached(&r) && jump <= JUMP {
            return r;
        }
        // Continuation along the path from the start's pose to the target.
        let from = chain.fk(&self.q0);
        let (dp, dr) = folded::pose_error(&from, target);
        let steps = ((dp.norm() / 50.0).max(dr.norm() / 0.15).ceil() as usize).clamp(2, 200);
        self.qtmp.copy_from_slice(&self.q0);
        let loose = Settings {
            max_iterations: 20,
            tol_position: 1e-6,
            tol_rotation: 1e-9,
            ..self.settings
        };
        let mut ok = true;
        for k in 1..steps {
            let via = interpolate(&from, target, k as f64 / steps as f64);
            let rv = self.solver.solve(chain, &via, &mut self.qtmp, &loose);
            if rv.position > 1e-3 || rv.rotation > 1e-6 {
                ok = false;
                break;
            }
        }
        let mut best = r;
        if ok {
            let rc = self
                .solver
                .solve(chain, target, &mut self.qtmp, &self.settings);
            if reached(&rc) || rc.position < r.position {
                q.copy_from_slice(&self.qtmp);
                best = rc;
            }
        }
        if reached(&best) {
            return best;
        }
        // Last resort: a fresh search, nearest to the start (the configuration may change).
        let near = self.q0.clone();
        let mut found = near.clone();
        if self.search_near(nominal, target, &near, &mut found) {
            let chain = if nominal { &self.nom } else { &self.cal };
            let rs = self.solver.solve(chain, target, &mut found, &self.settings);
            if reached(&rs) {
                q.copy_from_slice(&found);
                self.searched = true;
                return rs;
            }
        }
        best
    }

    /// The first row's start when it gives no joints and there is no `first` start: the
    /// nominal model's inverse kinematics from 64 deterministic starts (the zero position and 63
    /// seeded configurations within the limits), keeping the solution within the joint limits
    /// closest to the zero position (see [`Compensator::search_near`]). `q` receives it; returns
    /// whether any start reached the target (if none, `q` is the zero position).
    pub fn search(&mut self, target_nominal: &Frame, q: &mut [f64]) -> bool {
        let zero = vec![0.0; q.len()];
        if !self.search_near(true, target_nominal, &zero, q) {
            q.copy_from_slice(&zero);
            return false;
        }
        true
    }

    /// Solve the inverse kinematics of the nominal (`nominal`) or calibrated model from the 64
    /// deterministic starts and from `near`, and keep, among the solutions that reach the target,
    /// the one within the joint limits closest to `near` (root sum of squares of the joint
    /// differences, revolute joints moved by whole turns into their range); failing that the
    /// closest outside the limits. `q` receives it when found.
    pub fn search_near(
        &mut self,
        nominal: bool,
        target: &Frame,
        near: &[f64],
        q: &mut [f64],
    ) -> bool {
        let mut best: Option<(bool, f64)> = None;
        let quick = Settings {
            max_iterations: 40,
            ..self.settings
        };
        let mut trial = vec![0.0; q.len()];
        // Solutions reached outside the limits, with their distance from `near`: a redundant
        // arm may move along its self-motion from one of them into the limits.
        let mut outside: Vec<(f64, Vec<f64>)> = Vec::new();
        for s in 0..=self.starts.len() {
            trial.copy_from_slice(if s == 0 { near } else { &self.starts[s - 1] });
            let chain = if nominal { &self.nom } else { &self.cal };
            let r = self.solver.solve(chain, target, &mut trial, &quick);
            if !reached(&r) {
                continue;
            }
            let inside = self.wrap_into_limits(&mut trial);
            let dist = trial
                .iter()
                .zip(near)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>();
            if !inside && q.len() > 6 {
                outside.push((dist, trial.clone()));
            }
            let better = match best {
                None => true,
                Some((bi, bd)) => (inside && !bi) || (inside == bi && dist < bd - 1e-12),
            };
            if better {
                best = Some((inside, dist));
                q.copy_from_slice(&trial);
            }
        }
        if let Some((false, _)) = best {
            // Nearest first; the first that self-motion brings inside wins.
            outside.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (_, mut cand) in outside {
                if self.centre(nominal, target, &mut cand) {
                    q.copy_from_slice(&cand);
                    break;
                }
            }
        }
        best.is_some()
    }

    /// Where the controller's joints for a nominal-frame target start: the row's joints, else the
    /// nearest previous row's answer, else `--start`, else [`Compensator::search`].
    fn start_for(&mut self, start: Option<&[f64]>, target_nominal: &Frame, q: &mut [f64]) {
        if let Some(s) = start {
            q.copy_from_slice(s);
        } else if let Some(p) = &self.prev {
            q.copy_from_slice(p);
        } else if let Some(f) = &self.first {
            q.copy_from_slice(f);
        } else {
            self.search(target_nominal, q);
        }
    }

    /// Compensate one target. Rows must come in program order: each row without joints starts
    /// from the nearest previous row that was reached within the limits. [`Method::Joint`] is
    /// Zhong and Lewis's joint compensation (Section 4); [`Method::Pose`] is Motta et al.'s pose
    /// redefinition, Eq. (7), linear or at its exact fixed point.
    pub fn compensate(&mut self, goal: Goal) -> Outcome {
        // Desired pose in the calibrated world (`target`) and in the controller's frame.
        let (target, target_nom, start, program) = match goal {
            Goal::Pose { target, start } => {
                (target, self.to_nominal.compose(&target), start, false)
            }
            Goal::Program(q) => {
                let tn = self.nom.fk(q);
                (self.from_nominal.compose(&tn), tn, Some(q), true)
            }
        };
        let mut q = std::mem::take(&mut self.q);
        self.searched = false;
        let mut out = match self.method {
            Method::Joint => {
                self.start_for(start, &target_nom, &mut q);
                let (r, converged) = if self.model.is_some() {
                    // The joints the calibrated chain needs, turned into the commands the error
                    // model turns into them; the residual is where the commands really arrive.
                    self.solve_with_model(&target, &mut q)
                } else {
                    (self.track(false, &target, &mut q), true)
                };
                let mut status = self.verdict(&r, &mut q);
                if status == Status::Ok && !converged {
                    status = Status::Unreachable;
                }
                Outcome {
                    status,
                    residual: r.position,
                    residual_angle: r.rotation,
                    command: Frame::identity(),
                    searched: false,
                }
            }
            Method::Pose(form) => {
                let mut qd = std::mem::take(&mut self.qd);
                // The controller's joints for the desired pose.
                self.start_for(start, &target_nom, &mut qd);
                // The exact form on an arm of at most six joints: the calibrated solve straight
                // from the start when it stays near ([`Compensator::near_solve`]).
                let direct = form == Redefinition::Exact && q.len() <= 6 && self.near_solves;
                let near = if direct && !program {
                    q.copy_from_slice(&qd);
                    self.near_solve(&target, &mut q)
                } else {
                    None
                };
                let rd = if program || near.is_some() {
                    Reached {
                        position: 0.0,
                        rotation: 0.0,
                        iterations: 0,
                        orientation_limited: false,
                    }
                } else {
                    self.track(true, &target_nom, &mut qd)
                };
                let mut failed = !reached(&rd);
                // The least orientation error the calibrated arm allows at the target (zero for
                // six joints or more; an arm of fewer cannot have every orientation).
                let mut least_rotation = 0.0;
                let command = match form {
                    Redefinition::Linear => {
                        // Motta Eq. (7): the pose error the calibrated model predicts at qd, in
                        // the tool frame, undone in the paper's element order.
                        let actual = self.cal_fk(&qd);
                        let e = target.inverse().compose(&actual);
                        let ph = rpy_from_matrix(&e.r);
                        let mut c = target_nom;
                        c.apply(Op::Tx, -e.p.x);
                        c.apply(Op::Ty, -e.p.y);
                        c.apply(Op::Tz, -e.p.z);
                        c.apply(Op::Rx, -ph[0]);
                        c.apply(Op::Ry, -ph[1]);
                        c.apply(Op::Rz, -ph[2]);
                        c
                    }
                    Redefinition::Exact => {
                        let (r, converged) = match near {
                            Some(done) => done,
                            None => {
                                q.copy_from_slice(&qd);
                                if self.model.is_some() {
                                    self.solve_with_model(&target, &mut q)
                                } else {
                                    (self.track(false, &target, &mut q), true)
                                }
                            }
                        };
                        failed |= !reached(&r) || !converged;
                        if r.orientation_limited {
                            least_rotation = r.rotation;
                        }
                        if direct && self.motion(&q, &qd) <= NEAR {
                            // P_c = FK_nominal(q*) and q* is near the joints the controller
                            // starts from, so the controller's inverse kinematics of P_c returns
                            // q*: the closing solve below starts there, where it confirms q* in
                            // one evaluation (or, beyond the limits, looks for a solution within
                            // them as every solve does).
                            qd.copy_from_slice(&q);
                        }
                        self.nom.fk(&q)
                    }
                };
                // Close the loop: the controller's inverse kinematics of the command, from the
                // joints it would use for the desired pose, and where the calibrated robot goes.
                let mut command = command;
                q.copy_from_slice(&qd);
                let mut rc = self.track(true, &command, &mut q);
                let mut r = self.cal_reach(&target, &q);
                if form == Redefinition::Exact && !failed {
                    // A redundant arm's controller need not return q* for FK_nominal(q*): iterate
                    // the fixed point of Eq. (7) through the controller's own inverse
                    // kinematics, P_c <- P_c (FK_cal(IK_nom(P_c))^-1 P_d). One pass for a
                    // non-redundant arm, where the loop already closes.
                    let closes = |r: &Reached| {
                        r.position <= REACHED_POSITION
                            && r.rotation <= least_rotation + REACHED_ROTATION
                    };
                    for _ in 0..FIXED_POINT_PASSES {
                        if !reached(&rc) || closes(&r) {
                            break;
                        }
                        let actual = self.cal_fk(&q);
                        command = command.compose(&actual.inverse().compose(&target));
                        q.copy_from_slice(&qd);
                        rc = self.track(true, &command, &mut q);
                        r = self.cal_reach(&target, &q);
                    }
                    failed |= !closes(&r);
                }
                failed |= !reached(&rc);
                let status = if failed {
                    Status::Unreachable
                } else {
                    self.verdict(&rc, &mut q)
                };
                self.qd = qd;
                Outcome {
                    status,
                    residual: r.position,
                    residual_angle: r.rotation,
                    command,
                    searched: false,
                }
            }
        };
        out.searched = self.searched;
        self.note_ranges(&q);
        if out.status == Status::Ok {
            match &mut self.prev {
                Some(p) => p.copy_from_slice(&q),
                None => self.prev = Some(q.clone()),
            }
        }
        self.q = q;
        out
    }

    /// Status from a solve's remaining error and the joint limits (revolute joints may be moved
    /// by whole turns into range).
    fn verdict(&self, r: &Reached, q: &mut [f64]) -> Status {
        if !reached(r) {
            Status::Unreachable
        } else if !self.wrap_into_limits(q) {
            Status::BeyondLimits
        } else {
            Status::Ok
        }
    }
}

#[cfg(test)]
mod tests;
