//! Criterion benchmarks of the EMD kernels: 1-D signatures of 8/16/64/256 bins and 2-D signatures
//! of 16/64/256 points, transportation simplex (reused workspace) and the exact 1-D form.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use emd_core::emd::{Exact1d, Ground, Solver};
use std::hint::black_box;

/// Small deterministic generator (xorshift) so the benches need no extra crates.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Histogram-like 1-D signature: bin centres 0.5..n-0.5, random weights normalised to 1.
fn sig_1d(rng: &mut Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
    let p: Vec<f64> = (0..n).map(|i| i as f64 + 0.5).collect();
    let w: Vec<f64> = (0..n).map(|_| rng.next() + 0.05).collect();
    let s: f64 = w.iter().sum();
    (p, w.into_iter().map(|x| x / s).collect())
}

fn sig_2d(rng: &mut Rng, n: usize) -> (Vec<f64>, Vec<f64>) {
    let p: Vec<f64> = (0..2 * n).map(|_| rng.next() * 100.0).collect();
    let w: Vec<f64> = (0..n).map(|_| rng.next() + 0.05).collect();
    let s: f64 = w.iter().sum();
    (p, w.into_iter().map(|x| x / s).collect())
}

fn bench(c: &mut Criterion) {
    let mut rng = Rng(0x9E3779B97F4A7C15);
    let mut g = c.benchmark_group("emd_1d_simplex");
    for n in [8usize, 16, 64, 256] {
        let (pa, wa) = sig_1d(&mut rng, n);
        let (pb, wb) = sig_1d(&mut rng, n);
        let mut s = Solver::new();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |bch, _| {
            bch.iter(|| {
                s.emd(
                    black_box(&wa),
                    black_box(&wb),
                    Ground::Points {
                        a: &pa,
                        b: &pb,
                        dim: 1,
                    },
                )
                .unwrap()
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("emd_1d_exact");
    for n in [8usize, 16, 64, 256] {
        let (pa, wa) = sig_1d(&mut rng, n);
        let (pb, wb) = sig_1d(&mut rng, n);
        let mut x = Exact1d::new();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |bch, _| {
            bch.iter(|| {
                x.emd(
                    black_box(&pa),
                    black_box(&wa),
                    black_box(&pb),
                    black_box(&wb),
                )
                .unwrap()
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("emd_2d_simplex");
    for n in [16usize, 64, 256] {
        let (pa, wa) = sig_2d(&mut rng, n);
        let (pb, wb) = sig_2d(&mut rng, n);
        let mut s = Solver::new();
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |bch, _| {
            bch.iter(|| {
                s.emd(
                    black_box(&wa),
                    black_box(&wb),
                    Ground::Points {
                        a: &pa,
                        b: &pb,
                        dim: 2,
                    },
                )
                .unwrap()
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(300)).measurement_time(std::time::Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
