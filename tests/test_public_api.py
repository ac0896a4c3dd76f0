"""The package's public surface: every kernel of the extension and every name in __all__."""

from __future__ import annotations

import ast
from pathlib import Path

import gazeintent
import gazeintent._core as core


def test_every_kernel_is_exported_and_every_exported_name_exists() -> None:
    kernels = {n for n in dir(core) if not n.startswith("_")}
    assert kernels and kernels <= set(gazeintent.__all__)
    assert [n for n in gazeintent.__all__ if not hasattr(gazeintent, n)] == []


def test_the_stub_declares_exactly_the_extensions_functions() -> None:
    """_core.pyi is hand-written: it must name what the built extension has, no more, no less
    (stubtest checks the signatures too, where mypy is installed)."""
    stub = ast.parse((Path(gazeintent.__file__).parent / "_core.pyi").read_text())
    declared = {n.name for n in stub.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    built = {n for n in dir(core) if not n.startswith("_") and callable(getattr(core, n))}
    assert declared == built
