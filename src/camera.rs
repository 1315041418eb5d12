//! Pinhole camera with plumb_bob distortion, parameterised as sensor_msgs/CameraInfo; pixels
//! and rays in the optical frame (z forward, x right, y down), points in metres.
//!
//! The camera pose at an exposure is `T_c = T_a(q(t_exposure)) * aT_c` (eqs. 2 and 3 of the
//! paper): the flange pose from the joint angles interpolated at the exposure instant
//! ([`crate::joint_history::JointStateHistory`]) times the hand-eye transform of the URDF. The
//! kinematics compose both as the forward kinematics to `camera_optical_frame`; this module
//! takes the resulting `T_base_camera_optical` as an [`Isometry3`].
//!
//! # Default intrinsics and the visible path
//! The paper's camera sees about 25 control cycles of edge from 600 mm. Here the path runs
//! along base `y` at 0.7 m/s with `T0` = 12 ms, 8.4 mm per cycle, and the prediction must
//! reach 25 cycles (0.21 m) in both directions of the back-and-forth motion. The long image
//! side (`u`, 640 px) lies along the path. With the nominal mount ([`nominal_camera_pose`]) the
//! tool point is 0.603 m from the optical centre on the optical axis, so with `fx` = 760 px the
//! visible path is `±0.603 * 319.5 / 760 = ±0.254 m`, about ±30 cycles: 25 cycles plus 20 %
//! margin for the camera's motion between exposures (20 ms) and pose perturbations. Across
//! the path (`v`, 480 px, `fy` = 760) the ground footprint runs from about 0.18 m behind the
//! tool to 0.20 m ahead of it in `x`, and one pixel is about 0.8 mm on the table.

use nalgebra::{Isometry3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Largest image side accepted [px].
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// What is wrong with a camera calibration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// The image width or height is 0 or above [`MAX_IMAGE_SIDE`].
    #[error("image size {width} x {height} px is outside 1..={max} per side")]
    ImageSize {
        /// Image width [px].
        width: u32,
        /// Image height [px].
        height: u32,
        /// Largest side accepted ([`MAX_IMAGE_SIDE`]) [px].
        max: u32,
    },
    /// The camera matrix is not `[fx, s, cx; 0, fy, cy; 0, 0, 1]` with finite entries and `fx`,
    /// `fy` above 0.
    #[error("K must be [fx, s, cx, 0, fy, cy, 0, 0, 1] with fx, fy > 0 and all finite; got {k:?}")]
    BadK {
        /// The camera matrix as given, row-major [px].
        k: [f64; 9],
    },
    /// The distortion model is neither `plumb_bob` nor empty.
    #[error(
        "distortion model {model:?} is not supported (plumb_bob, or empty with no coefficients)"
    )]
    UnsupportedDistortion {
        /// The distortion model as given.
        model: String,
    },
    /// The number of distortion coefficients does not fit the model.
    #[error("distortion model {model:?} takes {expected} coefficients, got {len}")]
    DistortionLength {
        /// The distortion model.
        model: String,
        /// Number of coefficients given.
        len: usize,
        /// Numbers of coefficients the model takes.
        expected: &'static str,
    },
    /// A distortion coefficient is NaN or infinite.
    #[error("distortion coefficient D[{index}] = {value} is not finite")]
    DistortionNotFinite {
        /// Index of the coefficient in `D`.
        index: usize,
        /// The non-finite value.
        value: f64,
    },
    /// The rectification or projection matrix has a NaN or infinite entry.
    #[error("{matrix} has a non-finite entry at index {index}")]
    NotFinite {
        /// Which matrix: `R` or `P`.
        matrix: &'static str,
        /// Row-major index of the entry.
        index: usize,
    },
}

