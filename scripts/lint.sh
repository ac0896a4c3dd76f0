#!/usr/bin/env bash
# Static checks that hold the Rust code and the kernel surface in shape: rustfmt, clippy (every
# target of the workspace, warnings are errors), and mypy's stubtest of the extension against
# python/gazeintent/_core.pyi. Exits non-zero on the first failure.
#
# stubtest imports the built extension: run this after scripts/test.sh has installed the package
# (or with PYTHONPATH pointing at a python/ folder that holds a built _core.abi3.so).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

echo "== cargo fmt --check"
cargo fmt --all --check

echo "== cargo clippy (workspace, all targets, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings

echo "== stubtest: gazeintent._core against _core.pyi"
"$PY" -m mypy.stubtest gazeintent._core

echo "== lint: all passed"
