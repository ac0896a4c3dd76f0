//! VSF saliency (Montabone & Soto 2010, "Human detection using a mobile platform and novel
//! features derived from a visual saliency mechanism"), computed on an integral image and
//! **bit-identical** to OpenCV's `cv2.saliency.StaticSaliencyFineGrained` (opencv-contrib 5.1).
//!
//! # The arithmetic, step by step (every rounding is OpenCV's)
//! 1. BGR → gray. OpenCV 5.1 (its IPP/SIMD path, which is what the wheels run) computes
//!    `(3735·B + 19235·G + 9798·R + 2^14) >> 15`. This formula was checked against
//!    `cv2.cvtColor(…, COLOR_BGR2GRAY)` on all 2^24 colours (0 differences); the classic 14-bit
//!    coefficients (1868/9617/4899) differ on 43 864 colours. Gray input is used as is.
//! 2. Two 3×3 Gaussian blurs with σ = 0 (OpenCV then uses its fixed kernel ¼·[1 2 1]) in
//!    fixed point: `(Σ w·p + 8) >> 4` with w = [1 2 1]ᵀ[1 2 1], exact integer arithmetic,
//!    border `BORDER_REFLECT_101` (a 1-pixel axis reflects onto itself).
//! 3. A float32 integral image I of size (H+1)×(W+1): `I[y+1][x+1] = I[y][x+1] + rowprefix_y(x)`,
//!    one f32 addition per entry (the integer row prefix is exact in f32), so sums above 2^24 are
//!    rounded exactly as OpenCV rounds them.
//! 4. For each surround half-size n ∈ {12, 24, 48, 28, 56, 112} and pixel (x, y): the box covers
//!    rows/cols [p−n+1, p+n] clamped to the image; `S = ((I[y2][x2] + I[y1][x1]) − I[y2][x1]) −
//!    I[y1][x2]` in f32 (that order), the surround mean excluding the centre c is
//!    `m = (S − c) / (area − 1)` in f32, and `d = c − m`; on += trunc(d) if d > 0,
//!    off += trunc(−d) if d < 0 (each truncated to u8 — wrapping modulo 256 as the x86 conversion
//!    does, a case that cannot occur for real images).
//! 5. on and off (sums over the 6 scales, ≤ 1530) are each normalised by their own image maximum:
//!    `trunc(255.0_f64 · f64(f32(v) / f32(max)))` as u8.
//! 6. `trunc(255.0_f64 · f64(f32(on′ + off′)) / f64(f32(mx)))` with mx = max over the image of
//!    on′ and off′, truncated to u8 (wrapping above 255, as OpenCV's conversion does on x86).
//! 7. Output `f32(u8) · f32(1/255)` (OpenCV's `convertTo(CV_32F, 1.0f/255.0f)`), in [0, 1].
//!
//! Where OpenCV divides 0 by 0 (a flat image, a 1×1 image, a channel with no response) its
//! result is undefined by the C++ standard; the x86 build returns 0 there and so do we: a flat
//! image gives an all-zero map.
//!
//! # Speed
//! Every pass runs over contiguous row slices; the hot passes are compiled three times
//! (portable, AVX2 + FMA, AVX-512) and picked at run time. Step 4 (all six scales of one row,
//! see `BlockKernel::row`), the row prefix sums of step 3 and the BGR→gray conversion are
//! written with explicit AVX2/AVX-512 intrinsics, the rest is vectorised by LLVM. Integer
//! arithmetic wherever it is exact, f32 exactly where OpenCV uses f32 (Rust never fuses or
//! reorders float operations on its own, so the vectorised result equals the scalar one bit
//! for bit). What makes step 4 fast, exactly:
//! - the surround mean `(S − c)/den` is computed without the divider as
//!   `fma(fma(−q0, den, S − c), 1/den, q0)`, `q0 = (S − c)·(1/den)`, which is the correctly
//!   rounded quotient for every f32 numerator and every integer den ≤ 2²¹ (proof at
//!   `exact_quotient_f32`, checked on every denominator); the divider (10 cycles per 16 f32
//!   lanes) was the bound of the loop once the rest was trimmed;
//! - the integer tail runs in 16-bit lanes for 32 pixels at once (`vpackssdw`), with on/off =
//!   (Σ|t| ± Σt)/2, valid when every |t| ≤ 255, which is checked (one OR per scale): a step
//!   where it fails is redone by the exact 32-bit code, which wraps |t| mod 256 as OpenCV does;
//! - the kernel reads the gray row as bytes, keeps the row maxima in registers and writes
//!   `on | off << 16` into the output buffer, which step 5 normalises in place (no on/off
//!   buffers, 1.2 MB less traffic at 640×480);
//! - the integral rows are 64-byte aligned and padded (127 zeros on the left, copies of the row
//!   total on the right), so box clamping at the border needs no separate code path.
//!
//! Step 5 needs no division either: OpenCV's `trunc(255·f32(v/m))` equals ⌊255·v/m⌋ for every
//! v ≤ m ≤ 1530, computed as `trunc(v·f32(255/m) + 2⁻¹¹)` (see `scaled`; checked on all 1.2
//! million cases). Optional row-band threading (`std::thread::scope`) keeps results identical:
//! the only sequential dependency (the f32 integral along y) is split by columns instead.
//!
//! Tried and measured slower (criterion and `examples/vsf_loop.rs`, same machine): an exact
//! integer reformulation of step 4 with a reciprocal and a remainder correction (more uops than
//! the division), streaming stages 1–3 row by row through a 226-row integral ring (3–7 % slower
//! even at 1280×720), lookup tables, column tiling.

use crate::error::{CoreError, Result};

/// The surround half-sizes n of OpenCV's implementation (3·4, 3·4·2, 3·4·4, 7·4, 7·4·2, 7·4·4).
pub const SURROUND_HALF_SIZES: [usize; 6] = [12, 24, 48, 28, 56, 112];

/// Integral rows are padded by this many columns on the left (zeros) and right (the row total),
/// which turns the border clamp of every box into plain contiguous reads. At least the largest
/// surround half-size, 112; 127 puts column x at index 128 + x, so with 64-byte aligned rows the
/// corner loads of the scales n ≡ 0 (mod 16) do not straddle cache lines.
const PAD: usize = 127;

/// The smallest share of the image worth a thread of its own (see [`VsfOptions::threads`]).
pub const MIN_PIXELS_PER_THREAD: usize = 65_536;

/// A borrowed 8-bit image: gray (1 channel) or BGR (3 interleaved channels), rows `row_stride`
/// bytes apart, so a crop of a larger frame is used without copying.
#[derive(Clone, Copy, Debug)]
pub struct ImageView<'a> {
    data: &'a [u8],
    height: usize,
    width: usize,
    channels: usize,
    row_stride: usize,
}

impl<'a> ImageView<'a> {
    /// Checks the geometry: 1 or 3 channels, non-empty, `row_stride ≥ width·channels`, and
    /// `data` long enough for the last row.
    pub fn new(
        data: &'a [u8],
        height: usize,
        width: usize,
        channels: usize,
        row_stride: usize,
    ) -> Result<Self> {
        if channels != 1 && channels != 3 {
            return Err(CoreError::invalid(
                "image",
                format!("must have 1 (gray) or 3 (BGR) channels, got {channels}"),
            ));
        }
        if height == 0 || width == 0 {
            return Err(CoreError::invalid(
                "image",
                format!("is empty ({height}×{width}); it needs at least one pixel"),
            ));
        }
        let row_len = width
            .checked_mul(channels)
            .ok_or_else(|| CoreError::invalid("image", "width overflows"))?;
        if row_stride < row_len {
            return Err(CoreError::invalid(
                "row_stride",
                format!("{row_stride} is smaller than one row ({width} pixels × {channels} channels = {row_len} bytes)"),
            ));
        }
        let needed = (height - 1)
            .checked_mul(row_stride)
            .and_then(|v| v.checked_add(row_len))
            .ok_or_else(|| CoreError::invalid("image", "size overflows"))?;
        if data.len() < needed {
            return Err(CoreError::invalid(
                "image",
                format!(
                    "buffer holds {} bytes but {height} rows of stride {row_stride} need {needed}",
                    data.len()
                ),
            ));
        }
        Ok(Self {
            data,
            height,
            width,
            channels,
            row_stride,
        })
    }

    /// A C-contiguous gray image.
    pub fn gray(data: &'a [u8], height: usize, width: usize) -> Result<Self> {
        Self::new(data, height, width, 1, width)
    }

    /// A C-contiguous BGR image.
    pub fn bgr(data: &'a [u8], height: usize, width: usize) -> Result<Self> {
        Self::new(data, height, width, 3, width.saturating_mul(3))
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// 1 (gray) or 3 (BGR).
    pub fn channels(&self) -> usize {
        self.channels
    }

    #[inline(always)]
    fn row(&self, y: usize) -> &'a [u8] {
        &self.data[y * self.row_stride..][..self.width * self.channels]
    }
}

/// Instruction sets the hot loops are compiled for; [`Isa::detect`] picks the best one present.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// Baseline of the target (SSE2 on x86-64).
    Portable,
    /// AVX2 (256-bit vectors).
    Avx2,
    /// AVX-512 F/BW/VL/DQ (512-bit vectors).
    Avx512,
}

impl Isa {
    /// The best instruction set this CPU supports.
    pub fn detect() -> Isa {
        if Isa::Avx512.is_available() {
            Isa::Avx512
        } else if Isa::Avx2.is_available() {
            Isa::Avx2
        } else {
            Isa::Portable
        }
    }

    /// Whether this CPU can run the kernels compiled for `self`.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// Options of [`saliency_vsf_with`].
#[derive(Clone, Copy, Debug)]
pub struct VsfOptions {
    /// Worker threads (≥ 1), an upper bound: each thread gets at least 16 rows and
    /// [`MIN_PIXELS_PER_THREAD`] pixels, so small images run on one. The result does not depend
    /// on the thread count.
    pub threads: usize,
    /// Force an instruction set (tests, benchmarks); `None` = [`Isa::detect`]. The result does
    /// not depend on it.
    pub isa: Option<Isa>,
    /// The smallest number of pixels a thread is given (default [`MIN_PIXELS_PER_THREAD`]).
    pub min_pixels_per_thread: usize,
}

impl Default for VsfOptions {
    fn default() -> Self {
        Self {
            threads: 1,
            isa: None,
            min_pixels_per_thread: MIN_PIXELS_PER_THREAD,
        }
    }
}

/// VSF saliency map of `image` (H×W, row-major, values in [0, 1] in steps of 1/255),
/// identical to `cv2.saliency.StaticSaliencyFineGrained().computeSaliency(image)`.
pub fn saliency_vsf(image: &ImageView<'_>, threads: usize) -> Result<Vec<f32>> {
    saliency_vsf_with(
        image,
        VsfOptions {
            threads,
            ..VsfOptions::default()
        },
    )
}

/// [`saliency_vsf`] with explicit [`VsfOptions`].
pub fn saliency_vsf_with(image: &ImageView<'_>, opts: VsfOptions) -> Result<Vec<f32>> {
    let mut out = vec![0.0f32; image.height * image.width];
    saliency_vsf_into(image, opts, &mut out)?;
    Ok(out)
}

/// Reusable scratch memory of [`saliency_vsf_into`] (1 byte per pixel plus the padded integral
/// image, 4·(H+1)·(W+241) bytes; the on/off sums live in the output buffer). Reusing it across frames avoids the allocation and
/// page-fault cost of fresh buffers, which is a sizeable part of a ~1 ns/pixel kernel.
#[derive(Default, Debug)]
pub struct VsfWorkspace {
    gray: Vec<u8>,
    integral: Vec<f32>,
}

impl VsfWorkspace {
    /// An empty workspace; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Bytes currently held.
    pub fn capacity_bytes(&self) -> usize {
        self.gray.capacity() + 4 * self.integral.capacity()
    }

