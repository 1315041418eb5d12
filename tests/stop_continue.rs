//! Each of the five nodes stopped and continued, as SIGSTOP/SIGCONT (a debugger, a stalled
//! machine) and SIGTSTP/SIGCONT (Ctrl-Z, then `fg`) do it, while the whole cell runs: the node
//! keeps every thread (RustDDS's event loop and discovery among them: RustDDS 0.15.1 ended both
//! on the EINTR that follows, `patches/rustdds`), it goes on publishing (its diagnostics after the
//! stop), the cell goes on commanding, and every node leaves cleanly at the end.

mod common;

use std::time::Duration;

use common::cell::{ns_now, recorded_cell, NODES};
use edge_servo::bag::BagReader;
use edge_servo::ros::msg::{DiagnosticArray, DiagnosticStatus};
use edge_servo::ros::topics::{cell_topic, CAMERA_INFO, COMMANDS, DIAGNOSTICS, EDGE};

#[test]
fn every_node_keeps_its_dds_through_stop_and_continue() {
    let topics = [
        *cell_topic(DIAGNOSTICS).unwrap(),
        *cell_topic(COMMANDS).unwrap(),
        *cell_topic(CAMERA_INFO).unwrap(),
        *cell_topic(EDGE).unwrap(),
    ];
    let (mut cell, recorder, dir) = recorded_cell(&topics);
    let bag = dir.path().join("bag");
    std::thread::sleep(Duration::from_secs(1));

    // (node, wall times before its first stop and after its last continue [ns since the epoch])
    let mut resumed = Vec::new();
    for node in NODES {
        let paused = ns_now();
        let before = cell.threads(node);
        assert!(
            before.iter().filter(|t| t.starts_with("RustDDS")).count() >= 2,
            "{node}: {before:?}"
        );
        for (stop, ms) in [
            (libc::SIGSTOP, 60),
            (libc::SIGTSTP, 150),
            (libc::SIGSTOP, 400),
        ] {
            cell.pause(node, stop, Duration::from_millis(ms));
            std::thread::sleep(Duration::from_millis(700));
            let after = cell.threads(node);
            assert_eq!(
                after,
                before,
                "{node} lost threads after a {ms} ms stop (signal {stop}); its log:\n{}",
                cell.log_tail(node)
            );
        }
        resumed.push((node, paused, ns_now()));
        assert!(cell.exited().is_empty(), "{:?}", cell.exited());
    }
    std::thread::sleep(Duration::from_secs(2));
    let end = ns_now();
    let exits = cell.stop();
    recorder.finish().unwrap();

    // Each node published diagnostics after its last stop, and commands kept flowing to the end.
    let reader = BagReader::open(&bag).unwrap();
    let mut commands_at_end = 0;
    // (topic or diagnostics status name, log time [ns])
    let mut seen: Vec<(String, u64)> = Vec::new();
    for m in reader.messages() {
        let m = m.unwrap();
        if m.topic.name == COMMANDS && m.log_time_ns + 1_000_000_000 > end {
            commands_at_end += 1;
        }
        if m.topic.name == DIAGNOSTICS {
            let d: DiagnosticArray = m.decode().unwrap();
            for s in d.status {
                seen.push((s.name, m.log_time_ns));
            }
        } else {
            seen.push((m.topic.name.clone(), m.log_time_ns));
        }
    }
    // On a failure, everything the recorder heard around each node's stops, and its log.
    let count = |what: &dyn Fn(&str) -> bool, from: u64, to: u64| {
        seen.iter()
            .filter(|(n, at)| what(n) && *at > from && *at <= to)
            .count()
    };
    let report = || {
        let mut out = String::new();
        for (node, from, t) in &resumed {
            let of_node = |n: &str| n.ends_with(node);
            out += &format!(
                "{node}: diagnostics before its stops {}, after them {} (last at {:.2} s before the end); \
                 over the same spans camera_info {} / {}, edges {} / {}, commands {} / {}\n{}\n",
                count(&of_node, 0, *from),
                count(&of_node, *t, u64::MAX),
                seen.iter()
                    .filter(|(n, _)| of_node(n))
                    .map(|(_, at)| *at)
                    .max()
                    .map_or(f64::NAN, |at| (end as f64 - at as f64) * 1e-9),
                count(&|n: &str| n == CAMERA_INFO, 0, *from),
                count(&|n: &str| n == CAMERA_INFO, *t, u64::MAX),
                count(&|n: &str| n == EDGE, 0, *from),
                count(&|n: &str| n == EDGE, *t, u64::MAX),
                count(&|n: &str| n == COMMANDS, 0, *from),
                count(&|n: &str| n == COMMANDS, *t, u64::MAX),
                cell.log_tail(node),
            );
        }
        out
    };
    for (node, _, t) in &resumed {
        let n = count(&|n: &str| n.ends_with(node), *t, u64::MAX);
        assert!(
            n >= 1,
            "no diagnostics from {node} after it was continued\n{}",
            report()
        );
    }
    // The camera and the extractor went on too (their output after the last continue).
    let last = resumed.last().unwrap().2;
    for topic in [CAMERA_INFO, EDGE] {
        assert!(
            count(&|n: &str| n == topic, last, u64::MAX) > 20,
            "{topic} stopped\n{}",
            report()
        );
    }
    // The last second before the stop: 83 cycles of 12 ms.
    assert!(
        commands_at_end > 40,
        "{commands_at_end} commands in the last second\n{}",
        report()
    );
    for (node, code) in exits {
        assert_eq!(code, Some(0), "{node} did not exit cleanly");
    }
}

