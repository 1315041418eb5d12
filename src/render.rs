//! The simulated camera's core: renders a layout seen from a camera pose (base frame,
//! metres) into a mono8 image, dark sheets on a light table.
//!
//! Edges are anti-aliased by exact area coverage: each pixel's value mixes the table and
//! sheet grey levels by the fraction of the pixel square the projected sheets cover, so the
//! sub-pixel position of an edge is really in the image. Coverage is accumulated with the
//! signed-area scan converter of font rasterisers (one pass over each projected polygon edge,
//! one prefix sum per row, summed only where an edge passed). Optional, seeded: Gaussian blur,
//! a per-frame exposure gain and Gaussian pixel noise. With distortion, polygon edges are
//! subdivided into pieces of at most 2 px before distorting, so curved images of straight
//! edges are followed to well below a hundredth of a pixel.
//!
//! The noise is not drawn afresh for every pixel of every frame. [`Renderer::new`] draws a
//! table of Gaussian samples once from the seed (one table row of `width + 1024` samples per
//! image row), and frame `n` reads each image row from its table row at an offset (0..1024)
//! and with a sign drawn from the seeded stream of frame `n`. So the noise of a frame is a
//! fixed pseudo-random field picked by those 480 draws: deterministic (same seed and frame,
//! same bytes), with the requested standard deviation (quantised to 1/32 grey level, cut at
//! 6 sigma), and uncorrelated between neighbouring pixels of a row, of a column and of two
//! frames (the tests measure all three). What it is not is a fresh field per frame: row `v`
//! of any two frames is cut from the same table row, shifted.

use nalgebra::{Isometry3, Point3};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::camera::CameraModel;
use crate::layout::Layout;

/// What is wrong with renderer parameters or an output buffer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// A render parameter is NaN or outside its range.
    #[error("render parameter {name} = {value} is outside {range}")]
    Param {
        /// Name of the parameter, as in [`RenderParams`].
        name: &'static str,
        /// The value given.
        value: f64,
        /// The range it must lie in, with its unit.
        range: &'static str,
    },
    /// The output buffer's length is not `width * height` of the camera image.
    #[error("output buffer has {len} bytes, a {width} x {height} mono8 image needs {expected}")]
    BufferSize {
        /// Length of the buffer given [bytes].
        len: usize,
        /// Image width [px].
        width: u32,
        /// Image height [px].
        height: u32,
        /// Length a tightly packed mono8 image needs [bytes].
        expected: usize,
    },
}

/// How the simulated camera renders (parameters of `sim_camera`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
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
    /// The exposure of field `frame`: its random stream (seeded, one per frame; the gain is
    /// drawn first, the noise after), the table grey level and the sheet-minus-table contrast
    /// with the exposure gain applied.
    fn exposure(&self, frame: u64) -> (ChaCha8Rng, f32, f32) {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(frame);
        let gain = if self.exposure_jitter > 0.0 {
            let g: f64 = rng.sample(StandardNormal);
            (1.0 + self.exposure_jitter * g).clamp(0.5, 1.5)
        } else {
            1.0
        } as f32;
        (
            rng,
            self.light as f32 * gain,
            (self.dark - self.light) as f32 * gain,
        )
    }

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
/// Width of the pixel blocks whose coverage is either one constant or stored per pixel [px].
const BLOCK: usize = 32;
/// Coverage values this close are taken as equal: a block whose pixels are within it of its
/// first pixel has that one value, and blocks within it of their neighbours are not blurred.
/// It is a rounding error of the f32 sums (where sheets overlap, the coverage is 1 only to a
/// few 1e-7), 1.6e-3 grey levels at the default contrast.
const COVERAGE_TOLERANCE: f32 = 1e-5;
/// Fractional bits of the fixed-point grey levels of the noisy output pass.
const FRAC_BITS: u32 = 5;
/// Each row of the noise table has this many more samples than the image has columns; a
/// frame reads each row at a seeded offset below it.
const NOISE_SHIFT: usize = 1024;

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
///
/// # How a frame is computed
/// Rows are cut into blocks of 32 pixels. Only blocks that a projected polygon edge passes
/// through get per-pixel prefix sums, and keep them where they are not constant; every other
/// block has one coverage value (`0` or `1`), and its pixels one grey level before noise. Blur is computed only for blocks within the kernel radius of a
/// change of coverage: a normalised kernel leaves a constant neighbourhood unchanged. The
/// noise of a frame comes from a table of seeded Gaussian samples built once in
/// [`Renderer::new`]: row `v` of frame `n` reads the table's row `v` at an offset and with a
/// sign drawn from the seeded stream of frame `n`.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: CameraModel,
    params: RenderParams,
    width: usize,
    height: usize,
    /// Signed area differences, `height` rows of `width + 2`; all zero between frames.
    acc: Vec<f32>,
    /// Blocks per image row (`ceil(width / BLOCK)`).
    blocks: usize,
    /// 64-bit words per row of a block mask, for the `ceil((width + 2) / BLOCK)` blocks of
    /// a row of `acc`.
    words: usize,
    /// Blocks of `acc` written by the scan converter; after the prefix pass, the blocks
    /// with per-pixel coverage in `cov`.
    explicit: Vec<u64>,
    /// Coverage of each block, NaN for an explicit block.
    block_cov: Vec<f32>,
    /// Least and greatest block coverage of each row (NaN with an explicit block).
    row_range: Vec<[f32; 2]>,
    /// Coverage per pixel, 0..=1, valid in explicit blocks (and, while blurring, in the
    /// constant blocks the blur reads).
    cov: Vec<f32>,
    /// Blocks whose output is computed per pixel (explicit, or changed by the blur).
    dirty: Vec<u64>,
    /// Blocks of the horizontal blur pass.
    hmask: Vec<u64>,
    /// Horizontal blur of `cov`, valid in `hmask`.
    tmp: Vec<f32>,
    /// One row of blurred coverage.
    row_cov: Vec<f32>,
    kernel: Vec<f32>,
    /// Gaussian noise samples in units of `2^-FRAC_BITS` grey levels, `height` rows of
    /// `width + NOISE_SHIFT`; empty without noise.
    noise: Vec<i16>,
    poly3: Vec<[f64; 3]>,
    clip3: Vec<[f64; 3]>,
    poly: Vec<[f64; 2]>,
    clip: Vec<[f64; 2]>,
    /// Normalised-coordinate box whose distorted image covers the whole image.
    norm_box: [f64; 4],
}

