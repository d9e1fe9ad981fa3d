//! Synthetic experiments: configurations, induced errors, simulated measurements.
//!
//! A simulation has two robots: the *nominal* one (the robot file, which the controller runs and
//! whose joint readings are logged) and the *true* one (nominal plus induced errors, placed in the
//! measurement frame by its base), whose tool point the instrument sees. Everything here works in
//! internal units (mm, rad); [`csv`] writes logs in the robot file's units.
//!
//! Random numbers come from one seed split into independent ChaCha8 streams ([`rng`]), so the
//! same seed gives the same configurations whatever the noise, and the same bytes out.

pub mod csv;
pub mod errors;
pub mod iso_cube;
pub mod planes;
pub mod region;
pub mod stream;

pub use errors::{
    apply_errors, parse_errors_json, random_errors, read_errors_json, with_base, write_truth_json,
    ParamError,
};
pub use planes::{default_planes, touches, TouchOptions, TruePlane};
pub use region::{region_configurations, Region};
pub use stream::{Program, StreamOptions, Streams};

use crate::kinematics::Chain;
use crate::measure::{Points, Poses};
use crate::robot::Robot;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Uniformly random joint configurations within the robot's limits (internal units). Joints
/// without limits range over [-180, 180] degrees (revolute) or [0, 1000] mm (prismatic).
pub fn random_configurations<R: Rng>(robot: &Robot, count: usize, rng: &mut R) -> Vec<Vec<f64>> {
    let limits = robot.limits_internal();
    let kinds = robot.joint_quantities();
    (0..count)
        .map(|_| {
            limits
                .iter()
                .zip(&kinds)
                .map(|(l, k)| {
                    let [lo, hi] = l.unwrap_or(match k {
                        crate::units::Quantity::Angle => {
                            [-std::f64::consts::PI, std::f64::consts::PI]
                        }
                        crate::units::Quantity::Length => [0.0, 1000.0],
                    });
                    rng.gen_range(lo..=hi)
                })
                .collect()
        })
        .collect()
}

/// The independent random streams of one simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Induced errors (`--error-scale`).
    Errors = 1,
    /// Configurations, region targets, waypoints, plane touch points.
    Configurations = 2,
    /// Measurement and joint-reading noise.
    Noise = 3,
}

/// The generator for one stream of seed `seed`.
pub fn rng(seed: u64, stream: Stream) -> ChaCha8Rng {
    use rand::SeedableRng;
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream as u64);
    r
}

/// Gaussian noise of a simulated instrument and of the joint readings: standard deviations per
/// axis, internal units (mm, rad).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Noise {
    /// Per coordinate of a measured position (mm).
    pub position: f64,
    /// Per component of the rotation vector of a measured orientation error (rad).
    pub orientation: f64,
    /// Per joint reading, one per joint (rad for revolute joints, mm for prismatic ones); empty
    /// for none.
    pub joints: Vec<f64>,
}

impl Noise {
    /// Noise-free.
    pub fn none() -> Self {
        Noise::default()
    }
    /// Position noise only.
    pub fn position(sigma: f64) -> Self {
        Noise {
            position: sigma,
            ..Noise::default()
        }
    }
    /// The same noise with joint-reading noise `sigma` given in the robot file's units (its
    /// angle unit for revolute joints, its length unit for prismatic ones).
    pub fn with_joint_sigma(mut self, robot: &Robot, sigma: f64) -> Self {
        let u = robot.units;
        self.joints = robot
            .joint_quantities()
            .iter()
            .map(|k| u.to_internal(*k, sigma))
            .collect();
        self
    }
}

fn gauss<R: Rng>(rng: &mut R, sigma: f64) -> f64 {
    let z: f64 = rng.sample(StandardNormal);
    sigma * z
}

fn gauss3<R: Rng>(rng: &mut R, sigma: f64) -> Vector3<f64> {
    Vector3::new(gauss(rng, sigma), gauss(rng, sigma), gauss(rng, sigma))
}

/// The joints a controller reads when the robot is at `q`: `q` plus reading noise. Noise is drawn
/// for every joint even when its sigma is zero, so streams stay aligned.
pub fn read_joints<R: Rng>(q: &[f64], noise: &Noise, rng: &mut R) -> Vec<f64> {
    q.iter()
        .enumerate()
        .map(|(k, v)| v + gauss(rng, noise.joints.get(k).copied().unwrap_or(0.0)))
        .collect()
}

/// `f(i)` for `i in 0..n`, in order, computed in contiguous chunks on all cores when `n` is
/// large (the result does not depend on the number of threads).
pub fn par_map<T: Send, F: Fn(usize) -> T + Sync>(n: usize, f: F) -> Vec<T> {
    let threads = if n >= 20_000 {
        crate::solve::threads()
    } else {
        1
    };
    if threads <= 1 {
        return (0..n).map(f).collect();
    }
    let f = &f;
    std::thread::scope(|s| {
        let handles: Vec<_> = crate::solve::chunks(n, threads)
            .into_iter()
            .map(|r| s.spawn(move || r.map(f).collect::<Vec<T>>()))
            .collect();
        let mut out = Vec::with_capacity(n);
        for h in handles {
            out.extend(h.join().expect("simulation thread"));
        }
        out
    })
}

