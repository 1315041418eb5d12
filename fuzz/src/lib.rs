//! What the fuzz targets share: the cell as the package ships it (read once), and the node
//! state machines built from it, as the node binaries build them.

use std::sync::OnceLock;

use edge_servo::cell::CellConfig;
use edge_servo::config::{
    EdgeExtractorConfig, ImpedanceTrajectoryConfig, JointFeedforwardConfig, SimCameraConfig,
    SimJointStateConfig,
};
use edge_servo::image::OwnedImage;
use edge_servo::kinematics::JointVector;
use edge_servo::nodes::edge_extractor::ExtractorNode;
use edge_servo::nodes::impedance_trajectory::TrajectoryNode;
use edge_servo::nodes::joint_feedforward::FeedforwardNode;
use edge_servo::nodes::sim_camera::SimCamera;
use edge_servo::nodes::sim_joint_state::SimJointState;
use edge_servo::params::ParamFile;
use edge_servo::ros::convert::JointOrder;

/// The shipped cell and the node configurations the targets use.
pub struct Shipped {
    pub cell: CellConfig,
    pub extractor: EdgeExtractorConfig,
    pub camera: SimCameraConfig,
    pub feedforward: JointFeedforwardConfig,
    pub trajectory: ImpedanceTrajectoryConfig,
    pub joint_state: SimJointStateConfig,
}

/// The package's parameters from the source tree, read once.
pub fn shipped() -> &'static Shipped {
    static SHIPPED: OnceLock<Shipped> = OnceLock::new();
    SHIPPED.get_or_init(|| {
        let share = edge_servo::cell::source_share_dir();
        Shipped {
            cell: CellConfig::from_share_dir(&share).expect("the shipped cell"),
            extractor: edge_servo::config::load(&share, "edge_extractor", &[], &[])
                .expect("edge_extractor's parameters"),
            camera: edge_servo::config::load(&share, "sim_camera", &[], &[])
                .expect("sim_camera's parameters"),
            feedforward: edge_servo::config::load(&share, "joint_feedforward", &[], &[])
                .expect("joint_feedforward's parameters"),
            trajectory: edge_servo::config::load(&share, "impedance_trajectory", &[], &[])
                .expect("impedance_trajectory's parameters"),
            joint_state: edge_servo::config::load(&share, "sim_joint_state", &[], &[])
                .expect("sim_joint_state's parameters"),
        }
    })
}

/// The robot's joints in URDF order, as every node reorders what it receives.
pub fn joint_order() -> JointOrder {
    JointOrder::new(shipped().cell.model.joint_names())
}

/// A fresh trajectory node of the shipped cell (a copy of one built once: building one costs
/// more than a whole program of cycles).
pub fn trajectory_node() -> TrajectoryNode {
    static NODE: OnceLock<TrajectoryNode> = OnceLock::new();
    NODE.get_or_init(|| {
        let s = shipped();
        let c = &s.trajectory;
        TrajectoryNode::new(&c.trajectory, &c.prediction, &c.supervision, &s.cell, 0.020)
            .expect("the shipped trajectory node")
    })
    .clone()
}

/// A fresh extractor node of the shipped cell.
pub fn extractor() -> ExtractorNode {
    let s = shipped();
    ExtractorNode::new(&s.extractor, &s.cell).expect("the shipped extractor")
}

/// One image of the shipped camera at the start pose (mono8, realistic rendering) and its
/// exposure [s], rendered once.
pub fn rendered() -> &'static (OwnedImage, f64) {
    static RENDERED: OnceLock<(OwnedImage, f64)> = OnceLock::new();
    RENDERED.get_or_init(|| {
        let s = shipped();
        let share = edge_servo::cell::source_share_dir();
        let mut camera = SimCamera::new(&s.camera, &s.cell, &share).expect("the shipped camera");
        for k in 0..20 {
            camera.on_joint_state(k as f64 * 0.012, Ok(s.cell.start));
        }
        let field = camera
            .poll(0.1)
            .expect("a rendered field")
            .expect("a field exposed in the joint states");
        let model = camera.camera();
        let image = OwnedImage {
            width: model.width(),
            height: model.height(),
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: model.width(),
            data: camera.pixels().to_vec(),
        };
        (image, field.exposure)
    })
}

fn finite(v: impl IntoIterator<Item = f64>) -> bool {
    v.into_iter().all(f64::is_finite)
}

/// The extractor's hot path once: the shipped calibration, joint states at the start pose and
/// the rendered image; every edge point it finds is finite. `with` names the parameters in a
/// failure.
pub fn exercise_extractor(node: &mut ExtractorNode, with: &dyn std::fmt::Debug) {
    let s = shipped();
    let (image, exposure) = rendered();
    node.on_camera_info(Ok(s.camera.camera.clone()));
    for k in 0..20 {
        node.on_joint_state(Ok((k as f64 * 0.012, s.cell.start)));
    }
    let stamp_ns = (exposure * 1e9).round() as i64;
    node.on_image(stamp_ns, "camera", image.clone(), exposure + 0.01);
    for obs in node.poll(exposure + 0.3) {
        for p in &obs.points {
            assert!(
                finite([p.u, p.v, p.point.x, p.point.y, p.point.z]),
                "edge point {p:?} with {with:?}"
            );
        }
    }
}

