//! `sweep`: `simulate` over a grid of D and M (figure 9, or the paper's comparison).

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};

use edge_servo::plot;
use edge_servo::sweep;

use crate::common::{jobs, out_dir, simulation_setup, SimulateArgs};

/// The grids of `sweep --grid`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Grid {
    /// The modified method over D in {0.02, 0.06, 0.2} s and M in {0.0001, 0.001, 0.01} s^2.
    Figure9,
    /// Explicit and both methods at the paper's three settings, and the peer, ruckig.
    Paper,
}

impl Grid {
    fn name(self) -> String {
        self.to_possible_value()
            .map_or_else(String::new, |v| v.get_name().to_owned())
    }
}

#[derive(Args)]
pub(crate) struct SweepArgs {
    #[command(flatten)]
    sim: SimulateArgs,
    /// Which grid.
    #[arg(long, value_enum, default_value_t = Grid::Figure9)]
    grid: Grid,
    /// Parallel runs (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
}

pub(crate) fn run(mut args: SweepArgs) -> Result<()> {
    args.sim.out = out_dir(&args.sim, "sweep");
    let setup = simulation_setup(&args.sim)?;
    let share = args.sim.params.share();
    let variants = match args.grid {
        Grid::Figure9 => sweep::figure9_variants(),
        Grid::Paper => sweep::paper_variants(),
    };
    std::fs::create_dir_all(&args.sim.out)
        .with_context(|| format!("creating {}", args.sim.out.display()))?;
    let started = std::time::Instant::now();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = variants.len();
    let results = sweep::run_all(&setup, &share, &variants, jobs(args.jobs), &|_, v| {
        let n = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
        if !args.sim.quiet {
            eprintln!("[{n}/{total}] {}", v.label());
        }
    });
    let mut rows = Vec::new();
    for (v, r) in variants.iter().zip(results) {
        rows.push(r.with_context(|| format!("run {}", v.label()))?);
    }
    let md = sweep::markdown(&rows);
    std::fs::write(args.sim.out.join("sweep.md"), &md)?;
    std::fs::write(args.sim.out.join("sweep.csv"), sweep::csv(&rows))?;
    let png = args.sim.out.join("sweep.png");
    let title = format!(
        "{} grid, layout {} (x limit from the joint limits)",
        args.grid.name(),
        rows[0].layout
    );
    if let Err(e) = plot::tradeoff(&png, &rows, None, &title) {
        eprintln!("warning: {e}");
    }
    print!("{md}");
    println!(
        "{} runs in {:.1} s; wrote {}/sweep.md, sweep.csv, sweep.png",
        rows.len(),
        started.elapsed().as_secs_f64(),
        args.sim.out.display()
    );
    Ok(())
}
