//! The cell's fault behaviour, exact and repeatable: `simulate --faults` drives the nodes'
//! state machines (the code of the node binaries) with stalls of each node, lost and late
//! messages, on the simulation's clock. For every stall of 60, 150 and 400 ms of each of the
//! five nodes:
//! - no command the stage sends steps beyond the guard's bound (second difference over
//!   consecutive ticks);
//! - a stall shorter than the preview (180 ms: n_d = 15 cycles ahead) changes the mean edge
//!   distance by under 10 %;
//! - a longer one ends in a controlled stop (of the arm by the command stage, or along the
//!   reference when the edge was lost; a stalled robot pauses its world instead), and the motion
//!   resumes: the cell goes on.

use edge_servo::cell::source_share_dir;
use edge_servo::kinematics::JointVector;
use edge_servo::sim::{self, SimObserver, SimulationResult, SimulationSetup};

/// 5 passes, 6.2 s: room for a stop and the resumption after a stall at 2 s.
fn setup(faults: &str) -> SimulationSetup {
    let mut s = SimulationSetup::load(&source_share_dir(), &[], &[], 5, 0.003).unwrap();
    s.faults = faults.parse().unwrap();
    s
}

/// The commands the stage sends, with their times.
#[derive(Default)]
struct Commands(Vec<(f64, JointVector)>);

impl SimObserver for Commands {
    fn command(&mut self, t: f64, q: &JointVector) {
        self.0.push((t, *q));
    }
}

fn run(faults: &str) -> (SimulationResult, Vec<(f64, JointVector)>) {
    let mut commands = Commands::default();
    let r = sim::run(&setup(faults), &source_share_dir(), &mut commands).unwrap();
    (r, commands.0)
}

/// The largest second difference of the commands over three consecutive ticks, per joint, as an
/// acceleration [rad/s^2].
fn peak_steps(commands: &[(f64, JointVector)], t0: f64) -> JointVector {
    let mut peak = JointVector::zeros();
    for w in commands.windows(3) {
        let consecutive =
            (w[1].0 - w[0].0 - t0).abs() < 0.5 * t0 && (w[2].0 - w[1].0 - t0).abs() < 0.5 * t0;
        if consecutive {
            let a = (w[2].1 - 2.0 * w[1].1 + w[0].1).abs() / (t0 * t0);
            peak = peak.sup(&a);
        }
    }
    peak
}