    /// Sized buffers (every element is overwritten by the stages before it is read, except
    /// integral row 0, which is cleared here, and the LANES bytes of gray padding after the
    /// last row, which stage 3's last block reads and discards).
    fn buffers(&mut self, h: usize, w: usize) -> (&mut [u8], &mut [f32]) {
        fn sized<T: Copy + Default>(v: &mut Vec<T>, n: usize) -> &mut [T] {
            if v.len() < n {
                v.resize(n, T::default());
            }
            &mut v[..n]
        }
        let stride = integral_stride(w);
        let integral = aligned_f32(&mut self.integral, (h + 1) * stride);
        integral[..stride].fill(0.0);
        (sized(&mut self.gray, h * w + LANES), integral)
    }
}

thread_local! {
    /// The workspace [`saliency_vsf_into`] uses when the caller brings none (one per thread).
    static WORKSPACE: std::cell::RefCell<VsfWorkspace> = std::cell::RefCell::new(VsfWorkspace::new());
}

/// [`saliency_vsf_with`] writing into `out` (length H·W), so a caller can reuse the buffer.
/// Scratch memory comes from a per-thread [`VsfWorkspace`] kept between calls.
pub fn saliency_vsf_into(image: &ImageView<'_>, opts: VsfOptions, out: &mut [f32]) -> Result<()> {
    WORKSPACE.with(|ws| match ws.try_borrow_mut() {
        Ok(mut ws) => saliency_vsf_in(image, opts, out, &mut ws),
        // Re-entered on the same thread (cannot happen today): use a fresh workspace.
        Err(_) => saliency_vsf_in(image, opts, out, &mut VsfWorkspace::new()),
    })
}

/// [`saliency_vsf_into`] with an explicit workspace.
pub fn saliency_vsf_in(
    image: &ImageView<'_>,
    opts: VsfOptions,
    out: &mut [f32],
    workspace: &mut VsfWorkspace,
) -> Result<()> {
    let (h, w) = (image.height, image.width);
    if out.len() != h * w {
        return Err(CoreError::invalid(
            "out",
            format!(
                "has {} elements, the {h}×{w} image needs {}",
                out.len(),
                h * w
            ),
        ));
    }
    if opts.threads == 0 {
        return Err(CoreError::invalid("threads", "must be at least 1"));
    }
    let isa = match opts.isa {
        None => Isa::detect(),
        Some(isa) if isa.is_available() => isa,
        Some(isa) => {
            return Err(CoreError::invalid(
                "isa",
                format!("{isa:?} is not supported by this CPU"),
            ))
        }
    };
    if h * w == 1 {
        // Every surround is empty (OpenCV divides 0 by 0): no response, an all-zero map.
        out[0] = 0.0;
        return Ok(());
    }
    // Starting a thread costs tens of µs: each must get at least ~64 Ki pixels and 16 rows.
    let threads = opts
        .threads
        .min(h.div_ceil(16))
        .min((h * w).div_ceil(opts.min_pixels_per_thread.max(1)))
        .max(1);
    let bands = split_rows(h, threads);
    let stride = integral_stride(w);
    let (gray, integral) = workspace.buffers(h, w);

    // Stage 1 (row bands): gray, two blurs, row prefix sums into integral rows 1..=H; with one
    // band the f32 integral along y is accumulated right away (stage 2 fused).
    if bands.len() == 1 {
        dispatch::smooth_band(isa, image, 0, h, gray, integral, true);
    } else {
        let mut gray_rest: &mut [u8] = gray;
        let mut int_rest: &mut [f32] = &mut integral[stride..];
        let mut jobs = Vec::with_capacity(bands.len());
        for &(y0, y1) in &bands {
            let (g, gr) = std::mem::take(&mut gray_rest).split_at_mut((y1 - y0) * w);
            let (i, ir) = std::mem::take(&mut int_rest).split_at_mut((y1 - y0) * stride);
            gray_rest = gr;
            int_rest = ir;
            jobs.push((y0, y1, g, i));
        }
        run_parallel(jobs, |(y0, y1, g, i)| {
            dispatch::smooth_band(isa, image, y0, y1, g, i, false)
        });
        // Stage 2 (column stripes): I[y] += I[y−1], sequential in y, so split across columns.
        let parts = threads.min(stride.div_ceil(256)).max(1);
        let cols = split_rows(stride, parts);
        let mut per_part: Vec<Vec<&mut [f32]>> =
            (0..parts).map(|_| Vec::with_capacity(h + 1)).collect();
        for row in integral.chunks_exact_mut(stride) {
            let mut rest = row;
            for (k, &(c0, c1)) in cols.iter().enumerate() {
                let (piece, r) = std::mem::take(&mut rest).split_at_mut(c1 - c0);
                rest = r;
                per_part[k].push(piece);
            }
        }
        run_parallel(per_part, |mut rows| {
            dispatch::accumulate_rows(isa, &mut rows)
        });
    }
    // Stage 3 (row bands): on/off responses summed over the six scales, packed into `out`.
    let mut max_on = 0u16;
    let mut max_off = 0u16;
    {
        let gray: &[u8] = gray;
        let integral: &[f32] = integral;
        let mut out_rest: &mut [f32] = out;
        let mut jobs = Vec::with_capacity(bands.len());
        for &(y0, y1) in &bands {
            let (o, r) = std::mem::take(&mut out_rest).split_at_mut((y1 - y0) * w);
            out_rest = r;
            jobs.push((y0, y1, o));
        }
        let maxima = run_parallel(jobs, |(y0, y1, o)| {
            dispatch::scales_band(isa, gray, integral, h, w, y0, y1, o)
        });
        for (a, b) in maxima {
            max_on = max_on.max(a);
            max_off = max_off.max(b);
        }
    }
    // Stage 4 (row bands): normalisation, in place.
    let luts = FinalLuts::new(max_on, max_off);
    {
        let luts = &luts;
        let mut jobs = Vec::with_capacity(bands.len());
        let mut out_rest: &mut [f32] = out;
        for &(y0, y1) in &bands {
            let (o, r) = std::mem::take(&mut out_rest).split_at_mut((y1 - y0) * w);
            out_rest = r;
            jobs.push(o);
        }
        run_parallel(jobs, |o| dispatch::finalize(isa, luts, o));
    }
    Ok(())
}

/// Splits `0..n` into `parts` contiguous, nearly equal ranges (all non-empty when `parts ≤ n`).
fn split_rows(n: usize, parts: usize) -> Vec<(usize, usize)> {
    let parts = parts.clamp(1, n.max(1));
    (0..parts)
        .map(|k| (k * n / parts, (k + 1) * n / parts))
        .collect()
}

/// Runs `f` on every job, the first on the calling thread and the others on scoped threads;
/// if a thread cannot be started its job runs on the calling thread instead. Results keep the
/// order of `jobs`.
fn run_parallel<J: Send, R: Send>(jobs: Vec<J>, f: impl Fn(J) -> R + Sync) -> Vec<R> {
    if jobs.len() <= 1 {
        return jobs.into_iter().map(&f).collect();
    }
    // Each job waits in a slot; whoever runs it takes it out, so a job whose thread could not be
    // started is still there for the calling thread.
    let slots: Vec<std::sync::Mutex<Option<J>>> = jobs
        .into_iter()
        .map(|j| std::sync::Mutex::new(Some(j)))
        .collect();
    let take = |i: usize| slots[i].lock().unwrap_or_else(|e| e.into_inner()).take();
    let (f, take) = (&f, &take);
    std::thread::scope(|s| {
        let handles: Vec<_> = (1..slots.len())
            .map(|i| {
                std::thread::Builder::new()
                    .spawn_scoped(s, move || take(i).map(f))
                    .ok()
            })
            .collect();
        let mut results: Vec<R> = take(0).map(f).into_iter().collect();
        for (i, handle) in handles.into_iter().enumerate() {
            let r = match handle {
                Some(hd) => match hd.join() {
                    Ok(r) => r,
                    Err(p) => std::panic::resume_unwind(p),
                },
                None => take(i + 1).map(f),
            };
            results.extend(r);
        }
        results
    })
}

/// BORDER_REFLECT_101 index (…2 1 | 0 1 2 … n−1 | n−2…); a 1-long axis maps everything to 0.
#[inline(always)]
fn reflect101(i: isize, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let n = n as isize;
    let r = if i < 0 {
        -i
    } else if i >= n {
        2 * n - 2 - i
    } else {
        i
    };
    r as usize
}

/// `(3735·B + 19235·G + 9798·R + 2^14) >> 15`, OpenCV 5.1's BGR→gray (exhaustively verified).
#[inline(always)]
fn bgr_row_to_gray(src: &[u8], dst: &mut [u8]) {
    for (d, p) in dst.iter_mut().zip(src.chunks_exact(3)) {
        let v = 3735 * p[0] as u32 + 19235 * p[1] as u32 + 9798 * p[2] as u32 + (1 << 14);
        *d = (v >> 15) as u8;
    }
}

/// One output row of the 3×3 [1 2 1]ᵀ[1 2 1]/16 blur with rounding, from the three source rows
/// (already border-reflected vertically). `tmp` holds W+2 u16 (the vertical sums, reflected
/// horizontally).
#[inline(always)]
fn blur_row(above: &[u8], mid: &[u8], below: &[u8], tmp: &mut [u16], dst: &mut [u8]) {
    let w = dst.len();
    let (above, mid, below) = (&above[..w], &mid[..w], &below[..w]);
    let tmp = &mut tmp[..w + 2];
    {
        let inner = &mut tmp[1..w + 1];
        for x in 0..w {
            inner[x] = above[x] as u16 + 2 * mid[x] as u16 + below[x] as u16;
        }
    }
    tmp[0] = tmp[1 + reflect101(-1, w)];
    tmp[w + 1] = tmp[1 + reflect101(w as isize, w)];
    let (l, c, r) = (&tmp[..w], &tmp[1..w + 1], &tmp[2..w + 2]);
    for x in 0..w {
        dst[x] = ((l[x] + 2 * c[x] + r[x] + 8) >> 4) as u8;
    }
}

/// A ring of three rows, holding the most recently produced rows of a stage by row index.
struct RowRing {
    w: usize,
    data: Vec<u8>,
    tag: [usize; 3],
}

impl RowRing {
    fn new(w: usize) -> Self {
        Self {
            w,
            data: vec![0; 3 * w],
            tag: [usize::MAX; 3],
        }
    }

