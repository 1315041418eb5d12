//! Adaptive joint feedforward, equation (1) of the paper:
//!
//! `q_c(k) = q_d(k) + sum_{i=1..n_d} K_i (q_d(k+i) - q_d(k))`, per joint,
//!
//! where q_d are the desired joint angles for the current and the next n_d cycles and q_c the
//! command sent to the robot. (The paper's sum starts at i = 0, whose term is identically zero,
//! so only K_1..K_{n_d} are stored.) The filter previews the desired motion so that the commanded
//! and the reached joint angles coincide despite the robot's delays.
//!
//! The gains are learned from logged joint data of a training motion: commanded angles and
//! measured angles, as a real robot's `/joint_states` gives them. Substituting the measured
//! motion for q_d in (1) gives, per joint and cycle, one linear equation in the K_i (the command
//! that produced that motion); least squares over the log fits an inverse model of the robot's
//! dynamics, nothing of the simulator's internals. Repeating training runs with the new gains and
//! refitting on all logs is the adaptation. Units: rad.
//!
//! ```
//! use edge_servo::feedforward::{FeedforwardGains, JointFeedforward};
//! use edge_servo::kinematics::JointVector;
//! let names: Vec<String> = (1..=6).map(|i| format!("joint_a{i}")).collect();
//! // Preview by two cycles: q_c(k) = q_d(k + 2).
//! let gains = FeedforwardGains::delay(&names, 3, 2);
//! let ff = JointFeedforward::new(&gains, &names).unwrap();
//! let future = [JointVector::repeat(0.1), JointVector::repeat(0.2), JointVector::repeat(0.3)];
//! assert_eq!(ff.command(&JointVector::zeros(), &future), JointVector::repeat(0.2));
//! ```

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::kinematics::{JointVector, N_JOINTS};

/// Errors of the feedforward gains and of learning them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FeedforwardError {
    /// The preview horizon n_d is outside 1..=200.
    #[error("n_d = {n_d} must be in 1..=200")]
    HorizonRange {
        /// Rejected horizon [cycles].
        n_d: usize,
    },
    /// A joint of the robot has no entry in `gains`.
    #[error("no gains for joint '{joint}' (gains.{joint} must hold n_d = {n_d} values)")]
    MissingJoint {
        /// Name of the joint without gains.
        joint: String,
        /// Preview horizon the gains must match [cycles].
        n_d: usize,
    },
    /// A joint's gain list does not hold exactly n_d values.
    #[error("gains.{joint} has {got} values, n_d = {n_d} expected")]
    GainCount {
        /// Name of the joint.
        joint: String,
        /// Number of gains given for it.
        got: usize,
        /// Preview horizon, the expected number of gains [cycles].
        n_d: usize,
    },
    /// A gain is NaN or infinite.
    #[error("gains.{joint}[{index}] = {value} is not finite")]
    NotFinite {
        /// Name of the joint.
        joint: String,
        /// Position of the gain in the list (0 holds K_1).
        index: usize,
        /// The non-finite value.
        value: f64,
    },
    /// `gains` names a joint that is not among the robot's joints.
    #[error("gains names joint '{joint}', which the robot does not have")]
    UnknownJoint {
        /// The unknown joint name.
        joint: String,
    },
    /// The logs give fewer than 10 n_d usable cycles to fit the gains from.
    #[error("the log has {got} usable cycles, at least {needed} are needed for n_d = {n_d}")]
    TooShort {
        /// Usable cycles over all logs (each log's length minus n_d).
        got: usize,
        /// Cycles needed (10 n_d).
        needed: usize,
        /// Preview horizon of the fit [cycles].
        n_d: usize,
    },
    /// A log has different numbers of commanded and measured samples.
    #[error(
        "log {index}: {commanded} commanded and {measured} measured samples; they must pair up"
    )]
    Unpaired {
        /// Position of the log in the list.
        index: usize,
        /// Number of commanded samples.
        commanded: usize,
        /// Number of measured samples.
        measured: usize,
    },
    /// A commanded or measured angle in a log is NaN or infinite.
    #[error("log {index}, cycle {cycle}: a value is not finite")]
    LogNotFinite {
        /// Position of the log in the list.
        index: usize,
        /// Cycle of the log holding the value.
        cycle: usize,
    },
    /// No joint's RMS one-cycle motion in the logs exceeds 1e-6 rad, so there is nothing to fit.
    #[error("no joint moved during the training motion")]
    NotExcited,
}

