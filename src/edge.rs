//! Edge extraction from one camera image: the first light-to-dark transition along base `+x`,
//! found with sub-pixel accuracy on scan lines across the edge, in pixels and intersected
//! with the work plane `z = plane_z` in the base frame (metres); and the prediction of
//! section 2.3 of the paper, the sensed edge `x` at the reference `y` of future steps.
//!
//! # Method
//! 1. The scan runs along the image axis closest to the projection of base `+x` at the image
//!    centre, from the image border nearest `-x`; the other axis indexes the scan lines (for
//!    the nominal mount: every column, scanned upwards).
//! 2. Table and sheet grey levels come from an Otsu split of a subsampled histogram; a frame
//!    whose two levels differ by less than `min_contrast` has no usable edge.
//! 3. On each line the edge is the first run of `confirm` pixels darker than the midpoint
//!    that follows at least `confirm` lighter ones; isolated dark specks are passed over.
//! 4. Its sub-pixel position is the light area of the transition window: with local table
//!    and sheet levels `L` and `D` just outside the window, the edge lies `sum (I - D)/(L - D)`
//!    pixels after the start of the window. For an area-sampled straight edge this is exact
//!    whatever its angle, and blur and zero-mean noise leave it unbiased.
//! 5. Points that jump off both neighbours while those agree (a 5-line median test) are
//!    dropped; steps of the edge survive it, since a median keeps a step.
//! 6. Each image point's ray meets the work plane at the camera pose of the exposure.
//!
//! No global polynomial is fitted: vertices and steps of the edge stay as they are, for the
//! impedance filter to smooth.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::{ray_plane, CameraModel};
use crate::image::{Encoding, ImageError, ImageView};

/// Why an image gave no edge, or the extractor was set up wrongly.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EdgeError {
    #[error("bad image: {0}")]
    Image(#[from] ImageError),
    #[error("edge parameter {name} = {value} is outside {range}")]
    Param {
        name: &'static str,
        value: f64,
        range: &'static str,
    },
    #[error("image is {width} x {height} px but the camera calibration is for {camera_width} x {camera_height}")]
    SizeMismatch {
        width: u32,
        height: u32,
        camera_width: u32,
        camera_height: u32,
    },
    #[error("camera pose or plane height is not finite")]
    PoseNotFinite,
    #[error("the camera does not look at the work plane z = {plane_z} m")]
    NotFacingPlane { plane_z: f64 },
    #[error("contrast {contrast:.3} between table and sheets is below {min:.3} (fractions of full scale)")]
    LowContrast { contrast: f64, min: f64 },
    #[error("found {found} edge points, fewer than the {min} required")]
    TooFewPoints { found: usize, min: usize },
}

/// Parameters of the extractor (part of the `edge_extractor` node's parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EdgeParams {
    /// Least difference between table and sheet levels [fraction of full scale], (0, 1].
    pub min_contrast: f64,
    /// Consecutive pixels that confirm the light side and the dark side, 1..=8.
    pub confirm: u32,
    /// Longest stretch of the transition window on either side of the threshold [px], 2..=64.
    pub max_window: u32,
    /// Pixels averaged for each local level outside the window, 1..=32.
    pub level_pixels: u32,
    /// Scan every `line_step`-th line, 1..=64.
    pub line_step: u32,
    /// A point further than this from the median of its four neighbours is dropped [px], > 0.
    pub outlier_px: f64,
    /// Fewest points of a valid observation, 2..=100000.
    pub min_points: u32,
}

impl Default for EdgeParams {
    fn default() -> Self {
        Self {
            min_contrast: 0.1,
            confirm: 2,
            max_window: 12,
            level_pixels: 4,
            line_step: 1,
            outlier_px: 4.0,
            min_points: 20,
        }
    }
}