    /// The slot of row `r`, and whether the caller must (re)compute it there.
    #[inline(always)]
    fn claim(&mut self, r: usize) -> (usize, bool) {
        let slot = r % 3;
        let stale = self.tag[slot] != r;
        self.tag[slot] = r;
        (slot, stale)
    }

    #[inline(always)]
    fn row_mut(&mut self, slot: usize) -> &mut [u8] {
        &mut self.data[slot * self.w..(slot + 1) * self.w]
    }

    #[inline(always)]
    fn row(&self, slot: usize) -> &[u8] {
        &self.data[slot * self.w..(slot + 1) * self.w]
    }
}

/// Stage 1 for rows `y0..y1`: gray conversion, blur, blur (streamed through 3-row rings), and
/// the row prefix sums (as f32, with the zero / row-total padding) into the integral rows.
///
/// `fused`: `integral_rows` starts at integral row y0 (already final) and each row y+1 is
/// accumulated onto row y at once; otherwise it starts at row y0+1 and receives only the
/// prefix sums (stage 2 adds the rows afterwards). Bands recompute the halo rows they need, so
/// they are independent.
#[inline(always)]
fn smooth_band_generic<K: BlockKernel>(
    image: &ImageView<'_>,
    y0: usize,
    y1: usize,
    gray_out: &mut [u8],
    integral_rows: &mut [f32],
    fused: bool,
) {
    let (h, w) = (image.height, image.width);
    let stride = integral_stride(w);
    let mut ring0 = RowRing::new(if image.channels == 1 { 0 } else { w });
    let mut ring1 = RowRing::new(w);
    let mut tmp = vec![0u16; w + 2];
    let mut tmp0 = vec![0u16; w + 2];
    let mut prefix = vec![0u32; w];
    for (k, y) in (y0..y1).enumerate() {
        // The three first-blur rows around y (reflected at the border).
        let mut slots = [0usize; 3];
        // (No closures here: they would not inherit the caller's target features.)
        for (j, dy) in [-1isize, 0, 1].into_iter().enumerate() {
            let r = reflect101(y as isize + dy, h);
            let (slot, stale) = ring1.claim(r);
            slots[j] = slot;
            if !stale {
                continue;
            }
            let rows = [
                reflect101(r as isize - 1, h),
                r,
                reflect101(r as isize + 1, h),
            ];
            if image.channels == 1 {
                let (a, b, c) = (image.row(rows[0]), image.row(rows[1]), image.row(rows[2]));
                blur_row(a, b, c, &mut tmp0, ring1.row_mut(slot));
            } else {
                let mut g = [0usize; 3];
                for (gi, &rr) in rows.iter().enumerate() {
                    let (gs, gstale) = ring0.claim(rr);
                    if gstale {
                        // SAFETY: K's instruction set was checked by the dispatch.
                        unsafe { K::gray(image.row(rr), ring0.row_mut(gs)) };
                    }
                    g[gi] = gs;
                }
                let dst = &mut ring1.data[slot * w..(slot + 1) * w];
                blur_row(
                    ring0.row(g[0]),
                    ring0.row(g[1]),
                    ring0.row(g[2]),
                    &mut tmp0,
                    dst,
                );
            }
        }
        let dst = &mut gray_out[k * w..(k + 1) * w];
        blur_row(
            ring1.row(slots[0]),
            ring1.row(slots[1]),
            ring1.row(slots[2]),
            &mut tmp,
            dst,
        );
        // Integer row prefix, exact in f32 (≤ 255·W < 2^24 for any W < 65 794); fused: plus
        // the integral row above, I[y+1] = I[y] + prefix, one f32 rounding.
        let (prev, row): (Option<&[f32]>, &mut [f32]) = if fused {
            let (done, rest) = integral_rows.split_at_mut((k + 1) * stride);
            (
                Some(&done[k * stride + PAD + 1..k * stride + PAD + 1 + w]),
                &mut rest[..stride],
            )
        } else {
            (None, &mut integral_rows[k * stride..(k + 1) * stride])
        };
        // Left padding and column 0 are 0.
        row[..PAD + 1].fill(0.0);
        // SAFETY: K's instruction set was checked by the dispatch that instantiated this.
        unsafe { K::prefix_row(dst, prev, &mut prefix, &mut row[PAD + 1..PAD + 1 + w]) };
        let last = row[PAD + w];
        row[PAD + 1 + w..].fill(last);
    }
}

/// Inclusive prefix sums of `src` into `dst` (same length); returns the total. Blocks of 16 are
/// scanned in registers (log-step shifted adds, which vectorise), then offset by the carry.
#[inline(always)]
fn row_prefix(src: &[u8], dst: &mut [u32]) -> u32 {
    const B: usize = 16;
    let n = src.len().min(dst.len());
    let mut carry = 0u32;
    let blocks = n / B;
    for b in 0..blocks {
        let s: &[u8; B] = src[b * B..(b + 1) * B].try_into().expect("block");
        let mut v = [0u32; B];
        for i in 0..B {
            v[i] = s[i] as u32;
        }
        let mut k = 1;
        while k < B {
            let mut t = [0u32; B];
            t[k..].copy_from_slice(&v[..B - k]);
            for i in 0..B {
                v[i] += t[i];
            }
            k *= 2;
        }
        let d: &mut [u32; B] = (&mut dst[b * B..(b + 1) * B]).try_into().expect("block");
        for i in 0..B {
            d[i] = v[i] + carry;
        }
        carry += v[B - 1];
    }
    for i in blocks * B..n {
        carry += src[i] as u32;
        dst[i] = carry;
    }
    carry
}

/// Stage 2: `rows[i] += rows[i−1]` in order — the f32 integral along y, one rounding per entry.
#[inline(always)]
fn accumulate_rows_generic(rows: &mut [&mut [f32]]) {
    for i in 1..rows.len() {
        let (done, todo) = rows.split_at_mut(i);
        let prev: &[f32] = done[i - 1];
        let cur: &mut [f32] = todo[0];
        let n = cur.len().min(prev.len());
        let (prev, cur) = (&prev[..n], &mut cur[..n]);
        for x in 0..n {
            cur[x] += prev[x];
        }
    }
}

/// Stage 3 for rows `y0..y1`: the six centre–surround responses, summed, packed as
/// `on | off << 16` into the bits of the band's output rows (stage 4 unpacks them in place, so
/// no separate on/off buffers travel through the caches); returns the band maxima of on and off.
///
/// Each row is one [`BlockKernel::row`] call: all six scales per block of [`LANES`] pixels, so
/// the on/off sums and the running maxima stay in vector registers.
#[inline(always)]
// The band's geometry, its buffers and the scale tables: bundling them in a struct would only
// rename the same arguments in the hottest call of the kernel.
#[allow(clippy::too_many_arguments)]
fn scales_band_generic<K: BlockKernel>(
    gray: &[u8],
    integral: &[f32],
    h: usize,
    w: usize,
    y0: usize,
    y1: usize,
    out: &mut [f32],
) -> (u16, u16) {
    let stride = integral_stride(w);
    let wl = w.div_ceil(LANES) * LANES;
    // Box widths per scale and column: min(x+n+1, W) − max(x−n+1, 0), as f32 (exact); the
    // columns past W (block padding) get width 2 so their (discarded) quotient stays finite.
    let widths: Vec<Vec<f32>> = SURROUND_HALF_SIZES
        .iter()
        .map(|&n| {
            (0..wl)
                .map(|x| {
                    if x < w {
                        ((x + n + 1).min(w) - (x + 1).saturating_sub(n)) as f32
                    } else {
                        2.0
                    }
                })
                .collect()
        })
        .collect();
    // Columns [n − 1, W − n) have the full width 2n: when the box height changes (near the top
    // and bottom borders) their denominator is one value, filled, and only the border columns
    // are recomputed.
    let full: [(usize, usize); 6] = std::array::from_fn(|si| {
        let n = SURROUND_HALF_SIZES[si];
        let (a, b) = (n - 1, w.saturating_sub(n));
        if a < b {
            (a, b)
        } else {
            (0, 0)
        }
    });
    // Denominators `width·height − 1` per scale: exact small integers in f32.
    let mut den_store: [Vec<f32>; 6] = std::array::from_fn(|_| Vec::new());
    let dens: [&mut [f32]; 6] = den_store.each_mut().map(|v| {
        let d = aligned_f32(v, wl);
        d.fill(1.0);
        d
    });
    // Their f32 reciprocals, for the kernels that divide by FMA (see `exact_quotient_f32`).
    let mut recip_store: [Vec<f32>; 6] = std::array::from_fn(|_| Vec::new());
    let recips: [&mut [f32]; 6] = recip_store.each_mut().map(|v| {
        let d = aligned_f32(v, wl);
        d.fill(1.0);
        d
    });
    let mut den_h = [f32::NAN; 6];
    let (mut max_on, mut max_off) = (0u16, 0u16);
    for (k, y) in (y0..y1).enumerate() {
        // Per scale: box height, denominators, and the top and bottom integral rows (whole
        // padded rows; the kernels read the box corners at columns x ± n).
        let mut rows: [[&[f32]; 2]; 6] = [[&[]; 2]; 6];
        for (si, &n) in SURROUND_HALF_SIZES.iter().enumerate() {
            let r1 = (y + 1).saturating_sub(n);
            let r2 = (y + n + 1).min(h);
            let height = (r2 - r1) as f32;
            if den_h[si] != height {
                den_h[si] = height;
                let (a, b) = full[si];
                let (d, wd) = (&mut dens[si][..], &widths[si][..]);
                let (d_left, d_rest) = d.split_at_mut(a);
                let (d_mid, d_right) = d_rest.split_at_mut(b - a);
                // (Two loops: a chained iterator would not vectorise.)
                for (d, &wd) in d_left.iter_mut().zip(&wd[..a]) {
                    *d = wd * height - 1.0;
                }
                for (d, &wd) in d_right.iter_mut().zip(&wd[b..]) {
                    *d = wd * height - 1.0;
                }
                d_mid.fill((2 * n) as f32 * height - 1.0);
                if K::RECIPROCALS {
                    let (r, d) = (&mut recips[si][..], &dens[si][..]);
                    let (r_left, r_rest) = r.split_at_mut(a);
                    let (r_mid, r_right) = r_rest.split_at_mut(b - a);
                    for (r, &d) in r_left.iter_mut().zip(&d[..a]) {
                        *r = 1.0 / d;
                    }
                    for (r, &d) in r_right.iter_mut().zip(&d[b..]) {
                        *r = 1.0 / d;
                    }
                    r_mid.fill(1.0 / ((2 * n) as f32 * height - 1.0));
                }
            }
            // Whole padded rows (stride = PAD + W + 1 + PAD + LANES ≥ PAD + 1 + wl + PAD).
            rows[si] = [
                &integral[r1 * stride..(r1 + 1) * stride],
                &integral[r2 * stride..(r2 + 1) * stride],
            ];
        }
        let dens_rows: [&[f32]; 6] = std::array::from_fn(|si| &dens[si][..wl]);
        let recip_rows: [&[f32]; 6] = std::array::from_fn(|si| &recips[si][..wl]);
        let centre = &gray[y * w..];
        assert!(centre.len() >= wl, "gray buffer padded for the last block");
        // SAFETY: `dens_rows` and `recip_rows` are exactly `wl` long, `centre` at least `wl` (checked); the rows
        // are `stride` = PAD + W + 1 + PAD + LANES ≥ PAD + 1 + wl + PAD long; K's instruction
        // set was checked by the dispatch that instantiated this function for it.
        let (a, b) = unsafe {
            K::row(
                &rows,
                &dens_rows,
                &recip_rows,
                centre,
                &mut out[k * w..(k + 1) * w],
            )
        };
        max_on = max_on.max(a);
        max_off = max_off.max(b);
    }
    (max_on, max_off)
}

/// Pixels per block of stage 3 (one AVX-512 register of f32, two AVX2 ones).
const LANES: usize = 16;

/// `a / b` rounded to f32, without a division: `q0 = a·y`, `q = fma(fma(−q0, b, a), y, q0)`
/// with `y = 1.0 / b` (f32, precomputed). The vector kernels compute exactly this.
///
/// It equals the division for every finite f32 `a` (no overflow) and every integer `b` in
/// [1, 2²¹] (stage 4's denominators are below 225² = 50 625). Let Q = a/b ≠ 0 lie in
/// [2^e, 2^(e+1)) and u = ulp(Q) = 2^(e−23):
/// 1. y is 1/b correctly rounded, so |b·y − 1| ≤ 2⁻²⁴, |a·y − Q| < u and |q0 − Q| < 2u.
/// 2. r = a − q0·b is a multiple of u/2 (|a| ≥ |Q| makes a a multiple of u; q0 ≥ 2^(e−1) makes
///    q0·b one of u/2) and |r| = b·|Q − q0| < 2b·u: fewer than 4b ≤ 2²³ steps, so r is exact
///    and the inner FMA returns it unrounded.
/// 3. The outer FMA rounds q0 + r·y = Q + (Q − q0)(b·y − 1) once, i.e. Q off by less than
///    2u·2⁻²⁴ = u·2⁻²³.
/// 4. A rounding boundary M next to Q (a midpoint, odd·2^(e−24), or odd·2^(e−25) just below
///    2^e) is never Q itself (a = b·M would need an odd part of 25 bits or more) and a − b·M is
///    a nonzero multiple of 2^(e−25), so |Q − M| ≥ 2^(e−25)/b = u/(4b) ≥ u·2⁻²³.
///
/// So no boundary separates Q from the value the outer FMA rounds: it returns f32(a/b).
/// a = +0 gives +0; a = −0 gives +0 too, not −0, which cannot matter here: stage 4's numerator
/// S − c is never −0 (x − x is +0), and c − (±0) is the same. (Checked on every b < 225² by
/// `exact_quotient_equals_division`.)
// The scalar model of the FMA division the vector kernels do inline; only the test that
// checks it against division on every denominator calls it.
#[cfg(test)]
#[inline(always)]
fn exact_quotient_f32(a: f32, b: f32, y: f32) -> f32 {
    let q0 = a * y;
    (-q0).mul_add(b, a).mul_add(y, q0)
}

/// `&s[x0..x0 + LANES]` as an array, without the bounds check.
///
/// # Safety
/// `x0 + LANES ≤ s.len()`.
#[inline(always)]
unsafe fn lanes_unchecked<T>(s: &[T], x0: usize) -> &[T; LANES] {
    debug_assert!(x0 + LANES <= s.len());
    // SAFETY: the caller guarantees the range is inside `s`; `[T; LANES]` has T's alignment.
    unsafe { &*(s.as_ptr().add(x0) as *const [T; LANES]) }
}

/// Stage 3's innermost work, compiled per instruction set: the six centre–surround responses
/// of one image row (module docs, step 4), summed into on and off, in blocks of [`LANES`].
///
/// For every scale: `S = ((b_hi + t_lo) − b_lo) − t_hi` (the four integral corners), the
/// surround mean `m = (S − c) / den`, `t = trunc(c − m)` with x86's conversion (NaN or
/// |c − m| ≥ 2³¹ give `i32::MIN`; cannot happen for images below 2³² pixels, where
/// |c − m| < 2²⁶), then `a = |t| mod 256` (OpenCV's u8 truncation) is added to on if t > 0,
/// to off if t < 0. The kernels keep on + off and on, and subtract once per block.
trait BlockKernel {
    /// Whether [`BlockKernel::row`] reads `recips` (which stage 3 fills only then).
    const RECIPROCALS: bool = false;

