//! `edge_servo tune`'s search: the D and M of the modified method (section 3.2) with the
//! smallest mean distance of the desired path to the edge that never hit the acceleration
//! limit, on a coarse log grid and then a finer one around the best, and the Pareto front of
//! mean distance against the filter's peak acceleration. Each candidate is evaluated on the
//! desired path alone (an ideal camera seeing the same horizon, no robot), the quick inner loop;
//! `crate::sweep::run_all` then checks the choice in the full closed loop. The edge is the
//! layout's or one a recorded bag observed ([`ObservedEdge`]). Units: m, s.

use serde::Serialize;

use crate::impedance::Method;
use crate::sim::{SimError, SimulationSetup};
use crate::trajectory::TrajectoryGenerator;

/// Why the search found nothing.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The cell or the trajectory generator for a candidate cannot be set up.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Every candidate of the coarse grid hit the acceleration limit at least once.
    #[error(
        "no D in [{d_min}, {d_max}] s and M in [{m_min}, {m_max}] s^2 keeps the desired path \
         within the acceleration limit"
    )]
    NoFeasible {
        /// Smallest D of the coarse grid [s].
        d_min: f64,
        /// Largest D of the coarse grid [s].
        d_max: f64,
        /// Smallest M of the coarse grid [s^2].
        m_min: f64,
        /// Largest M of the coarse grid [s^2].
        m_max: f64,
    },
}

/// What the search found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TuneResult {
    /// Every candidate evaluated, coarse grid first.
    pub candidates: Vec<Candidate>,
    /// The one with the smallest mean distance and no limit hit.
    pub best: Candidate,
    /// [`pareto_front`] of the candidates.
    pub front: Vec<Candidate>,
}

impl TuneResult {
    /// The candidates as CSV, one row each, with whether it is on the front.
    pub fn csv(&self) -> String {
        let mut csv = String::from(
            "D_s,M_s2,mean_edge_distance_m,peak_filter_accel_x_mps2,limit_hits,pareto\n",
        );
        for c in &self.candidates {
            csv += &format!(
                "{},{},{:.6},{:.4},{},{}\n",
                c.d,
                c.m,
                c.mean_distance_m,
                c.peak_accel_x_mps2,
                c.limit_hits,
                self.front.contains(c)
            );
        }
        csv
    }
}

/// `n` values from `lo` to `hi`, evenly spaced on a log scale.
fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
        .collect()
}

/// The coarse grid: D from 5 ms to 0.5 s and M from 1e-5 to 0.05 s^2, 13 values each.
const COARSE_D: (f64, f64) = (0.005, 0.5);
const COARSE_M: (f64, f64) = (1e-5, 0.05);
const COARSE_N: usize = 13;

/// Searches D and M for `setup`'s passes with `edge` (x of the edge at a y) as the sensed path:
/// the coarse grid, then 7 x 7 around its best (D within 1.5 x, M within 1.8 x).
pub fn search(
    setup: &SimulationSetup,
    share: &std::path::Path,
    edge: &dyn Fn(f64) -> Option<f64>,
) -> Result<TuneResult, TuneError> {
    let mut candidates = Vec::new();
    for d in log_grid(COARSE_D.0, COARSE_D.1, COARSE_N) {
        for m in log_grid(COARSE_M.0, COARSE_M.1, COARSE_N) {
            candidates.push(evaluate_desired_path(setup, share, edge, d, m)?);
        }
    }
    let best_of = |candidates: &[Candidate]| {
        candidates
            .iter()
            .filter(|c| c.limit_hits == 0)
            .min_by(|a, b| a.mean_distance_m.total_cmp(&b.mean_distance_m))
            .copied()
    };
    let coarse = best_of(&candidates).ok_or(TuneError::NoFeasible {
        d_min: COARSE_D.0,
        d_max: COARSE_D.1,
        m_min: COARSE_M.0,
        m_max: COARSE_M.1,
    })?;
    for d in log_grid(coarse.d / 1.5, coarse.d * 1.5, 7) {
        for m in log_grid(coarse.m / 1.8, coarse.m * 1.8, 7) {
            candidates.push(evaluate_desired_path(setup, share, edge, d, m)?);
        }
    }
    let best = best_of(&candidates).unwrap_or(coarse);
    let front = pareto_front(&candidates);
    Ok(TuneResult {
        candidates,
        best,
        front,
    })
}

