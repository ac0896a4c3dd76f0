"""Pixels → viewing directions: camera intrinsics for the world/scene camera, and screen geometry.

Fixation detectors measure dispersion as a visual angle. A head-mounted eye tracker reports gaze
in world-camera pixels, so each pixel is turned into a unit ray through the camera's pinhole model
(undistorting first, as Pupil's own ``Radial_Dist_Camera.unprojectPoints`` does); the angle
between two rays is the visual angle between the two gaze points as seen from the camera.

The named defaults are the vendors' *nominal* intrinsics; a calibrated camera is always better:

* :data:`PUPIL_CORE_WORLD_1280x720` — Pupil Capture's built-in default for the Pupil Core world
  camera ("Pupil Cam1 ID2") at 1280×720, radial (Brown–Conrady, 5 coefficients) model
  (``default_intrinsics`` in ``pupil_src/shared_modules/camera_models.py`` of pupil-labs/pupil).
* :data:`NEON_SCENE_1600x1200` — the scene camera of *one* Pupil Labs Neon module (serial 404641)
  at 1600×1200: the K matrix and the OpenCV rational-model distortion from the ``calibration.bin``
  of the ``neon_scene_phone_clip`` recording, rounded. Every Neon module has its own factory
  calibration (the ``neon_demo_recording`` module's cx is 12 px smaller), so for a recording use
  its own: ``NeonRecording(folder).camera`` or
  :func:`gazeintent.adapters.sources.neon.read_neon_calibration`. The constant is for code and tests that
  need *a* Neon-like camera without a recording at hand.
* :data:`PI_WORLD_1088x1080` — Pupil Player's built-in default for the Pupil Invisible world camera
  (PI world v1) at 1088×1080; Invisible exports carry no intrinsics of their own.
* :data:`LUND2013_SCREEN` — the screen set-up of the Lund 2013 data (1024×768 px on a 0.38×0.30 m
  screen at 0.67 m): a screen seen from the eye is exactly a pinhole camera with
  ``fx = distance·width_px/width_m`` and the principal point at the screen centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

__all__ = [
    "CameraIntrinsics",
    "PUPIL_CORE_WORLD_1280x720",
    "NEON_SCENE_1600x1200",
    "PI_WORLD_1088x1080",
    "LUND2013_SCREEN",
]

_ALLOWED_DIST_LENGTHS = (0, 4, 5, 8)  # OpenCV's plumb-bob (4/5) and rational (8) models


def _as_points(x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Broadcast x and y to float64 1-D arrays of equal length, rejecting NaN/inf and mismatches."""
    xa = np.atleast_1d(np.asarray(x, dtype=np.float64))
    ya = np.atleast_1d(np.asarray(y, dtype=np.float64))
    if xa.ndim != 1 or ya.ndim != 1:
        raise ValueError(f"x and y must be scalars or 1-D arrays, got shapes {xa.shape} and {ya.shape}")
    if xa.shape != ya.shape:
        raise ValueError(f"x and y must have the same length, got {xa.shape[0]} and {ya.shape[0]}")
    if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ya))):
        raise ValueError("pixel coordinates contain NaN or inf")
    return xa, ya