    /// One row: `rows[s]` = the top and bottom padded integral rows of scale s (column x at
    /// index PAD + 1 + x, read at x0 − n … x0 + n + LANES for every block x0), `dens[s]` its
    /// denominators and `recips[s]` their f32 reciprocals (both read at `x0..x0 + LANES`;
    /// `recips` only if [`BlockKernel::RECIPROCALS`]), `centre` the row's gray values (read at
    /// `x0..x0 + LANES`: the lanes past `out.len()` are padding and are discarded). Writes
    /// `on | off << 16` as the bits of `out[x]` for every x and returns the row maxima of on
    /// and off.
    ///
    /// # Safety
    /// With wl = `out.len()` rounded up to a multiple of LANES: `dens`, `recips` and `centre`
    /// are at least wl long, the rows at least `PAD + 1 + wl + PAD`, and the CPU supports the
    /// kernel's instruction set.
    unsafe fn row(
        rows: &[[&[f32]; 2]; 6],
        dens: &[&[f32]; 6],
        recips: &[&[f32]; 6],
        centre: &[u8],
        out: &mut [f32],
    ) -> (u16, u16);

    /// One integral row: `dst[x] = prev[x] + f32(src[0] + … + src[x])` (the prefix is exact),
    /// or the prefix alone without `prev`. All slices are `dst.len()` long; `scratch` is for
    /// kernels that need it ([`row_prefix`] unless a kernel has a faster way).
    ///
    /// # Safety
    /// The CPU supports the kernel's instruction set.
    #[inline(always)]
    unsafe fn prefix_row(src: &[u8], prev: Option<&[f32]>, scratch: &mut [u32], dst: &mut [f32]) {
        let n = dst.len();
        row_prefix(&src[..n], &mut scratch[..n]);
        match prev {
            Some(prev) => {
                for ((d, &p), &s) in dst.iter_mut().zip(&prev[..n]).zip(&scratch[..n]) {
                    *d = p + s as f32;
                }
            }
            None => {
                for (d, &s) in dst.iter_mut().zip(&scratch[..n]) {
                    *d = s as f32;
                }
            }
        }
    }

    /// One BGR row (`src`, 3 bytes a pixel) to gray (`dst`), [`bgr_row_to_gray`] unless a
    /// kernel has a faster one.
    ///
    /// # Safety
    /// The CPU supports the kernel's instruction set.
    #[inline(always)]
    unsafe fn gray(src: &[u8], dst: &mut [u8]) {
        bgr_row_to_gray(src, dst)
    }
}

/// Plain Rust, vectorised by LLVM for the baseline target.
struct PortableKernel;

impl BlockKernel for PortableKernel {
    #[inline(always)]
    unsafe fn row(
        rows: &[[&[f32]; 2]; 6],
        dens: &[&[f32]; 6],
        _recips: &[&[f32]; 6],
        centre: &[u8],
        out: &mut [f32],
    ) -> (u16, u16) {
        let w = out.len();
        let (mut max_on, mut max_off) = (0i32, 0i32);
        for x0 in (0..w).step_by(LANES) {
            // SAFETY: the caller guarantees x0 + LANES ≤ wl ≤ every length.
            let g = unsafe { lanes_unchecked(centre, x0) };
            let c: [f32; LANES] = std::array::from_fn(|i| g[i] as f32);
            let mut acc_on = [0i32; LANES];
            let mut acc_all = [0i32; LANES];
            for (si, &n) in SURROUND_HALF_SIZES.iter().enumerate() {
                let [top, bottom] = rows[si];
                let (lo, hi) = (PAD + 1 + x0 - n, PAD + 1 + x0 + n);
                let (b_hi, t_lo, b_lo, t_hi, den) = unsafe {
                    (
                        lanes_unchecked(bottom, hi),
                        lanes_unchecked(top, lo),
                        lanes_unchecked(bottom, lo),
                        lanes_unchecked(top, hi),
                        lanes_unchecked(dens[si], x0),
                    )
                };
                for i in 0..LANES {
                    let s = ((b_hi[i] + t_lo[i]) - b_lo[i]) - t_hi[i];
                    let d = c[i] - (s - c[i]) / den[i];
                    let t = if d.abs() < 2_147_483_648.0 {
                        // SAFETY: |d| < 2^31 (so d is not NaN either): representable as i32.
                        unsafe { d.to_int_unchecked::<i32>() }
                    } else {
                        i32::MIN
                    };
                    let a = t.unsigned_abs() as i32 & 0xFF;
                    acc_all[i] += a;
                    acc_on[i] += if t > 0 { a } else { 0 };
                }
            }
            let n = LANES.min(w - x0);
            for i in 0..n {
                let (on, off) = (acc_on[i], acc_all[i] - acc_on[i]);
                max_on = max_on.max(on);
                max_off = max_off.max(off);
                out[x0 + i] = f32::from_bits((on | off << 16) as u32);
            }
        }
        // Sums of six u8 values: ≤ 1530.
        (max_on as u16, max_off as u16)
    }
}

/// AVX-512: 32 pixels per step (two 16-lane registers of f32), the integer tail in 16-bit lanes.
#[cfg(target_arch = "x86_64")]
struct Avx512Kernel;

#[cfg(target_arch = "x86_64")]
impl BlockKernel for Avx512Kernel {
    const RECIPROCALS: bool = true;

