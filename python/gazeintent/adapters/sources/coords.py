"""Conversions between Pupil's normalised coordinates and world-frame pixels.

Pupil Core reports gaze as ``norm_pos`` in [0, 1]², origin at the *bottom-left* corner of the
world image, y up. gazeintent works in frame pixels with the origin at the *top-left*, y down
(see :mod:`gazeintent.method.types`). For a world image of ``width`` × ``height`` pixels::

    x = nx · width            y = (1 − ny) · height

Values outside [0, 1] (gaze off the image) are kept: they map to pixels outside the frame,
which the intent pipeline needs to see (gaze far from every object).
"""

from __future__ import annotations

import math

__all__ = ["norm_to_pixel", "pixel_to_norm", "check_frame_size"]


def check_frame_size(size: tuple[int, int]) -> tuple[int, int]:
    """Validate a ``(width, height)`` pair and return it as ints; raise ``ValueError`` otherwise."""
    try:
        w, h = size
    except (TypeError, ValueError):
        raise ValueError(f"frame size must be a (width, height) pair, got {size!r}") from None
    if int(w) != w or int(h) != h or w <= 0 or h <= 0:
        raise ValueError(f"frame size must be two positive integers (width, height), got {size!r}")
    return int(w), int(h)


def norm_to_pixel(nx: float, ny: float, width: int, height: int) -> tuple[float, float]:
    """Pupil normalised position (origin bottom-left) → frame pixels (origin top-left)."""
    if not (math.isfinite(nx) and math.isfinite(ny)):
        raise ValueError(f"normalised position must be finite, got ({nx!r}, {ny!r})")
    return nx * width, (1.0 - ny) * height


def pixel_to_norm(x: float, y: float, width: int, height: int) -> tuple[float, float]:
    """Frame pixels (origin top-left) → Pupil normalised position (origin bottom-left)."""
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"pixel position must be finite, got ({x!r}, {y!r})")
    return x / width, 1.0 - y / height
