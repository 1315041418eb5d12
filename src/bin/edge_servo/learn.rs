//! `learn`: the joint feedforward of eq. (1) on the simulated robot.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use edge_servo::params;
use edge_servo::robot::SimRobotParams;
use edge_servo::training::{self, TrackingErrors, TrainingParams};

use crate::common::ParamArgs;

#[derive(Args)]
pub(crate) struct LearnArgs {
    #[command(flatten)]
    params: ParamArgs,
    /// Passes of the reference motion in the evaluation.
    #[arg(long, default_value_t = 4)]
    passes: usize,
    /// Training runs (each refits on all logs so far).
    #[arg(long, default_value_t = 2)]
    iterations: usize,
    /// Length of one training run [s].
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    /// Preview horizon n_d [cycles].
    #[arg(long, default_value_t = 15)]
    n_d: usize,
    /// Gains before learning: preview by this many cycles.
    #[arg(long, default_value_t = 5)]
    initial_delay_cycles: usize,
    /// Where to write the learned gains (a joint_feedforward parameter file).
    #[arg(long, default_value = "out/learn/joint_feedforward.yaml")]
    out: PathBuf,
    /// Print the full outcome as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

fn mm(v: f64) -> String {
    format!("{:.3}", v * 1e3)
}

fn worst(v: &[f64; 6]) -> (usize, f64) {
    v.iter()
        .copied()
        .enumerate()
        .fold((0, 0.0), |a, (i, x)| if x > a.1 { (i, x) } else { a })
}

pub(crate) fn run(args: LearnArgs) -> Result<()> {
    let cell = args.params.cell()?;
    let files = args.params.files(Some("sim_joint_state.yaml"))?;
    let robot: SimRobotParams =
        params::node_params(&files, "/sim_joint_state", &args.params.overrides()?)
            .context("sim_joint_state parameters")?;
    let training = TrainingParams {
        iterations: args.iterations,
        duration: args.duration,
        n_d: args.n_d,
        initial_delay_cycles: args.initial_delay_cycles,
        ..Default::default()
    };
    let started = std::time::Instant::now();
    let out = training::learn_on_simulator(&cell, &robot, &training, args.passes)?;
    let wall = started.elapsed().as_secs_f64();

    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let header = format!(
        "# Joint feedforward gains K_1..K_n_d of eq. (1), learned by `edge_servo learn` from {} \
         training run(s)\n# of {} s on the simulated robot ({} s cycle).\n",
        training.iterations, training.duration, robot.cycle_time
    );
    let yaml = params::to_ros_yaml("joint_feedforward", &out.gains)?;
    std::fs::write(&args.out, header + &yaml)
        .with_context(|| format!("writing {}", args.out.display()))?;

    if args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    let names = cell.model.joint_names();
    println!(
        "Joint feedforward (eq. 1, n_d = {}) on the simulated robot, {} s cycle.",
        training.n_d, robot.cycle_time
    );
    println!(
        "Training: {} run(s) of a {} s multi-sine ({}-{} Hz, {:.0} % of the velocity and \
         acceleration limits).",
        training.iterations,
        training.duration,
        training.min_frequency,
        training.max_frequency,
        training.limit_fraction * 100.0
    );
    for (i, it) in out.iterations.iter().enumerate() {
        println!(
            "  run {}: TCP error RMS {} mm, max {} mm; fit residual RMS {:.2e} rad (worst joint)",
            i + 1,
            mm(it.training.cartesian_rms_m),
            mm(it.training.cartesian_max_m),
            worst(&it.fit.residual_rms_rad).1
        );
    }
    println!(
        "Evaluation: reference line {:.2} m at {} m/s, back and forth, {} passes ({} cycles).",
        cell.reference.length(),
        cell.params.reference.speed,
        args.passes,
        out.reference_cycles
    );
    println!();
    println!(
        "| feedforward | TCP RMS [mm] | TCP max [mm] | joint RMS, worst [mrad] | joint max, worst [mrad] |"
    );
    println!("|---|---|---|---|---|");
    let row = |label: &str, e: &TrackingErrors| {
        let (jr, r) = worst(&e.joint_rms_rad);
        let (jm, m) = worst(&e.joint_max_rad);
        println!(
            "| {label} | {} | {} | {:.3} ({}) | {:.3} ({}) |",
            mm(e.cartesian_rms_m),
            mm(e.cartesian_max_m),
            r * 1e3,
            names[jr],
            m * 1e3,
            names[jm]
        );
    };
    row("none (q_c = q_d)", &out.without_feedforward);
    row(
        &format!("before learning (K_{} = 1)", training.initial_delay_cycles),
        &out.before_learning,
    );
    row("after learning", &out.after_learning);
    println!();
    println!(
        "TCP RMS error after learning is {:.0} times smaller than without feedforward.",
        out.without_feedforward.cartesian_rms_m / out.after_learning.cartesian_rms_m
    );
    println!("Gains written to {} ({wall:.2} s).", args.out.display());
    Ok(())
}
