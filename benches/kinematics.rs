//! FK, Jacobian and one IK solve with solution selection, for the KR6 R900 sixx.
//! Run: `cargo bench --bench kinematics`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use edge_servo::cell::{source_share_dir, CellConfig};
use edge_servo::kinematics::JointVector;

fn kinematics(c: &mut Criterion) {
    let cell = CellConfig::from_share_dir(source_share_dir()).expect("cell");
    let tcp = cell.ik.target_frame();
    let q = cell.start;
    let next = cell.ik.fk(&(q + JointVector::repeat(0.002)));

    c.bench_function("fk_tcp", |b| {
        b.iter(|| cell.model.fk_to(tcp, black_box(&q)))
    });
    c.bench_function("jacobian_tcp", |b| {
        b.iter(|| cell.model.jacobian(tcp, black_box(&q)))
    });
    c.bench_function("ik_solve_nearest_with_velocity_check", |b| {
        b.iter(|| {
            cell.ik
                .solve(black_box(&next), black_box(&q), 0.012)
                .expect("ik")
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
