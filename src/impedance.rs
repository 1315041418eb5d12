//! The impedance filter of section 3 of the paper: from the sensed path relative to the reference
//! motion, `u(i) = x_a(k) + s(k+i|k) - s_r - x_r(k+i)` for the steps i of the horizon, it
//! computes the desired path relative to the reference, `x(i) = x_d(k+i) - x_r(k+i)`, per
//! base-frame axis with that axis's own E, D [s] and M [s^2]:
//!
//! - `explicit`: E = I, D = M = 0, the sensed path itself.
//! - `impedance` (section 3.1): eq. (6), `E x(i) + D/(2 T0) (x(i+1) - x(i-1)) + M/T0^2 (x(i+1) -
//!   2 x(i) + x(i-1)) = u(i)`. Solved as a two-point boundary problem it explodes (its roots lie
//!   inside the unit circle, so an end mismatch grows backwards by up to 4e8 over 25 steps, see
//!   `shared/notes/impedance-numerics.md`). It is therefore run as the recurrence it is, forward
//!   from the initial conditions x(-2), x(-1) (the desired values of the last two cycles), using
//!   u(-1) .. u(n_i - 1). This is stable and shows the delay of about D the paper reports.
//! - `modified` (section 3.2): eqs. (8) to (10), `E (x(i) - u(i))`, `D/(2 T0) (x(i+1) - x(i-1))`
//!   and `M/T0^2 (x(i+1) - 2 x(i) + x(i-1))` minimised together in the least squares sense over
//!   x(0) .. x(n_i), with the initial conditions x(-2), x(-1) and the end conditions x(l) =
//!   u(l) for l > n_i (section 3.3; the sensed path is extended linearly beyond the horizon).
//!
//! All three are linear, so each reduces to a matrix of filter coefficients, computed once for
//! given n_i, E, D, M, T0 (section 3.3) and applied every cycle as one matrix-vector product per
//! axis. The output covers the whole horizon x(0) .. x(n_i); a caller that needs fewer rows
//! (the feedforward needs n_d + 1) passes a shorter output and pays only for those.
//!
//! Input layout of every update: `u(-1), u(0), ..., u(n_i), x(-2), x(-1)` (n_i + 4 values per
//! axis); output: `x(0) .. x(n_d)`. Units: metres, seconds.
//!
//! ```
//! use edge_servo::impedance::{ImpedanceFilter, ImpedanceParams, Method};
//! use nalgebra::Vector3;
//! let mut p = ImpedanceParams::default();
//! p.method = Method::Modified;
//! let mut filter = ImpedanceFilter::new(&p).unwrap();
//! // The edge runs 5 mm beside the reference, and so did the desired path: it stays there.
//! let sensed = vec![Vector3::new(0.005, 0.0, 0.0); p.n_i + 2];
//! let history = [Vector3::new(0.005, 0.0, 0.0); 2];
//! let mut out = vec![Vector3::zeros(); p.n_d + 1];
//! filter.update(&sensed, &history, &mut out);
//! assert!((out[0].x - 0.005).abs() < 1e-12);
//! ```

use nalgebra::{DMatrix, Vector3};
use serde::{Deserialize, Serialize};

/// The three ways of turning the sensed path into the desired one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// E = I, D = M = 0: follow the sensed path.
    Explicit,
    /// Section 3.1: the impedance law of eq. (6).
    Impedance,
    /// Section 3.2: eqs. (8) to (10) in the least squares sense.
    Modified,
    /// Not the paper's: the peer it is compared with, Ruckig (time-optimal and jerk-limited,
    /// per axis) towards the sensed edge of the current step, without the preview
    /// ([`crate::ruckig_tracking`]). D and M are not used. Needs the `ruckig` feature.
    Ruckig,
}

