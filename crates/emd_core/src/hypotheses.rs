//! The hypothetic gaze of several boxes of one frame in one call: per box, the VSF saliency of
//! its patch ([`saliency_vsf_into`]) and `k` points drawn from its `l` most salient pixels
//! ([`sample_hypothetic_gaze`]), with one saliency buffer reused for all boxes.
//!
//! It is exactly the two kernels called box by box; what it saves is the per-box overhead of
//! a caller in another language (one call, one fresh saliency map per box, and a pass over
//! each map to tell whether it is flat).

use crate::error::{CoreError, Result};
use crate::saliency::{saliency_vsf_into, ImageView, VsfOptions};
use crate::sampling::sample_hypothetic_gaze;

/// An integer crop `[x0, x1) × [y0, y1)` of the frame, in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crop {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// One past the last column.
    pub x1: usize,
    /// One past the last row.
    pub y1: usize,
}

/// What [`hypothetic_gaze_batch`] found for one crop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PatchResult {
    /// `k` points were drawn (pixel coordinates within the patch, x = column, y = row).
    Drawn,
    /// The saliency map is flat (all values equal, or a non-finite value): no salient part, no
    /// points; the caller decides what a flat patch means.
    Flat,
}

/// A borrowed 8-bit frame, gray or BGR, rows `row_stride` bytes apart (the parts of an
/// [`ImageView`], which crops are cut from).
#[derive(Debug, Clone, Copy)]
pub struct RawImage<'a> {
    /// The pixels, from the first one on.
    pub data: &'a [u8],
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
    /// 1 (gray) or 3 (BGR).
    pub channels: usize,
    /// Bytes from one row to the next.
    pub row_stride: usize,
}

/// Reusable scratch memory of [`hypothetic_gaze_batch`] (one saliency map of the largest crop).
#[derive(Debug, Default)]
pub struct HypothesisWorkspace {
    saliency: Vec<f32>,
}

