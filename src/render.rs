//! The simulated camera's core: renders a layout seen from a camera pose (base frame,
//! metres) into a mono8 image, dark sheets on a light table.
//!
//! Edges are anti-aliased by exact area coverage: each pixel's value mixes the table and
//! sheet grey levels by the fraction of the pixel square the projected sheets cover, so the
//! sub-pixel position of an edge is really in the image. Coverage is accumulated with the
//! signed-area scan converter of font rasterisers (one pass over each projected polygon edge,
//! one prefix sum per row). Optional, seeded: Gaussian blur, a per-frame exposure gain and
//! Gaussian pixel noise. With distortion, polygon edges are subdivided into pieces of at most
//! 2 px before distorting, so curved images of straight edges are followed to well below a
//! hundredth of a pixel.

use nalgebra::{Isometry3, Point3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::camera::CameraModel;
use crate::layout::Layout;

/// What is wrong with renderer parameters or an output buffer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    #[error("render parameter {name} = {value} is outside {range}")]
    Param {
        name: &'static str,
        value: f64,
        range: &'static str,
    },
    #[error("output buffer has {len} bytes, a {width} x {height} mono8 image needs {expected}")]
    BufferSize {
        len: usize,
        width: u32,
        height: u32,
        expected: usize,
    },
}

/// How the simulated camera renders (parameters of `sim_camera`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderParams {
    /// Grey level of the table, 0..=255.
    pub light: f64,
    /// Grey level of the sheets, 0..=255.
    pub dark: f64,
    /// Standard deviation of per-pixel Gaussian noise [grey levels], 0..=100.
    pub noise_sigma: f64,
    /// Standard deviation of the Gaussian blur (focus, motion) [px], 0..=10.
    pub blur_sigma: f64,
    /// Relative standard deviation of the per-frame exposure gain, 0..=0.5.
    pub exposure_jitter: f64,
    /// Seed of the noise; frame `n` of a seed always renders the same.
    pub seed: u64,
}

impl Default for RenderParams {
    /// Noise-free, sharp: table 200, sheets 40.
    fn default() -> Self {
        Self {
            light: 200.0,
            dark: 40.0,
            noise_sigma: 0.0,
            blur_sigma: 0.0,
            exposure_jitter: 0.0,
            seed: 0,
        }
    }
}

impl RenderParams {
    /// Realistic imperfections of a standard monochrome camera: noise of 2.5 grey levels,
    /// blur of 0.6 px, exposure varying by 3 % between frames.
    pub fn realistic(seed: u64) -> Self {
        Self {
            noise_sigma: 2.5,
            blur_sigma: 0.6,
            exposure_jitter: 0.03,
            seed,
            ..Self::default()
        }
    }

    /// Checks every range.
    pub fn validate(&self) -> Result<(), RenderError> {
        let checks: [(&'static str, f64, f64, f64, &'static str); 5] = [
            ("light", self.light, 0.0, 255.0, "0..=255"),
            ("dark", self.dark, 0.0, 255.0, "0..=255"),
            (
                "noise_sigma",
                self.noise_sigma,
                0.0,
                100.0,
                "0..=100 grey levels",
            ),
            ("blur_sigma", self.blur_sigma, 0.0, 10.0, "0..=10 px"),
            ("exposure_jitter", self.exposure_jitter, 0.0, 0.5, "0..=0.5"),
        ];
        for (name, value, lo, hi, range) in checks {
            if !(value >= lo && value <= hi) {
                return Err(RenderError::Param { name, value, range });
            }
        }
        Ok(())
    }
}

/// Closest a polygon may come to the optical centre along the optical axis [m].
const NEAR_PLANE: f64 = 1e-3;
/// Longest piece of a projected edge before distortion [px].
const MAX_PIECE_PX: f64 = 2.0;

