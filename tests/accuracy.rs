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

#[test]
fn shipped_layouts_are_sensed_within_the_paper_accuracy() {
    println!(
        "| layout | images | points | distance RMS / max [mm] | x error at fixed y RMS / max [mm] |"
    );
    println!("| --- | --- | --- | --- | --- |");
    for name in ["sheets", "curve", "step"] {
        let path = format!("{}/params/layouts/{name}.yaml", env!("CARGO_MANIFEST_DIR"));
        let layout = Layout::load(&path).unwrap();
        for (label, params, bound) in [
            ("noise-free", RenderParams::default(), 1e-4),
            ("noisy", RenderParams::realistic(42), 3e-4),
        ] {
            let s = measure(&layout, params);
            println!(
                "| {name} {label} | 13 | {} | {:.4} / {:.3} | {:.4} / {:.3} |",
                s.n,
                s.rms_d() * 1e3,
                s.max_d * 1e3,
                s.rms_x() * 1e3,
                s.max_x * 1e3
            );
            assert!(s.rms_d() < bound, "{name} {label}: RMS {} m", s.rms_d());
        }
    }
}