/// One candidate of the tuning search, evaluated on the desired path alone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    /// Damping D of the edge-normal axis (base x) [s].
    pub d: f64,
    /// Inertia M of the edge-normal axis (base x) [s^2].
    pub m: f64,
    /// Mean distance of the desired path to the edge [m].
    pub mean_distance_m: f64,
    /// Peak acceleration along x of the filter's path, before the limit [m/s^2].
    pub peak_accel_x_mps2: f64,
    /// Cycles in which the desired path was held at the acceleration limit.
    pub limit_hits: u64,
}

/// The desired path for one (D, M) of the modified method with `edge` (x of the edge at a y, the
/// layout's true edge or one observed in a bag) as sensed path (an ideal camera seeing the same
/// horizon), without robot: the quick inner loop of `tune`. Distances are to the same edge.
pub fn evaluate_desired_path(
    setup: &SimulationSetup,
    share: &std::path::Path,
    edge: &dyn Fn(f64) -> Option<f64>,
    d: f64,
    m: f64,
) -> Result<Candidate, SimError> {
    let cell = crate::cell::CellConfig::from_params(&setup.trajectory.cell, share)?;
    let mut params = setup.trajectory.trajectory.clone();
    params.filter.method = Method::Modified;
    params.filter.d[0] = d;
    params.filter.m[0] = m;
    let mut g = TrajectoryGenerator::new(&params, &cell)?;
    let t0 = params.filter.cycle_time;
    let duration = params.start_delay + setup.passes as f64 * cell.reference.pass_duration();
    let (mut sum, mut count) = (0.0, 0usize);
    let mut filtered: Vec<f64> = Vec::new();
    for _ in 0..(duration / t0).ceil() as usize {
        // An image every cycle.
        g.observe_edge(edge, g.extra_steps(t0));
        let out = g.update();
        filtered.push(out.filtered.x);
        if let (Some(p), true) = (out.positions.first(), out.tau >= 0.3) {
            if let Some(e) = edge(p.y) {
                sum += (p.x - e).abs();
                count += 1;
            }
        }
    }
    // What the filter asks for, before the limit.
    let peak = filtered
        .windows(3)
        .map(|w| ((w[2] - 2.0 * w[1] + w[0]) / (t0 * t0)).abs())
        .fold(0.0, f64::max);
    Ok(Candidate {
        d,
        m,
        mean_distance_m: if count > 0 {
            sum / count as f64
        } else {
            f64::INFINITY
        },
        peak_accel_x_mps2: peak,
        limit_hits: g.counters().accel_limit_hits,
    })
}

/// The edge as a bag's observations saw it: every valid `/edge_servo/edge` point, the median x in
/// each 1 mm of y, linear in between; `None` in gaps of more than 4 mm or outside.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedEdge {
    ys: Vec<f64>,
    xs: Vec<f64>,
}

impl ObservedEdge {
    /// From (x, y) points of the edge on the work plane.
    pub fn from_points(points: impl IntoIterator<Item = (f64, f64)>) -> Self {
        let mut bins: std::collections::BTreeMap<i64, Vec<f64>> = Default::default();
        for (x, y) in points {
            if x.is_finite() && y.is_finite() {
                bins.entry((y * 1000.0).round() as i64).or_default().push(x);
            }
        }
        let (mut ys, mut xs) = (Vec::new(), Vec::new());
        for (bin, mut v) in bins {
            v.sort_by(f64::total_cmp);
            ys.push(bin as f64 / 1000.0);
            xs.push(v[v.len() / 2]);
        }
        ObservedEdge { ys, xs }
    }