/// Learned gains: `gains[joint][i - 1]` is K_i of eq. (1) for that joint. Serialised as the
/// `joint_feedforward` parameters `n_d` and `gains.<joint>`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FeedforwardGains {
    /// Preview horizon in cycles.
    pub n_d: usize,
    /// K_1..K_{n_d} per joint name.
    pub gains: BTreeMap<String, Vec<f64>>,
}

impl Default for FeedforwardGains {
    fn default() -> Self {
        FeedforwardGains {
            n_d: 15,
            gains: BTreeMap::new(),
        }
    }
}

impl FeedforwardGains {
    /// Gains that are all zero: the command is the desired value (no feedforward).
    pub fn zero(names: &[String], n_d: usize) -> Self {
        FeedforwardGains {
            n_d,
            gains: names.iter().map(|n| (n.clone(), vec![0.0; n_d])).collect(),
        }
    }

    /// A pure preview by `cycles` cycles (K_cycles = 1): the usual first guess before learning,
    /// a lead by about the robot's apparent delay.
    pub fn delay(names: &[String], n_d: usize, cycles: usize) -> Self {
        let mut g = Self::zero(names, n_d);
        if (1..=n_d).contains(&cycles) {
            for k in g.gains.values_mut() {
                k[cycles - 1] = 1.0;
            }
        }
        g
    }

    /// Checks the horizon, that every joint of `names` has n_d finite gains and that no other
    /// joint is named.
    pub fn validate(&self, names: &[String]) -> Result<(), FeedforwardError> {
        if !(1..=200).contains(&self.n_d) {
            return Err(FeedforwardError::HorizonRange { n_d: self.n_d });
        }
        if let Some(unknown) = self.gains.keys().find(|k| !names.contains(k)) {
            return Err(FeedforwardError::UnknownJoint {
                joint: unknown.clone(),
            });
        }
        for name in names {
            let k = self
                .gains
                .get(name)
                .ok_or_else(|| FeedforwardError::MissingJoint {
                    joint: name.clone(),
                    n_d: self.n_d,
                })?;
            if k.len() != self.n_d {
                return Err(FeedforwardError::GainCount {
                    joint: name.clone(),
                    got: k.len(),
                    n_d: self.n_d,
                });
            }
            if let Some((index, &value)) = k.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(FeedforwardError::NotFinite {
                    joint: name.clone(),
                    index,
                    value,
                });
            }
        }
        Ok(())
    }
}

/// The feedforward filter of eq. (1) for the six joints.
#[derive(Debug, Clone, PartialEq)]
pub struct JointFeedforward {
    /// `k[i - 1]` holds K_i for the six joints.
    k: Vec<JointVector>,
}

impl JointFeedforward {
    /// Validates the gains for the joints `names` (in URDF order).
    pub fn new(gains: &FeedforwardGains, names: &[String]) -> Result<Self, FeedforwardError> {
        gains.validate(names)?;
        let k = (0..gains.n_d)
            .map(|i| JointVector::from_fn(|j, _| gains.gains[&names[j]][i]))
            .collect();
        Ok(JointFeedforward { k })
    }

    /// K_1..K_{n_d}: `gains()[i - 1]` holds K_i for the six joints.
    pub fn gains(&self) -> &[JointVector] {
        &self.k
    }

    /// Preview horizon n_d in cycles.
    pub fn n_d(&self) -> usize {
        self.k.len()
    }

    /// The command for this cycle from the desired angles now (`desired`) and at the next cycles
    /// (`preview[i - 1]` = q_d(k + i)). A preview shorter than n_d holds its last value (the
    /// desired trajectory ends at rest), an empty one means the robot holds `desired`.
    pub fn command(&self, desired: &JointVector, preview: &[JointVector]) -> JointVector {
        let mut q = *desired;
        let mut last = desired;
        for (i, k) in self.k.iter().enumerate() {
            if let Some(p) = preview.get(i) {
                last = p;
            }
            q += k.component_mul(&(last - desired));
        }
        q
    }
}

/// One logged run: per control cycle the command sent and the angles measured at that cycle
/// (before the command took effect), in URDF joint order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JointLog {
    /// Command q_c sent at each cycle [rad].
    pub commanded: Vec<JointVector>,
    /// Joint angles q_a measured at each cycle, paired with `commanded` by index [rad].
    pub measured: Vec<JointVector>,
}

/// How well the learned model explains the logs, per joint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LearnReport {
    /// Cycles used in the fit.
    pub samples: usize,
    /// RMS of the measured one-cycle motion per joint [rad] (how much the joint was excited).
    pub excitation_rad: [f64; N_JOINTS],
    /// RMS of the command minus the measured angle per joint [rad] (what the model explains).
    pub lead_rms_rad: [f64; N_JOINTS],
    /// RMS residual of the fit per joint [rad].
    pub residual_rms_rad: [f64; N_JOINTS],
}

