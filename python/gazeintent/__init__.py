"""gazeintent: which object is a person wearing eye-tracking glasses looking at?

The numeric kernels (VSF saliency, hypothetic-gaze sampling, signatures, transportation-simplex
EMD, KL / Bhattacharyya) are Rust, in ``gazeintent._core``; they are
re-exported here, with the two exceptions they raise besides ``ValueError``/``TypeError``:
``NotOptimalError`` (the EMD solver could not prove optimality) and ``KernelPanicError`` (a bug
in the extension), both subclasses of ``RuntimeError``. The Python layer holds I/O, state
machines, orchestration and the CLI.
"""

from __future__ import annotations

from gazeintent._core import (  # the kernel API, documented in _core.pyi
    KernelPanicError,
    NotOptimalError,
    __version__,
    bhattacharyya,
    emd,
    emd_1d,
    emd_1d_batch,
    emd_batch,
    kl_divergence,
    sample_hypothetic_gaze,
    saliency_vsf,
    signature,
)
from gazeintent.classifiers import make_classifier
from gazeintent.gesture import GestureConfig, GestureConfirmer
from gazeintent.decision import DecisionModel, default_classifier
from gazeintent.intent import GazeEMD, GazeEMDConfig
from gazeintent.pipeline import Pipeline, Step, TrackedFrame
from gazeintent.types import (
    Decision,
    Detection,
    EyeEvent,
    EyeEventKind,
    Frame,
    GazeSample,
    Selection,
)

__all__ = [
    "__version__",
    # kernels (Rust, gazeintent._core)
    "saliency_vsf",
    "sample_hypothetic_gaze",
    "signature",
    "emd",
    "emd_1d",
    "emd_batch",
    "emd_1d_batch",
    "kl_divergence",
    "bhattacharyya",
    # the kernels' own exceptions (both RuntimeError subclasses)
    "NotOptimalError",
    "KernelPanicError",
    # the Python layer
    "GazeEMD",
    "GazeEMDConfig",
    "Pipeline",
    "Step",
    "TrackedFrame",
    "make_classifier",
    "DecisionModel",
    "default_classifier",
    "GestureConfig",
    "GestureConfirmer",
    "Decision",
    "Detection",
    "EyeEvent",
    "EyeEventKind",
    "Frame",
    "GazeSample",
    "Selection",
]
