//! The real five-process cell (`edge_servo launch`, the README's main command) on DDS, under load
//! and with stalls injected live (SIGSTOP, then SIGCONT, of one node at a time):
//! - with a busy neighbour spinning on one of the two cores, one pass matches `simulate`: mean
//!   edge distance within 1.2 x, peak commanded joint acceleration at most 1.5 x per joint (of
//!   the commands sent, from the arm at rest), tracking maximum at most simulate's + 2 mm, at
//!   most 5 % of the robot's cycles without an answer in time, every node exits 0;
//! - each node stalled for 60 and 150 ms (shorter than the preview): no command step beyond the
//!   guard's bound, the mean edge distance within 10 % of simulate's (joint_feedforward itself
//!   stalled: the robot held its last command, so the stage holds too and the motion resumes
//!   from rest; the distance may only fall);
//! - each node stalled for 400 ms: a controlled stop that the diagnostics report at ERROR (or, for
//!   the robot, its world pausing), then the cell goes on: the motion resumes, every node exits 0;
//! - a ROS_DOMAIN_ID the nodes would refuse ends `launch` at once, naming it, before any output
//!   directory or node process exists (and a node alone refuses it the same way).
//!
//! The runs are one at a time (a 2-core machine), each on a ROS_DOMAIN_ID of its own.

mod common;

use std::process::{Child, Command, Stdio};
use std::sync::Mutex;

use common::launch::{
    assert_within_guard, bag_contents, counter, exits_clean, guard_bound, launch, run_dir, simulate,
};
use edge_servo::ros::msg::DiagnosticStatus;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// A process spinning on CPU 0 until dropped.
struct BusyNeighbour(Child);

impl BusyNeighbour {
    fn start() -> Self {
        let child = Command::new("sh")
            .args(["-c", "while :; do :; done"])
            .stdout(Stdio::null())
            .spawn()
            .expect("sh");
        // SAFETY: a zeroed cpu_set_t with CPU 0 set, for our own child.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(0, &mut set);
            let rc = libc::sched_setaffinity(
                child.id() as libc::pid_t,
                std::mem::size_of::<libc::cpu_set_t>(),
                &set,
            );
            assert_eq!(rc, 0, "pinning the busy loop");
        }
        BusyNeighbour(child)
    }
}

impl Drop for BusyNeighbour {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// One `edge_servo launch` run.
#[test]
fn one_pass_with_a_busy_neighbour_matches_simulate() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = run_dir("cell_launch", "busy_neighbour");
    let run = {
        let _busy = BusyNeighbour::start();
        launch(&dir, 1, None)
    };
    let sim = simulate(1, "");
    let (l, s) = (&run.metrics, &sim);
    let ratio = l.mean_edge_distance_actual_m / s.mean_edge_distance_actual_m;
    let what = format!("launch {l:?}\nsimulate {s:?}\n{}", run.stdout);
    eprintln!(
        "one pass, busy neighbour: mean distance launch / simulate {ratio:.3}; peak command \
         acceleration {:?} / {:?}; tracking max {:.2} / {:.2} mm; {}",
        l.peak_joint_accel_command_radps2,
        s.peak_joint_accel_command_radps2,
        l.max_tracking_error_m * 1e3,
        s.max_tracking_error_m * 1e3,
        run.launch["report"]
    );
    assert!(ratio <= 1.2, "{ratio}; {what}");
    for j in 0..6 {
        // a4 does not move: a floor of 1 rad/s^2 for the noise.
        let (a, b) = (
            l.peak_joint_accel_command_radps2[j],
            s.peak_joint_accel_command_radps2[j],
        );
        assert!(a <= 1.5 * b + 1.0, "joint {j}: {a} > 1.5 x {b}; {what}");
    }
    assert!(
        l.max_tracking_error_m <= s.max_tracking_error_m + 0.002,
        "{what}"
    );
    // The peaks above are of the commands the stage sent. The robot may still miss an answer
    // when the simulator itself is descheduled by the neighbour (it publishes late, the answer
    // comes after its next cycle): a velocity step the stage did not send, in the peaks as the
    // robot took them. Such cycles stay rare.
    let (missed, cycles) = (
        counter(&run, "robot", "cycles_without_command"),
        counter(&run, "robot", "cycles_commanded"),
    );
    eprintln!(
        "the robot missed {missed} of {cycles} answers; peaks as it took them {:?}",
        l.peak_joint_accel_taken_radps2
    );
    assert!(
        missed * 100 <= 5 * cycles.max(1),
        "{missed} of {cycles}; {what}"
    );
    exits_clean(&run, "busy neighbour");
    let (commands, _) = bag_contents(&run);
    assert_within_guard(&commands, &guard_bound(), "busy neighbour");
}

