"""The core install and the extras: what each optional dependency is for, and what happens without it.

pyproject.toml's core dependencies are what ``import gazeintent`` and the method layer need; every
other third-party module the package imports belongs to an extra (``gazeintent._extras``).
These tests check the table against the source and the pyproject, and run the package in a
subprocess where every optional module is blocked, as in an environment with the core alone
(the real thing, fresh venvs from the built wheel, is tests/test_install.py, marked slow).
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from gazeintent import _extras
from gazeintent._extras import MODULE_EXTRA, MissingExtraError, needs, optional
from gazeintent.apps.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "python" / "gazeintent"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
CORE_MODULES = {"numpy": "numpy", "scipy": "scipy", "rich": "rich", "tqdm": "tqdm"}
# rclpy comes with a ROS 2 install, not from PyPI (the rclpy link says so when it is missing)
NOT_FROM_PYPI = {"rclpy"}


def _requirement_name(req: str) -> str:
    return re.split(r"[\s<>=!~;\[]", req, maxsplit=1)[0].lower()


def _third_party_imports() -> dict[str, list[str]]:
    """Top-level module -> files importing it, over every import in the package (also lazy ones)."""
    found: dict[str, list[str]] = {}
    for path in sorted(PKG.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in ("gazeintent", "__future__"):
                    found.setdefault(top, []).append(str(path.relative_to(PKG)))
    return found


def test_every_third_party_import_is_core_or_in_an_extra() -> None:
    imports = _third_party_imports()
    unknown = {m: files for m, files in imports.items() if m not in CORE_MODULES and m not in MODULE_EXTRA
               and m not in NOT_FROM_PYPI}
    assert not unknown, f"modules in no extra (add them to gazeintent._extras.MODULE_EXTRA and pyproject): {unknown}"
    # and the table names nothing the package no longer imports
    assert {m.split(".")[0] for m in MODULE_EXTRA} <= set(imports), set(MODULE_EXTRA) - set(imports)


def test_the_core_dependencies_are_the_core_modules_with_lower_bounds_only() -> None:
    core = PYPROJECT["project"]["dependencies"]
    assert sorted(_requirement_name(r) for r in core) == sorted(CORE_MODULES.values())
    assert not [r for r in core if "==" in r or "<" in r], f"exact or upper pins in the core: {core}"
    assert not [r for r in core if "opencv" in r.lower()]


def test_each_modules_extra_lists_it_and_opencv_only_in_the_opencv_extras() -> None:
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert set(_extras.EXTRAS) <= set(extras)

    def flat(name: str) -> set[str]:  # the distributions an extra brings, through self-references
        out: set[str] = set()
        for req in extras[name]:
            m = re.fullmatch(r"gazeintent\[([a-z,]+)\]", req)
            out |= set().union(*(flat(e) for e in m.group(1).split(","))) if m else {_requirement_name(req)}
        return out

    dist_of = {"cv2": "opencv-python-headless", "zmq": "pyzmq", "yaml": "pyyaml", "sklearn": "scikit-learn",
               "skimage": "scikit-image", "pupil_labs": "pupil-labs-neon-recording",
               "pupil_labs.neon_recording": "pupil-labs-neon-recording", "pupil_labs.realtime_api": "pupil-labs-realtime-api"}
    for module, (_, extra) in MODULE_EXTRA.items():
        assert dist_of.get(module, module) in flat(extra), (module, extra)
    assert flat("all") >= set().union(*(flat(e) for e in _extras.EXTRAS if e != "all"))
    assert flat("test") >= flat("all")
    with_opencv = {e for e in extras if any("opencv" in d for d in flat(e))}
    assert with_opencv == {"opencv", "demo", "all", "test"}, with_opencv
    assert not [r for e in extras for r in extras[e] if "==" in r], "exact pins belong in scripts/test.sh"


def test_needs_names_the_extra_and_passes_other_errors_through(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "cyclonedds", None)  # as if not installed
    with pytest.raises(MissingExtraError) as e, needs("the DDS robot link"):
        import cyclonedds
    assert isinstance(e.value, ModuleNotFoundError) and e.value.name == "cyclonedds" and e.value.extra == "ros"
    assert str(e.value).startswith("the DDS robot link needs the optional extra: pip install 'gazeintent[ros]'")
    with pytest.raises(MissingExtraError, match=r"gazeintent\[demo\]"), needs("gazeintent demo", extra="demo"):
        import cyclonedds  # noqa: F401
    with pytest.raises(ModuleNotFoundError) as e2, needs("x"):  # not an optional dependency: unchanged
        import gazeintent_no_such_module  # type: ignore[import-not-found]  # noqa: F401
    assert not isinstance(e2.value, MissingExtraError)


def test_a_namespace_packages_submodule_names_its_own_distribution(monkeypatch: pytest.MonkeyPatch) -> None:
    # pupil_labs is a namespace shared by several distributions: the message names the one missing.
    monkeypatch.setitem(sys.modules, "pupil_labs.realtime_api", None)
    with pytest.raises(MissingExtraError) as e, needs("NeonRealtime"):
        from pupil_labs.realtime_api import simple  # noqa: F401
    assert e.value.extra == "neon" and e.value.distribution == "pupil-labs-realtime-api", str(e.value)
    assert str(e.value).startswith("NeonRealtime needs the optional extra: pip install 'gazeintent[neon]'")


def test_optional_defers_the_error_to_check(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "zmq", None)
    with optional("the Pupil Capture source") as deps:
        import json as _json  # noqa: F401  (imported before the missing one: bound)

        import zmq  # noqa: F401
    assert not deps.available
    for _ in range(2):  # a fresh exception each time
        with pytest.raises(MissingExtraError, match=r"the Pupil Capture source needs .*gazeintent\[pupil\].*pyzmq"):
            deps.check()
    with optional("numpy") as ok:
        import numpy  # noqa: F401
    ok.check()
    assert ok.available


# Runs in a fresh interpreter in which every optional module fails to import, as after
# `pip install gazeintent` (core only), even though this environment has them all.
_BLOCKED = sorted(set(MODULE_EXTRA) | {"rclpy"})
_CORE_ONLY = f"""
import sys, json, importlib.abc
BLOCKED = {_BLOCKED!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, Block())
"""


def _core_only(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", _CORE_ONLY + code, *args], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, check=False)


def test_the_method_layer_runs_with_the_core_alone() -> None:
    res = _core_only("""
