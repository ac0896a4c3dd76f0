"""Every per-sample classifier by name, built with its tuned defaults: one place for the CLI
(``run --method``, ``replay --method``), the demo and the evaluations to get them from.

=================  ======================================================================
name               what
=================  ======================================================================
``emd``            the paper's GazeEMD: radial signatures, EMD, 1-NN with null rejection
``emd-2d``         GazeEMD with 2-D signatures (positions relative to the box centre)
``kl``             GazeEMD's pipeline with KL divergence instead of EMD (paper's comparison)
``bhattacharyya``  … with the Bhattacharyya (Hellinger) distance
``fixation``       online I-DT fixation (Pupil's thresholds) whose centre is inside the box
``hitscan``        gaze inside the box for ``run_length`` consecutive samples (5)
``inbox``          the gaze point inside the box (HitScan with a run of 1)
``model``          the decision model: Bayesian filter over EMD, angle to the box and dwell
=================  ======================================================================

The offline fixation baseline (Pupil Player's detector over the whole recording) needs the
recording beforehand and is built by the evaluations themselves
(:class:`gazeintent.method.baselines.classifiers.OfflineFixationClassifier`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.decision import DecisionModel
from gazeintent.method.pipeline import Classifier

if TYPE_CHECKING:
    from gazeintent.method.intent import Measure, SignatureKind

__all__ = ["METHODS", "make_classifier", "register"]


def _gazeemd(measure: Measure, signature: SignatureKind = "radial") -> Callable[[CameraIntrinsics | None, int], Classifier]:
    def make(camera: CameraIntrinsics | None, seed: int) -> Classifier:
        from gazeintent.method.intent import GazeEMD

        return GazeEMD(measure=measure, signature=signature, seed=seed)

    return make


def _fixation(camera: CameraIntrinsics | None, seed: int) -> Classifier:
    from gazeintent.method.baselines import FixationClassifier

    if camera is None:
        raise ValueError("the fixation baseline measures dispersion in degrees: it needs the world camera's "
                         "intrinsics (camera=CameraIntrinsics(...))")
    return FixationClassifier(camera)


def _hitscan(run_length: int) -> Callable[[CameraIntrinsics | None, int], Classifier]:
    def make(camera: CameraIntrinsics | None, seed: int) -> Classifier:
        from gazeintent.method.baselines import HitScanClassifier

        clf = HitScanClassifier(run_length=run_length)
        if run_length == 1:
            clf.method = "inbox"
        return clf

    return make


_REGISTRY: dict[str, Callable[[CameraIntrinsics | None, int], Classifier]] = {
    "emd": _gazeemd("emd"),
    "emd-2d": _gazeemd("emd", "2d"),
    "kl": _gazeemd("kl"),
    "bhattacharyya": _gazeemd("bhattacharyya"),
    "fixation": _fixation,
    "hitscan": _hitscan(5),
    "inbox": _hitscan(1),
    "model": lambda camera, seed: DecisionModel(camera, seed=seed),
}

METHODS: tuple[str, ...] = tuple(_REGISTRY)


def register(name: str, make: Callable[[CameraIntrinsics | None, int], Classifier]) -> None:
    """Add a classifier under ``name`` (``make(camera, seed) -> Classifier``)."""
    global METHODS
    _REGISTRY[name] = make
    METHODS = tuple(_REGISTRY)


def make_classifier(name: str, camera: CameraIntrinsics | None = None, seed: int = 0) -> Classifier:
    """A new classifier ``name`` (see the module docstring) with its tuned defaults; ``camera``
    is the world camera (needed by the methods that work in degrees). Raises ValueError for an
    unknown name, listing the known ones."""
    try:
        make = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose one of {', '.join(_REGISTRY)}") from None
    return make(camera, seed)

