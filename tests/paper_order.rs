//! The comparison of the paper's figures 7 and 8 on the figure-1-like layout keeps the paper's
//! order (not its values): explicit tracks closest but runs at the acceleration limit; at every
//! setting the modified method (3.2) is closer to the edge than 3.1, and 3.1 lags visibly.
//! The numbers are in docs/measurements.md; `edge_servo sweep --grid paper` regenerates them.

use edge_servo::cell::source_share_dir;
use edge_servo::impedance::Method;
use edge_servo::sim::SimulationSetup;
use edge_servo::sweep;

fn setup(passes: usize) -> SimulationSetup {
    SimulationSetup::load(&source_share_dir(), &[], &[], passes, 0.003).unwrap()
}

#[test]
fn the_paper_comparison_keeps_its_order() {
    let variants = sweep::paper_variants();
    let runs: Vec<_> = sweep::run_all(&setup(2), &source_share_dir(), &variants, 2, &|_, _| {})
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    let find = |method: Method, d: f64| {
        let i = variants
            .iter()
            .position(|v| v.method == method && v.d == d)
            .unwrap();
        &runs[i]
    };
    let explicit = find(Method::Explicit, 0.0);
    assert!(explicit.mean_edge_distance_actual_m < 0.001, "{explicit:?}");
    assert!(
        explicit.accel_limit_hits > 0,
        "explicit never reached the limit"
    );
    let mut last_31 = explicit.mean_edge_distance_actual_m;
    let mut last_lag_31 = explicit.lag_s;
    for d in [0.02, 0.06, 0.2] {
        let (i31, i32) = (find(Method::Impedance, d), find(Method::Modified, d));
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
        for run in [i31, i32] {
            assert!(
                run.peak_cartesian_accel_desired_x_mps2
                    <= explicit.peak_cartesian_accel_desired_x_mps2 * 1.01,
                "D = {d}: {run:?}"
            );
            if d >= 0.06 {
                assert!(
                    run.accel_limit_hits < explicit.accel_limit_hits,
                    "D = {d}: {run:?}"
                );
            }
        }
        last_31 = e31;
        last_lag_31 = i31.lag_s;
    }
    // The paper's ratio of 3.2 to 3.1 is 0.26 and 0.33 at its first two settings.
    for d in [0.02, 0.06] {
        let ratio = find(Method::Modified, d).mean_edge_distance_actual_m
            / find(Method::Impedance, d).mean_edge_distance_actual_m;
        assert!(ratio < 0.7, "D = {d}: 3.2 / 3.1 = {ratio}");
    }
    // Smoothing buys acceleration: the heaviest setting never reaches the limit.
    assert_eq!(find(Method::Modified, 0.2).accel_limit_hits, 0);
}
