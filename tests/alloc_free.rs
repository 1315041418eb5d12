//! Steady-state rendering, extraction and prediction do not allocate: a counting global
//! allocator (this test binary's own) counts the allocations on this thread.

use std::alloc::{GlobalAlloc, Layout as AllocLayout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use edge_servo::camera::{nominal_camera_pose, CameraIntrinsics, CameraModel};
use edge_servo::edge::{predict_edge_x, EdgeExtractor, EdgeParams, PredictionParams};
use edge_servo::image::ImageView;
use edge_servo::layout::Layout;
use edge_servo::render::{RenderParams, Renderer};
use nalgebra::Point3;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards every call unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: AllocLayout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: AllocLayout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: AllocLayout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: AllocLayout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steady_state_sensing_does_not_allocate() {
    let layout = Layout::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/params/layouts/sheets.yaml"
    ))
    .unwrap();
    let camera = CameraModel::new(CameraIntrinsics::default()).unwrap();
    let mut renderer = Renderer::new(camera.clone(), RenderParams::realistic(1)).unwrap();
    let mut extractor = EdgeExtractor::new(EdgeParams::default()).unwrap();
    let mut image = vec![0u8; 640 * 480];
    let mut rgb = vec![0u8; 640 * 480 * 3];
    let mut predicted = Vec::with_capacity(32);
    let reference_y: Vec<f64> = (0..=25).map(|i| 0.0084 * f64::from(i)).collect();
    let params = PredictionParams::default();

    let mut cycle = |frame: u64| {
        let y = -0.3 + 0.6 * (frame % 13) as f64 / 12.0;
        let pose = nominal_camera_pose(&Point3::new(0.62, y, 0.0));
        renderer.render(&layout, &pose, frame, &mut image).unwrap();
        let points = extractor
            .extract(&ImageView::mono8(640, 480, &image), &camera, &pose, 0.0)
            .unwrap();
        predict_edge_x(points, &reference_y, &params, &mut predicted);
        for (px, &g) in rgb.chunks_exact_mut(3).zip(&image) {
            px.fill(g);
        }
        let colour = ImageView {
            encoding: "rgb8",
            step: 640 * 3,
            data: &rgb,
            ..ImageView::mono8(640, 480, &image)
        };
        extractor.extract(&colour, &camera, &pose, 0.0).unwrap();
    };
    for frame in 0..13 {
        cycle(frame);
    }
    COUNTING.with(|c| c.set(true));
    for frame in 13..52 {
        cycle(frame);
    }
    COUNTING.with(|c| c.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 0);
    // The counter does count.
    COUNTING.with(|c| c.set(true));
    let boxed = std::hint::black_box(Box::new(frame_marker()));
    COUNTING.with(|c| c.set(false));
    drop(boxed);
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 1);
}

fn frame_marker() -> [u64; 4] {
    [1, 2, 3, 4]
}