    /// The loop is bound by the vector ports (0 and 5), not by the divider (replacing the six
    /// divisions by an exact FMA-based quotient was measured slower), so it saves uops: with
    /// |t| ≤ 255 (always, unless the f32 integral is off by more than a box area) on and off
    /// are (Σ|t| ± Σt)/2, no masking, and two blocks share one 32 × i16 register for that tail
    /// (`vpackssdw`). A step where some |t| > 255 (or saturated) is redone by the exact 16-lane
    /// code, which wraps |t| mod 256 as OpenCV does.
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,avx512dq")]
    #[inline]
    unsafe fn row(
        rows: &[[&[f32]; 2]; 6],
        dens: &[&[f32]; 6],
        recips: &[&[f32]; 6],
        centre: &[u8],
        out: &mut [f32],
    ) -> (u16, u16) {
        use std::arch::x86_64::*;
        let w = out.len();
        let zero = _mm512_setzero_si512();
        let low_byte = _mm512_set1_epi32(0xFF);
        let high_bits = _mm512_set1_epi16(0xFF00u16 as i16);
        // Row maxima: of the 16-lane steps (i32 lanes) and of the 32-lane steps (i16 lanes).
        let (mut max_on, mut max_off) = (zero, zero);
        let (mut max_on16, mut max_off16) = (zero, zero);
        // The centre values at x as f32. SAFETY (every load in this function): the caller
        // guarantees x + 16 ≤ wl ≤ every slice's length for every step start x below.
        macro_rules! centre {
            ($x:expr) => {
                _mm512_cvtepi32_ps(_mm512_cvtepu8_epi32(unsafe {
                    _mm_loadu_si128(centre.as_ptr().add($x).cast())
                }))
            };
        }
        // t = trunc(c − (S − c)/den) of scale `si` at columns x..x+16; the box edges are constant
        // offsets ±n from the two row pointers.
        macro_rules! response {
            ($si:expr, $x:expr, $c:expr) => {{
                let [top, bottom] = rows[$si];
                let n = SURROUND_HALF_SIZES[$si] as isize;
                let (top, bottom) = unsafe {
                    (
                        top.as_ptr().add(PAD + 1 + $x),
                        bottom.as_ptr().add(PAD + 1 + $x),
                    )
                };
                let s = unsafe {
                    _mm512_sub_ps(
                        _mm512_sub_ps(
                            _mm512_add_ps(
                                _mm512_loadu_ps(bottom.offset(n)),
                                _mm512_loadu_ps(top.offset(-n)),
                            ),
                            _mm512_loadu_ps(bottom.offset(-n)),
                        ),
                        _mm512_loadu_ps(top.offset(n)),
                    )
                };
                // (S − c)/den rounded as the division, by FMA (`exact_quotient_f32`): the same
                // number of uops as `vdivps`, without its 10-cycle-per-16-lanes divider.
                let num = _mm512_sub_ps(s, $c);
                let y = unsafe { _mm512_loadu_ps(recips[$si].as_ptr().add($x)) };
                let q0 = _mm512_mul_ps(num, y);
                let den = unsafe { _mm512_loadu_ps(dens[$si].as_ptr().add($x)) };
                let mean = _mm512_fmadd_ps(_mm512_fnmadd_ps(q0, den, num), y, q0);
                _mm512_cvttps_epi32(_mm512_sub_ps($c, mean))
            }};
        }
        // The exact 16-lane step at x (any t), lanes past W neither stored nor counted.
        macro_rules! step16 {
            ($x:expr) => {{
                let x: usize = $x;
                let c = centre!(x);
                let (mut acc_on, mut acc_all) = (zero, zero);
                for si in 0..6 {
                    let t = response!(si, x, c);
                    let a = _mm512_and_si512(_mm512_abs_epi32(t), low_byte);
                    acc_all = _mm512_add_epi32(acc_all, a);
                    acc_on =
                        _mm512_mask_add_epi32(acc_on, _mm512_cmpgt_epi32_mask(t, zero), acc_on, a);
                }
                let acc_off = _mm512_sub_epi32(acc_all, acc_on);
                let packed = _mm512_or_si512(acc_on, _mm512_slli_epi32::<16>(acc_off));
                let valid: __mmask16 = if w - x >= 16 {
                    !0
                } else {
                    (1u16 << (w - x)) - 1
                };
                max_on = _mm512_mask_max_epi32(max_on, valid, max_on, acc_on);
                max_off = _mm512_mask_max_epi32(max_off, valid, max_off, acc_off);
                // SAFETY: the lanes stored are inside `out` (x + lane < w).
                unsafe { _mm512_mask_storeu_epi32(out.as_mut_ptr().add(x).cast(), valid, packed) };
            }};
        }
        let mut x0 = 0;
        while x0 + 32 <= w {
            let (c0, c1) = (centre!(x0), centre!(x0 + 16));
            let (mut sum_abs, mut sum_t, mut seen) = (zero, zero, zero);
            for si in 0..6 {
                // Saturating, interleaved per 128-bit lane: [x0+0..4, x0+16..20, x0+4..8, …].
                let t = _mm512_packs_epi32(response!(si, x0, c0), response!(si, x0 + 16, c1));
                let a = _mm512_abs_epi16(t);
                sum_abs = _mm512_add_epi16(sum_abs, a);
                sum_t = _mm512_add_epi16(sum_t, t);
                seen = _mm512_or_si512(seen, a);
            }
            if _mm512_test_epi16_mask(seen, high_bits) != 0 {
                step16!(x0);
                step16!(x0 + 16);
            } else {
                // Σ|t| and Σt have the same parity; both sums ≤ 1530.
                let on = _mm512_srli_epi16::<1>(_mm512_add_epi16(sum_abs, sum_t));
                let off = _mm512_srli_epi16::<1>(_mm512_sub_epi16(sum_abs, sum_t));
                max_on16 = _mm512_max_epi16(max_on16, on);
                max_off16 = _mm512_max_epi16(max_off16, off);
                // Interleaving on and off undoes the pack's lane order: the low halves are the
                // pixels x0..x0+16 as `on | off << 16`, the high halves x0+16..x0+32.
                // SAFETY: x0 + 32 ≤ w = out.len().
                unsafe {
                    _mm512_storeu_si512(
                        out.as_mut_ptr().add(x0).cast(),
                        _mm512_unpacklo_epi16(on, off),
                    );
                    _mm512_storeu_si512(
                        out.as_mut_ptr().add(x0 + 16).cast(),
                        _mm512_unpackhi_epi16(on, off),
                    );
                }
            }
            x0 += 32;
        }
        while x0 < w {
            step16!(x0);
            x0 += 16;
        }
        // Fold the i16 maxima (non-negative) into the i32 ones.
        let widen = |v: __m512i| (v, _mm512_srli_epi32::<16>(v));
        let (lo, hi) = widen(max_on16);
        max_on = _mm512_max_epi32(
            max_on,
            _mm512_max_epi32(_mm512_and_si512(lo, _mm512_set1_epi32(0xFFFF)), hi),
        );
        let (lo, hi) = widen(max_off16);
        max_off = _mm512_max_epi32(
            max_off,
            _mm512_max_epi32(_mm512_and_si512(lo, _mm512_set1_epi32(0xFFFF)), hi),
        );
        // Sums of six u8 values: ≤ 1530.
        (
            _mm512_reduce_max_epi32(max_on) as u16,
            _mm512_reduce_max_epi32(max_off) as u16,
        )
    }

    /// [`BlockKernel::prefix_row`] with AVX-512: 16 bytes per step, scanned in a register by
    /// four shifted adds (`valignd`), the running total carried as a broadcast vector that is
    /// advanced by the block's own total (so the only dependency from block to block is one
    /// add), converted and added to the row above in the same pass.
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,avx512dq")]
    #[inline]
    unsafe fn prefix_row(src: &[u8], prev: Option<&[f32]>, _scratch: &mut [u32], dst: &mut [f32]) {
        use std::arch::x86_64::*;
        let n = dst.len();
        let (src, prev) = (&src[..n], prev.map(|p| &p[..n]));
        let zero = _mm512_setzero_si512();
        let last = _mm512_set1_epi32(15);
        let mut carry = zero;
        let mut x = 0;
        while x + 16 <= n {
            // SAFETY (loads and the store): x + 16 ≤ n = every slice's length.
            let mut v =
                _mm512_cvtepu8_epi32(unsafe { _mm_loadu_si128(src.as_ptr().add(x).cast()) });
            v = _mm512_add_epi32(v, _mm512_alignr_epi32::<15>(v, zero));
            v = _mm512_add_epi32(v, _mm512_alignr_epi32::<14>(v, zero));
            v = _mm512_add_epi32(v, _mm512_alignr_epi32::<12>(v, zero));
            v = _mm512_add_epi32(v, _mm512_alignr_epi32::<8>(v, zero));
            let mut f = _mm512_cvtepi32_ps(_mm512_add_epi32(v, carry));
            carry = _mm512_add_epi32(carry, _mm512_permutexvar_epi32(last, v));
            if let Some(prev) = prev {
                f = _mm512_add_ps(unsafe { _mm512_loadu_ps(prev.as_ptr().add(x)) }, f);
            }
            unsafe { _mm512_storeu_ps(dst.as_mut_ptr().add(x), f) };
            x += 16;
        }
        let mut total = _mm_cvtsi128_si32(_mm512_castsi512_si128(carry)) as u32;
        for i in x..n {
            total += src[i] as u32;
            dst[i] = match prev {
                Some(prev) => prev[i] + total as f32,
                None => total as f32,
            };
        }
    }

    /// [`bgr_row_to_gray`] with AVX-512, 16 pixels (48 bytes) a step: a masked load, a dword
    /// permute that gives each 128-bit lane 4 pixels plus a dword of ones, two byte shuffles
    /// into the word pairs (B, G) and (R, 1), and two `vpmaddwd` with (3735, 19235) and
    /// (9798, 2^14), whose sum is OpenCV's `3735·B + 19235·G + 9798·R + 2^14`.
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,avx512dq")]
    #[inline]
    unsafe fn gray(src: &[u8], dst: &mut [u8]) {
        use std::arch::x86_64::*;
        let n = dst.len().min(src.len() / 3);
        // Lane j: dwords 3j, 3j+1, 3j+2 of the load (pixels 4j..4j+4), then dword 16 (ones).
        let idx = _mm512_setr_epi32(0, 1, 2, 16, 3, 4, 5, 16, 6, 7, 8, 16, 9, 10, 11, 16);
        let ones = _mm512_set1_epi8(1);
        // Per lane, pixel k at bytes 3k..3k+3; 0x80 gives a zero byte, 12 a byte of the ones.
        let (z, o) = (-128i8, 12i8);
        #[rustfmt::skip]
        let bg_ctl = _mm512_broadcast_i32x4(_mm_setr_epi8(0, z, 1, z, 3, z, 4, z, 6, z, 7, z, 9, z, 10, z));
        #[rustfmt::skip]
        let r1_ctl = _mm512_broadcast_i32x4(_mm_setr_epi8(2, z, o, z, 5, z, o, z, 8, z, o, z, 11, z, o, z));
        let bg_w = _mm512_set1_epi32(3735 | 19235 << 16);
        let r1_w = _mm512_set1_epi32(9798 | 1 << 30);
        let mut x = 0;
        while x + 16 <= n {
            // SAFETY: the 48 bytes of pixels x..x+16 are inside `src` (3·(x + 16) ≤ src.len());
            // the other 16 bytes are masked off (not read).
            let v = unsafe {
                _mm512_maskz_loadu_epi8(0x0000_FFFF_FFFF_FFFF, src.as_ptr().add(3 * x).cast())
            };
            let v = _mm512_permutex2var_epi32(v, idx, ones);
            let bg = _mm512_madd_epi16(_mm512_shuffle_epi8(v, bg_ctl), bg_w);
            let r1 = _mm512_madd_epi16(_mm512_shuffle_epi8(v, r1_ctl), r1_w);
            let g = _mm512_srli_epi32::<15>(_mm512_add_epi32(bg, r1));
            // SAFETY: x + 16 ≤ n ≤ dst.len().
            unsafe { _mm_storeu_si128(dst.as_mut_ptr().add(x).cast(), _mm512_cvtepi32_epi8(g)) };
            x += 16;
        }
        bgr_row_to_gray(&src[3 * x..3 * n], &mut dst[x..n]);
    }
}

/// AVX2 (with FMA): the AVX-512 kernel's method on 8-lane registers, 16 pixels a step.
#[cfg(target_arch = "x86_64")]
struct Avx2Kernel;

#[cfg(target_arch = "x86_64")]
impl BlockKernel for Avx2Kernel {
    const RECIPROCALS: bool = true;

