//! Each of the five nodes stopped and continued, as SIGSTOP/SIGCONT (a debugger, a stalled
//! machine) and SIGTSTP/SIGCONT (Ctrl-Z, then `fg`) do it, while the whole cell runs: the node
//! keeps every thread (RustDDS's event loop and discovery among them: RustDDS 0.15.1 ended both
//! on the EINTR that follows, `patches/rustdds`), it goes on publishing (its diagnostics after the
//! stop), the cell goes on commanding, and every node leaves cleanly at the end.

mod common;

use std::time::Duration;

use common::cell::{ns_now, recorded_cell, NODES};
use edge_servo::bag::BagReader;
use edge_servo::ros::msg::DiagnosticArray;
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