impl Method {
    /// The parameter value (`explicit`, `impedance`, `modified`).
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Explicit => "explicit",
            Method::Impedance => "impedance",
            Method::Modified => "modified",
            Method::Ruckig => "ruckig",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = ImpedanceError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "explicit" => Ok(Method::Explicit),
            "impedance" => Ok(Method::Impedance),
            "modified" => Ok(Method::Modified),
            "ruckig" => Ok(Method::Ruckig),
            other => Err(ImpedanceError::UnknownMethod {
                method: other.into(),
            }),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Invalid filter parameters, with the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImpedanceError {
    /// The method string is not `explicit`, `impedance`, `modified` or `ruckig`.
    #[error("method '{method}' is not one of explicit, impedance, modified, ruckig")]
    UnknownMethod {
        /// The rejected string.
        method: String,
    },
    /// Method `ruckig` in a build without the `ruckig` feature.
    #[error("method 'ruckig' is not in this build (cargo feature `ruckig`)")]
    RuckigNotBuilt,
    /// E, D or M of one axis is not finite or outside its allowed range.
    #[error("{name}[{axis}] = {value} must be {expected}")]
    Range {
        /// Parameter name: `E`, `D` or `M`.
        name: &'static str,
        /// Base-frame axis (0 = x, 1 = y, 2 = z).
        axis: usize,
        /// The rejected value.
        value: f64,
        /// Allowed range, as text with unit.
        expected: &'static str,
    },
    /// The control cycle T0 [s] is not finite or outside (0, 0.1].
    #[error("cycle_time = {0} s must be in (0, 0.1]")]
    CycleTime(f64),
    /// n_d is 0, or n_i is below n_d or above 2000.
    #[error("n_d = {n_d} must be at least 1 and n_i = {n_i} at least n_d (and at most 2000)")]
    Horizon {
        /// Horizon of the sensed path [cycles].
        n_i: usize,
        /// Preview horizon of the feedforward [cycles].
        n_d: usize,
    },
    /// With method `impedance`, an axis with D or M non-zero has D = 0 or M <= E T0^2 / 4, so
    /// the forward recurrence of eq. (6) would diverge.
    #[error(
        "impedance (section 3.1) on axis {axis} with D = {d} s, M = {m} s^2 is not a stable \
         recurrence: it needs D > 0 and M > E T0^2 / 4 = {m_min:.3e} s^2 (or D = M = 0)"
    )]
    Unstable {
        /// Base-frame axis (0 = x, 1 = y, 2 = z).
        axis: usize,
        /// Damping D of that axis [s].
        d: f64,
        /// Inertia M of that axis [s^2].
        m: f64,
        /// Bound E T0^2 / 4 that M must exceed [s^2].
        m_min: f64,
    },
}

/// Parameters of the filter. Arrays are per base-frame axis x, y, z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ImpedanceParams {
    /// How the sensed path becomes the desired one: `explicit`, `impedance`, `modified`, or
    /// `ruckig` (the peer, for comparison).
    /// An axis with D = M = 0 passes u / E through whatever the method.
    pub method: Method,
    /// Stiffness weight E (dimensionless; 1 in the paper).
    #[serde(rename = "E")]
    pub e: [f64; 3],
    /// Damping D [s].
    #[serde(rename = "D")]
    pub d: [f64; 3],
    /// Inertia M [s^2].
    #[serde(rename = "M")]
    pub m: [f64; 3],
    /// Horizon of the sensed path [cycles].
    pub n_i: usize,
    /// Points of the desired trajectory the feedforward previews [cycles].
    pub n_d: usize,
    /// Control cycle T0 [s].
    pub cycle_time: f64,
}

impl Default for ImpedanceParams {
    fn default() -> Self {
        // The paper's second setting on x (the edge normal); y and z follow the reference.
        ImpedanceParams {
            method: Method::Modified,
            e: [1.0; 3],
            d: [0.06, 0.0, 0.0],
            m: [0.001, 0.0, 0.0],
            n_i: 25,
            n_d: 15,
            cycle_time: 0.012,
        }
    }
}

impl ImpedanceParams {
    /// Checks every value; the error names the parameter, the axis and the allowed range.
    pub fn validate(&self) -> Result<(), ImpedanceError> {
        if self.method == Method::Ruckig && !cfg!(feature = "ruckig") {
            return Err(ImpedanceError::RuckigNotBuilt);
        }
        if !(self.cycle_time.is_finite() && self.cycle_time > 0.0 && self.cycle_time <= 0.1) {
            return Err(ImpedanceError::CycleTime(self.cycle_time));
        }
        if self.n_d < 1 || self.n_i < self.n_d || self.n_i > 2000 {
            return Err(ImpedanceError::Horizon {
                n_i: self.n_i,
                n_d: self.n_d,
            });
        }
        for axis in 0..3 {
            let (e, d, m) = (self.e[axis], self.d[axis], self.m[axis]);
            let range = |name, value: f64, ok: bool, expected| {
                if ok {
                    Ok(())
                } else {
                    Err(ImpedanceError::Range {
                        name,
                        axis,
                        value,
                        expected,
                    })
                }
            };
            range("E", e, e.is_finite() && e > 0.0 && e <= 1e3, "in (0, 1000]")?;
            range(
                "D",
                d,
                d.is_finite() && (0.0..=10.0).contains(&d),
                "in [0, 10] s",
            )?;
            range(
                "M",
                m,
                m.is_finite() && (0.0..=10.0).contains(&m),
                "in [0, 10] s^2",
            )?;
            if self.method == Method::Impedance && !(d == 0.0 && m == 0.0) {
                let t = self.cycle_time;
                let m_min = e * t * t / 4.0;
                if !(d > 0.0 && m > m_min) {
                    return Err(ImpedanceError::Unstable { axis, d, m, m_min });
                }
            }
        }
        Ok(())
    }
}

