//! Every parameter file shipped in `params/` loads into the parameters of the node it is for and
//! passes that node's validation; every layout in `params/layouts/` loads. A new file must be
//! added here.

use std::path::{Path, PathBuf};

use edge_servo::camera::CameraModel;
use edge_servo::cell::{source_share_dir, CellConfig};
use edge_servo::config::{
    self, EdgeExtractorConfig, ImpedanceTrajectoryConfig, JointFeedforwardConfig, NodeConfig,
    SimCameraConfig, SimJointStateConfig,
};
use edge_servo::edge::EdgeExtractor;
use edge_servo::feedforward::JointFeedforward;
use edge_servo::layout::Layout;
use edge_servo::render::Renderer;
use edge_servo::robot::SimulatedRobot;

#[test]
fn every_file_in_params_loads_for_its_node() {
    let share = source_share_dir();
    let mut seen = Vec::new();
    for entry in std::fs::read_dir(share.join("params")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("yaml") {
            continue;
        }
        let node = path.file_stem().unwrap().to_str().unwrap().to_string();
        match node.as_str() {
            // Shared by every node: checked through each of them below.
            "cell" | "kr6r900sixx_limits" => {}
            "sim_joint_state" => {
                let c: SimJointStateConfig = config::load(&share, &node, &[], &[]).unwrap();
                let cell = CellConfig::from_params(&c.cell, &share).unwrap();
                SimulatedRobot::new(&c.robot, cell.limits, cell.start).unwrap();
            }
            "sim_camera" => {
                let c: SimCameraConfig = config::load(&share, &node, &[], &[]).unwrap();
                CellConfig::from_params(&c.cell, &share).unwrap();
                let camera = CameraModel::new(c.camera.clone()).unwrap();
                Renderer::new(camera, c.render.clone()).unwrap();
                Layout::load(config::resolve(&share, &c.layout)).unwrap();
                assert!(c.period > 0.0 && c.latency >= 0.0);
            }
            "edge_extractor" => {
                let c: EdgeExtractorConfig = config::load(&share, &node, &[], &[]).unwrap();
                CellConfig::from_params(&c.cell, &share).unwrap();
                EdgeExtractor::new(c.edge.clone()).unwrap();
            }
            "impedance_trajectory" => {
                let c: ImpedanceTrajectoryConfig = config::load(&share, &node, &[], &[]).unwrap();
                CellConfig::from_params(&c.cell, &share).unwrap();
                c.trajectory.validate().unwrap();
                c.prediction.validate().unwrap();
            }
            "joint_feedforward" => {
                let c: JointFeedforwardConfig = config::load(&share, &node, &[], &[]).unwrap();
                let cell = CellConfig::from_params(&c.cell, &share).unwrap();
                JointFeedforward::new(&c.gains, &cell.model.joint_names()).unwrap();
                assert_eq!(c.gains.n_d, 15);
            }
            "rsi_4ms" => {
                // Added after the package's files, for every node: each starts with it (the
                // check each node makes at start-up; `ros2 launch ... params_file:=` passes it
                // to all five).
                let files = [share.join("params/rsi_4ms.yaml")];
                fn starts<C: NodeConfig>(share: &Path, node: &str, files: &[PathBuf]) {
                    let c: C = config::load(share, node, files, &[]).unwrap();
                    c.validate(share)
                        .unwrap_or_else(|e| panic!("{node} with rsi_4ms.yaml: {e}"));
                }
                starts::<SimJointStateConfig>(&share, "sim_joint_state", &files);
                starts::<SimCameraConfig>(&share, "sim_camera", &files);
                starts::<EdgeExtractorConfig>(&share, "edge_extractor", &files);
                starts::<ImpedanceTrajectoryConfig>(&share, "impedance_trajectory", &files);
                starts::<JointFeedforwardConfig>(&share, "joint_feedforward", &files);
                let r: SimJointStateConfig =
                    config::load(&share, "sim_joint_state", &files, &[]).unwrap();
                assert_eq!(r.robot.cycle_time, 0.004);
                let t: ImpedanceTrajectoryConfig =
                    config::load(&share, "impedance_trajectory", &files, &[]).unwrap();
                t.trajectory.validate().unwrap();
                assert_eq!((t.trajectory.filter.n_d, t.trajectory.filter.n_i), (45, 75));
                let f: JointFeedforwardConfig =
                    config::load(&share, "joint_feedforward", &files, &[]).unwrap();
                let cell = CellConfig::from_params(&f.cell, &share).unwrap();
                JointFeedforward::new(&f.gains, &cell.model.joint_names()).unwrap();
                assert_eq!((f.gains.n_d, f.command.cycle_time), (45, 0.004));
            }
            other => panic!("params/{other}.yaml is not covered by this test"),
        }
        seen.push(node);
    }
    assert!(seen.len() >= 7, "{seen:?}");
    let mut layouts = 0;
    for entry in std::fs::read_dir(share.join("params/layouts")).unwrap() {
        Layout::load(entry.unwrap().path()).unwrap();
        layouts += 1;
    }
    assert!(layouts >= 3);
    assert!(share.join("params/fastdds_rclpy.xml").is_file());
}