/// Simulated point measurements: for each configuration `q` (where the robot really is), the
/// instrument sees the true robot's tool point `truth.fk(q).p` plus Gaussian noise, and the log
/// records the controller's joint readings (`q` plus joint noise). The forward kinematics runs on
/// all cores; the noise is drawn in order (point, then joints, per configuration).
pub fn points<R: Rng>(truth: &Chain, configs: &[Vec<f64>], noise: &Noise, rng: &mut R) -> Points {
    points_of(
        &crate::model::Kinematics::geometric(truth.clone()),
        configs,
        noise,
        rng,
    )
}

/// [`points`] of a true robot with non-geometric terms: the tool is `chain.fk(q + dq(q))` at the
/// commanded `q` the log records.
pub fn points_of<R: Rng>(
    truth: &crate::model::Kinematics,
    configs: &[Vec<f64>],
    noise: &Noise,
    rng: &mut R,
) -> Points {
    points_with(truth, configs, &[], noise, rng)
}

/// [`points_of`] with a payload per configuration (`payload` empty: the robot file's for every
/// row): the true robot deflects under each row's payload, and the log keeps it.
pub fn points_with<R: Rng>(
    truth: &crate::model::Kinematics,
    configs: &[Vec<f64>],
    payload: &[Option<crate::model::compliance::Payload>],
    noise: &Noise,
    rng: &mut R,
) -> Points {
    let dof = truth.chain.joints;
    let load = |i: usize| payload.get(i).and_then(Option::as_ref);
    let exact: Vec<Vector3<f64>> = if truth.model.is_none() {
        // The geometric robot through a compiled chain: `Chain::fk`'s numbers (the sign of an
        // exact zero aside, which the log does not show: `fmt_num` writes both as 0).
        crate::parallel::map_chunks(configs.len(), |r| {
            let mut fk = crate::kinematics::Compiled::new(&truth.chain, &[]);
            r.map(|i| fk.fk(&configs[i]).p).collect::<Vec<_>>()
        })
        .concat()
    } else {
        par_map(configs.len(), |i| truth.fk_with(&configs[i], load(i)).p)
    };
    let mut out = Points::new(dof);
    out.q.reserve(configs.len() * dof);
    out.p.reserve(configs.len());
    for (q, p) in configs.iter().zip(exact) {
        let p = p + gauss3(rng, noise.position);
        let read = read_joints(q, noise, rng);
        out.push(&read, p);
    }
    out.payload = payload.to_vec();
    out
}

/// A small random rotation whose rotation vector has independent N(0, sigma) components.
fn random_rotation<R: Rng>(rng: &mut R, sigma: f64) -> Matrix3<f64> {
    let w = gauss3(rng, sigma);
    Rotation3::new(w).into_inner()
}

/// Simulated pose measurements: as [`points`], and the measured orientation is the true one
/// turned by a random rotation of `noise.orientation` per axis (in the world frame).
pub fn poses<R: Rng>(truth: &Chain, configs: &[Vec<f64>], noise: &Noise, rng: &mut R) -> Poses {
    poses_of(
        &crate::model::Kinematics::geometric(truth.clone()),
        configs,
        noise,
        rng,
    )
}

/// [`poses`] of a true robot with non-geometric terms (as [`points_of`]).
pub fn poses_of<R: Rng>(
    truth: &crate::model::Kinematics,
    configs: &[Vec<f64>],
    noise: &Noise,
    rng: &mut R,
) -> Poses {
    poses_with(truth, configs, &[], noise, rng)
}

/// [`poses_of`] with a payload per configuration (as [`points_with`]).
pub fn poses_with<R: Rng>(
    truth: &crate::model::Kinematics,
    configs: &[Vec<f64>],
    payload: &[Option<crate::model::compliance::Payload>],
    noise: &Noise,
    rng: &mut R,
) -> Poses {
    let mut out = Poses::new(truth.chain.joints);
    for (i, q) in configs.iter().enumerate() {
        let f = truth.fk_with(q, payload.get(i).and_then(Option::as_ref));
        let p = f.p + gauss3(rng, noise.position);
        let r = random_rotation(rng, noise.orientation) * f.r;
        let read = read_joints(q, noise, rng);
        out.push(&read, p, r);
    }
    out.payload = payload.to_vec();
    out
}

/// The true robot of a simulation from the nominal one, the induced errors and an optional base
/// pose in the measurement frame (file units). Returns the true robot and the complete list of
/// what was induced (base included), ready for [`write_truth_json`].
pub fn true_robot(
    nominal: &Robot,
    errors: &[ParamError],
    base: Option<[f64; 6]>,
) -> crate::Result<(Robot, Vec<ParamError>)> {
    let all = match base {
        Some(b) => with_base(nominal, errors, b),
        None => errors.to_vec(),
    };
    let truth = apply_errors(nominal, &all)?;
    Ok((truth, all))
}

#[cfg(test)]
mod tests;