#[test]
fn every_node_stalled_live_is_bridged_or_stopped_and_the_cell_goes_on() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let bound = guard_bound();
    let base = simulate(3, "").mean_edge_distance_actual_m;
    let mut report = Vec::new();
    for node in edge_servo::faults::NODES {
        // Shorter than the preview: bridged.
        let spec = format!("stall:{node}@1s+60ms,stall:{node}@2.2s+150ms");
        let run = launch(&run_dir("cell_launch", &spec), 3, Some(&spec));
        let (commands, _) = bag_contents(&run);
        assert_within_guard(&commands, &bound, &spec);
        let ratio = run.metrics.mean_edge_distance_actual_m / base;
        report.push(format!(
            "{spec}: mean distance / simulate {ratio:.3}, {}",
            run.launch["report"]
        ));
        if node == "joint_feedforward" {
            // The stage itself stalled: nobody answered the robot, which held its last command
            // (a forward_command_controller keeps it; RSI would fault). The stage holds it too,
            // impedance_trajectory starts over from the arm at rest, the motion resumes: the tool
            // pauses on the edge, which can only lower the mean distance.
            assert!(ratio < 1.10, "{spec}: {ratio}\n{}", run.stdout);
            assert!(
                counter(&run, "command", "holds") >= 1,
                "{spec}: {}",
                run.launch
            );
            assert!(
                counter(&run, "trajectory", "resumes") >= 1,
                "{spec}: {}",
                run.launch
            );
        } else {
            assert!(
                (ratio - 1.0).abs() < 0.10,
                "{spec}: {ratio}\n{}",
                run.stdout
            );
        }
        exits_clean(&run, &spec);

        // Longer: a controlled stop, reported, then the motion resumes.
        let spec = format!("stall:{node}@1.5s+400ms");
        let run = launch(&run_dir("cell_launch", &spec), 4, Some(&spec));
        let (commands, statuses) = bag_contents(&run);
        assert_within_guard(&commands, &bound, &spec);
        exits_clean(&run, &spec);
        let said = |who: &str, words: &[&str]| {
            statuses.iter().any(|(n, level, m)| {
                n.ends_with(who)
                    && *level == DiagnosticStatus::ERROR
                    && words.iter().any(|w| m.contains(w))
            })
        };
        let what = format!("{spec}: {}\n{}", run.launch["report"], run.stdout);
        match node {
            "sim_joint_state" => {
                assert!(counter(&run, "robot", "world_pauses") >= 1, "{what}");
                assert!(
                    said("joint_feedforward", &["joint states stopped"]),
                    "{what}"
                );
            }
            "sim_camera" | "edge_extractor" => {
                assert!(counter(&run, "trajectory", "stops") >= 1, "{what}");
                assert!(
                    said("impedance_trajectory", &["edge lost", "stopped: no edge"]),
                    "{what}"
                );
                assert!(counter(&run, "trajectory", "resumes") >= 1, "{what}");
            }
            "impedance_trajectory" => {
                assert!(counter(&run, "command", "stops") >= 1, "{what}");
                assert!(
                    said("joint_feedforward", &["preview ran out", "stopped at rest"]),
                    "{what}"
                );
                assert!(counter(&run, "trajectory", "resumes") >= 1, "{what}");
            }
            _ => {
                assert!(counter(&run, "command", "holds") >= 1, "{what}");
                assert!(
                    said(
                        "joint_feedforward",
                        &[
                            "holding the robot's last command",
                            "held the robot's last command"
                        ]
                    ),
                    "{what}"
                );
                assert!(counter(&run, "trajectory", "resumes") >= 1, "{what}");
            }
        }
        // The cell went on to the end: commands in its last second, the tool moving.
        let end = commands.last().unwrap().0;
        let late: Vec<_> = commands
            .iter()
            .filter(|c| c.0 > end - 1_000_000_000)
            .collect();
        assert!(
            late.len() > 60,
            "{} commands in the last second; {what}",
            late.len()
        );
        let moved = (late[late.len() - 1].1 - late[0].1).abs().max();
        assert!(
            moved > 0.05,
            "the arm did not move at the end ({moved} rad); {what}"
        );
        report.push(format!("{spec}: {}", run.launch["report"]));
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn a_domain_the_nodes_would_refuse_is_said_before_anything_starts() {
    let tmp = tempfile::tempdir().unwrap();
    for domain in ["300", "ten"] {
        let dir = tmp.path().join(domain);
        let out = Command::new(env!("CARGO_BIN_EXE_edge_servo"))
            .args(["launch", "--quiet", "--passes", "1", "--out"])
            .arg(&dir)
            .env("ROS_DOMAIN_ID", domain)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "launch on {domain}: {err}");
        let why = format!("ROS_DOMAIN_ID = '{domain}' must be a number in 0..=232");
        assert!(err.contains(&why), "launch on {domain}: {err}");
        assert!(!dir.exists(), "launch on {domain} made {}", dir.display());
        let out = Command::new(env!("CARGO_BIN_EXE_joint_feedforward"))
            .env("ROS_DOMAIN_ID", domain)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(1),
            "joint_feedforward on {domain}: {err}"
        );
        assert!(err.contains(&why), "joint_feedforward on {domain}: {err}");
    }
}
