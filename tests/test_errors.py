"""The extension's own exceptions: NotOptimalError and KernelPanicError.

Neither can be provoked through the kernels' arguments (the solver's iteration cap is
50 000 + 200·(m+n)² pivots and a panic is a bug), so which core error becomes which class is
tested in Rust (src/errors.rs, ``cargo test -p gazeintent-py``, on an embedded interpreter) and
the classes as Python sees them here.
"""

from __future__ import annotations

import numpy as np
import pytest

import gazeintent
import gazeintent._core as core

_CLASSES = [core.NotOptimalError, core.KernelPanicError]


@pytest.mark.parametrize("cls", _CLASSES, ids=lambda c: c.__name__)
def test_each_class_is_a_runtime_error_of_the_extension(cls: type[RuntimeError]) -> None:
    assert issubclass(cls, RuntimeError) and not issubclass(cls, ValueError)
    assert cls.__module__ == "gazeintent._core"
    assert cls.__doc__ and len(cls.__doc__) > 40
    assert getattr(gazeintent, cls.__name__) is cls and cls.__name__ in gazeintent.__all__
    # An existing ``except RuntimeError`` keeps catching it, with its message.
    with pytest.raises(RuntimeError, match="boom") as info:
        raise cls("boom")
    assert type(info.value) is cls


def test_the_two_classes_are_distinct() -> None:
    """A caller can tell "no proven optimum" from "bug in the extension"."""
    a, b = _CLASSES
    assert not issubclass(a, b) and not issubclass(b, a)
    with pytest.raises(core.KernelPanicError):
        try:
            raise core.KernelPanicError("internal error in the EMD kernel: x")
        except core.NotOptimalError:  # must not catch it
            pytest.fail("NotOptimalError caught a KernelPanicError")


def test_bad_input_stays_value_error_not_the_new_classes() -> None:
    """Refused input is a ValueError, never confused with a solver that gave up."""
    with pytest.raises(ValueError) as info:
        core.emd(np.zeros(2), np.array([1.0, -1.0]), np.zeros(2), np.ones(2))
    assert not isinstance(info.value, RuntimeError)
    assert "w_a" in str(info.value)