impl EdgeParams {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), EdgeError> {
        let checks: [(&'static str, f64, f64, f64, &'static str); 7] = [
            ("min_contrast", self.min_contrast, 1e-6, 1.0, "(0, 1]"),
            ("confirm", self.confirm.into(), 1.0, 8.0, "1..=8"),
            ("max_window", self.max_window.into(), 2.0, 64.0, "2..=64"),
            (
                "level_pixels",
                self.level_pixels.into(),
                1.0,
                32.0,
                "1..=32",
            ),
            ("line_step", self.line_step.into(), 1.0, 64.0, "1..=64"),
            ("outlier_px", self.outlier_px, 1e-3, 1e6, "(0, 1e6]"),
            ("min_points", self.min_points.into(), 2.0, 1e5, "2..=100000"),
        ];
        for (name, value, lo, hi, range) in checks {
            if !(value >= lo && value <= hi) {
                return Err(EdgeError::Param { name, value, range });
            }
        }
        Ok(())
    }
}

/// One edge point: its image position [px] and where it lies on the work plane (base
/// frame [m]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePoint {
    pub u: f64,
    pub v: f64,
    pub point: Point3<f64>,
}

/// Image grey values the scan reads.
trait Luma: Copy + Into<u32> {
    const FULL_SCALE: f32;
    /// Histogram bin 0..=255.
    fn bin(self) -> usize;
}

impl Luma for u8 {
    const FULL_SCALE: f32 = 255.0;
    fn bin(self) -> usize {
        self as usize
    }
}

impl Luma for u16 {
    const FULL_SCALE: f32 = 65535.0;
    fn bin(self) -> usize {
        (self >> 8) as usize
    }
}

/// How scan lines run through the row-major pixel buffer.
#[derive(Debug, Clone, Copy)]
struct ScanGeometry {
    lines: usize,
    positions: usize,
    origin: isize,
    line_stride: isize,
    pos_stride: isize,
    /// Scan lines are image columns (scan along `v`).
    along_v: bool,
    /// Scan runs towards decreasing pixel coordinate.
    reversed: bool,
}

impl ScanGeometry {
    fn new(width: usize, height: usize, stride: usize, along_v: bool, reversed: bool) -> Self {
        let (lines, positions) = if along_v {
            (width, height)
        } else {
            (height, width)
        };
        let (line_stride, pos_stride) = if along_v {
            (1, stride as isize)
        } else {
            (stride as isize, 1)
        };
        let origin = if reversed {
            (positions as isize - 1) * pos_stride
        } else {
            0
        };
        Self {
            lines,
            positions,
            origin,
            line_stride,
            pos_stride: if reversed { -pos_stride } else { pos_stride },
            along_v,
            reversed,
        }
    }

    fn base(&self, line: usize) -> isize {
        self.origin + line as isize * self.line_stride
    }

    /// Pixel `(u, v)` of a (fractional) scan position on a line.
    fn pixel(&self, line: usize, s: f64) -> (f64, f64) {
        let pos = if self.reversed {
            (self.positions - 1) as f64 - s
        } else {
            s
        };
        if self.along_v {
            (line as f64, pos)
        } else {
            (pos, line as f64)
        }
    }
}

/// A line's sub-pixel edge position before the outlier test.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    line: usize,
    /// Position along the line [px].
    s: f64,
    /// The same position as image `(u, v)` [px].
    pixel: (f64, f64),
    keep: bool,
}

/// Extracts the edge from images; keeps its buffers, so that after the first frame of a size
/// it does not allocate.
///
/// ```
/// use edge_servo::camera::{nominal_camera_pose, CameraIntrinsics, CameraModel};
/// use edge_servo::edge::{EdgeExtractor, EdgeParams};
/// use edge_servo::image::ImageView;
/// use edge_servo::layout::Layout;
/// use edge_servo::render::{RenderParams, Renderer};
/// let camera = CameraModel::new(CameraIntrinsics::default()).unwrap();
/// let layout = Layout::from_sheets(0.0, vec![vec![[0.66, -1.0], [1.0, -1.0], [1.0, 1.0], [0.62, 1.0]]], "x").unwrap();
/// let pose = nominal_camera_pose(&[0.65, 0.0, 0.0].into());
/// let mut img = vec![0u8; 640 * 480];
/// Renderer::new(camera.clone(), RenderParams::default()).unwrap()
///     .render(&layout, &pose, 0, &mut img).unwrap();
/// let mut extractor = EdgeExtractor::new(EdgeParams::default()).unwrap();
/// let points = extractor.extract(&ImageView::mono8(640, 480, &img), &camera, &pose, 0.0).unwrap();
/// assert_eq!(points.len(), 640);
/// for p in points {
///     let x_true = layout.edge().x_at(p.point.y).unwrap();
///     assert!((p.point.x - x_true).abs() < 1e-4);
/// }
/// ```
#[derive(Debug, Clone)]
pub struct EdgeExtractor {
    params: EdgeParams,
    luma: Vec<u16>,
    candidates: Vec<Candidate>,
    points: Vec<EdgePoint>,
}

