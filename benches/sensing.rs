//! Speed of the simulated camera and of the edge extraction on 640 x 480 mono8 frames of
//! the figure-1 layout: `cargo bench --bench sensing`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use edge_servo::camera::{nominal_camera_pose, CameraIntrinsics, CameraModel};
use edge_servo::edge::{predict_edge_x, EdgeExtractor, EdgeParams, PredictionParams};
use edge_servo::image::ImageView;
use edge_servo::layout::Layout;
use edge_servo::render::{RenderParams, Renderer};
use nalgebra::Point3;

fn setup() -> (Layout, CameraModel, nalgebra::Isometry3<f64>) {
    let layout = Layout::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/layouts/sheets.yaml"
    ))
    .unwrap();
    let camera = CameraModel::new(CameraIntrinsics::default()).unwrap();
    let y = -0.05;
    let pose = nominal_camera_pose(&Point3::new(layout.edge().x_at(y).unwrap(), y, 0.0));
    (layout, camera, pose)
}

fn sensing(c: &mut Criterion) {
    let (layout, camera, pose) = setup();
    let mut image = vec![0u8; 640 * 480];

    for (name, params) in [
        ("render_640x480_noise_free", RenderParams::default()),
        ("render_640x480_realistic", RenderParams::realistic(1)),
    ] {
        let mut renderer = Renderer::new(camera.clone(), params).unwrap();
        let mut frame = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                frame += 1;
                renderer
                    .render(&layout, black_box(&pose), frame, &mut image)
                    .unwrap();
            })
        });
    }

    let mut renderer = Renderer::new(camera.clone(), RenderParams::realistic(1)).unwrap();
    renderer.render(&layout, &pose, 0, &mut image).unwrap();
    let mut extractor = EdgeExtractor::new(EdgeParams::default()).unwrap();
    let view = ImageView::mono8(640, 480, &image);
    c.bench_function("extract_640x480_mono8", |b| {
        b.iter(|| {
            extractor
                .extract(black_box(&view), &camera, &pose, 0.0)
                .unwrap()
                .len()
        })
    });

    let points = extractor
        .extract(&view, &camera, &pose, 0.0)
        .unwrap()
        .to_vec();
    let reference_y: Vec<f64> = (0..=25).map(|i| -0.05 + 0.0084 * f64::from(i)).collect();
    let mut out = Vec::with_capacity(26);
    let params = PredictionParams::default();
    c.bench_function("predict_26_steps", |b| {
        b.iter(|| predict_edge_x(black_box(&points), &reference_y, &params, &mut out))
    });
}

criterion_group!(benches, sensing);
criterion_main!(benches);
