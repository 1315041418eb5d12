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
//!    When the lines are image columns, all of them are scanned at once, row by row, so the
//!    image is read in memory order.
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
    /// The image message is malformed or has an unsupported encoding.
    #[error("bad image: {0}")]
    Image(#[from] ImageError),
    /// An extractor or prediction parameter is outside its allowed range.
    #[error("edge parameter {name} = {value} is outside {range}")]
    Param {
        /// Parameter name.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// Allowed range, as text.
        range: &'static str,
    },
    /// The image size differs from the size the camera calibration is for.
    #[error("image is {width} x {height} px but the camera calibration is for {camera_width} x {camera_height}")]
    SizeMismatch {
        /// Image width [px].
        width: u32,
        /// Image height [px].
        height: u32,
        /// Image width of the calibration [px].
        camera_width: u32,
        /// Image height of the calibration [px].
        camera_height: u32,
    },
    /// The camera pose or `plane_z` holds a NaN or infinite value.
    #[error("camera pose or plane height is not finite")]
    PoseNotFinite,
    /// The ray of the image centre misses the work plane, or base `+x` does not project to a
    /// usable image direction there, so the scan direction is undefined.
    #[error("the camera does not look at the work plane z = {plane_z} m")]
    NotFacingPlane {
        /// Height of the work plane in the base frame [m].
        plane_z: f64,
    },
    /// Table and sheet grey levels differ by less than `min_contrast`: no usable edge.
    #[error("contrast {contrast:.3} between table and sheets is below {min:.3} (fractions of full scale)")]
    LowContrast {
        /// Difference of the two levels found [fraction of full scale].
        contrast: f64,
        /// The `min_contrast` parameter [fraction of full scale].
        min: f64,
    },
    /// Fewer edge points than `min_points` survived the outlier test and the projection.
    #[error("found {found} edge points, fewer than the {min} required")]
    TooFewPoints {
        /// Points found.
        found: usize,
        /// The `min_points` parameter.
        min: usize,
    },
}

/// Parameters of the extractor (part of the `edge_extractor` node's parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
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
    /// Image column, pixel centres at integers [px].
    pub u: f64,
    /// Image row, pixel centres at integers [px].
    pub v: f64,
    /// Intersection of the pixel's ray with the work plane, base frame [m].
    pub point: Point3<f64>,
}

/// Image grey values the scan reads.
trait Luma: Copy + Ord + Into<u32> {
    const FULL_SCALE: f32;
    /// Histogram bin 0..=255.
    fn bin(self) -> usize;
    /// The grey value `t`, if there is one.
    fn from_threshold(t: u32) -> Option<Self>;
}

impl Luma for u8 {
    const FULL_SCALE: f32 = 255.0;
    fn bin(self) -> usize {
        self as usize
    }
    fn from_threshold(t: u32) -> Option<Self> {
        t.try_into().ok()
    }
}

