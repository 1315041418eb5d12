//! `edge_servo simulate` is deterministic: the same parameters give the same run, cycle for
//! cycle, including the rendered images' noise and the robot's encoder noise.

use edge_servo::cell::source_share_dir;
use edge_servo::sim::{self, NoObserver, SimulationSetup};

fn setup() -> SimulationSetup {
    SimulationSetup::load(&source_share_dir(), &[], &[], 1, 0.003).unwrap()
}

#[test]
fn two_runs_are_the_same() {
    let a = sim::run(&setup(), &source_share_dir(), &mut NoObserver).unwrap();
    let b = sim::run(&setup(), &source_share_dir(), &mut NoObserver).unwrap();
    assert_eq!(a.trace, b.trace);
    let (mut ma, mut mb) = (a.metrics, b.metrics);
    // Measured times differ between runs; everything else is the same.
    for m in [&mut ma, &mut mb] {
        (m.wall_s, m.planning_us_median, m.planning_us_p99) = (0.0, 0.0, 0.0);
    }
    assert_eq!(ma, mb);
    assert!(a.images > 50 && a.failed_images == 0);
    // A different noise seed gives a different run: the test can tell.
    let mut other = setup();
    other.camera.render.seed += 1;
    let c = sim::run(&other, &source_share_dir(), &mut NoObserver).unwrap();
    assert_ne!(a.trace, c.trace);
}
