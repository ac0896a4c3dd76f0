//! Hypothetic-gaze sampling (Shi et al.): the points a person would look at if their gaze were
//! driven by the saliency of an object's patch.
//!
//! The pixels are ranked by saliency, most salient first (ties broken by raster index, so the
//! order is a total order and the result deterministic); only the top `l` are kept. Each of the
//! `k` draws takes a rank `r = min(⌊|z|·l/3⌋, l−1)` with `z ~ N(0, 1)`: ranks near 0 (the most
//! salient pixels) are the likeliest, and about 99.7 % of the draws land among the top `l`
//! without clamping. The point is that pixel's centre, `(x, y) = (column, row)`.
//!
//! Randomness comes from [`Xoshiro256StarStar`] (Blackman & Vigna 2018) seeded through
//! SplitMix64 (Steele, Lea & Flood 2014), with normal deviates from Marsaglia's polar method:
//! small, well-known, dependency-free, and reproducible across platforms for a given seed.

use crate::error::{CoreError, Result};

/// SplitMix64: expands a 64-bit seed into well-mixed state words.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator starting from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// xoshiro256** 1.0 with a cached second deviate of the polar method.
#[derive(Clone, Debug)]
pub struct Xoshiro256StarStar {
    s: [u64; 4],
    spare_normal: Option<f64>,
}