    /// As [`Avx512Kernel`]'s: the exact FMA quotient, the integer tail in 16-bit lanes for two
    /// 8-lane halves at once, and the exact 8-lane code for a step with some |t| > 255 and
    /// for the last, partial step.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn row(
        rows: &[[&[f32]; 2]; 6],
        dens: &[&[f32]; 6],
        recips: &[&[f32]; 6],
        centre: &[u8],
        out: &mut [f32],
    ) -> (u16, u16) {
        use std::arch::x86_64::*;
        let w = out.len();
        let zero = _mm256_setzero_si256();
        let low_byte = _mm256_set1_epi32(0xFF);
        let high_bits = _mm256_set1_epi16(0xFF00u16 as i16);
        let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let (mut max_on, mut max_off) = (zero, zero);
        let (mut max_on16, mut max_off16) = (zero, zero);
        // SAFETY (every load in this function): the caller guarantees x + 8 ≤ wl ≤ every
        // slice's length for every step start x below.
        macro_rules! centre {
            ($x:expr) => {
                _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(unsafe {
                    _mm_loadl_epi64(centre.as_ptr().add($x).cast())
                }))
            };
        }
        macro_rules! response {
            ($si:expr, $x:expr, $c:expr) => {{
                let [top, bottom] = rows[$si];
                let n = SURROUND_HALF_SIZES[$si] as isize;
                let (top, bottom) = unsafe {
                    (
                        top.as_ptr().add(PAD + 1 + $x),
                        bottom.as_ptr().add(PAD + 1 + $x),
                    )
                };
                let s = unsafe {
                    _mm256_sub_ps(
                        _mm256_sub_ps(
                            _mm256_add_ps(
                                _mm256_loadu_ps(bottom.offset(n)),
                                _mm256_loadu_ps(top.offset(-n)),
                            ),
                            _mm256_loadu_ps(bottom.offset(-n)),
                        ),
                        _mm256_loadu_ps(top.offset(n)),
                    )
                };
                let num = _mm256_sub_ps(s, $c);
                let y = unsafe { _mm256_loadu_ps(recips[$si].as_ptr().add($x)) };
                let q0 = _mm256_mul_ps(num, y);
                let den = unsafe { _mm256_loadu_ps(dens[$si].as_ptr().add($x)) };
                let mean = _mm256_fmadd_ps(_mm256_fnmadd_ps(q0, den, num), y, q0);
                _mm256_cvttps_epi32(_mm256_sub_ps($c, mean))
            }};
        }
        macro_rules! step8 {
            ($x:expr) => {{
                let x: usize = $x;
                let c = centre!(x);
                let (mut acc_on, mut acc_all) = (zero, zero);
                for si in 0..6 {
                    let t = response!(si, x, c);
                    let a = _mm256_and_si256(_mm256_abs_epi32(t), low_byte);
                    acc_all = _mm256_add_epi32(acc_all, a);
                    acc_on =
                        _mm256_add_epi32(acc_on, _mm256_and_si256(a, _mm256_cmpgt_epi32(t, zero)));
                }
                let acc_off = _mm256_sub_epi32(acc_all, acc_on);
                let packed = _mm256_or_si256(acc_on, _mm256_slli_epi32::<16>(acc_off));
                // Lanes past W (the last block's padding) are neither stored nor counted.
                let valid = _mm256_cmpgt_epi32(_mm256_set1_epi32((w - x).min(8) as i32), lane);
                max_on = _mm256_max_epi32(max_on, _mm256_and_si256(acc_on, valid));
                max_off = _mm256_max_epi32(max_off, _mm256_and_si256(acc_off, valid));
                // SAFETY: the lanes stored are inside `out` (x + lane < w).
                unsafe { _mm256_maskstore_epi32(out.as_mut_ptr().add(x).cast(), valid, packed) };
            }};
        }
        let mut x0 = 0;
        while x0 + 16 <= w {
            let (c0, c1) = (centre!(x0), centre!(x0 + 8));
            let (mut sum_abs, mut sum_t, mut seen) = (zero, zero, zero);
            for si in 0..6 {
                // Saturating, interleaved per 128-bit lane: [x0+0..4, x0+8..12, x0+4..8, …].
                let t = _mm256_packs_epi32(response!(si, x0, c0), response!(si, x0 + 8, c1));
                let a = _mm256_abs_epi16(t);
                sum_abs = _mm256_add_epi16(sum_abs, a);
                sum_t = _mm256_add_epi16(sum_t, t);
                seen = _mm256_or_si256(seen, a);
            }
            if _mm256_testz_si256(seen, high_bits) == 0 {
                step8!(x0);
                step8!(x0 + 8);
            } else {
                let on = _mm256_srli_epi16::<1>(_mm256_add_epi16(sum_abs, sum_t));
                let off = _mm256_srli_epi16::<1>(_mm256_sub_epi16(sum_abs, sum_t));
                max_on16 = _mm256_max_epi16(max_on16, on);
                max_off16 = _mm256_max_epi16(max_off16, off);
                // SAFETY: x0 + 16 ≤ w = out.len().
                unsafe {
                    _mm256_storeu_si256(
                        out.as_mut_ptr().add(x0).cast(),
                        _mm256_unpacklo_epi16(on, off),
                    );
                    _mm256_storeu_si256(
                        out.as_mut_ptr().add(x0 + 8).cast(),
                        _mm256_unpackhi_epi16(on, off),
                    );
                }
            }
            x0 += 16;
        }
        while x0 < w {
            step8!(x0);
            x0 += 8;
        }
        let (mut l_on, mut l_off, mut l_on16, mut l_off16) =
            ([0i32; 8], [0i32; 8], [0u16; 16], [0u16; 16]);
        // SAFETY: 32 bytes each.
        unsafe {
            _mm256_storeu_si256(l_on.as_mut_ptr().cast(), max_on);
            _mm256_storeu_si256(l_off.as_mut_ptr().cast(), max_off);
            _mm256_storeu_si256(l_on16.as_mut_ptr().cast(), max_on16);
            _mm256_storeu_si256(l_off16.as_mut_ptr().cast(), max_off16);
        }
        // Sums of six u8 values: ≤ 1530.
        let on = l_on
            .into_iter()
            .fold(0, i32::max)
            .max(l_on16.into_iter().fold(0, u16::max) as i32);
        let off = l_off
            .into_iter()
            .fold(0, i32::max)
            .max(l_off16.into_iter().fold(0, u16::max) as i32);
        (on as u16, off as u16)
    }
}

/// Row length of the padded integral image: PAD zeros, W+1 values, PAD + LANES copies of the
/// row total (the extra LANES cover the last, partly outside, block of stage 3), and more
/// copies up to a multiple of 16 floats, so that every row starts on a 64-byte boundary.
#[inline(always)]
fn integral_stride(w: usize) -> usize {
    (PAD + (w + 1) + PAD + LANES).div_ceil(16) * 16
}

/// `n` elements of `v` starting at a 64-byte boundary (grows `v` by up to 15 spare elements).
fn aligned_f32(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if v.len() < n + 15 {
        v.resize(n + 15, 0.0);
    }
    let skip = v.as_ptr().align_offset(64).min(15);
    &mut v[skip..skip + n]
}

/// The normalisation of steps 5–7.
///
/// Each channel's maximum maps to 255 (255·(m/m) = 255), so the image maximum mx of on′ and off′
/// is 255 unless both channels are empty (then 0 and the map is all zeros). With mx = 255,
/// step 6 is `(255·s)/255 = s` exactly in f64, i.e. s mod 256 after the u8 conversion; the
/// vectorised path uses that, the general formula stays as the table `out` (used if mx ≠ 255).
struct FinalLuts {
    max_on: u16,
    max_off: u16,
    mx: u8,
    out: Box<[f32; 512]>,
}

impl FinalLuts {
    fn new(max_on: u16, max_off: u16) -> Self {
        let mx = normalise_channel(max_on, max_on).max(normalise_channel(max_off, max_off));
        let mut out = Box::new([0.0f32; 512]);
        for (s, e) in out.iter_mut().enumerate().take(511) {
            *e = to_output(combine(s as u16, mx));
        }
        Self {
            max_on,
            max_off,
            mx,
            out,
        }
    }

    /// Replaces every packed `on | off << 16` (stage 3's output, as f32 bits) by its map value.
    #[inline(always)]
    fn apply(&self, out: &mut [f32]) {
        if self.mx == 0 {
            out.fill(0.0);
            return;
        }
        let (k_on, k_off) = (channel_scale(self.max_on), channel_scale(self.max_off));
        let sum = |v: f32| {
            let p = v.to_bits();
            scaled(k_on, (p & 0xFFFF) as u16) + scaled(k_off, (p >> 16) as u16)
        };
        if self.mx == 255 {
            for v in out.iter_mut() {
                *v = to_output((sum(*v) & 0xFF) as u8);
            }
        } else {
            for v in out.iter_mut() {
                *v = self.out[(sum(*v) & 511) as usize];
            }
        }
    }
}

/// The factor [`scaled`] uses for a channel whose image maximum is `max` (≤ 1530): f32(255/max),
/// or 0 for a channel without response (OpenCV divides 0 by 0 there, 0 on x86).
fn channel_scale(max: u16) -> f32 {
    if max == 0 {
        0.0
    } else {
        255.0 / max as f32
    }
}

/// Added before truncating in [`scaled`]: larger than its rounding error (3.8e-5), smaller than
/// 1/1530 minus it (6.1e-4).
const SCALED_BIAS: f32 = 1.0 / 2048.0;

