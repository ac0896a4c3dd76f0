#!/usr/bin/env bash
# Static checks of the Python side: strict type checking of the package (settings in
# pyproject.toml's [tool.mypy]; the Rust extension is checked through its stub _core.pyi, so no
# build is needed) and ruff's lint rules ([tool.ruff]) over the package, tests, benches and scripts.
# The tools and stub packages come with the test extra: pip install -e '.[test]'.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

echo "== mypy --strict (python/gazeintent)"
"$PY" -m mypy
echo "== ruff check"
"$PY" -m ruff check python tests benches scripts