    /// Number of 1 mm bins seen.
    pub fn len(&self) -> usize {
        self.ys.len()
    }

    /// Whether no point was seen, so [`Self::x_at`] is `None` everywhere.
    pub fn is_empty(&self) -> bool {
        self.ys.is_empty()
    }

    /// Edge x at `y`.
    pub fn x_at(&self, y: f64) -> Option<f64> {
        let i = self.ys.partition_point(|v| *v < y);
        if i < self.ys.len() && (self.ys[i] - y).abs() < 1e-9 {
            return Some(self.xs[i]);
        }
        let (a, b) = (i.checked_sub(1)?, i);
        let (ya, yb) = (self.ys[a], *self.ys.get(b)?);
        if yb - ya > 0.004 {
            return None;
        }
        Some(self.xs[a] + (y - ya) / (yb - ya) * (self.xs[b] - self.xs[a]))
    }

    /// The edge seen in a bag's `/edge_servo/edge`.
    #[cfg(feature = "ros")]
    pub fn from_bag(dir: &std::path::Path) -> Result<Self, crate::bag::BagError> {
        use crate::ros::msg::EdgeObservation;
        let reader = crate::bag::BagReader::open(dir)?;
        let mut points = Vec::new();
        for m in reader.messages() {
            let m = m?;
            if m.topic.name == crate::ros::topics::EDGE {
                let obs: EdgeObservation = m.decode()?;
                if obs.valid {
                    points.extend(obs.points.iter().map(|p| (p.x, p.y)));
                }
            }
        }
        Ok(Self::from_points(points))
    }
}

/// Candidates no other one beats in both mean distance and peak acceleration, by acceleration.
pub fn pareto_front(candidates: &[Candidate]) -> Vec<Candidate> {
    let mut front: Vec<Candidate> = candidates
        .iter()
        .filter(|c| {
            !candidates.iter().any(|o| {
                o.mean_distance_m <= c.mean_distance_m
                    && o.peak_accel_x_mps2 <= c.peak_accel_x_mps2
                    && (o.mean_distance_m < c.mean_distance_m
                        || o.peak_accel_x_mps2 < c.peak_accel_x_mps2)
            })
        })
        .copied()
        .collect();
    front.sort_by(|a, b| a.peak_accel_x_mps2.total_cmp(&b.peak_accel_x_mps2));
    front
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(d: f64, dist: f64, acc: f64) -> Candidate {
        Candidate {
            d,
            m: 0.0,
            mean_distance_m: dist,
            peak_accel_x_mps2: acc,
            limit_hits: 0,
        }
    }

    #[test]
    fn an_observed_edge_is_the_median_per_millimetre() {
        let pts = (0..300).map(|i| {
            let y = -0.1 + i as f64 * 0.0005;
            let noise = if i % 7 == 0 { 0.01 } else { 0.0 };
            (0.65 + 0.1 * y + noise, y)
        });
        let e = ObservedEdge::from_points(pts);
        assert!((e.x_at(0.0).unwrap() - 0.65).abs() < 1e-6);
        assert!((e.x_at(0.0203).unwrap() - (0.65 + 0.00203)).abs() < 1e-4);
        assert!(e.x_at(0.2).is_none());
        let gap = ObservedEdge::from_points([(0.6, 0.0), (0.6, 0.01)]);
        assert!(gap.x_at(0.005).is_none());
    }

    #[test]
    fn the_pareto_front_keeps_only_undominated_candidates() {
        let all = [
            c(1.0, 1.0, 5.0),
            c(2.0, 2.0, 2.0),
            c(3.0, 3.0, 3.0),
            c(4.0, 0.5, 9.0),
        ];
        let front = pareto_front(&all);
        let ds: Vec<f64> = front.iter().map(|c| c.d).collect();
        assert_eq!(ds, [2.0, 1.0, 4.0]);
    }
}
