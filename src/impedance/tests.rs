use super::*;
use proptest::prelude::*;

fn params(method: Method, d: f64, m: f64) -> ImpedanceParams {
    ImpedanceParams {
        method,
        d: [d, 0.0, 0.0],
        m: [m, 0.0, 0.0],
        ..Default::default()
    }
}

/// The paper's three settings.
const SETTINGS: [(f64, f64); 3] = [(0.02, 0.0001), (0.06, 0.001), (0.2, 0.01)];

/// Runs the filter in closed loop over a sensed path given per absolute step (x axis only), each
/// cycle seeing u(k-1) .. u(k+n_i), with the committed values as history. Returns the committed
/// x(k) and, per cycle, the whole output.
fn closed_loop(
    filter: &mut ImpedanceFilter,
    path: impl Fn(isize) -> f64,
    cycles: usize,
) -> (Vec<f64>, Vec<Vec<f64>>) {
    let p = filter.params().clone();
    let mut history = [
        Vector3::new(path(-2), 0.0, 0.0),
        Vector3::new(path(-1), 0.0, 0.0),
    ];
    let mut out = vec![Vector3::zeros(); p.n_d + 1];
    let mut committed = Vec::new();
    let mut outputs = Vec::new();
    for k in 0..cycles as isize {
        let sensed: Vec<Vector3<f64>> = (-1..=p.n_i as isize)
            .map(|i| Vector3::new(path(k + i), 0.0, 0.0))
            .collect();
        filter.update(&sensed, &history, &mut out);
        committed.push(out[0].x);
        outputs.push(out.iter().map(|v| v.x).collect());
        history = [history[1], out[0]];
    }
    (committed, outputs)
}

