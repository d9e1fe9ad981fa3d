//! Uniform cubic B-splines of one joint angle: a smooth joint-error map `dq(q) = sum_i c_i B_i(q)`
//! with only four basis functions non-zero at any `q` (de Boor, "A Practical Guide to Splines",
//! ch. IX; the uniform cubic blending functions, e.g. Foley et al. eq. 11.51).

use std::f64::consts::TAU;

/// The most knot intervals a spline may have on one joint: 0.18 deg knots over a full turn, far
/// finer than any joint-error map needs (the finest the ladder tries is 2 deg); more is a
/// spacing given in the wrong unit, and would not fit in memory.
pub const MAX_INTERVALS: usize = 2000;

/// The knots of a uniform cubic B-spline over one joint's range.
#[derive(Debug, Clone, PartialEq)]
pub struct Knots {
    /// Start of the first knot interval (rad).
    pub start: f64,
    /// Knot spacing (rad).
    pub spacing: f64,
    /// Number of knot intervals.
    pub intervals: usize,
    /// Periodic over a full turn: `intervals * spacing = 2 pi` and basis indices wrap.
    pub periodic: bool,
}

impl Knots {
    /// Knots covering `[lo, hi]` (rad) with about `spacing` between them. A range of a full turn
    /// or more gives a periodic spline of `round(2 pi / spacing)` intervals (at least 4); otherwise
    /// `ceil((hi - lo) / spacing)` intervals (at least 1) centred on the range.
    pub fn cover(lo: f64, hi: f64, spacing: f64) -> Knots {
        if hi - lo >= TAU * (1.0 - 1e-9) {
            let intervals = ((TAU / spacing).round() as usize).max(4);
            return Knots {
                start: lo,
                spacing: TAU / intervals as f64,
                intervals,
                periodic: true,
            };
        }
        let intervals = (((hi - lo) / spacing).ceil() as usize).max(1);
        let width = intervals as f64 * spacing;
        Knots {
            start: lo - 0.5 * (width - (hi - lo)),
            spacing,
            intervals,
            periodic: false,
        }
    }

    /// Number of basis functions: `intervals + 3`, or `intervals` when periodic.
    pub fn count(&self) -> usize {
        if self.periodic {
            self.intervals
        } else {
            self.intervals + 3
        }
    }

    /// The four basis functions non-zero at `q`: `(index, value)`; `None` outside the knots of
    /// a non-periodic spline. The values sum to one.
    pub fn basis(&self, q: f64) -> Option<[(usize, f64); 4]> {
        let mut u = (q - self.start) / self.spacing;
        let n = self.intervals as f64;
        if self.periodic {
            u = u.rem_euclid(n);
        } else if !(0.0..=n).contains(&u) {
            return None;
        }
        let s = (u.floor() as usize).min(self.intervals - 1);
        let t = u - s as f64;
        let t2 = t * t;
        let t3 = t2 * t;
        let w = [
            (1.0 - t).powi(3) / 6.0,
            (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
            (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
            t3 / 6.0,
        ];
        let idx = |k: usize| {
            if self.periodic {
                (s + k) % self.intervals
            } else {
                s + k
            }
        };
        Some([
            (idx(0), w[0]),
            (idx(1), w[1]),
            (idx(2), w[2]),
            (idx(3), w[3]),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partition_of_unity_and_continuity() {
        let k = Knots::cover(-1.0, 2.0, 0.1);
        assert!(!k.periodic);
        assert_eq!(k.count(), k.intervals + 3);
        assert!(k.start <= -1.0 && k.start + k.intervals as f64 * k.spacing >= 2.0);
        let value = |q: f64, i: usize| {
            k.basis(q)
                .unwrap()
                .iter()
                .filter(|b| b.0 == i)
                .map(|b| b.1)
                .sum::<f64>()
        };
        for step in 0..3000 {
            let q = -0.999 + 2.998 * step as f64 / 3000.0;
            let b = k.basis(q).unwrap();
            assert!((b.iter().map(|b| b.1).sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(b.iter().all(|b| b.1 >= 0.0));
            // Continuous across knots: the value just left and right of q agree.
            for i in b.iter().map(|b| b.0) {
                assert!((value(q - 1e-9, i) - value(q + 1e-9, i)).abs() < 1e-7);
            }
        }
        assert!(k.basis(-2.0).is_none());
    }

    #[test]
    fn periodic_wraps() {
        let k = Knots::cover(-4.0, 4.0, 5f64.to_radians());
        assert!(k.periodic);
        assert_eq!(k.count(), 72);
        let a = k.basis(0.3).unwrap();
        let b = k.basis(0.3 + TAU).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.0, y.0);
            assert!((x.1 - y.1).abs() < 1e-9);
        }
    }
}
