//! A parameter file (`--params-file`, `ros2 param load`, a launch file's parameters) of any
//! text, for each of the five nodes, as a node starts: the package's own files first (matched
//! against the name the node was built with), then this one (against the name it runs under),
//! the node's validation, then the node's struct built from what was accepted, which runs a
//! few cycles of its hot path. A file is refused with an error or accepted; what is accepted
//! builds a node and runs it without a panic and with finite output.
//!
//! The first byte chooses the node and its name; the rest is the file's text.
#![no_main]
use edge_servo::cell::CellConfig;
use edge_servo::config::{
    EdgeExtractorConfig, ImpedanceTrajectoryConfig, JointFeedforwardConfig, NodeConfig,
    SimCameraConfig, SimJointStateConfig,
};
use edge_servo::nodes::edge_extractor::ExtractorNode;
use edge_servo::nodes::impedance_trajectory::TrajectoryNode;
use edge_servo::nodes::joint_feedforward::FeedforwardNode;
use edge_servo::nodes::sim_camera::SimCamera;
use edge_servo::nodes::sim_joint_state::SimJointState;
use edge_servo::params::{self, ParamFile};
use libfuzzer_sys::fuzz_target;

/// The node's parameters from the package's files and `user`, validated, with its cell.
fn load<C: NodeConfig>(
    node: &str,
    fqn: &str,
    user: &ParamFile,
    cell_of: impl Fn(&C) -> &edge_servo::cell::CellParams,
) -> Option<(C, CellConfig)> {
    let share = edge_servo::cell::source_share_dir();
    let built_as = format!("/{node}");
    let mut matched: Vec<(&ParamFile, &str)> = edge_servo_fuzz::package_files(node)
        .iter()
        .map(|f| (f, built_as.as_str()))
        .collect();
    matched.push((user, fqn));
    let config: C = params::node_params_matched(&matched, fqn, &[]).ok()?;
    config.validate(&share).ok()?;
    let cell = CellConfig::from_params(cell_of(&config), &share)
        .expect("validation accepted the cell, so it builds");
    Some((config, cell))
}

fuzz_target!(|data: &[u8]| {
    let Some((&choice, text)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(text) else {
        return;
    };
    let Ok(user) = ParamFile::parse(text, "fuzzed.yaml") else {
        return;
    };
    let share = edge_servo::cell::source_share_dir();
    let node = edge_servo_fuzz::NODES[usize::from(choice % 5)];
    // The name it runs under: its own, renamed, or in a namespace.
    let fqn = match choice / 5 % 3 {
        0 => format!("/{node}"),
        1 => "/renamed".to_string(),
        _ => format!("/cell/{node}"),
    };
    match choice % 5 {
        0 => {
            if let Some((c, cell)) = load::<EdgeExtractorConfig>(node, &fqn, &user, |c| &c.cell) {
                let mut n = ExtractorNode::new(&c, &cell).expect("accepted parameters build");
                edge_servo_fuzz::exercise_extractor(&mut n, &c);
            }
        }
        1 => {
            if let Some((c, cell)) =
                load::<ImpedanceTrajectoryConfig>(node, &fqn, &user, |c| &c.cell)
            {
                let mut n =
                    TrajectoryNode::new(&c.trajectory, &c.prediction, &c.supervision, &cell, 0.02)
                        .expect("accepted parameters build");
                let t0 = c.trajectory.filter.cycle_time;
                edge_servo_fuzz::exercise_trajectory(&mut n, cell.start, t0, &c);
            }
        }
        2 => {
            if let Some((c, cell)) = load::<JointFeedforwardConfig>(node, &fqn, &user, |c| &c.cell)
            {
                let mut n = FeedforwardNode::new(&c, &cell).expect("accepted parameters build");
                let t0 = c.command.cycle_time;
                edge_servo_fuzz::exercise_feedforward(&mut n, cell.start, t0, c.gains.n_d + 1, &c);
            }
        }
        3 => {
            if let Some((c, cell)) = load::<SimCameraConfig>(node, &fqn, &user, |c| &c.cell) {
                let mut camera =
                    SimCamera::new(&c, &cell, &share).expect("accepted parameters build");
                edge_servo_fuzz::exercise_camera(&mut camera, cell.start, c.period);
            }
        }
        _ => {
            if let Some((c, cell)) = load::<SimJointStateConfig>(node, &fqn, &user, |c| &c.cell) {
                let mut robot = SimJointState::new(&c, &cell).expect("accepted parameters build");
                edge_servo_fuzz::exercise_joint_state(&mut robot, cell.start, &c);
            }
        }
    }
});
