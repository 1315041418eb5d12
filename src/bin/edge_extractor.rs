//! `edge_extractor`: finds the edge in each image of `/camera/image_raw` with the calibration of
//! `/camera/camera_info`, puts its points on the work plane with the camera pose at the
//! exposure (from `/joint_states`, interpolated) and publishes `/edge_servo/edge`. Images it
//! cannot use (bad encoding or size, no calibration, no pose, no edge) give an observation with
//! `valid = false` and the reason, and are counted.

use std::collections::VecDeque;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Result;
use edge_servo::camera::{camera_pose_at, CameraModel};
use edge_servo::cell::CellConfig;
use edge_servo::config::EdgeExtractorConfig;
use edge_servo::edge::EdgeExtractor;
use edge_servo::joint_history::{JointHistoryError, JointStateHistory};
use edge_servo::nodes::diagnostics::Health;
use edge_servo::nodes::edge_extractor::{EdgeExtractorDiagnostics, ExtractorCounters};
use edge_servo::ros::convert::{image_view, intrinsics, pose, seconds, JointOrder};
use edge_servo::ros::msg::{CameraInfo, EdgeObservation, Header, Image, JointState, Point};
use edge_servo::ros::node::RosNode;
use edge_servo::ros::timing::Window;
use edge_servo::ros::topics;
use edge_servo::tools::trace::Trace;
use futures::{select, StreamExt};

fn main() -> ExitCode {
    edge_servo::ros::node::main_of("edge_extractor", run)
}

/// Images that stopped for this long, after they had come, are an ERROR.
const INPUT_TIMEOUT: Duration = Duration::from_millis(500);

/// Counters for `/diagnostics`.
#[derive(Default)]
struct Counters {
    images: u64,
    valid: u64,
    invalid: u64,
    bad_camera_info: u64,
    bad_joint_states: u64,
    last_reason: String,
}

