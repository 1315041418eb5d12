//! Recent timestamped joint angles [rad] with times [s], interpolated at an instant such as
//! a camera exposure (the `q(t_exposure)` of eq. 3 of the paper).

/// Number of joints of the KR6.
pub const JOINTS: usize = 6;

/// What went wrong building, filling or querying a [`JointStateHistory`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JointHistoryError {
    /// The history was asked to keep fewer than 2 states.
    #[error("history capacity must be at least 2 samples, got {capacity}")]
    Capacity {
        /// The requested capacity [samples].
        capacity: usize,
    },
    /// The future tolerance is negative or not finite.
    #[error("future tolerance must be finite and >= 0 s, got {tolerance}")]
    Tolerance {
        /// The requested tolerance [s].
        tolerance: f64,
    },
    /// A pushed state's time, or a query time, is NaN or infinite.
    #[error("joint state time {t} s is not finite")]
    TimeNotFinite {
        /// The time [s].
        t: f64,
    },
    /// A pushed state has a NaN or infinite joint angle.
    #[error("joint {joint} angle {value} rad is not finite")]
    JointNotFinite {
        /// Index of the joint, from 0.
        joint: usize,
        /// The joint angle [rad].
        value: f64,
    },
    /// A pushed state is not newer than the newest state held.
    #[error("joint state at {t} s is not newer than the last one at {newest} s")]
    NotIncreasing {
        /// Time of the pushed state [s].
        t: f64,
        /// Time of the newest state held [s].
        newest: f64,
    },
    /// A query came before any state was pushed (or after [`JointStateHistory::clear`]).
    #[error("no joint states received yet")]
    Empty,
    /// The query time is before the oldest state kept.
    #[error("time {t} s is before the oldest joint state kept ({oldest} s)")]
    TooOld {
        /// The query time [s].
        t: f64,
        /// Time of the oldest state kept [s].
        oldest: f64,
    },
    /// The query time is after the newest state by more than the future tolerance.
    #[error("time {t} s is after the newest joint state ({newest} s) by more than {tolerance} s")]
    InFuture {
        /// The query time [s].
        t: f64,
        /// Time of the newest state [s].
        newest: f64,
        /// How far past the newest state a query may extrapolate [s].
        tolerance: f64,
    },
}

/// A bounded ring buffer of `(t, q)` joint states, strictly increasing in `t`.
///
/// Pushing never allocates; the oldest sample is dropped when full.
///
/// ```
/// use edge_servo::joint_history::JointStateHistory;
/// let mut h = JointStateHistory::new(8, 0.004).unwrap();
/// h.push(0.000, [0.0; 6]).unwrap();
/// h.push(0.012, [0.12, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
/// assert!((h.at(0.003).unwrap()[0] - 0.03).abs() < 1e-12);
/// assert!(h.at(0.020).is_err()); // 8 ms beyond the newest state
/// ```
#[derive(Debug, Clone)]
pub struct JointStateHistory {
    samples: Vec<(f64, [f64; JOINTS])>,
    capacity: usize,
    /// Physical index of the oldest sample once the buffer is full.
    head: usize,
    future_tolerance: f64,
}

impl JointStateHistory {
    /// A history keeping the last `capacity` states; queries up to `future_tolerance` [s]
    /// after the newest state are extrapolated linearly from the last two.
    pub fn new(capacity: usize, future_tolerance: f64) -> Result<Self, JointHistoryError> {
        if capacity < 2 {
            return Err(JointHistoryError::Capacity { capacity });
        }
        if !(future_tolerance.is_finite() && future_tolerance >= 0.0) {
            return Err(JointHistoryError::Tolerance {
                tolerance: future_tolerance,
            });
        }
        Ok(Self {
            samples: Vec::with_capacity(capacity),
            capacity,
            head: 0,
            future_tolerance,
        })
    }

    /// Number of states held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether no state is held.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Forgets all states (e.g. after a jump in time).
    pub fn clear(&mut self) {
        self.samples.clear();
        self.head = 0;
    }

    fn get(&self, i: usize) -> &(f64, [f64; JOINTS]) {
        &self.samples[(self.head + i) % self.samples.len()]
    }

    /// Time of the oldest state kept [s].
    pub fn oldest(&self) -> Option<f64> {
        (!self.is_empty()).then(|| self.get(0).0)
    }

    /// Time of the newest state [s].
    pub fn newest(&self) -> Option<f64> {
        (!self.is_empty()).then(|| self.get(self.len() - 1).0)
    }

