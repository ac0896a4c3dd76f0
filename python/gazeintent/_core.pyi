"""Type stubs of the Rust extension module ``gazeintent._core``."""

from collections.abc import Sequence
from typing import Literal, final, overload

import numpy as np
import numpy.typing as npt

# pyo3 lists every name it adds to the module in __all__, in this order.
__all__ = [
    "__version__",
    "NotOptimalError",
    "KernelPanicError",
    "saliency_vsf",
    "sample_hypothetic_gaze",
    "signature",
    "emd",
    "emd_1d",
    "emd_batch",
    "emd_1d_batch",
    "kl_divergence",
    "bhattacharyya",
    "RadialEmd",
    "hypothetic_gaze_batch",
    "seed_sequence_state",
]

__version__: str

class NotOptimalError(RuntimeError):
    """The EMD solver could not prove that its flow is optimal (its iteration cap was reached or
    its basis became inconsistent); no distance is returned rather than a possibly wrong one."""

class KernelPanicError(RuntimeError):
    """A Rust kernel panicked: a bug in gazeintent's extension, not a problem with the input. The
    message names the kernel and the panic's text; please report it."""

# ---------------------------------------------------------------- saliency and sampling
# (saliency_vsf, sample_hypothetic_gaze)

def saliency_vsf(image: npt.NDArray[np.uint8], threads: int = 1) -> npt.NDArray[np.float32]:
    """VSF saliency map of an 8-bit image, bit-identical to OpenCV.

    Montabone & Soto's fine-grained (VSF) centre-surround saliency on an integral image, equal
    pixel for pixel to ``cv2.saliency.StaticSaliencyFineGrained_create().computeSaliency(image)``
    (opencv-contrib 5.1): BGR→gray, two 3×3 Gaussian blurs, on/off centre-surround differences at
    six surround sizes (12, 24, 48, 28, 56, 112 pixels half-width), each normalised, summed.

    Args:
        image: ``H×W`` uint8 (gray) or ``H×W×3`` uint8 (BGR, OpenCV's channel order). A
            C-contiguous array or a crop view of one (``frame[y0:y1, x0:x1]``) is read in place;
            other layouts (negative or non-unit pixel strides) are copied first.
        threads: at most this many worker threads (≥ 1, default 1); each gets at least 64 Ki
            pixels, so small images run on one. The result does not depend on it.

    Returns:
        ``H×W`` float32 in [0, 1], in steps of 1/255. A flat image (no contrast anywhere, where
        OpenCV divides 0 by 0) gives all zeros, as OpenCV's x86 build does.

    Raises:
        TypeError: ``image`` is not uint8 (lists go through ``numpy.asarray`` first);
            ``threads`` is not an int.
        ValueError: wrong ndim, a third axis that is not 3, an empty image, ``threads < 1``.

    The GIL is released while the map is computed.
    """

def sample_hypothetic_gaze(
    saliency: npt.NDArray[np.float32], l: int, k: int, seed: int
) -> npt.NDArray[np.float64]:
    """Hypothetic gaze points drawn from a saliency map.

    The pixels are ranked by saliency, most salient first (ties broken by raster order, so the
    result is deterministic); the top ``l`` are kept; each of the ``k`` draws picks rank
    ``min(floor(|z|·l/3), l−1)`` with ``z ~ N(0, 1)``, so the most salient pixels are the likeliest.
    The random numbers come from xoshiro256** seeded by SplitMix64 with Marsaglia's polar method:
    the same ``seed`` gives the same points on every platform.

    Args:
        saliency: ``H×W`` float32 map (e.g. from :func:`saliency_vsf`), all values finite.
        l: how many of the most salient pixels to draw from, ``1 ≤ l ≤ H·W``.
        k: how many points to draw, ``k ≥ 1`` (drawn with replacement, so ``k`` may exceed ``l``).
        seed: any integer in ``[0, 2**64)``.

    Returns:
        ``(k, 2)`` float64 array of ``(x, y)`` = (column, row) pixel coordinates (pixel centres at
        integers).

    Raises:
        TypeError: ``saliency`` is neither float32 nor a dtype numpy casts to it safely
            (float16, (u)int8, (u)int16); ``l``/``k``/``seed`` not ints.
        ValueError: not 2-D, empty, a NaN/inf value, ``k < 1``, ``l < 1``, ``l > H·W``,
            seed out of range.

    The GIL is released while the points are drawn.
    """

# ---------------------------------------------------------------- signatures, EMD, divergences

_F = npt.NDArray[np.float64]
_ArrayIn = npt.ArrayLike

def signature(
    values: _ArrayIn, bin_width: float | None, origin: float = 0.0, *, normalize: bool = False
) -> tuple[_F, _F]:
    """Signature (non-empty bins as (position, weight)) of 1-D values (n,) or 2-D points (n, 2).

    Bin i covers ``[origin + i*bin_width, origin + (i+1)*bin_width)``; returns the centres
    ((k,) or (k, 2)) and the counts (fractions summing to 1 with ``normalize=True``) of the k
    non-empty bins. ``bin_width=None`` keeps raw points (n,) or (n, d) with unit weights.
    Raises ValueError on empty input, NaN/inf, or ``bin_width <= 0``.
    """

