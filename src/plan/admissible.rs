//! Which configurations may be measured: checks on the nominal model, in the measurement frame
//! (the robot file's base), and the pool of admissible random configurations.

use crate::error::Error;
use crate::kinematics::{Chain, Twist};
use crate::robot::Robot;
use nalgebra::{DMatrix, Vector3};
use rand::Rng;

/// Where the tool point must be, and how the instrument must see it (internal units: mm, rad).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Constraints {
    /// Axis-aligned box `[xmin, xmax, ymin, ymax, zmin, zmax]` the tool point must be in.
    pub workspace_box: Option<[f64; 6]>,
    /// Sphere `[x, y, z, r]` the tool point must be in.
    pub sphere: Option<[f64; 4]>,
    /// Laser tracker position.
    pub tracker: Option<Vector3<f64>>,
    /// Largest distance from the tracker to the tool point.
    pub range: Option<f64>,
    /// Largest angle between the tool z axis (the reflector's axis) and the direction from the
    /// tool point to the tracker (rad).
    pub cone: Option<f64>,
    /// Smallest singular value of the scaled joint Jacobian (see [`joint_sigma_min`]).
    pub min_sigma: Option<f64>,
    /// Height of a floor plane: the tool point and every joint frame origin must be above it.
    pub floor: Option<f64>,
}

/// The constraints, in the order they are checked and reported.
pub const NAMES: [&str; 6] = [
    "--box",
    "--sphere",
    "--range",
    "--cone",
    "--min-sigma",
    "--floor",
];

/// The smallest singular value of the joint Jacobian with its position rows divided by `reach`
/// (mm) and its orientation rows as they are (rad per rad), so a value is dimensionless and 0 at
/// a singularity (Yoshikawa's manipulability measure uses the product of the same values:
/// "Manipulability of robotic mechanisms", IJRR 4(2), 1985). With fewer than six joints the
/// smallest of the joints' singular values.
pub fn joint_sigma_min(chain: &Chain, q: &[f64], reach: f64) -> f64 {
    let n = chain.joints;
    let mut tw = vec![Twist::default(); n];
    chain.joint_jacobian(q, &mut tw);
    let j = DMatrix::from_fn(6, n, |r, c| {
        if r < 3 {
            tw[c].lin[r] / reach
        } else {
            tw[c].ang[r - 3]
        }
    });
    j.singular_values()
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min)
}

impl Constraints {
    /// Which constraints reject configuration `q` (indices into [`NAMES`]).
    pub fn rejected_by(&self, chain: &Chain, q: &[f64], reach: f64) -> Vec<usize> {
        let mut out = Vec::new();
        let frames = self.floor.map(|_| chain.frames(q));
        let f = chain.fk(q);
        let p = f.p;
        if let Some(b) = self.workspace_box {
            let inside = (0..3).all(|a| p[a] >= b[2 * a] && p[a] <= b[2 * a + 1]);
            if !inside {
                out.push(0);
            }
        }
        if let Some(s) = self.sphere {
            if (p - Vector3::new(s[0], s[1], s[2])).norm() > s[3] {
                out.push(1);
            }
        }
        if let Some(t) = self.tracker {
            let to = t - p;
            if let Some(r) = self.range {
                if to.norm() > r {
                    out.push(2);
                }
            }
            if let Some(c) = self.cone {
                let axis = f.r.column(2).into_owned();
                let cos = axis.dot(&to) / to.norm().max(1e-300);
                if cos.clamp(-1.0, 1.0).acos() > c {
                    out.push(3);
                }
            }
        }
        if let Some(m) = self.min_sigma {
            if joint_sigma_min(chain, q, reach) < m {
                out.push(4);
            }
        }
        if let (Some(z), Some(frames)) = (self.floor, frames) {
            if frames.iter().any(|fr| fr.p.z < z) || p.z < z {
                out.push(5);
            }
        }
        out
    }
}

/// An admissible pool and what the constraints rejected.
#[derive(Debug, Clone)]
pub struct Pool {
    /// Admissible configurations (internal units).
    pub configs: Vec<Vec<f64>>,
    /// Configurations drawn.
    pub drawn: usize,
    /// How many drawn configurations each constraint of [`NAMES`] rejected (one configuration
    /// may count for several).
    pub rejected: [usize; 6],
}

