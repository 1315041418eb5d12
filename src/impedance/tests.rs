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

// The equations themselves, written out here from the paper, independent of how the filter
// computes its coefficients: a factor 2 in D/(2 T0), M/T0^2 or E fails these.

/// One cycle's inputs on x: u(-1) .. u(n_i) and x(-2), x(-1), a few cm, seeded.
fn random_inputs(seed: u64, n_i: usize) -> (Vec<f64>, [f64; 2]) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let u = (0..n_i + 2)
        .map(|_| rng.random_range(-0.02..0.02))
        .collect();
    (
        u,
        [rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02)],
    )
}

/// The filter's whole output x(0) .. x(n_i) on x for those inputs.
fn whole_output(p: &ImpedanceParams, u: &[f64], history: [f64; 2]) -> Vec<f64> {
    let mut f = ImpedanceFilter::new(p).unwrap();
    let sensed: Vec<Vector3<f64>> = u.iter().map(|&v| Vector3::new(v, 0.0, 0.0)).collect();
    let h = history.map(|v| Vector3::new(v, 0.0, 0.0));
    let mut out = vec![Vector3::zeros(); p.n_i + 1];
    f.update(&sensed, &h, &mut out);
    out.iter().map(|v| v.x).collect()
}

/// Eq. (6)'s left side minus its right side at step i, for the path `x` (x(l) for any l).
fn eq6_residual(p: &ImpedanceParams, x: &dyn Fn(isize) -> f64, u: f64, i: isize) -> f64 {
    let (e, d, m, t0) = (p.e[0], p.d[0], p.m[0], p.cycle_time);
    e * x(i)
        + d / (2.0 * t0) * (x(i + 1) - x(i - 1))
        + m / (t0 * t0) * (x(i + 1) - 2.0 * x(i) + x(i - 1))
        - u
}

#[test]
fn the_impedance_output_satisfies_eq_6_at_every_step_of_the_horizon() {
    for (d, m) in SETTINGS {
        let p = params(Method::Impedance, d, m);
        for seed in 0..20 {
            let (u, h) = random_inputs(seed, p.n_i);
            let out = whole_output(&p, &u, h);
            let x = |l: isize| match l {
                -2 => h[0],
                -1 => h[1],
                l => out[l as usize],
            };
            // Run forward from x(-2), x(-1): eq. (6) at i = -1 .. n_i - 1 gives x(0) .. x(n_i).
            for i in -1..p.n_i as isize {
                let r = eq6_residual(&p, &x, u[(i + 1) as usize], i);
                assert!(r.abs() < 1e-9, "D={d} seed {seed} step {i}: residual {r:e}");
            }
        }
    }
}

#[test]
fn a_hand_solved_impedance_case() {
    // T0 = 0.1 s, E = 1, D = 0.2 s, M = 0.01 s^2: D/(2 T0) = 1 and M/T0^2 = 1, so eq. (6),
    //   x(i) + (x(i+1) - x(i-1)) + (x(i+1) - 2 x(i) + x(i-1)) = u(i),
    // is 2 x(i+1) - x(i) = u(i), i.e. x(i+1) = (u(i) + x(i)) / 2. From x(-2) = x(-1) = 0 and
    // u(-1 .. 2) = 2, 4, 6, 8: x(0) = (2 + 0)/2 = 1, x(1) = (4 + 1)/2 = 2.5,
    // x(2) = (6 + 2.5)/2 = 4.25.
    let p = ImpedanceParams {
        method: Method::Impedance,
        d: [0.2, 0.0, 0.0],
        m: [0.01, 0.0, 0.0],
        n_i: 2,
        n_d: 1,
        cycle_time: 0.1,
        ..Default::default()
    };
    let out = whole_output(&p, &[2.0, 4.0, 6.0, 8.0], [0.0, 0.0]);
    for (got, want) in out.iter().zip([1.0, 2.5, 4.25]) {
        assert!((got - want).abs() < 1e-12, "{out:?}");
    }
}

