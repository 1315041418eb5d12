//! Each of the five nodes stopped and continued, as SIGSTOP/SIGCONT (a debugger, a stalled
//! machine) and SIGTSTP/SIGCONT (Ctrl-Z, then `fg`) do it, while the whole cell runs: the node
//! keeps every thread (RustDDS's event loop and discovery among them: RustDDS 0.15.1 ended both
//! on the EINTR that follows, `patches/rustdds`), it goes on publishing (its diagnostics after the
//! stop), the cell goes on commanding, and every node leaves cleanly at the end.

mod common;

use std::time::{Duration, Instant};

use common::cell::{fresh_domain, Cell, NODES};
use edge_servo::bag::BagReader;
use edge_servo::ros::msg::DiagnosticArray;
use edge_servo::ros::topics::{cell_topic, COMMANDS, DIAGNOSTICS};
use edge_servo::tools::record::Recorder;

fn ns_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn every_node_keeps_its_dds_through_stop_and_continue() {
    let domain = fresh_domain();
    // The recorder in this process joins the test's domain.
    std::env::set_var("ROS_DOMAIN_ID", domain.to_string());
    std::env::set_var("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("bag");
    let topics = [
        *cell_topic(DIAGNOSTICS).unwrap(),
        *cell_topic(COMMANDS).unwrap(),
    ];
    let recorder = Recorder::start(&bag, &topics).unwrap();
    let mut cell = Cell::new(domain);
    for node in NODES {
        cell.start(node, &[]);
    }
    // The cell is up once commands flow.
    let up = Instant::now();
    while recorder.messages() < 200 {
        assert!(
            up.elapsed() < Duration::from_secs(30),
            "the cell did not come up: {} messages",
            recorder.messages()
        );
        assert!(cell.exited().is_empty(), "{:?}", cell.exited());
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(1));

    // (node, wall time after its last continue [ns since the epoch])
    let mut resumed = Vec::new();
    for node in NODES {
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
        resumed.push((node, ns_now()));
        assert!(cell.exited().is_empty(), "{:?}", cell.exited());
    }
    std::thread::sleep(Duration::from_secs(2));
    let end = ns_now();
    let exits = cell.stop();
    recorder.finish().unwrap();

    // Each node published diagnostics after its last stop, and commands kept flowing to the end.
    let reader = BagReader::open(&bag).unwrap();
    let mut commands_at_end = 0;
    let mut diagnostics_after: Vec<(String, u64)> = Vec::new();
    for m in reader.messages() {
        let m = m.unwrap();
        if m.topic.name == COMMANDS && m.log_time_ns + 1_000_000_000 > end {
            commands_at_end += 1;
        }
        if m.topic.name == DIAGNOSTICS {
            let d: DiagnosticArray = m.decode().unwrap();
            for s in d.status {
                diagnostics_after.push((s.name, m.log_time_ns));
            }
        }
    }
    for (node, t) in &resumed {
        let n = diagnostics_after
            .iter()
            .filter(|(name, at)| name.ends_with(node) && at > t)
            .count();
        assert!(n >= 1, "no diagnostics from {node} after it was continued");
    }
    // The last second before the stop: 83 cycles of 12 ms.
    assert!(
        commands_at_end > 40,
        "{commands_at_end} commands in the last second"
    );
    for (node, code) in exits {
        assert_eq!(code, Some(0), "{node} did not exit cleanly");
    }
}