impl Xoshiro256StarStar {
    /// State = four SplitMix64 outputs of `seed` (the seeding its authors recommend; never all 0).
    pub fn seed_from_u64(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        let s = [sm.next_u64(), sm.next_u64(), sm.next_u64(), sm.next_u64()];
        Self {
            s,
            spare_normal: None,
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal deviate (Marsaglia's polar method; every second call is free).
    pub fn next_normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        loop {
            let u = 2.0 * self.next_f64() - 1.0;
            let v = 2.0 * self.next_f64() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let f = (-2.0 * s.ln() / s).sqrt();
                self.spare_normal = Some(v * f);
                return u * f;
            }
        }
    }
}

/// Raster indices of the `l` most salient pixels, most salient first (ties: lower index first).
///
/// A map quantised to 256 levels (every value `f32(L) · f32(1/255)`, as the VSF saliency is) takes
/// the histogram path of `top_l_quantised`, O(H·W + l) with no comparison sort; any other map
/// takes the general path [`top_l_indices_by_sort`]. Both give the same indices.
pub fn top_l_indices(saliency: &[f32], l: usize) -> Result<Vec<u32>> {
    check_size(saliency)?;
    match quantised_levels(saliency) {
        Some((levels, hist)) => {
            check_l(saliency.len(), l)?;
            Ok(top_l_quantised(&levels, &hist, l))
        }
        None => top_l_indices_by_sort(saliency, l),
    }
}

fn check_size(saliency: &[f32]) -> Result<()> {
    let n = saliency.len();
    if n == 0 {
        return Err(CoreError::invalid("saliency", "is empty"));
    }
    if n > u32::MAX as usize {
        return Err(CoreError::invalid(
            "saliency",
            format!("has {n} pixels, more than 2^32 − 1"),
        ));
    }
    Ok(())
}

fn check_l(n: usize, l: usize) -> Result<()> {
    if l == 0 {
        return Err(CoreError::invalid("l", "must be at least 1"));
    }
    if l > n {
        return Err(CoreError::invalid(
            "l",
            format!("{l} exceeds the number of pixels of the saliency map ({n})"),
        ));
    }
    Ok(())
}

/// [`top_l_indices`] for any finite float map: a partial selection (`select_nth_unstable`,
/// O(H·W)) on integer sort keys, then a sort of the top `l` only.
pub fn top_l_indices_by_sort(saliency: &[f32], l: usize) -> Result<Vec<u32>> {
    check_size(saliency)?;
    let n = saliency.len();
    if let Some(i) = saliency.iter().position(|v| !v.is_finite()) {
        return Err(CoreError::invalid(
            "saliency",
            format!(
                "holds a non-finite value ({}) at flat index {i}",
                saliency[i]
            ),
        ));
    }
    check_l(n, l)?;
    // One u64 key per pixel whose ascending order is (saliency descending, index ascending): the
    // high half is the saliency's bit pattern mapped to an order-preserving integer and
    // complemented, the low half the raster index. Integer keys make the selection and the sort
    // cheap (no closure, no random access into the map).
    let mut keys: Vec<u64> = saliency
        .iter()
        .enumerate()
        .map(|(i, &v)| ((!ordered_bits(v) as u64) << 32) | i as u64)
        .collect();
    if l < n {
        keys.select_nth_unstable(l - 1);
        keys.truncate(l);
    }
    keys.sort_unstable();
    Ok(keys.into_iter().map(|k| k as u32).collect())
}

/// `f32(L) · f32(1/255)` for every level L: the values a u8-quantised map (such as the VSF
/// saliency, OpenCV's `convertTo(CV_32F, 1.0f/255.0f)`) holds.
#[cfg(test)]
const fn level_values() -> [f32; 256] {
    let mut t = [0.0f32; 256];
    let mut i = 0;
    while i < 256 {
        t[i] = i as f32 * (1.0f32 / 255.0f32);
        i += 1;
    }
    t
}
#[cfg(test)]
static LEVEL_VALUE: [f32; 256] = level_values();

/// The level (0..=255) of every pixel and the 256-bin histogram of the levels, if every value of
/// the map is exactly `f32(L) · f32(1/255)` for some L (−0.0 counts as level 0, as it ties with
/// +0.0 in the general order); `None` otherwise (any other value, NaN, ±∞).
///
/// These values are strictly increasing in L, so ordering pixels by (level descending, raster
/// ascending) is exactly the general order (saliency descending, raster ascending).
fn quantised_levels(saliency: &[f32]) -> Option<(Vec<u8>, [u32; 256])> {
    let mut levels = vec![0u8; saliency.len()];
    // Pass 1, vectorisable (no table lookup, no histogram): the level of every pixel and
    // whether the value is exactly that level's.
    const CHUNK: usize = 64;
    for (c, o) in saliency.chunks(CHUNK).zip(levels.chunks_mut(CHUNK)) {
        let mut ok = true;
        for (&v, o) in c.iter().zip(o.iter_mut()) {
            // NaN → 0 (`max` returns the other operand), negatives → 0, large values → 255:
            // all of them fail the equality test below; −0.0 passes as level 0, rightly.
            #[allow(clippy::manual_clamp)] // f32::clamp would keep NaN; max/min map it to 0
            let x = (v * 255.0 + 0.5).max(0.0).min(255.0);
            // SAFETY: x is finite and in [0, 255].
            let q = unsafe { x.to_int_unchecked::<i32>() };
            ok &= q as f32 * (1.0f32 / 255.0f32) == v;
            *o = q as u8;
        }
        if !ok {
            return None;
        }
    }
    // Pass 2: the histogram, in four sub-histograms: neighbouring pixels often share a level,
    // and with one table every increment would wait for the previous one through memory.
    let mut hist = [[0u32; 256]; 4];
    let mut chunks = levels.chunks_exact(4);
    for c in &mut chunks {
        for j in 0..4 {
            hist[j][c[j] as usize] += 1;
        }
    }
    for &q in chunks.remainder() {
        hist[0][q as usize] += 1;
    }
    let mut total = [0u32; 256];
    for (i, t) in total.iter_mut().enumerate() {
        *t = hist[0][i] + hist[1][i] + hist[2][i] + hist[3][i];
    }
    Some((levels, total))
}

/// [`top_l_indices`] for a quantised map (levels and histogram from [`quantised_levels`]),
/// without a comparison sort: the order is level-major with raster order within a level, so
/// the top `l` are all pixels above a cut-off level plus the first pixels of the cut-off level,
/// and one stable counting-sort pass over the pixels at or above the cut-off places each at its
/// rank. O(H·W + l).
fn top_l_quantised(levels: &[u8], hist: &[u32; 256], l: usize) -> Vec<u32> {
    // next[L] = rank of the next pixel of level L (pixels of the levels above come first).
    let mut next = [0usize; 256];
    let mut above = 0usize;
    let mut cut = 0usize;
    for lv in (0..256).rev() {
        next[lv] = above;
        above += hist[lv] as usize;
        if above >= l {
            cut = lv;
            break;
        }
    }
    let cut = cut as u8;
    let mut top = vec![0u32; l];
    // Chunks of 16 levels with no candidate are skipped in one (vectorised) test: the salient
    // pixels are few (l ≪ H·W) and clustered.
    let mut base = 0usize;
    for chunk in levels.chunks(16) {
        if chunk.iter().fold(0u8, |m, &q| m.max(q)) >= cut {
            for (j, &q) in chunk.iter().enumerate() {
                if q >= cut {
                    let p = next[q as usize];
                    // Only the cut-off level can run past rank l − 1.
                    if p < l {
                        top[p] = (base + j) as u32;
                        next[q as usize] = p + 1;
                    }
                }
            }
        }
        base += chunk.len();
    }
    top
}

/// A u32 whose unsigned order is the numeric order of the finite f32 `v` (−0 and +0 equal).
#[inline]
fn ordered_bits(v: f32) -> u32 {
    let b = (v + 0.0).to_bits(); // −0.0 + 0.0 = +0.0
    if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// The rank a standard-normal deviate `z` selects among `l` kept pixels: `min(⌊|z|·l/3⌋, l−1)`.
#[inline]
pub fn rank_from_normal(z: f64, l: usize) -> usize {
    let r = (z.abs() * l as f64 / 3.0).floor();
    // `as` saturates (and maps NaN to 0), so a huge |z| clamps to l−1 as well.
    (r as usize).min(l - 1)
}

/// `k` hypothetic gaze points from an H×W saliency map (row-major), as `[x, y]` pixel
/// coordinates (x = column, y = row, pixel centres at integers), reproducible for a given `seed`.
///
/// Errors: empty map or `width·height ≠ saliency.len()`, non-finite saliency, `l == 0`,
/// `k == 0`, `l > H·W`. Draws are with replacement (each picks a rank), so `k` may exceed `l`:
/// a box smaller than `k` pixels still gets its `k` points.
pub fn sample_hypothetic_gaze(
    saliency: &[f32],
    height: usize,
    width: usize,
    l: usize,
    k: usize,
    seed: u64,
) -> Result<Vec<[f64; 2]>> {
    if height == 0 || width == 0 {
        return Err(CoreError::invalid(
            "saliency",
            format!("is empty ({height}×{width})"),
        ));
    }
    if height.checked_mul(width) != Some(saliency.len()) {
        return Err(CoreError::invalid(
            "saliency",
            format!("has {} values, not {height}×{width}", saliency.len()),
        ));
    }
    if k == 0 {
        return Err(CoreError::invalid("k", "must be at least 1"));
    }
    let top = top_l_indices(saliency, l)?;
    Ok(draw_points(&top, width, k, seed))
}

/// `k` points drawn from the ranked pixels `top` (the top l, most salient first).
fn draw_points(top: &[u32], width: usize, k: usize, seed: u64) -> Vec<[f64; 2]> {
    let mut rng = Xoshiro256StarStar::seed_from_u64(seed);
    (0..k)
        .map(|_| {
            let i = top[rank_from_normal(rng.next_normal(), top.len())] as usize;
            [(i % width) as f64, (i / width) as f64]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn xoshiro_reference_vector() {
        // First outputs of xoshiro256** for state {1, 2, 3, 4} (the reference C code).
        let mut r = Xoshiro256StarStar {
            s: [1, 2, 3, 4],
            spare_normal: None,
        };
        let got: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(got, vec![11520, 0, 1509978240, 1215971899390074240]);
    }

    #[test]
    fn splitmix_reference_vector() {
        // SplitMix64 seeded with 1234567 (the values the reference implementation prints).
        let mut s = SplitMix64::new(1234567);
        assert_eq!(s.next_u64(), 6457827717110365317);
        assert_eq!(s.next_u64(), 3203168211198807973);
    }

    #[test]
    fn normals_have_unit_moments() {
        let mut r = Xoshiro256StarStar::seed_from_u64(7);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.next_normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
        // P(|z| < 1) ≈ 0.6827
        let inside = xs.iter().filter(|x| x.abs() < 1.0).count() as f64 / n as f64;
        assert!((inside - 0.6827).abs() < 0.005, "P(|z|<1) = {inside}");
    }

    #[test]
    fn top_l_orders_by_saliency_then_index() {
        let s = [0.5f32, 0.9, 0.5, 0.1, 0.9, 0.5];
        assert_eq!(top_l_indices(&s, 6).unwrap(), vec![1, 4, 0, 2, 5, 3]);
        assert_eq!(top_l_indices(&s, 3).unwrap(), vec![1, 4, 0]);
        assert_eq!(top_l_indices(&s, 1).unwrap(), vec![1]);
    }

    #[test]
    fn key_order_matches_numeric_order() {
        let s = [
            -1.5f32,
            0.0,
            -0.0,
            2.0,
            -3.0e-41,
            1.0e-41,
            f32::MAX,
            f32::MIN,
            0.25,
        ];
        assert_eq!(
            top_l_indices(&s, s.len()).unwrap(),
            vec![6, 3, 8, 5, 1, 2, 4, 0, 7]
        );
    }

    #[test]
    fn rank_mapping() {
        assert_eq!(rank_from_normal(0.0, 10), 0);
        assert_eq!(rank_from_normal(-0.29, 10), 0);
        assert_eq!(rank_from_normal(0.31, 10), 1);
        assert_eq!(rank_from_normal(2.99, 10), 9);
        assert_eq!(rank_from_normal(3.5, 10), 9);
        assert_eq!(rank_from_normal(f64::INFINITY, 10), 9);
        assert_eq!(rank_from_normal(5.0, 1), 0);
    }

    #[test]
    fn errors_name_the_argument() {
        let s = vec![0.5f32; 12];
        let arg = |r: Result<Vec<[f64; 2]>>| match r {
            Err(CoreError::InvalidArgument { arg, .. }) => arg,
            other => panic!("expected an error, got {other:?}"),
        };
        assert_eq!(arg(sample_hypothetic_gaze(&s, 3, 4, 5, 0, 1)), "k");
        assert_eq!(arg(sample_hypothetic_gaze(&s, 3, 4, 0, 1, 1)), "l");
        assert_eq!(arg(sample_hypothetic_gaze(&s, 3, 4, 13, 2, 1)), "l");
        assert_eq!(arg(sample_hypothetic_gaze(&s, 4, 4, 5, 2, 1)), "saliency");
        assert_eq!(arg(sample_hypothetic_gaze(&[], 0, 4, 5, 2, 1)), "saliency");
        let mut bad = s.clone();
        bad[7] = f32::NAN;
        assert_eq!(arg(sample_hypothetic_gaze(&bad, 3, 4, 5, 2, 1)), "saliency");
        bad[7] = f32::INFINITY;
        assert_eq!(arg(sample_hypothetic_gaze(&bad, 3, 4, 5, 2, 1)), "saliency");
    }

    #[test]
    fn more_points_than_kept_pixels_repeat_them() {
        // 12 pixels, l = 5, k = 40: every point is one of the 5 most salient pixels.
        let s: Vec<f32> = (0..12).map(|i| i as f32 / 11.0).collect();
        let pts = sample_hypothetic_gaze(&s, 3, 4, 5, 40, 7).unwrap();
        assert_eq!(pts.len(), 40);
        let top: Vec<[f64; 2]> = (7..12).map(|i| [(i % 4) as f64, (i / 4) as f64]).collect();
        assert!(pts.iter().all(|p| top.contains(p)), "{pts:?}");
        // The first points are those of a smaller k with the same seed (one draw per point).
        assert_eq!(
            sample_hypothetic_gaze(&s, 3, 4, 5, 3, 7).unwrap(),
            pts[..3].to_vec()
        );
    }

    #[test]
    fn ranks_favour_the_top() {
        // A map whose saliency equals minus the raster index: rank r is pixel r.
        let (h, w) = (40usize, 50usize);
        let s: Vec<f32> = (0..h * w).map(|i| -(i as f32)).collect();
        let l = 600;
        // k ≤ l, so 40 seeds × 500 draws.
        let ranks: Vec<usize> = (0..40u64)
            .flat_map(|seed| sample_hypothetic_gaze(&s, h, w, l, 500, seed).unwrap())
            .map(|p| p[1] as usize * w + p[0] as usize)
            .collect();
        let mut hist = [0usize; 3];
        for &r in &ranks {
            hist[r * 3 / l] += 1;
        }
        // |z| < 1, 1 ≤ |z| < 2, |z| ≥ 2: 68.3 %, 27.2 %, 4.6 %.
        let frac: Vec<f64> = hist
            .iter()
            .map(|&c| c as f64 / ranks.len() as f64)
            .collect();
        assert!((frac[0] - 0.6827).abs() < 0.015, "{frac:?}");
        assert!((frac[1] - 0.2718).abs() < 0.015, "{frac:?}");
        assert!((frac[2] - 0.0455).abs() < 0.01, "{frac:?}");
    }

    /// A map of `n` values `f32(L) · f32(1/255)` with `L` uniform among the top `n_levels` levels.
    fn quantised_map(rng: &mut Xoshiro256StarStar, n: usize, n_levels: u64) -> Vec<f32> {
        (0..n)
            .map(|_| LEVEL_VALUE[(255 - rng.next_u64() % n_levels) as usize])
            .collect()
    }

    #[test]
    fn quantised_path_matches_the_general_path() {
        // Random sizes, level counts (2 → many ties … 256), l from 1 to H·W, many seeds: the
        // histogram path must give the very indices and points of the sort path.
        let mut rng = Xoshiro256StarStar::seed_from_u64(2024);
        for case in 0..400u64 {
            let h = 1 + (rng.next_u64() % 90) as usize;
            let w = 1 + (rng.next_u64() % 90) as usize;
            let n = h * w;
            let n_levels = [1u64, 2, 3, 17, 256][(case % 5) as usize];
            let mut s = quantised_map(&mut rng, n, n_levels);
            if case % 7 == 0 {
                // Sparse salient pixels over a zero background (the usual shape of a VSF map),
                // with −0.0 among the zeros (equal to +0.0 in the general order).
                for (i, v) in s.iter_mut().enumerate() {
                    if !rng.next_u64().is_multiple_of(10) {
                        *v = if i % 3 == 0 { -0.0 } else { 0.0 };
                    }
                }
            }
            assert!(
                quantised_levels(&s).is_some(),
                "case {case}: map not recognised as quantised"
            );
            let l = match case % 4 {
                0 => n,
                1 => 1,
                _ => 1 + (rng.next_u64() as usize) % n,
            };
            let fast = top_l_indices(&s, l).unwrap();
            let general = top_l_indices_by_sort(&s, l).unwrap();
            assert_eq!(
                fast, general,
                "case {case}: {h}×{w}, l = {l}, {n_levels} levels"
            );
            let k = 1 + (rng.next_u64() as usize) % l;
            let seed = rng.next_u64();
            assert_eq!(
                sample_hypothetic_gaze(&s, h, w, l, k, seed).unwrap(),
                draw_points(&general, w, k, seed),
                "case {case}"
            );
        }
    }

    #[test]
    fn unquantised_maps_take_the_general_path() {
        let mut rng = Xoshiro256StarStar::seed_from_u64(5);
        let base = quantised_map(&mut rng, 600, 256);
        // Values a u8 map never holds: off by one ulp, L/255 computed another way when it
        // differs, above 1, negative, non-finite.
        let mut bad_values = vec![
            f32::from_bits(LEVEL_VALUE[77].to_bits() + 1),
            1.5,
            -LEVEL_VALUE[3],
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            256.0 / 255.0,
        ];
        bad_values.extend(
            (0..256)
                .map(|i| i as f32 / 255.0)
                .filter(|v| !LEVEL_VALUE.contains(v)),
        );
        for &bad in &bad_values {
            let mut s = base.clone();
            s[599 - (bad.to_bits() as usize % 600)] = bad;
            assert!(quantised_levels(&s).is_none(), "{bad} taken for a level");
            if bad.is_finite() {
                assert_eq!(
                    top_l_indices(&s, 100).unwrap(),
                    top_l_indices_by_sort(&s, 100).unwrap()
                );
            } else {
                assert!(top_l_indices(&s, 100).is_err());
            }
        }
        // The remainder (n not a multiple of 4) is checked too.
        let mut s = base[..599].to_vec();
        s[598] = 0.3;
        assert!(quantised_levels(&s).is_none());
        s[598] = LEVEL_VALUE[200];
        assert!(quantised_levels(&s).is_some());
    }

    proptest! {
        #[test]
        fn samples_are_top_l_pixels_and_reproducible(
            h in 1usize..20, w in 1usize..20, seed in any::<u64>(),
            vals in proptest::collection::vec(0u8..8, 400),
            lf in 0.0f64..1.0, kf in 0.0f64..1.0,
        ) {
            let n = h * w;
            // Few distinct values: many ties, which the raster tie-break must resolve.
            let s: Vec<f32> = vals[..n].iter().map(|&v| v as f32 / 7.0).collect();
            let l = 1 + ((n - 1) as f64 * lf) as usize;
            let k = 1 + ((l - 1) as f64 * kf) as usize;
            let a = sample_hypothetic_gaze(&s, h, w, l, k, seed).unwrap();
            let b = sample_hypothetic_gaze(&s, h, w, l, k, seed).unwrap();
            prop_assert_eq!(&a, &b);
            prop_assert_eq!(a.len(), k);
            // Reference top-l: full stable sort by descending saliency.
            let mut all: Vec<usize> = (0..n).collect();
            all.sort_by(|&i, &j| s[j].partial_cmp(&s[i]).unwrap());
            let top: std::collections::HashSet<usize> = all[..l].iter().copied().collect();
            for p in &a {
                prop_assert!(p[0] >= 0.0 && p[0] < w as f64 && p[1] >= 0.0 && p[1] < h as f64);
                prop_assert_eq!(p[0].fract(), 0.0);
                let i = p[1] as usize * w + p[0] as usize;
                prop_assert!(top.contains(&i), "pixel {} not among the top {}", i, l);
            }
            let expect: Vec<u32> = all[..l].iter().map(|&i| i as u32).collect();
            prop_assert_eq!(top_l_indices(&s, l).unwrap(), expect);
        }
    }
}