/// Calibration as sensor_msgs/CameraInfo carries it (row-major matrices).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CameraIntrinsics {
    /// Image width [px].
    pub width: u32,
    /// Image height [px].
    pub height: u32,
    /// `"plumb_bob"` (D = k1 k2 t1 t2 k3), or `""` with empty D for none.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Camera matrix `[fx, s, cx; 0, fy, cy; 0, 0, 1]` [px].
    pub k: [f64; 9],
    /// Rectification rotation (identity for a monocular camera).
    pub r: [f64; 9],
    /// Projection of the rectified image `[fx', 0, cx', Tx; 0, fy', cy', Ty; 0, 0, 1, 0]`;
    /// published for consumers of rectified images, unused for the raw image.
    pub p: [f64; 12],
}

impl Default for CameraIntrinsics {
    /// 640 x 480 mono, `fx = fy = 760` px, centred, no distortion (see the module doc).
    fn default() -> Self {
        let (f, cx, cy) = (760.0, 319.5, 239.5);
        Self {
            width: 640,
            height: 480,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }
}

/// A validated pinhole camera: projection of optical-frame points to raw pixels and back.
///
/// Pixel centres are at integer coordinates (the CameraInfo convention): pixel `(u, v)`
/// covers `[u - 0.5, u + 0.5] x [v - 0.5, v + 0.5]`.
///
/// ```
/// use edge_servo::camera::{CameraIntrinsics, CameraModel};
/// use nalgebra::Point3;
/// let cam = CameraModel::new(CameraIntrinsics::default()).unwrap();
/// let px = cam.project(&Point3::new(0.1, -0.05, 0.76)).unwrap();
/// assert!((px.x - (319.5 + 100.0)).abs() < 1e-9 && (px.y - (239.5 - 50.0)).abs() < 1e-9);
/// let ray = cam.ray(px.x, px.y);
/// assert!((ray * 0.76 - nalgebra::Vector3::new(0.1, -0.05, 0.76)).norm() < 1e-9);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CameraModel {
    intrinsics: CameraIntrinsics,
    fx: f64,
    fy: f64,
    skew: f64,
    cx: f64,
    cy: f64,
    /// k1 k2 t1 t2 k3, all zero for no distortion.
    dist: [f64; 5],
    distorted: bool,
}

