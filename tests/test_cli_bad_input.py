"""Every ``gazeintent`` subcommand refuses bad input with one line naming the option, no traceback.

The cases run ``python -m gazeintent ...`` in a subprocess, as a user would. The command list
comes from ``cli.COMMANDS``: a new command without a bad-input case here fails
``test_every_command_has_bad_input_cases``. Argument validation happens before any work, so each
case returns within a second or two; the timeout only bounds a regression (a command that
starts working on bad input).
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

import gazeintent
from gazeintent.apps.cli import COMMANDS

# /proc refuses new entries even for root, for whom every permission check passes.
UNWRITABLE = "/proc/nope"
needs_proc = pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs Linux /proc as an unwritable folder")


@dataclass(frozen=True)
class Case:
    """``args`` after the command ({file}/{dir}/{missing}/{new} are filled in); what stderr must say."""

    args: tuple[str, ...]
    says: str  # the option (or path) the one-line message must name
    code: int = 2
    one_line: bool = True
    proc: bool = False  # uses /proc/nope


def c(*args: str, says: str, code: int = 2, one_line: bool = True) -> Case:
    return Case(args, says, code, one_line, proc=any(UNWRITABLE in a for a in args))


CASES: dict[str, list[Case]] = {
    "demo": [
        c("--out", "{file}", says="--out"),
        c("--out", UNWRITABLE, says="--out"),
        c("--out", "{new}", "--seed", "-1", says="--seed"),
        c("--out", "{new}", "--seed", "nan", says="--seed"),
    ],
    "eval": [
        c("--out", "{new}", "--participants", "-1", says="--participants"),
        c("--out", "{new}", "--scale", "nan", says="--scale"),
        c("--out", "{new}", "--scale", "-2", says="--scale"),
        c("--out", UNWRITABLE, "--quick", says="--out"),
        c("--out", "{file}", says="--out"),
    ],
    "fetch-model": [
        c("--input-size", "100", says="--input-size"),
        c("--input-size", "-32", says="--input-size"),
        c("--input-size", "nan", says="--input-size"),
    ],
    "convert-darknet": [
        c("{missing}", "{file}", "-o", "{new}.onnx", says="cfg"),
        c("{file}", "{missing}", "-o", "{new}.onnx", says="weights"),
        c("{file}", "{file}", "-o", UNWRITABLE + "/x.onnx", says="--output"),
        c("{file}", "{file}", "-o", "{dir}", says="--output"),
        c("{file}", "{file}", "-o", "{new}.onnx", "--input-size", "100", says="--input-size"),
        c("{file}", "{file}", "-o", "{new}.onnx", "--names", "{missing}", says="--names"),
        # Passes argument checks; the converter then rejects the file's content in one line.
        c("{file}", "{file}", "-o", "{new}.onnx", says="error:"),
    ],
    "detect": [
        c("{missing}", says="inputs"),
        c("{file}", "--draw", UNWRITABLE, says="--draw"),
        c("{file}", "--draw", "{file}", says="--draw"),
        c("{file}", "--csv", UNWRITABLE + "/d.csv", says="--csv"),
        c("{file}", "--model", "{missing}", says="--model"),
        c("{file}", "--input-size", "100", says="--input-size"),
        c("{file}", "--score", "nan", says="--score"),
        c("{file}", "--nms", "-1", says="--nms"),
    ],
    "run": [
        c("--source", "sim", "--duration", "-5", says="--duration"),
        c("--source", "sim", "--duration", "nan", says="--duration"),
        c("--source", "sim", "--frame-size", "-1", "-1", says="--frame-size"),
        c("--source", "pupil", "--port", "70000", says="--port"),
        c("--source", "pupil", "--port", "-5", says="--port"),
        c("--source", "sim", "--speed", "0", says="--speed"),
        c("--source", "sim", "--bag-flush", "nan", says="--bag-flush"),
        c("--source", "sim", "--picks", "{missing}", says="--picks"),
        c("--source", "sim", "--picks", "{file}", says="--picks"),  # not a pick config: refused before the sim starts
        c("--source", "sim", "--picks", "{toml}", says="no joint limits"),
        c("--source", "sim", "--record", "{dir}", says="--record"),
        c("--source", "sim", "--record", UNWRITABLE + "/s.bag", says="--record"),
        c("--source", "sim", "--detector", "{missing}", says="--detector"),
        c("--source", "nope", says="unknown source"),
        c("--source", "recording", "{missing}", says="cannot open the source", code=1, one_line=False),
    ],
    "replay": [
        c("{missing}", says="bag"),
        c("{file}", says="bag"),
        c("{dir}", "--plot", UNWRITABLE + "/t.png", says="--plot"),
    ],
    "robot-sim": [
        c("--rate", "-1", says="--rate"),
        c("--duration", "nan", says="--duration"),
        c("--domain-id", "300", says="--domain-id"),
        c("--gripper-speed", "0", says="--gripper-speed"),
        c("--trajectory-topic", "no_slash", says="--trajectory-topic"),
        c("--trajectory-log", UNWRITABLE + "/t.jsonl", says="--trajectory-log"),
    ],
    "pupil-sim": [
        c("--speed", "-1", says="--speed"),
        c("--recording", "/nope", says="--recording"),
        c("--recording", "{file}", says="--recording"),
        c("--port", "-5", says="--port"),
        c("--port", "70000", says="--port"),
        c("--frame-size", "0", "720", says="--frame-size"),
        c("--duration", "nan", says="--duration"),
        # A folder that is not a Pupil Player export: the error escapes main and the router
        # prints it as one line.
        c("--recording", "{dir}", says="gaze_positions.csv"),
    ],
    "picks-example": [
        c("--output", UNWRITABLE + "/picks.toml", says="--output"),
        c("--output", "{dir}", says="--output"),
        c("--nope", says="--nope"),
    ],
    "ros-probe": [
        c("--wait", "-1", says="--wait"),
        c("--wait", "nan", says="--wait"),
        c("--domain-id", "300", says="--domain-id"),
    ],
    "validate-fixations": [
        c("--out", UNWRITABLE, says="--out"),
        c("--out", "{file}", says="--out"),
        c("--out", "{new}", "--data", "/nope", says="--data"),
        c("--out", "{new}", "--lund-limit", "0", says="--lund-limit"),
    ],
}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    # Run the same gazeintent the tests import (a worktree or the installed package).
    env["PYTHONPATH"] = str(Path(gazeintent.__file__).resolve().parents[1]) + os.pathsep + env.get("PYTHONPATH", "")
    env.pop("GAZEINTENT_DEBUG", None)
    env["COLUMNS"] = "200"
    return env


def run_cli(args: list[str], timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """``python -m gazeintent ARGS`` in a subprocess (bounded by ``timeout``)."""
    return subprocess.run([sys.executable, "-m", "gazeintent.apps.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=_env(), stdin=subprocess.DEVNULL)


def test_every_command_has_bad_input_cases() -> None:
    missing = sorted(set(COMMANDS) - set(CASES))
    assert not missing, f"commands without a bad-input case in tests/test_cli_bad_input.py: {missing}"
    assert not set(CASES) - set(COMMANDS), "cases for commands that no longer exist"


def _params() -> list[object]:
    out = []
    for name, cases in CASES.items():
        for case in cases:
            marks = [needs_proc] if case.proc else []
            out.append(pytest.param(name, case, id=f"{name} {' '.join(case.args)}", marks=marks))
    return out


@pytest.mark.parametrize(("command", "case"), _params())
def test_bad_input_is_one_line_no_traceback(command: str, case: Case, tmp_path: Path) -> None:
    a_file = tmp_path / "notes.txt"
    a_file.write_text("not what the option wants\n")
    a_dir = tmp_path / "a_folder"
    a_dir.mkdir()
    fill = {"{file}": str(a_file), "{dir}": str(a_dir), "{missing}": str(tmp_path / "missing"),
            "{new}": str(tmp_path / "new"), "{toml}": str(tmp_path / "picks.toml")}
    # A pick config with mistakes (no joint limits, a waypoint without its time).
    (tmp_path / "picks.toml").write_text('[objects.cup]\ngrasp = 0.5\napproach = [{ positions = [0, 0, 0, 0, 0, 0] }]\n'
                                         'retreat = [{ positions = [0, 0, 0, 0, 0, 0], time_from_start = 1.0 }]\n')
    args = [command]
    for a in case.args:
        for key, value in fill.items():
            a = a.replace(key, value)
        args.append(a)
    before = sorted(p.name for p in tmp_path.iterdir())
    res = run_cli(args)
    assert "Traceback" not in res.stderr + res.stdout, res.stderr
    assert res.returncode == case.code, f"exit {res.returncode}, stderr: {res.stderr!r}, stdout: {res.stdout[-500:]!r}"
    assert case.says in res.stderr, res.stderr
    if case.one_line:
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    # Refused input creates nothing (output folders are created only when work starts).
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    """The router hides tracebacks of user errors only: --debug (or GAZEINTENT_DEBUG=1) shows them."""
    args = ["pupil-sim", "--recording", str(tmp_path), "--duration", "1"]
    plain = run_cli(args)
    assert plain.returncode == 2 and "Traceback" not in plain.stderr
    assert plain.stderr.startswith("gazeintent pupil-sim: error:"), plain.stderr
    debug = run_cli([*args, "--debug"])
    assert debug.returncode == 1 and "Traceback" in debug.stderr and "gaze_positions.csv" in debug.stderr


def test_hints_keep_their_brackets() -> None:
    """rich markup must not eat '[neon]' from the install hint of the Neon source."""
    pytest.importorskip("rich")
    try:
        import pupil_labs.realtime_api  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("the Neon extra is installed: no install hint to check")
    res = run_cli(["run", "--source", "neon"])
    assert res.returncode == 1
    assert "gazeintent[neon]" in res.stderr, res.stderr


def test_suggested_input_size_is_accepted() -> None:
    """What one command suggests for --input-size, the other accepts (one rule: check_input_size)."""
    from gazeintent.adapters.detection.models import check_input_size

    for ok in (32, 320, 416, 608, 2048):
        assert check_input_size(ok) == ok
    for bad in (0, 31, 100, 2080, -32):
        with pytest.raises(ValueError, match="multiple of 32"):
            check_input_size(bad)