impl Renderer {
    /// A renderer for images of `camera`. With noise this draws the noise table, about
    /// `2 * height * (width + 1024)` bytes (1.6 MB for 640 x 480, about 6 ms).
    pub fn new(camera: CameraModel, params: RenderParams) -> Result<Self, RenderError> {
        params.validate()?;
        let (width, height) = (camera.width() as usize, camera.height() as usize);
        let kernel = gaussian_kernel(params.blur_sigma);
        let norm_box = normalized_box(&camera);
        let blocks = width.div_ceil(BLOCK);
        let words = (width + 2).div_ceil(BLOCK).div_ceil(64);
        let noise = noise_table(&params, width + NOISE_SHIFT, height);
        Ok(Self {
            camera,
            params,
            width,
            height,
            acc: vec![0.0; (width + 2) * height],
            blocks,
            words,
            explicit: vec![0; words * height],
            block_cov: vec![0.0; blocks * height],
            row_range: vec![[0.0; 2]; height],
            cov: vec![0.0; width * height],
            dirty: vec![0; words * height],
            hmask: vec![0; words * height],
            tmp: vec![0.0; width * height],
            row_cov: vec![0.0; width],
            kernel,
            noise,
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

    /// Sheet coverage (0..=1) of pixel `(u, v)` in the last frame, before blur.
    ///
    /// # Panics
    /// If `(u, v)` is outside the image.
    pub fn coverage(&self, u: usize, v: usize) -> f32 {
        assert!(
            u < self.width && v < self.height,
            "pixel ({u}, {v}) outside the image"
        );
        let b = u / BLOCK;
        if mask_get(&self.explicit[v * self.words..], b) {
            self.cov[v * self.width + u]
        } else {
            self.block_cov[v * self.blocks + b]
        }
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
        let (mut rng, light, contrast) = p.exposure(frame);
        let blurred = self.kernel.len() > 1;
        if blurred {
            self.blur();
        } else {
            self.dirty.copy_from_slice(&self.explicit);
        }
        let (w, words, nb) = (self.width, self.words, self.blocks);
        let noisy = !self.noise.is_empty();
        let slot = w + NOISE_SHIFT;
        for (y, out_row) in out.chunks_exact_mut(w).enumerate() {
            let dirty = &self.dirty[y * words..(y + 1) * words];
            let block_cov = &self.block_cov[y * nb..(y + 1) * nb];
            let noise = noisy.then(|| {
                let bits = rng.next_u32() as usize;
                let offset = y * slot + (bits >> 1) % NOISE_SHIFT;
                (&self.noise[offset..offset + w], bits & 1 == 1)
            });
            for_each_run(dirty, nb, |b0, b1, set| {
                let (x0, x1) = (b0 * BLOCK, (b1 * BLOCK).min(w));
                let out = &mut out_row[x0..x1];
                if set {
                    // Blocks with per-pixel values.
                    let cov = if blurred {
                        let dst = &mut self.row_cov[x0..x1];
                        vertical_blur(&self.tmp, w, y, x0, &self.kernel, dst);
                        &*dst
                    } else {
                        &self.cov[y * w + x0..y * w + x1]
                    };
                    match noise {
                        Some((n, negate)) => {
                            noisy_pixels(cov, light, contrast, &n[x0..x1], negate, out)
                        }
                        None => grey_pixels(cov, light, contrast, out),
                    }
                } else {
                    for_each_value(block_cov, b0, b1, |c0, c1, c| {
                        let (c0, c1) = (c0 * BLOCK, (c1 * BLOCK).min(w));
                        let out = &mut out_row[c0..c1];
                        match noise {
                            Some((n, negate)) => {
                                let level = fixed_level(light + contrast * c);
                                noisy_level(level, &n[c0..c1], negate, out);
                            }
                            None => out.fill(grey(light + contrast * c)),
                        }
                    });
                }
            });
        }
        Ok(())
    }

    /// Fills `explicit`, `block_cov` and `cov` with the exact area coverage of the
    /// projected sheets; leaves `acc` zero.
    fn rasterize(&mut self, layout: &Layout, pose: &Isometry3<f64>) {
        self.scan_convert(layout, pose);
        self.prefix_sums();
    }

    /// Adds the signed area differences of every projected sheet to `acc` and marks the
    /// blocks written in `explicit`.
    fn scan_convert(&mut self, layout: &Layout, pose: &Isometry3<f64>) {
        let (w, h) = (self.width as f64, self.height as f64);
        self.explicit.fill(0);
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
            let mut raster = Raster {
                acc: &mut self.acc,
                touched: &mut self.explicit,
                words: self.words,
                w: self.width,
                h: self.height,
            };
            for i in 0..n {
                raster.edge(self.poly[i], self.poly[(i + 1) % n]);
            }
        }
    }

    /// Prefix sums of `acc`, block by block: a block the scan converter did not touch has
    /// the running sum throughout, so it is summed no further (adding its zeros would not
    /// change a bit).
    fn prefix_sums(&mut self) {
        let stride = self.width + 2;
        let (w, words, nb) = (self.width, self.words, self.blocks);
        for y in 0..self.height {
            let acc = &mut self.acc[y * stride..(y + 1) * stride];
            let cov = &mut self.cov[y * w..(y + 1) * w];
            let touched = &mut self.explicit[y * words..(y + 1) * words];
            let block_cov = &mut self.block_cov[y * nb..(y + 1) * nb];
            // The two cells past the last pixel take the right ends of edges; never summed.
            acc[w..].fill(0.0);
            keep_below(touched, nb);
            let mut sum = 0.0f32;
            let mut b = 0;
            let (mut lo_row, mut hi_row) = (f32::INFINITY, f32::NEG_INFINITY);
            let mut any_explicit = false;
            loop {
                let t = next_with(touched, b, nb, true);
                if t > b {
                    let value = sum.abs().min(1.0);
                    block_cov[b..t].fill(value);
                    (lo_row, hi_row) = (lo_row.min(value), hi_row.max(value));
                }
                if t == nb {
                    break;
                }
                let (x0, x1) = (t * BLOCK, ((t + 1) * BLOCK).min(w));
                let (acc, cov) = (&mut acc[x0..x1], &mut cov[x0..x1]);
                // The sum changes only at non-zero cells: runs of 8 zeros are filled.
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                let mut value = sum.abs().min(1.0);
                for (a8, c8) in acc.chunks_mut(8).zip(cov.chunks_mut(8)) {
                    // Any bit but the sign: a non-zero cell.
                    if a8.iter().fold(0, |nz, &a| nz | a.to_bits() << 1) != 0 {
                        for (a, c) in a8.iter_mut().zip(c8) {
                            sum += *a;
                            *a = 0.0;
                            value = sum.abs().min(1.0);
                            *c = value;
                            (lo, hi) = (lo.min(value), hi.max(value));
                        }
                    } else {
                        c8.fill(value);
                        (lo, hi) = (lo.min(value), hi.max(value));
                    }
                }
                let first = cov[0];
                // Touched but constant (an image border, where sheets overlap) up to the
                // rounding of the sums: one value.
                if hi - first <= COVERAGE_TOLERANCE && first - lo <= COVERAGE_TOLERANCE {
                    block_cov[t] = first;
                    (lo_row, hi_row) = (lo_row.min(first), hi_row.max(first));
                    mask_clear(touched, t);
                } else {
                    block_cov[t] = f32::NAN;
                    any_explicit = true;
                }
                b = t + 1;
            }
            self.row_range[y] = if any_explicit {
                [f32::NAN; 2]
            } else {
                [lo_row, hi_row]
            };
        }
    }

    /// Marks the blocks the blur changes in `dirty`, and fills `tmp` with the horizontal
    /// pass over the blocks the vertical pass of those reads.
    fn blur(&mut self) {
        let (w, h, words, nb) = (self.width, self.height, self.words, self.blocks);
        let r = self.kernel.len() / 2;
        let reach = r.div_ceil(BLOCK);
        // hmask (as scratch): blocks that are explicit, or constant and different from the
        // block below or a constant block beside.
        for y in 0..h {
            let row = &mut self.hmask[y * words..(y + 1) * words];
            row.copy_from_slice(&self.explicit[y * words..(y + 1) * words]);
            let bc = &self.block_cov[y * nb..(y + 1) * nb];
            // Rows of blocks all within the tolerance (most rows) need no comparisons.
            let [lo, hi] = self.row_range[y];
            let flat = hi - lo <= COVERAGE_TOLERANCE;
            if !flat {
                for (i, pair) in bc.windows(2).enumerate() {
                    // False for NaN: explicit blocks are in already.
                    if (pair[0] - pair[1]).abs() > COVERAGE_TOLERANCE {
                        mask_set(row, i);
                        mask_set(row, i + 1);
                    }
                }
            }
            let flat_below = |[l, u]: [f32; 2]| flat && u.max(hi) - l.min(lo) <= COVERAGE_TOLERANCE;
            if y + 1 < h && !flat_below(self.row_range[y + 1]) {
                let (a, b) = (
                    &self.block_cov[y * nb..(y + 1) * nb],
                    &self.block_cov[(y + 1) * nb..(y + 2) * nb],
                );
                for (i, (x, z)) in a.iter().zip(b).enumerate() {
                    if (x - z).abs() > COVERAGE_TOLERANCE {
                        mask_set(row, i);
                    }
                }
            }
        }
        // dirty: within the kernel of such a block.
        for y in 0..h {
            let (lo, hi) = (y.saturating_sub(r), (y + r).min(h - 1));
            let dirty = &mut self.dirty[y * words..(y + 1) * words];
            dirty.fill(0);
            for yy in lo..=hi {
                for (d, &s) in dirty
                    .iter_mut()
                    .zip(&self.hmask[yy * words..(yy + 1) * words])
                {
                    *d |= s;
                }
            }
            keep_below(dirty, nb);
            dilate(dirty, reach, nb);
        }
        // hmask: blocks of the horizontal pass, the rows the vertical pass reads.
        for y in 0..h {
            let (lo, hi) = (y.saturating_sub(r), (y + r).min(h - 1));
            let row = &mut self.hmask[y * words..(y + 1) * words];
            row.fill(0);
            for yy in lo..=hi {
                for (d, &s) in row
                    .iter_mut()
                    .zip(&self.dirty[yy * words..(yy + 1) * words])
                {
                    *d |= s;
                }
            }
        }
        for y in 0..h {
            let hrow = &self.hmask[y * words..(y + 1) * words];
            let cov = &mut self.cov[y * w..(y + 1) * w];
            let explicit = &self.explicit[y * words..(y + 1) * words];
            let block_cov = &self.block_cov[y * nb..(y + 1) * nb];
            // Constant blocks the horizontal pass reads get their value per pixel.
            for_each_run(hrow, nb, |b0, b1, set| {
                if !set {
                    return;
                }
                let (c0, c1) = (b0.saturating_sub(reach), (b1 + reach).min(nb));
                for (b, &value) in block_cov.iter().enumerate().take(c1).skip(c0) {
                    if !mask_get(explicit, b) {
                        let (x0, x1) = (b * BLOCK, ((b + 1) * BLOCK).min(w));
                        cov[x0..x1].fill(value);
                    }
                }
            });
            let tmp = &mut self.tmp[y * w..(y + 1) * w];
            let kernel = &self.kernel;
            for_each_run(hrow, nb, |b0, b1, set| {
                if set {
                    let (x0, x1) = (b0 * BLOCK, (b1 * BLOCK).min(w));
                    blur_row(cov, &mut tmp[x0..x1], x0, kernel);
                }
            });
        }
    }
}

/// The horizontal pass of the separable Gaussian blur on pixels `x0..x0 + dst.len()` of
/// `row`, clamping at the borders; sums in kernel order.
#[inline(never)]
fn blur_row(row: &[f32], dst: &mut [f32], x0: usize, kernel: &[f32]) {
    let (w, r) = (row.len(), kernel.len() / 2);
    let x1 = x0 + dst.len();
    // Pixels whose kernel stays inside the row.
    let inner_lo = r.clamp(x0, x1);
    let inner_hi = w.saturating_sub(r).clamp(inner_lo, x1);
    let (left, rest) = dst.split_at_mut(inner_lo - x0);
    let (inner, right) = rest.split_at_mut(inner_hi - inner_lo);
    inner.fill(0.0);
    for (k, &kv) in kernel.iter().enumerate().filter(|_| inner_hi > inner_lo) {
        let src = &row[inner_lo + k - r..inner_hi + k - r];
        for (d, &s) in inner.iter_mut().zip(src) {
            *d += kv * s;
        }
    }
    for (part, start) in [(left, x0), (right, inner_hi)] {
        for (i, d) in part.iter_mut().enumerate() {
            let x = start + i;
            let mut s = 0.0;
            for (k, &kv) in kernel.iter().enumerate() {
                s += kv * row[(x + k).saturating_sub(r).min(w - 1)];
            }
            *d = s;
        }
    }
}

/// `x.round().clamp(0.0, 255.0) as u8` (except for a tie lost in the sum below 0.5), in a
/// form that vectorises: `as` saturates and truncates, which is the floor for `x >= -0.5`.
fn grey(x: f32) -> u8 {
    (x + 0.5) as u8
}

/// Grey level `x` (`0..=382.5`, up to 255 at 1.5 times exposure) in fixed point with
/// `FRAC_BITS` fractional bits, rounded to an even value (1/16 grey level), plus one half
/// for rounding the result of [`noisy_level`]. Noise samples are odd, so no sum is a tie.
fn fixed_level(x: f32) -> i16 {
    // Rounded to the nearest integer by adding 1.5 * 2^23, which leaves it in the low bits
    // of the mantissa: an add and an integer subtract, where `as` would also test for NaN
    // and overflow (which cannot occur here) and not vectorise as well.
    const MAGIC: f32 = 12_582_912.0;
    let half_units =
        (x * (1 << (FRAC_BITS - 1)) as f32 + MAGIC).to_bits() as i32 - MAGIC.to_bits() as i32;
    2 * half_units as i16 + (1 << (FRAC_BITS - 1))
}

// The per-pixel loops below are functions of their own, not inlined: so their slices are
// known not to overlap and they vectorise without run-time checks.

/// `out = clamp(round(light + contrast * cov ± noise), 0, 255)`, see [`noisy_level`].
#[inline(never)]
fn noisy_pixels(
    cov: &[f32],
    light: f32,
    contrast: f32,
    noise: &[i16],
    negate: bool,
    out: &mut [u8],
) {
    let pixels = out.iter_mut().zip(cov).zip(noise);
    if negate {
        for ((o, &c), &n) in pixels {
            *o = noisy_grey(fixed_level(light + contrast * c).wrapping_sub(n));
        }
    } else {
        for ((o, &c), &n) in pixels {
            *o = noisy_grey(fixed_level(light + contrast * c).wrapping_add(n));
        }
    }
}

/// `out = clamp(round(level ± noise), 0, 255)` in fixed point; never overflows, since
/// levels are below 12300 and noise samples within 19201 (see [`noise_table`]).
#[inline(never)]
fn noisy_level(level: i16, noise: &[i16], negate: bool, out: &mut [u8]) {
    if negate {
        for (o, &n) in out.iter_mut().zip(noise) {
            *o = noisy_grey(level.wrapping_sub(n));
        }
    } else {
        for (o, &n) in out.iter_mut().zip(noise) {
            *o = noisy_grey(level.wrapping_add(n));
        }
    }
}

/// `out = grey(light + contrast * cov)`.
#[inline(never)]
fn grey_pixels(cov: &[f32], light: f32, contrast: f32, out: &mut [u8]) {
    for (o, &c) in out.iter_mut().zip(cov) {
        *o = grey(light + contrast * c);
    }
}

/// The vertical pass of the separable blur at row `y`, pixels `x0..x0 + dst.len()`, from
/// the horizontal pass `tmp` (rows of `w`), clamping at the borders; sums in kernel order.
#[inline(never)]
fn vertical_blur(tmp: &[f32], w: usize, y: usize, x0: usize, kernel: &[f32], dst: &mut [f32]) {
    let (r, h) = (kernel.len() / 2, tmp.len() / w);
    dst.fill(0.0);
    for (k, &kv) in kernel.iter().enumerate() {
        let yi = (y + k).saturating_sub(r).min(h - 1);
        let src = &tmp[yi * w + x0..yi * w + x0 + dst.len()];
        for (d, &t) in dst.iter_mut().zip(src) {
            *d += kv * t;
        }
    }
}

fn noisy_grey(fixed: i16) -> u8 {
    (fixed >> FRAC_BITS).clamp(0, 255) as u8
}

/// The table of Gaussian pixel noise, `rows` rows of `slot` samples of standard deviation
/// `noise_sigma`, cut at 6 sigma, in units of `2^-FRAC_BITS` grey levels: each sample is
/// the odd value in the middle of its 1/16 grey level, so at most 6 * 100 * 32 + 1 = 19201;
/// seeded by `seed` alone. Empty without noise.
fn noise_table(params: &RenderParams, slot: usize, rows: usize) -> Vec<i16> {
    if params.noise_sigma <= 0.0 {
        return Vec::new();
    }
    // A key of its own, apart from the per-frame streams of `seed_from_u64(seed)`.
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&params.seed.to_le_bytes());
    key[8..24].copy_from_slice(b"edge_servo noise");
    let mut rng = ChaCha8Rng::from_seed(key);
    let scale = params.noise_sigma * f64::from(1u32 << (FRAC_BITS - 1));
    (0..slot * rows)
        .map(|_| {
            let n: f64 = rng.sample(StandardNormal);
            2 * (n.clamp(-6.0, 6.0) * scale).floor() as i16 + 1
        })
        .collect()
}

fn mask_get(mask: &[u64], b: usize) -> bool {
    mask[b / 64] >> (b % 64) & 1 == 1
}

fn mask_set(mask: &mut [u64], b: usize) {
    mask[b / 64] |= 1 << (b % 64);
}

fn mask_clear(mask: &mut [u64], b: usize) {
    mask[b / 64] &= !(1 << (b % 64));
}

/// Calls `f(b0, b1, set)` for each maximal run `b0..b1` of blocks below `n` that are all set
/// or all clear in `mask`, in order.
fn for_each_run(mask: &[u64], n: usize, mut f: impl FnMut(usize, usize, bool)) {
    let mut b = 0;
    while b < n {
        let set = mask_get(mask, b);
        let e = next_with(mask, b + 1, n, !set);
        f(b, e, set);
        b = e;
    }
}

/// Calls `f(c0, c1, value)` for each maximal run `c0..c1` within `b0..b1` of blocks of the
/// same coverage `value` (bit for bit): a touched block of one value may start a new value
/// where an edge runs along its left side.
fn for_each_value(block_cov: &[f32], b0: usize, b1: usize, mut f: impl FnMut(usize, usize, f32)) {
    let mut c0 = b0;
    while c0 < b1 {
        let value = block_cov[c0];
        let c1 = (c0 + 1..b1)
            .find(|&c| block_cov[c].to_bits() != value.to_bits())
            .unwrap_or(b1);
        f(c0, c1, value);
        c0 = c1;
    }
}

/// The first block from `from` below `n` whose bit is `bit`, or `n`.
fn next_with(mask: &[u64], from: usize, n: usize, bit: bool) -> usize {
    let mut i = from;
    while i < n {
        let wi = i / 64;
        let word = if bit { mask[wi] } else { !mask[wi] } & (!0u64 << (i % 64));
        if word != 0 {
            return (wi * 64 + word.trailing_zeros() as usize).min(n);
        }
        i = (wi + 1) * 64;
    }
    n
}

/// Sets every block within `reach` blocks of a set block (bits from `n` on must be clear);
/// clears the bits from `n` on.
fn dilate(mask: &mut [u64], reach: usize, n: usize) {
    for _ in 0..reach {
        let mut prev = 0u64;
        for i in 0..mask.len() {
            let cur = mask[i];
            let next = mask.get(i + 1).copied().unwrap_or(0);
            mask[i] = cur | cur << 1 | prev >> 63 | cur >> 1 | next << 63;
            prev = cur;
        }
    }
    keep_below(mask, n);
}

/// Clears the bits of blocks `n..`.
fn keep_below(mask: &mut [u64], n: usize) {
    let full = n / 64;
    if let Some(w) = mask.get_mut(full) {
        *w &= (1u64 << (n % 64)) - 1;
    }
    for w in mask.iter_mut().skip(full + 1) {
        *w = 0;
    }
}

/// The scan converter's target: signed area differences and the blocks written.
struct Raster<'a> {
    acc: &'a mut [f32],
    touched: &'a mut [u64],
    words: usize,
    w: usize,
    h: usize,
}