fn run() -> Result<()> {
    let mut node = RosNode::<EdgeExtractorConfig>::init("edge_extractor")?;
    let mut config = node.config();
    let cell = CellConfig::from_params(&config.cell, node.share())?;
    let order = JointOrder::new(cell.model.joint_names());
    let camera_frame = cell.model.frame(&config.cell.camera_frame)?;
    let images = node.subscription::<Image>(topics::IMAGE, &topics::qos(topics::IMAGE))?;
    let infos =
        node.subscription::<CameraInfo>(topics::CAMERA_INFO, &topics::qos(topics::CAMERA_INFO))?;
    let joints =
        node.subscription::<JointState>(topics::JOINT_STATES, &topics::qos(topics::JOINT_STATES))?;
    let edges = node.publisher::<EdgeObservation>(topics::EDGE, &topics::qos(topics::EDGE))?;

    let mut extractor = EdgeExtractor::new(config.edge.clone())?;
    let mut camera: Option<(CameraInfo, CameraModel)> = None;
    let history_len = ((config.joint_history / 0.004).ceil() as usize).max(16);
    let mut history = JointStateHistory::new(history_len, 0.0)?;
    // Images waiting for the joint state after their exposure (at most a few fields).
    let mut waiting: VecDeque<(Image, Instant)> = VecDeque::new();
    let mut n = Counters::default();
    let mut latency = Window::new(1000);
    let mut trace = Trace::from_env("edge_extractor");
    let mut last_image: Option<Instant> = None;

    futures::executor::block_on(async {
        let mut image_stream = Box::pin(images.async_stream());
        let mut info_stream = Box::pin(infos.async_stream());
        let mut joint_stream = Box::pin(joints.async_stream());
        let mut tick = StreamExt::fuse(async_io::Timer::interval(Duration::from_millis(100)));
        while node.running() {
            select! {
                r = image_stream.next() => {
                    if let Some(Ok((img, _))) = r {
                        trace.event("image", img.header.stamp.to_nanos(), 0);
                        n.images += 1;
                        last_image = Some(Instant::now());
                        waiting.push_back((img, Instant::now()));
                    }
                }
                r = info_stream.next() => {
                    if let Some(Ok((info, _))) = r {
                        if camera.as_ref().is_none_or(|(old, _)| old.k != info.k || old.d != info.d
                            || old.width != info.width || old.height != info.height)
                        {
                            match intrinsics(&info).map_err(|e| e.to_string()).and_then(|c| {
                                CameraModel::new(c).map_err(|e| e.to_string())
                            }) {
                                Ok(model) => camera = Some((info, model)),
                                Err(e) => {
                                    n.bad_camera_info += 1;
                                    n.last_reason = format!("camera_info refused: {e}");
                                }
                            }
                        }
                    }
                }
                r = joint_stream.next() => {
                    if let Some(Ok((msg, _))) = r {
                        match order.joint_state(&msg) {
                            Ok((q, _)) => {
                                let t = seconds(&msg.header.stamp);
                                if history.newest().is_none_or(|newest| t > newest) {
                                    let _ = history.push(t, q.into());
                                }
                            }
                            Err(e) => {
                                n.bad_joint_states += 1;
                                n.last_reason = format!("dropped a joint state: {e}");
                            }
                        }
                    }
                }
                _ = tick.next() => {
                    node.poll_clock();
                    if let Some(c) = node.poll_config() {
                        match EdgeExtractor::new(c.edge.clone()) {
                            Ok(e) => {
                                extractor = e;
                                config = c;
                            }
                            Err(e) => node.warn(&format!("edge parameters not applied: {e}")),
                        }
                    }
                }
            }
            // Extract every waiting image whose pose is known now.
            while let Some((img, arrived)) = waiting.front() {
                let exposure = seconds(&img.header.stamp);
                let pose_result = camera_pose_at(&cell.model, camera_frame, &history, exposure);
                // The joint state after the exposure, or the first camera_info (published
                // with the image, on its own topic), may still be on its way (a reliable
                // repair takes a heartbeat, ~100 ms in RustDDS); wait for them up to 250 ms
                // and never hold more than twelve images: an image given up on is still
                // published, as an invalid observation that says why.
                let pose_pending = matches!(
                    pose_result,
                    Err(JointHistoryError::InFuture { .. } | JointHistoryError::Empty)
                );
                if (pose_pending || camera.is_none())
                    && arrived.elapsed() < Duration::from_millis(250)
                    && waiting.len() <= 12
                {
                    break;
                }
                let (img, arrived) = waiting.pop_front().expect("front exists");
                let mut obs = EdgeObservation {
                    header: Header {
                        stamp: img.header.stamp,
                        frame_id: img.header.frame_id.clone(),
                    },
                    ..Default::default()
                };
                let outcome = match (&camera, pose_result) {
                    (None, _) => Err("no camera_info received yet".to_string()),
                    (_, Err(e)) => Err(format!("no camera pose at the exposure: {e}")),
                    (Some((_, model)), Ok(camera_pose)) => {
                        obs.camera_pose = pose(&camera_pose);
                        extractor
                            .extract(&image_view(&img), model, &camera_pose, config.plane_z)
                            .map_err(|e| e.to_string())
                            .map(|points| {
                                obs.points = points
                                    .iter()
                                    .map(|p| Point {
                                        x: p.point.x,
                                        y: p.point.y,
                                        z: p.point.z,
                                    })
                                    .collect();
                                obs.pixel_u = points.iter().map(|p| p.u as f32).collect();
                                obs.pixel_v = points.iter().map(|p| p.v as f32).collect();
                            })
                    }
                };
                match outcome {
                    Ok(()) => {
                        obs.valid = true;
                        n.valid += 1;
                    }
                    Err(reason) => {
                        n.invalid += 1;
                        n.last_reason.clone_from(&reason);
                        obs.reason = reason;
                    }
                }
                let _ = edges.publish(obs);
                latency.push(arrived.elapsed().as_secs_f64());
            }
            if node.report_due() {
                let silent = last_image.map(|t| t.elapsed());
                let health = Health::cascade(
                    [
                        silent.filter(|d| *d > INPUT_TIMEOUT).map(|d| {
                            Health::error(format!(
                                "images stopped {:.1} s ago: no edge to publish",
                                d.as_secs_f64()
                            ))
                        }),
                        camera
                            .is_none()
                            .then(|| Health::warn("waiting for camera_info")),
                        (!n.last_reason.is_empty()).then(|| Health::warn(n.last_reason.clone())),
                    ],
                    Health::ok("extracting"),
                );
                n.last_reason.clear();
                node.report(
                    &health,
                    &EdgeExtractorDiagnostics {
                        counters: ExtractorCounters {
                            images: n.images,
                            observations_valid: n.valid,
                            observations_invalid: n.invalid,
                            camera_info_refused: n.bad_camera_info,
                            joint_states_dropped: n.bad_joint_states,
                        },
                        arrival_to_publish_p50_p99_max_us: latency.percentiles(),
                    },
                );
            }
        }
    });
    drop((images, infos, joints, edges));
    node.shutdown()
}