/// Renders layouts into caller-owned mono8 buffers; holds its work buffers, so rendering
/// the same layout again does not allocate.
///
/// ```
/// use edge_servo::camera::{nominal_camera_pose, CameraIntrinsics, CameraModel};
/// use edge_servo::layout::Layout;
/// use edge_servo::render::{RenderParams, Renderer};
/// let camera = CameraModel::new(CameraIntrinsics::default()).unwrap();
/// let layout = Layout::from_sheets(0.0, vec![vec![[0.65, -1.0], [1.0, -1.0], [1.0, 1.0], [0.65, 1.0]]], "x").unwrap();
/// let mut r = Renderer::new(camera, RenderParams::default()).unwrap();
/// let mut img = vec![0u8; 640 * 480];
/// r.render(&layout, &nominal_camera_pose(&[0.65, 0.0, 0.0].into()), 0, &mut img).unwrap();
/// // The edge x = 0.65 runs through the image centre: +x is up in the image (smaller v).
/// assert_eq!(img[300 * 640 + 320], 200);
/// assert_eq!(img[180 * 640 + 320], 40);
/// ```
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: CameraModel,
    params: RenderParams,
    width: usize,
    height: usize,
    /// Signed area differences, `height` rows of `width + 2`.
    acc: Vec<f32>,
    /// Coverage per pixel, 0..=1.
    cov: Vec<f32>,
    tmp: Vec<f32>,
    kernel: Vec<f32>,
    poly3: Vec<[f64; 3]>,
    clip3: Vec<[f64; 3]>,
    poly: Vec<[f64; 2]>,
    clip: Vec<[f64; 2]>,
    /// Normalised-coordinate box whose distorted image covers the whole image.
    norm_box: [f64; 4],
}

impl Renderer {
    /// A renderer for images of `camera`.
    pub fn new(camera: CameraModel, params: RenderParams) -> Result<Self, RenderError> {
        params.validate()?;
        let (width, height) = (camera.width() as usize, camera.height() as usize);
        let kernel = gaussian_kernel(params.blur_sigma);
        let norm_box = normalized_box(&camera);
        Ok(Self {
            camera,
            params,
            width,
            height,
            acc: vec![0.0; (width + 2) * height],
            cov: vec![0.0; width * height],
            tmp: vec![0.0; width * height],
            kernel,
            poly3: Vec::new(),
            clip3: Vec::new(),
            poly: Vec::new(),
            clip: Vec::new(),
            norm_box,
        })
    }

    /// The camera rendered for.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The parameters.
    pub fn params(&self) -> &RenderParams {
        &self.params
    }

    /// Sheet coverage of each pixel (row-major, 0..=1) of the last frame, before blur.
    pub fn coverage(&self) -> &[f32] {
        &self.cov
    }

    /// Renders `layout` seen from `pose` (`T_base_camera_optical`) into `out`, a tightly packed
    /// mono8 image (`step = width`). `frame` selects the noise: the same seed and frame give
    /// the same image.
    pub fn render(
        &mut self,
        layout: &Layout,
        pose: &Isometry3<f64>,
        frame: u64,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        let expected = self.width * self.height;
        if out.len() != expected {
            return Err(RenderError::BufferSize {
                len: out.len(),
                width: self.camera.width(),
                height: self.camera.height(),
                expected,
            });
        }
        self.rasterize(layout, pose);
        let p = &self.params;
        let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
        rng.set_stream(frame);
        let blurred = if self.kernel.len() > 1 {
            blur(
                &self.cov,
                &mut self.tmp,
                &mut self.acc,
                self.width,
                self.height,
                &self.kernel,
            );
            &self.acc[..expected]
        } else {
            &self.cov[..]
        };
        let gain = if p.exposure_jitter > 0.0 {
            let g: f64 = rng.sample(StandardNormal);
            (1.0 + p.exposure_jitter * g).clamp(0.5, 1.5)
        } else {
            1.0
        } as f32;
        let light = p.light as f32 * gain;
        let contrast = (p.dark - p.light) as f32 * gain;
        let sigma = p.noise_sigma as f32;
        if sigma > 0.0 {
            for (o, &c) in out.iter_mut().zip(blurred) {
                let n: f32 = rng.sample(StandardNormal);
                *o = (light + contrast * c + sigma * n).round().clamp(0.0, 255.0) as u8;
            }
        } else {
            for (o, &c) in out.iter_mut().zip(blurred) {
                *o = (light + contrast * c).round().clamp(0.0, 255.0) as u8;
            }
        }
        Ok(())
    }