/// The cost of section 3.2 for the unknowns x(0) .. x(n_i), from eqs. (8) to (10): over the
/// path with x(-2), x(-1) given and, beyond the horizon, the sensed path extended linearly
/// (x(l) = u(l) for l > n_i, section 3.3), the sum of the squares of
/// `E (x(i) - u(i))`, `D/(2 T0) (x(i+1) - x(i-1))` and `M/T0^2 (x(i+1) - 2 x(i) + x(i-1))`.
/// Summed over i = -1 .. n_i + 6: terms further out involve only known values (constants).
fn cost_3_2(p: &ImpedanceParams, u: &[f64], h: [f64; 2], unknowns: &[f64]) -> f64 {
    let n_i = p.n_i as isize;
    let u_at = |l: isize| {
        if l <= n_i {
            u[(l + 1) as usize]
        } else {
            let (a, b) = (u[(n_i + 1) as usize], u[n_i as usize]);
            a + (l - n_i) as f64 * (a - b)
        }
    };
    let x = |l: isize| match l {
        -2 => h[0],
        -1 => h[1],
        l if l <= n_i => unknowns[l as usize],
        l => u_at(l),
    };
    let (e, d, m, t0) = (p.e[0], p.d[0], p.m[0], p.cycle_time);
    (-1..=n_i + 6)
        .map(|i| {
            let eq8 = e * (x(i) - u_at(i));
            let eq9 = d / (2.0 * t0) * (x(i + 1) - x(i - 1));
            let eq10 = m / (t0 * t0) * (x(i + 1) - 2.0 * x(i) + x(i - 1));
            eq8 * eq8 + eq9 * eq9 + eq10 * eq10
        })
        .sum()
}

/// The cost's gradient by central differences (exact for a quadratic, up to rounding).
fn cost_gradient(p: &ImpedanceParams, u: &[f64], h: [f64; 2], x: &[f64]) -> Vec<f64> {
    let step = 1e-4;
    (0..x.len())
        .map(|j| {
            let (mut a, mut b) = (x.to_vec(), x.to_vec());
            a[j] += step;
            b[j] -= step;
            (cost_3_2(p, u, h, &a) - cost_3_2(p, u, h, &b)) / (2.0 * step)
        })
        .collect()
}

#[test]
fn the_modified_output_minimises_the_cost_of_eqs_8_to_10() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let max_abs = |g: &[f64]| g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for (d, m) in SETTINGS {
        let p = params(Method::Modified, d, m);
        for seed in 0..10 {
            let (u, h) = random_inputs(seed, p.n_i);
            let out = whole_output(&p, &u, h);
            // The gradient vanishes at the output, against its size at the sensed path itself.
            let at_output = max_abs(&cost_gradient(&p, &u, h, &out));
            let at_sensed = max_abs(&cost_gradient(&p, &u, h, &u[1..]));
            assert!(
                at_output < 1e-7 * at_sensed,
                "D={d} seed {seed}: gradient {at_output:e} (at the sensed path {at_sensed:e})"
            );
            // And no perturbation lowers the cost.
            let best = cost_3_2(&p, &u, h, &out);
            for _ in 0..50 {
                let moved: Vec<f64> = out
                    .iter()
                    .map(|v| v + rng.random_range(-1e-4..1e-4))
                    .collect();
                let c = cost_3_2(&p, &u, h, &moved);
                assert!(c >= best * (1.0 - 1e-12), "D={d} seed {seed}: {c} < {best}");
            }
        }
    }
}

#[test]
fn on_a_ramp_the_impedance_method_lags_by_d_and_the_modified_one_not_at_all() {
    // x = v (t - L) in eq. (6) with E = 1: the second difference vanishes and the central
    // difference is v, so v (t - L) + D v = v t: the lag L is D. 3.2 follows a straight line
    // exactly. (Measured: both to within 1e-11 s.)
    let v = 0.0005; // m per cycle
    let ramp = |l: isize| v * l as f64;
    for (d, m) in SETTINGS {
        for method in [Method::Impedance, Method::Modified] {
            let mut f = ImpedanceFilter::new(&params(method, d, m)).unwrap();
            let (x, _) = closed_loop(&mut f, ramp, 300);
            let k = 299;
            let lag = (ramp(k as isize) - x[k]) / v * 0.012;
            let (want, tolerance) = match method {
                Method::Impedance => (d, 1e-3 * d),
                _ => (0.0, 1e-9),
            };
            assert!(
                (lag - want).abs() <= tolerance,
                "{method} D={d}: lag {lag:.4} s, expected {want} s"
            );
        }
    }
}
