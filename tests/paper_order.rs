//! The comparison of the paper's figures 7 and 8 on the figure-1-like layout keeps the paper's
//! order (not its values): explicit tracks closest but runs at the acceleration limit; at every
//! setting the modified method (3.2) is closer to the edge than 3.1, and 3.1 lags visibly.
//! With the `ruckig` feature the peer is in the table too, and lags where 3.2 does not.
//! The numbers are in docs/measurements.md; `edge_servo sweep --grid paper` regenerates them.

use edge_servo::cell::source_share_dir;
use edge_servo::impedance::Method;
use edge_servo::metrics::Metrics;
use edge_servo::sim::{self, NoObserver, SimulationSetup};
use edge_servo::sweep::{self, Variant};

fn setup(passes: usize) -> SimulationSetup {
    SimulationSetup::load(&source_share_dir(), &[], &[], passes, 0.003).unwrap()
}

/// Peak |x''| of a sampled path: the second difference over T0^2, skipping cycles where a
/// sample is missing.
fn peak_second_difference(x: &[Option<f64>], t0: f64) -> f64 {
    x.windows(3)
        .filter_map(|w| Some(((w[2]? - 2.0 * w[1]? + w[0]?) / (t0 * t0)).abs()))
        .fold(0.0, f64::max)
}

/// One closed-loop run: its metrics, the peak |x''| of its desired path and the peak |x''| of
/// the true edge under the reference (what explicit control would have to do without the
/// limit), both computed here from the trace and not from the run's `limited` flags or
/// metrics.
fn run(setup: &SimulationSetup, variant: &Variant) -> (Metrics, f64, f64) {
    let r = sim::run(&variant.apply(setup), &source_share_dir(), &mut NoObserver).unwrap();
    let t0 = setup.trajectory.trajectory.filter.cycle_time;
    let desired: Vec<_> = r.trace.iter().map(|s| Some(s.desired[0])).collect();
    let edge: Vec<_> = r
        .trace
        .iter()
        .map(|s| s.edge_at_reference.filter(|_| s.moving))
        .collect();
    (
        r.metrics,
        peak_second_difference(&desired, t0),
        peak_second_difference(&edge, t0),
    )
}

