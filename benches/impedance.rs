//! One impedance filter update (n_i = 50, three axes) and one whole control cycle without the
//! camera (sensed path, filter, acceleration limit, IK of the n_d + 1 points, feedforward).
//! Run: `cargo bench --bench impedance`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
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
    let mut g = TrajectoryGenerator::new(&params, &cell).expect("generator");
    let names = cell.model.joint_names();
    let gains: FeedforwardGains = edge_servo::params::load_node_params(
        &[source_share_dir().join("params/joint_feedforward.yaml")],
        "/joint_feedforward",
        &[],
    )
    .expect("gains");
    let ff = JointFeedforward::new(&gains, &names).expect("feedforward");
    let x_edge = cell.reference.state(0.0).position.x + 0.01;
    c.bench_function("control_cycle_filter_ik_feedforward", |b| {
        b.iter(|| {
            // A fresh observation every cycle keeps the generator tracking.
            let (first, positions) = g.sample_steps(10);
            let xs: Vec<Option<f64>> = positions.iter().map(|_| Some(x_edge)).collect();
            g.observe(first, &xs);
            let out = g.update();
            ff.command(&out.joints[0], &out.joints[1..])
        })
    });
}

criterion_group!(benches, filter, control_cycle);
criterion_main!(benches);
