//! Many closed-loop runs with different filter settings, in parallel: the grid of the paper's
//! figure 9, the comparison table of its figures 7 and 8, and `edge_servo tune`, which searches
//! D and M for the smallest mean distance to the edge without hitting the acceleration limit.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use serde::Serialize;

use crate::impedance::Method;
use crate::metrics::Metrics;
use crate::sim::{self, NoObserver, SimError, SimulationSetup};
use crate::trajectory::TrajectoryGenerator;

/// One run of a sweep: a label and the filter of the edge-normal axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    pub method: Method,
    pub d: f64,
    pub m: f64,
}

impl Variant {
    pub fn label(&self) -> String {
        match self.method {
            Method::Explicit => "explicit".into(),
            m => format!("{m} D={} M={}", self.d, self.m),
        }
    }

    /// `setup` with this filter on base x.
    pub fn apply(&self, setup: &SimulationSetup) -> SimulationSetup {
        let mut s = setup.clone();
        let f = &mut s.trajectory.trajectory.filter;
        f.method = self.method;
        f.d[0] = self.d;
        f.m[0] = self.m;
        s
    }
}

/// The paper's settings of figures 7 and 8: explicit, then 3.1 and 3.2 at each (D, M).
pub fn paper_variants() -> Vec<Variant> {
    let mut v = vec![Variant {
        method: Method::Explicit,
        d: 0.0,
        m: 0.0,
    }];
    for (d, m) in [(0.02, 0.0001), (0.06, 0.001), (0.2, 0.01)] {
        for method in [Method::Impedance, Method::Modified] {
            v.push(Variant { method, d, m });
        }
    }
    v
}

/// The grid of figure 9 (the modified method), with explicit as the baseline.
pub fn figure9_variants() -> Vec<Variant> {
    let mut v = vec![Variant {
        method: Method::Explicit,
        d: 0.0,
        m: 0.0,
    }];
    for d in [0.02, 0.06, 0.2] {
        for m in [0.0001, 0.001, 0.01] {
            v.push(Variant {
                method: Method::Modified,
                d,
                m,
            });
        }
    }
    v
}

/// Runs every variant of `setup` on `jobs` threads; results in the order of `variants`.
pub fn run_all(
    setup: &SimulationSetup,
    share: &std::path::Path,
    variants: &[Variant],
    jobs: usize,
    on_done: &(dyn Fn(usize, &Variant) + Sync),
) -> Vec<Result<Metrics, SimError>> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Metrics, SimError>>>> =
        Mutex::new((0..variants.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1).min(variants.len().max(1)) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(variant) = variants.get(i) else {
                    break;
                };
                let started = std::time::Instant::now();
                let result = sim::run(&variant.apply(setup), share, &mut NoObserver).map(|r| {
                    let mut m = r.metrics;
                    m.wall_s = started.elapsed().as_secs_f64();
                    m
                });
                results.lock().expect("no panics while holding the lock")[i] = Some(result);
                on_done(i, variant);
            });
        }
    });
    results
        .into_inner()
        .expect("no panics while holding the lock")
        .into_iter()
        .map(|r| r.expect("every variant ran"))
        .collect()
}

/// A markdown table of runs.
pub fn markdown(rows: &[Metrics]) -> String {
    let mut s = String::from(
        "| method | D [s] | M [s^2] | mean edge distance, desired [mm] | mean edge distance, actual [mm] | max, actual [mm] | peak Cartesian accel. [m/s^2] (x) | peak joint command accel. [rad/s^2] | accel. limit hits | lag [ms] |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for m in rows {
        s += &format!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.1} | {:.2} ({:.2}) | {:.0} | {} | {:.0} |\n",
            m.method,
            m.d,
            m.m,
            m.mean_edge_distance_desired_m * 1e3,
            m.mean_edge_distance_actual_m * 1e3,
            m.max_edge_distance_actual_m * 1e3,
            m.peak_cartesian_accel_desired_mps2,
            m.peak_cartesian_accel_desired_x_mps2,
            m.peak_joint_accel_command_max(),
            m.accel_limit_hits,
            m.lag_s * 1e3
        );
    }
    s
}

/// The same as CSV, one line per run.
pub fn csv(rows: &[Metrics]) -> String {
    let mut s = String::from(
        "method,D_s,M_s2,layout,mean_edge_distance_desired_m,mean_edge_distance_actual_m,max_edge_distance_actual_m,mean_tracking_error_m,peak_cartesian_accel_desired_mps2,peak_cartesian_accel_desired_x_mps2,peak_joint_accel_command_radps2_max,accel_limit_hits,lag_s\n",
    );
    for m in rows {
        s += &format!(
            "{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{:.3},{},{:.4}\n",
            m.method,
            m.d,
            m.m,
            m.layout,
            m.mean_edge_distance_desired_m,
            m.mean_edge_distance_actual_m,
            m.max_edge_distance_actual_m,
            m.mean_tracking_error_m,
            m.peak_cartesian_accel_desired_mps2,
            m.peak_cartesian_accel_desired_x_mps2,
            m.peak_joint_accel_command_max(),
            m.accel_limit_hits,
            m.lag_s
        );
    }
    s
}

/// One candidate of the tuning search, evaluated on the desired path alone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Candidate {
    pub d: f64,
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
        let (first, positions) = g.sample_steps(4);
        let seen: Vec<Option<f64>> = positions.iter().map(|p| edge(p.y)).collect();
        g.observe(first, &seen);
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
