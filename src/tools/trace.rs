//! Timing traces of the nodes for measuring the cell (`edge_servo launch --trace`): when
//! `EDGE_SERVO_TRACE_DIR` is set, a node appends one CSV line per event to
//! `<dir>/<node>.csv` (`event,wall_ns,a,b`), and [`analyse`] joins the files into the latency
//! from an image's arrival at `edge_extractor` to the command that used it leaving
//! `joint_feedforward`, and the jitter of the command period.
//!
//! Events: `edge_extractor` `image,<arrival>,<exposure ns>`; `impedance_trajectory`
//! `trajectory,<publish>,<cycle stamp ns>,<exposure ns of the newest observation used>`;
//! `joint_feedforward` `command,<publish>,<trajectory stamp ns>`. Trajectories and commands of
//! one cycle stamp pair up in order (reliable, in-order topics).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result};

use crate::ros::timing::{wall_ns, Window};

/// The trace of one node, or nothing when tracing is off.
pub struct Trace(Option<BufWriter<File>>);

impl Trace {
    /// Opens `<EDGE_SERVO_TRACE_DIR>/<node>.csv` if the variable is set.
    pub fn from_env(node: &str) -> Self {
        let Some(dir) = std::env::var_os("EDGE_SERVO_TRACE_DIR") else {
            return Trace(None);
        };
        let dir = Path::new(&dir);
        let file = std::fs::create_dir_all(dir)
            .and_then(|_| File::create(dir.join(format!("{node}.csv"))))
            .ok();
        Trace(file.map(BufWriter::new))
    }

    /// Records an event now.
    pub fn event(&mut self, event: &str, a: i64, b: i64) {
        if let Some(w) = &mut self.0 {
            let _ = writeln!(w, "{event},{},{a},{b}", wall_ns());
        }
    }
}

impl Drop for Trace {
    fn drop(&mut self) {
        if let Some(w) = &mut self.0 {
            let _ = w.flush();
        }
    }
}

fn read(path: &Path) -> Result<Vec<(String, i64, i64, i64)>> {
    let file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for line in BufReader::new(file).lines() {
        let line = line?;
        let f: Vec<&str> = line.split(',').collect();
        if f.len() == 4 {
            if let (Ok(t), Ok(a), Ok(b)) = (f[1].parse(), f[2].parse(), f[3].parse()) {
                out.push((f[0].to_string(), t, a, b));
            }
        }
    }
    Ok(out)
}

/// What a trace says.
#[derive(Debug)]
pub struct TraceReport {
    /// Image arrival at edge_extractor to the first command that used it leaving
    /// joint_feedforward [s].
    pub latency: Window,
    /// Deviation of the period between the first commands of consecutive cycles from the
    /// cycle time [s].
    pub period_deviation: Window,
}

/// Joins the traces in `dir` (see the module doc); `cycle_time` is the commands' period.
pub fn analyse(dir: &Path, cycle_time: f64) -> Result<TraceReport> {
    let images = read(&dir.join("edge_extractor.csv"))?;
    let trajectories = read(&dir.join("impedance_trajectory.csv"))?;
    let commands = read(&dir.join("joint_feedforward.csv"))?;
    let arrival: HashMap<i64, i64> = images
        .iter()
        .filter(|e| e.0 == "image")
        .map(|e| (e.2, e.1))
        .collect();
    // The n-th trajectory of a cycle stamp pairs with the n-th command of that stamp.
    let mut by_stamp: HashMap<i64, Vec<i64>> = HashMap::new();
    for e in trajectories.iter().filter(|e| e.0 == "trajectory") {
        by_stamp.entry(e.2).or_default().push(e.3);
    }
    let mut seen: HashMap<i64, usize> = HashMap::new();
    let mut first_use: BTreeMap<i64, i64> = BTreeMap::new();
    let mut cycle_first: BTreeMap<i64, i64> = BTreeMap::new();
    for e in commands.iter().filter(|e| e.0 == "command") {
        let (publish, stamp) = (e.1, e.2);
        cycle_first.entry(stamp).or_insert(publish);
        let n = seen.entry(stamp).or_insert(0);
        if let Some(exposure) = by_stamp.get(&stamp).and_then(|v| v.get(*n)) {
            first_use.entry(*exposure).or_insert(publish);
        }
        *n += 1;
    }
    let mut latency = Window::new(100_000);
    for (exposure, publish) in &first_use {
        if let Some(arrived) = arrival.get(exposure) {
            latency.push((publish - arrived) as f64 * 1e-9);
        }
    }
    let mut period_deviation = Window::new(100_000);
    let firsts: Vec<i64> = cycle_first.values().copied().collect();
    for w in firsts.windows(2) {
        period_deviation.push(((w[1] - w[0]) as f64 * 1e-9 - cycle_time).abs());
    }
    Ok(TraceReport {
        latency,
        period_deviation,
    })
}
