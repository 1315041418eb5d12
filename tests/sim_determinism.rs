//! `edge_servo simulate` is deterministic: the same parameters give the same run, cycle for
//! cycle, including the rendered images' noise and the robot's encoder noise.

use edge_servo::cell::source_share_dir;
use edge_servo::config::{self, SimCameraConfig};
use edge_servo::layout::Layout;
use edge_servo::sim::{self, NoObserver, SimulationSetup};

fn setup() -> SimulationSetup {
    let share = source_share_dir();
    let camera: SimCameraConfig = config::load(&share, "sim_camera", &[], &[]).unwrap();
    SimulationSetup {
        robot: config::load(&share, "sim_joint_state", &[], &[]).unwrap(),
        extractor: config::load(&share, "edge_extractor", &[], &[]).unwrap(),
        trajectory: config::load(&share, "impedance_trajectory", &[], &[]).unwrap(),
        feedforward: config::load(&share, "joint_feedforward", &[], &[]).unwrap(),
        layout: Layout::load(config::resolve(&share, &camera.layout)).unwrap(),
        camera,
        passes: 1,
        processing_latency: 0.003,
    }
}

#[test]
fn two_runs_are_the_same() {
    let a = sim::run(&setup(), &source_share_dir(), &mut NoObserver).unwrap();
    let b = sim::run(&setup(), &source_share_dir(), &mut NoObserver).unwrap();
    assert_eq!(a.trace, b.trace);
    let (mut ma, mut mb) = (a.metrics, b.metrics);
    ma.wall_s = 0.0;
    mb.wall_s = 0.0;
    assert_eq!(ma, mb);
    assert!(a.images > 50 && a.failed_images == 0);
    // A different noise seed gives a different run: the test can tell.
    let mut other = setup();
    other.camera.render.seed += 1;
    let c = sim::run(&other, &source_share_dir(), &mut NoObserver).unwrap();
    assert_ne!(a.trace, c.trace);
}