impl HypothesisWorkspace {
    /// An empty workspace; the buffer grows on first use.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Whether a saliency map has no salient part: a non-finite value, or all values equal (the
/// numpy test `not all(isfinite(s)) or s.max() − s.min() <= 0`: for finite floats the
/// difference is 0 exactly when the two are equal, −0 and +0 included).
pub fn is_flat(saliency: &[f32]) -> bool {
    let Some(&first) = saliency.first() else {
        return true;
    };
    // Two mask reductions per block, which the compiler vectorises (a min/max pass with NaN
    // semantics does not, and cost more than the sampling itself).
    let (mut finite, mut same) = (true, true);
    for block in saliency.chunks(256) {
        let (mut f, mut s) = (true, true);
        for &v in block {
            f &= v.is_finite();
            s &= v == first;
        }
        finite &= f;
        same &= s;
    }
    !finite || same
}

/// `None` if [`is_flat`]`(saliency)`, else [`sample_hypothetic_gaze`]'s points, without a pass
/// over a map with contrast: "all values equal" is refuted at the first differing value, and
/// the sampler refuses any non-finite value (its level pass admits only exact levels, its sort
/// path checks), so a map it accepts is finite and one it refuses is flat if it holds one.
pub fn draw_unless_flat(
    saliency: &[f32],
    height: usize,
    width: usize,
    l: usize,
    k: usize,
    seed: u64,
) -> Result<Option<Vec<[f64; 2]>>> {
    let Some(&first) = saliency.first() else {
        return Ok(None);
    };
    if saliency.iter().all(|&v| v == first) {
        return Ok(None);
    }
    match sample_hypothetic_gaze(saliency, height, width, l, k, seed) {
        Ok(pts) => Ok(Some(pts)),
        Err(_) if saliency.iter().any(|v| !v.is_finite()) => Ok(None),
        Err(e) => Err(e),
    }
}

/// For each crop `i` of `image`: the VSF saliency of the patch, and unless it is flat, `k`
/// points drawn with `seeds[i]` from its `min(l, pixels)` most salient pixels, written to
/// `points[i·2k .. (i+1)·2k]` as (x, y) pairs. Returns one [`PatchResult`] per crop; the points of
/// a flat patch are left untouched.
///
/// Errors: `seeds` and crops of different lengths, `points` not `2·k·crops` long, a crop that
/// is empty or leaves the image, and the errors of the two kernels (e.g. `k` larger than a
/// patch's pixel count).
#[allow(clippy::too_many_arguments)]
pub fn hypothetic_gaze_batch(
    image: &RawImage<'_>,
    crops: &[Crop],
    l: usize,
    k: usize,
    seeds: &[u64],
    points: &mut [f64],
    ws: &mut HypothesisWorkspace,
) -> Result<Vec<PatchResult>> {
    if seeds.len() != crops.len() {
        return Err(CoreError::invalid(
            "seeds",
            format!("has {} seeds for {} crops", seeds.len(), crops.len()),
        ));
    }
    if points.len() != 2 * k * crops.len() {
        return Err(CoreError::invalid(
            "points",
            format!(
                "has {} values, {} crops of k = {k} points need {}",
                points.len(),
                crops.len(),
                2 * k * crops.len()
            ),
        ));
    }
    let RawImage {
        data,
        height: h,
        width: w,
        channels: ch,
        row_stride,
    } = *image;
    // Checked once here, so that the crops below can be sliced out of `data`.
    ImageView::new(data, h, w, ch, row_stride)?;
    let mut out = Vec::with_capacity(crops.len());
    for (i, (c, &seed)) in crops.iter().zip(seeds).enumerate() {
        if !(c.x0 < c.x1 && c.y0 < c.y1 && c.x1 <= w && c.y1 <= h) {
            return Err(CoreError::invalid(
                "crops",
                format!("crop {i} {c:?} is empty or outside the {w}×{h} image"),
            ));
        }
        let (ph, pw) = (c.y1 - c.y0, c.x1 - c.x0);
        let patch = ImageView::new(
            &data[c.y0 * row_stride + c.x0 * ch..],
            ph,
            pw,
            ch,
            row_stride,
        )?;
        let n = ph * pw;
        if ws.saliency.len() < n {
            ws.saliency.resize(n, 0.0);
        }
        let sal = &mut ws.saliency[..n];
        saliency_vsf_into(&patch, VsfOptions::default(), sal)?;
        let Some(pts) = draw_unless_flat(sal, ph, pw, l.min(n), k, seed)? else {
            out.push(PatchResult::Flat);
            continue;
        };
        for (o, p) in points[i * 2 * k..(i + 1) * 2 * k]
            .chunks_exact_mut(2)
            .zip(&pts)
        {
            o.copy_from_slice(p);
        }
        out.push(PatchResult::Drawn);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::saliency::saliency_vsf;
    use proptest::prelude::*;

    fn noise(len: usize, seed: u64) -> Vec<u8> {
        let mut r = crate::sampling::Xoshiro256StarStar::seed_from_u64(seed);
        (0..len).map(|_| (r.next_u64() >> 56) as u8).collect()
    }

    /// The two kernels box by box, on a copied patch (the reference).
    fn one_by_one(
        data: &[u8],
        w: usize,
        ch: usize,
        c: Crop,
        l: usize,
        k: usize,
        seed: u64,
    ) -> Result<Option<Vec<[f64; 2]>>> {
        let (ph, pw) = (c.y1 - c.y0, c.x1 - c.x0);
        let mut patch = Vec::new();
        for y in c.y0..c.y1 {
            patch.extend_from_slice(&data[(y * w + c.x0) * ch..(y * w + c.x1) * ch]);
        }
        let view = ImageView::new(&patch, ph, pw, ch, pw * ch).unwrap();
        let sal = saliency_vsf(&view, 1).unwrap();
        if is_flat(&sal) {
            return Ok(None);
        }
        sample_hypothetic_gaze(&sal, ph, pw, l.min(ph * pw), k, seed).map(Some)
    }

    #[test]
    fn flatness_is_the_numpy_test() {
        let numpy = |s: &[f32]| {
            let finite = s.iter().all(|v| v.is_finite());
            let (lo, hi) = s
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                    (a.min(v), b.max(v))
                });
            !finite || hi - lo <= 0.0
        };
        let mut cases: Vec<Vec<f32>> = vec![
            vec![0.0; 1000],
            vec![0.5],
            vec![-0.0, 0.0, 0.0],
            vec![0.25; 700],
        ];
        cases.push(
            (0..1000)
                .map(|i| if i == 999 { 0.1 } else { 0.0 })
                .collect(),
        );
        cases.push(
            (0..600)
                .map(|i| if i == 300 { f32::NAN } else { (i % 7) as f32 })
                .collect(),
        );
        cases.push(
            (0..600)
                .map(|i| if i == 599 { f32::INFINITY } else { 1.0 })
                .collect(),
        );
        cases.push((0..600).map(|i| i as f32 / 255.0).collect());
        for c in &cases {
            assert_eq!(is_flat(c), numpy(c), "{:?}", &c[..c.len().min(4)]);
        }
    }

