#!/usr/bin/env bash
# Static checks, run by CI after the tests (.ci/run). Exits non-zero on the first failure.
#  * Rust: rustfmt, and clippy on every target of the workspace with warnings as errors;
#  * the kernel surface: mypy's stubtest of the built extension against python/gazeintent/_core.pyi
#    (it imports the extension: run this after scripts/test.sh has installed the package, or with
#    PYTHONPATH pointing at a python/ folder that holds a built _core.abi3.so);
#  * Python: mypy --strict on the package (settings in pyproject.toml's [tool.mypy]) and ruff's
#    lint rules ([tool.ruff]) over the package, tests, benches and scripts.
# The Python tools and stub packages come with the test extra: pip install -e '.[test]'.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

echo "== cargo fmt --check"
cargo fmt --all --check

echo "== cargo clippy (workspace, all targets, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings

echo "== stubtest: gazeintent._core against _core.pyi"
"$PY" -m mypy.stubtest gazeintent._core

echo "== mypy --strict (python/gazeintent)"
"$PY" -m mypy

echo "== ruff check"
"$PY" -m ruff check python tests benches scripts

echo "== lint: all passed"