/// The precomputed filter.
#[derive(Debug, Clone, PartialEq)]
pub struct ImpedanceFilter {
    params: ImpedanceParams,
    /// Per axis, row-major (n_i + 1) x (n_i + 4) coefficients.
    coeffs: [Vec<f64>; 3],
    /// One axis's inputs, reused every update.
    input: Vec<f64>,
}

impl ImpedanceFilter {
    /// Validates the parameters and computes the filter coefficients.
    pub fn new(params: &ImpedanceParams) -> Result<Self, ImpedanceError> {
        params.validate()?;
        let coeffs = std::array::from_fn(|axis| {
            let (e, d, m) = (params.e[axis], params.d[axis], params.m[axis]);
            let full = match params.method {
                _ if d == 0.0 && m == 0.0 => explicit(params.n_i, e),
                // Ruckig replaces the filter (the trajectory generator calls it instead).
                Method::Explicit | Method::Ruckig => explicit(params.n_i, 1.0),
                Method::Impedance => impedance(params.n_i, e, d, m, params.cycle_time),
                Method::Modified => modified(params.n_i, e, d, m, params.cycle_time),
            };
            // Row-major, so one output row is one contiguous dot product.
            let mut rows = Vec::with_capacity(full.nrows() * full.ncols());
            for r in 0..full.nrows() {
                rows.extend(full.row(r).iter());
            }
            rows
        });
        Ok(ImpedanceFilter {
            params: params.clone(),
            coeffs,
            input: vec![0.0; params.n_i + 4],
        })
    }

    /// The parameters it was built from.
    pub fn params(&self) -> &ImpedanceParams {
        &self.params
    }

    /// Number of input values per axis: u(-1) .. u(n_i), x(-2), x(-1).
    pub fn inputs(&self) -> usize {
        self.params.n_i + 4
    }

    /// One cycle: `sensed` holds u(-1) .. u(n_i) (n_i + 2 vectors), `history` x(-2), x(-1), all
    /// relative to the reference; `out` receives x(0) .. x(out.len() - 1), at most n_i + 1 rows.
    /// Extra sensed entries are ignored and missing ones read as the last one given, so a length
    /// mistake cannot panic the loop.
    pub fn update(
        &mut self,
        sensed: &[Vector3<f64>],
        history: &[Vector3<f64>; 2],
        out: &mut [Vector3<f64>],
    ) {
        let n_in = self.params.n_i + 4;
        let n_sensed = self.params.n_i + 2;
        let last = sensed.last().copied().unwrap_or(history[1]);
        let rows = (self.params.n_i + 1).min(out.len());
        for axis in 0..3 {
            // Gather this axis's inputs contiguously so the dot products vectorise.
            let input = &mut self.input;
            for (c, slot) in input[..n_sensed].iter_mut().enumerate() {
                *slot = sensed.get(c).unwrap_or(&last)[axis];
            }
            input[n_sensed] = history[0][axis];
            input[n_sensed + 1] = history[1][axis];
            let coeffs = &self.coeffs[axis];
            for (r, o) in out.iter_mut().take(rows).enumerate() {
                let row = &coeffs[r * n_in..(r + 1) * n_in];
                o[axis] = row.iter().zip(input.iter()).map(|(w, x)| w * x).sum();
            }
        }
    }
}

/// Column of u(i) in the input vector.
fn col_u(i: isize) -> usize {
    (i + 1) as usize
}

/// x(i) = u(i) / E.
fn explicit(n_i: usize, e: f64) -> DMatrix<f64> {
    let mut f = DMatrix::zeros(n_i + 1, n_i + 4);
    for i in 0..=n_i {
        f[(i, col_u(i as isize))] = 1.0 / e;
    }
    f
}

