//! What the subcommands share: where the parameters come from, the simulated cell's options
//! and setup, output directories, progress bars and the metrics summary.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use edge_servo::bag::ChunkCompression;
use edge_servo::cell::{self, CellConfig, CellParams};
use edge_servo::config;
use edge_servo::layout::Layout;
use edge_servo::params::{self, ParamFile};
use edge_servo::sim::{SimObserver, SimulationSetup};

/// Where the parameters come from, shared by the subcommands.
#[derive(Args, Clone)]
pub(crate) struct ParamArgs {
    /// Package share directory (default: found from the install layout or the source tree).
    #[arg(long)]
    pub(crate) share: Option<PathBuf>,
    /// Extra ROS parameter files, applied after the package's own, in order.
    #[arg(long = "params", value_name = "FILE")]
    pub(crate) params: Vec<PathBuf>,
    /// Parameter overrides name:=value, applied last.
    #[arg(short = 'p', value_name = "NAME:=VALUE")]
    pub(crate) overrides: Vec<String>,
}

impl ParamArgs {
    pub(crate) fn share(&self) -> PathBuf {
        self.share.clone().unwrap_or_else(cell::find_share_dir)
    }

    /// The package's files for `node_file` (if any) plus the user's, loaded.
    pub(crate) fn files(&self, node_file: Option<&str>) -> Result<Vec<ParamFile>> {
        let share = self.share();
        let mut paths = cell::default_param_files(&share);
        if let Some(f) = node_file {
            paths.push(share.join("params").join(f));
        }
        paths.extend(self.params.iter().cloned());
        paths
            .iter()
            .map(|p| ParamFile::load(p).map_err(anyhow::Error::from))
            .collect()
    }

    pub(crate) fn overrides(&self) -> Result<Vec<(String, serde_yaml_ng::Value)>> {
        self.overrides
            .iter()
            .map(|o| params::parse_override(o).map_err(anyhow::Error::from))
            .collect()
    }

    pub(crate) fn cell(&self) -> Result<CellConfig> {
        let files = self.files(None)?;
        let p: CellParams = params::node_params(&files, "/edge_servo", &[])?;
        CellConfig::from_params(&p, &self.share()).context("building the cell")
    }
}

#[derive(Args, Clone)]
pub(crate) struct SimulateArgs {
    #[command(flatten)]
    pub(crate) params: ParamArgs,
    /// Layout file (default: sim_camera's `layout` parameter).
    #[arg(long)]
    pub(crate) layout: Option<PathBuf>,
    /// Filter method of the edge-normal axis: explicit, impedance (3.1) or modified (3.2).
    #[arg(long, value_enum)]
    pub(crate) method: Option<edge_servo::impedance::Method>,
    /// D of the edge-normal axis (base x) [s].
    #[arg(long = "D", value_name = "S")]
    pub(crate) d: Option<f64>,
    /// M of the edge-normal axis (base x) [s^2].
    #[arg(long = "M", value_name = "S2")]
    pub(crate) m: Option<f64>,
    /// Passes of the reference motion (a pass is one way).
    #[arg(long, default_value_t = 4)]
    pub(crate) passes: usize,
    /// Time edge extraction and messaging take after an image is published [s].
    #[arg(long, default_value_t = 0.003)]
    pub(crate) processing_latency: f64,
    /// Output directory.
    #[arg(long, default_value = "out/simulate")]
    pub(crate) out: PathBuf,
    /// Print metrics.json to stdout instead of the summary.
    #[arg(long)]
    pub(crate) json: bool,
    /// No progress bar.
    #[arg(long)]
    pub(crate) quiet: bool,
    /// Do not write the bag (DIR/bag).
    #[arg(long)]
    pub(crate) no_bag: bool,
    /// Chunk compression of the bag `simulate` writes: none, zstd or lz4.
    #[arg(long, value_enum, default_value_t = ChunkCompression::None, value_name = "C")]
    pub(crate) bag_compression: ChunkCompression,
    /// Faults to inject, a comma-separated list (times after the cell's first joint state):
    /// `stall:NODE@T+D` (NODE handles nothing from T to T + D, what arrives queues up to its DDS
    /// history depth; sim_joint_state stalled pauses the world), `loss:TOPIC=P%` (each message
    /// lost with probability P), `late:TOPIC=D[/P%]` (delivered D later), `seed=N`. TOPIC:
    /// joint_states, image_raw, camera_info, edge, desired_trajectory, commands. Example:
    /// stall:impedance_trajectory@2s+150ms,loss:image_raw=10%. `launch` injects the stalls live
    /// (SIGSTOP, then SIGCONT).
    #[arg(long, value_name = "SPEC")]
    pub(crate) faults: Option<edge_servo::faults::FaultPlan>,
}

