"""gazeintent: which object is a person wearing eye-tracking glasses looking at?

The numeric kernels (VSF saliency, hypothetic-gaze sampling, signatures, transportation-simplex
EMD, KL / Bhattacharyya, 1-NN with null rejection) are Rust, in ``gazeintent._core``; they are
re-exported here. The Python layer holds I/O, state machines, orchestration and the CLI.
"""

from __future__ import annotations

from gazeintent._core import (  # the kernel API, documented in _core.pyi
    RadialEmd,
    __version__,
    bhattacharyya,
    emd,
    emd_1d,
    emd_1d_batch,
    emd_batch,
    hypothetic_gaze_batch,
    kl_divergence,
    nearest,
    sample_hypothetic_gaze,
    saliency_vsf,
    seed_sequence_state,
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
    "nearest",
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
