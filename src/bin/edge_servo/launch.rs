//! `launch`: the cell as five processes on DDS, recorded, with the metrics of `simulate`.

use anyhow::{Context, Result};
use clap::Args;

use edge_servo::cell::CellConfig;
use edge_servo::sim;

use crate::common::{
    out_dir, override_file, print_metrics, progress_bar, simulation_setup, SimulateArgs,
};

#[derive(Args)]
pub(crate) struct LaunchArgs {
    #[command(flatten)]
    sim: SimulateArgs,
    /// Do not run `simulate` for comparison.
    #[arg(long)]
    no_compare: bool,
    /// Trace the nodes' timing and report the latency from an image's arrival to the command
    /// that used it, the jitter of the command period and each node's CPU use.
    #[arg(long)]
    trace: bool,
    /// Run the nodes under SCHED_FIFO at this priority (1..=99; needs CAP_SYS_NICE), as a
    /// production cell would.
    #[arg(long, value_name = "PRIORITY")]
    realtime: Option<i32>,
    /// Run the nodes on the system clock, the simulated robot running the cycles it missed at
    /// once after it stalls (the old way). By default the robot is the cell's clock (/clock,
    /// its world pauses when it stalls) and the nodes run with use_sim_time.
    #[arg(long)]
    wall_clock: bool,
    /// Start NODE with COMMAND before its executable, as launch_ros's `prefix` (split on
    /// whitespace; it must exec the node in its own process), for example `--prefix
    /// 'sim_camera=ip netns exec cam'` to run it on another (network namespace) host, or
    /// `taskset -c 1`. Repeatable.
    #[arg(long, value_name = "NODE=COMMAND", value_parser = parse_prefix)]
    prefix: Vec<(String, Vec<String>)>,
    /// Do not record TOPIC in the bag (repeatable), as `ros2 bag record --exclude-topics`.
    /// With the camera on another host, `--exclude-topic /camera/image_raw` keeps the images
    /// off the network: RustDDS sends each 640 x 480 image as about a thousand small datagrams,
    /// which doubles the cell's CPU use (see docs/measurements.md).
    #[arg(long, value_name = "TOPIC")]
    exclude_topic: Vec<String>,
}

/// `NODE=COMMAND` of `launch --prefix`.
fn parse_prefix(s: &str) -> std::result::Result<(String, Vec<String>), String> {
    let (node, command) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}': expected NODE=COMMAND"))?;
    let node = node.trim();
    if !edge_servo::tools::launch::NODES.contains(&node) {
        return Err(format!(
            "'{node}' is not a node of the cell ({})",
            edge_servo::tools::launch::NODES.join(", ")
        ));
    }
    let words: Vec<String> = command.split_whitespace().map(str::to_owned).collect();
    if words.is_empty() {
        return Err(format!("'{s}': the command for {node} is empty"));
    }
    Ok((node.to_owned(), words))
}