fn peak_acceleration(x: &[f64]) -> f64 {
    x.windows(3)
        .map(|w| (w[2] - 2.0 * w[1] + w[0]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn without_d_and_m_every_method_is_explicit() {
    let path = |l: isize| {
        if l < 30 {
            0.01
        } else {
            0.01 + 0.002 * (l - 30) as f64
        }
    };
    let mut explicit = ImpedanceFilter::new(&params(Method::Explicit, 0.0, 0.0)).unwrap();
    let (want, _) = closed_loop(&mut explicit, path, 80);
    for (l, x) in want.iter().enumerate() {
        assert!((x - path(l as isize)).abs() < 1e-15);
    }
    for method in [Method::Impedance, Method::Modified] {
        let mut f = ImpedanceFilter::new(&params(method, 0.0, 0.0)).unwrap();
        let (got, _) = closed_loop(&mut f, path, 80);
        assert_eq!(got, want, "{method}");
    }
}

#[test]
fn explicit_ignores_d_and_m() {
    let mut f = ImpedanceFilter::new(&params(Method::Explicit, 0.2, 0.01)).unwrap();
    let path = |l: isize| (l as f64 * 0.3).sin() * 0.01;
    let (got, _) = closed_loop(&mut f, path, 50);
    for (l, x) in got.iter().enumerate() {
        assert!((x - path(l as isize)).abs() < 1e-15);
    }
}

#[test]
fn a_straight_sensed_line_passes_through_unchanged() {
    // Parallel to the reference: every method, every setting.
    let offset = |_: isize| 0.004;
    // Sloped (the edge crosses the reference at 0.3 rad): explicit and modified are exact; the
    // forward recurrence of 3.1 follows it with its delay, checked below.
    let slope = |l: isize| 0.002 + 0.0025 * l as f64;
    for (d, m) in SETTINGS {
        for method in [Method::Explicit, Method::Impedance, Method::Modified] {
            let mut f = ImpedanceFilter::new(&params(method, d, m)).unwrap();
            let (got, _) = closed_loop(&mut f, offset, 60);
            for x in &got {
                assert!((x - 0.004).abs() < 1e-12, "{method} D={d}: {x}");
            }
        }
        let mut f = ImpedanceFilter::new(&params(Method::Modified, d, m)).unwrap();
        let (got, _) = closed_loop(&mut f, slope, 60);
        for (l, x) in got.iter().enumerate() {
            assert!(
                (x - slope(l as isize)).abs() < 1e-9,
                "modified D={d} step {l}: {x}"
            );
        }
    }
}

/// Cycle at which the committed path first crosses half of a step from 0 to 1 placed at cycle 40.
fn half_crossing(mut f: ImpedanceFilter) -> f64 {
    let (x, _) = closed_loop(&mut f, |l| if l < 40 { 0.0 } else { 0.01 }, 120);
    let k = x
        .iter()
        .position(|v| *v >= 0.005)
        .expect("reaches half the step");
    // Linear interpolation between the samples around the crossing.
    k as f64 - 1.0 + (0.005 - x[k - 1]) / (x[k] - x[k - 1])
}

#[test]
fn impedance_lags_a_step_while_modified_does_not() {
    for (d, m) in SETTINGS {
        let lag_31 = half_crossing(ImpedanceFilter::new(&params(Method::Impedance, d, m)).unwrap());
        let lag_32 = half_crossing(ImpedanceFilter::new(&params(Method::Modified, d, m)).unwrap());
        // The step sits between cycles 39 and 40: a filter without delay crosses half of it
        // there; 3.1 crosses about D / T0 cycles later.
        // 3.2 smooths both ways and may even start early; it never crosses late.
        assert!(lag_32 < 39.5 + 0.5, "modified D={d}: {lag_32}");
        let delay = d / 0.012;
        assert!(
            lag_31 - 39.5 > 0.5 * delay,
            "impedance D={d}: {lag_31}, expected about +{delay}"
        );
    }
}

#[test]
fn the_horizon_is_long_enough_when_the_output_stops_changing() {
    // Committed path over a vertex for growing n_i against n_i = 200. The recurrence of 3.1 is
    // causal and does not depend on n_i at all. 3.2 converges; the n_i it needs grows with the
    // smoothing (measured: at n_i = 25, 0.0000 mm at D = 0.02, 0.045 mm at D = 0.06, 7.4 mm at
    // D = 0.2, where about 80 steps are needed, more than the default camera sees).
    let path = |l: isize| {
        if l < 50 {
            0.0
        } else {
            0.0025 * (l - 50) as f64
        }
    };
    for ((d, m), enough) in SETTINGS.into_iter().zip([20, 30, 80]) {
        for method in [Method::Impedance, Method::Modified] {
            let run = |n_i| {
                let p = ImpedanceParams {
                    n_i,
                    ..params(method, d, m)
                };
                closed_loop(&mut ImpedanceFilter::new(&p).unwrap(), path, 150).0
            };
            let long = run(200);
            let diff = |n_i| {
                let short = run(n_i);
                short
                    .iter()
                    .zip(&long)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            };
            if method == Method::Impedance {
                assert!(diff(15) < 1e-12, "3.1 D={d} depends on n_i");
                continue;
            }
            let diffs: Vec<f64> = [15, 20, 25, 30, 40, 60].map(diff).to_vec();
            assert!(
                diffs.windows(2).all(|w| w[1] <= w[0] + 1e-12),
                "3.2 D={d}: {diffs:?}"
            );
            assert!(
                diff(enough) < 5e-5,
                "3.2 D={d}: n_i = {enough} still differs by {}",
                diff(enough)
            );
        }
    }
}

#[test]
fn the_desired_path_is_time_invariant() {
    // The value for step k+1 computed at cycle k equals the one computed at cycle k+1 when the
    // sensed path does not change (section 3.3).
    let path = |l: isize| {
        if l < 50 {
            0.0
        } else {
            0.0025 * (l - 50) as f64
        }
    };
    for method in [Method::Impedance, Method::Modified] {
        let p = ImpedanceParams {
            n_i: 80,
            ..params(method, 0.06, 0.001)
        };
        let (_, outputs) = closed_loop(&mut ImpedanceFilter::new(&p).unwrap(), path, 100);
        for k in 0..99 {
            for i in 1..=p.n_d {
                let (now, next) = (outputs[k][i], outputs[k + 1][i - 1]);
                assert!(
                    (now - next).abs() < 1e-6,
                    "{method} cycle {k} row {i}: {now} vs {next}"
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn the_filter_never_amplifies_the_peak_acceleration(
        knots in prop::collection::vec((2usize..30, -0.004f64..0.004, -0.01f64..0.01), 2..8),
        setting in 0usize..3,
        modified in any::<bool>(),
    ) {
        // A random piecewise-linear path with vertices (slope changes) and steps.
        let mut segments = Vec::new();
        let (mut l, mut x) = (0isize, 0.0);
        for (len, slope, step) in &knots {
            x += step;
            segments.push((l, x, *slope));
            x += slope * *len as f64;
            l += *len as isize;
        }
        let path = |k: isize| {
            let (l0, x0, s) = segments.iter().rev().find(|(l0, _, _)| *l0 <= k).copied()
                .unwrap_or((0, 0.0, 0.0));
            x0 + s * (k - l0).max(0) as f64
        };
        let (d, m) = SETTINGS[setting];
        let method = if modified { Method::Modified } else { Method::Impedance };
        let p = ImpedanceParams { n_i: 60, ..params(method, d, m) };
        let (x, _) = closed_loop(&mut ImpedanceFilter::new(&p).unwrap(), path, l as usize + 40);
        let input: Vec<f64> = (-2..(l + 40)).map(path).collect();
        let (out_peak, in_peak) = (peak_acceleration(&x), peak_acceleration(&input));
        prop_assert!(out_peak <= in_peak * (1.0 + 1e-9), "{} D={}: {} > {}", method, d, out_peak, in_peak);
    }
}

#[test]
fn invalid_parameters_are_refused_with_a_reason() {
    let cases: Vec<(ImpedanceParams, &str)> = vec![
        (params(Method::Modified, -0.1, 0.001), "D[0]"),
        (params(Method::Modified, 0.06, f64::NAN), "M[0]"),
        (
            ImpedanceParams {
                e: [0.0, 1.0, 1.0],
                ..Default::default()
            },
            "E[0]",
        ),
        (
            ImpedanceParams {
                n_i: 10,
                n_d: 15,
                ..Default::default()
            },
            "n_i",
        ),
        (
            ImpedanceParams {
                n_d: 0,
                ..Default::default()
            },
            "n_d",
        ),
        (
            ImpedanceParams {
                cycle_time: 0.0,
                ..Default::default()
            },
            "cycle_time",
        ),
        (params(Method::Impedance, 0.06, 0.0), "stable"),
        (params(Method::Impedance, 0.0, 0.001), "stable"),
    ];
    for (p, what) in cases {
        let e = ImpedanceFilter::new(&p).unwrap_err().to_string();
        assert!(e.contains(what), "expected '{what}' in: {e}");
    }
    let e = "fast".parse::<Method>().unwrap_err().to_string();
    assert!(e.contains("fast") && e.contains("modified"), "{e}");
}

#[test]
fn the_acceleration_limiter_holds_the_limit_and_reports_it() {
    let t = 0.012;
    let limit = Vector3::new(4.0, 4.0, 4.0);
    // The desired path steps by 50 mm (a step in the edge followed by explicit control): the
    // limited path starts to move before the step (it sees it on the horizon), overshoots by
    // little and then follows exactly.
    let target = |k: usize| if k < 10 { 0.0 } else { 0.05 };
    let mut history = [Vector3::zeros(); 2];
    let mut committed = Vec::new();
    let mut hits = 0;
    for k in 0..120 {
        let mut path: Vec<Vector3<f64>> = (0..16)
            .map(|i| Vector3::new(target(k + i), 0.0, 0.0))
            .collect();
        let hit = limit_acceleration(&history, &mut path, &[limit], t);
        assert!(!hit[1] && !hit[2]);
        hits += hit[0] as usize;
        committed.push(path[0].x);
        history = [history[1], path[0]];
    }
    assert!(hits > 5, "{hits}");
    let mut all = vec![0.0, 0.0];
    all.extend(&committed);
    for w in all.windows(3) {
        let a = (w[2] - 2.0 * w[1] + w[0]) / (t * t);
        assert!(a.abs() <= 4.0 * (1.0 + 1e-6), "{a}");
    }
    let overshoot = committed.iter().fold(0.0_f64, |m, x| m.max(x - 0.05));
    assert!(overshoot < 0.1 * 0.05, "overshoot {overshoot}");
    assert!(committed[9] > 0.001, "no anticipation: {}", committed[9]);
    // The fastest possible transfer of 50 mm at 4 m/s^2 takes 2 sqrt(0.05 / 4) = 0.22 s.
    let settled = committed
        .iter()
        .rposition(|x| (x - 0.05).abs() > 1e-4)
        .unwrap()
        + 1;
    assert!(
        settled as f64 * t < 0.22 + 0.25,
        "settled after {} s",
        settled as f64 * t
    );
    assert!(committed[settled..].iter().all(|x| (x - 0.05).abs() < 1e-4));
    assert!((committed.last().unwrap() - 0.05).abs() < 1e-12);

    // A feasible path is left exactly alone.
    let history = [Vector3::zeros(); 2];
    let mut smooth: Vec<Vector3<f64>> = (1..10)
        .map(|i| Vector3::new(1e-5 * (i * i) as f64, 0.0, 0.0))
        .collect();
    let before = smooth.clone();
    assert_eq!(
        limit_acceleration(&history, &mut smooth, &[limit], t),
        [false; 3]
    );
    assert_eq!(smooth, before);
}
