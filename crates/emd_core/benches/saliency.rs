//! Criterion benchmarks of the VSF saliency kernel and hypothetic-gaze sampling.
//!
//! `cargo bench -p emd_core --bench saliency` — throughput is reported per pixel (criterion's
//! "elements"), so time/element is ns/pixel. Inputs are a deterministic pseudo-random BGR image
//! with smooth structure (a sum of gradients plus noise), the sizes 64², 256², 640×480, 1280×720.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use emd_core::saliency::{saliency_vsf_with, ImageView, Isa, VsfOptions};
use emd_core::sampling::sample_hypothetic_gaze;
use std::hint::black_box;

const SIZES: [(usize, usize); 4] = [(64, 64), (256, 256), (480, 640), (720, 1280)];

/// A reproducible BGR test image (xorshift noise over smooth gradients).
fn test_image(h: usize, w: usize) -> Vec<u8> {
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut out = Vec::with_capacity(h * w * 3);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let smooth = (x * (c + 1) * 255 / w + y * 255 / h) / 2;
                out.push(((smooth + (state % 64) as usize) % 256) as u8);
            }
        }
    }
    out
}

fn bench_saliency(c: &mut Criterion) {
    let mut group = c.benchmark_group("saliency_vsf");
    group.sample_size(20);
    let mut isas = vec![Isa::Portable];
    for isa in [Isa::Avx2, Isa::Avx512] {
        if isa.is_available() {
            isas.push(isa);
        }
    }
    for &(h, w) in &SIZES {
        let img = test_image(h, w);
        let view = ImageView::bgr(&img, h, w).expect("valid image");
        group.throughput(Throughput::Elements((h * w) as u64));
        for &isa in &isas {
            let opts = VsfOptions {
                threads: 1,
                isa: Some(isa),
                ..VsfOptions::default()
            };
            group.bench_with_input(
                BenchmarkId::new(format!("{isa:?}/1thread"), format!("{w}x{h}")),
                &view,
                |b, v| b.iter(|| saliency_vsf_with(black_box(v), opts).expect("saliency")),
            );
        }
        let opts = VsfOptions {
            threads: 2,
            ..VsfOptions::default()
        };
        group.bench_with_input(
            BenchmarkId::new("best/2threads", format!("{w}x{h}")),
            &view,
            |b, v| b.iter(|| saliency_vsf_with(black_box(v), opts).expect("saliency")),
        );
    }
    group.finish();
}

fn bench_sampling(c: &mut Criterion) {
    let mut group = c.benchmark_group("sample_hypothetic_gaze");
    // 160×120 at three (l, k), and 200×200 at the pipeline's defaults (l = 2000, k = 40).
    for &(h, w, l, k) in &[
        (120, 160, 200usize, 50usize),
        (120, 160, 2000, 200),
        (120, 160, 120 * 160, 500),
        (200, 200, 2000, 40),
    ] {
        let img = test_image(h, w);
        let view = ImageView::bgr(&img, h, w).expect("valid image");
        let map = saliency_vsf_with(&view, VsfOptions::default()).expect("saliency");
        group.bench_function(format!("{w}x{h}/l{l}/k{k}"), |b| {
            b.iter(|| sample_hypothetic_gaze(black_box(&map), h, w, l, k, 42).expect("sample"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_saliency, bench_sampling);
criterion_main!(benches);