    /// Fills `cov` with the exact area coverage of the projected sheets.
    fn rasterize(&mut self, layout: &Layout, pose: &Isometry3<f64>) {
        let (w, h) = (self.width as f64, self.height as f64);
        let stride = self.width + 2;
        self.acc.fill(0.0);
        let inv = pose.inverse();
        let z = layout.plane_z();
        for sheet in layout.sheets() {
            self.poly3.clear();
            self.poly3.extend(sheet.iter().map(|c| {
                let p = inv * Point3::new(c[0], c[1], z);
                [p.x, p.y, p.z]
            }));
            clip(&self.poly3, &mut self.clip3, |p| p[2] - NEAR_PLANE);
            if self.clip3.len() < 3 {
                continue;
            }
            self.poly.clear();
            if self.camera.is_distorted() {
                let [x0, x1, y0, y1] = self.norm_box;
                let norm = &mut self.clip;
                norm.clear();
                norm.extend(self.clip3.iter().map(|p| [p[0] / p[2], p[1] / p[2]]));
                clip_box(norm, &mut self.poly, [x0, x1, y0, y1]);
                let fx = self.camera.intrinsics().k[0];
                let n = norm.len();
                self.poly.clear();
                for i in 0..n {
                    let (a, b) = (norm[i], norm[(i + 1) % n]);
                    let len_px = (b[0] - a[0]).hypot(b[1] - a[1]) * fx;
                    let pieces = (len_px / MAX_PIECE_PX).ceil().clamp(1.0, 1e5) as usize;
                    for k in 0..pieces {
                        let t = k as f64 / pieces as f64;
                        let (xd, yd) = self
                            .camera
                            .distort(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
                        let px = self.camera.normalized_to_pixel(xd, yd);
                        self.poly.push([px.x + 0.5, px.y + 0.5]);
                    }
                }
            } else {
                self.poly.extend(self.clip3.iter().map(|p| {
                    let px = self.camera.normalized_to_pixel(p[0] / p[2], p[1] / p[2]);
                    [px.x + 0.5, px.y + 0.5]
                }));
            }
            clip_box(&mut self.poly, &mut self.clip, [0.0, w, 0.0, h]);
            let n = self.poly.len();
            if n < 3 {
                continue;
            }
            for i in 0..n {
                let (a, b) = (self.poly[i], self.poly[(i + 1) % n]);
                accumulate_edge(&mut self.acc, stride, self.width, self.height, a, b);
            }
        }
        for (row, cov) in self
            .acc
            .chunks_exact(stride)
            .zip(self.cov.chunks_exact_mut(self.width))
        {
            let mut sum = 0.0f32;
            for (c, &a) in cov.iter_mut().zip(row) {
                sum += a;
                *c = sum.abs().min(1.0);
            }
        }
    }
}

/// Sutherland-Hodgman: keeps the part of polygon `input` where `dist >= 0`.
fn clip<const N: usize>(
    input: &[[f64; N]],
    output: &mut Vec<[f64; N]>,
    dist: impl Fn(&[f64; N]) -> f64,
) {
    output.clear();
    let n = input.len();
    for i in 0..n {
        let (a, b) = (&input[i], &input[(i + 1) % n]);
        let (da, db) = (dist(a), dist(b));
        if da >= 0.0 {
            output.push(*a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            output.push(std::array::from_fn(|k| a[k] + t * (b[k] - a[k])));
        }
    }
}

/// Clips `poly` in place to `[x0, x1] x [y0, y1]`, using `tmp` as scratch.
fn clip_box(poly: &mut Vec<[f64; 2]>, tmp: &mut Vec<[f64; 2]>, [x0, x1, y0, y1]: [f64; 4]) {
    clip(poly, tmp, |p| p[0] - x0);
    clip(tmp, poly, |p| x1 - p[0]);
    clip(poly, tmp, |p| p[1] - y0);
    clip(tmp, poly, |p| y1 - p[1]);
    // Guard against rounding just outside the box.
    for p in poly.iter_mut() {
        p[0] = p[0].clamp(x0, x1);
        p[1] = p[1].clamp(y0, y1);
    }
}

/// `∫_0^t clamp(s, 0, 1) ds`.
fn ramp_integral(t: f64) -> f64 {
    if t <= 0.0 {
        0.0
    } else if t < 1.0 {
        0.5 * t * t
    } else {
        t - 0.5
    }
}

/// Adds the signed area differences of the directed edge `a -> b` (raster coordinates:
/// pixel `(i, j)` covers `[i, i+1) x [j, j+1)`, all points inside `[0, w] x [0, h]`), so that
/// the prefix sum along each row gives the covered fraction of each pixel.
fn accumulate_edge(acc: &mut [f32], stride: usize, w: usize, h: usize, a: [f64; 2], b: [f64; 2]) {
    if a[1] == b[1] {
        return;
    }
    let (dir, top, bottom) = if a[1] < b[1] {
        (1.0, a, b)
    } else {
        (-1.0, b, a)
    };
    let dxdy = (bottom[0] - top[0]) / (bottom[1] - top[1]);
    let first = top[1].floor().max(0.0) as usize;
    let last = (bottom[1].ceil().max(0.0) as usize).min(h);
    for row in first..last {
        let y0 = (row as f64).max(top[1]);
        let y1 = ((row + 1) as f64).min(bottom[1]);
        if y1 <= y0 {
            continue;
        }
        let d = dir * (y1 - y0);
        let xa = top[0] + (y0 - top[1]) * dxdy;
        let xb = top[0] + (y1 - top[1]) * dxdy;
        let (lo, hi) = (
            xa.min(xb).clamp(0.0, w as f64),
            xa.max(xb).clamp(0.0, w as f64),
        );
        let line = &mut acc[row * stride..(row + 1) * stride];
        let i0 = lo.floor() as usize;
        let i1 = (hi.ceil() as usize).max(i0);
        if i1 <= i0 + 1 {
            // Within one pixel: it is covered right of the segment's mean x.
            let xm = 0.5 * (lo + hi) - i0 as f64;
            line[i0] += (d * (1.0 - xm)) as f32;
            line[i0 + 1] += (d * xm) as f32;
        } else {
            // Pixel i is covered by the mean over x in [lo, hi] of clamp(i + 1 - x, 0, 1).
            let inv = 1.0 / (hi - lo);
            let mut prev = 0.0;
            for (i, cell) in line.iter_mut().enumerate().take(i1 + 1).skip(i0) {
                let c = if i == i1 {
                    1.0
                } else {
                    let e = (i + 1) as f64;
                    (ramp_integral(e - lo) - ramp_integral(e - hi)) * inv
                };
                *cell += (d * (c - prev)) as f32;
                prev = c;
            }
        }
    }
}

fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    if sigma <= 0.0 {
        return vec![1.0];
    }
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    k.iter().map(|v| (v / s) as f32).collect()
}

/// Separable Gaussian blur of `src` into `dst[..w * h]`, clamping at the borders.
fn blur(src: &[f32], tmp: &mut [f32], dst: &mut [f32], w: usize, h: usize, kernel: &[f32]) {
    let r = kernel.len() / 2;
    for (srow, trow) in src.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        for (x, t) in trow.iter_mut().enumerate() {
            let mut s = 0.0;
            for (k, &kv) in kernel.iter().enumerate() {
                let xi = (x + k).saturating_sub(r).min(w - 1);
                s += kv * srow[xi];
            }
            *t = s;
        }
    }
    for y in 0..h {
        let drow = &mut dst[y * w..(y + 1) * w];
        drow.fill(0.0);
        for (k, &kv) in kernel.iter().enumerate() {
            let yi = (y + k).saturating_sub(r).min(h - 1);
            for (d, &t) in drow.iter_mut().zip(&tmp[yi * w..(yi + 1) * w]) {
                *d += kv * t;
            }
        }
    }
}

