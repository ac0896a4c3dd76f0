"""How often an injected calibration offset puts the gaze on a *neighbouring* object (real clips).

For each real clip with hand boxes and each of the real-data evaluation's 17 offset conditions
(none, 2.5° and 5° in 8 directions; :func:`gazeintent.apps.realdata.offset_gaze`), count the
labelled samples at an object whose shifted gaze lies

* nearer (in visual angle, through the clip's camera) to the labelled object's hand box than to
  any other hand box, and
* inside another object's hand box: exactly what a well-calibrated look at that other object
  gives. No rule that sees only the shifted gaze can tell the two apart, except by knowing the
  offset, and a clip whose first look is already shifted gives it nothing to learn that from.

and the κ (:func:`gazeintent.apps.realdata.cohen_kappa`, every labelled sample) of a generous
reference: right on every labelled sample except those, where it names the object whose box
holds the shifted gaze — a method that prefers the smaller calibration error (none) when the
gaze lies on an object, and is perfect otherwise. It bounds what such a method can reach.

Prints the angular spacing of neighbouring objects' box centres too (one frame in the middle of
the clip). This is the geometry behind the worst-case figures of docs/evaluation.md, not a
method: no decision rule is scored here.

Usage::

    PYTHONPATH=python python3 benches/offset_ambiguity.py [--data DIR]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from gazeintent.apps import realdata
from gazeintent.apps.data_paths import data_dir
from gazeintent.apps.evaluation_real import offset_conditions
from gazeintent.method.camera import CameraIntrinsics
from gazeintent.method.types import Detection


def angle_deg(camera: CameraIntrinsics, p: tuple[float, float], q: tuple[float, float]) -> float:
    """The visual angle between the rays through pixels ``p`` and ``q`` (one pair of
    :meth:`CameraIntrinsics.angle_between`)."""
    return float(camera.angle_between(np.array([p[0]]), np.array([p[1]]), np.array([q[0]]), np.array([q[1]]))[0])


def angle_to_box(camera: CameraIntrinsics, x: float, y: float, d: Detection) -> float:
    """Degrees from the gaze pixel (x, y) to the nearest point of the box (0 inside)."""
    px, py = min(max(x, d.x0), d.x1), min(max(y, d.y0), d.y1)
    return 0.0 if (px, py) == (x, y) else angle_deg(camera, (x, y), (px, py))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=None, help="the real recordings (default: as gazeintent eval)")
    args = ap.parse_args()
    data = data_dir(args.data)
    for name in (realdata.NEON_CLIP, realdata.PI_CLIP):
        clip = realdata.load_clip(name, data)
        cam = clip.camera
        mid = clip.n_frames // 2
        boxes = clip.boxes[mid]
        order = sorted(boxes, key=lambda n: boxes[n].x0 + boxes[n].x1)
        centres = {n: ((boxes[n].x0 + boxes[n].x1) / 2, (boxes[n].y0 + boxes[n].y1) / 2) for n in order}
        spacing = [f"{a}–{b} {angle_deg(cam, centres[a], centres[b]):.1f}°" for a, b in zip(order, order[1:])]
        print(f"{name}: {len(order)} hand-boxed objects in frame {mid}; neighbouring centres "
              f"{', '.join(spacing) if spacing else '(one object)'}")
        for off in offset_conditions():
            dx, dy = off.dx, off.dy
            shifted = realdata.offset_gaze(clip.samples, dx, dy, cam)
            total = nearest_own = inside_other = 0
            generous: list[str | None] = []
            for i, (s, lab) in enumerate(zip(shifted, clip.labels)):
                generous.append(lab)
                if lab is None or lab == realdata.NOTHING:
                    continue
                frame_boxes = clip.boxes[int(clip.sample_frame[i])]
                if lab not in frame_boxes:
                    continue
                total += 1
                near = min(frame_boxes, key=lambda n: angle_to_box(cam, s.x, s.y, frame_boxes[n]))
                nearest_own += near == lab
                holding = [n for n, b in frame_boxes.items() if n != lab and angle_to_box(cam, s.x, s.y, b) == 0.0]
                if holding and angle_to_box(cam, s.x, s.y, frame_boxes[lab]) > 0.0:
                    generous[-1] = holding[0]
                inside_other += bool(holding)
            size, direction = off.radius, math.degrees(math.atan2(dy, dx)) % 360
            kappa = realdata.cohen_kappa(clip.labels, generous)
            print(f"  offset {size:3.1f}° @ {direction:3.0f}°: nearest box is the labelled one on "
                  f"{nearest_own:3d}/{total}, inside another object's box on {inside_other:3d}/{total}; "
                  f"generous reference κ {kappa:.2f}")
        clip.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