impl EdgeExtractor {
    /// Validates the parameters.
    pub fn new(params: EdgeParams) -> Result<Self, EdgeError> {
        params.validate()?;
        Ok(Self {
            params,
            luma: Vec::new(),
            candidates: Vec::new(),
            points: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &EdgeParams {
        &self.params
    }

    /// The edge in `image`, taken by `camera` at `pose` (`T_base_camera_optical` at the
    /// exposure), on the plane `z = plane_z`. Points are ordered by increasing base `y`.
    pub fn extract(
        &mut self,
        image: &ImageView,
        camera: &CameraModel,
        pose: &Isometry3<f64>,
        plane_z: f64,
    ) -> Result<&[EdgePoint], EdgeError> {
        let encoding = image.validate()?;
        if (image.width, image.height) != (camera.width(), camera.height()) {
            return Err(EdgeError::SizeMismatch {
                width: image.width,
                height: image.height,
                camera_width: camera.width(),
                camera_height: camera.height(),
            });
        }
        let finite = pose.translation.vector.iter().all(|v| v.is_finite())
            && pose.rotation.coords.iter().all(|v| v.is_finite())
            && plane_z.is_finite();
        if !finite {
            return Err(EdgeError::PoseNotFinite);
        }
        let (w, h) = (image.width as usize, image.height as usize);
        let (along_v, reversed) = scan_direction(camera, pose, plane_z)?;
        let step = image.step as usize;
        let data = image.data;
        if encoding == Encoding::Mono8 {
            let geometry = ScanGeometry::new(w, h, step, along_v, reversed);
            self.scan(data, step, w, h, geometry)?;
        } else {
            self.luma.resize(w * h, 0);
            to_luma(
                encoding,
                image.is_bigendian != 0,
                data,
                step,
                w,
                &mut self.luma,
            );
            let geometry = ScanGeometry::new(w, h, w, along_v, reversed);
            let luma = std::mem::take(&mut self.luma);
            let result = self.scan(&luma, w, w, h, geometry);
            self.luma = luma;
            result?;
        }
        self.reject_outliers();
        self.project(camera, pose, plane_z);
        let min = self.params.min_points as usize;
        if self.points.len() < min {
            return Err(EdgeError::TooFewPoints {
                found: self.points.len(),
                min,
            });
        }
        Ok(&self.points)
    }

    /// Steps 2 to 4 of the method: candidates on every scanned line.
    fn scan<T: Luma>(
        &mut self,
        data: &[T],
        stride: usize,
        w: usize,
        h: usize,
        g: ScanGeometry,
    ) -> Result<(), EdgeError> {
        let (lo, hi) = levels(data, stride, w, h);
        let contrast = (hi - lo) / T::FULL_SCALE;
        if f64::from(contrast) < self.params.min_contrast {
            return Err(EdgeError::LowContrast {
                contrast: contrast.into(),
                min: self.params.min_contrast,
            });
        }
        let threshold = (0.5 * (lo + hi)).ceil() as u32;
        let confirm = self.params.confirm as usize;
        self.candidates.clear();
        self.candidates.reserve(g.lines);
        for line in (0..g.lines).step_by(self.params.line_step as usize) {
            let base = g.base(line);
            let at = |s: usize| data[(base + s as isize * g.pos_stride) as usize].into();
            let Some(first_dark) = first_transition(&at, g.positions, threshold, confirm) else {
                continue;
            };
            if let Some(s) = self.refine(&at, g.positions, first_dark, lo, hi) {
                self.candidates.push(Candidate {
                    line,
                    s,
                    pixel: g.pixel(line, s),
                    keep: true,
                });
            }
        }
        Ok(())
    }

    /// Sub-pixel edge position on a line whose first dark pixel is `p0`.
    fn refine(
        &self,
        at: &impl Fn(usize) -> u32,
        n: usize,
        p0: usize,
        lo: f32,
        hi: f32,
    ) -> Option<f64> {
        let c = hi - lo;
        // A pixel far off both its neighbours the same way is a speck (a defective pixel, a
        // grain of dust): it takes their mean. Monotone transitions are left as they are.
        let at = |i: usize| -> f32 {
            let x = at(i) as f32;
            if i == 0 || i + 1 >= n {
                return x;
            }
            let (a, b) = (at(i - 1) as f32, at(i + 1) as f32);
            if x + 0.5 * c < a.min(b) || x > a.max(b) + 0.5 * c {
                0.5 * (a + b)
            } else {
                x
            }
        };
        let pure_light = hi - 0.2 * c;
        let pure_dark = lo + 0.2 * c;
        let max_window = self.params.max_window as usize;
        let margin = 2;
        let mut a = p0;
        while a > 0 && p0 - a < max_window && at(a - 1) < pure_light {
            a -= 1;
        }
        let mut b = p0;
        while b + 1 < n && b - p0 < max_window && at(b + 1) > pure_dark {
            b += 1;
        }
        let start = a.saturating_sub(margin);
        let end = (b + margin).min(n - 1);
        let k = self.params.level_pixels as usize;
        let mean = |from: usize, to: usize| (from..to).map(at).sum::<f32>() / (to - from) as f32;
        let mut light = if start >= 1 {
            mean(start.saturating_sub(k), start)
        } else {
            hi
        };
        let mut dark = if end + 1 < n {
            mean(end + 1, (end + 1 + k).min(n))
        } else {
            lo
        };
        if (light - hi).abs() > 0.25 * c {
            light = hi;
        }
        if (dark - lo).abs() > 0.25 * c {
            dark = lo;
        }
        let local = light - dark;
        if local < 0.5 * c {
            return None;
        }
        let light_area: f32 = (start..=end).map(|i| (at(i) - dark) / local).sum();
        let s = start as f64 - 0.5 + f64::from(light_area);
        Some(s.clamp(start as f64 - 0.5, end as f64 + 0.5))
    }

    /// Step 5: drops points far from the median of their four neighbouring lines.
    fn reject_outliers(&mut self) {
        let step = self.params.line_step as usize;
        let limit = self.params.outlier_px;
        let c = &mut self.candidates;
        let n = c.len();
        for i in 0..n {
            let neighbour = |j: isize| -> Option<f64> {
                let j = i as isize + j;
                if j < 0 || j as usize >= n {
                    return None;
                }
                let cj = &c[j as usize];
                let expected = c[i].line as isize + (j - i as isize) * step as isize;
                (cj.line as isize == expected).then_some(cj.s)
            };
            let far = |m: f64| (c[i].s - m).abs() > limit;
            let keep = match [neighbour(-2), neighbour(-1), neighbour(1), neighbour(2)] {
                [Some(a), Some(b), Some(d), Some(e)] => {
                    let mut w = [a, b, c[i].s, d, e];
                    w.sort_by(f64::total_cmp);
                    !far(w[2])
                }
                [_, Some(b), Some(d), _] => !(far(b) && far(d) && (b - d).abs() <= limit),
                _ => true,
            };
            c[i].keep = keep;
        }
        c.retain(|p| p.keep);
    }

    /// Step 6 and ordering by increasing `y`.
    fn project(&mut self, camera: &CameraModel, pose: &Isometry3<f64>, plane_z: f64) {
        self.points.clear();
        self.points.reserve(self.candidates.len());
        for c in &self.candidates {
            let (u, v) = c.pixel;
            if let Some(point) = camera.pixel_to_plane(pose, u, v, plane_z) {
                self.points.push(EdgePoint { u, v, point });
            }
        }
        if let (Some(first), Some(last)) = (self.points.first(), self.points.last()) {
            if first.point.y > last.point.y {
                self.points.reverse();
            }
        }
        let mut last_y = f64::NEG_INFINITY;
        self.points.retain(|p| {
            let ok = p.point.y > last_y;
            if ok {
                last_y = p.point.y;
            }
            ok
        });
    }
}

/// Step 1: which image axis to scan and in which sense, from the projection of base `+x` at
/// the point the image centre sees.
fn scan_direction(
    camera: &CameraModel,
    pose: &Isometry3<f64>,
    plane_z: f64,
) -> Result<(bool, bool), EdgeError> {
    let (cu, cv) = (
        0.5 * (f64::from(camera.width()) - 1.0),
        0.5 * (f64::from(camera.height()) - 1.0),
    );
    let not_facing = EdgeError::NotFacingPlane { plane_z };
    let centre = ray_plane(pose, &camera.ray(cu, cv), plane_z).ok_or(not_facing.clone())?;
    // A step along +x small against the view, so it projects in front of the camera.
    let depth = (centre - Point3::from(pose.translation.vector)).norm();
    let ahead = centre + Vector3::x() * (0.01 * depth);
    let (p0, p1) = (
        camera.base_to_pixel(pose, &centre),
        camera.base_to_pixel(pose, &ahead),
    );
    let (Some(p0), Some(p1)) = (p0, p1) else {
        return Err(not_facing);
    };
    let d = p1 - p0;
    if !(d.x.is_finite() && d.y.is_finite()) || d.x == 0.0 && d.y == 0.0 {
        return Err(not_facing);
    }
    Ok(if d.y.abs() >= d.x.abs() {
        (true, d.y < 0.0)
    } else {
        (false, d.x < 0.0)
    })
}

/// Step 2: table (high) and sheet (low) grey levels from an Otsu split of every fourth pixel
/// of every fourth row.
fn levels<T: Luma>(data: &[T], stride: usize, w: usize, h: usize) -> (f32, f32) {
    let mut hist = [0u32; 256];
    for row in (0..h).step_by(4) {
        let line = &data[row * stride..row * stride + w];
        for &p in line.iter().step_by(4) {
            hist[p.bin()] += 1;
        }
    }
    let total: f64 = hist.iter().map(|&c| f64::from(c)).sum();
    let sum_all: f64 = hist
        .iter()
        .enumerate()
        .map(|(i, &c)| i as f64 * f64::from(c))
        .sum();
    let (mut w0, mut sum0) = (0.0, 0.0);
    let (mut best, mut split) = (-1.0, (0.0, 0.0));
    for (i, &c) in hist.iter().enumerate().take(255) {
        w0 += f64::from(c);
        sum0 += i as f64 * f64::from(c);
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum_all - sum0) / w1);
        let between = w0 * w1 * (m1 - m0) * (m1 - m0);
        if between > best {
            best = between;
            split = (m0, m1);
        }
    }
    // Mean bin back to grey levels of T: bin i holds the values i * scale ..= i * scale + scale - 1.
    let scale = f64::from(T::FULL_SCALE + 1.0) / 256.0;
    let to_level = |m: f64| (m * scale + 0.5 * (scale - 1.0)) as f32;
    if best < 0.0 {
        // A single grey level: no contrast.
        let m = sum_all / total.max(1.0);
        return (to_level(m), to_level(m));
    }
    (to_level(split.0), to_level(split.1))
}

/// Step 3: index of the first of `confirm` dark pixels following `confirm` light ones.
fn first_transition(
    at: &impl Fn(usize) -> u32,
    n: usize,
    threshold: u32,
    confirm: usize,
) -> Option<usize> {
    let (mut light, mut dark) = (0usize, 0usize);
    for s in 0..n {
        if at(s) >= threshold {
            light += 1;
            dark = 0;
        } else if light >= confirm {
            dark += 1;
            if dark == confirm {
                return Some(s + 1 - confirm);
            }
        } else {
            light = 0;
        }
    }
    None
}

/// Grey values of a colour or 16-bit image, full scale 65535 (Rec. 601 luma for colour).
fn to_luma(
    encoding: Encoding,
    big_endian: bool,
    data: &[u8],
    step: usize,
    w: usize,
    out: &mut [u16],
) {
    let bpp = encoding.bytes_per_pixel() as usize;
    for (row, dst) in out.chunks_exact_mut(w).enumerate() {
        let src = &data[row * step..row * step + w * bpp];
        let px = src.chunks_exact(bpp);
        match encoding {
            Encoding::Mono8 => dst
                .iter_mut()
                .zip(src)
                .for_each(|(d, &s)| *d = u16::from(s) * 257),
            Encoding::Mono16 => dst.iter_mut().zip(px).for_each(|(d, p)| {
                *d = if big_endian {
                    u16::from_be_bytes([p[0], p[1]])
                } else {
                    u16::from_le_bytes([p[0], p[1]])
                }
            }),
            Encoding::Rgb8 | Encoding::Rgba8 => dst
                .iter_mut()
                .zip(px)
                .for_each(|(d, p)| *d = luma601(p[0], p[1], p[2])),
            Encoding::Bgr8 | Encoding::Bgra8 => dst
                .iter_mut()
                .zip(px)
                .for_each(|(d, p)| *d = luma601(p[2], p[1], p[0])),
        }
    }
}

fn luma601(r: u8, g: u8, b: u8) -> u16 {
    // 0.299 R + 0.587 G + 0.114 B, weights summing to 257 so that white is 65535.
    (77 * u32::from(r) + 151 * u32::from(g) + 29 * u32::from(b)) as u16
}

/// How sensed points turn into predicted edge positions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictionParams {
    /// Neighbouring points further apart in `y` than this leave the stretch between them
    /// unseen [m], > 0.
    pub max_gap: f64,
    /// Neighbours further apart in `x` than this are two sides of a step: between them the
    /// nearer one holds, with no ramp [m], > 0.
    pub step_jump: f64,
}