/// Draw random configurations within the joint limits ([`crate::simulate::random_configurations`])
/// until `size` are admissible or `max_draws` have been drawn.
pub fn pool<R: Rng>(
    robot: &Robot,
    constraints: &Constraints,
    size: usize,
    max_draws: usize,
    rng: &mut R,
) -> Pool {
    let chain = robot.chain();
    let reach = robot.reach();
    let mut out = Pool {
        configs: Vec::with_capacity(size),
        drawn: 0,
        rejected: [0; 6],
    };
    while out.configs.len() < size && out.drawn < max_draws {
        let batch = (size - out.configs.len())
            .clamp(64, 4096)
            .min(max_draws - out.drawn);
        let qs = crate::simulate::random_configurations(robot, batch, rng);
        out.drawn += batch;
        let verdicts =
            crate::simulate::par_map(qs.len(), |i| constraints.rejected_by(&chain, &qs[i], reach));
        for (q, v) in qs.into_iter().zip(verdicts) {
            if v.is_empty() {
                if out.configs.len() < size {
                    out.configs.push(q);
                }
            } else {
                for k in v {
                    out.rejected[k] += 1;
                }
            }
        }
    }
    out
}

impl Pool {
    /// The error for a pool with fewer than `needed` admissible configurations: names the
    /// constraint that rejected most, with counts.
    pub fn too_small(&self, needed: usize) -> Error {
        let mut order: Vec<usize> = (0..NAMES.len()).filter(|&k| self.rejected[k] > 0).collect();
        order.sort_by_key(|&k| std::cmp::Reverse(self.rejected[k]));
        let counts: Vec<String> = order
            .iter()
            .map(|&k| format!("{} rejected {}", NAMES[k], self.rejected[k]))
            .collect();
        let most = order.first().map_or("none", |&k| NAMES[k]);
        Error::BadData(format!(
            "only {} of {} random configurations within the joint limits are admissible, {needed} are needed ({}); the constraint that rejected most is {most}: relax it, or raise --pool",
            self.configs.len(),
            self.drawn,
            if counts.is_empty() {
                "no constraint rejected any".to_string()
            } else {
                counts.join(", ")
            }
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn ur5() -> Robot {
        Robot::from_file(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/robots/ur5.toml"
        )))
        .unwrap()
    }

    #[test]
    fn constraints_reject_what_they_say() {
        let robot = ur5();
        let chain = robot.chain();
        let reach = robot.reach();
        let q = vec![0.3, -1.0, 1.2, -0.4, 1.1, 0.2];
        let p = chain.fk(&q).p;
        let c = Constraints {
            workspace_box: Some([
                p.x - 1.0,
                p.x + 1.0,
                p.y - 1.0,
                p.y + 1.0,
                p.z - 1.0,
                p.z + 1.0,
            ]),
            sphere: Some([p.x, p.y, p.z, 0.5]),
            ..Default::default()
        };
        assert!(c.rejected_by(&chain, &q, reach).is_empty());
        let c = Constraints {
            workspace_box: Some([
                p.x + 1.0,
                p.x + 2.0,
                p.y - 1.0,
                p.y + 1.0,
                p.z - 1.0,
                p.z + 1.0,
            ]),
            floor: Some(p.z + 1.0),
            ..Default::default()
        };
        assert_eq!(c.rejected_by(&chain, &q, reach), vec![0, 5]);
        // A tracker straight along the tool z axis sees the reflector; one behind it does not.
        let f = chain.fk(&q);
        let ahead = p + f.r.column(2) * 2000.0;
        let behind = p - f.r.column(2) * 2000.0;
        let cone = |t: Vector3<f64>| Constraints {
            tracker: Some(t),
            range: Some(2500.0),
            cone: Some(30f64.to_radians()),
            ..Default::default()
        };
        assert!(cone(ahead).rejected_by(&chain, &q, reach).is_empty());
        assert_eq!(cone(behind).rejected_by(&chain, &q, reach), vec![3]);
        let far = Constraints {
            range: Some(1000.0),
            ..cone(ahead)
        };
        assert_eq!(far.rejected_by(&chain, &q, reach), vec![2]);
    }

    #[test]
    fn sigma_min_is_zero_at_a_singularity() {
        let robot = ur5();
        let chain = robot.chain();
        let reach = robot.reach();
        // Wrist singularity of the UR5: q5 = 0 aligns the axes of joints 4 and 6.
        let sing = joint_sigma_min(&chain, &[0.3, -1.0, 1.2, -0.4, 0.0, 0.2], reach);
        let ok = joint_sigma_min(&chain, &[0.3, -1.0, 1.2, -0.4, 1.1, 0.2], reach);
        assert!(sing < 1e-9, "{sing}");
        assert!(ok > 1e-3, "{ok}");
    }

    #[test]
    fn a_tight_constraint_is_named_with_counts() {
        let robot = ur5();
        let c = Constraints {
            sphere: Some([0.0, 0.0, 0.0, 50.0]),
            ..Default::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let p = pool(&robot, &c, 100, 500, &mut rng);
        assert!(p.configs.len() < 100);
        let e = p.too_small(100).to_string();
        assert!(e.contains("--sphere rejected"), "{e}");
        assert!(e.contains("of 500 random configurations"), "{e}");
    }
}
