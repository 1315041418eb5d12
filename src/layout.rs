//! Layouts of dark sheets on a light table and their true edge, in the base frame
//! (`base_link`), metres.
//!
//! A layout file (`params/layouts/*.yaml`, format in DESIGN.md) lists polygons on the work
//! plane `z = plane_z`. The tracked edge at a given `y` is the first light-to-dark transition
//! along `+x`: the boundary of the union of the sheets that faces `-x`. [`TrueEdge`] holds it
//! as linear pieces over `y`, with its vertices (slope changes) and steps (jumps in `x`), so
//! tests and metrics can measure distances to the exact edge.

use std::path::Path;

use serde::Deserialize;

/// What is wrong with a layout. `file` names the source, `sheet` and `corner` are 0-based
/// indices into the `sheets` list and into that sheet's corners.
#[derive(Debug, thiserror::Error)]
pub enum LayoutError {
    /// The layout file cannot be read.
    #[error("{file}: cannot read layout file: {source}")]
    Io {
        /// Path of the file.
        file: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not YAML of the layout format (`plane_z` and `sheets`, nothing else).
    #[error("{file}: not a layout (expected `plane_z: <m>` and `sheets: [[[x, y], ...], ...]`): {message}")]
    Parse {
        /// Source of the layout (file path or the name given).
        file: String,
        /// The YAML parser's message.
        message: String,
    },
    /// `plane_z` is NaN or infinite.
    #[error("{file}: plane_z must be a finite height in metres, got {value}")]
    PlaneZNotFinite {
        /// Source of the layout (file path or the name given).
        file: String,
        /// The rejected height [m].
        value: f64,
    },
    /// The layout lists no sheets.
    #[error("{file}: `sheets` is empty; a layout needs at least one sheet")]
    NoSheets {
        /// Source of the layout (file path or the name given).
        file: String,
    },
    /// A sheet has fewer than three corners.
    #[error("{file}: sheet {sheet} has {corners} corners; a sheet needs at least 3")]
    TooFewCorners {
        /// Source of the layout (file path or the name given).
        file: String,
        /// Index of the sheet.
        sheet: usize,
        /// Number of corners it has.
        corners: usize,
    },
    /// A corner coordinate is NaN or infinite.
    #[error("{file}: sheet {sheet}, corner {corner}: coordinate {value} is not a finite number of metres")]
    NotFinite {
        /// Source of the layout (file path or the name given).
        file: String,
        /// Index of the sheet.
        sheet: usize,
        /// Index of the corner within the sheet.
        corner: usize,
        /// The non-finite coordinate.
        value: f64,
    },
    /// Two consecutive corners of a sheet (the last and the first included) are equal.
    #[error("{file}: sheet {sheet}, corner {corner} repeats the previous corner {point:?}")]
    RepeatedCorner {
        /// Source of the layout (file path or the name given).
        file: String,
        /// Index of the sheet.
        sheet: usize,
        /// Index of the corner that repeats its predecessor.
        corner: usize,
        /// The repeated `[x, y]` [m].
        point: [f64; 2],
    },
    /// Two edges of a sheet's outline cross, touch or fold back onto each other.
    #[error("{file}: sheet {sheet} outline intersects itself: edge {edge_a} (corner {edge_a} to the next) meets edge {edge_b}")]
    SelfIntersecting {
        /// Source of the layout (file path or the name given).
        file: String,
        /// Index of the sheet.
        sheet: usize,
        /// First edge of the pair (edge `i` runs from corner `i` to corner `i + 1`).
        edge_a: usize,
        /// Second edge of the pair, which `edge_a` meets.
        edge_b: usize,
    },
    /// A sheet's outline encloses no area.
    #[error("{file}: sheet {sheet} has zero area")]
    ZeroArea {
        /// Source of the layout (file path or the name given).
        file: String,
        /// Index of the sheet.
        sheet: usize,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LayoutFile {
    #[serde(default)]
    plane_z: f64,
    sheets: Vec<Vec<[f64; 2]>>,
}

/// Dark sheets on the work plane, validated, with their true edge.
///
/// ```
/// use edge_servo::layout::Layout;
/// let yaml = "plane_z: 0.0\nsheets:\n  - [[0.60, -0.40], [0.70, -0.40], [0.70, 0.40], [0.60, 0.40], [0.56, 0.00]]\n";
/// let layout = Layout::from_yaml_str(yaml, "inline").unwrap();
/// let edge = layout.edge();
/// assert!((edge.x_at(0.0).unwrap() - 0.56).abs() < 1e-12);
/// assert!((edge.x_at(-0.2).unwrap() - 0.58).abs() < 1e-12);
/// assert_eq!(edge.vertices().len(), 1);
/// assert!(edge.steps().is_empty());
/// ```
#[derive(Debug, Clone)]
pub struct Layout {
    name: String,
    plane_z: f64,
    sheets: Vec<Vec<[f64; 2]>>,
    edge: TrueEdge,
}

impl Layout {
    /// Loads and validates a layout YAML file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, LayoutError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| LayoutError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_yaml_str(&text, &file)
    }

    /// Parses and validates layout YAML; `file` names the source in error messages.
    pub fn from_yaml_str(text: &str, file: &str) -> Result<Self, LayoutError> {
        let parsed: LayoutFile = serde_yaml_ng::from_str(text).map_err(|e| LayoutError::Parse {
            file: file.to_string(),
            message: e.to_string(),
        })?;
        Self::from_sheets(parsed.plane_z, parsed.sheets, file)
    }

    /// Builds a layout from polygons given in either orientation.
    pub fn from_sheets(
        plane_z: f64,
        sheets: Vec<Vec<[f64; 2]>>,
        file: &str,
    ) -> Result<Self, LayoutError> {
        let file_s = || file.to_string();
        if !plane_z.is_finite() {
            return Err(LayoutError::PlaneZNotFinite {
                file: file_s(),
                value: plane_z,
            });
        }
        if sheets.is_empty() {
            return Err(LayoutError::NoSheets { file: file_s() });
        }
        let mut oriented = Vec::with_capacity(sheets.len());
        for (sheet, corners) in sheets.into_iter().enumerate() {
            oriented.push(validate_sheet(corners, sheet, file)?);
        }
        let edge = TrueEdge::from_sheets(&oriented);
        Ok(Self {
            name: file.to_string(),
            plane_z,
            sheets: oriented,
            edge,
        })
    }

    /// The source the layout was read from.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Height of the work plane in the base frame [m].
    pub fn plane_z(&self) -> f64 {
        self.plane_z
    }

    /// The sheets, each a counter-clockwise polygon of `[x, y]` corners [m].
    pub fn sheets(&self) -> &[Vec<[f64; 2]>] {
        &self.sheets
    }

    /// The tracked edge: first light-to-dark transition along `+x` as a function of `y`.
    pub fn edge(&self) -> &TrueEdge {
        &self.edge
    }
}

fn validate_sheet(
    mut corners: Vec<[f64; 2]>,
    sheet: usize,
    file: &str,
) -> Result<Vec<[f64; 2]>, LayoutError> {
    let file_s = || file.to_string();
    for (corner, p) in corners.iter().enumerate() {
        if let Some(&value) = p.iter().find(|v| !v.is_finite()) {
            return Err(LayoutError::NotFinite {
                file: file_s(),
                sheet,
                corner,
                value,
            });
        }
    }
    if corners.len() < 3 {
        return Err(LayoutError::TooFewCorners {
            file: file_s(),
            sheet,
            corners: corners.len(),
        });
    }
    let n = corners.len();
    for i in 0..n {
        if corners[i] == corners[(i + 1) % n] {
            return Err(LayoutError::RepeatedCorner {
                file: file_s(),
                sheet,
                corner: (i + 1) % n,
                point: corners[i],
            });
        }
    }
    if let Some((edge_a, edge_b)) = self_intersection(&corners) {
        return Err(LayoutError::SelfIntersecting {
            file: file_s(),
            sheet,
            edge_a,
            edge_b,
        });
    }
    let area = signed_area(&corners);
    if area == 0.0 {
        return Err(LayoutError::ZeroArea {
            file: file_s(),
            sheet,
        });
    }
    if area < 0.0 {
        corners.reverse();
    }
    Ok(corners)
}

fn signed_area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn on_segment(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> bool {
    p[0] >= a[0].min(b[0])
        && p[0] <= a[0].max(b[0])
        && p[1] >= a[1].min(b[1])
        && p[1] <= a[1].max(b[1])
}

/// Whether closed segments `ab` and `cd` share a point.
fn segments_touch(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let d1 = cross(c, d, a);
    let d2 = cross(c, d, b);
    let d3 = cross(a, b, c);
    let d4 = cross(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on_segment(c, d, a))
        || (d2 == 0.0 && on_segment(c, d, b))
        || (d3 == 0.0 && on_segment(a, b, c))
        || (d4 == 0.0 && on_segment(a, b, d))
}

/// First pair of edges (edge `i` runs from corner `i` to corner `i + 1`) that meet other than
/// at the corner adjacent edges share.
fn self_intersection(p: &[[f64; 2]]) -> Option<(usize, usize)> {
    let n = p.len();
    for i in 0..n {
        let (a, b) = (p[i], p[(i + 1) % n]);
        // The next edge shares corner b: it only intersects if it folds back along this one.
        let c = p[(i + 2) % n];
        if cross(a, b, c) == 0.0
            && (c[0] - b[0]) * (b[0] - a[0]) + (c[1] - b[1]) * (b[1] - a[1]) < 0.0
        {
            return Some((i, (i + 1) % n));
        }
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // adjacent through corner 0
            }
            if segments_touch(a, b, p[j], p[(j + 1) % n]) {
                return Some((i, j));
            }
        }
    }
    None
}

/// One linear piece of the true edge, from `start` to `end` with `start[1] < end[1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgePiece {
    /// `[x, y]` of the end with the lower `y` [m].
    pub start: [f64; 2],
    /// `[x, y]` of the end with the higher `y` [m].
    pub end: [f64; 2],
}