/// Eq. (6) as a recurrence forward from x(-2), x(-1): the equation at step i gives x(i + 1).
fn impedance(n_i: usize, e: f64, d: f64, m: f64, t: f64) -> DMatrix<f64> {
    let n_in = n_i + 4;
    let (dd, mm) = (d / (2.0 * t), m / (t * t));
    let lead = dd + mm;
    // Each x(i) as a row of coefficients over the inputs.
    let mut x_prev2 = vec![0.0; n_in];
    x_prev2[n_i + 2] = 1.0;
    let mut x_prev = vec![0.0; n_in];
    x_prev[n_i + 3] = 1.0;
    let mut f = DMatrix::zeros(n_i + 1, n_in);
    for i in -1..(n_i as isize) {
        // lead x(i+1) + (E - 2 mm) x(i) + (mm - dd) x(i-1) = u(i)
        let mut next: Vec<f64> = x_prev
            .iter()
            .zip(&x_prev2)
            .map(|(a, b)| -((e - 2.0 * mm) * a + (mm - dd) * b) / lead)
            .collect();
        next[col_u(i)] += 1.0 / lead;
        let row = (i + 1) as usize;
        for (c, v) in next.iter().enumerate() {
            f[(row, c)] = *v;
        }
        x_prev2 = std::mem::replace(&mut x_prev, next);
    }
    f
}

/// Eqs. (8) to (10) in the least squares sense over x(0) .. x(n_i).
fn modified(n_i: usize, e: f64, d: f64, m: f64, t: f64) -> DMatrix<f64> {
    let n = n_i + 1; // unknowns
    let n_in = n_i + 4;
    // Every known value as a row over the inputs: x(-2), x(-1) are inputs; x(n_i + j) for j >= 1
    // extends the sensed path linearly: u(n_i) + j (u(n_i) - u(n_i - 1)).
    let known = |l: isize| -> Vec<f64> {
        let mut v = vec![0.0; n_in];
        match l {
            -2 => v[n_i + 2] = 1.0,
            -1 => v[n_i + 3] = 1.0,
            l => {
                let j = (l - n_i as isize) as f64;
                v[col_u(n_i as isize)] += 1.0 + j;
                v[col_u(n_i as isize - 1)] -= j;
            }
        }
        v
    };
    // Least squares: sum of w^2 (a . x_window - b)^2. Normal equations A x = B input.
    let mut a = DMatrix::<f64>::zeros(n, n);
    let mut b = DMatrix::<f64>::zeros(n, n_in);
    let mut add = |w: f64, terms: &[(isize, f64)], rhs: &[f64]| {
        // Split the terms into unknown x(0..n_i) and known ones.
        let mut unknown = Vec::new();
        let mut known_row = rhs.to_vec();
        for &(l, c) in terms {
            if (0..n as isize).contains(&l) {
                unknown.push((l as usize, c));
            } else {
                for (k, v) in known(l).iter().enumerate() {
                    known_row[k] -= c * v;
                }
            }
        }
        let w2 = w * w;
        for &(p, cp) in &unknown {
            for &(q, cq) in &unknown {
                a[(p, q)] += w2 * cp * cq;
            }
            for (k, v) in known_row.iter().enumerate() {
                b[(p, k)] += w2 * cp * v;
            }
        }
    };
    let zero = vec![0.0; n_in];
    for i in 0..n as isize {
        let mut rhs = vec![0.0; n_in];
        rhs[col_u(i)] = 1.0;
        add(e, &[(i, 1.0)], &rhs);
    }
    let (dd, mm) = (d / (2.0 * t), m / (t * t));
    // Velocity and acceleration terms wherever they touch an unknown: i = -1 .. n_i + 1.
    for i in -1..=(n as isize) {
        if dd > 0.0 {
            add(dd, &[(i + 1, 1.0), (i - 1, -1.0)], &zero);
        }
        if mm > 0.0 {
            add(mm, &[(i + 1, 1.0), (i, -2.0), (i - 1, 1.0)], &zero);
        }
    }
    // A is symmetric positive definite (E > 0 puts E^2 on its diagonal).
    let chol = a
        .cholesky()
        .expect("E^2 I + positive semidefinite terms is positive definite");
    chol.solve(&b)
}

