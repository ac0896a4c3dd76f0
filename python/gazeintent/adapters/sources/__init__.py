"""Eye-tracker sources behind one interface (:class:`GazeSource`).

* :class:`PupilCapture` — Pupil Core live over Pupil Capture's Network API (ZMQ + msgpack)
* :class:`PupilRecording` — a Pupil Player export replayed
* :class:`NeonRecording` — a Neon native recording replayed; :class:`NeonRealtime` — live Neon
  (optional extra ``gazeintent[neon]``)
* :class:`PupilCaptureStandIn` — a protocol-faithful Pupil Capture stand-in (``gazeintent pupil-sim``)
"""

from __future__ import annotations

from gazeintent.adapters.sources.base import EndOfStream, GazeSource, Item, OrderGuard, ReplaySource, SourceStatus
from gazeintent.adapters.sources.coords import norm_to_pixel, pixel_to_norm
from gazeintent.adapters.sources.neon import NeonRealtime, NeonRecording
from gazeintent.adapters.sources.pupil_capture import PupilCapture
from gazeintent.adapters.sources.pupil_recording import PupilRecording
from gazeintent.adapters.sources.standin import PupilCaptureStandIn, synthetic_timeline, timeline_from_recording

__all__ = [
    "EndOfStream",
    "GazeSource",
    "Item",
    "OrderGuard",
    "ReplaySource",
    "SourceStatus",
    "norm_to_pixel",
    "pixel_to_norm",
    "NeonRealtime",
    "NeonRecording",
    "PupilCapture",
    "PupilRecording",
    "PupilCaptureStandIn",
    "synthetic_timeline",
    "timeline_from_recording",
]