pub(crate) fn run(args: LaunchArgs) -> Result<()> {
    // Before any thread starts: the signals go to one thread, never to DDS's.
    let running = edge_servo::ros::node::stop_on_signals()?;
    // A domain the nodes would refuse is said here, before any output or process exists.
    let domain = edge_servo::ros::node::DdsDomain::from_env()?;
    let mut sim_args = args.sim.clone();
    sim_args.out = out_dir(&args.sim, "launch");
    let setup = simulation_setup(&sim_args)?;
    let share = sim_args.params.share();
    let out = &sim_args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    // What differs from the package's files, for every node.
    let (mut overrides_text, _) = override_file(&sim_args.params)?;
    let f = &setup.trajectory.trajectory.filter;
    overrides_text = format!(
        "{overrides_text}\n# edge_servo launch: layout, method, D and M of this run\n\
         sim_camera:\n  ros__parameters:\n    layout: {}\n\
         impedance_trajectory:\n  ros__parameters:\n    method: {}\n    D: {:?}\n    M: {:?}\n",
        setup.camera.layout, f.method, f.d, f.m
    );
    let override_path = out.join("launch_parameters.yaml");
    std::fs::write(&override_path, &overrides_text)?;
    let mut param_files = sim_args.params.params.clone();
    param_files.push(override_path.clone());
    let cell = CellConfig::from_params(&setup.trajectory.cell, &share)?;
    let t = &setup.trajectory.trajectory;
    let run_time = t.start_delay + setup.passes as f64 * cell.reference.pass_duration() + 0.3;
    let opts = edge_servo::tools::launch::LaunchOptions {
        bin_dir: std::env::current_exe()?
            .parent()
            .context("the directory of edge_servo")?
            .to_path_buf(),
        out: out.clone(),
        param_files,
        overrides: Default::default(),
        run_time,
        startup_timeout: 20.0,
        trace: args.trace,
        realtime: args.realtime,
        prefix: args.prefix.iter().cloned().collect(),
        wall_clock: args.wall_clock,
        faults: setup.faults.clone(),
        exclude_topics: args.exclude_topic.clone(),
    };
    if args.trace {
        let _ = std::fs::remove_dir_all(out.join("trace"));
    }
    println!(
        "launching the cell on ROS_DOMAIN_ID {}{}: {} ({} passes, {:.1} s); logs in {}",
        domain.id,
        if domain.localhost_only {
            " (localhost only)"
        } else {
            ""
        },
        edge_servo::tools::launch::NODES.join(", "),
        setup.passes,
        run_time,
        out.join("logs").display()
    );
    let bar = progress_bar("running", sim_args.quiet || sim_args.json);
    let started = std::time::Instant::now();
    let run = edge_servo::tools::launch::run(&opts, &running, &mut |f| {
        if let Some(b) = &bar {
            b.set_position((f * 1000.0) as u64);
        }
    })?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let wall = started.elapsed().as_secs_f64();
    let (mut metrics, report) = edge_servo::tools::launch::metrics_from_bag(
        &run.bag,
        &cell,
        &setup.layout,
        &setup.trajectory.trajectory,
        setup.passes,
    )?;
    metrics.wall_s = wall;
    let metrics_file = out.join("metrics.json");
    std::fs::write(
        &metrics_file,
        serde_json::to_string_pretty(&metrics)? + "\n",
    )?;
    // What the nodes reported and how they ended, for scripts and tests.
    let launch_file = out.join("launch.json");
    let exits: std::collections::BTreeMap<&str, Option<i32>> =
        run.exits.iter().map(|(n, c)| (n.as_str(), *c)).collect();
    std::fs::write(
        &launch_file,
        serde_json::to_string_pretty(&serde_json::json!({
            "report": report,
            "exits": exits,
            "interrupted": run.interrupted,
            "faults": setup.faults,
        }))? + "\n",
    )?;
    if sim_args.json {
        println!("{}", serde_json::to_string_pretty(&metrics)?);
    } else {
        println!(
            "{} D = {} s, M = {} s^2, {}: {} passes over DDS in real time ({:.1} s){}",
            metrics.method,
            metrics.d,
            metrics.m,
            metrics.layout,
            setup.passes,
            wall,
            if run.interrupted { ", interrupted" } else { "" }
        );
        print_metrics(&metrics);
        if let Some(c) = report.command {
            println!("  command stage: {}", c.summary());
        }
        if let Some(t) = report.trajectory {
            if t.stops + t.resyncs > 0 {
                println!(
                    "  trajectory: {} stops along the reference (edge lost), {} resumptions, {} \
                     re-synchronisations to the robot at rest",
                    t.stops, t.resumes, t.resyncs
                );
            }
        }
        if let Some(r) = report.robot {
            println!(
                "  the robot missed an answer (held its last command) in {} of {} cycles \
                 ({:.1} %; {} of them while it caught up after stalling itself); it woke for its \
                 own cycles up to {:.0} ms late (p99 {:.0} ms){}{}",
                r.cycles_without_command,
                r.cycles_commanded,
                100.0 * r.held_fraction(),
                r.cycles_without_command_catching_up,
                r.wake_late_max_s * 1e3,
                r.wake_late_p99_s * 1e3,
                if r.world_pauses > 0 {
                    format!(
                        "; its world paused {} times ({:.0} ms in all)",
                        r.world_pauses,
                        r.world_paused_s * 1e3
                    )
                } else {
                    String::new()
                },
                r.verdict(setup.trajectory.trajectory.filter.cycle_time)
                    .map_or(String::new(), |v| format!(". {v}"))
            );
        }
        let exits: Vec<String> = run
            .exits
            .iter()
            .map(|(n, c)| {
                format!(
                    "{n} {}",
                    c.map_or("killed".to_string(), |c| format!("exit {c}"))
                )
            })
            .collect();
        println!("  nodes stopped: {}", exits.join(", "));
        println!(
            "  {} messages in {} (edge_servo info {}), metrics in {}",
            run.messages,
            run.bag.display(),
            run.bag.display(),
            metrics_file.display()
        );
    }
    if args.trace {
        let report = edge_servo::tools::trace::analyse(
            &out.join("trace"),
            setup.trajectory.trajectory.filter.cycle_time,
        )?;
        let ms = |w: &edge_servo::ros::timing::Window, p: f64| {
            w.percentile(p)
                .map_or("-".into(), |v| format!("{:.2} ms", v * 1e3))
        };
        println!(
            "  latency, image arrival at edge_extractor to its first command leaving joint_feedforward ({} images): median {}, p99 {}",
            report.latency.count(),
            ms(&report.latency, 50.0),
            ms(&report.latency, 99.0)
        );
        println!(
            "  command period deviation from {:.0} ms ({} periods): median {}, p99 {}",
            setup.trajectory.trajectory.filter.cycle_time * 1e3,
            report.period_deviation.count(),
            ms(&report.period_deviation, 50.0),
            ms(&report.period_deviation, 99.0)
        );
        let cpu: Vec<String> = run
            .cpu
            .iter()
            .map(|(n, c)| format!("{n} {c:.1} %"))
            .collect();
        println!("  CPU use (% of one core): {}", cpu.join(", "));
    }
    if !args.no_compare {
        let sim = sim::run(&setup, &share, &mut sim::NoObserver)?;
        let (a, b) = (
            metrics.mean_edge_distance_actual_m,
            sim.metrics.mean_edge_distance_actual_m,
        );
        println!(
            "  simulate, same layout, parameters{}: mean distance actual {:.2} mm; launch / simulate = {:.2}",
            if setup.faults.is_empty() { "" } else { " and faults" },
            b * 1e3,
            a / b
        );
    }
    // Every node must have left cleanly.
    let failed: Vec<String> = run
        .exits
        .iter()
        .filter(|(_, c)| *c != Some(0))
        .map(|(n, c)| {
            format!(
                "{n} ({})",
                c.map_or("killed".into(), |c| format!("exit {c}"))
            )
        })
        .collect();
    if !failed.is_empty() {
        anyhow::bail!(
            "not every node exited cleanly: {}; logs in {}",
            failed.join(", "),
            out.join("logs").display()
        );
    }
    Ok(())
}
