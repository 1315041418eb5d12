//! One impedance filter update (n_i = 50, three axes) and one whole control cycle without the
//! camera (sensed path, filter, acceleration limit, IK of the n_d + 1 points, feedforward),
//! twice, from the same kind of state: on a straight edge, where the filtered path is within the
//! acceleration limit and the limit's QP (clarabel) is not called, and at a vertex of a zigzag
//! edge (explicit control: the limit binds and the QP solves; checked before it is timed).
//! Each iteration runs the cycle on a copy of the generator taken in that state. The vertex
//! cycle once more with method `ruckig` (the peer, `src/ruckig_tracking.rs`), and the two
//! smoothings alone on the same vertex: the acceleration limit's QP over the horizon against
//! one Ruckig update towards the same sensed path, from the same committed state and limit.
//! Run: `cargo bench --bench impedance`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use edge_servo::cell::{source_share_dir, CellConfig};
use edge_servo::feedforward::{FeedforwardGains, JointFeedforward};
use edge_servo::impedance::{ImpedanceFilter, ImpedanceParams, Method};
use edge_servo::trajectory::{TrajectoryGenerator, TrajectoryParams};
use nalgebra::Vector3;

fn filter(c: &mut Criterion) {
    for method in [Method::Impedance, Method::Modified] {
        let p = ImpedanceParams {
            method,
            n_i: 50,
            d: [0.06, 0.02, 0.02],
            m: [0.001, 0.0001, 0.0001],
            ..Default::default()
        };
        let mut f = ImpedanceFilter::new(&p).expect("filter");
        let sensed: Vec<Vector3<f64>> = (0..p.n_i + 2)
            .map(|i| Vector3::new(0.001 * i as f64, 0.0, 0.0))
            .collect();
        let history = [Vector3::zeros(); 2];
        let mut out = vec![Vector3::zeros(); p.n_d + 1];
        c.bench_function(&format!("filter_update_n_i_50_3_axes_{method}"), |b| {
            b.iter(|| f.update(black_box(&sensed), black_box(&history), &mut out))
        });
    }
}

fn control_cycle(c: &mut Criterion) {
    let cell = CellConfig::from_share_dir(source_share_dir()).expect("cell");
    let params = TrajectoryParams::default();
    let names = cell.model.joint_names();
    let gains: FeedforwardGains = edge_servo::params::load_node_params(
        &[source_share_dir().join("params/joint_feedforward.yaml")],
        "/joint_feedforward",
        &[],
    )
    .expect("gains");
    let ff = JointFeedforward::new(&gains, &names).expect("feedforward");
    let x0 = cell.reference.state(0.0).position.x;
    // Straight: the edge under the reference, the path it asks for within every limit, so the
    // limit's QP is not called (seen by instrumenting `limit_acceleration`, 2026-12-17: with
    // the edge 10 mm off the reference instead, the approach still called it at every cycle a
    // second later). Zigzag: +-10 mm with a vertex every 0.1 m of y (a slope change of 0.4,
    // 23 m/s^2 for explicit control at 0.7 m/s), followed exactly.
    let straight = move |_: f64| Some(x0);
    let zigzag = move |y: f64| {
        let phase = (y / 0.1).rem_euclid(2.0);
        Some(x0 + 0.01 * (1.0 - 2.0 * (phase - 1.0).abs()))
    };
    let with = |method| TrajectoryParams {
        filter: ImpedanceParams {
            method,
            ..params.filter.clone()
        },
        ..params.clone()
    };
    let explicit = with(Method::Explicit);
    #[cfg(feature = "ruckig")]
    let ruckig = with(Method::Ruckig);
    #[allow(unused_mut)]
    let mut cases = vec![
        (
            "control_cycle_filter_ik_feedforward",
            &params,
            &straight as &dyn Fn(f64) -> Option<f64>,
            false,
        ),
        (
            "control_cycle_filter_ik_feedforward_limit_binding",
            &explicit,
            &zigzag,
            true,
        ),
    ];
    // Ruckig runs at its limit by design: `limited` is its own acceleration at the bound.
    #[cfg(feature = "ruckig")]
    cases.push((
        "control_cycle_ruckig_ik_feedforward_vertex",
        &ruckig,
        &zigzag,
        true,
    ));
    for (name, params, edge, binds) in cases {
        let mut g = TrajectoryGenerator::new(params, &cell).expect("generator");
        let extra = g.extra_steps(params.filter.cycle_time);
        // Run until the first cycle (after a second of tracking) whose x limit is as wanted,
        // and keep the state just before it.
        let mut state = None;
        for k in 0..2000 {
            let before = g.clone();
            g.observe_edge(edge, extra);
            if k > 80 && g.update().limited[0] == binds {
                state = Some(before);
                break;
            }
        }
        let state = state.unwrap_or_else(|| panic!("{name}: no cycle with limited = {binds}"));
        c.bench_function(name, |b| {
            b.iter_batched_ref(
                || state.clone(),
                |g| {
                    // A fresh observation every cycle keeps the generator tracking.
                    g.observe_edge(edge, extra);
                    let out = g.update();
                    assert_eq!(out.limited[0], binds);
                    ff.command(&out.joints[0], &out.joints[1..])
                },
                BatchSize::SmallInput,
            )
        });
    }
}