/// Limits the Cartesian acceleration of a desired path (footnote 1 of the paper: accelerations
/// beyond the limit are scaled to the feasible value), per base axis, in place.
///
/// `history` holds the last two committed absolute positions, `path` the new positions for
/// steps 0.. of the horizon, `max_acceleration` the limit of each step (the last one holds for
/// any further steps). A path that can be followed exactly from the committed state without
/// exceeding the limit anywhere on the horizon is left alone. Otherwise the axis is replaced by
/// the path closest to it in the least squares sense whose every step keeps the limit, with its
/// velocity at the end of the horizon matched to the original's: a small quadratic programme
/// over the horizon, solved with `clarabel`. Unlike clipping each step's acceleration, this
/// anticipates what is coming within the horizon, and rejoins the edge without overshoot.
///
/// Returns, per axis, whether step 0 (the one committed this cycle) was changed.
pub fn limit_acceleration(
    history: &[Vector3<f64>; 2],
    path: &mut [Vector3<f64>],
    max_acceleration: &[Vector3<f64>],
    cycle_time: f64,
) -> [bool; 3] {
    let mut limited_now = [false; 3];
    let n = path.len();
    if n == 0 {
        return limited_now;
    }
    let t2 = cycle_time * cycle_time;
    for axis in 0..3 {
        let target: Vec<f64> = path.iter().map(|p| p[axis]).collect();
        // Per-step bound on the second difference.
        let bound: Vec<f64> = (0..n)
            .map(|j| {
                let l = max_acceleration.get(j).or(max_acceleration.last());
                l.map_or(f64::INFINITY, |l| l[axis]) * t2
            })
            .collect();
        let (p2, p1) = (history[0][axis], history[1][axis]);
        let second = |j: usize, x: &[f64]| {
            let b1 = if j >= 1 { x[j - 1] } else { p1 };
            let b2 = match j {
                0 => p2,
                1 => p1,
                _ => x[j - 2],
            };
            x[j] - 2.0 * b1 + b2
        };
        if (0..n).all(|j| second(j, &target).abs() <= bound[j] * (1.0 + 1e-9)) {
            continue;
        }
        let limited = match closest_feasible(&target, p2, p1, &bound) {
            Some(x) => x,
            // The solver failed (it should not): clip each step forward instead.
            None => clip_forward(&target, p2, p1, &bound),
        };
        if (limited[0] - target[0]).abs() > 1e-9 {
            limited_now[axis] = true;
        }
        for (p, x) in path.iter_mut().zip(&limited) {
            p[axis] = *x;
        }
    }
    limited_now
}

/// min sum (x_j - target_j)^2 + w (v_end - v_target_end)^2 subject to
/// |x_j - 2 x_(j-1) + x_(j-2)| <= bound_j, with x_(-1) = p1, x_(-2) = p2.
fn closest_feasible(target: &[f64], p2: f64, p1: f64, bound: &[f64]) -> Option<Vec<f64>> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{
        DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    };
    let n = target.len();
    // Objective 1/2 x'Px + q'x: P = 2 I (+ the end-velocity term), upper triangle only.
    let w_end = if n >= 2 { 10.0 } else { 0.0 };
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    let mut q: Vec<f64> = target.iter().map(|x| -2.0 * x).collect();
    for j in 0..n {
        let extra = if n >= 2 && j + 2 >= n {
            2.0 * w_end
        } else {
            0.0
        };
        pi.push(j);
        pj.push(j);
        pv.push(2.0 + extra);
    }
    if n >= 2 {
        pi.push(n - 2);
        pj.push(n - 1);
        pv.push(-2.0 * w_end);
        let dv = target[n - 1] - target[n - 2];
        q[n - 2] += 2.0 * w_end * dv;
        q[n - 1] -= 2.0 * w_end * dv;
    }
    let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
    // Constraints A x <= b: the second difference within +-bound, rows for + and -.
    let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = vec![0.0; 2 * n];
    for j in 0..n {
        let mut constant = 0.0;
        for (offset, coeff) in [(0usize, 1.0), (1, -2.0), (2, 1.0)] {
            if j >= offset {
                let col = j - offset;
                ai.push(j);
                aj.push(col);
                av.push(coeff);
                ai.push(n + j);
                aj.push(col);
                av.push(-coeff);
            } else {
                let known = if j + 1 == offset { p1 } else { p2 };
                constant += coeff * known;
            }
        }
        b[j] = bound[j] - constant;
        b[n + j] = bound[j] + constant;
    }
    let a = CscMatrix::new_from_triplets(2 * n, n, ai, aj, av);
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let cones = [NonnegativeConeT(2 * n)];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        _ => return None,
    }
    // Interior-point answers sit a hair inside or outside the bounds: clip onto them exactly.
    Some(clip_forward(&solver.solution.x, p2, p1, bound))
}

/// Each step's second difference clipped to its bound, forward along the path.
fn clip_forward(target: &[f64], p2: f64, p1: f64, bound: &[f64]) -> Vec<f64> {
    let (mut b2, mut b1) = (p2, p1);
    target
        .iter()
        .zip(bound)
        .map(|(&x, &limit)| {
            let a = (x - 2.0 * b1 + b2).clamp(-limit, limit);
            let next = 2.0 * b1 - b2 + a;
            b2 = b1;
            b1 = next;
            next
        })
        .collect()
}

#[cfg(test)]
mod tests;