/// A process stopped for longer than the stall limit (3 s: a debugger that holds it, a
/// suspended machine) has not got a stuck loop: the time the watch itself did not run does not
/// count. joint_feedforward, stopped 4.5 s, must not exit; after its continue it reports on
/// `/diagnostics` and commands again (it held the robot's last command meanwhile), and it leaves
/// cleanly at the end.
#[test]
fn a_stop_longer_than_the_stall_limit_is_not_a_stuck_loop() {
    let node = "joint_feedforward";
    let (mut cell, recorder, dir) = recorded_cell(&[
        *cell_topic(DIAGNOSTICS).unwrap(),
        *cell_topic(COMMANDS).unwrap(),
    ]);
    let bag = dir.path().join("bag");
    cell.pause(node, libc::SIGSTOP, Duration::from_millis(4500));
    let continued = ns_now();
    let commands = recorder.messages_on(COMMANDS);
    // Commands again within 10 s, then 3 s more of the cell.
    let up = std::time::Instant::now();
    while recorder.messages_on(COMMANDS) < commands + 50 && up.elapsed() < Duration::from_secs(10) {
        assert!(cell.exited().is_empty(), "{:?}", cell.exited());
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(3));
    assert!(
        cell.exited().is_empty(),
        "{:?}; its log:\n{}",
        cell.exited(),
        cell.log_tail(node)
    );
    let end = ns_now();
    let log = cell.log_tail(node);
    let exits = cell.stop();
    recorder.finish().unwrap();

    let reader = BagReader::open(&bag).unwrap();
    let mut first_command = None;
    let mut commands_at_end = 0;
    let mut said_after = Vec::new();
    for m in reader.messages() {
        let m = m.unwrap();
        if m.log_time_ns <= continued {
            continue;
        }
        if m.topic.name == COMMANDS {
            first_command.get_or_insert(m.log_time_ns);
            commands_at_end += usize::from(m.log_time_ns + 1_000_000_000 > end);
        } else {
            let d: DiagnosticArray = m.decode().unwrap();
            said_after.extend(d.status.into_iter().filter(|s| s.name == node));
        }
    }
    let first = first_command.expect("no command after the continue");
    println!(
        "{node} stopped 4.5 s: first command {:.0} ms after its continue, {commands_at_end} \
         commands in the last second; it said after: {:?}",
        (first - continued) as f64 * 1e-6,
        said_after
            .iter()
            .map(|s| s.message.as_str())
            .collect::<Vec<_>>()
    );
    assert!(
        !said_after.is_empty(),
        "no diagnostics from {node} after its continue"
    );
    assert!(
        said_after
            .iter()
            .all(|s| !s.message.contains("has not come round")),
        "the watch took the stop for a stuck loop: {said_after:?}"
    );
    assert!(!log.contains("[FATAL]"), "its log:\n{log}");
    assert!(
        commands_at_end > 40,
        "{commands_at_end} commands in the last second"
    );
    for (n, code) in exits {
        assert_eq!(code, Some(0), "{n} did not exit cleanly");
    }
}

