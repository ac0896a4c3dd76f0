"""Hypothesis fuzzing: garbage arrays may only raise ValueError or TypeError, never crash or
raise anything else (no Rust panic reaches Python)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import gazeintent as gi

_dtypes = st.sampled_from([np.float64, np.float32, np.int64, np.int8, np.bool_, np.complex128, np.uint16])
_arrays = hnp.arrays(
    dtype=_dtypes,
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6),
)
_floats = hnp.arrays(
    dtype=np.float64,
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=6),
    elements=st.floats(allow_nan=True, allow_infinity=True, width=64),
)
_anything = st.one_of(_arrays, _floats, st.none(), st.integers(), st.text(max_size=3),
                      st.lists(st.floats(), max_size=4))


def _only_value_or_type_error(fn: Callable[..., Any], *args: Any, **kw: Any) -> None:
    try:
        fn(*args, **kw)
    except (ValueError, TypeError):
        pass


_cfg = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_cfg
@given(_anything, _anything, _anything, _anything, st.booleans())
def test_emd_garbage(a: Any, wa: Any, b: Any, wb: Any, flow: bool) -> None:
    _only_value_or_type_error(gi.emd, a, wa, b, wb, return_flow=flow)
    _only_value_or_type_error(gi.emd, None, wa, None, wb, cost=a)
    _only_value_or_type_error(gi.emd_1d, a, wa, b, wb)
    _only_value_or_type_error(gi.emd_batch, a, wa, b, wb)
    _only_value_or_type_error(gi.emd_1d_batch, a, wa, b, wb)


@_cfg
@given(_anything, _anything, st.floats(allow_nan=True))
def test_hist_and_signature_garbage(p: Any, q: Any, w: float) -> None:
    _only_value_or_type_error(gi.kl_divergence, p, q)
    _only_value_or_type_error(gi.bhattacharyya, p, q)
    _only_value_or_type_error(gi.signature, p, w)
    _only_value_or_type_error(gi.signature, p, None)


@_cfg
@given(hnp.arrays(np.float64, st.integers(1, 12), elements=st.floats(-1e6, 1e6)),
       hnp.arrays(np.float64, st.integers(1, 12), elements=st.floats(0, 1e3)),
       hnp.arrays(np.float64, st.integers(1, 12), elements=st.floats(-1e6, 1e6)),
       hnp.arrays(np.float64, st.integers(1, 12), elements=st.floats(0, 1e3)))
def test_valid_shapes_never_fail_except_zero_mass(a: np.ndarray, wa: np.ndarray, b: np.ndarray, wb: np.ndarray) -> None:
    """Well-formed 1-D signatures: emd succeeds (finite, >= 0) unless a side has no mass or the
    masses differ by more than 1e6 (then a ValueError)."""
    n = min(a.size, wa.size)
    k = min(b.size, wb.size)
    a, wa, b, wb = a[:n], wa[:n], b[:k], wb[:k]
    if wa.sum() == 0 or wb.sum() == 0:
        return
    with np.errstate(over="ignore"):  # huge weight sums: an inf ratio is just "refused" below
        ratio = max(wa.sum(), wb.sum()) / min(wa.sum(), wb.sum())
    if ratio > 1e6:  # refused: not resolvable in float64
        with pytest.raises(ValueError, match="differ by more than"):
            gi.emd(a, wa, b, wb)
        return
    d = gi.emd(a, wa, b, wb)
    assert np.isfinite(d) and d >= 0
