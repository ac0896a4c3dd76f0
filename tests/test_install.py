"""The built wheel in fresh virtual environments: the core alone, and next to an OpenCV of the user's.

Slow (builds the wheel with maturin, then installs from PyPI into three venvs; minutes) and
needs PyPI, so it is marked ``slow`` and skips, saying why, when PyPI or maturin is unavailable.
``GAZEINTENT_TEST_WHEEL=/path/to/gazeintent-*.whl`` uses a wheel built beforehand instead.

What it shows (issue 13, "dependencies a library can live with"):

* the core wheel installs numpy, scipy, rich and tqdm and nothing else; ``import gazeintent``,
  the classifiers and ``gazeintent --help`` work, ``pip check`` is clean;
* an environment that already has ``opencv-python`` 4.x (the GUI build) keeps it: installing
  ``gazeintent[detect]`` adds no second OpenCV distribution, ``pip check`` is clean and the same
  cv2 serves gazeintent's detector preprocessing;
* the same with ``opencv-python`` 5.x and ``gazeintent[detect,eval]``, and the demo runs on it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
INSTALL_TIMEOUT = 1800  # s per pip call: big wheels on a shared machine
RUN_TIMEOUT = 900


def _run(cmd: list[str], timeout: float = RUN_TIMEOUT, **kw: object) -> subprocess.CompletedProcess[str]:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False, **kw)  # type: ignore[call-overload]
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"timed out after {timeout} s: {' '.join(map(str, cmd))}\n{exc.stdout}\n{exc.stderr}")


@pytest.fixture(scope="module")
def pypi(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Skip unless pip can fetch from the package index (one small wheel)."""
    dest = tmp_path_factory.mktemp("pypi-probe")
    try:
        res = subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary", ":all:",
                              "-d", str(dest), "tqdm>=4.66"], capture_output=True, text=True, timeout=120,
                             check=False)
    except subprocess.TimeoutExpired:
        pytest.skip("PyPI unreachable: pip download timed out after 120 s")
    if res.returncode != 0:
        pytest.skip(f"PyPI unreachable: pip download failed: {res.stderr.strip().splitlines()[-1:]}")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The gazeintent wheel of this checkout (maturin build --release), built once per run."""
    given = os.environ.get("GAZEINTENT_TEST_WHEEL")
    if given:
        return Path(given)
    maturin = shutil.which("maturin")
    if maturin is None:
        pytest.skip("maturin not installed: cannot build the wheel (or set GAZEINTENT_TEST_WHEEL)")
    out = tmp_path_factory.mktemp("wheel")
    res = _run([maturin, "build", "--release", "--out", str(out)], timeout=3600, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]
    (built,) = out.glob("gazeintent-*.whl")
    return built


class Venv:
    """A fresh virtual environment under ``path``."""

    def __init__(self, path: Path) -> None:
        res = _run([sys.executable, "-m", "venv", str(path)], timeout=300)
        assert res.returncode == 0, res.stderr
        self.path = path
        self.python = str(path / "bin" / "python")
        # No user site, no PYTHONPATH of the test run: only what was installed here.
        self.env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
        self.env["PYTHONNOUSERSITE"] = "1"

    def pip(self, *args: str, timeout: float = INSTALL_TIMEOUT) -> subprocess.CompletedProcess[str]:
        return _run([self.python, "-m", "pip", "--disable-pip-version-check", *args], timeout=timeout, env=self.env)

    def install(self, *reqs: str) -> None:
        res = self.pip("install", "--quiet", *reqs)
        assert res.returncode == 0, f"pip install {' '.join(reqs)} failed:\n{res.stdout[-2000:]}\n{res.stderr[-3000:]}"

    def check(self) -> str:
        """``pip check``'s output; fails the test when pip reports a broken requirement."""
        res = self.pip("check", timeout=300)
        assert res.returncode == 0, f"pip check:\n{res.stdout}{res.stderr}"
        return res.stdout.strip()

    def dists(self) -> dict[str, str]:
        res = self.pip("list", "--format=json", timeout=300)
        assert res.returncode == 0, res.stderr
        return {d["name"].lower(): d["version"] for d in json.loads(res.stdout)}

    def run(self, code: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
        return _run([self.python, "-c", code, *args], env=self.env, cwd=cwd or self.path)

    def command(self, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
        return _run([str(self.path / "bin" / "gazeintent"), *args], env=self.env, cwd=cwd or self.path)


# A GazeEMD update and the default classifier on a synthetic frame, with the core alone.
CORE_SCRIPT = r"""
import json, sys
import numpy as np
import gazeintent as gi
from gazeintent.method.types import Detection, Frame, GazeSample
emd = gi.GazeEMD()
model = gi.default_classifier()
rng = np.random.default_rng(0)
frame = Frame(0.0, 0, rng.integers(0, 255, (120, 160, 3), dtype=np.uint8))
dets = [Detection(10, 10, 60, 60, "a", 0.9, track_id=1), Detection(90, 40, 150, 110, "b", 0.9, track_id=2)]
emd.update(frame, dets, [GazeSample(0.01 * i, 30 + i % 3, 35, 1.0) for i in range(30)])
d = emd.update(frame, dets, [GazeSample(0.31, 31, 36, 1.0)])
print(json.dumps({"version": gi.__version__, "tracks": sorted(d.distances), "target": d.target,
                  "file": gi.__file__}))
"""

OPENCV_DISTS = ("opencv-python", "opencv-python-headless", "opencv-contrib-python", "opencv-contrib-python-headless")
EXTRA_DISTS = ("cyclonedds", "rosbags", "matplotlib", "scikit-image", "scikit-learn", "onnx", "onnxruntime",
               "av", "pyzmq", "msgpack", "pyyaml", "platformdirs", "pupil-labs-neon-recording")

# cv2 of the user's own OpenCV, used by gazeintent's letterbox (the detector's preprocessing).
CV2_SCRIPT = r"""
import json
import numpy as np
import cv2
from gazeintent.adapters.detection import letterbox
img = np.random.default_rng(1).integers(0, 255, (300, 500, 3), dtype=np.uint8)
blob, _ = letterbox(img, 416, 416)
blur = cv2.GaussianBlur(img, (5, 5), 0)
print(json.dumps({"cv2": cv2.__version__, "file": cv2.__file__, "letterbox": list(blob.shape),
                  "blur": list(blur.shape), "gui": "GTK" in cv2.getBuildInformation() or "QT" in cv2.getBuildInformation()}))
"""


def _report(name: str, **facts: object) -> None:
    # -s shows these; they are what the issue asks to see (pip check, cv2 versions).
    print(f"\n[{name}] " + json.dumps(facts, default=str))


def test_core_wheel_alone(pypi: None, wheel: Path, tmp_path: Path) -> None:
    v = Venv(tmp_path / "venv")
    v.install(str(wheel))
    check = v.check()
    dists = v.dists()
    assert {"numpy", "scipy", "rich", "tqdm", "gazeintent"} <= set(dists)
    assert not [d for d in (*OPENCV_DISTS, *EXTRA_DISTS) if d in dists], dists
    res = v.run(CORE_SCRIPT)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["tracks"] == [1, 2] and Path(out["file"]).is_relative_to(v.path), out
    top = v.command("--help")
    assert top.returncode == 0 and "usage: gazeintent" in top.stdout, top.stderr
    sub = v.command("run", "--help")
    assert sub.returncode == 0 and "--source" in sub.stdout, sub.stderr
    demo = v.command("demo", "--out", str(tmp_path / "demo"))
    assert demo.returncode == 2 and "pip install 'gazeintent[demo]'" in demo.stderr, demo.stderr
    _report("core", pip_check=check, installed=dists, gazeemd=out)


def _next_to_user_opencv(v: Venv, user_opencv: str, extras: str, wheel: Path) -> dict[str, object]:
    """Install the user's OpenCV, then gazeintent[extras]; the user's OpenCV must stay the only one."""
    v.install(user_opencv)
    before = v.run("import cv2; print(cv2.__version__)")
    if before.returncode != 0:
        pytest.skip(f"{user_opencv} does not import on this machine (system libraries?): {before.stderr[-300:]}")
    dists_before = {d: ver for d, ver in v.dists().items() if d in OPENCV_DISTS}
    v.install(f"{wheel}[{extras}]")
    check = v.check()
    dists_after = {d: ver for d, ver in v.dists().items() if d in OPENCV_DISTS}
    assert dists_after == dists_before, f"gazeintent[{extras}] changed the OpenCV distributions: {dists_before} -> {dists_after}"
    res = v.run(CV2_SCRIPT)
    assert res.returncode == 0, res.stderr
    cv = json.loads(res.stdout.strip().splitlines()[-1])
    assert cv["cv2"] == before.stdout.strip() and cv["letterbox"] == [1, 3, 416, 416], cv
    return {"pip_check": check, "opencv_before": dists_before, "opencv_after": dists_after, "cv2": cv}


def test_next_to_opencv_python_4(pypi: None, wheel: Path, tmp_path: Path) -> None:
    v = Venv(tmp_path / "venv")
    facts = _next_to_user_opencv(v, "opencv-python==4.10.*", "detect", wheel)
    assert str(facts["cv2"]["cv2"]).startswith("4.10.")  # type: ignore[index]
    onnx = v.run("import onnxruntime, onnx; import gazeintent.adapters.detection as d; print(onnxruntime.__version__)")
    assert onnx.returncode == 0, onnx.stderr
    _report("opencv-python 4.10 + gazeintent[detect]", **facts)


def test_next_to_opencv_python_5_and_the_demo_runs(pypi: None, wheel: Path, tmp_path: Path) -> None:
    v = Venv(tmp_path / "venv")
    facts = _next_to_user_opencv(v, "opencv-python>=5,<6", "detect,eval", wheel)
    assert str(facts["cv2"]["cv2"]).startswith("5.")  # type: ignore[index]
    out = tmp_path / "demo"
    demo = v.command("demo", "--out", str(out), "--quick", "--no-detector", "--no-progress")
    assert demo.returncode == 0, demo.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert (out / "scene.png").stat().st_size > 0 and summary
    _report("opencv-python 5.x + gazeintent[detect,eval]", **facts, demo=sorted(summary)[:10])
