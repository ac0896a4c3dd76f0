//! Fixed-work loop for instruction-count profiling (`perf stat`, callgrind) of the EMD solver:
//! `cargo run --release -p emd_core --example solve_loop -- 2d 64 500 [row]` (kind, size,
//! repeats, initial basis: row, default auto). `PAIRS=200` in the environment solves that many distinct pairs per
//! repeat instead of 20 (as many as `benches/compare_emd.py`).

use emd_core::emd::{Ground, InitialBasis, Solver};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let kind = args.get(1).map(String::as_str).unwrap_or("2d");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(64);
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(200);
    let dim = if kind == "1d" { 1 } else { 2 };
    let mut rng = Rng(0x9E3779B97F4A7C15);
    let npairs: usize = std::env::var("PAIRS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let pairs: Vec<_> = (0..npairs)
        .map(|_| {
            let mut sig = || {
                let p: Vec<f64> = if dim == 1 {
                    (0..n).map(|i| i as f64 + 0.5).collect()
                } else {
                    (0..2 * n).map(|_| rng.next() * 100.0).collect()
                };
                let w: Vec<f64> = (0..n).map(|_| rng.next() + 0.05).collect();
                let s: f64 = w.iter().sum();
                (p, w.into_iter().map(|x| x / s).collect::<Vec<f64>>())
            };
            (sig(), sig())
        })
        .collect();
    let basis = match args.get(4).map(String::as_str) {
        Some("row") => InitialBasis::RowMinimum,
        _ => InitialBasis::Auto,
    };
    let mut s = Solver::with_initial_basis(basis);
    let (mut total, mut iters) = (0.0, 0);
    // Each repeat (all pairs once) is timed on its own: on a shared machine the minimum and the
    // median over repeats are steadier than the mean.
    let mut per_rep = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t0 = std::time::Instant::now();
        for ((pa, wa), (pb, wb)) in &pairs {
            total += s.emd(wa, wb, Ground::Points { a: pa, b: pb, dim }).unwrap();
            iters += s.iterations();
        }
        per_rep.push(t0.elapsed().as_secs_f64() / pairs.len() as f64 * 1e6);
    }
    per_rep.sort_by(f64::total_cmp);
    let (min, med) = (per_rep[0], per_rep[per_rep.len() / 2]);
    println!("{kind} n={n}: {med:.3} us/solve (median of {reps} repeats; min {min:.3}), {:.1} pivots/solve, checksum {total:.12}", iters as f64 / (reps * pairs.len()) as f64);
}