/// The summary of a run's metrics, as `simulate` and `launch` print it.
pub(crate) fn print_metrics(m: &edge_servo::metrics::Metrics) {
    println!(
        "  mean distance to the edge: desired {:.2} mm, actual {:.2} mm (max {:.2} mm)",
        m.mean_edge_distance_desired_m * 1e3,
        m.mean_edge_distance_actual_m * 1e3,
        m.max_edge_distance_actual_m * 1e3
    );
    println!(
        "  tracking error (actual - desired): mean {:.3} mm, max {:.3} mm",
        m.mean_tracking_error_m * 1e3,
        m.max_tracking_error_m * 1e3
    );
    println!(
        "  peak desired acceleration {:.2} m/s^2 (x {:.2}), acceleration-limit hits {}, lag {:.3} s",
        m.peak_cartesian_accel_desired_mps2,
        m.peak_cartesian_accel_desired_x_mps2,
        m.accel_limit_hits,
        m.lag_s
    );
    let fmt = |a: [f64; 6]| a.map(|a| format!("{a:.1}")).join(", ");
    println!(
        "  peak joint command acceleration [rad/s^2]: {}",
        fmt(m.peak_joint_accel_command_radps2)
    );
    if m.peak_joint_accel_taken_radps2 != m.peak_joint_accel_command_radps2 {
        println!(
            "  ... as the robot took them (a late answer repeats the last command): {}",
            fmt(m.peak_joint_accel_taken_radps2)
        );
    }
}

pub(crate) fn jobs(requested: Option<usize>) -> usize {
    requested.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// The output directory of a subcommand: `--out`, or `out/<name>` when it was left at the
/// default.
pub(crate) fn out_dir(args: &SimulateArgs, name: &str) -> PathBuf {
    if args.out == std::path::Path::new("out/simulate") {
        PathBuf::from("out").join(name)
    } else {
        args.out.clone()
    }
}

/// The command line's `-p` overrides as a parameter file for every node, refusing names no node
/// has.
pub(crate) fn override_file(params: &ParamArgs) -> Result<(String, ParamFile)> {
    let overrides = params.overrides()?;
    for (name, _) in &overrides {
        if config::node_with_parameter(name).is_none() {
            anyhow::bail!("-p {name}: no node of the cell has a parameter '{name}'");
        }
    }
    Ok(config::wildcard_file(&overrides)?)
}

/// Loads the five nodes' parameters and the layout the way the nodes do, then applies the
/// command line's layout, method, D and M.
pub(crate) fn simulation_setup(args: &SimulateArgs) -> Result<SimulationSetup> {
    let share = args.params.share();
    let (_, overrides) = override_file(&args.params)?;
    let mut setup = SimulationSetup::load(
        &share,
        &args.params.params,
        std::slice::from_ref(&overrides),
        args.passes,
        args.processing_latency,
    )?;
    let filter = &mut setup.trajectory.trajectory.filter;
    if let Some(m) = args.method {
        filter.method = m;
    }
    if let Some(d) = args.d {
        filter.d[0] = d;
    }
    if let Some(m) = args.m {
        filter.m[0] = m;
    }
    setup.trajectory.trajectory.validate()?;
    if let Some(f) = &args.faults {
        setup.faults = f.clone();
    }
    if let Some(f) = &args.layout {
        setup.camera.layout = std::fs::canonicalize(f)
            .with_context(|| format!("layout {}", f.display()))?
            .display()
            .to_string();
        setup.layout = Layout::load(&setup.camera.layout)?;
    }
    Ok(setup)
}

/// A progress bar of 1000 steps with `what` in front, unless `hidden`.
pub(crate) fn progress_bar(what: &str, hidden: bool) -> Option<indicatif::ProgressBar> {
    (!hidden).then(|| {
        let bar = indicatif::ProgressBar::new(1000);
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{what} [{{bar:40}}] {{percent:>3}}% {{elapsed}}"
            ))
            .expect("template")
            .progress_chars("=> "),
        );
        bar
    })
}

/// A progress bar for runs that take more than a moment.
pub(crate) struct Progress(pub(crate) Option<indicatif::ProgressBar>);

impl SimObserver for Progress {
    fn progress(&mut self, fraction: f64) {
        if let Some(bar) = &self.0 {
            bar.set_position((fraction * 1000.0) as u64);
            if fraction >= 1.0 {
                bar.finish_and_clear();
            }
        }
    }
}

/// "1 topic", "3 topics".
pub(crate) fn count(n: u64, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}