impl Raster<'_> {
    /// [`accumulate_edge`], marking the blocks it writes.
    fn edge(&mut self, a: [f64; 2], b: [f64; 2]) {
        let (words, touched) = (self.words, &mut *self.touched);
        accumulate_edge(self.acc, self.w + 2, self.w, self.h, a, b, |row, i0, i1| {
            let mask = &mut touched[row * words..(row + 1) * words];
            for blk in i0 / BLOCK..=i1 / BLOCK {
                mask_set(mask, blk);
            }
        });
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
/// the prefix sum along each row gives the covered fraction of each pixel. Calls
/// `written(row, first, last)` with the cells `first..=last` it adds to in each row.
fn accumulate_edge(
    acc: &mut [f32],
    stride: usize,
    w: usize,
    h: usize,
    a: [f64; 2],
    b: [f64; 2],
    mut written: impl FnMut(usize, usize, usize),
) {
    // Horizontal, or on the right border: it adds nothing to the prefix sums of the pixels.
    if a[1] == b[1] || a[0] >= w as f64 && b[0] >= w as f64 {
        return;
    }
    let (dir, top, bottom) = if a[1] < b[1] {
        (1.0, a, b)
    } else {
        (-1.0, b, a)
    };
    let dxdy = (bottom[0] - top[0]) / (bottom[1] - top[1]);
    // All coordinates are >= 0: `as usize` is the floor (and no call into libm).
    let first = top[1].max(0.0) as i64 as usize;
    let last = ceil_usize(bottom[1]).min(h);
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
        let i0 = lo as i64 as usize;
        let i1 = ceil_usize(hi).max(i0);
        if i1 <= i0 + 1 {
            // Within one pixel: it is covered right of the segment's mean x.
            let xm = 0.5 * (lo + hi) - i0 as f64;
            line[i0] += (d * (1.0 - xm)) as f32;
            line[i0 + 1] += (d * xm) as f32;
            written(row, i0, i0 + 1);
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
            written(row, i0, i1);
        }
    }
}