impl CameraModel {
    /// Validates a calibration.
    pub fn new(intrinsics: CameraIntrinsics) -> Result<Self, CameraError> {
        let (w, h) = (intrinsics.width, intrinsics.height);
        if w == 0 || h == 0 || w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
            return Err(CameraError::ImageSize {
                width: w,
                height: h,
                max: MAX_IMAGE_SIDE,
            });
        }
        let k = intrinsics.k;
        let k_ok = k.iter().all(|v| v.is_finite())
            && k[0] > 0.0
            && k[4] > 0.0
            && k[3] == 0.0
            && k[6] == 0.0
            && k[7] == 0.0
            && k[8] == 1.0;
        if !k_ok {
            return Err(CameraError::BadK { k });
        }
        for (matrix, values) in [("R", &intrinsics.r[..]), ("P", &intrinsics.p[..])] {
            if let Some(index) = values.iter().position(|v| !v.is_finite()) {
                return Err(CameraError::NotFinite { matrix, index });
            }
        }
        let model = intrinsics.distortion_model.as_str();
        let mut dist = [0.0; 5];
        match (model, intrinsics.d.len()) {
            ("plumb_bob", 5) => dist.copy_from_slice(&intrinsics.d),
            ("plumb_bob", 0) | ("", 0) => {}
            ("plumb_bob", len) => {
                return Err(CameraError::DistortionLength {
                    model: model.into(),
                    len,
                    expected: "5 (k1 k2 t1 t2 k3) or 0",
                })
            }
            ("", len) => {
                return Err(CameraError::DistortionLength {
                    model: model.into(),
                    len,
                    expected: "0",
                })
            }
            _ => {
                return Err(CameraError::UnsupportedDistortion {
                    model: model.into(),
                })
            }
        }
        if let Some(index) = dist.iter().position(|v| !v.is_finite()) {
            return Err(CameraError::DistortionNotFinite {
                index,
                value: dist[index],
            });
        }
        Ok(Self {
            fx: k[0],
            fy: k[4],
            skew: k[1],
            cx: k[2],
            cy: k[5],
            distorted: dist.iter().any(|&v| v != 0.0),
            dist,
            intrinsics,
        })
    }

    /// The calibration, for publishing as CameraInfo.
    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// Image width [px].
    pub fn width(&self) -> u32 {
        self.intrinsics.width
    }

    /// Image height [px].
    pub fn height(&self) -> u32 {
        self.intrinsics.height
    }

    /// Whether any distortion coefficient is non-zero.
    pub fn is_distorted(&self) -> bool {
        self.distorted
    }

    /// Applies plumb_bob distortion to normalised image coordinates `(x/z, y/z)`.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        if !self.distorted {
            return (x, y);
        }
        let [k1, k2, t1, t2, k3] = self.dist;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * t1 * x * y + t2 * (r2 + 2.0 * x * x),
            y * radial + t1 * (r2 + 2.0 * y * y) + 2.0 * t2 * x * y,
        )
    }

    /// Inverts [`Self::distort`] by fixed-point iteration (as OpenCV's `undistortPoints`).
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        if !self.distorted {
            return (xd, yd);
        }
        let [k1, k2, t1, t2, k3] = self.dist;
        let (mut x, mut y) = (xd, yd);
        for _ in 0..30 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let dx = 2.0 * t1 * x * y + t2 * (r2 + 2.0 * x * x);
            let dy = t1 * (r2 + 2.0 * y * y) + 2.0 * t2 * x * y;
            let (nx, ny) = ((xd - dx) / radial, (yd - dy) / radial);
            let change = (nx - x).abs() + (ny - y).abs();
            (x, y) = (nx, ny);
            if change < 1e-14 {
                break;
            }
        }
        (x, y)
    }

    /// Pixel of normalised, distorted image coordinates.
    pub fn normalized_to_pixel(&self, xd: f64, yd: f64) -> Point2<f64> {
        Point2::new(
            self.fx * xd + self.skew * yd + self.cx,
            self.fy * yd + self.cy,
        )
    }

    /// Normalised, distorted image coordinates of a pixel.
    pub fn pixel_to_normalized(&self, u: f64, v: f64) -> (f64, f64) {
        let yd = (v - self.cy) / self.fy;
        ((u - self.cx - self.skew * yd) / self.fx, yd)
    }

    /// Pixel of a point in the optical frame; `None` behind or on the image plane.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 0.0 || !p.coords.iter().all(|v| v.is_finite()) {
            return None;
        }
        let (xd, yd) = self.distort(p.x / p.z, p.y / p.z);
        Some(self.normalized_to_pixel(xd, yd))
    }

    /// Viewing ray of a pixel in the optical frame, scaled to `z = 1`.
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        let (xd, yd) = self.pixel_to_normalized(u, v);
        let (x, y) = self.undistort(xd, yd);
        Vector3::new(x, y, 1.0)
    }

    /// Where the ray of pixel `(u, v)` meets the plane `z = plane_z` of the base frame, for a
    /// camera at `pose` (`T_base_camera_optical`). `None` if the ray runs parallel to or away
    /// from the plane.
    pub fn pixel_to_plane(
        &self,
        pose: &Isometry3<f64>,
        u: f64,
        v: f64,
        plane_z: f64,
    ) -> Option<Point3<f64>> {
        ray_plane(pose, &self.ray(u, v), plane_z)
    }

    /// Pixel where a base-frame point appears for a camera at `pose`.
    pub fn base_to_pixel(&self, pose: &Isometry3<f64>, p: &Point3<f64>) -> Option<Point2<f64>> {
        self.project(&pose.inverse_transform_point(p))
    }
}

/// Intersection of an optical-frame ray from the camera at `pose` with the base plane
/// `z = plane_z`, in front of the camera.
pub(crate) fn ray_plane(
    pose: &Isometry3<f64>,
    ray: &Vector3<f64>,
    plane_z: f64,
) -> Option<Point3<f64>> {
    let d = pose.rotation * ray;
    let o = pose.translation.vector;
    let t = (plane_z - o.z) / d.z;
    (t.is_finite() && t > 0.0).then(|| Point3::from(o + d * t))
}

