"""argparse ``type=`` validators shared by every ``gazeintent`` subcommand.

Each validator turns the option's text into its value or raises
:class:`argparse.ArgumentTypeError` with a sentence saying what is wrong; argparse prefixes it
with the option's name (``argument --seed: ...``) and the router (:mod:`gazeintent.apps.cli`) prints
it as one line and exits 2. They run while the command line is parsed, i.e. before any work
starts, and they never create anything: output folders are only checked here (not an existing
file, somewhere that can be written) and created by the command when its work begins.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = [
    "positive_float",
    "nonneg_float",
    "finite_float",
    "float_range",
    "positive_int",
    "nonneg_int",
    "int_range",
    "port",
    "port_or_zero",
    "frame_dim",
    "existing_file",
    "existing_dir",
    "output_dir",
    "new_output_dir",
    "output_file",
    "ros_topic",
    "pick_config_file",
    "yolo_input_size",
    "keyword_or_existing_file",
]

Error = argparse.ArgumentTypeError


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise Error(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise Error(f"expected a finite number, got {text!r}")
    return value


def _int(text: str) -> int:
    try:
        return int(text, 10)
    except ValueError:
        raise Error(f"expected a whole number, got {text!r}") from None


def finite_float(text: str) -> float:
    """Any finite number (rejects ``nan``, ``inf``)."""
    return _float(text)


def positive_float(text: str) -> float:
    """A finite number > 0 (a duration, a speed, a rate)."""
    value = _float(text)
    if value <= 0:
        raise Error(f"must be > 0, got {text!r}")
    return value


def nonneg_float(text: str) -> float:
    """A finite number ≥ 0."""
    value = _float(text)
    if value < 0:
        raise Error(f"must be >= 0, got {text!r}")
    return value


def float_range(lo: float, hi: float) -> Callable[[str], float]:
    """A validator for a finite number in [lo, hi]."""

    def check(text: str) -> float:
        value = _float(text)
        if not lo <= value <= hi:
            raise Error(f"must lie in [{lo:g}, {hi:g}], got {text!r}")
        return value

    check.__name__ = f"float in [{lo:g}, {hi:g}]"
    return check


def positive_int(text: str) -> int:
    """A whole number ≥ 1 (a count)."""
    value = _int(text)
    if value < 1:
        raise Error(f"must be >= 1, got {text!r}")
    return value


def nonneg_int(text: str) -> int:
    """A whole number ≥ 0 (a seed)."""
    value = _int(text)
    if value < 0:
        raise Error(f"must be >= 0, got {text!r}")
    return value


def int_range(lo: int, hi: int) -> Callable[[str], int]:
    """A validator for a whole number in [lo, hi]."""

    def check(text: str) -> int:
        value = _int(text)
        if not lo <= value <= hi:
            raise Error(f"must lie in {lo}..{hi}, got {text!r}")
        return value

    check.__name__ = f"integer in {lo}..{hi}"
    return check


def port(text: str) -> int:
    """A TCP port to connect to: 1–65535."""
    value = _int(text)
    if not 1 <= value <= 65535:
        raise Error(f"must be a TCP port in 1..65535, got {text!r}")
    return value


def port_or_zero(text: str) -> int:
    """A TCP port to listen on: 1–65535, or 0 to let the system pick a free one."""
    value = _int(text)
    if not 0 <= value <= 65535:
        raise Error(f"must be a TCP port in 1..65535, or 0 for any free port, got {text!r}")
    return value


# Larger than any eye-tracker scene camera (Neon 1600×1200, Pupil Core up to 1920×1080), small
# enough that a typo (an extra digit) is caught instead of allocating gigabytes per frame.
MAX_FRAME_DIM = 8192


def frame_dim(text: str) -> int:
    """One side of a frame size in pixels (use with ``nargs=2, metavar=("W", "H")``): 1–8192."""
    value = _int(text)
    if not 1 <= value <= MAX_FRAME_DIM:
        raise Error(f"width and height must be whole numbers of pixels in 1..{MAX_FRAME_DIM}, got {text!r}")
    return value


def existing_file(text: str) -> Path:
    """A file that exists and can be read."""
    path = Path(text).expanduser()
    if not path.exists():
        raise Error(f"{text}: no such file")
    if not path.is_file():
        raise Error(f"{text}: is a folder, not a file")
    if not os.access(path, os.R_OK):
        raise Error(f"{text}: not readable (permission denied)")
    return path


def existing_dir(text: str) -> Path:
    """A folder that exists and can be read."""
    path = Path(text).expanduser()
    if not path.exists():
        raise Error(f"{text}: no such folder")
    if not path.is_dir():
        raise Error(f"{text}: is a file, not a folder")
    if not os.access(path, os.R_OK | os.X_OK):
        raise Error(f"{text}: not readable (permission denied)")
    return path


def _writable_dir(folder: Path) -> bool:
    # os.access says yes to root everywhere (even in /proc), so try for real: an anonymous
    # temporary file (O_TMPFILE where supported) leaves nothing behind.
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_creatable(text: str, path: Path) -> None:
    """``path`` does not exist: its nearest existing ancestor must be a folder we can write in."""
    base = _nearest_existing(path)
    if not base.is_dir():
        raise Error(f"{text}: {base} is a file, so no folder can be made under it")
    if not _writable_dir(base):
        raise Error(f"{text}: cannot create it, {base} is not writable")


def output_dir(text: str) -> Path:
    """An output folder: an existing writable folder, or one that can be created (not created here)."""
    path = Path(text).expanduser()
    if path.exists():
        if not path.is_dir():
            raise Error(f"{text}: is an existing file; give a folder (it is created if missing)")
        if not _writable_dir(path):
            raise Error(f"{text}: folder is not writable")
    else:
        _check_creatable(text, path)
    return path


def new_output_dir(text: str) -> Path:
    """An output folder that must not exist yet (e.g. a bag, which is never overwritten)."""
    path = Path(text).expanduser()
    if path.exists():
        raise Error(f"{text}: exists already (it is never overwritten; give a new name)")
    _check_creatable(text, path)
    return path


def output_file(text: str) -> Path:
    """A file to write: not a folder, in an existing writable folder."""
    path = Path(text).expanduser()
    if path.is_dir():
        raise Error(f"{text}: is a folder; give a file name")
    parent = path.absolute().parent
    if not parent.is_dir():
        raise Error(f"{text}: folder {parent} does not exist")
    if path.exists() and not os.access(path, os.W_OK):
        raise Error(f"{text}: not writable (permission denied)")
    if not _writable_dir(parent):
        raise Error(f"{text}: folder {parent} is not writable")
    return path


def ros_topic(text: str) -> str:
    """An absolute ROS 2 topic name such as ``/joint_states``."""
    from gazeintent.adapters.robot.link import check_topic_name

    try:
        check_topic_name(text, what="a topic")
    except ValueError as exc:
        raise Error(str(exc)) from None
    return text


def pick_config_file(text: str) -> Path:
    """A pick configuration file (TOML/YAML) that loads and validates (:func:`load_pick_config`)."""
    path = existing_file(text)
    from gazeintent.adapters.robot.config import load_pick_config

    try:
        load_pick_config(path)
    except ValueError as exc:  # PickConfigError: names the entry
        raise Error(str(exc)) from None
    return path


def yolo_input_size(text: str) -> int:
    """A YOLO network input size (see :func:`gazeintent.adapters.detection.models.check_input_size`)."""
    from gazeintent.adapters.detection.models import check_input_size

    try:
        return check_input_size(_int(text))
    except ValueError as exc:
        raise Error(str(exc)) from None


def keyword_or_existing_file(*keywords: str) -> Callable[[str], str]:
    """A validator accepting one of ``keywords`` or the path of an existing file (returned as text)."""

    def check(text: str) -> str:
        if text in keywords:
            return text
        try:
            existing_file(text)
        except Error as exc:
            raise Error(f"expected {', '.join(keywords)} or a model file; {exc}") from None
        return text

    check.__name__ = " | ".join(keywords) + " | FILE"
    return check