@dataclass(frozen=True)
class CameraIntrinsics:
    """A pinhole camera (focal lengths and principal point in pixels) with optional lens distortion.

    ``dist`` holds OpenCV's distortion coefficients ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``; None
    or empty means an ideal pinhole. ``width``/``height`` are the image size the intrinsics belong to
    (used to turn normalised gaze into pixels and to sanity-check inputs).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    dist: tuple[float, ...] | None = field(default=None)
    name: str = ""

    def __post_init__(self) -> None:
        for attr in ("fx", "fy", "cx", "cy"):
            v = float(getattr(self, attr))
            if not math.isfinite(v):
                raise ValueError(f"CameraIntrinsics.{attr} must be finite, got {v!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if self.dist is not None:
            d = tuple(float(c) for c in self.dist)
            if len(d) not in _ALLOWED_DIST_LENGTHS:
                raise ValueError(
                    f"dist must have {_ALLOWED_DIST_LENGTHS} coefficients (OpenCV models), got {len(d)}"
                )
            if not all(math.isfinite(c) for c in d):
                raise ValueError("dist coefficients must be finite")
            object.__setattr__(self, "dist", d if any(d) else None)

    @classmethod
    def from_screen(
        cls,
        width_px: int,
        height_px: int,
        width_m: float,
        height_m: float,
        distance_m: float,
        name: str = "screen",
    ) -> CameraIntrinsics:
        """A screen seen from an eye at ``distance_m`` in front of its centre, as a pinhole camera.

        Screen pixel (u, v) lies at ((u − W/2)·width_m/W, (v − H/2)·height_m/H, distance_m) from the
        eye, which is the pinhole projection with ``fx = distance_m·W/width_m`` (and likewise fy).
        """
        if min(width_m, height_m, distance_m) <= 0:
            raise ValueError("screen size and viewing distance must be positive")
        return cls(
            fx=distance_m * width_px / width_m,
            fy=distance_m * height_px / height_m,
            cx=width_px / 2.0,
            cy=height_px / 2.0,
            width=int(width_px),
            height=int(height_px),
            dist=None,
            name=name,
        )

    @property
    def matrix(self) -> np.ndarray:
        """The 3×3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def normalized_to_pixels(self, nx: np.ndarray | float, ny: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Pupil's normalised gaze (origin bottom-left, [0, 1]) → pixels (origin top-left)."""
        nxa, nya = _as_points(nx, ny)
        return nxa * self.width, (1.0 - nya) * self.height

    def distort_normalized(self, xu: np.ndarray, yu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ideal normalised coordinates → distorted normalised coordinates (OpenCV's model)."""
        if self.dist is None:
            return np.asarray(xu, dtype=np.float64), np.asarray(yu, dtype=np.float64)
        k1, k2, p1, p2, k3, k4, k5, k6 = list(self.dist) + [0.0] * (8 - len(self.dist))
        r2 = xu * xu + yu * yu
        radial = (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2) / (1.0 + ((k6 * r2 + k5) * r2 + k4) * r2)
        xd = xu * radial + 2.0 * p1 * xu * yu + p2 * (r2 + 2.0 * xu * xu)
        yd = yu * radial + p1 * (r2 + 2.0 * yu * yu) + 2.0 * p2 * xu * yu
        return xd, yd

    def undistort_normalized(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels → ideal (undistorted) normalised image coordinates (x/z, y/z).

        Inverts the distortion model by damped Newton iterations (numerical Jacobian) instead of
        ``cv2.undistortPoints``' 5 fixed-point steps, which diverge near the corners of strongly
        distorted lenses such as the Pupil Core world camera. Where the model itself folds over
        (it stops being invertible: the extreme corners of the Pupil Core image lie beyond the
        largest radius its polynomial reaches) the point closest to a solution is returned.
        """
        xa, ya = _as_points(x, y)
        xd = (xa - self.cx) / self.fx
        yd = (ya - self.cy) / self.fy
        if self.dist is None:
            return xd, yd
        xu, yu = xd.copy(), yd.copy()
        best_x, best_y = xu.copy(), yu.copy()
        fx0, fy0 = self.distort_normalized(xu, yu)
        best_res = np.hypot(fx0 - xd, fy0 - yd)
        h = 1e-7
        for _ in range(40):
            fx0, fy0 = self.distort_normalized(xu, yu)
            ex, ey = fx0 - xd, fy0 - yd
            ax, ay = self.distort_normalized(xu + h, yu)
            bx, by = self.distort_normalized(xu, yu + h)
            j11, j21 = (ax - fx0) / h, (ay - fy0) / h
            j12, j22 = (bx - fx0) / h, (by - fy0) / h
            det = j11 * j22 - j12 * j21
            det = np.where(np.abs(det) < 1e-12, np.copysign(1e-12, det + 0.0), det)
            sx = (j22 * ex - j12 * ey) / det
            sy = (-j21 * ex + j11 * ey) / det
            # damp: never move more than 0.1 (normalised units, ~80 px) per step
            norm = np.hypot(sx, sy)
            scale = np.minimum(1.0, 0.1 / np.maximum(norm, 1e-300))
            xu, yu = xu - sx * scale, yu - sy * scale
            fx1, fy1 = self.distort_normalized(xu, yu)
            res = np.hypot(fx1 - xd, fy1 - yd)
            better = res < best_res
            best_x, best_y, best_res = (
                np.where(better, xu, best_x),
                np.where(better, yu, best_y),
                np.where(better, res, best_res),
            )
            if float(np.max(best_res, initial=0.0)) < 1e-13:
                break
        return best_x, best_y

    def _distort_one(self, xu: float, yu: float) -> tuple[float, float]:
        assert self.dist is not None
        k1, k2, p1, p2, k3, k4, k5, k6 = list(self.dist) + [0.0] * (8 - len(self.dist))
        r2 = xu * xu + yu * yu
        radial = (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2) / (1.0 + ((k6 * r2 + k5) * r2 + k4) * r2)
        return (xu * radial + 2.0 * p1 * xu * yu + p2 * (r2 + 2.0 * xu * xu),
                yu * radial + p1 * (r2 + 2.0 * yu * yu) + 2.0 * p2 * xu * yu)

    def pixel_to_ray_one(self, x: float, y: float) -> tuple[float, float, float]:
        """One pixel → unit ray, in plain floats (the per-sample path of online detectors).

        Same damped Newton inversion as :meth:`undistort_normalized`, without numpy's per-call
        overhead (≈ 100× faster for a single point).
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"pixel coordinates must be finite, got ({x!r}, {y!r})")
        xd = (x - self.cx) / self.fx
        yd = (y - self.cy) / self.fy
        xu, yu = xd, yd
        if self.dist is not None:
            bx, by = xu, yu
            fx0, fy0 = self._distort_one(xu, yu)
            best = math.hypot(fx0 - xd, fy0 - yd)
            h = 1e-7
            for _ in range(40):
                if best < 1e-13:
                    break
                fx0, fy0 = self._distort_one(xu, yu)
                ex, ey = fx0 - xd, fy0 - yd
                ax, ay = self._distort_one(xu + h, yu)
                cx_, cy_ = self._distort_one(xu, yu + h)
                j11, j21 = (ax - fx0) / h, (ay - fy0) / h
                j12, j22 = (cx_ - fx0) / h, (cy_ - fy0) / h
                det = j11 * j22 - j12 * j21
                if abs(det) < 1e-12:
                    det = math.copysign(1e-12, det)
                sx = (j22 * ex - j12 * ey) / det
                sy = (-j21 * ex + j11 * ey) / det
                scale = min(1.0, 0.1 / max(math.hypot(sx, sy), 1e-300))
                xu, yu = xu - sx * scale, yu - sy * scale
                f1x, f1y = self._distort_one(xu, yu)
                res = math.hypot(f1x - xd, f1y - yd)
                if res < best:
                    bx, by, best = xu, yu, res
            xu, yu = bx, by
        n = math.sqrt(xu * xu + yu * yu + 1.0)
        return xu / n, yu / n, 1.0 / n

    def pixel_to_ray(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Pixels → unit viewing rays in the camera frame, shape (N, 3) (z forward, y down)."""
        xu, yu = self.undistort_normalized(np.asarray(x), np.asarray(y))
        rays = np.stack([xu, yu, np.ones_like(xu)], axis=1)
        norms: npt.NDArray[np.float64] = np.linalg.norm(rays, axis=1, keepdims=True)
        out: np.ndarray = rays / norms
        return out

    def angle_between(
        self,
        x0: np.ndarray | float,
        y0: np.ndarray | float,
        x1: np.ndarray | float,
        y1: np.ndarray | float,
    ) -> np.ndarray:
        """Visual angle in degrees between pixel points (x0, y0) and (x1, y1), element-wise."""
        a = self.pixel_to_ray(x0, y0)
        b = self.pixel_to_ray(x1, y1)
        if a.shape != b.shape:
            raise ValueError(f"point sets differ in length: {a.shape[0]} vs {b.shape[0]}")
        return ray_angle_deg(a, b)


def ray_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between unit vectors, row by row (atan2 form: accurate for tiny angles)."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    angle: npt.NDArray[np.float64] = np.degrees(np.arctan2(cross, dot))
    return angle


# Pupil Capture's default for "Pupil Cam1 ID2" at (1280, 720), cam_type "radial".
PUPIL_CORE_WORLD_1280x720 = CameraIntrinsics(
    fx=829.3510515270362,
    fy=799.5709408845464,
    cx=659.9293047259697,
    cy=373.0776462356668,
    width=1280,
    height=720,
    dist=(-0.43738542863224966, 0.190570781428104, -0.00125233833830639, 0.0018723428760170056, -0.039219091259637684),
    name="Pupil Core world camera (Pupil Cam1 ID2) 1280x720, Pupil Capture default intrinsics",
)

# Neon scene camera: one module's factory calibration (neon_scene_phone_clip/raw/calibration.bin,
# module 404641), rounded. Not another module's: read a recording's own calibration.bin.
NEON_SCENE_1600x1200 = CameraIntrinsics(
    fx=889.71,
    fy=889.47,
    cx=817.06,
    cy=612.89,
    width=1600,
    height=1200,
    dist=(-0.131145, 0.108919, -0.000152355, -0.000252984, -2.80165e-05, 0.171518, 0.0501765, 0.025575),
    name="Pupil Labs Neon scene camera 1600x1200 (module 404641's factory calibration, rounded)",
)

# Pupil Player's default for "PI world v1" at (1088, 1080), cam_type "radial".
PI_WORLD_1088x1080 = CameraIntrinsics(
    fx=766.2927454396544,
    fy=766.3976103393867,
    cx=543.6272327745995,
    cy=566.0580149497666,
    width=1088,
    height=1080,
    dist=(
        -0.12390715699556255,
        0.09983010007937897,
        0.0013846287331131738,
        -0.00036539454816030264,
        0.020072404577046853,
        0.2052173022520547,
        0.009921380887245364,
        0.06631870205961587,
    ),
    name="Pupil Invisible world camera 1088x1080, Pupil Player default intrinsics (PI world v1)",
)

# Lund 2013 (Andersson et al. 2017): SMI Hi-Speed 1250, 1024x768 px, 0.38x0.30 m, 0.67 m away.
LUND2013_SCREEN = CameraIntrinsics.from_screen(1024, 768, 0.38, 0.30, 0.67, name="Lund 2013 screen")
