//! Accuracy of the sensing chain (render -> extract -> work plane) against the true edge of
//! the shipped layouts, along the reference line. Prints the table of docs/measurements.md with
//! `cargo test --release --test accuracy -- --nocapture`.

use edge_servo::camera::{nominal_camera_pose, CameraIntrinsics, CameraModel};
use edge_servo::edge::{EdgeExtractor, EdgeParams};
use edge_servo::image::ImageView;
use edge_servo::layout::Layout;
use edge_servo::render::{RenderParams, Renderer};
use nalgebra::Point3;

/// Points within this distance in `y` of a step are left out of the x-error at fixed `y`:
/// the scan line through a step sees both sides.
const STEP_EXCLUSION: f64 = 0.002;

#[derive(Default)]
struct Stats {
    n: usize,
    sum_d2: f64,
    max_d: f64,
    nx: usize,
    sum_x2: f64,
    max_x: f64,
}

impl Stats {
    fn rms_d(&self) -> f64 {
        (self.sum_d2 / self.n as f64).sqrt()
    }
    fn rms_x(&self) -> f64 {
        (self.sum_x2 / self.nx as f64).sqrt()
    }
}

fn measure(layout: &Layout, render: RenderParams) -> Stats {
    let camera = CameraModel::new(CameraIntrinsics::default()).unwrap();
    let mut renderer = Renderer::new(camera.clone(), render).unwrap();
    let mut extractor = EdgeExtractor::new(EdgeParams::default()).unwrap();
    let mut img = vec![0u8; 640 * 480];
    let edge = layout.edge();
    let mut s = Stats::default();
    for (frame, k) in (-6..=6).enumerate() {
        let y = 0.05 * f64::from(k);
        let tool = Point3::new(edge.x_at(y).unwrap(), y, layout.plane_z());
        let pose = nominal_camera_pose(&tool);
        renderer
            .render(layout, &pose, frame as u64, &mut img)
            .unwrap();
        let points = extractor
            .extract(
                &ImageView::mono8(640, 480, &img),
                &camera,
                &pose,
                layout.plane_z(),
            )
            .unwrap();
        assert!(points.len() > 600, "{} points at y = {y}", points.len());
        for p in points {
            let (x, y) = (p.point.x, p.point.y);
            let d = edge.distance([x, y]);
            s.n += 1;
            s.sum_d2 += d * d;
            s.max_d = s.max_d.max(d);
            let near_step = edge
                .steps()
                .iter()
                .any(|st| (st.y - y).abs() < STEP_EXCLUSION);
            if let (false, Some(xt)) = (near_step, edge.x_at(y)) {
                let e = (x - xt).abs();
                s.nx += 1;
                s.sum_x2 += e * e;
                s.max_x = s.max_x.max(e);
            }
        }
    }
    s
}

/// Bounds in mm per layout and rendering: (distance RMS, distance max, x error RMS, x error
/// max). Each is 2 to 3 times what was measured (`cargo test --release --test accuracy --
/// --nocapture`, 2026-12-17, in the comment beside it: the same four numbers). The maxima sit
/// at the vertices, where the blur of the corner moves the sub-pixel peak; the RMS is the
/// paper's 0.1 mm class on every layout. Rendering is seeded, so the numbers are exact from run
/// to run: a bound that fails means the sensing changed.
const BOUNDS: [(&str, &str, [f64; 4]); 8] = [
    // 0.0140 / 0.343 / 0.0142 / 0.349
    ("figure1", "noise-free", [0.035, 0.7, 0.035, 0.7]),
    // 0.0398 / 0.347 / 0.0403 / 0.354
    ("figure1", "noisy", [0.1, 0.7, 0.1, 0.7]),
    // 0.0141 / 0.540 / 0.0179 / 0.795
    ("sheets", "noise-free", [0.035, 1.1, 0.045, 1.6]),
    // 0.0416 / 0.721 / 0.0499 / 1.121
    ("sheets", "noisy", [0.1, 1.5, 0.12, 2.2]),
    // 0.0017 / 0.011 / 0.0018 / 0.012
    ("curve", "noise-free", [0.005, 0.03, 0.005, 0.03]),
    // 0.0359 / 0.145 / 0.0386 / 0.169
    ("curve", "noisy", [0.09, 0.3, 0.1, 0.35]),
    // 0.0087 / 0.320 / 0.0011 / 0.004 (x at fixed y leaves the step's scan lines out)
    ("step", "noise-free", [0.025, 0.65, 0.003, 0.01]),
    // 0.0372 / 0.342 / 0.0362 / 0.139
    ("step", "noisy", [0.09, 0.7, 0.09, 0.3]),
];

#[test]
fn shipped_layouts_are_sensed_within_the_paper_accuracy() {
    println!(
        "| layout | images | points | distance RMS / max [mm] | x error at fixed y RMS / max [mm] |"
    );
    println!("| --- | --- | --- | --- | --- |");
    let mut failures = Vec::new();
    for (name, label, bound) in BOUNDS {
        let path = format!("{}/params/layouts/{name}.yaml", env!("CARGO_MANIFEST_DIR"));
        let layout = Layout::load(&path).unwrap();
        let params = match label {
            "noise-free" => RenderParams::default(),
            _ => RenderParams::realistic(42),
        };
        let s = measure(&layout, params);
        let got = [
            s.rms_d() * 1e3,
            s.max_d * 1e3,
            s.rms_x() * 1e3,
            s.max_x * 1e3,
        ];
        println!(
            "| {name} {label} | 13 | {} | {:.4} / {:.3} | {:.4} / {:.3} |",
            s.n, got[0], got[1], got[2], got[3]
        );
        assert!(
            s.nx * 10 > s.n * 9,
            "{name} {label}: only {} of {} points have an x error",
            s.nx,
            s.n
        );
        for ((what, g), b) in ["distance RMS", "distance max", "x RMS", "x max"]
            .iter()
            .zip(got)
            .zip(bound)
        {
            if g.is_nan() || g >= b {
                failures.push(format!("{name} {label}: {what} {g:.4} mm, bound {b} mm"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
