//! Many closed-loop runs with different filter settings, in parallel: the grid of the paper's
//! figure 9 and the comparison table of its figures 7 and 8 (`edge_servo sweep`), and the
//! closed-loop check of what `crate::tune` found.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::impedance::Method;
use crate::metrics::Metrics;
use crate::sim::{self, NoObserver, SimError, SimulationSetup};

/// One run of a sweep: a label and the filter of the edge-normal axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Filter method of the run.
    pub method: Method,
    /// Damping D of the edge-normal axis (base x) [s].
    pub d: f64,
    /// Inertia M of the edge-normal axis (base x) [s^2].
    pub m: f64,
}

impl Variant {
    /// Name of the run for progress and error messages: `explicit` or `ruckig`, or the method
    /// with D and M (`modified D=0.06 M=0.001`).
    pub fn label(&self) -> String {
        label(self.method, self.d, self.m)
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

/// The name of a run: `explicit` and `ruckig` take no D and M, the filters are named with them.
pub fn label(method: Method, d: f64, m: f64) -> String {
    match method {
        Method::Explicit | Method::Ruckig => method.to_string(),
        method => format!("{method} D={d} M={m}"),
    }
}

/// The paper's settings of figures 7 and 8: explicit, then 3.1 and 3.2 at each (D, M); and
/// the peer, Ruckig, when the build has it.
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
    if cfg!(feature = "ruckig") {
        v.push(Variant {
            method: Method::Ruckig,
            d: 0.0,
            m: 0.0,
        });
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
        "| method | D [s] | M [s^2] | mean edge distance, desired [mm] | mean edge distance, actual [mm] | max, actual [mm] | peak Cartesian accel. [m/s^2] (x) | peak joint command accel. [rad/s^2] | accel. limit hits | lag [ms] | planning [µs/cycle], median (p99) |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for m in rows {
        s += &format!(
            "| {} | {} | {} | {:.2} | {:.2} | {:.1} | {:.2} ({:.2}) | {:.0} | {} | {:.0} | {:.0} ({:.0}) |\n",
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
            m.lag_s * 1e3,
            m.planning_us_median,
            m.planning_us_p99
        );
    }
    s
}

/// The same as CSV, one line per run.
pub fn csv(rows: &[Metrics]) -> String {
    let mut s = String::from(
        "method,D_s,M_s2,layout,mean_edge_distance_desired_m,mean_edge_distance_actual_m,max_edge_distance_actual_m,mean_tracking_error_m,peak_cartesian_accel_desired_mps2,peak_cartesian_accel_desired_x_mps2,peak_joint_accel_command_radps2_max,accel_limit_hits,lag_s,planning_us_median,planning_us_p99\n",
    );
    for m in rows {
        s += &format!(
            "{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.4},{:.4},{:.3},{},{:.4},{:.1},{:.1}\n",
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
            m.lag_s,
            m.planning_us_median,
            m.planning_us_p99
        );
    }
    s
}