/// 60 cycles of the trajectory node with an ideal robot (at the plan's next point each
/// cycle) from `start`, `t0` apart; every planned point is finite.
pub fn exercise_trajectory(
    node: &mut TrajectoryNode,
    start: JointVector,
    t0: f64,
    with: &dyn std::fmt::Debug,
) {
    let mut q = start;
    for k in 0..60u32 {
        let now = 1.0 + f64::from(k) * t0;
        let Some(out) = node.on_joint_state(now, &q) else {
            continue;
        };
        for p in &out.joints {
            assert!(
                finite(p.iter().copied()),
                "cycle {k}: joints {p:?} with {with:?}"
            );
        }
        for p in &out.positions {
            assert!(
                finite(p.iter().copied()),
                "cycle {k}: positions {p:?} with {with:?}"
            );
        }
        if let Some(next) = out.joints.get(1).or(out.joints.first()) {
            q = *next;
        }
    }
}

/// 40 ticks of the feedforward node (cycle `t0`, trajectories of `n` points moving away from
/// `start`); every command is finite.
pub fn exercise_feedforward(
    node: &mut FeedforwardNode,
    start: JointVector,
    t0: f64,
    n: usize,
    with: &dyn std::fmt::Debug,
) {
    let times: Vec<f64> = (0..n).map(|i| i as f64 * t0).collect();
    for k in 0..40u32 {
        let now = 1.0 + f64::from(k) * t0;
        let stamp_ns = (now * 1e9).round() as i64;
        let points: Vec<_> = (0..n)
            .map(|i| start.add_scalar(1e-3 * (f64::from(k) + i as f64)))
            .collect();
        let replies = [
            node.on_joint_state(now, stamp_ns, Ok(start), 0, None),
            node.on_trajectory(now, now, &times, Ok(points)),
            node.poll(now + t0),
        ];
        for reply in replies.into_iter().flatten() {
            let c = reply.answer.command;
            assert!(
                finite(c.iter().copied()),
                "tick {k}: command {c:?} with {with:?}"
            );
        }
    }
}

/// 40 cycles of the simulated robot taking commands that move away from the start; its
/// measured state stays finite.
pub fn exercise_joint_state(
    robot: &mut SimJointState,
    start: JointVector,
    with: &dyn std::fmt::Debug,
) {
    for k in 0..40u32 {
        robot.on_command(Ok(start.add_scalar(1e-3 * f64::from(k))), false);
        robot.end_cycle(false);
        let q = robot.state().position;
        assert!(
            finite(q.iter().copied()),
            "cycle {k}: measured {q:?} with {with:?}"
        );
    }
}

/// A few fields of the simulated camera at the start pose.
pub fn exercise_camera(camera: &mut SimCamera, start: JointVector, period: f64) {
    for k in 0..30u32 {
        let t = f64::from(k) * 0.012;
        camera.on_joint_state(t, Ok(start));
        if camera.poll(t).is_err() {
            return;
        }
        if f64::from(k) * 0.012 > 4.0 * period {
            return;
        }
    }
}

/// The five nodes, in the order the targets number them (a choice byte modulo 5).
pub const NODES: [&str; 5] = [
    "edge_extractor",
    "impedance_trajectory",
    "joint_feedforward",
    "sim_camera",
    "sim_joint_state",
];

/// The package's own parameter files of `node` (one of [`NODES`]), as the node loads them
/// before the user's, read once.
pub fn package_files(node: &str) -> &'static [ParamFile] {
    static FILES: OnceLock<Vec<Vec<ParamFile>>> = OnceLock::new();
    let files = FILES.get_or_init(|| {
        let share = edge_servo::cell::source_share_dir();
        NODES
            .iter()
            .map(|n| {
                edge_servo::config::node_param_files(&share, n, &[])
                    .iter()
                    .map(|p| ParamFile::load(p).expect("the package's parameter file"))
                    .collect()
            })
            .collect()
    });
    let i = NODES
        .iter()
        .position(|n| *n == node)
        .expect("one of the five nodes");
    &files[i]
}

/// The arguments of a fuzzed program, read in order; `None` once the input ends (a program
/// that ends early just ends).
pub struct Program<'a>(std::slice::Iter<'a, u8>);

impl<'a> Program<'a> {
    /// The program in `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Program(data.iter())
    }
    pub fn u8(&mut self) -> Option<u8> {
        self.0.next().copied()
    }
    pub fn i16(&mut self) -> Option<i16> {
        Some(i16::from_le_bytes([self.u8()?, self.u8()?]))
    }
    /// Any f64, NaN and infinities included.
    pub fn f64(&mut self) -> Option<f64> {
        let mut b = [0u8; 8];
        for x in &mut b {
            *x = self.u8()?;
        }
        Some(f64::from_le_bytes(b))
    }
}
