//! `sim_camera` without the middleware: the simulated camera on the flange. Every field period
//! it exposes at a multiple of the period, waits for the joint state after the exposure,
//! renders the layout from the camera pose at the exposure (FK of the interpolated joint states
//! and the URDF's hand-eye transform) and hands out the image to publish after the readout
//! latency. Times are the cell's [s]; it reads no clock. The camera model and the renderer are
//! [`crate::camera`] and [`crate::render`].

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::diagnostics::{Health, Percentiles};
use crate::camera::{camera_pose_at, CameraError, CameraModel};
use crate::cell::CellConfig;
use crate::config::{resolve, SimCameraConfig};
use crate::joint_history::{JointHistoryError, JointStateHistory};
use crate::kinematics::{ArmModel, FrameId, JointVector, KinematicsError};
use crate::layout::{Layout, LayoutError};
use crate::render::{RenderError, Renderer};

/// What the simulated camera reports once a second (counts since it started).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SimCameraDiagnostics {
    /// Images published.
    pub images: u64,
    /// Fields not exposed: the camera fell behind, no pose at the exposure, or no joint states.
    pub fields_skipped: u64,
    /// Malformed joint states, dropped.
    pub joint_states_dropped: u64,
    /// Rendering one image.
    pub render_p50_p99_max_us: Percentiles,
}

