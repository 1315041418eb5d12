//! `simulate`: the whole closed loop in one deterministic process.

use anyhow::{Context, Result};

use edge_servo::cell::CellConfig;
use edge_servo::plot;
use edge_servo::sim;
use edge_servo::tools::sim_bag::{SimBag, SimBagSetup};

use crate::common::{print_metrics, progress_bar, simulation_setup, Progress, SimulateArgs};

pub(crate) fn run(args: SimulateArgs) -> Result<()> {
    let setup = simulation_setup(&args)?;
    let share = args.params.share();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = progress_bar("simulating", args.quiet || args.json);
    let mut progress = Progress(bar);
    let started = std::time::Instant::now();
    let bag_dir = args.out.join("bag");
    let mut result = if args.no_bag {
        sim::run(&setup, &share, &mut progress)?
    } else {
        if bag_dir.exists() {
            std::fs::remove_dir_all(&bag_dir)
                .with_context(|| format!("removing the old bag {}", bag_dir.display()))?;
        }
        let cell = CellConfig::from_params(&setup.trajectory.cell, &share)?;
        let bag_setup = SimBagSetup {
            joint_names: cell.model.joint_names(),
            camera: setup.camera.camera.clone(),
            camera_frame: cell.params.camera_frame.clone(),
            base_frame: cell.params.base_frame.clone(),
            orientation: cell.reference.orientation(),
            cycle_time: setup.trajectory.trajectory.filter.cycle_time,
            compression: args.bag_compression,
        };
        let mut bag = SimBag::create(&bag_dir, bag_setup, &mut progress)?;
        let result = sim::run(&setup, &share, &mut bag)?;
        bag.finish()
            .with_context(|| format!("closing the bag {}", bag_dir.display()))?;
        result
    };
    result.metrics.wall_s = started.elapsed().as_secs_f64();
    let metrics_file = args.out.join("metrics.json");
    std::fs::write(
        &metrics_file,
        serde_json::to_string_pretty(&result.metrics)? + "\n",
    )
    .with_context(|| format!("writing {}", metrics_file.display()))?;
    let m = &result.metrics;
    let label = format!("{} D = {} s, M = {} s^2, {}", m.method, m.d, m.m, m.layout);
    let mut plots = Vec::new();
    for (name, draw) in [
        (
            "fig7_path.png",
            plot::figure7 as fn(&std::path::Path, &[_], &str) -> _,
        ),
        ("fig8_edge_distance.png", plot::figure8),
    ] {
        let file = args.out.join(name);
        match draw(&file, &result.trace, &label) {
            Ok(()) => plots.push(file),
            Err(e) => eprintln!("warning: {e}"),
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result.metrics)?);
        return Ok(());
    }
    println!(
        "{label}: {} passes, {:.2} s simulated in {:.2} s ({:.0} x real time)",
        setup.passes,
        m.sim_duration_s,
        m.wall_s,
        m.sim_duration_s / m.wall_s
    );
    print_metrics(m);
    println!(
        "  images {} ({} without an edge{}), unseen steps {}, stops {}",
        result.images,
        result.failed_images,
        result
            .first_failure
            .as_ref()
            .map(|r| format!(": {r}"))
            .unwrap_or_default(),
        result.counters.unseen_steps,
        result.counters.stops
    );
    println!(
        "  command stage: {}; the robot missed {} answers",
        result.command.summary(),
        result.missed_answers
    );
    if !setup.faults.is_empty() {
        let n = &result.node;
        println!(
            "  faults: {} cycles without a joint state at impedance_trajectory, {} times the robot \
             left the plan, {} stops and {} resumptions along the reference, {} camera fields \
             skipped, {} ticks answered too late to matter, the world paused {:.0} ms",
            n.cycles_without_joint_state,
            n.divergences,
            result.counters.stops,
            result.counters.resumes,
            result.fields_skipped,
            result.answers_too_late,
            result.world_paused_s * 1e3
        );
    }
    println!(
        "  wrote {} and {}",
        metrics_file.display(),
        plots
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if !args.no_bag {
        println!(
            "  bag of every topic: {} (edge_servo info {0})",
            bag_dir.display()
        );
    }
    Ok(())
}
