//! `tune`: D and M of the modified method from `edge_servo::tune`'s search, checked in the closed
//! loop.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use edge_servo::{sim, sweep, tune};

use crate::common::{jobs, out_dir, simulation_setup, SimulateArgs};

#[derive(Args)]
pub(crate) struct TuneArgs {
    #[command(flatten)]
    sim: SimulateArgs,
    /// Tune on the edge seen in a recorded bag (its /edge_servo/edge) instead of the layout.
    #[arg(long, value_name = "DIR")]
    bag: Option<PathBuf>,
    /// Parallel verification runs (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
}

pub(crate) fn run(mut args: TuneArgs) -> Result<()> {
    args.sim.out = out_dir(&args.sim, "tune");
    let setup = simulation_setup(&args.sim)?;
    let share = args.sim.params.share();
    let limit = setup.trajectory.trajectory.max_acceleration[0];
    let observed = match &args.bag {
        Some(dir) => {
            let e = tune::ObservedEdge::from_bag(dir)?;
            if e.len() < 100 {
                anyhow::bail!(
                    "{}: only {} mm of edge seen in /edge_servo/edge; record a run first",
                    dir.display(),
                    e.len()
                );
            }
            Some(e)
        }
        None => None,
    };
    let layout_edge = setup.layout.edge().clone();
    let edge = |y: f64| match &observed {
        Some(e) => e.x_at(y),
        None => layout_edge.x_at(y),
    };
    let source = match &args.bag {
        Some(d) => format!("edge observed in {}", d.display()),
        None => format!("layout {}", sim::layout_label(&setup.layout)),
    };
    let result = tune::search(&setup, &share, &edge)?;
    let (best, front) = (result.best, &result.front);
    std::fs::create_dir_all(&args.sim.out)
        .with_context(|| format!("creating {}", args.sim.out.display()))?;
    let csv_file = args.sim.out.join("tune.csv");
    std::fs::write(&csv_file, result.csv())
        .with_context(|| format!("writing {}", csv_file.display()))?;
    println!(
        "Pareto front of the modified method (desired path, ideal camera, {source}, x limit {limit} m/s^2):"
    );
    println!(
        "| D [s] | M [s^2] | mean edge distance [mm] | peak filter accel. x [m/s^2] | limit hits |"
    );
    println!("|---|---|---|---|---|");
    for c in front {
        println!(
            "| {:.4} | {:.2e} | {:.2} | {:.2} | {} |",
            c.d,
            c.m,
            c.mean_distance_m * 1e3,
            c.peak_accel_x_mps2,
            c.limit_hits
        );
    }
    // Verify the choice in the full closed loop (camera, extraction, feedforward, robot).
    let variant = sweep::Variant {
        method: edge_servo::impedance::Method::Modified,
        d: (best.d * 1e4).round() / 1e4,
        m: (best.m * 1e7).round() / 1e7,
    };
    let results = sweep::run_all(
        &setup,
        &share,
        std::slice::from_ref(&variant),
        jobs(args.jobs),
        &|_, _| {},
    );
    let verified = results.into_iter().next().expect("one run")?;
    println!();
    println!(
        "Best without a limit hit: D = {} s, M = {} s^2: mean edge distance {:.2} mm on the desired path; \
         closed loop: desired {:.2} mm, actual {:.2} mm, peak x acceleration {:.2} m/s^2, {} limit hits.",
        variant.d,
        variant.m,
        best.mean_distance_m * 1e3,
        verified.mean_edge_distance_desired_m * 1e3,
        verified.mean_edge_distance_actual_m * 1e3,
        verified.peak_cartesian_accel_desired_x_mps2,
        verified.accel_limit_hits
    );
    println!(
        "All {} candidates: {}",
        result.candidates.len(),
        csv_file.display()
    );
    println!(
        "Use it: edge_servo simulate --method modified --D {} --M {}   (or ros2 param set /impedance_trajectory D \"[{}, 0.0, 0.0]\")",
        variant.d, variant.m, variant.d
    );
    Ok(())
}