/// Why the camera could not be set up, or an image not rendered.
#[derive(Debug, thiserror::Error)]
pub enum SimCameraError {
    /// The camera calibration is invalid.
    #[error("camera: {0}")]
    Camera(#[from] CameraError),
    /// The camera frame is not a frame of the robot model.
    #[error("camera frame: {0}")]
    Frame(#[from] KinematicsError),
    /// The layout file cannot be loaded.
    #[error("layout {path}: {source}")]
    Layout {
        /// The layout file, resolved in the share directory.
        path: String,
        /// Why it cannot be loaded.
        source: LayoutError,
    },
    /// A render parameter is invalid, or rendering an image failed.
    #[error("renderer: {0}")]
    Render(#[from] RenderError),
    /// The joint state history cannot be made.
    #[error("joint history: {0}")]
    History(#[from] JointHistoryError),
}

/// One field to publish: exposed at `exposure` [s], due at `publish_at` (after the readout
/// latency); its mono8 pixels (step = width) are [`SimCamera::pixels`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Field {
    /// Exposure time, the image's stamp [s].
    pub exposure: f64,
    /// When to publish it: the exposure plus the readout latency [s].
    pub publish_at: f64,
}

/// The simulated camera.
pub struct SimCamera {
    model: ArmModel,
    camera_frame: FrameId,
    camera: CameraModel,
    layout: Layout,
    renderer: Renderer,
    history: JointStateHistory,
    period: f64,
    latency: f64,
    pixels: Vec<u8>,
    next_exposure: Option<f64>,
    counters: SimCameraDiagnostics,
    last_problem: String,
    /// Joint states had come, then stopped: the camera cannot expose (an ERROR).
    starved: bool,
}

impl SimCamera {
    /// The camera of `config` on the cell's robot; the layout file is resolved in `share`.
    pub fn new(
        config: &SimCameraConfig,
        cell: &CellConfig,
        share: &Path,
    ) -> Result<Self, SimCameraError> {
        let camera = CameraModel::new(config.camera.clone())?;
        let path = resolve(share, &config.layout);
        let layout = Layout::load(&path).map_err(|source| SimCameraError::Layout {
            path: path.display().to_string(),
            source,
        })?;
        let pixels = vec![0u8; (camera.width() * camera.height()) as usize];
        Ok(SimCamera {
            model: cell.model.clone(),
            camera_frame: cell.model.frame(&config.cell.camera_frame)?,
            renderer: Renderer::new(camera.clone(), config.render.clone())?,
            camera,
            layout,
            history: JointStateHistory::new(256, 0.0)?,
            period: config.period,
            latency: config.latency,
            pixels,
            next_exposure: None,
            counters: SimCameraDiagnostics::default(),
            last_problem: String::new(),
            starved: false,
        })
    }

    /// The camera model (calibration) the images are rendered with.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The pixels of the last field rendered (mono8, step = width).
    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }

    /// A joint state stamped `stamp` [s] with the angles `q`, or why it could not be read
    /// (dropped and counted). Older than the newest, it is ignored.
    pub fn on_joint_state(&mut self, stamp: f64, q: Result<JointVector, String>) {
        match q {
            Ok(q) => {
                if self.history.newest().is_none_or(|n| stamp > n) {
                    let _ = self.history.push(stamp, q.into());
                }
            }
            Err(e) => {
                self.counters.joint_states_dropped += 1;
                self.last_problem = format!("dropped a joint state: {e}");
            }
        }
    }

    /// At `now` [s]: the next field, rendered into [`Self::pixels`], once the joint state after
    /// its exposure is here. Fields the camera fell behind on (more than one: this process
    /// stalled) are skipped, as a camera's are gone; without joint states for 100 ms the fields
    /// up to now are skipped. Errors only when rendering itself fails.
    pub fn poll(&mut self, now: f64) -> Result<Option<Field>, SimCameraError> {
        let period = self.period;
        let mut exposure = *self
            .next_exposure
            .get_or_insert_with(|| (now / period).ceil() * period);
        if let Some(newest) = self.history.newest() {
            let behind = ((newest - exposure) / period).floor() - 1.0;
            if behind >= 1.0 {
                self.counters.fields_skipped += behind as u64;
                exposure += behind * period;
                self.next_exposure = Some(exposure);
                self.last_problem = format!("{behind} fields skipped: the camera fell behind");
            }
        }
        if self.history.newest().is_some_and(|t| t >= exposure) {
            self.next_exposure = Some(exposure + period);
            return match camera_pose_at(&self.model, self.camera_frame, &self.history, exposure) {
                Ok(pose) => {
                    let frame = (exposure / period).round() as u64;
                    self.renderer
                        .render(&self.layout, &pose, frame, &mut self.pixels)?;
                    self.counters.images += 1;
                    Ok(Some(Field {
                        exposure,
                        publish_at: exposure + self.latency,
                    }))
                }
                Err(e) => {
                    self.counters.fields_skipped += 1;
                    self.last_problem = format!("no pose at the exposure {exposure:.3} s: {e}");
                    Ok(None)
                }
            };
        }
        if now > exposure + 0.1 {
            // Counted once joint states came: before the first one the camera is waiting, not
            // skipping.
            let next = (now / period).ceil() * period;
            if self.history.newest().is_some() {
                self.counters.fields_skipped +=
                    (((next - exposure) / period).round() as u64).max(1);
            }
            self.last_problem = "no joint states: not exposing".into();
            self.starved = self.history.newest().is_some();
            self.next_exposure = Some(next);
        }
        Ok(None)
    }

    /// The report: an ERROR when joint states stopped, a WARN for a problem since the last
    /// report (reported once), else OK. `render` is the time to render one field.
    pub fn diagnostics(&mut self, render: Percentiles) -> (Health, SimCameraDiagnostics) {
        let problem = std::mem::take(&mut self.last_problem);
        let health = Health::cascade(
            [
                self.starved.then(|| Health::error(problem.clone())),
                (!problem.is_empty()).then(|| Health::warn(problem.clone())),
            ],
            Health::ok("streaming"),
        );
        self.starved = false;
        let report = SimCameraDiagnostics {
            render_p50_p99_max_us: render,
            ..self.counters.clone()
        };
        (health, report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nodes::diagnostics::Level;

    fn camera() -> (SimCamera, JointVector) {
        let (config, cell): (SimCameraConfig, _) = crate::nodes::shipped("sim_camera");
        let share = crate::cell::source_share_dir();
        (SimCamera::new(&config, &cell, &share).unwrap(), cell.start)
    }

    #[test]
    fn a_field_is_rendered_once_the_joint_state_after_its_exposure_is_here() {
        let (mut c, q) = camera();
        c.on_joint_state(0.996, Ok(q));
        assert_eq!(c.poll(0.997).unwrap(), None, "exposure 1.0 not reached");
        c.on_joint_state(1.008, Ok(q));
        let f = c.poll(1.009).unwrap().unwrap();
        assert!((f.exposure - 1.0).abs() < 1e-12);
        assert!((f.publish_at - 1.004).abs() < 1e-12, "{f:?}");
        // The sheet's edge is in the picture: dark and light pixels.
        let (lo, hi) = c
            .pixels()
            .iter()
            .fold((255, 0), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        assert!(hi - lo > 60, "{lo} .. {hi}");
        assert_eq!(c.poll(1.01).unwrap(), None, "the next field is at 1.02");
        let (h, d) = c.diagnostics(Percentiles(None));
        assert_eq!((h.level, d.images, d.fields_skipped), (Level::Ok, 1, 0));
    }

    #[test]
    fn a_camera_behind_skips_fields_and_no_joint_states_is_an_error() {
        let (mut c, q) = camera();
        c.on_joint_state(0.996, Ok(q));
        assert_eq!(c.poll(0.997).unwrap(), None);
        c.on_joint_state(1.008, Ok(q));
        c.poll(1.009).unwrap().unwrap();
        // This process stalled: joint states up to 1.1 s wait; the newest field they cover.
        for k in 1..=8 {
            c.on_joint_state(1.008 + 0.012 * k as f64, Ok(q));
        }
        let f = c.poll(1.11).unwrap().unwrap();
        assert!((f.exposure - 1.08).abs() < 1e-9, "{f:?}");
        let (h, d) = c.diagnostics(Percentiles(None));
        assert_eq!(d.fields_skipped, 3);
        assert_eq!(h.level, Level::Warn);
        assert!(h.message.contains("fields skipped"), "{h:?}");
        // A malformed joint state, then none for 100 ms.
        c.on_joint_state(1.11, Err("5 positions".into()));
        let last = c.poll(1.3).unwrap().unwrap();
        assert!((last.exposure - 1.1).abs() < 1e-9, "{last:?}");
        assert_eq!(c.poll(1.3).unwrap(), None);
        let (h, d) = c.diagnostics(Percentiles(None));
        assert_eq!(d.joint_states_dropped, 1);
        assert_eq!(
            (h.level, h.message.as_str()),
            (Level::Error, "no joint states: not exposing")
        );
    }
}
