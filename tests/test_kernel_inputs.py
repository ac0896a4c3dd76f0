"""How every kernel reads its numpy inputs (src/arrays.rs): one rule for all of them.

Layouts: the result never depends on memory layout (Fortran order, strided, reversed,
unaligned, read-only). dtypes: the kernel's own dtype or one numpy casts to it safely; anything
else is a TypeError naming the argument, its dtype and the expected one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import gazeintent._core as core


def _unaligned(a: np.ndarray) -> np.ndarray:
    """A copy of ``a`` as a field of a packed structured array: same values, misaligned
    elements (for items wider than a byte) and strides that are not multiples of the item
    size."""
    rec = np.zeros(a.shape, dtype=np.dtype([("pad", "u1"), ("v", a.dtype)], align=False))
    rec["v"] = a
    view = rec["v"]
    assert a.itemsize == 1 or not view.flags.aligned
    return view


def _readonly(a: np.ndarray) -> np.ndarray:
    b = a.copy()
    b.flags.writeable = False
    return b


_LAYOUTS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "fortran": np.asfortranarray,
    "unaligned": _unaligned,
    "readonly": _readonly,
    # every other row/element of a twice-as-large array: a strided view
    "strided": lambda a: np.repeat(a, 2, axis=0)[::2],
    "reversed": lambda a: np.ascontiguousarray(a[::-1])[::-1],
}


@pytest.mark.parametrize("layout", sorted(_LAYOUTS))
def test_emd_family_is_layout_independent(layout: str) -> None:
    lay = _LAYOUTS[layout]
    rng = np.random.default_rng(7)
    pa, pb = rng.uniform(0, 10, (6, 2)), rng.uniform(0, 10, (5, 2))
    wa, wb = rng.uniform(0.1, 1, 6), rng.uniform(0.1, 1, 5)
    cost = np.sqrt(((pa[:, None] - pb[None]) ** 2).sum(-1))
    assert core.emd(lay(pa), lay(wa), lay(pb), lay(wb)) == core.emd(pa, wa, pb, wb)
    assert core.emd(None, wa, None, wb, cost=lay(cost)) == core.emd(None, wa, None, wb, cost=cost)
    ba, bb = np.stack([pa, pa[::-1]]), np.stack([pb, pb[::-1]])
    wba, wbb = np.stack([wa, wa]), np.stack([wb, wb])
    np.testing.assert_array_equal(
        core.emd_batch(lay(ba), lay(wba), lay(bb), lay(wbb)), core.emd_batch(ba, wba, bb, wbb)
    )
    x, y = pa[:, 0], pb[:, 0]
    ua, ub = np.full(6, 1 / 6), np.full(5, 1 / 5)
    assert core.emd_1d(lay(x), lay(ua), lay(y), lay(ub)) == core.emd_1d(x, ua, y, ub)
    pos, w = core.signature(lay(pa), 2.0)
    ref_pos, ref_w = core.signature(pa, 2.0)
    np.testing.assert_array_equal(pos, ref_pos)
    np.testing.assert_array_equal(w, ref_w)
    p, q = wa / wa.sum(), wa[::-1] / wa.sum()
    assert core.kl_divergence(lay(p), lay(q)) == core.kl_divergence(p, q)
    assert core.bhattacharyya(lay(p), lay(q)) == core.bhattacharyya(p, q)


@pytest.mark.parametrize("layout", sorted(_LAYOUTS))
def test_saliency_kernels_are_layout_independent(layout: str) -> None:
    lay = _LAYOUTS[layout]
    rng = np.random.default_rng(8)
    img = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    np.testing.assert_array_equal(core.saliency_vsf(lay(img)), core.saliency_vsf(img))
    np.testing.assert_array_equal(core.saliency_vsf(lay(img[..., 0])), core.saliency_vsf(img[..., 0]))
    sal = rng.random((30, 40), dtype=np.float32)
    np.testing.assert_array_equal(
        core.sample_hypothetic_gaze(lay(sal), 200, 50, 3), core.sample_hypothetic_gaze(sal, 200, 50, 3)
    )


def test_a_crop_view_of_an_image_equals_its_copy() -> None:
    img = np.random.default_rng(9).integers(0, 256, (60, 80, 3), dtype=np.uint8)
    crop = img[7:50, 11:70]
    np.testing.assert_array_equal(core.saliency_vsf(crop), core.saliency_vsf(crop.copy()))


def test_lists_and_safely_castable_dtypes_are_converted() -> None:
    pa = [0.0, 1.0, 2.0]
    w = [1, 1, 1]
    ref = core.emd(np.array(pa), np.ones(3), np.array(pa) + 0.5, np.ones(3))
    assert core.emd(pa, w, np.array(pa, np.float32) + 0.5, np.ones(3, np.int16)) == ref
    assert core.emd(np.array(pa, np.float16), np.ones(3, np.uint8), np.array(pa) + 0.5, w) == ref
    sal = np.random.default_rng(10).integers(0, 50, (12, 15)).astype(np.float32)
    for dtype in (np.float16, np.uint8, np.int16):
        np.testing.assert_array_equal(
            core.sample_hypothetic_gaze(sal.astype(dtype), 40, 10, 1), core.sample_hypothetic_gaze(sal, 40, 10, 1)
        )
    be = np.ones(3, dtype=">f8")  # non-native byte order: converted, same values
    assert core.emd(pa, be, np.array(pa) + 0.5, w) == ref


@pytest.mark.parametrize(
    ("call", "arg", "got", "want"),
    [
        (lambda: core.emd([0.0, 1.0], np.array([True, True]), [0.0], [2.0]), "w_a", "bool", "float64"),
        (lambda: core.emd([0.0], [1.0], np.array([1j]), [1.0]), "pos_b", "complex128", "float64"),
        (lambda: core.emd_batch(np.zeros((1, 2)), np.ones((1, 2)), np.zeros((1, 2)), np.array([["a", "b"]])),
         "w_b", "<U1", "float64"),
        (lambda: core.kl_divergence(np.ones(2, np.longdouble), np.ones(2)), "p", "float128", "float64"),
        (lambda: core.sample_hypothetic_gaze(np.ones((3, 3)), 2, 1, 0), "saliency", "float64", "float32"),
        (lambda: core.sample_hypothetic_gaze(np.ones((3, 3), np.int32), 2, 1, 0), "saliency", "int32", "float32"),
        (lambda: core.saliency_vsf(np.zeros((4, 4), np.uint16)), "image", "uint16", "uint8"),
        (lambda: core.saliency_vsf(np.zeros((4, 4), bool)), "image", "bool", "uint8"),
        (lambda: core.saliency_vsf([[1, 2], [3, 4]]), "image", "int64", "uint8"),
    ],
)
def test_other_dtypes_are_a_type_error_naming_argument_dtype_and_expected(
    call: Callable[[], object], arg: str, got: str, want: str
) -> None:
    with pytest.raises(TypeError) as info:
        call()
    msg = str(info.value)
    assert msg.startswith(f"{arg}: "), msg
    assert f"expected dtype {want}" in msg and got in msg, msg


def test_none_and_unconvertible_inputs_are_type_errors() -> None:
    with pytest.raises(TypeError, match="w_a: expected an array, got None"):
        core.emd([0.0], None, [0.0], [1.0])
    with pytest.raises(TypeError, match="image: expected an array, got None"):
        core.saliency_vsf(None)
    with pytest.raises(TypeError, match="pos_a: a list cannot be converted"):
        core.emd([[0.0], [1.0, 2.0]], [1.0, 1.0], [0.0], [2.0])  # ragged


def test_zero_dim_input_stays_zero_dim() -> None:
    """A scalar is not silently promoted to a 1-element array."""
    with pytest.raises(ValueError, match=r"w_a: expected ndim in \[1\], got shape \[\]"):
        core.emd(np.array(0.0), np.array(1.0), np.zeros(1), np.ones(1))
    with pytest.raises(ValueError, match=r"w_a: expected ndim in \[1\], got shape \[\]"):
        core.emd(np.zeros(1), np.array(1, np.int32), np.zeros(1), np.ones(1))


def test_emd_refuses_costs_that_overflow_float64() -> None:
    """Every entry finite, the transport cost not: a ValueError naming ``cost``, not -inf."""
    cost = np.array([[1e308, -1e308], [-1e308, 1e308]])
    with pytest.raises(ValueError, match="cost: the ground distances are too large"):
        core.emd(None, np.ones(2), None, np.ones(2), cost=cost)
