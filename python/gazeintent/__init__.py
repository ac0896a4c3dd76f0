"""gazeintent: which object is a person wearing eye-tracking glasses looking at?

The numeric kernels (VSF saliency, hypothetic-gaze sampling, signatures, transportation-simplex
EMD, KL / Bhattacharyya) are Rust, in ``gazeintent._core``; they are re-exported here with
the two exceptions they raise besides ``ValueError``/``TypeError``: ``NotOptimalError`` (the
EMD solver could not prove optimality) and ``KernelPanicError`` (a bug in the extension), both
subclasses of ``RuntimeError``, and with the main classes of the method layer. The package has
three layers, each importing only from those below it: :mod:`gazeintent.method` (classifiers,
gesture, pipeline), :mod:`gazeintent.adapters` (detection, sources, ROS messages, robot,
recording) and :mod:`gazeintent.apps` (CLI commands, live loop, demo, evaluation, simulator).
"""

from __future__ import annotations

from gazeintent._core import (  # the kernel API, documented in _core.pyi
    KernelPanicError,
    NotOptimalError,
    RadialEmd,
    __version__,
    bhattacharyya,
    emd,
    emd_1d,
    emd_1d_batch,
    emd_batch,
    hypothetic_gaze_batch,
    kl_divergence,
    saliency_vsf,
    sample_hypothetic_gaze,
    seed_sequence_state,
    signature,
)
from gazeintent.method.classifiers import make_classifier
from gazeintent.method.decision import DecisionModel, default_classifier
from gazeintent.method.gesture import GestureConfig, GestureConfirmer
from gazeintent.method.intent import GazeEMD, GazeEMDConfig
from gazeintent.method.pipeline import Pipeline, Step, TrackedFrame
from gazeintent.method.types import (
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
    "hypothetic_gaze_batch",
    "RadialEmd",
    "seed_sequence_state",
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