@overload
def emd(
    pos_a: _ArrayIn | None, w_a: _ArrayIn, pos_b: _ArrayIn | None, w_b: _ArrayIn, *,
    cost: _ArrayIn | None = None, return_flow: Literal[False] = False,
) -> float: ...
@overload
def emd(
    pos_a: _ArrayIn | None, w_a: _ArrayIn, pos_b: _ArrayIn | None, w_b: _ArrayIn, *,
    cost: _ArrayIn | None = None, return_flow: Literal[True],
) -> tuple[float, _F]: ...
@overload
def emd(  # return_flow not known statically
    pos_a: _ArrayIn | None, w_a: _ArrayIn, pos_b: _ArrayIn | None, w_b: _ArrayIn, *,
    cost: _ArrayIn | None = None, return_flow: bool = False,
) -> float | tuple[float, _F]:
    """Earth Mover's Distance by the transportation simplex (exact LP optimum, float64).

    pos (m,) or (m, d) with |x-y| / Euclidean ground distance, or ``cost`` (m, n) (positions may
    then be None). Unequal masses: partial flow of min(sum w_a, sum w_b), divided by that total
    flow (Rubner et al. 2000). Zero weights ignored. ``return_flow=True`` → (distance, flow (m, n)).
    ValueError on bad shapes, NaN/inf, negative weights, all-zero signatures, or total masses
    differing by more than 1e6×; TypeError on unsupported dtypes (integer and float16/float32
    arrays and lists are converted); NotOptimalError if optimality could not be proven.
    """

def emd_1d(pos_a: _ArrayIn, w_a: _ArrayIn, pos_b: _ArrayIn, w_b: _ArrayIn) -> float:
    """Exact 1-D EMD of equal-mass signatures (L1 distance between the CDFs / mass).

    Masses must agree to a relative 1e-9, else ValueError (use ``emd``)."""

def emd_batch(pos_a: _ArrayIn, w_a: _ArrayIn, pos_b: _ArrayIn, w_b: _ArrayIn) -> _F:
    """Simplex EMD of N pairs: pos (N, m[, d]), w (N, m); zero weights pad. Returns (N,)."""

def emd_1d_batch(pos_a: _ArrayIn, w_a: _ArrayIn, pos_b: _ArrayIn, w_b: _ArrayIn) -> _F:
    """Closed-form 1-D EMD of N equal-mass pairs: pos, w (N, m) and (N, n). Returns (N,)."""

def kl_divergence(p: _ArrayIn, q: _ArrayIn) -> float:
    """KL(p || q) of aligned histograms exactly as cv2.compareHist(p, q, HISTCMP_KL_DIV)."""

def bhattacharyya(p: _ArrayIn, q: _ArrayIn) -> float:
    """Bhattacharyya (Hellinger) distance as cv2.compareHist(p, q, HISTCMP_BHATTACHARYYA)."""

# ---------------------------------------------------------------- GazeEMD's fast paths
# (RadialEmd, hypothetic_gaze_batch, seed_sequence_state)

@final
class RadialEmd:
    """The hypotheses of N objects for GazeEMD's radial EMD, ready for per-sample distances.

    centres (N, 2) box centres (x, y); scales (N,) positive divisors of the distances (box
    diagonals, or 1 for pixels); h_pos (N, k) each object's hypothetic bin centres
    ``(floor(r / scale / bin_width) + 0.5) · bin_width``; all float64. ValueError for
    mismatched shapes, non-finite values, a scale or bin width that is not positive.
    """

    def __new__(
        cls,
        centres: npt.NDArray[np.float64],
        scales: npt.NDArray[np.float64],
        h_pos: npt.NDArray[np.float64],
        bin_width: float,
    ) -> RadialEmd: ...
    def __len__(self) -> int: ...
    def distances(self, points: npt.NDArray[np.float64]) -> list[float]:
        """The radial EMD of the gaze window ``points`` (n, 2) float64, n ≥ 1, to every object:
        bit-for-bit ``emd_1d_batch`` on the bin centres of each object's distances. The GIL is
        kept (a few µs of work) unless points × objects exceeds 16384."""

def hypothetic_gaze_batch(
    frame: npt.NDArray[np.uint8],
    crops: Sequence[tuple[int, int, int, int]],
    l: int,
    k: int,
    seeds: Sequence[int],
) -> tuple[npt.NDArray[np.float64], list[bool]]:
    """``sample_hypothetic_gaze(saliency_vsf(frame[y0:y1, x0:x1]), min(l, pixels), k, seed)``
    for every crop ``(x0, y0, x1, y1)`` with its ``seeds[i]``, in one call (GIL released once).

    Returns ``(points, drawn)``: points (N, k, 2) float64 (x, y) within each patch; ``drawn[i]``
    False for a flat patch (all saliency values equal), whose rows are zeros. ValueError for a
    crop that is empty or leaves the frame and for the two kernels' errors (e.g. k larger than a
    patch's pixel count)."""

def seed_sequence_state(entropy: Sequence[int], n_words: int = 1) -> list[int]:
    """``numpy.random.SeedSequence(entropy).generate_state(n_words).tolist()`` (32-bit words)
    for non-negative integers below 2**128 (OverflowError beyond: use numpy)."""