#[test]
fn stalls_of_every_node_are_bridged_or_end_in_a_controlled_stop_and_the_cell_goes_on() {
    let t0 = 0.012;
    let (base, _) = run("");
    let base_mean = base.metrics.mean_edge_distance_actual_m;
    assert_eq!(base.command.guard_acted, 3, "the start only");
    let mut report = Vec::new();
    for node in edge_servo::faults::NODES {
        for ms in [60, 150, 400] {
            let spec = format!("stall:{node}@2s+{ms}ms");
            let (r, commands) = run(&spec);
            let what = format!("{spec}: {:?} {:?} {:?}", r.command, r.node, r.counters);
            // The guard holds whatever happened.
            let peak = peak_steps(&commands, t0);
            for j in 0..6 {
                assert!(
                    peak[j] <= r.guard_bound_radps2[j] * (1.0 + 1e-9),
                    "joint {j}: {} > {} rad/s^2; {what}",
                    peak[j],
                    r.guard_bound_radps2[j]
                );
            }
            let ratio = r.metrics.mean_edge_distance_actual_m / base_mean;
            report.push(format!(
                "{spec}: mean distance {:.3} mm ({ratio:.3}), stops {}/{}, holds {}, resumes {}, \
                 missed answers {}",
                r.metrics.mean_edge_distance_actual_m * 1e3,
                r.command.stops,
                r.counters.stops,
                r.command.holds,
                r.counters.resumes,
                r.missed_answers
            ));
            if ms < 180 {
                assert!((ratio - 1.0).abs() < 0.10, "{ratio}; {what}");
            }
            match (node, ms) {
                ("sim_joint_state", _) => {
                    // The world paused: nothing else happened.
                    assert!((r.world_paused_s - ms as f64 * 1e-3).abs() < 1e-9, "{what}");
                    assert_eq!(r.metrics.mean_edge_distance_actual_m, base_mean, "{what}");
                    assert_eq!(r.command.bridged + r.missed_answers, 0, "{what}");
                }
                (_, 400) => {
                    let stopped = match node {
                        // The edge was lost for the whole horizon: a stop along the reference.
                        "sim_camera" | "edge_extractor" => r.counters.stops >= 1,
                        // The preview ran out: the command stage stopped the arm.
                        "impedance_trajectory" => r.command.stops >= 1,
                        // The stage itself stalled: the robot held, the stage holds.
                        _ => r.command.holds >= 1,
                    };
                    assert!(stopped, "no controlled stop; {what}");
                    assert!(r.counters.resumes >= 1, "no resumption; {what}");
                }
                ("sim_camera" | "edge_extractor", _) => {
                    assert_eq!(r.counters.stops, 0, "{what}");
                }
                ("impedance_trajectory", _) => {
                    assert!(
                        r.command.bridged >= (ms as u64 / 12).saturating_sub(1),
                        "{what}"
                    );
                    assert_eq!(r.command.stops + r.command.holds, 0, "{what}");
                }
                _ => {}
            }
            // The cell goes on: tracking again, and moving, at the end.
            let last = r.trace.last().unwrap();
            assert!(last.moving, "{what}");
            assert_eq!(r.command.commands as usize, commands.len());
            let end = &r.trace[r.trace.len() - 40..];
            let travel = (end[end.len() - 1].reference[1] - end[0].reference[1]).abs();
            assert!(travel > 0.05, "not moving at the end ({travel} m); {what}");
            // ... and the arm with it (not the reference alone, with the stage refusing every
            // trajectory: a hold off the tool orientation once did that, see the approach in
            // nodes::joint_feedforward).
            let moved = (end[end.len() - 1].actual[1] - end[0].actual[1]).abs();
            assert!(
                moved > 0.05,
                "the arm stands at the end ({moved} m); {what}"
            );
            assert!(r.command.trajectories_discontinuous <= 5, "{what}");
        }
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn lost_and_late_messages_degrade_gracefully() {
    let (base, _) = run("");
    let base_mean = base.metrics.mean_edge_distance_actual_m;
    for (spec, within) in [
        ("loss:image_raw=10%", 0.10),
        ("loss:edge=10%", 0.10),
        ("loss:desired_trajectory=10%", 0.10),
        ("late:desired_trajectory=8ms/30%", 0.10),
        ("late:edge=30ms", 0.20),
    ] {
        let (r, commands) = run(spec);
        let ratio = r.metrics.mean_edge_distance_actual_m / base_mean;
        let what = format!("{spec}: {ratio:.3}, {:?}", r.command);
        assert!((ratio - 1.0).abs() < within, "{what}");
        let peak = peak_steps(&commands, 0.012);
        for j in 0..6 {
            assert!(peak[j] <= r.guard_bound_radps2[j] * (1.0 + 1e-9), "{what}");
        }
        assert_eq!(r.command.stops + r.command.holds, 0, "{what}");
        assert_eq!(r.trace.last().map(|s| s.moving), Some(true), "{what}");
        eprintln!("{what}");
    }
    // Lost trajectories are bridged; late ones past the deadline too.
    let (r, _) = run("loss:desired_trajectory=10%");
    assert!(r.command.bridged > 20, "{:?}", r.command);
    // Lost commands are what the cell does not guarantee: the robot holds its last one in
    // those cycles (a velocity step the stage cannot see), counted as missed answers and seen in
    // the peaks as taken, while the commands sent stay within the guard.
    let (r, commands) = run("loss:commands=2%");
    assert!(r.missed_answers > 0, "{:?}", r.command);
    let peak = peak_steps(&commands, 0.012);
    let taken = r.metrics.peak_joint_accel_taken_radps2;
    for j in 0..6 {
        assert!(peak[j] <= r.guard_bound_radps2[j] * (1.0 + 1e-9));
    }
    assert!(
        (0..6).any(|j| taken[j] > 2.0 * r.metrics.peak_joint_accel_command_radps2[j]),
        "the held cycles show in the peaks as taken: {taken:?}"
    );
    // Every image lost: the tool stops along the reference and stays there.
    let (r, _) = run("loss:image_raw=100%");
    assert_eq!(r.counters.stops, 1);
    assert_eq!(r.counters.resumes, 0);
    assert!(!r.trace.last().unwrap().moving);
}

#[test]
fn faulted_runs_are_deterministic() {
    let spec = "stall:impedance_trajectory@1.5s+150ms,loss:image_raw=10%,late:edge=5ms/50%,seed=3";
    let (a, ca) = run(spec);
    let (b, cb) = run(spec);
    assert_eq!(a.trace, b.trace);
    assert_eq!(ca, cb);
    let (c, _) = run(&spec.replace("seed=3", "seed=4"));
    assert_ne!(a.trace, c.trace);
}