/// `x.max(0).ceil()` as an index (through i64, which converts in one instruction).
fn ceil_usize(x: f64) -> usize {
    let t = x.max(0.0) as i64;
    (t + i64::from((t as f64) < x)) as usize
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
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            accumulate_edge(&mut acc, stride, w, h, a, b, |_, _, _| {});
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
                let covered: f64 = (0..480).map(|v| r.coverage(u, v) as f64).sum();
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

    /// The whole-frame computation the block shortcuts must agree with: the prefix sum over
    /// every cell, the separable blur over every pixel, the noise-free grey levels (same
    /// exposure gain as `render`). Returns coverage and image.
    fn reference(
        r: &mut Renderer,
        layout: &Layout,
        pose: &Isometry3<f64>,
        frame: u64,
    ) -> (Vec<f32>, Vec<u8>) {
        let (w, h) = (r.width, r.height);
        let stride = w + 2;
        r.scan_convert(layout, pose);
        let mut cov = vec![0.0f32; w * h];
        for (row, c) in r.acc.chunks_exact(stride).zip(cov.chunks_exact_mut(w)) {
            let mut sum = 0.0f32;
            for (ci, &a) in c.iter_mut().zip(row) {
                sum += a;
                *ci = sum.abs().min(1.0);
            }
        }
        r.acc.fill(0.0);
        r.explicit.fill(0);
        let blurred = if r.kernel.len() > 1 {
            let (mut tmp, mut dst) = (vec![0.0; w * h], vec![0.0; w * h]);
            full_blur(&cov, &mut tmp, &mut dst, w, h, &r.kernel);
            dst
        } else {
            cov.clone()
        };
        let (_, light, contrast) = r.params.exposure(frame);
        let img = blurred
            .iter()
            .map(|&c| (light + contrast * c).round().clamp(0.0, 255.0) as u8)
            .collect();
        (cov, img)
    }

    /// Separable Gaussian blur of `src` into `dst`, clamping at the borders.
    fn full_blur(
        src: &[f32],
        tmp: &mut [f32],
        dst: &mut [f32],
        w: usize,
        h: usize,
        kernel: &[f32],
    ) {
        let r = kernel.len() / 2;
        for (srow, trow) in src.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
            for (x, t) in trow.iter_mut().enumerate() {
                let mut s = 0.0;
                for (k, &kv) in kernel.iter().enumerate() {
                    s += kv * srow[(x + k).saturating_sub(r).min(w - 1)];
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

    fn shipped(name: &str) -> Layout {
        Layout::load(format!(
            "{}/params/layouts/{name}.yaml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap()
    }

    #[test]
    fn block_shortcuts_match_the_whole_frame_computation() {
        // Layouts, poses, distortion and odd image sizes; without noise the image must be the
        // whole-frame one: coverage to its rounding error, grey levels exactly (blurred: a
        // level whose whole-frame value is within a rounding error of a tie may go either way).
        let distorted = CameraIntrinsics {
            d: vec![-0.15, 0.03, 0.0005, -0.0008, 0.0],
            ..Default::default()
        };
        let odd = CameraIntrinsics {
            width: 203,
            height: 97,
            k: [300.0, 0.0, 101.0, 0.0, 300.0, 48.0, 0.0, 0.0, 1.0],
            ..Default::default()
        };
        let params = [
            RenderParams::default(),
            RenderParams {
                blur_sigma: 0.6,
                exposure_jitter: 0.03,
                seed: 3,
                ..Default::default()
            },
            RenderParams {
                blur_sigma: 1.7,
                light: 230.0,
                dark: 17.0,
                ..Default::default()
            },
            RenderParams {
                blur_sigma: 10.0,
                ..Default::default()
            },
        ];
        let layouts = [shipped("sheets"), shipped("curve"), shipped("step")];
        let mut compared = 0;
        for intr in [CameraIntrinsics::default(), distorted, odd] {
            let camera = CameraModel::new(intr).unwrap();
            let (w, h) = (camera.width() as usize, camera.height() as usize);
            for p in &params {
                let mut r = Renderer::new(camera.clone(), p.clone()).unwrap();
                let mut img = vec![0u8; w * h];
                for (i, layout) in layouts.iter().enumerate() {
                    // At y = -0.1 the steps of `step` are at the image centre: its vertical
                    // edges lie on a block boundary.
                    for (frame, (y, turn)) in [(-0.3, 0.0), (-0.1, 0.0), (-0.05, 0.4), (0.17, 0.8)]
                        .into_iter()
                        .enumerate()
                    {
                        let x = layout.edge().x_at(y).unwrap() + 0.01 * i as f64;
                        let mut pose = nominal_camera_pose(&Point3::new(x, y, 0.0));
                        pose.rotation *=
                            nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, turn);
                        let (cov, expected) = reference(&mut r, layout, &pose, frame as u64);
                        r.render(layout, &pose, frame as u64, &mut img).unwrap();
                        for v in 0..h {
                            for u in 0..w {
                                let (c, e) = (r.coverage(u, v), cov[v * w + u]);
                                assert!((c - e).abs() <= COVERAGE_TOLERANCE, "({u}, {v}) {c} {e}");
                            }
                        }
                        let diff = img.iter().zip(&expected).filter(|(a, b)| a != b).count();
                        let max = img
                            .iter()
                            .zip(&expected)
                            .map(|(&a, &b)| a.abs_diff(b))
                            .max()
                            .unwrap();
                        if p.blur_sigma == 0.0 {
                            assert_eq!(diff, 0);
                        } else {
                            assert!(max <= 1 && diff * 10_000 < w * h, "{diff} differ");
                        }
                        compared += 1;
                    }
                }
            }
        }
        assert_eq!(compared, 3 * 4 * 3 * 4);
    }

    /// A table out of view: every pixel is `light` plus noise.
    fn flat_frames(params: RenderParams, frames: u64) -> Vec<Vec<f64>> {
        let camera = CameraModel::new(CameraIntrinsics::default()).unwrap();
        let mut r = Renderer::new(camera, params).unwrap();
        let pose = nominal_camera_pose(&Point3::new(0.65, 0.0, 0.0));
        let mut img = vec![0u8; 640 * 480];
        (0..frames)
            .map(|f| {
                r.render(&half_plane(2.0), &pose, f, &mut img).unwrap();
                img.iter().map(|&p| f64::from(p)).collect()
            })
            .collect()
    }

    /// Correlation of `a[i]` and `b[i]` over the pairs `i`.
    fn correlation(pairs: impl Iterator<Item = (f64, f64)> + Clone) -> f64 {
        let n = pairs.clone().count() as f64;
        let (ma, mb) = pairs
            .clone()
            .fold((0.0, 0.0), |(x, y), (a, b)| (x + a / n, y + b / n));
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for (a, b) in pairs {
            sab += (a - ma) * (b - mb);
            saa += (a - ma) * (a - ma);
            sbb += (b - mb) * (b - mb);
        }
        sab / (saa * sbb).sqrt()
    }

    #[test]
    fn table_noise_has_the_sigma_and_no_correlation() {
        let (w, h) = (640, 480);
        for sigma in [0.7, 2.5, 10.0] {
            let frames = flat_frames(
                RenderParams {
                    light: 128.0,
                    noise_sigma: sigma,
                    seed: 11,
                    ..Default::default()
                },
                4,
            );
            let all = || frames.iter().flatten().copied();
            let n = (4 * w * h) as f64;
            let mean = all().sum::<f64>() / n;
            let var = all().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
            // Rounding to whole grey levels adds 1/12.
            let expected = sigma * sigma + 1.0 / 12.0;
            assert!(
                (mean - 128.0).abs() < 0.01 * sigma,
                "sigma {sigma}: mean {mean}"
            );
            assert!(
                (var / expected - 1.0).abs() < 0.01,
                "sigma {sigma}: var {var}"
            );
            for f in &frames {
                let px = |u: usize, v: usize| f[v * w + u];
                let right = (0..h).flat_map(|v| (0..w - 1).map(move |u| (u, v)));
                let below = (0..h - 1).flat_map(|v| (0..w).map(move |u| (u, v)));
                let diagonal = (0..h - 1).flat_map(|v| (0..w - 1).map(move |u| (u, v)));
                for (name, rho) in [
                    (
                        "row",
                        correlation(right.clone().map(|(u, v)| (px(u, v), px(u + 1, v)))),
                    ),
                    (
                        "column",
                        correlation(below.map(|(u, v)| (px(u, v), px(u, v + 1)))),
                    ),
                    (
                        "diagonal",
                        correlation(diagonal.map(|(u, v)| (px(u, v), px(u + 1, v + 1)))),
                    ),
                    (
                        "lag 2",
                        correlation(
                            right
                                .filter(|&(u, _)| u + 2 < w)
                                .map(|(u, v)| (px(u, v), px(u + 2, v))),
                        ),
                    ),
                ] {
                    assert!(rho.abs() < 0.01, "sigma {sigma}: {name} correlation {rho}");
                }
                // Means of rows and of columns spread as much as independent pixels' would.
                let row_means: Vec<f64> = (0..h)
                    .map(|v| (0..w).map(|u| px(u, v)).sum::<f64>() / w as f64)
                    .collect();
                let col_means: Vec<f64> = (0..w)
                    .map(|u| (0..h).map(|v| px(u, v)).sum::<f64>() / h as f64)
                    .collect();
                for (name, means, per) in [("row", row_means, w), ("column", col_means, h)] {
                    let m = means.iter().sum::<f64>() / means.len() as f64;
                    let v = means.iter().map(|x| (x - m).powi(2)).sum::<f64>()
                        / (means.len() - 1) as f64;
                    let ratio = v / (expected / per as f64);
                    assert!(
                        (0.75..1.33).contains(&ratio),
                        "sigma {sigma}: {name} means {ratio}"
                    );
                }
            }
            // The same pixel in two frames.
            for (a, b) in [(0, 1), (1, 2), (0, 3)] {
                let rho = correlation(frames[a].iter().copied().zip(frames[b].iter().copied()));
                assert!(rho.abs() < 0.01, "sigma {sigma}: frames {a}, {b}: {rho}");
            }
        }
    }

    #[test]
    fn large_noise_saturates_without_wrapping() {
        for light in [0.0, 255.0] {
            let frames = flat_frames(
                RenderParams {
                    light,
                    dark: 255.0 - light,
                    noise_sigma: 100.0,
                    ..Default::default()
                },
                3,
            );
            for f in &frames {
                // Half the pixels clip at the level's end of the range, and the far end is
                // reached only beyond 2.5 sigma.
                let at_level = f.iter().filter(|&&x| x == light).count() as f64 / f.len() as f64;
                let far = f.iter().filter(|&&x| (x - light).abs() > 250.0).count() as f64
                    / f.len() as f64;
                assert!((0.49..0.52).contains(&at_level), "{at_level}");
                assert!(far < 0.02, "{far}");
            }
        }
    }

    #[test]
    fn fixed_point_extremes_do_not_wrap() {
        // The brightest level (255 at 1.5 times exposure) and the darkest, with the largest
        // noise samples of sigma 100 either way.
        let max_noise = 6 * 100 * (1 << FRAC_BITS) + 1;
        for level in [382.5, 0.0] {
            let expected = [255, 0];
            let n = [max_noise as i16, -max_noise as i16];
            let mut out = [0u8; 2];
            noisy_level(fixed_level(level), &n, false, &mut out);
            assert_eq!(out, expected);
            noisy_level(fixed_level(level), &n, true, &mut out);
            assert_eq!(out, [expected[1], expected[0]]);
            noisy_pixels(&[0.0; 2], level, 0.0, &n, false, &mut out);
            assert_eq!(out, expected);
        }
        assert_eq!(fixed_level(127.45) >> FRAC_BITS, 127);
        assert_eq!(fixed_level(127.55) >> FRAC_BITS, 128);
    }

    proptest! {
        #[test]
        fn block_masks(bits in proptest::collection::vec(any::<bool>(), 1..200), reach in 0usize..4) {
            let n = bits.len();
            let words = (n + 3).div_ceil(64);
            let mut mask = vec![0u64; words];
            for (i, &b) in bits.iter().enumerate() {
                if b {
                    mask_set(&mut mask, i);
                }
            }
            // Stray bits past n are ignored by the runs.
            mask_set(&mut mask, n + 2);
            let mut runs = Vec::new();
            for_each_run(&mask, n, |b0, b1, set| runs.push((b0, b1, set)));
            let mut i = 0;
            for (k, &(b0, b1, set)) in runs.iter().enumerate() {
                prop_assert_eq!(b0, i);
                prop_assert!(b1 > b0);
                prop_assert!(bits[b0..b1].iter().all(|&b| b == set));
                if k > 0 {
                    prop_assert_ne!(runs[k - 1].2, set);
                }
                i = b1;
            }
            prop_assert_eq!(i, n);
            keep_below(&mut mask, n);
            dilate(&mut mask, reach, n);
            for j in 0..words * 64 {
                let expected = j < n
                    && (j.saturating_sub(reach)..=(j + reach).min(n - 1)).any(|k| bits[k]);
                prop_assert_eq!(mask_get(&mask, j), expected, "bit {}", j);
            }
        }
    }
}