impl EdgePiece {
    fn x_at(&self, y: f64) -> f64 {
        let t = (y - self.start[1]) / (self.end[1] - self.start[1]);
        self.start[0] + t * (self.end[0] - self.start[0])
    }
}

/// A discontinuity of the edge at `y`: just below it the edge is at `x_below`, just above at
/// `x_above` [m]. The boundary between them runs along `x` at this `y`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeStep {
    /// Where along `y` the edge jumps [m].
    pub y: f64,
    /// Edge `x` just below `y` [m].
    pub x_below: f64,
    /// Edge `x` just above `y` [m].
    pub x_above: f64,
}

/// The boundary of a layout's union of sheets that faces `-x`, as a function `x(y)`.
#[derive(Debug, Clone, Default)]
pub struct TrueEdge {
    pieces: Vec<EdgePiece>,
    vertices: Vec<[f64; 2]>,
    steps: Vec<EdgeStep>,
}

/// Relative tolerance for two pieces to count as one straight line.
const COLLINEAR_TOL: f64 = 1e-9;
/// Jumps below this [m] are joins, not steps.
const JOIN_TOL: f64 = 1e-9;
/// Critical y values closer than this [m] are one.
const SAME_Y: f64 = 1e-12;

impl TrueEdge {
    /// Computes the edge of the union of counter-clockwise polygons.
    fn from_sheets(sheets: &[Vec<[f64; 2]>]) -> Self {
        let edges: Vec<([f64; 2], [f64; 2], usize)> = sheets
            .iter()
            .enumerate()
            .flat_map(|(s, p)| (0..p.len()).map(move |i| (p[i], p[(i + 1) % p.len()], s)))
            .collect();
        // Between two consecutive critical y values no corner lies and no two edges cross, so
        // the first edge met along +x is one and the same straight edge.
        let mut critical: Vec<f64> = sheets.iter().flatten().map(|p| p[1]).collect();
        for (i, &(a, b, sa)) in edges.iter().enumerate() {
            for &(c, d, sb) in &edges[i + 1..] {
                if sa != sb {
                    if let Some(y) = crossing_y(a, b, c, d) {
                        critical.push(y);
                    }
                }
            }
        }
        critical.sort_by(f64::total_cmp);
        // A crossing at a corner comes out a rounding error away from the corner's y.
        critical.dedup_by(|b, a| *b - *a <= SAME_Y);

        let mut raw: Vec<EdgePiece> = Vec::new();
        for w in critical.windows(2) {
            let (y0, y1) = (w[0], w[1]);
            let ym = 0.5 * (y0 + y1);
            if !(ym > y0 && ym < y1) {
                continue;
            }
            let first = edges
                .iter()
                .filter(|(a, b, _)| a[1].min(b[1]) < ym && ym < a[1].max(b[1]))
                .map(|&(a, b, _)| {
                    let piece = EdgePiece { start: a, end: b };
                    (piece.x_at(ym), piece)
                })
                .min_by(|p, q| p.0.total_cmp(&q.0));
            if let Some((_, line)) = first {
                raw.push(EdgePiece {
                    start: [line.x_at(y0), y0],
                    end: [line.x_at(y1), y1],
                });
            }
        }

        let mut pieces: Vec<EdgePiece> = Vec::with_capacity(raw.len());
        for p in raw {
            if let Some(last) = pieces.last_mut() {
                if joins(last, &p) && collinear(last, &p) {
                    last.end = p.end;
                    continue;
                }
            }
            pieces.push(p);
        }
        let mut vertices = Vec::new();
        let mut steps = Vec::new();
        for w in pieces.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            if a.end[1] != b.start[1] {
                continue; // a gap in y: the edge ends and starts again
            }
            if joins(a, b) {
                vertices.push(a.end);
            } else {
                steps.push(EdgeStep {
                    y: a.end[1],
                    x_below: a.end[0],
                    x_above: b.start[0],
                });
            }
        }
        Self {
            pieces,
            vertices,
            steps,
        }
    }

    /// The `x` [m] of the first light-to-dark transition along `+x` at this `y`, `None` where
    /// no sheet is. At a step the smaller `x` counts.
    pub fn x_at(&self, y: f64) -> Option<f64> {
        let i = self.pieces.partition_point(|p| p.end[1] < y);
        let mut best: Option<f64> = None;
        for p in self.pieces[i..].iter().take(2) {
            if p.start[1] <= y && y <= p.end[1] {
                let x = p.x_at(y);
                best = Some(best.map_or(x, |b: f64| b.min(x)));
            }
        }
        best
    }

    /// Linear pieces in increasing `y`; collinear neighbours are merged.
    pub fn pieces(&self) -> &[EdgePiece] {
        &self.pieces
    }

    /// Corners of the edge `[x, y]` [m], where it stays continuous but changes direction.
    pub fn vertices(&self) -> &[[f64; 2]] {
        &self.vertices
    }

    /// Discontinuities of the edge in increasing `y`.
    pub fn steps(&self) -> &[EdgeStep] {
        &self.steps
    }

    /// Lowest and highest `y` [m] where the edge exists.
    pub fn y_range(&self) -> Option<(f64, f64)> {
        Some((self.pieces.first()?.start[1], self.pieces.last()?.end[1]))
    }

    /// Perpendicular distance [m] from a point on the work plane to the edge, including the
    /// boundary segments along `x` at its steps. Infinite when the edge is empty.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let pieces = self.pieces.iter().map(|s| (s.start, s.end));
        let steps = self
            .steps
            .iter()
            .map(|s| ([s.x_below, s.y], [s.x_above, s.y]));
        pieces
            .chain(steps)
            .map(|(a, b)| point_segment_distance(p, a, b))
            .fold(f64::INFINITY, f64::min)
    }
}

