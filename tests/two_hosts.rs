//! The cell split across two hosts: two network namespaces joined by a veth pair, `sim_camera`
//! and `edge_extractor` on one ("camera host"), the robot, `impedance_trajectory`,
//! `joint_feedforward` and the recorder on the other ("controller host"). Discovery (SPDP
//! multicast, SEDP) and data cross the pair as between two real hosts: joint states to the
//! camera host, edge observations and diagnostics back. An nftables rule on each side drops
//! that share of the DDS UDP datagrams of the test's domain that arrive over the pair
//! (`numgen random mod 100 < N drop`).
//!
//! - 2 % loss: the mean edge distance within 1.2 x of `simulate`'s, every node exits 0, the
//!   commands within the guard's bound.
//! - 10 % loss: a controlled degradation: every node exits 0, the commands within the guard's
//!   bound, the motion goes on; the numbers are printed (docs/measurements.md reports them).
//!
//! It needs root (network namespaces, nftables) and `ip` and `nft` (Debian's iproute2 and
//! nftables; `scripts/test.sh` installs them when it runs as root, as in CI). Elsewhere it is
//! SKIPPED with the reason (`common::skip`), which fails the run under EDGE_SERVO_NO_SKIPS=1
//! (CI).

mod common;

use std::process::{Command, Stdio};

use common::cell::fresh_domain;
use common::launch::{
    assert_within_guard, bag_contents, exits_clean, guard_bound, launch_with, run_dir, simulate,
    Run,
};

/// Runs `program args` and panics with its output when it fails.
fn run(program: &str, args: &[&str]) {
    let out = Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{program}: {e}"));
    assert!(
        out.status.success(),
        "{program} {}: {}{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

fn have(program: &str) -> bool {
    Command::new(program)
        .arg("-V")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok()
}

/// Whether this test can run here; if not, why.
fn can_run() -> Result<(), String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("needs root (network namespaces, nftables)".into());
    }
    for p in ["ip", "nft"] {
        if !have(p) {
            return Err(format!(
                "needs `{p}` (Debian: iproute2, nftables; scripts/test.sh installs them as root)"
            ));
        }
    }
    Ok(())
}

/// Two network namespaces joined by a veth pair, removed when dropped.
struct Hosts {
    camera: String,
    controller: String,
    /// The veth end in each, as (camera side, controller side).
    links: (String, String),
}

impl Hosts {
    fn new() -> Self {
        let id = std::process::id();
        let tag = id % 100_000;
        let hosts = Hosts {
            camera: format!("es_cam_{tag}"),
            controller: format!("es_ctl_{tag}"),
            links: (format!("escam{tag}"), format!("esctl{tag}")),
        };
        // Left over from a run that was killed: start clean.
        hosts.remove();
        let (cam, ctl) = (&hosts.camera, &hosts.controller);
        let (lc, lk) = (&hosts.links.0, &hosts.links.1);
        let subnet = format!("10.201.{}", id % 250);
        run("ip", &["netns", "add", cam]);
        run("ip", &["netns", "add", ctl]);
        run(
            "ip",
            &["link", "add", lc, "type", "veth", "peer", "name", lk],
        );
        run("ip", &["link", "set", lc, "netns", cam]);
        run("ip", &["link", "set", lk, "netns", ctl]);
        for (ns, link, host) in [(cam, lc, 1), (ctl, lk, 2)] {
            let ip = |args: &[&str]| {
                let mut all = vec!["netns", "exec", ns, "ip"];
                all.extend_from_slice(args);
                run("ip", &all);
            };
            ip(&["link", "set", "lo", "up"]);
            ip(&["addr", "add", &format!("{subnet}.{host}/24"), "dev", link]);
            ip(&["link", "set", link, "up", "multicast", "on"]);
            // SPDP's multicast goes out over the pair.
            ip(&["route", "add", "224.0.0.0/4", "dev", link]);
        }
        hosts
    }

    /// Drops `percent` % of the DDS datagrams of `domain` that arrive over the pair, on both
    /// sides (0: no rule).
    fn set_loss(&self, domain: u16, percent: u32) {
        // The RTPS well-known ports of the domain: 7400 + 250 d + offsets below 250.
        let base = 7400 + 250 * u32::from(domain);
        let ports = format!("{base}-{}", base + 249);
        for (ns, link) in [
            (&self.camera, &self.links.0),
            (&self.controller, &self.links.1),
        ] {
            let nft = |args: &[&str]| {
                let mut all = vec!["netns", "exec", ns.as_str(), "nft"];
                all.extend_from_slice(args);
                run("ip", &all);
            };
            let _ = Command::new("ip")
                .args([
                    "netns", "exec", ns, "nft", "delete", "table", "inet", "es_loss",
                ])
                .stderr(Stdio::null())
                .status();
            if percent == 0 {
                continue;
            }
            nft(&["add", "table", "inet", "es_loss"]);
            nft(&[
                "add",
                "chain",
                "inet",
                "es_loss",
                "input",
                "{ type filter hook input priority 0; policy accept; }",
            ]);
            let rule = format!(
                "add rule inet es_loss input iifname \"{link}\" udp dport {ports} \
                 numgen random mod 100 < {percent} counter drop"
            );
            let words: Vec<&str> = rule.split(' ').collect();
            nft(&words);
        }
    }