#[test]
fn the_paper_comparison_keeps_its_order() {
    let setup = setup(2);
    let t0 = setup.trajectory.trajectory.filter.cycle_time;
    let limit_x = setup.trajectory.trajectory.max_acceleration[0];
    let variants = sweep::paper_variants();
    // Seven short deterministic runs: a second in all, in sequence.
    let runs: Vec<(Metrics, f64, f64)> = variants.iter().map(|v| run(&setup, v)).collect();
    for (v, (m, peak_x, peak_edge)) in variants.iter().zip(&runs) {
        println!(
            "{:<28} edge {:.3} mm  lag {:+.4} s  limit hits {:>4}  peak x'' {:.3} m/s^2 (edge {:.0})",
            v.label(),
            m.mean_edge_distance_actual_m * 1e3,
            m.lag_s,
            m.accel_limit_hits,
            peak_x,
            peak_edge
        );
    }
    let find = |method: Method, d: f64| {
        let i = variants
            .iter()
            .position(|v| v.method == method && v.d == d)
            .unwrap();
        &runs[i]
    };
    // No run's desired path exceeds the x limit of the trajectory's parameters (8 m/s^2),
    // explicit included: the guard holds it there. Measured (`cargo test --release --test
    // paper_order -- --nocapture`, which prints the table): 4.23 m/s^2 for explicit, where the
    // joints' budget binds before the Cartesian cap, 0.68 m/s^2 at D = 0.2 s.
    for (v, (_, peak_x, peak_edge)) in variants.iter().zip(&runs) {
        assert!(
            *peak_x <= limit_x * 1.001,
            "{}: peak desired x'' {peak_x} m/s^2 above the limit {limit_x}",
            v.label()
        );
        // The edge itself asks for more at its vertices (measured 18.7 m/s^2 at figure 1's
        // sharpest vertex): the limit is what holds the path below it.
        assert!(
            *peak_edge > 2.0 * limit_x,
            "{}: the edge's own peak x'' is only {peak_edge} m/s^2",
            v.label()
        );
    }
    let (explicit, explicit_peak_x, _) = find(Method::Explicit, 0.0);
    assert!(explicit.mean_edge_distance_actual_m < 0.001, "{explicit:?}");
    assert!(
        explicit.accel_limit_hits > 0,
        "explicit never reached the limit"
    );
    let mut last_31 = explicit.mean_edge_distance_actual_m;
    let mut last_lag_31 = explicit.lag_s;
    for d in [0.02, 0.06, 0.2] {
        let ((i31, peak_31, _), (i32, peak_32, _)) =
            (find(Method::Impedance, d), find(Method::Modified, d));
        let (e31, e32) = (
            i31.mean_edge_distance_actual_m,
            i32.mean_edge_distance_actual_m,
        );
        assert!(
            e32 < e31,
            "D = {d}: 3.2 {e32} m is not closer than 3.1 {e31} m"
        );
        assert!(
            e31 > last_31,
            "3.1 does not get worse with more smoothing at D = {d}"
        );
        assert!(
            i31.lag_s > i32.lag_s + 0.01,
            "D = {d}: 3.1 lag {} s, 3.2 {} s",
            i31.lag_s,
            i32.lag_s
        );
        assert!(
            i31.lag_s > last_lag_31,
            "3.1 lag does not grow with D at D = {d}"
        );
        // Light smoothing still runs into the limit at the vertices (3.1 even a few cycles
        // more often than explicit: its lag puts it at the limit longer), but never above the
        // peak explicit reaches; from D = 0.06 s on, both hit the limit less often.
        for (run, peak_x) in [(i31, peak_31), (i32, peak_32)] {
            assert!(
                *peak_x <= explicit_peak_x * 1.01,
                "D = {d}: peak x'' {peak_x} m/s^2, explicit {explicit_peak_x}: {run:?}"
            );
            if d >= 0.06 {
                assert!(
                    run.accel_limit_hits < explicit.accel_limit_hits,
                    "D = {d}: {run:?}"
                );
            }
        }
        // 3.1 lags by about D (eq. (6) on a ramp lags by exactly D; the edge's vertices and
        // the limit make it measured 0.021, 0.057 and 0.138 s for D = 0.02, 0.06 and 0.2 s);
        // 3.2 does not lag (measured 0.000 and 0.003 s for the first two; at D = 0.2 s the
        // least-squares shift of a path this smooth is no longer a lag, measured -0.126 s).
        assert!(
            (i31.lag_s - d).abs() <= 0.5 * d,
            "D = {d}: 3.1 lag {} s, not within 50 % of D",
            i31.lag_s
        );
        if d <= 0.06 {
            assert!(
                i32.lag_s.abs() < t0,
                "D = {d}: 3.2 lag {} s, more than one cycle",
                i32.lag_s
            );
        }
        last_31 = e31;
        last_lag_31 = i31.lag_s;
    }
    // The paper's ratio of 3.2 to 3.1 is 0.26 and 0.33 at its first two settings; measured
    // here 0.25 and 0.53.
    for (d, bound) in [(0.02, 0.4), (0.06, 0.65)] {
        let ratio = find(Method::Modified, d).0.mean_edge_distance_actual_m
            / find(Method::Impedance, d).0.mean_edge_distance_actual_m;
        assert!(
            ratio <= bound,
            "D = {d}: 3.2 / 3.1 = {ratio}, bound {bound}"
        );
    }
    // Smoothing buys acceleration: the heaviest setting never reaches the limit.
    assert_eq!(find(Method::Modified, 0.2).0.accel_limit_hits, 0);
    // The peer: Ruckig towards the current target, within the same limit (checked above for
    // every run), lags where 3.2 does not and ends farther from the edge (measured on 4 passes:
    // 5.76 against 2.49 mm, lag 0.030 against 0.003 s; docs/measurements.md).
    if cfg!(feature = "ruckig") {
        let (ruckig, _, _) = find(Method::Ruckig, 0.0);
        let (modified, _, _) = find(Method::Modified, 0.06);
        assert!(
            ruckig.lag_s > modified.lag_s + 2.0 * t0,
            "ruckig lag {} s, 3.2 at D = 0.06 s {} s",
            ruckig.lag_s,
            modified.lag_s
        );
        assert!(
            ruckig.mean_edge_distance_actual_m > 1.5 * modified.mean_edge_distance_actual_m,
            "ruckig {ruckig:?}"
        );
        assert!(ruckig.accel_limit_hits > 0, "Ruckig never at its limit");
    }
}
