//! `edge_servo`: the command-line tool of the package (see `edge_servo --help`). This file holds
//! the argument surface and the dispatch; each subcommand lives in a file of its own.

mod bag;
mod common;
mod launch;
mod learn;
mod simulate;
mod sweep;
mod tune;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "edge_servo",
    version,
    about = "Camera-guided edge following with impedance smoothing"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The whole closed loop in one deterministic process, faster than real time: writes
    /// metrics.json, plots after the paper's figures 7 and 8, and a bag of every topic.
    Simulate(common::SimulateArgs),
    /// `simulate` over a grid of D and M (figure 9 of the paper, or the paper's comparison of
    /// figures 7 and 8): a table (markdown and CSV) and a plot of edge distance against
    /// acceleration.
    Sweep(sweep::SweepArgs),
    /// The cell as separate ROS 2 processes on DDS (robot, camera and the three nodes) for the
    /// reference motion's passes: records a bag of every topic, prints the same metrics as
    /// `simulate` (and `simulate`'s for comparison) and stops every process cleanly, also on
    /// Ctrl-C.
    Launch(launch::LaunchArgs),
    /// Find the D and M (modified method) with the smallest mean distance to the edge that
    /// never hit the acceleration limit, and print the Pareto front of distance and acceleration.
    Tune(tune::TuneArgs),
    /// Learn the joint feedforward of eq. (1) on the simulated robot and report the tracking
    /// error along the reference motion without feedforward, before and after learning.
    Learn(learn::LearnArgs),
    /// Record topics of any type from DDS into a rosbag2 bag (MCAP), as `ros2 bag record`:
    /// every topic, or the ones named, subscribed as their publishers appear, with the QoS
    /// they offer. Ctrl-C (SIGINT) or SIGTERM closes the bag complete.
    Record(bag::RecordArgs),
    /// Publish a rosbag2 bag with its original timing, as `ros2 bag play`, and report how late
    /// the messages left. Reads bags of other tools too (MCAP, with or without metadata.yaml).
    Play(bag::PlayArgs),
    /// What `ros2 bag info` prints for a bag (a directory or an .mcap file).
    Info(bag::InfoArgs),
    /// Complete a bag whose recorder was killed: rebuild each damaged file from its complete
    /// chunks (the original is kept as <file>.damaged) and write metadata.yaml.
    Repair(bag::RepairArgs),
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Learn(args) => learn::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Launch(args) => launch::run(args),
        Command::Record(args) => bag::record(args),
        Command::Play(args) => bag::play(args),
        Command::Info(args) => bag::info(args),
        Command::Repair(args) => bag::repair(args),
    }
}

#[cfg(test)]
mod tests {
    //! The argument surface, as users and the README rely on it (DESIGN.md's flags).
    use super::*;
    use clap::CommandFactory;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("edge_servo").chain(args.iter().copied()))
    }

    fn refused(args: &[&str]) -> String {
        match parse(args) {
            Ok(_) => panic!("{args:?} was accepted"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn simulate_takes_the_designed_flags() {
        let cli = parse(&[
            "simulate",
            "--params",
            "a.yaml",
            "--params",
            "b.yaml",
            "-p",
            "D:=[0.1, 0, 0]",
            "--layout",
            "l.yaml",
            "--method",
            "impedance",
            "--D",
            "0.06",
            "--M",
            "0.001",
            "--passes",
            "2",
            "--out",
            "o",
            "--json",
            "--bag-compression",
            "zstd",
            "--faults",
            "stall:joint_feedforward@1s+60ms",
        ])
        .unwrap();
        let Command::Simulate(a) = cli.command else {
            panic!("not simulate")
        };
        assert_eq!(a.params.params.len(), 2);
        assert_eq!(a.params.overrides, ["D:=[0.1, 0, 0]"]);
        assert_eq!(a.method, Some(edge_servo::impedance::Method::Impedance));
        assert_eq!(
            (a.d, a.m, a.passes, a.json),
            (Some(0.06), Some(0.001), 2, true)
        );
        assert_eq!(a.bag_compression, edge_servo::bag::ChunkCompression::Zstd);
        assert!(a.faults.is_some());
        // The defaults the README states.
        let Command::Simulate(d) = parse(&["simulate"]).unwrap().command else {
            panic!("not simulate")
        };
        assert_eq!((d.passes, d.method, d.json), (4, None, false));
        assert_eq!(d.out, std::path::Path::new("out/simulate"));
    }

    #[test]
    fn enumerated_options_refuse_other_values_and_name_the_allowed_ones() {
        let e = refused(&["simulate", "--method", "fast"]);
        assert!(e.contains("explicit") && e.contains("modified"), "{e}");
        let e = refused(&["sweep", "--grid", "figure7"]);
        assert!(e.contains("figure9") && e.contains("paper"), "{e}");
        let e = refused(&["record", "-o", "x", "--compression", "gzip"]);
        assert!(e.contains("zstd") && e.contains("lz4"), "{e}");
        let e = refused(&["simulate", "--faults", "stall:nobody@1s+1s"]);
        assert!(e.contains("nobody"), "{e}");
        let e = refused(&["launch", "--prefix", "camera=taskset -c 1"]);
        assert!(e.contains("not a node of the cell"), "{e}");
        let e = refused(&["launch", "--prefix", "sim_camera="]);
        assert!(e.contains("empty"), "{e}");
        refused(&["simulate", "--passes", "two"]);
        refused(&["frobnicate"]);
    }

    #[test]
    fn every_subcommand_parses_its_usual_line() {
        for line in [
            &["sweep", "--grid", "paper", "--jobs", "2"][..],
            &[
                "launch",
                "--passes",
                "1",
                "--no-compare",
                "--trace",
                "--wall-clock",
            ],
            &[
                "launch",
                "--prefix",
                "sim_camera=ip netns exec cam",
                "--exclude-topic",
                "/camera/image_raw",
            ],
            &["tune", "--bag", "bags/sample"],
            &["learn", "--iterations", "1", "--out", "g.yaml"],
            &[
                "record",
                "-o",
                "bag",
                "/joint_states",
                "--compression",
                "lz4",
                "--use-sim-time",
            ],
            &[
                "play",
                "bags/sample",
                "--rate",
                "2",
                "--loop",
                "--clock=50",
                "--topics",
                "/a",
                "/b",
            ],
            &[
                "play",
                "bags/sample",
                "--wait-for-subscribers",
                "--remap",
                "/a:=/b",
            ],
            &["info", "bags/sample"],
            &["repair", "bags/sample"],
        ] {
            if let Err(e) = parse(line) {
                panic!("{line:?}: {e}");
            }
        }
    }
}
