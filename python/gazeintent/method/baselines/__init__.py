"""The baselines the paper compares GazeEMD with.

* :mod:`.fixation` — Pupil Labs' dispersion–duration fixation detector (I-DT), offline and online.
* :mod:`.classifiers` — per-frame classifiers with GazeEMD's ``update(frame, detections, gaze)``
  surface: :class:`FixationClassifier` ("fixation centre inside the box") and
  :class:`HitScanClassifier` (gaze inside the box for a run of consecutive samples);
  :class:`OfflineFixationClassifier` uses fixations detected over a whole recording beforehand.
"""

from __future__ import annotations

from gazeintent.method.baselines.classifiers import FixationClassifier, HitScanClassifier, OfflineFixationClassifier
from gazeintent.method.baselines.fixation import (
    Fixation,
    FixationParams,
    OnlineFixationDetector,
    detect_fixations,
    detect_fixations_from_rays,
    fixation_sample_mask,
)

__all__ = [
    "Fixation",
    "FixationParams",
    "OnlineFixationDetector",
    "detect_fixations",
    "detect_fixations_from_rays",
    "fixation_sample_mask",
    "FixationClassifier",
    "OfflineFixationClassifier",
    "HitScanClassifier",
]