/// A node whose own loop stands still while its other threads run (stuck in a computation, or
/// waiting on a lock that RustDDS's thread keeps: a forged sequence number once did that,
/// `patches/rustdds`) no longer does its job: it must exit with code 1 (`DdsWatch`), not stay
/// alive and silent, and say so at ERROR on `/diagnostics` where DDS can still carry it. The
/// test stops only the node's main thread (ptrace's PTRACE_INTERRUPT stops one thread; SIGSTOP
/// would stop them all). Stopped at a random point, that thread may hold a lock RustDDS's own
/// thread needs (as in the real hang), and then the alarm cannot go out: the exit must come in
/// every try, the ERROR in at least one of three.
#[test]
fn a_node_whose_loop_stands_still_says_so_at_error_and_exits_with_code_1() {
    let mut said = Vec::new();
    for _ in 0..3 {
        let (waited, alarm) = stop_the_loop_of("joint_feedforward");
        println!("joint_feedforward exited with code 1 {waited:.1} s after its loop stopped; said at ERROR: {alarm:?}");
        said.extend(alarm);
        if !said.is_empty() {
            break;
        }
    }
    assert!(
        said.iter().any(|m| m.contains("has not come round")),
        "in three tries no ERROR on /diagnostics that the loop is stuck"
    );
}

/// Stops `node`'s main thread in a running cell; asserts that the node exits with code 1
/// within 15 s saying why on stderr and the others cleanly; the seconds that took and the
/// watch's ERROR on /diagnostics, if it reached the recorder.
fn stop_the_loop_of(node: &str) -> (f64, Option<String>) {
    let (mut cell, recorder, dir) = recorded_cell(&[
        *cell_topic(DIAGNOSTICS).unwrap(),
        *cell_topic(COMMANDS).unwrap(),
    ]);
    let bag = dir.path().join("bag");
    let pid = cell.pid(node) as libc::pid_t;
    let stopped_at = ns_now();
    // SAFETY: ptrace(2) and waitpid(2) on our own child's main thread (tid = pid); the status
    // is a local. waitpid takes the stop's report here, so that `Child::try_wait` later sees
    // only the exit.
    unsafe {
        assert_eq!(
            libc::ptrace(libc::PTRACE_SEIZE, pid, 0, 0),
            0,
            "PTRACE_SEIZE"
        );
        assert_eq!(
            libc::ptrace(libc::PTRACE_INTERRUPT, pid, 0, 0),
            0,
            "PTRACE_INTERRUPT"
        );
        let mut status = 0;
        assert_eq!(libc::waitpid(pid, &mut status, libc::__WALL), pid);
        assert!(libc::WIFSTOPPED(status), "status {status:#x}");
    }
    let mut exit = None;
    for _ in 0..150 {
        std::thread::sleep(Duration::from_millis(100));
        if let Some((_, status)) = cell.exited().into_iter().find(|(n, _)| n == node) {
            exit = Some(status);
            break;
        }
    }
    let waited = (ns_now() - stopped_at) as f64 * 1e-9;
    let exits = cell.stop();
    recorder.finish().unwrap();
    let log = std::fs::read_to_string(cell.log_path(node)).unwrap_or_default();
    let status =
        exit.unwrap_or_else(|| panic!("{node} still runs after 15 s stuck; its log:\n{log}"));
    assert_eq!(status.code(), Some(1), "{status:?}; its log:\n{log}");
    assert!(
        log.contains("[FATAL]") && log.contains("has not come round"),
        "its log:\n{log}"
    );
    for (other, code) in exits.into_iter().filter(|(n, _)| n != node) {
        assert_eq!(code, Some(0), "{other} did not exit cleanly");
    }
    // Its own reports may say other things at ERROR as the cell reacts (the preview ran out):
    // the watch's is the one wanted.
    let reader = BagReader::open(&bag).unwrap();
    let alarm = reader
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic.name == DIAGNOSTICS && m.log_time_ns > stopped_at)
        .flat_map(|m| m.decode::<DiagnosticArray>().unwrap().status)
        .find(|s| {
            s.name == node
                && s.level == DiagnosticStatus::ERROR
                && s.message.contains("has not come round")
        })
        .map(|s| s.message);
    (waited, alarm)
}
