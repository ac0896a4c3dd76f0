"""``gazeintent.sample_hypothetic_gaze``: reproducibility, bounds, top-l membership, the rank
distribution, and errors naming the argument."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gazeintent


def top_l_pixels(sal: np.ndarray, l: int) -> set[tuple[int, int]]:
    """(x, y) of the l most salient pixels, ties by raster order (a stable sort)."""
    order = np.argsort(-sal.ravel(), kind="stable")[:l]
    ys, xs = np.unravel_index(order, sal.shape)
    return set(zip(xs.tolist(), ys.tolist()))


def test_reproducible_and_seed_dependent() -> None:
    sal = np.random.default_rng(0).random((60, 80), dtype=np.float32)
    a = gazeintent.sample_hypothetic_gaze(sal, 300, 50, 7)
    b = gazeintent.sample_hypothetic_gaze(sal, 300, 50, 7)
    c = gazeintent.sample_hypothetic_gaze(sal, 300, 50, 8)
    assert a.shape == (50, 2) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_points_are_pixel_centres_among_the_top_l() -> None:
    img = np.random.default_rng(1).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    sal = gazeintent.saliency_vsf(img)  # many ties (steps of 1/255)
    for l, k in [(1, 1), (10, 10), (500, 100), (sal.size, 200)]:
        pts = gazeintent.sample_hypothetic_gaze(sal, l, k, 123)
        assert pts.shape == (k, 2)
        assert np.all(pts == np.round(pts))
        assert np.all((pts[:, 0] >= 0) & (pts[:, 0] < sal.shape[1]))
        assert np.all((pts[:, 1] >= 0) & (pts[:, 1] < sal.shape[0]))
        top = top_l_pixels(sal, l)
        assert {(int(x), int(y)) for x, y in pts} <= top


def test_rank_distribution_favours_the_most_salient() -> None:
    h, w, l = 30, 40, 900
    # Saliency decreasing along raster order: rank r is pixel r.
    sal = -np.arange(h * w, dtype=np.float32).reshape(h, w)
    ranks = np.concatenate(
        [(lambda p: p[:, 1] * w + p[:, 0])(gazeintent.sample_hypothetic_gaze(sal, l, 500, s)) for s in range(40)]
    )
    # r = floor(|z| l / 3): P(r < l/3) = P(|z| < 1) ≈ 0.683, P(r < 2l/3) ≈ 0.954.
    assert abs(np.mean(ranks < l / 3) - 0.6827) < 0.02
    assert abs(np.mean(ranks < 2 * l / 3) - 0.9545) < 0.01
    assert ranks.max() <= l - 1


def test_numpy_integers_are_accepted() -> None:
    sal = np.random.default_rng(2).random((20, 30), dtype=np.float32)
    np.testing.assert_array_equal(
        gazeintent.sample_hypothetic_gaze(sal, np.int64(50), np.uint16(10), np.uint64(2**63 + 5)),
        gazeintent.sample_hypothetic_gaze(sal, 50, 10, 2**63 + 5),
    )
    with pytest.raises(TypeError, match="k"):
        gazeintent.sample_hypothetic_gaze(sal, 50, True, 1)


def test_non_contiguous_map_reads_in_raster_order() -> None:
    sal = np.random.default_rng(5).random((40, 50), dtype=np.float32)
    f = np.asfortranarray(sal)
    np.testing.assert_array_equal(
        gazeintent.sample_hypothetic_gaze(f, 100, 30, 1), gazeintent.sample_hypothetic_gaze(sal, 100, 30, 1)
    )
    view = np.random.default_rng(6).random((80, 100), dtype=np.float32)[::2, ::2]
    np.testing.assert_array_equal(
        gazeintent.sample_hypothetic_gaze(view, 100, 30, 1),
        gazeintent.sample_hypothetic_gaze(np.ascontiguousarray(view), 100, 30, 1),
    )


GOOD = np.ones((5, 6), np.float32)


@pytest.mark.parametrize(
    ("args", "exc", "name"),
    [
        ((GOOD, 10, 0, 1), ValueError, "k"),
        ((GOOD, 0, 1, 1), ValueError, "l"),
        ((GOOD, 31, 2, 1), ValueError, "l"),
        ((GOOD, 5, 2, -1), ValueError, "seed"),
        ((GOOD, 5, 2, 2**64), ValueError, "seed"),
        ((GOOD, 5.0, 2, 1), TypeError, "l"),
        ((GOOD, 5, None, 1), TypeError, "k"),
        ((GOOD.astype(np.float64), 5, 2, 1), TypeError, "saliency"),
        ((GOOD.ravel(), 5, 2, 1), ValueError, "saliency"),
        ((np.ones((0, 4), np.float32), 1, 1, 1), ValueError, "saliency"),
        ((np.where(np.eye(5, 6) > 0, np.nan, 1).astype(np.float32), 5, 2, 1), ValueError, "saliency"),
        ((np.full((5, 6), np.inf, np.float32), 5, 2, 1), ValueError, "saliency"),
        (("not an array", 5, 2, 1), TypeError, "saliency"),
    ],
)
def test_errors_name_the_argument(args: tuple[object, ...], exc: type[Exception], name: str) -> None:
    with pytest.raises(exc, match=name):
        gazeintent.sample_hypothetic_gaze(*args)  # type: ignore[arg-type]


@settings(max_examples=200, deadline=None)
@given(
    h=st.integers(1, 15), w=st.integers(1, 15), seed=st.integers(0, 2**64 - 1),
    l=st.integers(-2, 250), k=st.integers(-2, 250), levels=st.integers(1, 6),
)
def test_fuzz_valid_or_clean_error(h: int, w: int, seed: int, l: int, k: int, levels: int) -> None:
    sal = (np.random.default_rng(seed % 1000).integers(0, levels, (h, w)) / levels).astype(np.float32)
    try:
        pts = gazeintent.sample_hypothetic_gaze(sal, l, k, seed)
    except ValueError:
        assert not (k >= 1 and 1 <= l <= h * w)
        return
    # k may exceed l: the draws repeat pixels of the top l (a box smaller than k pixels).
    assert k >= 1 and 1 <= l <= h * w
    assert pts.shape == (k, 2)
    assert {(int(x), int(y)) for x, y in pts} <= top_l_pixels(sal, l)