impl Luma for u16 {
    const FULL_SCALE: f32 = 65535.0;
    fn bin(self) -> usize {
        (self >> 8) as usize
    }
    fn from_threshold(t: u32) -> Option<Self> {
        t.try_into().ok()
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
    lines: LineStates,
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
            lines: LineStates::default(),
            candidates: Vec::new(),
            points: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &EdgeParams {
        &self.params
    }

    /// The edge in `image`, taken by `camera` at `pose` (`T_base_camera_optical` at the
    /// exposure), on the plane `z = plane_z`. Points are ordered by strictly increasing base
    /// `y` (one per scan line; a point that would break the order is dropped).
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
            scan(
                &self.params,
                &mut self.candidates,
                &mut self.lines,
                Pixels {
                    data,
                    stride: step,
                    width: w,
                    height: h,
                },
                geometry,
            )?;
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
            scan(
                &self.params,
                &mut self.candidates,
                &mut self.lines,
                Pixels {
                    data: &self.luma,
                    stride: w,
                    width: w,
                    height: h,
                },
                geometry,
            )?;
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

/// Grey values of `width x height` pixels, rows `stride` apart.
#[derive(Debug, Clone, Copy)]
struct Pixels<'a, T> {
    data: &'a [T],
    stride: usize,
    width: usize,
    height: usize,
}

/// Steps 2 to 4 of the method: candidates on every scanned line.
fn scan<T: Luma>(
    params: &EdgeParams,
    candidates: &mut Vec<Candidate>,
    lines: &mut LineStates,
    image: Pixels<T>,
    g: ScanGeometry,
) -> Result<(), EdgeError> {
    let data = image.data;
    let (lo, hi) = levels(data, image.stride, image.width, image.height);
    let contrast = (hi - lo) / T::FULL_SCALE;
    if f64::from(contrast) < params.min_contrast {
        return Err(EdgeError::LowContrast {
            contrast: contrast.into(),
            min: params.min_contrast,
        });
    }
    let threshold = (0.5 * (lo + hi)).ceil() as u32;
    let confirm = params.confirm as usize;
    let line_step = params.line_step as usize;
    candidates.clear();
    candidates.reserve(g.lines);
    // Lines next to each other in memory (image columns) are scanned all at once, row by
    // row, instead of one by one across the rows.
    let across = g.line_stride == 1;
    if across {
        first_transitions(data, &g, threshold, confirm, line_step, lines);
    }
    for line in (0..g.lines).step_by(line_step) {
        let base = g.base(line);
        let at = |s: usize| data[(base + s as isize * g.pos_stride) as usize].into();
        let first = if across {
            (lines.first[line] != NOT_FOUND).then_some(lines.first[line] as usize)
        } else {
            first_transition(&at, g.positions, threshold, confirm)
        };
        let Some(first_dark) = first else {
            continue;
        };
        if let Some(s) = refine(params, &at, g.positions, first_dark, lo, hi) {
            candidates.push(Candidate {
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
    params: &EdgeParams,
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
    let max_window = params.max_window as usize;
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
    let k = params.level_pixels as usize;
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
    // Four histograms, summed after: runs of one grey value do not wait on their own counts.
    let mut hists = [[0u32; 256]; 4];
    for row in (0..h).step_by(4) {
        let line = &data[row * stride..row * stride + w];
        let mut sixteens = line.chunks_exact(16);
        for c in &mut sixteens {
            for (hist, &p) in hists.iter_mut().zip([c[0], c[4], c[8], c[12]].iter()) {
                hist[p.bin()] += 1;
            }
        }
        for &p in sixteens.remainder().iter().step_by(4) {
            hists[0][p.bin()] += 1;
        }
    }
    let mut hist = [0u32; 256];
    for (i, c) in hist.iter_mut().enumerate() {
        *c = hists.iter().map(|h| h[i]).sum();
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

/// [`first_transition`] of many lines at once.
#[derive(Debug, Clone, Default)]
struct LineStates {
    /// Light pixels in a row, up to `confirm`.
    light: Vec<u8>,
    /// Dark pixels in a row after `confirm` light ones, saturating.
    dark: Vec<u8>,
    /// 1 once the line's transition is found.
    done: Vec<u8>,
    /// The transition of each line, or `NOT_FOUND`.
    first: Vec<u32>,
}

const NOT_FOUND: u32 = u32::MAX;

/// Step 3 on every `line_step`-th line of `g` at once, for lines next to each other in memory
/// (`line_stride == 1`): the same state machine as [`first_transition`], run on all lines
/// position by position, stopping once every such line has its transition (the others stay
/// `NOT_FOUND`).
fn first_transitions<T: Luma>(
    data: &[T],
    g: &ScanGeometry,
    threshold: u32,
    confirm: usize,
    line_step: usize,
    st: &mut LineStates,
) {
    let n = g.lines;
    for v in [&mut st.light, &mut st.dark, &mut st.done] {
        v.clear();
        v.resize(n, 0);
    }
    // Lines between the scanned ones count as done from the start.
    st.done.fill(1);
    for done in st.done.iter_mut().step_by(line_step) {
        *done = 0;
    }
    st.first.clear();
    st.first.resize(n, NOT_FOUND);
    // A threshold above every grey value: no pixel is light.
    let Some(threshold) = T::from_threshold(threshold) else {
        return;
    };
    let c = confirm as u8;
    let mut remaining = n.div_ceil(line_step);
    for s in 0..g.positions {
        let start = (g.origin + s as isize * g.pos_stride) as usize;
        let row = &data[start..start + n];
        if !advance(row, &mut st.light, &mut st.dark, &st.done, threshold, c) {
            continue;
        }
        // Some line confirmed its dark run: find which, 32 lines at a time.
        for (k, (dark, done)) in st.dark.chunks(32).zip(st.done.chunks_mut(32)).enumerate() {
            let hit = dark
                .iter()
                .zip(&*done)
                .fold(0u8, |h, (&d, &done)| h | (u8::from(d == c) & !done));
            if hit == 0 {
                continue;
            }
            for (i, (&dark, done)) in dark.iter().zip(done.iter_mut()).enumerate() {
                if dark == c && *done == 0 {
                    *done = 1;
                    st.first[32 * k + i] = (s + 1 - confirm) as u32;
                    remaining -= 1;
                }
            }
        }
        if remaining == 0 {
            return;
        }
    }
}

/// One position of [`first_transitions`]; whether a line not yet done has just confirmed its
/// dark run. Selects by masks, so that every state is stored and the loop vectorises. Not
/// inlined: as a function of its own its slices are known not to overlap, which decides
/// whether the compiler vectorises it.
#[inline(never)]
fn advance<T: Luma>(
    row: &[T],
    light: &mut [u8],
    dark: &mut [u8],
    done: &[u8],
    threshold: T,
    c: u8,
) -> bool {
    let mut hit = 0u8;
    for (&p, ((l, d), &done)) in row
        .iter()
        .zip(light.iter_mut().zip(dark.iter_mut()).zip(done))
    {
        let lit = 0u8.wrapping_sub(u8::from(p >= threshold));
        let ok = 0u8.wrapping_sub(u8::from(*l >= c));
        *l = (lit & (*l + 1).min(c)) | (!lit & ok & *l);
        *d = !lit & ok & d.saturating_add(1);
        hit |= u8::from(*d == c) & !done;
    }
    hit != 0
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{nominal_camera_pose, CameraIntrinsics};
    use crate::layout::Layout;
    use crate::render::{RenderParams, Renderer};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use proptest::prelude::*;

    const W: usize = 640;
    const H: usize = 480;

    fn cam() -> CameraModel {
        CameraModel::new(CameraIntrinsics::default()).unwrap()
    }

    fn tool_pose(x: f64, y: f64) -> Isometry3<f64> {
        nominal_camera_pose(&Point3::new(x, y, 0.0))
    }

    fn extractor() -> EdgeExtractor {
        EdgeExtractor::new(EdgeParams::default()).unwrap()
    }

    fn render(
        layout: &Layout,
        camera: &CameraModel,
        pose: &Isometry3<f64>,
        p: RenderParams,
    ) -> Vec<u8> {
        let mut img = vec![0u8; camera.width() as usize * camera.height() as usize];
        let mut r = Renderer::new(camera.clone(), p).unwrap();
        r.render(layout, pose, 1, &mut img).unwrap();
        img
    }

    /// A table and sheet image made by supersampling `dark(u, v)` with `n` x `n` samples per
    /// pixel, independent of the renderer.
    fn supersampled(dark: impl Fn(f64, f64) -> bool, n: usize) -> Vec<u8> {
        let mut img = vec![0u8; W * H];
        for v in 0..H {
            for u in 0..W {
                let mut count = 0;
                for i in 0..n {
                    for j in 0..n {
                        let su = u as f64 - 0.5 + (i as f64 + 0.5) / n as f64;
                        let sv = v as f64 - 0.5 + (j as f64 + 0.5) / n as f64;
                        count += usize::from(dark(su, sv));
                    }
                }
                let f = count as f64 / (n * n) as f64;
                img[v * W + u] = (200.0 - 160.0 * f).round() as u8;
            }
        }
        img
    }

    /// RMS and max perpendicular distance [m] of points to the layout's edge.
    fn distances(layout: &Layout, points: &[EdgePoint]) -> (f64, f64) {
        let d: Vec<f64> = points
            .iter()
            .map(|p| layout.edge().distance([p.point.x, p.point.y]))
            .collect();
        let rms = (d.iter().map(|d| d * d).sum::<f64>() / d.len() as f64).sqrt();
        (rms, d.iter().copied().fold(0.0, f64::max))
    }

    fn sheet_left_of(left: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let mut s = vec![[1.1, left[0][1]], [1.1, left[left.len() - 1][1]]];
        s.extend(left.iter().rev());
        s
    }

    #[test]
    fn hand_made_image_edge_is_found_to_the_sub_pixel() {
        // Rows above v = 200.3 are dark: pixel row 200 is 80 % dark, value 72 exactly. Base +x
        // is up in the image for the nominal pose, so the scan runs upwards from the bottom.
        let img = supersampled(|_, v| v < 200.3, 10);
        assert_eq!(img[200 * W], 72);
        let camera = cam();
        let pose = tool_pose(0.65, 0.0);
        let mut ex = extractor();
        let points = ex
            .extract(&ImageView::mono8(640, 480, &img), &camera, &pose, 0.0)
            .unwrap();
        assert_eq!(points.len(), W);
        for p in points {
            assert!((p.v - 200.3).abs() < 1e-4, "{p:?}");
            let expected = camera.pixel_to_plane(&pose, p.u, 200.3, 0.0).unwrap();
            assert!((p.point - expected).norm() < 1e-7);
        }
        // Ordered by increasing y, so by decreasing u (u runs along -y).
        assert!(points.windows(2).all(|w| w[0].point.y < w[1].point.y));
        assert_eq!(points[0].u, 639.0);
    }

    #[test]
    fn hand_made_angled_edges_and_vertex() {
        // Edge v(u): rising 0.3 px per column up to a vertex at u = 300, then falling 0.2.
        let edge = |u: f64| {
            if u < 300.0 {
                150.0 + 0.3 * u
            } else {
                240.0 - 0.2 * (u - 300.0)
            }
        };
        let img = supersampled(|u, v| v < edge(u), 32);
        let mut ex = extractor();
        let points = ex
            .extract(
                &ImageView::mono8(640, 480, &img),
                &cam(),
                &tool_pose(0.65, 0.0),
                0.0,
            )
            .unwrap();
        assert_eq!(points.len(), W);
        for p in points {
            let tol = if (p.u - 300.0).abs() <= 1.0 {
                0.1
            } else {
                0.02
            };
            assert!((p.v - edge(p.u)).abs() < tol, "{p:?} vs {}", edge(p.u));
        }
    }

    #[test]
    fn vertex_step_and_curve_layouts_are_found_on_the_plane() {
        let camera = cam();
        let curve: Vec<[f64; 2]> = (-100..=100)
            .map(|i| {
                let y = i as f64 * 0.01;
                [0.65 + 0.03 * (y * 9.0).sin(), y]
            })
            .collect();
        let layouts = [
            // vertex (DESIGN.md's example)
            vec![vec![
                [0.60, -1.0],
                [0.70, -1.0],
                [0.70, 1.0],
                [0.60, 1.0],
                [0.56, 0.00],
            ]],
            // step of 20 mm at y = 0.03
            vec![
                vec![[0.64, -1.0], [1.0, -1.0], [1.0, 0.03], [0.64, 0.03]],
                vec![[0.66, 0.03], [1.0, 0.03], [1.0, 1.0], [0.66, 1.0]],
            ],
            // angled straight edge
            vec![vec![[0.60, -1.0], [1.0, -1.0], [1.0, 1.0], [0.70, 1.0]]],
            vec![sheet_left_of(&curve)],
        ];
        for sheets in layouts {
            let layout = Layout::from_sheets(0.0, sheets, "t").unwrap();
            let x = layout.edge().x_at(0.0).unwrap();
            let pose = tool_pose(x, 0.0);
            let img = render(&layout, &camera, &pose, RenderParams::default());
            let mut ex = extractor();
            let points = ex
                .extract(&ImageView::mono8(640, 480, &img), &camera, &pose, 0.0)
                .unwrap();
            assert!(points.len() >= 638);
            let (rms, max) = distances(&layout, points);
            assert!(rms < 3e-5 && max < 5e-4, "{rms} {max}");
            // Away from steps, the x at the point's y is right too.
            for p in points {
                if layout
                    .edge()
                    .steps()
                    .iter()
                    .all(|s| (s.y - p.point.y).abs() > 1e-3)
                {
                    let xt = layout.edge().x_at(p.point.y).unwrap();
                    assert!((p.point.x - xt).abs() < 2e-4, "{p:?} vs {xt}");
                }
            }
        }
    }

    #[test]
    fn prediction_keeps_steps_and_flags_the_unseen() {
        let camera = cam();
        let layout = Layout::from_sheets(
            0.0,
            vec![
                vec![[0.64, -1.0], [1.0, -1.0], [1.0, 0.03], [0.64, 0.03]],
                vec![[0.66, 0.03], [1.0, 0.03], [1.0, 1.0], [0.66, 1.0]],
            ],
            "step",
        )
        .unwrap();
        let pose = tool_pose(0.64, 0.0);
        let mut img = render(&layout, &camera, &pose, RenderParams::default());
        // Hide a stretch of the edge: columns 100..140 see nothing but table.
        for row in img.chunks_exact_mut(W) {
            row[100..140].fill(200);
        }
        let mut ex = extractor();
        let points = ex
            .extract(&ImageView::mono8(640, 480, &img), &camera, &pose, 0.0)
            .unwrap()
            .to_vec();
        assert!(points.iter().all(|p| !(100.0..140.0).contains(&p.u)));
        // The hidden stretch in base y lies between the points of columns 140 and 99.
        let y_of = |u: usize| points.iter().find(|p| p.u as usize == u).unwrap().point.y;
        let (y140, y99) = (y_of(140), y_of(99));
        assert!(y99 - y140 > 0.03);
        let hidden = |y: f64| y > y140 && y < y99;
        // Reference y of 30 steps at 0.7 m/s, starting 0.1 m behind, plus far outside.
        let mut ys: Vec<f64> = (0..=30).map(|i| -0.1 + 0.0084 * i as f64).collect();
        ys.extend([0.029, 0.031, 0.15, 0.16, 0.5, -0.5]);
        let mut out = Vec::new();
        predict_edge_x(&points, &ys, &PredictionParams::default(), &mut out);
        assert_eq!(out.len(), ys.len());
        for (&y, x) in ys.iter().zip(&out) {
            match x {
                Some(x) => {
                    assert!(!hidden(y) && y.abs() < 0.3, "{y} seen");
                    let expect = if y < 0.03 { 0.64 } else { 0.66 };
                    if (y - 0.03).abs() > 0.001 {
                        assert!((x - expect).abs() < 1e-4, "{y}: {x} not {expect}");
                    } else {
                        // The one scan line across the step sees both sides.
                        assert!((0.64 - 1e-4..0.66 + 1e-4).contains(x), "{y}: {x}");
                    }
                }
                None => assert!(hidden(y) || y.abs() > 0.25, "{y} unseen"),
            }
        }
        // The step is a step: 1 mm either side of it (little more than a pixel) the full step
        // is there.
        assert!((out[31].unwrap() - 0.64).abs() < 1e-4);
        assert!((out[32].unwrap() - 0.66).abs() < 1e-4);
    }

    #[test]
    fn every_encoding_gives_the_same_edge() {
        let camera = cam();
        let layout = Layout::from_sheets(
            0.0,
            vec![vec![
                [0.62, -1.0],
                [1.0, -1.0],
                [1.0, 1.0],
                [0.67, 1.0],
                [0.64, 0.05],
            ]],
            "t",
        )
        .unwrap();
        let pose = tool_pose(0.64, 0.0);
        let mono = render(&layout, &camera, &pose, RenderParams::realistic(3));
        let mut ex = extractor();
        let reference = ex
            .extract(&ImageView::mono8(640, 480, &mono), &camera, &pose, 0.0)
            .unwrap()
            .to_vec();
        let pad = 7;
        for (encoding, bpp) in [
            ("mono16", 2),
            ("rgb8", 3),
            ("bgr8", 3),
            ("rgba8", 4),
            ("bgra8", 4),
            ("mono8", 1),
        ] {
            for big_endian in [0u8, 1] {
                let step = W * bpp + pad;
                let mut data = vec![0xAAu8; step * H];
                for (v, row) in data.chunks_exact_mut(step).enumerate() {
                    for u in 0..W {
                        let g = mono[v * W + u];
                        let px = &mut row[u * bpp..(u + 1) * bpp];
                        match encoding {
                            "mono16" => {
                                let value = u16::from(g) * 257;
                                px.copy_from_slice(&if big_endian == 1 {
                                    value.to_be_bytes()
                                } else {
                                    value.to_le_bytes()
                                });
                            }
                            "mono8" => px[0] = g,
                            _ => {
                                px[..3].fill(g);
                                if bpp == 4 {
                                    px[3] = 255;
                                }
                            }
                        }
                    }
                }
                let img = ImageView {
                    width: W as u32,
                    height: H as u32,
                    encoding,
                    is_bigendian: big_endian,
                    step: step as u32,
                    data: &data,
                };
                let points = ex.extract(&img, &camera, &pose, 0.0).unwrap();
                assert_eq!(points.len(), reference.len(), "{encoding}");
                for (p, q) in points.iter().zip(&reference) {
                    assert!(
                        (p.v - q.v).abs() < 1e-3 && p.u == q.u,
                        "{encoding}: {p:?} {q:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn bad_images_and_setups_are_errors() {
        let camera = cam();
        let pose = tool_pose(0.65, 0.0);
        let data = vec![0u8; W * H * 4];
        let ok = ImageView::mono8(640, 480, &data[..W * H]);
        let mut ex = extractor();
        let mut check = |img: ImageView, pose: &Isometry3<f64>, z: f64| {
            ex.extract(&img, &camera, pose, z).unwrap_err()
        };
        let e = check(
            ImageView {
                encoding: "bayer_rggb8",
                ..ok
            },
            &pose,
            0.0,
        );
        assert!(matches!(
            e,
            EdgeError::Image(ImageError::UnsupportedEncoding { .. })
        ));
        assert!(e.to_string().contains("bayer_rggb8"));
        let e = check(ImageView { step: 639, ..ok }, &pose, 0.0);
        assert!(matches!(
            e,
            EdgeError::Image(ImageError::StepTooSmall { .. })
        ));
        let e = check(
            ImageView {
                data: &data[..W * H - 1],
                ..ok
            },
            &pose,
            0.0,
        );
        assert!(matches!(e, EdgeError::Image(ImageError::DataLength { .. })));
        let e = check(ImageView { width: 0, ..ok }, &pose, 0.0);
        assert!(matches!(e, EdgeError::Image(ImageError::ZeroSize { .. })));
        let e = check(
            ImageView {
                width: 1 << 20,
                ..ok
            },
            &pose,
            0.0,
        );
        assert!(matches!(e, EdgeError::Image(ImageError::TooLarge { .. })));
        let e = check(
            ImageView {
                is_bigendian: 2,
                ..ok
            },
            &pose,
            0.0,
        );
        assert!(matches!(
            e,
            EdgeError::Image(ImageError::BadEndianFlag { .. })
        ));
        let e = check(
            ImageView {
                width: 320,
                height: 240,
                step: 320,
                data: &data[..320 * 240],
                ..ok
            },
            &pose,
            0.0,
        );
        assert!(matches!(e, EdgeError::SizeMismatch { width: 320, .. }));
        // Uniform grey: no contrast.
        let e = check(ok, &pose, 0.0);
        assert!(matches!(e, EdgeError::LowContrast { .. }), "{e}");
        let mut nan = pose;
        nan.translation.vector.x = f64::NAN;
        assert_eq!(check(ok, &nan, 0.0), EdgeError::PoseNotFinite);
        assert_eq!(check(ok, &pose, f64::INFINITY), EdgeError::PoseNotFinite);
        let up = Isometry3::translation(0.6, 0.0, 0.6);
        assert!(matches!(
            check(ok, &up, 0.0),
            EdgeError::NotFacingPlane { .. }
        ));
        // An edge in 10 columns only.
        let mut few = vec![200u8; W * H];
        for row in few.chunks_exact_mut(W).take(200) {
            row[300..310].fill(40);
        }
        let e = check(ImageView::mono8(640, 480, &few), &pose, 0.0);
        assert_eq!(e, EdgeError::TooFewPoints { found: 10, min: 20 });
        for bad in [
            EdgeParams {
                min_contrast: 0.0,
                ..Default::default()
            },
            EdgeParams {
                confirm: 0,
                ..Default::default()
            },
            EdgeParams {
                max_window: 100,
                ..Default::default()
            },
            EdgeParams {
                level_pixels: 0,
                ..Default::default()
            },
            EdgeParams {
                line_step: 0,
                ..Default::default()
            },
            EdgeParams {
                outlier_px: f64::NAN,
                ..Default::default()
            },
            EdgeParams {
                min_points: 1,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                EdgeExtractor::new(bad),
                Err(EdgeError::Param { .. })
            ));
        }
        let bad = PredictionParams {
            max_gap: 0.0,
            ..Default::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(EdgeError::Param {
                name: "max_gap",
                ..
            })
        ));
    }

    #[test]
    fn specks_do_not_make_edges() {
        let camera = cam();
        let layout = Layout::from_sheets(
            0.0,
            vec![vec![[0.65, -1.0], [1.0, -1.0], [1.0, 1.0], [0.65, 1.0]]],
            "t",
        )
        .unwrap();
        let pose = tool_pose(0.65, 0.0);
        let mut img = render(&layout, &camera, &pose, RenderParams::realistic(5));
        // Single dark pixels on the table and light ones on the sheet, every 97th pixel,
        // and a dark speck of 2 x 2 px.
        for (i, p) in img.iter_mut().enumerate() {
            if i % 97 == 0 {
                *p = if *p > 120 { 30 } else { 210 };
            }
        }
        for v in 400..402 {
            img[v * W + 50..v * W + 52].fill(40);
        }
        let mut ex = extractor();
        let points = ex
            .extract(&ImageView::mono8(640, 480, &img), &camera, &pose, 0.0)
            .unwrap();
        assert!(points.len() > 600, "{}", points.len());
        let far = points
            .iter()
            .filter(|p| (p.point.x - 0.65).abs() > 1e-3)
            .count();
        assert_eq!(far, 0);
    }

    #[test]
    fn rotated_and_distorted_cameras_scan_the_right_way() {
        let layout = Layout::from_sheets(
            0.0,
            vec![vec![
                [0.62, -1.0],
                [1.0, -1.0],
                [1.0, 1.0],
                [0.66, 1.0],
                [0.60, 0.02],
            ]],
            "t",
        )
        .unwrap();
        let x0 = layout.edge().x_at(0.0).unwrap();
        let nominal = tool_pose(x0, 0.0);
        let distorted = CameraModel::new(CameraIntrinsics {
            d: vec![-0.12, 0.02, 0.0004, -0.0003, 0.0],
            ..Default::default()
        })
        .unwrap();
        for (camera, roll) in [
            (cam(), std::f64::consts::FRAC_PI_2),
            (cam(), std::f64::consts::PI),
            (cam(), -std::f64::consts::FRAC_PI_2),
            (distorted, 0.0),
        ] {
            let pose = nominal * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
            let img = render(&layout, &camera, &pose, RenderParams::default());
            let mut ex = extractor();
            let points = ex
                .extract(&ImageView::mono8(640, 480, &img), &camera, &pose, 0.0)
                .unwrap();
            assert!(points.len() >= 470, "{roll}: {}", points.len());
            let (rms, max) = distances(&layout, points);
            assert!(rms < 3e-5 && max < 4e-4, "{roll}: {rms} {max}");
            assert!(points.windows(2).all(|w| w[0].point.y < w[1].point.y));
        }
    }

    #[test]
    fn every_nth_line() {
        let layout = Layout::from_sheets(
            0.0,
            vec![vec![[0.65, -1.0], [1.0, -1.0], [1.0, 1.0], [0.65, 1.0]]],
            "t",
        )
        .unwrap();
        let (camera, pose) = (cam(), tool_pose(0.65, 0.0));
        let img = render(&layout, &camera, &pose, RenderParams::default());
        let mut ex = EdgeExtractor::new(EdgeParams {
            line_step: 4,
            ..Default::default()
        })
        .unwrap();
        let points = ex
            .extract(&ImageView::mono8(640, 480, &img), &camera, &pose, 0.0)
            .unwrap();
        assert_eq!(points.len(), 160);
        assert!(points.iter().all(|p| (p.u as usize).is_multiple_of(4)));
    }

    /// Image columns in which the true edge lies at least 3 px inside the image, scanning up.
    fn visible_columns(layout: &Layout, camera: &CameraModel, pose: &Isometry3<f64>) -> usize {
        let dark = |u: f64, v: f64| {
            let p = camera.pixel_to_plane(pose, u, v, 0.0).unwrap();
            layout.edge().x_at(p.y).is_some_and(|x| p.x >= x)
        };
        (0..W)
            .filter(|&u| {
                let first = (0..4 * H).find(|&i| dark(u as f64, (H - 1) as f64 - 0.25 * i as f64));
                first.is_some_and(|i| (12..4 * H - 12).contains(&i))
            })
            .count()
    }

    /// Random straight-edged sheets with vertices, sometimes a step, seen from camera poses a
    /// few cm and degrees off the nominal one.
    fn random_layout() -> impl Strategy<Value = Vec<Vec<[f64; 2]>>> {
        (
            proptest::collection::vec((0.58..0.72f64, -0.25..0.25f64), 1..5),
            proptest::option::of((-0.15..0.15f64, 0.005..0.03f64)),
        )
            .prop_map(|(corners, step)| {
                let mut left = vec![[0.65, -1.0]];
                let mut mid: Vec<[f64; 2]> = corners.iter().map(|&(x, y)| [x, y]).collect();
                mid.sort_by(|a, b| a[1].total_cmp(&b[1]));
                mid.dedup_by(|a, b| (a[1] - b[1]).abs() < 0.01);
                left.extend(mid);
                left.push([0.65, 1.0]);
                let mut sheets = vec![sheet_left_of(&left)];
                if let Some((y, dx)) = step {
                    // A rectangle covering the edge above y, pushed towards -x: a step at y.
                    let edge = Layout::from_sheets(0.0, sheets.clone(), "r").unwrap();
                    let x = edge.edge().x_at(y).unwrap() - dx;
                    sheets.push(vec![[x, y], [1.05, y], [1.05, 1.0], [x, 1.0]]);
                }
                sheets
            })
    }

    /// Random grey runs: most of them long, so that transitions confirm.
    fn runs_image(runs: &[(u8, u8)], len: usize) -> Vec<u8> {
        runs.iter()
            .flat_map(|&(v, n)| std::iter::repeat_n(v, usize::from(n % 12 + 1)))
            .cycle()
            .take(len)
            .collect()
    }

    proptest! {
        /// Scanning all columns at once finds, on every line, what the line-by-line scan
        /// finds, in both directions, 8 and 16 bits, with every confirm and line step.
        #[test]
        fn columns_at_once_match_line_by_line(
            runs in proptest::collection::vec((any::<u8>(), any::<u8>()), 1..300),
            w in 1usize..40, h in 1usize..40, pad in 0usize..3,
            threshold in 0u32..300, confirm in 1usize..=8, line_step in 1usize..=4,
            reversed in proptest::bool::ANY, wide in proptest::bool::ANY,
        ) {
            let stride = w + pad;
            let img = runs_image(&runs, stride * h);
            let g = ScanGeometry::new(w, h, stride, true, reversed);
            let mut st = LineStates::default();
            let (found, expected): (Vec<u32>, Vec<u32>) = if wide {
                let img: Vec<u16> = img.iter().map(|&p| u16::from(p) * 257).collect();
                let t = threshold * 257;
                first_transitions(&img, &g, t, confirm, line_step, &mut st);
                let by_line = (0..w).map(|line| {
                    let at = |s: usize| u32::from(img[(g.base(line) + s as isize * g.pos_stride) as usize]);
                    first_transition(&at, h, t, confirm).map_or(NOT_FOUND, |s| s as u32)
                });
                (st.first.clone(), by_line.collect())
            } else {
                first_transitions(&img, &g, threshold, confirm, line_step, &mut st);
                let by_line = (0..w).map(|line| {
                    let at = |s: usize| u32::from(img[(g.base(line) + s as isize * g.pos_stride) as usize]);
                    first_transition(&at, h, threshold, confirm).map_or(NOT_FOUND, |s| s as u32)
                });
                (st.first.clone(), by_line.collect())
            };
            for line in (0..w).step_by(line_step) {
                prop_assert_eq!(found[line], expected[line], "line {}", line);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn random_layouts_and_poses_are_sensed_accurately(
            sheets in random_layout(),
            tool_y in -0.2..0.2f64,
            dt in proptest::array::uniform3(-0.03..0.03f64),
            dr in proptest::array::uniform3(-0.05..0.05f64),
            noisy in proptest::bool::ANY,
        ) {
            let layout = Layout::from_sheets(0.0, sheets, "random").unwrap();
            let x = layout.edge().x_at(tool_y).unwrap();
            let pose = Translation3::new(dt[0], dt[1], dt[2])
                * tool_pose(x, tool_y)
                * UnitQuaternion::from_euler_angles(dr[0], dr[1], dr[2]);
            let camera = cam();
            let params = if noisy { RenderParams::realistic(9) } else { RenderParams::default() };
            let img = render(&layout, &camera, &pose, params);
            let mut ex = extractor();
            let points = ex
                .extract(&ImageView::mono8(640, 480, &img), &camera, &pose, 0.0)
                .unwrap();
            let visible = visible_columns(&layout, &camera, &pose);
            prop_assert!(visible > 400 && points.len() + 8 >= visible, "{} of {visible}", points.len());
            let (rms, max) = distances(&layout, points);
            let bound = if noisy { 3e-4 } else { 1e-4 };
            prop_assert!(rms < bound && max < 1e-3, "rms {rms} max {max}");
        }

        /// Garbage in: any header and bytes give a result or an error, never a panic.
        #[test]
        fn arbitrary_buffers_never_panic(
            width in 0u32..80,
            height in 0u32..80,
            step_extra in -8i64..16,
            encoding in proptest::sample::select(vec![
                "mono8", "mono16", "rgb8", "bgr8", "rgba8", "bgra8", "yuv422", "", "MONO8", "8UC1",
            ]),
            is_bigendian in 0u8..3,
            exact_len in proptest::bool::ANY,
            bytes in proptest::collection::vec(any::<u8>(), 0..80 * 80 * 4 + 64),
            z in proptest::sample::select(vec![0.0, 0.3, -1.0, 10.0]),
        ) {
            let bpp = Encoding::parse(encoding).map_or(1, Encoding::bytes_per_pixel) as i64;
            let step = (i64::from(width) * bpp + step_extra).max(0) as u32;
            let len = if exact_len {
                (step as usize * height as usize).min(bytes.len())
            } else {
                bytes.len()
            };
            let img = ImageView { width, height, encoding, is_bigendian, step, data: &bytes[..len] };
            let camera = CameraModel::new(CameraIntrinsics {
                width: width.max(1),
                height: height.max(1),
                ..Default::default()
            }).unwrap();
            let mut ex = extractor();
            let _ = ex.extract(&img, &camera, &tool_pose(0.65, 0.0), z);
        }
    }
}
