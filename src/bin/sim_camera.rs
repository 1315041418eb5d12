//! `sim_camera`: the simulated camera on the flange. Every field period (20 ms) it exposes at a
//! multiple of the period, waits for the joint state after the exposure, renders the layout from
//! the camera pose at the exposure (FK of the interpolated joint states and the URDF's hand-eye
//! transform) and publishes `/camera/image_raw` (mono8) and `/camera/camera_info` stamped with the
//! exposure time, after the readout latency.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use edge_servo::camera::{camera_pose_at, CameraModel};
use edge_servo::cell::CellConfig;
use edge_servo::config::{resolve, SimCameraConfig};
use edge_servo::joint_history::JointStateHistory;
use edge_servo::layout::Layout;
use edge_servo::nodes::diagnostics::Health;
use edge_servo::nodes::sim_camera::SimCameraDiagnostics;
use edge_servo::render::Renderer;
use edge_servo::ros::convert::{camera_info, seconds, time, JointOrder};
use edge_servo::ros::msg::{CameraInfo, Header, Image, JointState};
use edge_servo::ros::node::RosNode;
use edge_servo::ros::topics;

fn main() -> ExitCode {
    edge_servo::ros::node::main_of("sim_camera", run)
}

fn run() -> Result<()> {
    let mut node = RosNode::<SimCameraConfig>::init("sim_camera")?;
    let config = node.config();
    let share = node.share().to_path_buf();
    let cell = CellConfig::from_params(&config.cell, &share)?;
    let order = JointOrder::new(cell.model.joint_names());
    let camera_frame = cell.model.frame(&config.cell.camera_frame)?;
    let camera = CameraModel::new(config.camera.clone())?;
    let layout_file = resolve(&share, &config.layout);
    let layout = Layout::load(&layout_file).with_context(|| "sim_camera layout")?;
    let mut renderer = Renderer::new(camera.clone(), config.render.clone())?;
    let images = node.publisher::<Image>(topics::IMAGE, &topics::qos(topics::IMAGE))?;
    let infos =
        node.publisher::<CameraInfo>(topics::CAMERA_INFO, &topics::qos(topics::CAMERA_INFO))?;
    let joints =
        node.subscription::<JointState>(topics::JOINT_STATES, &topics::qos(topics::JOINT_STATES))?;
    node.info(&format!(
        "rendering {} at {} x {} every {:.0} ms",
        layout_file.display(),
        camera.width(),
        camera.height(),
        config.period * 1e3
    ));

    let (w, h) = (camera.width(), camera.height());
    let mut pixels = vec![0u8; (w * h) as usize];
    let mut history = JointStateHistory::new(256, 0.0)?;
    let period = config.period;
    let mut next_exposure: Option<f64> = None;
    let (mut published, mut skipped, mut bad_states) = (0u64, 0u64, 0u64);
    let mut last_problem = String::new();
    // Joint states had come, then stopped: the camera cannot expose (an ERROR).
    let mut starved = false;
    let mut render_time = edge_servo::ros::timing::Window::new(500);
    while node.running() {
        node.poll_clock();
        while let Ok(Some((msg, _))) = joints.take() {
            match order.joint_state(&msg) {
                Ok((q, _)) => {
                    let t = seconds(&msg.header.stamp);
                    if history.newest().is_none_or(|n| t > n) {
                        let _ = history.push(t, q.into());
                    }
                }
                Err(e) => {
                    bad_states += 1;
                    last_problem = format!("dropped a joint state: {e}");
                }
            }
        }
        let now = node.now();
        let mut exposure = *next_exposure.get_or_insert_with(|| (now / period).ceil() * period);
        // Behind by more than a field (this process stalled): the fields meanwhile are gone, as
        // a camera's are; go on with the newest one the joint states reach.
        if let Some(newest) = history.newest() {
            let behind = ((newest - exposure) / period).floor() - 1.0;
            if behind >= 1.0 {
                skipped += behind as u64;
                exposure += behind * period;
                next_exposure = Some(exposure);
                last_problem = format!("{behind} fields skipped: the camera fell behind");
            }
        }
        // Render once the joint state after the exposure is here (the pose at the exposure is
        // interpolated), then publish after the readout latency.
        if history.newest().is_some_and(|t| t >= exposure) {
            match camera_pose_at(&cell.model, camera_frame, &history, exposure) {
                Ok(pose) => {
                    let started = Instant::now();
                    let frame = (exposure / period).round() as u64;
                    renderer.render(&layout, &pose, frame, &mut pixels)?;
                    render_time.push(started.elapsed().as_secs_f64());
                    let wait = exposure + config.latency - node.now();
                    if wait > 0.0 {
                        std::thread::sleep(Duration::from_secs_f64(wait.min(1.0)));
                    }
                    let header = Header {
                        stamp: time(exposure),
                        frame_id: config.cell.camera_frame.clone(),
                    };
                    let _ = infos.publish(camera_info(header.clone(), &config.camera));
                    let _ = images.publish(Image {
                        header,
                        height: h,
                        width: w,
                        encoding: "mono8".into(),
                        is_bigendian: 0,
                        step: w,
                        data: pixels.clone(),
                    });
                    published += 1;
                }
                Err(e) => {
                    skipped += 1;
                    last_problem = format!("no pose at the exposure {exposure:.3} s: {e}");
                }
            }
            next_exposure = Some(exposure + period);
        } else if now > exposure + 0.1 {
            // No joint state for 100 ms: skip the fields up to now (counted once joint states
            // came: before the first one the camera is waiting, not skipping).
            let next = (now / period).ceil() * period;
            if history.newest().is_some() {
                skipped += (((next - exposure) / period).round() as u64).max(1);
            }
            last_problem = "no joint states: not exposing".into();
            starved = history.newest().is_some();
            next_exposure = Some(next);
        }
        if node.report_due() {
            let health = Health::cascade(
                [
                    starved.then(|| Health::error(last_problem.clone())),
                    (!last_problem.is_empty()).then(|| Health::warn(last_problem.clone())),
                ],
                Health::ok("streaming"),
            );
            starved = false;
            last_problem.clear();
            node.report(
                &health,
                &SimCameraDiagnostics {
                    images: published,
                    fields_skipped: skipped,
                    joint_states_dropped: bad_states,
                    render_p50_p99_max_us: render_time.percentiles(),
                },
            );
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    node.shutdown()
}