/// Height of the nominal optical centre above the tool point [m].
pub const NOMINAL_CAMERA_HEIGHT: f64 = 0.595;
/// Nominal offset of the optical centre from the tool point along base `-x` [m].
pub const NOMINAL_CAMERA_BACK: f64 = 0.10;

/// The nominal camera pose `T_base_camera_optical` for a tool point on the table, as the
/// URDF mounts it: 0.595 m above the tool point and 0.10 m towards `-x`, the optical axis
/// tilted about 9.5 deg so that it meets the table at the tool point, image `u` along base
/// `-y`. For tests, benchmarks and simulations without kinematics; the control loop uses the
/// forward kinematics to `camera_optical_frame` instead.
pub fn nominal_camera_pose(tool: &Point3<f64>) -> Isometry3<f64> {
    let tilt = NOMINAL_CAMERA_BACK.atan2(NOMINAL_CAMERA_HEIGHT);
    let (s, c) = tilt.sin_cos();
    let z = Vector3::new(s, 0.0, -c);
    let y = Vector3::new(-c, 0.0, -s);
    let x = y.cross(&z);
    let rot = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::new(
            tool.x - NOMINAL_CAMERA_BACK,
            tool.y,
            tool.z + NOMINAL_CAMERA_HEIGHT,
        ),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// Eqs. (2) and (3): the camera pose `T_c = T_a(q(t)) * aT_c` in the base frame at the exposure
/// instant `exposure` [s], with the joint angles interpolated there from the timestamped joint
/// states and the hand-eye transform `aT_c` of the URDF (the fixed joints from the flange to
/// `camera_frame`).
pub fn camera_pose_at(
    model: &crate::kinematics::ArmModel,
    camera_frame: crate::kinematics::FrameId,
    history: &crate::joint_history::JointStateHistory,
    exposure: f64,
) -> Result<Isometry3<f64>, crate::joint_history::JointHistoryError> {
    let q = history.at(exposure)?;
    Ok(model.fk_to(
        camera_frame,
        &crate::kinematics::JointVector::from_row_slice(&q),
    ))
}

#[cfg(test)]
mod pose_tests {
    use super::*;
    use crate::joint_history::JointStateHistory;
    use crate::kinematics::{ArmModel, JointVector};

    #[test]
    fn the_camera_pose_at_an_exposure_is_the_flange_pose_times_the_hand_eye_transform() {
        let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/urdf/kr6r900sixx.urdf");
        let model = ArmModel::from_urdf_file(urdf, "base_link", "tool0").unwrap();
        let cam = model.frame("camera_optical_frame").unwrap();
        let mut h = JointStateHistory::new(16, 0.004).unwrap();
        let q0 = [0.4, -0.5, 1.3, 0.0, 0.8, 0.4];
        let q1 = [0.5, -0.45, 1.25, 0.1, 0.85, 0.3];
        h.push(1.000, q0).unwrap();
        h.push(1.012, q1).unwrap();
        // An exposure a quarter of the way between the two joint states.
        let pose = camera_pose_at(&model, cam, &h, 1.003).unwrap();
        let q: [f64; 6] = std::array::from_fn(|j| q0[j] + 0.25 * (q1[j] - q0[j]));
        let q = JointVector::from_row_slice(&q);
        let hand_eye =
            model.wrist_offset(model.tip()).unwrap().inverse() * model.wrist_offset(cam).unwrap();
        let want = model.fk(&q) * hand_eye;
        assert!((pose.translation.vector - want.translation.vector).norm() < 1e-12);
        assert!(pose.rotation.angle_to(&want.rotation) < 1e-12);
        assert!(camera_pose_at(&model, cam, &h, 0.5).is_err());
        assert!(camera_pose_at(&model, cam, &h, 1.1).is_err());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    fn cam() -> CameraModel {
        CameraModel::new(CameraIntrinsics::default()).unwrap()
    }

    #[test]
    fn projection_matches_hand_computation() {
        let c = cam();
        // (0.2, 0.1, 1.0): u = 760 * 0.2 + 319.5 = 471.5, v = 760 * 0.1 + 239.5 = 315.5.
        let px = c.project(&Point3::new(0.2, 0.1, 1.0)).unwrap();
        assert_abs_diff_eq!(px.x, 471.5, epsilon = 1e-12);
        assert_abs_diff_eq!(px.y, 315.5, epsilon = 1e-12);
        assert!(c.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(c.project(&Point3::new(0.0, 0.0, 0.0)).is_none());
    }

    #[test]
    fn plumb_bob_matches_hand_computation() {
        let intr = CameraIntrinsics {
            d: vec![-0.2, 0.05, 0.001, -0.002, 0.01],
            k: [800.0, 0.5, 320.0, 0.0, 780.0, 240.0, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        let c = CameraModel::new(intr).unwrap();
        // x = 0.3, y = -0.2: r2 = 0.13, radial = 1 - 0.026 + 0.000845 + 0.00002197
        //   = 0.97486697; dx = 2 * 0.001 * 0.3 * -0.2 - 0.002 * (0.13 + 0.18) = -0.00074,
        // dy = 0.001 * (0.13 + 0.08) + 2 * -0.002 * 0.3 * -0.2 = 0.00045.
        let (xd, yd) = c.distort(0.3, -0.2);
        assert_abs_diff_eq!(xd, 0.3 * 0.974_866_97 - 0.00074, epsilon = 1e-12);
        assert_abs_diff_eq!(yd, -0.2 * 0.974_866_97 + 0.00045, epsilon = 1e-12);
        let px = c.project(&Point3::new(0.6, -0.4, 2.0)).unwrap();
        assert_abs_diff_eq!(px.x, 800.0 * xd + 0.5 * yd + 320.0, epsilon = 1e-9);
        assert_abs_diff_eq!(px.y, 780.0 * yd + 240.0, epsilon = 1e-9);
        let (x, y) = c.undistort(xd, yd);
        assert_abs_diff_eq!(x, 0.3, epsilon = 1e-12);
        assert_abs_diff_eq!(y, -0.2, epsilon = 1e-12);
    }

    #[test]
    fn nominal_pose_looks_at_the_tool_point() {
        let tool = Point3::new(0.65, 0.1, 0.0);
        let pose = nominal_camera_pose(&tool);
        let r = pose.rotation.to_rotation_matrix();
        let (x, y, z) = (r * Vector3::x(), r * Vector3::y(), r * Vector3::z());
        assert_abs_diff_eq!(x, Vector3::new(0.0, -1.0, 0.0), epsilon = 1e-12);
        assert_abs_diff_eq!(y, Vector3::new(-0.986, 0.0, -0.166), epsilon = 1e-3);
        assert_abs_diff_eq!(z, Vector3::new(0.166, 0.0, -0.986), epsilon = 1e-3);
        let c = cam();
        let px = c.base_to_pixel(&pose, &tool).unwrap();
        assert_abs_diff_eq!(px.x, 319.5, epsilon = 1e-9);
        assert_abs_diff_eq!(px.y, 239.5, epsilon = 1e-9);
        let back = c.pixel_to_plane(&pose, 319.5, 239.5, 0.0).unwrap();
        assert_abs_diff_eq!(back, tool, epsilon = 1e-12);
    }

    /// The visible stretch of path through the tool point covers at least 25 control cycles
    /// at 0.7 m/s ahead of the tool in both directions, with margin (module doc).
    #[test]
    fn field_of_view_covers_25_cycles_each_way() {
        let (c, tool) = (cam(), Point3::new(0.65, 0.0, 0.0));
        let pose = nominal_camera_pose(&tool);
        let per_cycle = 0.7 * 0.012;
        let mut ends = [0.0; 2];
        for (end, u) in ends.iter_mut().zip([-0.5, 639.5]) {
            // The image row through the tool point, at the image border.
            let p = c.pixel_to_plane(&pose, u, 239.5, 0.0).unwrap();
            *end = p.y / per_cycle;
        }
        let (ahead_pos, ahead_neg) = (ends[0], -ends[1]);
        assert!(ahead_pos > 29.0 && ahead_pos < 32.0, "{ahead_pos}");
        assert!(ahead_neg > 29.0 && ahead_neg < 32.0, "{ahead_neg}");
        // Across the path the footprint reaches well behind and ahead of the tool in x.
        let near = c.pixel_to_plane(&pose, 319.5, 479.5, 0.0).unwrap();
        let far = c.pixel_to_plane(&pose, 319.5, -0.5, 0.0).unwrap();
        assert!(
            near.x < tool.x - 0.15 && far.x > tool.x + 0.15,
            "{near} {far}"
        );
    }

    #[test]
    fn bad_calibrations_are_refused() {
        let bad = |f: fn(&mut CameraIntrinsics)| {
            let mut i = CameraIntrinsics::default();
            f(&mut i);
            CameraModel::new(i).unwrap_err()
        };
        assert!(matches!(
            bad(|i| i.width = 0),
            CameraError::ImageSize { .. }
        ));
        assert!(matches!(
            bad(|i| i.height = 100_000),
            CameraError::ImageSize { .. }
        ));
        assert!(matches!(bad(|i| i.k[0] = -1.0), CameraError::BadK { .. }));
        assert!(matches!(
            bad(|i| i.k[4] = f64::NAN),
            CameraError::BadK { .. }
        ));
        assert!(matches!(bad(|i| i.k[8] = 2.0), CameraError::BadK { .. }));
        assert!(matches!(
            bad(|i| i.distortion_model = "equidistant".into()),
            CameraError::UnsupportedDistortion { .. }
        ));
        assert!(matches!(
            bad(|i| i.d = vec![0.0; 4]),
            CameraError::DistortionLength { len: 4, .. }
        ));
        assert!(matches!(
            bad(|i| i.d[1] = f64::INFINITY),
            CameraError::DistortionNotFinite { index: 1, .. }
        ));
        assert!(matches!(
            bad(|i| i.p[3] = f64::NAN),
            CameraError::NotFinite {
                matrix: "P",
                index: 3
            }
        ));
        let mut none = CameraIntrinsics {
            distortion_model: String::new(),
            d: vec![],
            ..Default::default()
        };
        assert!(CameraModel::new(none.clone()).is_ok());
        none.d = vec![0.0; 5];
        assert!(CameraModel::new(none).is_err());
    }

    proptest! {
        /// Projection and back-projection onto the plane invert each other, with distortion.
        #[test]
        fn plane_round_trip(
            dx in -0.03..0.03f64, dy in -0.03..0.03f64, dz in -0.03..0.03f64,
            rx in -0.05..0.05f64, ry in -0.05..0.05f64, rz in -0.05..0.05f64,
            u in 0.0..639.0f64, v in 0.0..479.0f64,
            k1 in -0.3..0.1f64, t1 in -0.002..0.002f64,
        ) {
            let c = CameraModel::new(CameraIntrinsics {
                d: vec![k1, 0.02, t1, -0.5 * t1, 0.0],
                ..Default::default()
            }).unwrap();
            let nominal = nominal_camera_pose(&Point3::new(0.65, 0.0, 0.0));
            let pose = Isometry3::new(Vector3::new(dx, dy, dz), Vector3::zeros())
                * nominal
                * Isometry3::rotation(Vector3::new(rx, ry, rz));
            let p = c.pixel_to_plane(&pose, u, v, 0.0).unwrap();
            prop_assert!(p.z.abs() < 1e-12);
            let back = c.base_to_pixel(&pose, &p).unwrap();
            prop_assert!((back.x - u).abs() < 1e-6 && (back.y - v).abs() < 1e-6,
                "{u} {v} -> {back}");
        }
    }
}