impl Default for PredictionParams {
    fn default() -> Self {
        Self {
            max_gap: 0.004,
            step_jump: 0.002,
        }
    }
}

impl PredictionParams {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), EdgeError> {
        for (name, value) in [("max_gap", self.max_gap), ("step_jump", self.step_jump)] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(EdgeError::Param {
                    name,
                    value,
                    range: "(0, inf) m",
                });
            }
        }
        Ok(())
    }
}

/// Section 2.3: from the points of one image (ordered by increasing `y`, as
/// [`EdgeExtractor::extract`] gives them), the sensed edge `x` [m] at each reference `y` of
/// the steps `k + i`, `i = 0..=n_i`. `None` marks a step the camera did not see: outside the
/// sensed range, or in a gap wider than `max_gap`. Between two points the edge is linear,
/// except across a jump of more than `step_jump`, which stays a step. `out` is cleared and
/// refilled, so reusing it does not allocate.
///
/// ```
/// use edge_servo::edge::{predict_edge_x, EdgePoint, PredictionParams};
/// let pt = |x: f64, y: f64| EdgePoint { u: 0.0, v: 0.0, point: [x, y, 0.0].into() };
/// let points = [pt(0.60, 0.000), pt(0.60, 0.001), pt(0.65, 0.002), pt(0.65, 0.003), pt(0.66, 0.010)];
/// let mut out = Vec::new();
/// predict_edge_x(&points, &[0.0005, 0.0014, 0.0016, 0.005, 0.02], &PredictionParams::default(), &mut out);
/// assert_eq!(out, [Some(0.60), Some(0.60), Some(0.65), None, None]);
/// ```
pub fn predict_edge_x(
    points: &[EdgePoint],
    reference_y: &[f64],
    params: &PredictionParams,
    out: &mut Vec<Option<f64>>,
) {
    out.clear();
    out.extend(reference_y.iter().map(|&y| {
        let i = points.partition_point(|p| p.point.y < y);
        let b = points.get(i)?;
        if b.point.y == y {
            return Some(b.point.x);
        }
        let a = points.get(i.checked_sub(1)?)?;
        let (pa, pb) = (a.point, b.point);
        if pb.y - pa.y > params.max_gap {
            return None;
        }
        if (pb.x - pa.x).abs() > params.step_jump {
            return Some(if y - pa.y <= pb.y - y { pa.x } else { pb.x });
        }
        Some(pa.x + (y - pa.y) / (pb.y - pa.y) * (pb.x - pa.x))
    }));
}