/// The QP of the acceleration limit against Ruckig, alone, at the first vertex of the zigzag
/// where explicit control binds: the sensed path of that cycle, the two committed positions
/// before it and the x limit the generator used (4 m/s^2 along x at the default joint budget,
/// here the configured caps).
#[cfg(feature = "ruckig")]
fn smoothing_at_a_vertex(c: &mut Criterion) {
    use edge_servo::impedance::limit_acceleration;
    use edge_servo::ruckig_tracking::{RuckigTracker, JERK_CYCLES};
    let cell = CellConfig::from_share_dir(source_share_dir()).expect("cell");
    let params = TrajectoryParams {
        filter: ImpedanceParams {
            method: Method::Explicit,
            ..Default::default()
        },
        ..Default::default()
    };
    let t0 = params.filter.cycle_time;
    let x0 = cell.reference.state(0.0).position.x;
    let zigzag = move |y: f64| {
        let phase = (y / 0.1).rem_euclid(2.0);
        Some(x0 + 0.01 * (1.0 - 2.0 * (phase - 1.0).abs()))
    };
    let mut g = TrajectoryGenerator::new(&params, &cell).expect("generator");
    let extra = g.extra_steps(t0);
    let mut committed = Vec::new();
    let mut vertex = None;
    for k in 0..2000 {
        g.observe_edge(zigzag, extra);
        let out = g.update();
        if k > 80 && out.limited[0] && committed.len() >= 2 {
            vertex = Some(out);
            break;
        }
        committed.push(out.positions[0]);
    }
    let out = vertex.expect("a cycle where the limit binds");
    let history = [
        committed[committed.len() - 2],
        committed[committed.len() - 1],
    ];
    let sensed: Vec<Vector3<f64>> = out.sensed.iter().map(|(p, _)| *p).collect();
    let limit = Vector3::new(4.0, params.max_acceleration[1], params.max_acceleration[2]);
    let limits = vec![limit; sensed.len() - 1];
    let mut path = sensed[1..].to_vec();
    assert!(
        limit_acceleration(&history, &mut path, &limits, t0)[0],
        "the QP solves"
    );
    c.bench_function("acceleration_limit_qp_at_a_vertex", |b| {
        b.iter_batched_ref(
            || sensed[1..].to_vec(),
            |path| limit_acceleration(black_box(&history), path, &limits, t0),
            BatchSize::SmallInput,
        )
    });
    let jerk = Vector3::from(params.max_acceleration) / (JERK_CYCLES * t0);
    let mut out = vec![Vector3::zeros(); sensed.len() - 1];
    c.bench_function("ruckig_update_at_a_vertex", |b| {
        b.iter_batched_ref(
            || RuckigTracker::new(t0),
            |r| {
                r.update(1, black_box(&sensed), &history, limit, jerk, &mut out)
                    .expect("planned")
            },
            BatchSize::SmallInput,
        )
    });
}

#[cfg(feature = "ruckig")]
criterion_group!(benches, filter, control_cycle, smoothing_at_a_vertex);
#[cfg(not(feature = "ruckig"))]
criterion_group!(benches, filter, control_cycle);
criterion_main!(benches);