fn joins(a: &EdgePiece, b: &EdgePiece) -> bool {
    a.end[1] == b.start[1] && (a.end[0] - b.start[0]).abs() <= JOIN_TOL
}

fn collinear(a: &EdgePiece, b: &EdgePiece) -> bool {
    let (da, db) = (
        [a.end[0] - a.start[0], a.end[1] - a.start[1]],
        [b.end[0] - b.start[0], b.end[1] - b.start[1]],
    );
    let c = da[0] * db[1] - da[1] * db[0];
    c.abs() <= COLLINEAR_TOL * da[0].hypot(da[1]) * db[0].hypot(db[1])
}

/// The `y` of a proper crossing of segments `ab` and `cd`, if any.
fn crossing_y(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> Option<f64> {
    let r = [b[0] - a[0], b[1] - a[1]];
    let s = [d[0] - c[0], d[1] - c[1]];
    let den = r[0] * s[1] - r[1] * s[0];
    if den == 0.0 {
        return None;
    }
    let qp = [c[0] - a[0], c[1] - a[1]];
    let t = (qp[0] * s[1] - qp[1] * s[0]) / den;
    let u = (qp[0] * r[1] - qp[1] * r[0]) / den;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then(|| a[1] + t * r[1])
}

fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (ap[0] - t * ab[0]).hypot(ap[1] - t * ab[1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn layout(sheets: Vec<Vec<[f64; 2]>>) -> Layout {
        Layout::from_sheets(0.0, sheets, "test").unwrap()
    }

    #[test]
    fn design_example_has_one_vertex() {
        let l = layout(vec![vec![
            [0.60, -0.40],
            [0.70, -0.40],
            [0.70, 0.40],
            [0.60, 0.40],
            [0.56, 0.00],
        ]]);
        let e = l.edge();
        assert_eq!(e.vertices(), &[[0.56, 0.0]]);
        assert!(e.steps().is_empty());
        assert_eq!(e.y_range(), Some((-0.40, 0.40)));
        assert_abs_diff_eq!(e.x_at(0.2).unwrap(), 0.58, epsilon = 1e-12);
        assert_eq!(e.x_at(0.5), None);
        // Distance is perpendicular: the edge from (0.56, 0) to (0.60, 0.4).
        let n = [0.4f64, -0.04];
        let len = n[0].hypot(n[1]);
        let p = [0.58 - 0.001 * n[0] / len, 0.2 - 0.001 * n[1] / len];
        assert_abs_diff_eq!(e.distance(p), 0.001, epsilon = 1e-12);
    }

    #[test]
    fn union_with_step_and_crossing() {
        // Lower sheet at x = 0.60 up to y = 0; upper sheet at x = 0.65 from y = 0: a step.
        let l = layout(vec![
            vec![[0.60, -0.5], [0.9, -0.5], [0.9, 0.0], [0.60, 0.0]],
            vec![[0.65, 0.0], [0.9, 0.0], [0.9, 0.5], [0.65, 0.5]],
        ]);
        let e = l.edge();
        assert_eq!(
            e.steps(),
            &[EdgeStep {
                y: 0.0,
                x_below: 0.60,
                x_above: 0.65
            }]
        );
        assert!(e.vertices().is_empty());
        assert_eq!(e.x_at(0.0), Some(0.60));
        assert_eq!(e.x_at(0.1), Some(0.65));
        assert_abs_diff_eq!(e.distance([0.62, 0.001]), 0.001, epsilon = 1e-12);

        // Two overlapping slanted sheets: their left edges cross, giving a concave vertex.
        let l = layout(vec![
            vec![[0.60, -0.5], [0.9, -0.5], [0.9, 0.5], [0.70, 0.5]],
            vec![[0.70, -0.5], [0.9, -0.5], [0.9, 0.5], [0.60, 0.5]],
        ]);
        let e = l.edge();
        assert_eq!(e.vertices().len(), 1);
        assert_abs_diff_eq!(e.vertices()[0][0], 0.65, epsilon = 1e-12);
        assert_abs_diff_eq!(e.vertices()[0][1], 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(e.x_at(-0.25).unwrap(), 0.625, epsilon = 1e-12);
        assert_abs_diff_eq!(e.x_at(0.25).unwrap(), 0.625, epsilon = 1e-12);
    }

    #[test]
    fn crossing_at_a_corner_is_one_step() {
        // The second sheet's lower edge meets the first sheet's slanted edge: the crossing's
        // computed y differs from the corner's y by rounding, and must not split the edge.
        let l = layout(vec![
            vec![
                [1.1, -1.0],
                [1.1, 1.0],
                [0.65, 1.0],
                [0.5991, 0.1407],
                [0.65, -1.0],
            ],
            vec![
                [0.598_948_308_340_813_6, 0.032_395_493_791_899_814],
                [1.05, 0.032_395_493_791_899_814],
                [1.05, 1.0],
                [0.598_948_308_340_813_6, 1.0],
            ],
        ]);
        assert_eq!(l.edge().steps().len(), 1);
        assert_eq!(l.edge().pieces().len(), 2);
    }

    #[test]
    fn gap_between_sheets_has_no_edge() {
        let l = layout(vec![
            vec![[0.6, -0.5], [0.9, -0.5], [0.9, -0.1], [0.6, -0.1]],
            vec![[0.6, 0.1], [0.9, 0.1], [0.9, 0.5], [0.6, 0.5]],
        ]);
        let e = l.edge();
        assert_eq!(e.x_at(0.0), None);
        assert_eq!(e.x_at(0.2), Some(0.6));
        assert!(e.steps().is_empty() && e.vertices().is_empty());
        assert_eq!(e.pieces().len(), 2);
    }

    #[test]
    fn concave_sheet_hides_its_far_side() {
        // A "C" opening towards -x: along +x at y = 0 the first dark is the inner side x = 0.7.
        let l = layout(vec![vec![
            [0.6, -0.3],
            [0.9, -0.3],
            [0.9, 0.3],
            [0.6, 0.3],
            [0.6, 0.1],
            [0.7, 0.1],
            [0.7, -0.1],
            [0.6, -0.1],
        ]]);
        let e = l.edge();
        assert_eq!(e.x_at(0.0), Some(0.7));
        assert_eq!(e.x_at(0.2), Some(0.6));
        assert_eq!(e.steps().len(), 2);
    }

    #[test]
    fn bad_layouts_name_file_sheet_and_problem() {
        let err = |yaml: &str| Layout::from_yaml_str(yaml, "bad.yaml").unwrap_err();
        let e = err("sheets:\n  - [[0,0],[1,0],[1,1]]\n  - [[0,0],[1,0]]\n");
        assert!(matches!(
            e,
            LayoutError::TooFewCorners {
                sheet: 1,
                corners: 2,
                ..
            }
        ));
        assert!(e.to_string().contains("bad.yaml") && e.to_string().contains("sheet 1"));
        let e = err("sheets:\n  - [[0,0],[1,1],[1,0],[0,1]]\n");
        assert!(
            matches!(e, LayoutError::SelfIntersecting { sheet: 0, .. }),
            "{e}"
        );
        let e = err("sheets:\n  - [[0,0],[1,0],[.nan,1]]\n");
        assert!(
            matches!(e, LayoutError::NotFinite { sheet: 0, corner: 2, value, .. } if value.is_nan())
        );
        assert!(e.to_string().contains("NaN"));
        let e = err("plane_z: .inf\nsheets:\n  - [[0,0],[1,0],[1,1]]\n");
        assert!(matches!(e, LayoutError::PlaneZNotFinite { .. }));
        let e = err("sheets: []\n");
        assert!(matches!(e, LayoutError::NoSheets { .. }));
        let e = err("sheets:\n  - [[0,0],[1,0],[1,0],[1,1]]\n");
        assert!(matches!(e, LayoutError::RepeatedCorner { corner: 2, .. }));
        // Collinear corners fold back on themselves.
        let e = err("sheets:\n  - [[0,0],[1,0],[2,0]]\n");
        assert!(matches!(e, LayoutError::SelfIntersecting { .. }), "{e}");
        let e = err("sheets:\n  - [[0,0],[1,0],[0.5,0],[0.5,1]]\n");
        assert!(matches!(e, LayoutError::SelfIntersecting { .. }), "{e}");
        let e = err("sheet:\n  - [[0,0],[1,0],[1,1]]\n");
        assert!(matches!(e, LayoutError::Parse { .. }));
        let e = err("sheets:\n  - [[0,0,3],[1,0],[1,1]]\n");
        assert!(matches!(e, LayoutError::Parse { .. }));
        assert!(e.to_string().contains("bad.yaml"));
        let e = Layout::load("/nonexistent/layout.yaml").unwrap_err();
        assert!(e.to_string().contains("/nonexistent/layout.yaml"));
    }

    /// The shipped layouts load, and their edge stays where the KR6 reaches it along the
    /// default reference line, with the features each is for.
    #[test]
    fn shipped_layouts_are_reachable() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/params/layouts");
        let mut names = Vec::new();
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "yaml") {
                let layout = Layout::load(&path).unwrap();
                for i in -450..=450 {
                    let y = f64::from(i) * 1e-3;
                    let x = layout.edge().x_at(y).unwrap();
                    assert!((0.55..=0.75).contains(&x), "{path:?}: x({y}) = {x}");
                }
                // The camera sees 0.25 m beyond the ends of the reference line (+-0.35 m).
                let (lo, hi) = layout.edge().y_range().unwrap();
                assert!(lo <= -0.6 && hi >= 0.6, "{path:?}");
                names.push(path.file_stem().unwrap().to_string_lossy().into_owned());
            }
        }
        names.sort();
        assert_eq!(names, ["curve", "figure1", "sheets", "step"]);
        let load = |name: &str| Layout::load(format!("{dir}/{name}.yaml")).unwrap();
        // Figure 1 of the paper: vertices, no steps, slopes of at most 0.2.
        let figure1 = load("figure1");
        assert!(figure1.edge().steps().is_empty());
        assert!(figure1.edge().vertices().len() >= 7);
        for w in (-450..=450).collect::<Vec<i32>>().windows(2) {
            let (y0, y1) = (f64::from(w[0]) * 1e-3, f64::from(w[1]) * 1e-3);
            let slope =
                (figure1.edge().x_at(y1).unwrap() - figure1.edge().x_at(y0).unwrap()) / 1e-3;
            assert!(slope.abs() <= 0.21, "slope {slope} at y = {y0}");
        }
        let sheets = load("sheets");
        assert!(sheets.sheets().len() >= 3 && sheets.edge().vertices().len() >= 3);
        let curve = load("curve");
        assert!(curve.edge().steps().is_empty() && curve.edge().vertices().len() > 100);
        let step = load("step");
        let jumps: Vec<f64> = step
            .edge()
            .steps()
            .iter()
            .map(|s| s.x_above - s.x_below)
            .collect();
        assert_eq!(jumps.len(), 2);
        assert_abs_diff_eq!(jumps[0], 0.045, epsilon = 1e-9);
        assert_abs_diff_eq!(jumps[1], -0.035, epsilon = 1e-9);
    }

    #[test]
    fn clockwise_sheets_are_reoriented() {
        let ccw = layout(vec![vec![[0.6, -0.1], [0.9, -0.1], [0.9, 0.1], [0.6, 0.1]]]);
        let cw = layout(vec![vec![[0.6, 0.1], [0.9, 0.1], [0.9, -0.1], [0.6, -0.1]]]);
        assert!(signed_area(&cw.sheets()[0]) > 0.0);
        assert_eq!(ccw.edge().pieces(), cw.edge().pieces());
    }
}