/// Step 5, `trunc(255 · f64(f32(v) / f32(m)))` for v ≤ m ≤ 1530, without a division:
/// `trunc(v · k + 2⁻¹¹)` with `k = channel_scale(m)`.
///
/// OpenCV's value is ⌊255·v/m⌋: when 255·v/m is not an integer it is at least 1/m ≥ 6.5e-4
/// away from one and the f32 quotient moves it by at most 255·2⁻²⁴ ≈ 1.5e-5; when it is an
/// integer j, v/m = j/255 and f32(j/255)·255 ≥ j for every j in 0..=255 (checked by
/// `scaled_equals_opencvs_normalisation`, on every v ≤ m ≤ 1530). Here `v · k` is within
/// 255·2⁻²³ ≈ 3.0e-5 of 255·v/m, the bias and its rounding keep the sum within [⌊·⌋, ⌊·⌋ + 1).
#[inline(always)]
fn scaled(k: f32, v: u16) -> i32 {
    let x = v as f32 * k + SCALED_BIAS;
    // SAFETY: v ≤ 1530 and k ≤ 255, so x is finite and in [0, 4e5], representable as i32.
    unsafe { x.to_int_unchecked::<i32>() }
}

/// Step 7: OpenCV's `convertTo(CV_32F, 1.0f/255.0f)`, `f32(v) · f32(1/255)`.
#[inline(always)]
fn to_output(v: u8) -> f32 {
    v as f32 * (1.0f32 / 255.0f32)
}

/// Step 5: `(uchar)(255. * (float)(v / (float)max))`; 0/0 (a channel without response) → 0.
fn normalise_channel(v: u16, max: u16) -> u8 {
    if max == 0 {
        return 0;
    }
    let r = v as f32 / max as f32;
    (255.0f64 * r as f64) as i32 as u8
}

/// Step 6: `(uchar)(255. * (float)s / (float)mx)`, wrapping above 255 like x86's conversion;
/// mx = 0 (no response anywhere: a flat image) → 0.
fn combine(s: u16, mx: u8) -> u8 {
    if mx == 0 {
        return 0;
    }
    ((255.0f64 * (s as f32) as f64) / (mx as f32) as f64) as i32 as u8
}

/// Run-time choice among the three compilations of each hot stage.
mod dispatch {
    use super::*;

    macro_rules! isa_module {
        ($name:ident, $features:literal, $kernel:ty) => {
            #[cfg(target_arch = "x86_64")]
            pub(super) mod $name {
                use super::super::*;

                #[target_feature(enable = $features)]
                pub(in super::super) fn smooth_band(
                    image: &ImageView<'_>,
                    y0: usize,
                    y1: usize,
                    g: &mut [u8],
                    i: &mut [f32],
                    fused: bool,
                ) {
                    smooth_band_generic::<$kernel>(image, y0, y1, g, i, fused)
                }

                #[target_feature(enable = $features)]
                pub(in super::super) fn accumulate_rows(rows: &mut [&mut [f32]]) {
                    accumulate_rows_generic(rows)
                }

                #[target_feature(enable = $features)]
                #[allow(clippy::too_many_arguments)] // forwards scales_band_generic's arguments
                pub(in super::super) fn scales_band(
                    gray: &[u8],
                    integral: &[f32],
                    h: usize,
                    w: usize,
                    y0: usize,
                    y1: usize,
                    out: &mut [f32],
                ) -> (u16, u16) {
                    scales_band_generic::<$kernel>(gray, integral, h, w, y0, y1, out)
                }

                #[target_feature(enable = $features)]
                pub(in super::super) fn finalize(luts: &FinalLuts, out: &mut [f32]) {
                    luts.apply(out)
                }
            }
        };
    }
    isa_module!(avx2, "avx2", Avx2Kernel);
    isa_module!(
        avx512,
        "avx2,fma,avx512f,avx512bw,avx512vl,avx512dq",
        Avx512Kernel
    );

    pub(super) fn smooth_band(
        isa: Isa,
        image: &ImageView<'_>,
        y0: usize,
        y1: usize,
        g: &mut [u8],
        i: &mut [f32],
        fused: bool,
    ) {
        match isa {
            // SAFETY: `isa` was checked with `Isa::is_available` before it got here.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { avx512::smooth_band(image, y0, y1, g, i, fused) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { avx2::smooth_band(image, y0, y1, g, i, fused) },
            _ => smooth_band_generic::<PortableKernel>(image, y0, y1, g, i, fused),
        }
    }

