//! Every parameter file shipped in `params/` loads into the parameters of the node it is for and
//! passes that node's validation. A new file must be added here.

use std::path::{Path, PathBuf};

use edge_servo::cell::{default_param_files, source_share_dir, CellConfig, CellParams};
use edge_servo::feedforward::{FeedforwardGains, JointFeedforward};
use edge_servo::params::{node_params, ParamFile};
use edge_servo::robot::{SimRobotParams, SimulatedRobot};

fn load(paths: &[PathBuf]) -> Vec<ParamFile> {
    paths.iter().map(|p| ParamFile::load(p).unwrap()).collect()
}

#[test]
fn every_file_in_params_loads_for_its_node() {
    let share = source_share_dir();
    let params = share.join("params");
    let cell_files = default_param_files(&share);
    let cell_params: CellParams = node_params(&load(&cell_files), "/any_node", &[]).unwrap();
    let cell = CellConfig::from_params(&cell_params, &share).unwrap();
    let names = cell.model.joint_names();

    let mut seen = Vec::new();
    for entry in std::fs::read_dir(&params).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("yaml") {
            continue;
        }
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        let mut files = cell_files.clone();
        files.push(path.clone());
        let files = load(&files);
        match name.as_str() {
            "cell.yaml" | "kr6r900sixx_limits.yaml" => {}
            "sim_joint_state.yaml" => {
                let p: SimRobotParams = node_params(&files, "/sim_joint_state", &[]).unwrap();
                SimulatedRobot::new(&p, cell.limits.clone(), cell.start).unwrap();
            }
            "joint_feedforward.yaml" => {
                let g: FeedforwardGains = node_params(&files, "/joint_feedforward", &[]).unwrap();
                JointFeedforward::new(&g, &names).unwrap();
                assert_eq!(g.n_d, 15);
            }
            other => panic!("params/{other} is not covered by this test"),
        }
        seen.push(name);
    }
    assert!(seen.len() >= 4, "{seen:?}");
    assert!(Path::new(&params.join("fastdds_rclpy.xml")).is_file());
}
