"""The package's public surface: every kernel of the extension and every name in __all__."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

import gazeintent
import gazeintent._core as core


def test_every_kernel_is_exported_and_every_exported_name_exists() -> None:
    kernels = {n for n in dir(core) if not n.startswith("_")}
    assert kernels and kernels <= set(gazeintent.__all__)
    assert [n for n in gazeintent.__all__ if not hasattr(gazeintent, n)] == []


def test_the_stub_declares_exactly_the_extensions_functions_and_classes() -> None:
    """_core.pyi is hand-written: it must name what the built extension has, no more, no less
    (scripts/lint.sh runs stubtest, which checks the signatures too)."""
    stub = ast.parse((Path(gazeintent.__file__).parent / "_core.pyi").read_text())
    declared = {n.name for n in stub.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    built = {n for n in dir(core) if not n.startswith("_") and callable(getattr(core, n))}
    assert declared == built


def _stub_functions() -> dict[str, list[ast.FunctionDef]]:
    """The stub's functions by name: one definition, or each overload."""
    stub = ast.parse((Path(gazeintent.__file__).parent / "_core.pyi").read_text())
    out: dict[str, list[ast.FunctionDef]] = {}
    for node in stub.body:
        if isinstance(node, ast.FunctionDef):
            out.setdefault(node.name, []).append(node)
    return out


def _stub_parameters(fn: ast.FunctionDef) -> list[tuple[str, inspect._ParameterKind, object]]:
    """(name, kind, default) of each parameter, as inspect would report them."""
    a = fn.args
    positional = [(p, inspect.Parameter.POSITIONAL_ONLY) for p in a.posonlyargs] + [
        (p, inspect.Parameter.POSITIONAL_OR_KEYWORD) for p in a.args
    ]
    pos_defaults: list[object] = [inspect.Parameter.empty] * (len(positional) - len(a.defaults))
    pos_defaults += [ast.literal_eval(d) for d in a.defaults]
    out = [(p.arg, kind, d) for (p, kind), d in zip(positional, pos_defaults)]
    out += [
        (p.arg, inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.empty if d is None else ast.literal_eval(d))
        for p, d in zip(a.kwonlyargs, a.kw_defaults)
    ]
    return out


_KERNELS = sorted(n for n in dir(core) if not n.startswith("_") and inspect.isbuiltin(getattr(core, n)))


def test_there_are_kernels() -> None:
    assert {"emd", "saliency_vsf", "signature"} <= set(_KERNELS)


@pytest.mark.parametrize("name", _KERNELS)
def test_kernel_signature_is_introspectable_and_matches_the_stub(name: str) -> None:
    fn = getattr(core, name)
    sig = inspect.signature(fn)  # raises ValueError when the extension gives no text signature
    got = [(p.name, p.kind, p.default) for p in sig.parameters.values()]
    stubs = [_stub_parameters(f) for f in _stub_functions()[name]]
    if len(stubs) == 1:
        assert got == stubs[0]
        return
    # Overloads: each has the same names and kinds; a default it states is the runtime's, and
    # every runtime default is stated by one of them.
    for stub in stubs:
        assert [(n, k) for n, k, _ in stub] == [(n, k) for n, k, _ in got]
        assert all(d == inspect.Parameter.empty or d == g for (_, _, d), (_, _, g) in zip(stub, got))
    for i, (_, _, g) in enumerate(got):
        assert g == inspect.Parameter.empty or any(stub[i][2] == g for stub in stubs)


@pytest.mark.parametrize("name", _KERNELS)
def test_kernel_doc_starts_with_prose_not_a_signature_line(name: str) -> None:
    doc = getattr(core, name).__doc__
    assert doc, f"{name} has no docstring"
    first = doc.lstrip().splitlines()[0]
    assert not first.startswith(f"{name}("), first
    assert "\n--\n" not in doc
    assert first[0].isalnum(), first