    #[test]
    fn draw_unless_flat_is_is_flat_then_the_sampler() {
        let q = |i: usize| ((i * 37) % 256) as f32 * (1.0f32 / 255.0f32);
        let mut maps: Vec<Vec<f32>> = vec![vec![0.0; 64], vec![-0.0, 0.0, 0.0, 0.0], vec![0.3; 64]];
        maps.push((0..64).map(q).collect()); // quantised levels: histogram path
        maps.push((0..64).map(|i| q(i) + 1e-4).collect()); // other floats: sort path
        maps.push(
            (0..64)
                .map(|i| if i == 40 { f32::NAN } else { q(i) })
                .collect(),
        );
        maps.push(
            (0..64)
                .map(|i| if i == 0 { f32::INFINITY } else { 0.5 })
                .collect(),
        );
        maps.push(
            (0..64)
                .map(|i| if i == 63 { f32::NEG_INFINITY } else { q(i) })
                .collect(),
        );
        maps.push(vec![f32::NAN; 64]);
        for m in &maps {
            for (l, k) in [(20, 5), (64, 64), (3, 5), (64, 1)] {
                let want = if is_flat(m) {
                    Ok(None)
                } else {
                    sample_hypothetic_gaze(m, 8, 8, l, k, 9).map(Some)
                };
                assert_eq!(
                    draw_unless_flat(m, 8, 8, l, k, 9),
                    want,
                    "{:?} l={l} k={k}",
                    &m[..4]
                );
            }
        }
    }

    #[test]
    fn flat_patches_are_reported_and_keep_their_points() {
        let (h, w) = (40, 60);
        let mut data = vec![128u8; h * w * 3];
        data[..w * 3 * 20].copy_from_slice(&noise(w * 3 * 20, 1)); // rows 0..20 textured
        let img = RawImage {
            data: &data,
            height: h,
            width: w,
            channels: 3,
            row_stride: w * 3,
        };
        let crops = [
            Crop {
                x0: 0,
                y0: 0,
                x1: 30,
                y1: 15,
            },
            Crop {
                x0: 10,
                y0: 25,
                x1: 50,
                y1: 40,
            },
        ];
        let mut pts = vec![-1.0; 2 * 5 * 2];
        let r = hypothetic_gaze_batch(
            &img,
            &crops,
            100,
            5,
            &[7, 8],
            &mut pts,
            &mut HypothesisWorkspace::new(),
        )
        .unwrap();
        assert_eq!(r, vec![PatchResult::Drawn, PatchResult::Flat]);
        assert!(pts[10..].iter().all(|&v| v == -1.0));
        assert!(pts[..10]
            .chunks(2)
            .all(|p| p[0] >= 0.0 && p[0] < 30.0 && p[1] >= 0.0 && p[1] < 15.0));
    }

