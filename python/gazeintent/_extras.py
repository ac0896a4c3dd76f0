"""Which optional extra of ``gazeintent`` provides which imported module, and the error that says so.

The core install (``pip install gazeintent``) is the kernels and the method layer: numpy, scipy,
and the command line with its display (rich, tqdm). Everything that touches the world is an
extra (pyproject.toml, ``[project.optional-dependencies]``):

========  ==========================================================================
extra     for
========  ==========================================================================
opencv    ``opencv-python-headless``; leave it out when any other OpenCV is installed
detect    the YOLO detector on ONNX (``YoloOnnx``, ``fetch-model``, ``convert-darknet``)
pupil     the Pupil Capture source and its stand-in (``pupil-sim``): ZMQ + msgpack
neon      Pupil Labs Neon: its recording reader and the realtime API
ros       the ROS 2 robot link over Cyclone DDS, ``robot-sim``, ``ros-probe``, session bags
video     H.264 session bags and annotated MP4 (PyAV)
eval      the simulator's scene, the evaluation, its plots, fitting the decision model
demo      what ``gazeintent demo`` needs: opencv, detect and eval (the README's first command)
all       all of the above
========  ==========================================================================

Code that needs one of these modules imports it where it is used, inside
``with needs("the DDS robot link"):``; a module that uses one throughout imports it at the top
inside ``with optional("the Pupil Capture source") as deps:`` and calls ``deps.check()`` where the
feature starts. Either way ``import gazeintent``, its layer packages and every
``gazeintent COMMAND --help`` work with the core alone, and a missing module ends in one line that
names the install command. This module sits below the three layers (like ``_core``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["EXTRAS", "MODULE_EXTRA", "MissingExtraError", "Optional", "install_hint", "missing_extra", "needs", "optional"]

# top-level import name -> (the distribution to name in the message, the extra that installs it)
MODULE_EXTRA: dict[str, tuple[str, str]] = {
    "cv2": ("OpenCV: opencv-python-headless, or any OpenCV >= 4.8 of your own", "opencv"),
    "onnx": ("onnx", "detect"),
    "onnxruntime": ("onnxruntime", "detect"),
    "platformdirs": ("platformdirs", "detect"),
    "zmq": ("pyzmq", "pupil"),
    "msgpack": ("msgpack", "pupil"),
    "cyclonedds": ("cyclonedds", "ros"),
    "rosbags": ("rosbags", "ros"),
    "yaml": ("pyyaml", "ros"),
    "av": ("av", "video"),
    "sklearn": ("scikit-learn", "eval"),
    "matplotlib": ("matplotlib", "eval"),
    "skimage": ("scikit-image", "eval"),
    "pupil_labs": ("pupil-labs-neon-recording / pupil-labs-realtime-api", "neon"),
    # submodules of a shared namespace package: the one distribution that provides each
    "pupil_labs.neon_recording": ("pupil-labs-neon-recording", "neon"),
    "pupil_labs.realtime_api": ("pupil-labs-realtime-api", "neon"),
}

# the extras themselves, for documentation and the CLI's hints
EXTRAS: tuple[str, ...] = ("opencv", "detect", "pupil", "neon", "ros", "video", "eval", "demo", "all")


def install_hint(extra: str) -> str:
    """The command that installs ``extra`` (quoted for a POSIX shell)."""
    return f"pip install 'gazeintent[{extra}]'"


class MissingExtraError(ModuleNotFoundError):
    """An optional dependency is not installed; the message names the extra that installs it.

    A ``ModuleNotFoundError`` (so ``except ImportError`` fallbacks still catch it) whose ``name``
    is the missing module and ``extra`` the extra to install.
    """

    def __init__(self, module: str, extra: str, feature: str, distribution: str) -> None:
        super().__init__(
            f"{feature} needs the optional extra: {install_hint(extra)} "
            f"(package {distribution}; module {module!r} is not installed)",
            name=module,
        )
        self.extra = extra
        self.feature = feature
        self.distribution = distribution


def missing_extra(exc: ModuleNotFoundError, feature: str, extra: str | None = None) -> MissingExtraError | None:
    """The :class:`MissingExtraError` for ``exc`` if the module it misses belongs to an extra;
    ``extra`` names a different extra (one that holds the module and more) in the message."""
    if isinstance(exc, MissingExtraError):
        return exc
    parts = (exc.name or "").split(".")
    # the longest known prefix: a namespace package's submodule names its own distribution
    key = next((k for k in (".".join(parts[:n]) for n in range(len(parts), 0, -1)) if k in MODULE_EXTRA), None)
    if key is None:
        return None
    distribution, own = MODULE_EXTRA[key]
    return MissingExtraError(exc.name or key, extra or own, feature, distribution)


@contextmanager
def needs(feature: str, extra: str | None = None) -> Iterator[None]:
    """Turn a ``ModuleNotFoundError`` of an optional dependency raised inside into a
    :class:`MissingExtraError` that says ``FEATURE needs the optional extra: pip install
    'gazeintent[EXTRA]'``, the extra being the one of the missing module (:data:`MODULE_EXTRA`)
    or ``extra`` when given (a feature that needs several: ``"demo"``, ``"opencv,eval"``).
    Other import errors (a module of no extra, a broken install) pass through unchanged.
    """
    try:
        yield
    except ModuleNotFoundError as exc:
        err = missing_extra(exc, feature, extra)
        if err is None:
            raise
        raise err from exc


class Optional:
    """What :func:`optional` found: nothing missing, or the extra to install (:meth:`check`)."""

    def __init__(self, feature: str) -> None:
        self.feature = feature
        self.missing: MissingExtraError | None = None

    @property
    def available(self) -> bool:
        """True when every module imported in the ``with`` block is installed."""
        return self.missing is None

    def check(self) -> None:
        """Raise the :class:`MissingExtraError` of the first missing module, if one was missing."""
        if self.missing is not None:  # a fresh exception each time: no traceback piles up
            m = self.missing
            raise MissingExtraError(m.name or "", m.extra, m.feature, m.distribution)


@contextmanager
def optional(feature: str) -> Iterator[Optional]:
    """Import optional modules at a module's top without failing its import: a missing module of
    an extra is recorded (the names after it in the block stay unbound) and
    :meth:`Optional.check` raises it where ``feature`` is used. Other errors pass through."""
    found = Optional(feature)
    try:
        yield found
    except ModuleNotFoundError as exc:
        err = missing_extra(exc, feature)
        if err is None:
            raise
        found.missing = err