    pub(super) fn accumulate_rows(isa: Isa, rows: &mut [&mut [f32]]) {
        match isa {
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { avx512::accumulate_rows(rows) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { avx2::accumulate_rows(rows) },
            _ => accumulate_rows_generic(rows),
        }
    }

    pub(super) fn finalize(isa: Isa, luts: &FinalLuts, out: &mut [f32]) {
        match isa {
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { avx512::finalize(luts, out) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { avx2::finalize(luts, out) },
            _ => luts.apply(out),
        }
    }

    #[allow(clippy::too_many_arguments)] // scales_band_generic's arguments plus the ISA
    pub(super) fn scales_band(
        isa: Isa,
        gray: &[u8],
        integral: &[f32],
        h: usize,
        w: usize,
        y0: usize,
        y1: usize,
        out: &mut [f32],
    ) -> (u16, u16) {
        match isa {
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { avx512::scales_band(gray, integral, h, w, y0, y1, out) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { avx2::scales_band(gray, integral, h, w, y0, y1, out) },
            _ => scales_band_generic::<PortableKernel>(gray, integral, h, w, y0, y1, out),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A straightforward scalar transcription of the module docs (clamped box corners, no
    /// padding, no blocking, no tables): the reference the optimised stages must equal.
    fn reference(img: &ImageView<'_>) -> Vec<f32> {
        let (h, w) = (img.height, img.width);
        let mut g0 = vec![0u8; h * w];
        for y in 0..h {
            let row = img.row(y);
            for x in 0..w {
                g0[y * w + x] = if img.channels == 1 {
                    row[x]
                } else {
                    let p = &row[3 * x..3 * x + 3];
                    ((3735 * p[0] as u32 + 19235 * p[1] as u32 + 9798 * p[2] as u32 + 16384) >> 15)
                        as u8
                };
            }
        }
        let blur = |src: &[u8]| -> Vec<u8> {
            let mut dst = vec![0u8; h * w];
            let k = [1u32, 2, 1];
            for y in 0..h {
                for x in 0..w {
                    let mut acc = 0u32;
                    for (dy, ky) in k.iter().enumerate() {
                        for (dx, kx) in k.iter().enumerate() {
                            let yy = reflect101(y as isize + dy as isize - 1, h);
                            let xx = reflect101(x as isize + dx as isize - 1, w);
                            acc += ky * kx * src[yy * w + xx] as u32;
                        }
                    }
                    dst[y * w + x] = ((acc + 8) >> 4) as u8;
                }
            }
            dst
        };
        let g = blur(&blur(&g0));
        let mut integ = vec![0.0f32; (h + 1) * (w + 1)];
        for y in 0..h {
            let mut s = 0.0f32;
            for x in 0..w {
                s += g[y * w + x] as f32;
                integ[(y + 1) * (w + 1) + x + 1] = integ[y * (w + 1) + x + 1] + s;
            }
        }
        let at = |y: usize, x: usize| integ[y * (w + 1) + x];
        let (mut on, mut off) = (vec![0u16; h * w], vec![0u16; h * w]);
        for &n in &SURROUND_HALF_SIZES {
            for y in 0..h {
                for x in 0..w {
                    let (x1, x2) = ((x + 1).saturating_sub(n), (x + n + 1).min(w));
                    let (y1, y2) = ((y + 1).saturating_sub(n), (y + n + 1).min(h));
                    let c = g[y * w + x] as f32;
                    let s = ((at(y2, x2) + at(y1, x1)) - at(y2, x1)) - at(y1, x2);
                    let m = (s - c) / (((x2 - x1) * (y2 - y1)) as f32 - 1.0);
                    let (a, b) = (c - m, m - c);
                    if a > 0.0 {
                        on[y * w + x] += (a as i32 & 0xFF) as u16;
                    }
                    if b > 0.0 {
                        off[y * w + x] += (b as i32 & 0xFF) as u16;
                    }
                }
            }
        }
        let (mon, moff) = (*on.iter().max().unwrap(), *off.iter().max().unwrap());
        let on2: Vec<u8> = on.iter().map(|&v| normalise_channel(v, mon)).collect();
        let off2: Vec<u8> = off.iter().map(|&v| normalise_channel(v, moff)).collect();
        let mx = (*on2.iter().max().unwrap()).max(*off2.iter().max().unwrap());
        on2.iter()
            .zip(&off2)
            .map(|(&a, &b)| to_output(combine(a as u16 + b as u16, mx)))
            .collect()
    }

    fn noise(len: usize, seed: u64) -> Vec<u8> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 24) as u8
            })
            .collect()
    }

    fn isas() -> Vec<Isa> {
        [Isa::Portable, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|i| i.is_available())
            .collect()
    }

    #[test]
    fn equals_reference_on_all_isas_and_thread_counts() {
        for &(h, w) in &[
            (1usize, 1usize),
            (1, 7),
            (9, 1),
            (2, 2),
            (17, 33),
            (64, 48),
            (130, 250),
            (241, 3),
        ] {
            for ch in [1usize, 3] {
                let data = noise(h * w * ch, (h * 1000 + w + ch) as u64);
                let img = ImageView::new(&data, h, w, ch, w * ch).unwrap();
                let want = reference(&img);
                for isa in isas() {
                    for threads in [1, 2, 3] {
                        let got = saliency_vsf_with(
                            &img,
                            VsfOptions {
                                threads,
                                isa: Some(isa),
                                min_pixels_per_thread: 1,
                            },
                        )
                        .unwrap();
                        assert!(got == want, "{h}x{w}x{ch} {isa:?} threads={threads}");
                    }
                }
            }
        }
    }

    /// Every denominator stage 4 can meet (1 ≤ b < 225²), each with numerators of every
    /// magnitude: random integers up to 2²⁴ (stage 4's numerators are integers below that),
    /// random floats, and the hardest ones, a/b within a few ulps of a rounding boundary.
    #[test]
    fn exact_quotient_equals_division() {
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let mut checked = 0u64;
        for b in 1..225u32 * 225 {
            let bf = b as f32;
            let y = 1.0 / bf;
            let mut check = |a: f32| {
                assert_eq!(
                    exact_quotient_f32(a, bf, y).to_bits(),
                    (a / bf).to_bits(),
                    "a={a:e} b={b}"
                );
                assert_eq!(
                    exact_quotient_f32(-a, bf, y).to_bits(),
                    (-a / bf).to_bits(),
                    "a={:e} b={b}",
                    -a
                );
                checked += 1;
            };
            assert_eq!(exact_quotient_f32(0.0, bf, y).to_bits(), 0);
            for _ in 0..8 {
                check((next() % (1 << 24)) as f32);
                check(f32::from_bits((next() % 0x7E00_0000) as u32 + 0x0100_0000));
                // A midpoint M between two neighbouring floats (a quotient in [1, 2^24)), and the
                // float numerators nearest to b·M.
                let m = f64::from_bits(
                    ((next() % (24 << 52)) + (1023 << 52)) & !((1 << 28) - 1) | (1 << 28),
                );
                let near = (m * b as f64) as f32;
                for k in -2i32..=2 {
                    check(f32::from_bits((near.to_bits() as i32 + k) as u32));
                }
            }
        }
        assert!(checked > 2_000_000);
    }

    /// The vector row kernels against the portable one on integral rows that are partly
    /// garbage: responses of any size (|t| > 255, saturating the 16-bit tail, NaN), so both the
    /// fast steps and the exact fallback run, in every mix, and the partial last step.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn row_kernels_agree_on_arbitrary_integrals() {
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for (case, &w) in [1usize, 15, 16, 31, 32, 33, 70, 100, 129]
            .iter()
            .cycle()
            .take(60)
            .enumerate()
        {
            let wl = w.div_ceil(LANES) * LANES;
            let stride = integral_stride(w);
            // The integral of a random 240-row image (so |t| ≤ 255) and the true denominators
            // at row 120 (inside for every n), then garbage in some entries: none in the first
            // cases, up to 1 in 4 later.
            let garbage = [0u64, 0, 64, 16, 4][case % 5];
            let h = 240;
            let mut integ = vec![vec![0.0f32; stride]; h + 1];
            for y in 0..h {
                let mut acc = 0u32;
                for x in 0..stride - PAD - 1 {
                    if x < w {
                        acc += (next() % 256) as u32;
                    }
                    integ[y + 1][PAD + 1 + x] = integ[y][PAD + 1 + x] + acc as f32;
                }
            }
            let mut rows_store: Vec<Vec<f32>> = Vec::new();
            let mut dens_store: Vec<Vec<f32>> = Vec::new();
            for &n in &SURROUND_HALF_SIZES {
                rows_store.push(integ[121 - n].clone());
                rows_store.push(integ[121 + n].clone());
                dens_store.push(
                    (0..wl)
                        .map(|x| {
                            if x < w {
                                (((x + n + 1).min(w) - (x + 1).saturating_sub(n)) * 2 * n) as f32
                                    - 1.0
                            } else {
                                1.0
                            }
                        })
                        .collect(),
                );
            }
            for row in rows_store.iter_mut() {
                for v in row.iter_mut() {
                    if garbage > 0 && next() % garbage == 0 {
                        *v = match next() % 4 {
                            0 => f32::NAN,
                            1 => -((next() % (1 << 30)) as f32),
                            _ => (next() % (1 << 26)) as f32,
                        };
                    }
                }
            }
            let rows: [[&[f32]; 2]; 6] =
                std::array::from_fn(|si| [&rows_store[2 * si][..], &rows_store[2 * si + 1][..]]);
            let recips_store: Vec<Vec<f32>> = dens_store
                .iter()
                .map(|d| d.iter().map(|&d| 1.0 / d).collect())
                .collect();
            let dens: [&[f32]; 6] = std::array::from_fn(|si| &dens_store[si][..]);
            let recips: [&[f32]; 6] = std::array::from_fn(|si| &recips_store[si][..]);
            let centre: Vec<u8> = (0..wl)
                .map(|x| {
                    if x < w {
                        (integ[121][PAD + 1 + x]
                            - integ[120][PAD + 1 + x]
                            - if x > 0 {
                                integ[121][PAD + x] - integ[120][PAD + x]
                            } else {
                                0.0
                            }) as u8
                    } else {
                        0
                    }
                })
                .collect();
            let mut want = vec![0.0f32; w];
            // SAFETY: all slices have the lengths `row` requires (wl, stride ≥ PAD + 1 + wl + PAD).
            let want_max =
                unsafe { PortableKernel::row(&rows, &dens, &recips, &centre, &mut want) };
            type RowFn = unsafe fn(
                &[[&[f32]; 2]; 6],
                &[&[f32]; 6],
                &[&[f32]; 6],
                &[u8],
                &mut [f32],
            ) -> (u16, u16);
            let mut kernels: Vec<(&str, RowFn)> = Vec::new();
            if Isa::Avx2.is_available() {
                kernels.push(("avx2", Avx2Kernel::row));
            }
            if Isa::Avx512.is_available() {
                kernels.push(("avx512", Avx512Kernel::row));
            }
            for (name, row) in kernels {
                let mut got = vec![0.0f32; w];
                // SAFETY: as above, and the CPU supports the kernel (checked).
                let got_max = unsafe { row(&rows, &dens, &recips, &centre, &mut got) };
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&want), "{name} w={w} garbage 1/{garbage}");
                assert_eq!(got_max, want_max, "{name} w={w} garbage 1/{garbage}");
            }
        }
    }

    #[test]
    fn scaled_equals_opencvs_normalisation() {
        for m in 1..=1530u16 {
            let k = channel_scale(m);
            for v in 0..=m {
                assert_eq!(scaled(k, v), normalise_channel(v, m) as i32, "v={v} m={m}");
            }
        }
        assert_eq!(scaled(channel_scale(0), 0), 0);
    }

    #[test]
    fn flat_images_give_zeros() {
        for &(h, w) in &[(1usize, 1usize), (1, 40), (30, 1), (50, 60)] {
            for v in [0u8, 77, 255] {
                let data = vec![v; h * w * 3];
                let img = ImageView::bgr(&data, h, w).unwrap();
                assert!(saliency_vsf(&img, 1).unwrap().iter().all(|&x| x == 0.0));
            }
        }
    }

    #[test]
    fn a_bright_dot_is_the_most_salient_pixel() {
        let (h, w) = (60usize, 80usize);
        let mut data = vec![40u8; h * w];
        data[25 * w + 50] = 255;
        let img = ImageView::gray(&data, h, w).unwrap();
        let map = saliency_vsf(&img, 1).unwrap();
        let best = (0..h * w)
            .max_by(|&a, &b| map[a].total_cmp(&map[b]).then(b.cmp(&a)))
            .unwrap();
        assert_eq!((best / w, best % w), (25, 50));
        assert_eq!(map[best], 1.0);
        // Far from the dot nothing responds.
        assert_eq!(map[5 * w + 5], 0.0);
    }

    #[test]
    fn geometry_errors() {
        let d = vec![0u8; 100];
        let arg = |r: Result<ImageView<'_>>| match r {
            Err(CoreError::InvalidArgument { arg, .. }) => arg,
            Ok(_) => panic!("accepted"),
            Err(e) => panic!("{e}"),
        };
        assert_eq!(arg(ImageView::new(&d, 0, 5, 1, 5)), "image");
        assert_eq!(arg(ImageView::new(&d, 5, 0, 1, 5)), "image");
        assert_eq!(arg(ImageView::new(&d, 5, 5, 2, 10)), "image");
        assert_eq!(arg(ImageView::new(&d, 5, 5, 3, 14)), "row_stride");
        assert_eq!(arg(ImageView::new(&d, 5, 10, 3, 30)), "image");
        let img = ImageView::gray(&d, 10, 10).unwrap();
        assert!(saliency_vsf(&img, 0).is_err());
        let mut short = vec![0.0f32; 99];
        assert!(saliency_vsf_into(&img, VsfOptions::default(), &mut short).is_err());
    }

    #[test]
    fn workspace_reuse_across_sizes() {
        let mut ws = VsfWorkspace::new();
        for &(h, w) in &[(50usize, 70usize), (20, 30), (90, 40), (50, 70)] {
            let data = noise(h * w * 3, (h + w) as u64);
            let img = ImageView::bgr(&data, h, w).unwrap();
            let mut out = vec![0.0f32; h * w];
            saliency_vsf_in(&img, VsfOptions::default(), &mut out, &mut ws).unwrap();
            assert_eq!(out, reference(&img));
        }
        assert!(ws.capacity_bytes() > 0);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn output_is_in_unit_range_in_steps_of_1_255(h in 1usize..70, w in 1usize..70, seed in any::<u64>(), levels in 1u8..=255) {
            let data: Vec<u8> = noise(h * w * 3, seed).iter().map(|v| v / levels * levels).collect();
            let img = ImageView::bgr(&data, h, w).unwrap();
            let map = saliency_vsf(&img, 1).unwrap();
            prop_assert_eq!(map.len(), h * w);
            for &v in &map {
                prop_assert!((0.0..=1.0).contains(&v));
                let q = (v * 255.0).round();
                prop_assert_eq!(v, to_output(q as u8));
            }
        }

        #[test]
        fn strided_view_equals_contiguous_copy(
            h in 1usize..50, w in 1usize..50, ch in prop::sample::select(vec![1usize, 3]),
            extra in 0usize..40, y0 in 0usize..5, x0 in 0usize..5, seed in any::<u64>(),
        ) {
            // A crop (y0.., x0..) of a larger frame, rows `stride` bytes apart.
            let (fh, fw) = (h + y0, w + x0 + extra);
            let frame = noise(fh * fw * ch, seed);
            let stride = fw * ch;
            let start = y0 * stride + x0 * ch;
            let view = ImageView::new(&frame[start..], h, w, ch, stride).unwrap();
            let mut copy = Vec::with_capacity(h * w * ch);
            for y in 0..h {
                copy.extend_from_slice(&frame[start + y * stride..start + y * stride + w * ch]);
            }
            let contiguous = ImageView::new(&copy, h, w, ch, w * ch).unwrap();
            prop_assert_eq!(saliency_vsf(&view, 1).unwrap(), saliency_vsf(&contiguous, 1).unwrap());
        }

        #[test]
        fn threads_and_isas_do_not_change_the_result(h in 1usize..120, w in 1usize..90, seed in any::<u64>(), threads in 2usize..6) {
            let data = noise(h * w, seed);
            let img = ImageView::gray(&data, h, w).unwrap();
            let one = saliency_vsf_with(&img, VsfOptions { threads: 1, isa: Some(Isa::Portable), ..VsfOptions::default() }).unwrap();
            for isa in isas() {
                let many = saliency_vsf_with(&img, VsfOptions { threads, isa: Some(isa), min_pixels_per_thread: 1 }).unwrap();
                prop_assert!(many == one, "{:?} threads={}", isa, threads);
            }
        }

        #[test]
        fn matches_the_reference(h in 1usize..60, w in 1usize..60, seed in any::<u64>()) {
            let data = noise(h * w * 3, seed);
            let img = ImageView::bgr(&data, h, w).unwrap();
            prop_assert!(saliency_vsf(&img, 1).unwrap() == reference(&img));
        }
    }
}