/// Fits the gains K_1..K_{n_d} of each joint to the logs by ridge-regularised least squares of
/// `q_c(k) - q_a(k) = sum_i K_i (q_a(k+i) - q_a(k))`. `ridge` is relative to the mean diagonal
/// of the normal matrix (1e-6 is a good default); a joint that did not move gets zero gains.
pub fn learn(
    logs: &[JointLog],
    names: &[String],
    n_d: usize,
    ridge: f64,
) -> Result<(FeedforwardGains, LearnReport), FeedforwardError> {
    if !(1..=200).contains(&n_d) {
        return Err(FeedforwardError::HorizonRange { n_d });
    }
    for (index, log) in logs.iter().enumerate() {
        if log.commanded.len() != log.measured.len() {
            return Err(FeedforwardError::Unpaired {
                index,
                commanded: log.commanded.len(),
                measured: log.measured.len(),
            });
        }
        let bad = log
            .commanded
            .iter()
            .zip(&log.measured)
            .position(|(c, m)| c.iter().chain(m.iter()).any(|v| !v.is_finite()));
        if let Some(cycle) = bad {
            return Err(FeedforwardError::LogNotFinite { index, cycle });
        }
    }
    let rows: usize = logs
        .iter()
        .map(|l| l.measured.len().saturating_sub(n_d))
        .sum();
    let needed = 10 * n_d;
    if rows < needed {
        return Err(FeedforwardError::TooShort {
            got: rows,
            needed,
            n_d,
        });
    }
    let mut gains = FeedforwardGains::zero(names, n_d);
    let mut report = LearnReport {
        samples: rows,
        excitation_rad: [0.0; N_JOINTS],
        lead_rms_rad: [0.0; N_JOINTS],
        residual_rms_rad: [0.0; N_JOINTS],
    };
    let mut any_excited = false;
    for (j, name) in names.iter().enumerate().take(N_JOINTS) {
        // Normal equations built row by row: n_d x n_d, no big design matrix.
        let mut ata = DMatrix::<f64>::zeros(n_d, n_d);
        let mut atb = DVector::<f64>::zeros(n_d);
        let mut row = DVector::<f64>::zeros(n_d);
        let (mut moved, mut lead, mut btb) = (0.0, 0.0, 0.0);
        for log in logs {
            let qa = &log.measured;
            for k in 0..qa.len().saturating_sub(n_d) {
                for i in 0..n_d {
                    row[i] = qa[k + i + 1][j] - qa[k][j];
                }
                let b = log.commanded[k][j] - qa[k][j];
                ata.ger(1.0, &row, &row, 1.0);
                atb.axpy(b, &row, 1.0);
                btb += b * b;
                moved += row[0] * row[0];
                lead += b * b;
            }
        }
        report.excitation_rad[j] = (moved / rows as f64).sqrt();
        report.lead_rms_rad[j] = (lead / rows as f64).sqrt();
        // A joint that did not move beyond noise has nothing to fit.
        if report.excitation_rad[j] < 1e-6 {
            report.residual_rms_rad[j] = report.lead_rms_rad[j];
            continue;
        }
        any_excited = true;
        let scale = ata.trace() / n_d as f64;
        for i in 0..n_d {
            ata[(i, i)] += ridge * scale;
        }
        let Some(chol) = ata.clone().cholesky() else {
            continue;
        };
        let k = chol.solve(&atb);
        // Residual from the normal equations: |b - A k|^2 = b'b - 2 k'A'b + k'A'A k.
        let mut ata_plain = ata;
        for i in 0..n_d {
            ata_plain[(i, i)] -= ridge * scale;
        }
        let residual = btb - 2.0 * k.dot(&atb) + k.dot(&(&ata_plain * &k));
        report.residual_rms_rad[j] = (residual.max(0.0) / rows as f64).sqrt();
        gains
            .gains
            .insert(name.clone(), k.iter().copied().collect());
    }
    if !any_excited {
        return Err(FeedforwardError::NotExcited);
    }
    Ok((gains, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn names() -> Vec<String> {
        (1..=6).map(|i| format!("joint_a{i}")).collect()
    }

    #[test]
    fn zero_gains_pass_the_desired_value_through() {
        let ff = JointFeedforward::new(&FeedforwardGains::zero(&names(), 15), &names()).unwrap();
        let q = JointVector::repeat(0.3);
        let preview = vec![JointVector::repeat(1.0); 15];
        assert_eq!(ff.command(&q, &preview), q);
    }

    #[test]
    fn short_previews_hold_their_last_value() {
        let ff = JointFeedforward::new(&FeedforwardGains::delay(&names(), 5, 4), &names()).unwrap();
        let preview = [JointVector::repeat(0.1), JointVector::repeat(0.2)];
        assert_eq!(
            ff.command(&JointVector::zeros(), &preview),
            JointVector::repeat(0.2)
        );
        assert_eq!(
            ff.command(&JointVector::repeat(0.5), &[]),
            JointVector::repeat(0.5)
        );
    }

    #[test]
    fn learning_recovers_a_known_inverse_model() {
        // A plant whose inverse is exactly eq. (1): q_a(k + 2) follows a first-order lag of q_c.
        // Then q_c(k) = q_a(k) + 3 (q_a(k+2) - q_a(k)) - 2 (q_a(k+1) - q_a(k)) for lag a = 2/3.
        let n = names();
        let a = 2.0 / 3.0;
        let mut log = JointLog::default();
        let mut qa = vec![JointVector::zeros(); 2];
        let mut state = JointVector::zeros();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..2000 {
            let c = JointVector::from_fn(|_, _| rng.random_range(-0.2..0.2));
            log.commanded.push(c);
            state = state * a + c * (1.0 - a);
            qa.push(state);
        }
        log.measured = qa[..2000].to_vec();
        let (gains, report) = learn(&[log], &n, 4, 1e-9).unwrap();
        for j in &n {
            let k = &gains.gains[j];
            // q_a(k+2) = a q_a(k+1) + (1-a) q_c(k)  =>  q_c = q_a + (q_a(k+2) - q_a(k) - a (q_a(k+1) - q_a(k))) / (1-a)
            assert!((k[0] + a / (1.0 - a)).abs() < 1e-6, "{j}: {k:?}");
            assert!((k[1] - 1.0 / (1.0 - a)).abs() < 1e-6, "{j}: {k:?}");
            assert!(k[2].abs() < 1e-6 && k[3].abs() < 1e-6, "{j}: {k:?}");
        }
        assert!(report.residual_rms_rad.iter().all(|r| *r < 1e-8));
    }

    #[test]
    fn invalid_gains_and_logs_are_refused() {
        let n = names();
        let mut g = FeedforwardGains::zero(&n, 3);
        g.gains.get_mut("joint_a2").unwrap().push(1.0);
        let e = JointFeedforward::new(&g, &n).unwrap_err().to_string();
        assert!(e.contains("joint_a2") && e.contains("4 values"), "{e}");
        let mut g = FeedforwardGains::zero(&n, 3);
        g.gains.get_mut("joint_a3").unwrap()[1] = f64::NAN;
        assert!(JointFeedforward::new(&g, &n)
            .unwrap_err()
            .to_string()
            .contains("joint_a3"));
        let mut g = FeedforwardGains::zero(&n, 3);
        g.gains.remove("joint_a6");
        assert!(JointFeedforward::new(&g, &n)
            .unwrap_err()
            .to_string()
            .contains("joint_a6"));
        let mut g = FeedforwardGains::zero(&n, 3);
        g.gains.insert("joint_x".into(), vec![0.0; 3]);
        assert!(JointFeedforward::new(&g, &n)
            .unwrap_err()
            .to_string()
            .contains("joint_x"));
        assert!(JointFeedforward::new(&FeedforwardGains::zero(&n, 0), &n).is_err());

        let short = JointLog {
            commanded: vec![JointVector::zeros(); 20],
            measured: vec![JointVector::zeros(); 20],
        };
        assert!(matches!(
            learn(&[short], &n, 15, 1e-6),
            Err(FeedforwardError::TooShort { .. })
        ));
        let still = JointLog {
            commanded: vec![JointVector::zeros(); 500],
            measured: vec![JointVector::zeros(); 500],
        };
        assert_eq!(
            learn(&[still], &n, 15, 1e-6),
            Err(FeedforwardError::NotExcited)
        );
        let unpaired = JointLog {
            commanded: vec![JointVector::zeros(); 500],
            measured: vec![JointVector::zeros(); 499],
        };
        assert!(matches!(
            learn(&[unpaired], &n, 15, 1e-6),
            Err(FeedforwardError::Unpaired { .. })
        ));
        let mut nan = JointLog {
            commanded: vec![JointVector::zeros(); 500],
            measured: vec![JointVector::zeros(); 500],
        };
        nan.measured[7][2] = f64::NAN;
        assert_eq!(
            learn(&[nan], &n, 15, 1e-6),
            Err(FeedforwardError::LogNotFinite { index: 0, cycle: 7 })
        );
    }
}