    /// The datagrams the rules dropped, on both sides.
    fn dropped(&self) -> u64 {
        [&self.camera, &self.controller]
            .iter()
            .map(|ns| {
                let out = Command::new("ip")
                    .args([
                        "netns", "exec", ns, "nft", "list", "table", "inet", "es_loss",
                    ])
                    .output()
                    .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
                    .unwrap_or_default();
                out.split_whitespace()
                    .skip_while(|w| *w != "packets")
                    .nth(1)
                    .and_then(|n| n.parse::<u64>().ok())
                    .unwrap_or(0)
            })
            .sum()
    }

    fn remove(&self) {
        for ns in [&self.camera, &self.controller] {
            let _ = Command::new("ip")
                .args(["netns", "del", ns])
                .stderr(Stdio::null())
                .status();
        }
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        self.remove();
    }
}

/// `edge_servo launch` on the controller host, the camera and the extractor on the camera host.
fn launch_split(hosts: &Hosts, domain: u16, name: &str, passes: usize) -> Run {
    let on_camera_host = format!("ip netns exec {}", hosts.camera);
    let wrapper: Vec<String> = ["ip", "netns", "exec", &hosts.controller]
        .map(String::from)
        .into();
    launch_with(&run_dir("two_hosts", name), passes, None, &wrapper, |cmd| {
        cmd.arg("--prefix")
            .arg(format!("sim_camera={on_camera_host}"))
            .arg("--prefix")
            .arg(format!("edge_extractor={on_camera_host}"))
            // The images stay on the camera host (see docs/measurements.md: fragmented across the pair
            // they double the cell's CPU use).
            .args(["--exclude-topic", "/camera/image_raw"])
            // Discovery over the pair, as between hosts: not the loopback only.
            .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .env_remove("ROS_LOCALHOST_ONLY")
            .env("ROS_DOMAIN_ID", domain.to_string());
    })
}

#[test]
fn the_cell_across_two_hosts_with_packet_loss() {
    if let Err(why) = can_run() {
        common::skip("two_hosts", &why);
        return;
    }
    let passes = 3;
    let base = simulate(passes, "");
    let bound = guard_bound();
    let hosts = Hosts::new();
    let mut report = Vec::new();
    for percent in [2, 10] {
        let domain = fresh_domain();
        hosts.set_loss(domain, percent);
        let run = launch_split(&hosts, domain, &format!("loss_{percent}"), passes);
        let dropped = hosts.dropped();
        let m = &run.metrics;
        let ratio = m.mean_edge_distance_actual_m / base.mean_edge_distance_actual_m;
        let what = format!("{percent} % loss: {}\n{}", run.launch["report"], run.stdout);
        report.push(format!(
            "{percent} % loss ({dropped} datagrams dropped): mean distance launch / simulate \
             {ratio:.3}, max {:.2} mm (simulate {:.2}), tracking max {:.2} mm, peak command \
             acceleration {:?} (as taken {:?}); {}",
            m.max_edge_distance_actual_m * 1e3,
            base.max_edge_distance_actual_m * 1e3,
            m.max_tracking_error_m * 1e3,
            m.peak_joint_accel_command_radps2.map(|a| a.round()),
            m.peak_joint_accel_taken_radps2.map(|a| a.round()),
            run.launch["report"]
        ));
        exits_clean(&run, &what);
        assert!(dropped > 0, "the rule dropped nothing; {what}");
        let (commands, _) = bag_contents(&run);
        assert_within_guard(&commands, &bound, &what);
        if percent == 2 {
            assert!(ratio <= 1.2, "{ratio}; {what}");
        } else {
            // Degraded, not lost: the tool still follows the edge. Measured over five runs on
            // 2026-12-17: 0.84, 0.89, 1.03, 1.12 and 1.79; the 1.79 was a run
            // in which reliable repair across the pair held the edge observations back by half a
            // second (image to command median 519 ms): the trajectory stopped three times and
            // the stage bridged 149 cycles. The bound allows that, not a lost cell.
            assert!(ratio <= 2.0, "{ratio}; {what}");
        }
    }
    eprintln!("{}", report.join("\n"));
}
