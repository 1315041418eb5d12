//! CDR encoding and decoding of a 640x480 mono8 `sensor_msgs/msg/Image`: `data` as one byte
//! string (`serde_bytes`, what `ros::msg::Image` uses) against serde's element-by-element
//! `Vec<u8>`. Both give the same bytes (asserted). Run: `cargo bench --bench cdr`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use edge_servo::ros::msg::{Header, Image};
use edge_servo::ros::{cdr, RosMessage};
use serde::{Deserialize, Serialize};

/// `Image` without `serde_bytes`.
#[derive(Serialize, Deserialize)]
struct PlainImage {
    header: Header,
    height: u32,
    width: u32,
    encoding: String,
    is_bigendian: u8,
    step: u32,
    data: Vec<u8>,
}

fn image_cdr(c: &mut Criterion) {
    let (w, h) = (640u32, 480u32);
    let data: Vec<u8> = (0..w * h).map(|i| (i % 251) as u8).collect();
    let image = Image {
        header: Header::default(),
        height: h,
        width: w,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: w,
        data: data.clone(),
    };
    let plain = PlainImage {
        header: Header::default(),
        height: h,
        width: w,
        encoding: "mono8".into(),
        is_bigendian: 0,
        step: w,
        data,
    };
    let bytes = image.to_cdr().expect("encode");
    assert_eq!(bytes, cdr::encode(&plain).expect("encode"));

    c.bench_function("image_640x480_encode_serde_bytes", |b| {
        b.iter(|| cdr::encode_with_capacity(black_box(&image), 640 * 480 + 64))
    });
    c.bench_function("image_640x480_encode_vec_u8", |b| {
        b.iter(|| cdr::encode_with_capacity(black_box(&plain), 640 * 480 + 64))
    });
    c.bench_function("image_640x480_decode_serde_bytes", |b| {
        b.iter(|| Image::from_cdr(black_box(&bytes)))
    });
    c.bench_function("image_640x480_decode_vec_u8", |b| {
        b.iter(|| cdr::decode::<PlainImage>(black_box(&bytes)))
    });
}

criterion_group!(benches, image_cdr);
criterion_main!(benches);