    /// Adds a state newer than all held ones.
    pub fn push(&mut self, t: f64, q: [f64; JOINTS]) -> Result<(), JointHistoryError> {
        if !t.is_finite() {
            return Err(JointHistoryError::TimeNotFinite { t });
        }
        if let Some(joint) = q.iter().position(|v| !v.is_finite()) {
            return Err(JointHistoryError::JointNotFinite {
                joint,
                value: q[joint],
            });
        }
        if let Some(newest) = self.newest() {
            if t <= newest {
                return Err(JointHistoryError::NotIncreasing { t, newest });
            }
        }
        if self.samples.len() < self.capacity {
            self.samples.push((t, q));
        } else {
            self.samples[self.head] = (t, q);
            self.head = (self.head + 1) % self.capacity;
        }
        Ok(())
    }

    /// Joint angles at time `t` [s], linearly interpolated between the neighbouring states.
    pub fn at(&self, t: f64) -> Result<[f64; JOINTS], JointHistoryError> {
        let n = self.len();
        let (oldest, newest) = match (self.oldest(), self.newest()) {
            (Some(o), Some(n)) => (o, n),
            _ => return Err(JointHistoryError::Empty),
        };
        if !t.is_finite() {
            return Err(JointHistoryError::TimeNotFinite { t });
        }
        if t < oldest {
            return Err(JointHistoryError::TooOld { t, oldest });
        }
        if t > newest + self.future_tolerance {
            return Err(JointHistoryError::InFuture {
                t,
                newest,
                tolerance: self.future_tolerance,
            });
        }
        if n == 1 {
            return Ok(self.get(0).1);
        }
        // First logical index whose time is >= t, kept inside 1..n so [i - 1, i] brackets t
        // (or extrapolates from the last two beyond the newest state).
        let (mut lo, mut hi) = (1, n - 1);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.get(mid).0 < t {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let ((t0, q0), (t1, q1)) = (self.get(lo - 1), self.get(lo));
        let s = (t - t0) / (t1 - t0);
        Ok(std::array::from_fn(|j| q0[j] + s * (q1[j] - q0[j])))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    fn q(a: f64) -> [f64; JOINTS] {
        [a, -a, 2.0 * a, 0.0, 0.5 * a, 1.0]
    }

    #[test]
    fn interpolates_and_refuses_outside() {
        let mut h = JointStateHistory::new(4, 0.002).unwrap();
        assert_eq!(h.at(0.0), Err(JointHistoryError::Empty));
        for k in 0..6 {
            h.push(0.012 * k as f64, q(k as f64)).unwrap();
        }
        assert_eq!(h.len(), 4);
        assert_abs_diff_eq!(h.oldest().unwrap(), 0.024);
        assert_abs_diff_eq!(h.at(0.030).unwrap()[0], 2.5, epsilon = 1e-12);
        assert_abs_diff_eq!(h.at(0.030).unwrap()[2], 5.0, epsilon = 1e-12);
        assert_abs_diff_eq!(h.at(0.060).unwrap()[0], 5.0, epsilon = 1e-12);
        assert_abs_diff_eq!(h.at(0.024).unwrap()[0], 2.0, epsilon = 1e-12);
        // Within the tolerance beyond the newest state: extrapolated.
        assert_abs_diff_eq!(h.at(0.0615).unwrap()[0], 5.125, epsilon = 1e-9);
        assert!(matches!(h.at(0.020), Err(JointHistoryError::TooOld { .. })));
        let e = h.at(0.07).unwrap_err();
        assert!(matches!(e, JointHistoryError::InFuture { .. }));
        assert!(e.to_string().contains("0.07"));
        assert!(matches!(
            h.push(0.06, q(0.0)),
            Err(JointHistoryError::NotIncreasing { .. })
        ));
        assert!(matches!(
            h.push(0.1, [0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]),
            Err(JointHistoryError::JointNotFinite { joint: 1, .. })
        ));
        assert!(matches!(
            h.push(f64::NAN, q(0.0)),
            Err(JointHistoryError::TimeNotFinite { .. })
        ));
        assert!(JointStateHistory::new(1, 0.0).is_err());
        assert!(JointStateHistory::new(4, -1.0).is_err());
        h.clear();
        assert!(h.is_empty());
        h.push(1.0, q(1.0)).unwrap();
        assert_eq!(h.at(1.001).unwrap(), q(1.0));
    }

    proptest! {
        /// A linear motion is recovered exactly anywhere inside the kept history.
        #[test]
        fn linear_motion_is_exact(
            dts in proptest::collection::vec(0.001..0.02f64, 2..40),
            cap in 2usize..16,
            frac in 0.0..1.0f64,
        ) {
            let mut h = JointStateHistory::new(cap, 0.0).unwrap();
            let mut t = 10.0;
            for dt in &dts {
                t += dt;
                h.push(t, q(3.0 * t)).unwrap();
            }
            let (o, n) = (h.oldest().unwrap(), h.newest().unwrap());
            let tq = o + frac * (n - o);
            let got = h.at(tq).unwrap();
            for (g, e) in got.iter().zip(q(3.0 * tq)) {
                prop_assert!((g - e).abs() < 1e-9);
            }
        }
    }
}