/// A box in normalised undistorted coordinates that contains the undistorted image border
/// with 10 % margin: clipping to it keeps everything that can appear in the image.
fn normalized_box(camera: &CameraModel) -> [f64; 4] {
    let (w, h) = (camera.width() as f64, camera.height() as f64);
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    let n = 64;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        for (u, v) in [
            (t * w - 0.5, -0.5),
            (t * w - 0.5, h - 0.5),
            (-0.5, t * h - 0.5),
            (w - 0.5, t * h - 0.5),
        ] {
            let r = camera.ray(u, v);
            b = [b[0].min(r.x), b[1].max(r.x), b[2].min(r.y), b[3].max(r.y)];
        }
    }
    let (mx, my) = (0.1 * (b[1] - b[0]), 0.1 * (b[3] - b[2]));
    [b[0] - mx, b[1] + mx, b[2] - my, b[3] + my]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{nominal_camera_pose, CameraIntrinsics};
    use approx::assert_abs_diff_eq;
    use proptest::prelude::*;

    fn raster(poly: &[[f64; 2]], w: usize, h: usize) -> Vec<f32> {
        let stride = w + 2;
        let mut acc = vec![0.0f32; stride * h];
        for i in 0..poly.len() {
            accumulate_edge(&mut acc, stride, w, h, poly[i], poly[(i + 1) % poly.len()]);
        }
        let mut cov = vec![0.0; w * h];
        for (row, c) in acc.chunks_exact(stride).zip(cov.chunks_exact_mut(w)) {
            let mut s = 0.0;
            for (ci, a) in c.iter_mut().zip(row) {
                s += a;
                *ci = f32::abs(s);
            }
        }
        cov
    }

    #[test]
    fn coverage_is_exact_area() {
        // A triangle with corners inside pixels: total coverage equals its area, and a pixel
        // cut by a known line has the hand-computed fraction.
        let tri = [[1.25, 0.5], [7.5, 2.0], [3.0, 6.75]];
        let cov = raster(&tri, 10, 8);
        let area = 0.5
            * ((tri[1][0] - tri[0][0]) * (tri[2][1] - tri[0][1])
                - (tri[2][0] - tri[0][0]) * (tri[1][1] - tri[0][1]))
                .abs();
        let sum: f64 = cov.iter().map(|&c| c as f64).sum();
        assert_abs_diff_eq!(sum, area, epsilon = 1e-5);
        assert!(cov.iter().all(|&c| (-1e-6..=1.0 + 1e-6).contains(&c)));
        // Half-plane x <= 2.3 + 0.2 y (a slanted edge) over rows 0..4: pixel (2, 1) covers
        // x in [2, 3], y in [1, 2]; the edge runs from 2.5 to 2.7 there, mean 2.6.
        let quad = [[0.0, 0.0], [2.3, 0.0], [2.3 + 0.8, 4.0], [0.0, 4.0]];
        let cov = raster(&quad, 5, 4);
        assert_abs_diff_eq!(cov[5 + 2], 0.6, epsilon = 1e-6);
        assert_abs_diff_eq!(cov[5 + 1], 1.0, epsilon = 1e-6);
        assert_abs_diff_eq!(cov[5 + 3], 0.0, epsilon = 1e-6);
        // A steep edge crossing several pixels in one row: x from 1.2 to 3.7 over row 0.
        let quad = [[0.0, 0.0], [1.2, 0.0], [3.7, 1.0], [0.0, 1.0]];
        let cov = raster(&quad, 5, 1);
        let expected = [
            1.0,
            1.0 - 0.5 * 0.8 * 0.8 / 2.5,
            1.0 - 1.3 / 2.5,
            0.5 * 0.7 * 0.7 / 2.5,
            0.0,
        ];
        for (c, e) in cov.iter().zip(expected) {
            assert_abs_diff_eq!(*c as f64, e, epsilon = 1e-6);
        }
    }

    proptest! {
        /// Random convex polygons inside the raster: coverage sums to the polygon's area.
        #[test]
        fn coverage_sums_to_area(
            cx in 5.0..15.0f64, cy in 5.0..15.0f64, r in 0.5..5.0f64,
            angles in proptest::collection::vec(0.0..std::f64::consts::TAU, 3..9),
        ) {
            let mut a = angles.clone();
            a.sort_by(f64::total_cmp);
            let poly: Vec<[f64; 2]> = a.iter().map(|t| [cx + r * t.cos(), cy + r * t.sin()]).collect();
            let area = 0.5 * (0..poly.len()).map(|i| {
                let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
                p[0] * q[1] - q[0] * p[1]
            }).sum::<f64>().abs();
            let cov = raster(&poly, 20, 20);
            let sum: f64 = cov.iter().map(|&c| c as f64).sum();
            prop_assert!((sum - area).abs() < 1e-4, "{sum} vs {area}");
        }
    }

    fn half_plane(x: f64) -> Layout {
        Layout::from_sheets(
            0.0,
            vec![vec![[x, -2.0], [3.0, -2.0], [3.0, 2.0], [x, 2.0]]],
            "half",
        )
        .unwrap()
    }

    #[test]
    fn straight_edge_lands_where_the_camera_model_says() {
        for intr in [
            CameraIntrinsics::default(),
            CameraIntrinsics {
                d: vec![-0.15, 0.03, 0.0005, -0.0008, 0.0],
                ..Default::default()
            },
        ] {
            let camera = CameraModel::new(intr).unwrap();
            let mut r = Renderer::new(camera.clone(), RenderParams::default()).unwrap();
            let pose = nominal_camera_pose(&Point3::new(0.65, 0.0, 0.0));
            let mut img = vec![0u8; 640 * 480];
            r.render(&half_plane(0.6537), &pose, 0, &mut img).unwrap();
            // Column u: the coverage sum down the column is the number of covered rows, that
            // is the edge's v (pixel edge at v - 0.5) counted from the top border.
            for u in [5usize, 100, 320, 600] {
                let covered: f64 = (0..480).map(|v| r.coverage()[v * 640 + u] as f64).sum();
                // Sheet is at x >= 0.6537: towards smaller v. The edge crosses column u at the
                // v where the pixel's ray meets x = 0.6537.
                let (mut lo, mut hi) = (0.0, 479.0);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    let p = camera.pixel_to_plane(&pose, u as f64, mid, 0.0).unwrap();
                    if p.x > 0.6537 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                assert_abs_diff_eq!(covered - 0.5, lo, epsilon = 0.01);
            }
            assert_eq!(img[10 * 640 + 320], 40);
            assert_eq!(img[470 * 640 + 320], 200);
        }
    }

    #[test]
    fn noise_is_seeded_and_bad_inputs_refused() {
        let camera = CameraModel::new(CameraIntrinsics::default()).unwrap();
        let pose = nominal_camera_pose(&Point3::new(0.65, 0.0, 0.0));
        let layout = half_plane(0.65);
        let mut r = Renderer::new(camera.clone(), RenderParams::realistic(7)).unwrap();
        let (mut a, mut b, mut c) = (
            vec![0u8; 640 * 480],
            vec![0u8; 640 * 480],
            vec![0u8; 640 * 480],
        );
        r.render(&layout, &pose, 3, &mut a).unwrap();
        r.render(&layout, &pose, 4, &mut c).unwrap();
        r.render(&layout, &pose, 3, &mut b).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        // The noise has about the requested spread on the flat table.
        let table: Vec<f64> = (400..470)
            .flat_map(|v| (0..640).map(move |u| (v, u)))
            .map(|(v, u)| a[v * 640 + u] as f64)
            .collect();
        let mean = table.iter().sum::<f64>() / table.len() as f64;
        let sd =
            (table.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / table.len() as f64).sqrt();
        assert!((sd - 2.5).abs() < 0.2, "{sd}");
        assert!(matches!(
            r.render(&layout, &pose, 0, &mut a[1..]),
            Err(RenderError::BufferSize { .. })
        ));
        for bad in [
            RenderParams {
                noise_sigma: -1.0,
                ..Default::default()
            },
            RenderParams {
                light: f64::NAN,
                ..Default::default()
            },
            RenderParams {
                blur_sigma: 11.0,
                ..Default::default()
            },
            RenderParams {
                exposure_jitter: 0.9,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                Renderer::new(camera.clone(), bad),
                Err(RenderError::Param { .. })
            ));
        }
    }

    #[test]
    fn sheets_behind_the_camera_or_huge_are_clipped() {
        let camera = CameraModel::new(CameraIntrinsics::default()).unwrap();
        let mut r = Renderer::new(camera, RenderParams::default()).unwrap();
        // A table-sized sheet reaching far behind the camera covers everything in view.
        let layout = Layout::from_sheets(
            0.0,
            vec![vec![
                [-50.0, -50.0],
                [50.0, -50.0],
                [50.0, 50.0],
                [-50.0, 50.0],
            ]],
            "huge",
        )
        .unwrap();
        let mut img = vec![0u8; 640 * 480];
        let pose = nominal_camera_pose(&Point3::new(0.65, 0.0, 0.0));
        r.render(&layout, &pose, 0, &mut img).unwrap();
        assert!(img.iter().all(|&p| p == 40));
        // Looking up, away from the table: nothing.
        let up = Isometry3::new(
            nalgebra::Vector3::new(0.6, 0.0, 0.5),
            nalgebra::Vector3::zeros(),
        );
        r.render(&layout, &up, 0, &mut img).unwrap();
        assert!(img.iter().all(|&p| p == 200));
    }
}