    #[test]
    fn rejects_bad_crops_and_lengths() {
        let data = noise(20 * 20, 2);
        let img = RawImage {
            data: &data,
            height: 20,
            width: 20,
            channels: 1,
            row_stride: 20,
        };
        let mut ws = HypothesisWorkspace::new();
        let ok = [Crop {
            x0: 0,
            y0: 0,
            x1: 10,
            y1: 10,
        }];
        let mut pts = vec![0.0; 2 * 3];
        assert!(hypothetic_gaze_batch(&img, &ok, 50, 3, &[], &mut pts, &mut ws).is_err());
        assert!(hypothetic_gaze_batch(&img, &ok, 50, 3, &[1], &mut pts[..4], &mut ws).is_err());
        let out = [Crop {
            x0: 15,
            y0: 0,
            x1: 21,
            y1: 10,
        }];
        assert!(hypothetic_gaze_batch(&img, &out, 50, 3, &[1], &mut pts, &mut ws).is_err());
        let empty = [Crop {
            x0: 5,
            y0: 5,
            x1: 5,
            y1: 10,
        }];
        assert!(hypothetic_gaze_batch(&img, &empty, 50, 3, &[1], &mut pts, &mut ws).is_err());
        // k larger than a patch's pixels: drawn with replacement, exactly as box by box.
        let tiny = [Crop {
            x0: 0,
            y0: 0,
            x1: 3,
            y1: 3,
        }];
        assert!(
            one_by_one(&data, 20, 1, tiny[0], 50, 9, 1)
                .unwrap()
                .is_some(),
            "the 3×3 noise patch is not flat"
        );
        let mut pts10 = vec![0.0; 2 * 10];
        let r = hypothetic_gaze_batch(&img, &tiny, 50, 10, &[1], &mut pts10, &mut ws).unwrap();
        assert_eq!(r, vec![PatchResult::Drawn]);
        let want = one_by_one(&data, 20, 1, tiny[0], 50, 10, 1)
            .unwrap()
            .unwrap();
        let got: Vec<[f64; 2]> = pts10.chunks(2).map(|p| [p[0], p[1]]).collect();
        assert_eq!(got, want);
        // A stride that does not fit the buffer.
        let bad = RawImage {
            row_stride: 30,
            ..img
        };
        assert!(hypothetic_gaze_batch(&bad, &ok, 50, 3, &[1], &mut pts, &mut ws).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn equals_the_kernels_box_by_box(
            h in 4usize..70,
            w in 4usize..90,
            bgr in any::<bool>(),
            boxes in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0, any::<u64>()), 1..5),
            l in 1usize..3000,
            k in 1usize..8,
            seed in any::<u64>(),
        ) {
            let ch = if bgr { 3 } else { 1 };
            let data = noise(h * w * ch, seed);
            let img = RawImage { data: &data, height: h, width: w, channels: ch, row_stride: w * ch };
            // Crops of at least 3×3 pixels (so k ≤ 8 < 9 pixels).
            let crops: Vec<Crop> = boxes.iter().map(|&(a, b, c, d, _)| {
                let x0 = (a * (w - 3) as f64) as usize;
                let y0 = (b * (h - 3) as f64) as usize;
                let x1 = x0 + 3 + (c * (w - x0 - 3) as f64) as usize;
                let y1 = y0 + 3 + (d * (h - y0 - 3) as f64) as usize;
                Crop { x0, y0, x1, y1 }
            }).collect();
            let seeds: Vec<u64> = boxes.iter().map(|b| b.4).collect();
            let mut pts = vec![0.0; 2 * k * crops.len()];
            let mut ws = HypothesisWorkspace::new();
            let want: Result<Vec<_>> = crops.iter().zip(&seeds).map(|(c, &s)| one_by_one(&data, w, ch, *c, l, k, s)).collect();
            let r = hypothetic_gaze_batch(&img, &crops, l, k, &seeds, &mut pts, &mut ws);
            // An error (none expected for these crops): the first refusing box's, as box by box.
            let (want, r) = match (want, r) {
                (Err(a), Err(b)) => { prop_assert_eq!(a, b); return Ok(()); }
                (want, r) => (want.unwrap(), r.unwrap()),
            };
            for (i, want) in want.into_iter().enumerate() {
                match want {
                    None => prop_assert_eq!(r[i], PatchResult::Flat),
                    Some(want) => {
                        prop_assert_eq!(r[i], PatchResult::Drawn);
                        let got: Vec<[f64; 2]> = pts[i * 2 * k..(i + 1) * 2 * k].chunks(2).map(|p| [p[0], p[1]]).collect();
                        prop_assert_eq!(got, want);
                    }
                }
            }
        }
    }
}
