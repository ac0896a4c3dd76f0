//! Fixed-work loop of the VSF saliency kernel, for profiling (`perf record`, callgrind) and for
//! A/B timing of two builds: `cargo run --release -p emd_core --example vsf_loop -- [isa]
//! [repeats] [evict_mb]` with isa = avx512 (default), avx2 or portable; `evict_mb` > 0 touches
//! that many MiB between calls (a cold cache); `SIZE=1280x720` changes the image (default
//! 640x480), `ALLOC=1` allocates the output every call. Prints mean, median and min ms per call.

use emd_core::saliency::{saliency_vsf_into, saliency_vsf_with, ImageView, Isa, VsfOptions};

fn main() {
    let (h, w): (usize, usize) = std::env::var("SIZE")
        .ok()
        .map(|s| {
            let v: Vec<usize> = s
                .split('x')
                .map(|p| p.parse().expect("SIZE is WxH"))
                .collect();
            (v[1], v[0])
        })
        .unwrap_or((480, 640));
    // Smooth gradients plus xorshift noise, BGR.
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let img: Vec<u8> = (0..h * w * 3)
        .map(|i| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (((i / 3) % w * 255 / w) as u64 / 2 + (s % 64)) as u8
        })
        .collect();
    let view = ImageView::bgr(&img, h, w).expect("valid image");
    let mut args = std::env::args().skip(1);
    let isa = match args.next().as_deref() {
        Some("avx2") => Isa::Avx2,
        Some("portable") => Isa::Portable,
        _ => Isa::Avx512,
    };
    let n: usize = args
        .next()
        .map(|v| v.parse().expect("repeats"))
        .unwrap_or(1000)
        .max(1);
    let evict_mb: usize = args
        .next()
        .map(|v| v.parse().expect("evict_mb"))
        .unwrap_or(0);
    let alloc = std::env::var("ALLOC").is_ok();
    let opts = VsfOptions {
        threads: 1,
        isa: Some(isa),
        ..VsfOptions::default()
    };
    let mut out = vec![0.0f32; h * w];
    let mut junk = vec![1u8; evict_mb << 20];
    let mut times = Vec::with_capacity(n);
    for k in 0..n {
        for j in (0..junk.len()).step_by(64) {
            junk[j] = junk[j].wrapping_add(k as u8);
        }
        let t = std::time::Instant::now();
        if alloc {
            std::hint::black_box(saliency_vsf_with(&view, opts).expect("saliency"));
        } else {
            saliency_vsf_into(&view, opts, &mut out).expect("saliency");
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let mean = times.iter().sum::<f64>() / n as f64;
    times.sort_by(f64::total_cmp);
    println!(
        "{isa:?} {w}x{h} evict {evict_mb}MB: mean {mean:.3} median {:.3} min {:.3} ms/call",
        times[n / 2],
        times[0]
    );
}