import numpy as np
import gazeintent as gi
from gazeintent.method.types import Detection, Frame, GazeSample
emd = gi.GazeEMD()
gi.default_classifier()
rng = np.random.default_rng(0)
frame = Frame(0.0, 0, rng.integers(0, 255, (120, 160, 3), dtype=np.uint8))
dets = [Detection(10, 10, 60, 60, "a", 0.9, track_id=1), Detection(90, 40, 150, 110, "b", 0.9, track_id=2)]
emd.update(frame, dets, [GazeSample(0.01 * i, 30 + i % 3, 35, 1.0) for i in range(30)])
d = emd.update(frame, dets, [GazeSample(0.31, 31, 36, 1.0)])
print(json.dumps({"target": d.target, "tracks": sorted(d.distances)}))
""")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["tracks"] == [1, 2] and out["target"] in (1, 2, None), out


def test_every_commands_help_works_with_the_core_alone() -> None:
    res = _core_only("""
from gazeintent.apps import cli
codes = {}
import contextlib, io
for name in sys.argv[1:]:
    with contextlib.redirect_stdout(io.StringIO()) as buf, contextlib.redirect_stderr(io.StringIO()) as err:
        code = cli.main([name, "--help"])
    codes[name] = (code, "usage:" in buf.getvalue(), err.getvalue()[-300:])
with contextlib.redirect_stdout(io.StringIO()) as buf:
    codes["(top)"] = (cli.main(["--help"]), "usage:" in buf.getvalue(), "")
print(json.dumps(codes))
""", *COMMANDS)
    assert res.returncode == 0, res.stderr
    codes = json.loads(res.stdout.strip().splitlines()[-1])
    assert {n: c for n, c in codes.items() if c[:2] != [0, True]} == {}


@pytest.mark.parametrize(("argv", "extra"), [
    (["run", "--source", "pupil"], "pupil"),
    (["run", "--source", "sim", "--detector", "scene", "--robot", "dds"], "opencv"),
    (["demo", "--out", "{tmp}/demo", "--quick"], "demo"),
    (["eval", "--out", "{tmp}/eval", "--quick"], "opencv,eval"),
    (["robot-sim", "--duration", "0.1"], "ros"),
    (["ros-probe", "--wait", "0.1"], "ros"),
    (["pupil-sim", "--duration", "0.1"], "pupil"),
    (["fetch-model"], "detect"),
], ids=lambda v: v[0] if isinstance(v, list) else v)
def test_a_missing_extra_is_one_line_that_names_it(argv: list[str], extra: str, tmp_path: Path) -> None:
    res = _core_only("""
from gazeintent.apps import cli
sys.exit(cli.main(sys.argv[1:]))
""", *[a.format(tmp=tmp_path) for a in argv])
    assert res.returncode in (1, 2), (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
    assert f"pip install 'gazeintent[{extra}]'" in " ".join(res.stderr.split()), res.stderr
